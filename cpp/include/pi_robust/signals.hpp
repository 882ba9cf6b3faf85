#pragma once
// Disturbance and reference signals: per channel a constant, a sum of sines and a sum of
// tabulated signals (linear interpolation, end values held), so measured profiles can be
// replayed. Construction validates and may allocate; evaluation does neither.

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "attributes.hpp"

namespace pi_robust {

/// amplitude * sin(omega t + phase)
struct Sine {
  double amplitude = 0.0;
  double omega = 0.0;
  double phase = 0.0;
};

/// A step of `height` at `time`. With order n >= 1 and omega > 0 it is shaped by the filter
/// omega^n / (s + omega)^n (a set-point shaper): the result and its first n - 1 derivatives are
/// continuous, so a step command does not kick high-gain observers. Order 0 is the raw step.
struct Step {
  double time = 0.0;
  double height = 0.0;
  double omega = 0.0;
  int order = 0;
};

/// Largest derivative order `Signal::derivatives` evaluates.
inline constexpr int kMaxDerivative = 12;

/// Piecewise-linear interpolation of samples (t_i, v_i); outside [t_0, t_last] the end values
/// are held (as numpy.interp).
class Table {
 public:
  Table(std::vector<double> t, std::vector<double> values) : t_(std::move(t)), v_(std::move(values)) {
    if (t_.empty()) throw std::invalid_argument("Table: t must hold at least one sample");
    if (t_.size() != v_.size())
      throw std::invalid_argument("Table: t and values must have the same length, got " +
                                  std::to_string(t_.size()) + " and " + std::to_string(v_.size()));
    for (std::size_t i = 0; i < t_.size(); ++i) {
      if (!std::isfinite(t_[i]) || !std::isfinite(v_[i]))
        throw std::invalid_argument("Table: t and values must be finite (sample " + std::to_string(i) + ")");
      if (i > 0 && !(t_[i] > t_[i - 1]))
        throw std::invalid_argument("Table: t must be strictly increasing (at sample " + std::to_string(i) + ")");
    }
  }

  /// Slope at t (right derivative at the samples; zero outside the range).
  double slope(double t) const noexcept {
    if (t < t_.front() || t >= t_.back() || t_.size() < 2) return 0.0;
    const auto it = std::upper_bound(t_.begin(), t_.end(), t);
    const std::size_t i = static_cast<std::size_t>(it - t_.begin());
    return (v_[i] - v_[i - 1]) / (t_[i] - t_[i - 1]);
  }

  double operator()(double t) const noexcept {
    if (t <= t_.front()) return v_.front();
    if (t >= t_.back()) return v_.back();
    const auto it = std::upper_bound(t_.begin(), t_.end(), t);
    const std::size_t i = static_cast<std::size_t>(it - t_.begin());  // t_[i-1] <= t < t_[i]
    const double s = (t - t_[i - 1]) / (t_[i] - t_[i - 1]);
    return v_[i - 1] + s * (v_[i] - v_[i - 1]);
  }

  const std::vector<double>& t() const noexcept { return t_; }
  const std::vector<double>& values() const noexcept { return v_; }

 private:
  std::vector<double> t_, v_;
};

/// constant + sum of sines + sum of tables + sum of (shaped) steps.
class Signal {
 public:
  /// One step in closed form. The shaped step is h [1 - sum_{j<n} w_j] with the Erlang terms
  /// w_j = e^-tau tau^j / j!, tau = omega (t - t0). As dw_j/dtau = w_j-1 - w_j (w_-1 = 0), its
  /// first derivative is h omega w_n-1 and derivative k is h omega^k ((S - I)^(k-1) w)_n-1, S
  /// the shift w_j -> w_j-1: the (k-1)-th forward difference of w_n-1, w_n-2, ... So evaluating
  /// the signal and all its derivatives costs one exponential (none on a SignalGrid, which
  /// carries it), n - 1 products for the terms, a difference table of order (order - 1) / 2
  /// subtractions and two products per derivative.
  class StepShape {
   public:
    explicit StepShape(const Step& s) : time_(s.time), height_(s.height), omega_(s.omega), n_(s.order) {
      double scale = height_;
      for (int k = 1; k <= kMaxDerivative; ++k) {
        scale *= omega_;
        scale_[static_cast<std::size_t>(k)] = scale;
      }
    }

    /// out[k] += k-th derivative at t, k = 0..order; `decay_given`: e^-tau, if known.
    void add_derivatives(double t, int order, double* out, const double* decay_given = nullptr) const noexcept {
      if (t < time_) return;
      if (n_ == 0) {
        out[0] += height_;  // (its impulses are dropped)
        return;
      }
      const double tau = omega_ * (t - time_);
      const double decay = decay_given ? *decay_given : std::exp(-tau);
      switch (n_) {  // the number of terms a compile-time constant: unrolled
        case 1: return add_terms<1>(tau, decay, order, out);
        case 2: return add_terms<2>(tau, decay, order, out);
        case 3: return add_terms<3>(tau, decay, order, out);
        case 4: return add_terms<4>(tau, decay, order, out);
        case 5: return add_terms<5>(tau, decay, order, out);
        case 6: return add_terms<6>(tau, decay, order, out);
        case 7: return add_terms<7>(tau, decay, order, out);
        case 8: return add_terms<8>(tau, decay, order, out);
        case 9: return add_terms<9>(tau, decay, order, out);
        case 10: return add_terms<10>(tau, decay, order, out);
        case 11: return add_terms<11>(tau, decay, order, out);
        default: return add_terms<kMaxDerivative>(tau, decay, order, out);  // n_ = 12 (checked)
      }
    }

    double time() const noexcept { return time_; }

    /// add_derivatives with N = n_ known at compile time and the decay given.
    template <int N>
    void add_known(double t, int order, double decay, double* out) const noexcept {
      if (t >= time_) add_begun<N>(t, order, decay, out);
    }
    /// add_known at instants t >= time, of the scalar type S (double, or Lanes<W>: W instants
    /// at once, each lane the arithmetic of double).
    template <int N, class S>
    void add_begun(const S& t, int order, const S& decay, S* out) const noexcept {
      add_terms<N>(omega_ * (t - time_), decay, order, out);
    }

   private:
    // The table is built on tau^j / j! and each entry taken out multiplied by e^-tau last, so
    // two evaluations whose decays differ (a SignalGrid's carried one, std::exp's) differ in
    // proportion to the values, as the decay's own rounding does.
    template <int N, class S = double>
    void add_terms(const S& tau, const S& decay, int order, S* out) const noexcept {
      // d[i] = tau^(N-1-i) / (N-1-i)! (zero past i = N - 1): the difference table's first column
      std::array<S, static_cast<std::size_t>(kMaxDerivative)> d{};
      S term = 1.0, sum = 1.0;
      d[N - 1] = term;
      for (int j = 1; j < N; ++j) {
        term *= tau * kInverse[static_cast<std::size_t>(j)];
        sum += term;
        d[static_cast<std::size_t>(N - 1 - j)] = term;
      }
      out[0] += height_ - height_ * (decay * sum);
      for (int k = 1; k <= order; ++k) {
        out[k] += scale_[static_cast<std::size_t>(k)] * (decay * d[0]);
        // the next column: the differences derivatives k + 1 .. order need
        for (int i = 0; i + k < order; ++i)
          d[static_cast<std::size_t>(i)] = d[static_cast<std::size_t>(i + 1)] - d[static_cast<std::size_t>(i)];
      }
    }
    static constexpr std::array<double, kMaxDerivative + 1> kInverse{
        {0.0, 1.0, 1.0 / 2, 1.0 / 3, 1.0 / 4, 1.0 / 5, 1.0 / 6, 1.0 / 7, 1.0 / 8, 1.0 / 9, 1.0 / 10, 1.0 / 11,
         1.0 / 12}};
    double time_, height_, omega_;
    int n_;
    std::array<double, kMaxDerivative + 1> scale_{};  // h omega^k
  };

  Signal() = default;
  explicit Signal(double constant, std::vector<Sine> sines = {}, std::vector<Table> tables = {},
                  std::vector<Step> steps = {})
      : constant_(constant), sines_(std::move(sines)), tables_(std::move(tables)), steps_(std::move(steps)) {
    if (!std::isfinite(constant_)) throw std::invalid_argument("Signal: constant must be finite");
    for (const Sine& s : sines_)
      if (!std::isfinite(s.amplitude) || !std::isfinite(s.omega) || !std::isfinite(s.phase))
        throw std::invalid_argument("Signal: sine amplitude, omega and phase must be finite");
    for (const Step& s : steps_) {
      if (!std::isfinite(s.time) || !std::isfinite(s.height))
        throw std::invalid_argument("Signal: step time and height must be finite");
      if (s.order < 0 || s.order > kMaxDerivative)
        throw std::invalid_argument("Signal: step order must be in [0, " + std::to_string(kMaxDerivative) + "]");
      if (s.order > 0 && !(s.omega > 0.0 && std::isfinite(s.omega)))
        throw std::invalid_argument("Signal: a shaped step needs a finite omega > 0");
    }
    shapes_.reserve(steps_.size());
    for (const Step& s : steps_) shapes_.push_back(StepShape(s));
  }

  double operator()(double t) const noexcept {
    double value = constant_;
    for (const Sine& s : sines_) value += s.amplitude * std::sin(s.omega * t + s.phase);
    return value + tables_and_steps(t);
  }

  /// The tables and steps alone at t (the part that is not constant + sines); `decay` as in
  /// add_tables_and_steps_derivatives.
  double tables_and_steps(double t, const double* decay = nullptr) const noexcept {
    double value = 0.0;
    for (const Table& tab : tables_) value += tab(t);
    for (std::size_t i = 0; i < shapes_.size(); ++i) shapes_[i].add_derivatives(t, 0, &value, decay ? decay + i : nullptr);
    return value;
  }

  /// Whether the signal is a constant and shaped steps of order n alone (no sine, table or step
  /// of another order): what GridReference evaluates with n known at compile time.
  bool shaped_steps_only(int n) const noexcept {
    return sines_.empty() && tables_.empty() && !steps_.empty() &&
           std::all_of(steps_.begin(), steps_.end(), [n](const Step& s) { return s.order == n; });
  }

  /// Step s in closed form (steps() order): its add_known / add_begun are the evaluation of
  /// add_tables_and_steps_derivatives without its dispatch.
  const StepShape& shape(std::size_t s) const noexcept { return shapes_[s]; }

  /// Whether the signal is constant between its raw steps: no sine, table or shaped step.
  bool piecewise_constant() const noexcept {
    return sines_.empty() && tables_.empty() &&
           std::all_of(steps_.begin(), steps_.end(), [](const Step& s) { return s.order == 0; });
  }

  /// out[k] = k-th time derivative at t, k = 0..order (order <= kMaxDerivative). Sines are
  /// differentiated exactly, tables once (piecewise-constant slope), raw steps not at all (their
  /// impulses are dropped), shaped steps exactly.
  void derivatives(double t, int order, double* out) const noexcept {
    for (int k = 0; k <= order; ++k) out[k] = 0.0;
    out[0] = constant_;
    for (const Sine& s : sines_) {
      const double theta = s.omega * t + s.phase;
      add_sine_derivatives(s.amplitude, s.omega, std::sin(theta), std::cos(theta), order, out);
    }
    add_tables_and_steps_derivatives(t, order, out);
  }

  /// out[k] += k-th derivative of the tables and steps alone at t, k = 0..order. `decay`, if
  /// given, holds e^-omega (t - time) of every step (steps() order; entries of raw steps and
  /// of steps not yet begun unused), as SignalGrid carries them; else each is computed.
  void add_tables_and_steps_derivatives(double t, int order, double* out,
                                        const double* decay = nullptr) const noexcept {
    for (const Table& tab : tables_) {
      out[0] += tab(t);
      if (order >= 1) out[1] += tab.slope(t);
    }
    for (std::size_t i = 0; i < shapes_.size(); ++i) shapes_[i].add_derivatives(t, order, out, decay ? decay + i : nullptr);
  }

  /// out[k] += d^k/dt^k of amplitude sin(theta(t)), theta' = omega, k = 0..order, from
  /// sin_theta and cos_theta: amplitude omega^k sin(theta + k pi/2) cycles through s, c, -s, -c.
  static void add_sine_derivatives(double amplitude, double omega, double sin_theta, double cos_theta, int order,
                                   double* out) noexcept {
    const double cycle[4] = {sin_theta, cos_theta, -sin_theta, -cos_theta};
    double scale = amplitude;
    for (int k = 0; k <= order; ++k) {
      out[k] += scale * cycle[k & 3];
      scale *= omega;
    }
  }

  double constant() const noexcept { return constant_; }
  const std::vector<Sine>& sines() const noexcept { return sines_; }
  const std::vector<Table>& tables() const noexcept { return tables_; }
  const std::vector<Step>& steps() const noexcept { return steps_; }

  /// The same signal (every term equal): runs whose signals are the same share one grid in the
  /// batch's lane loops.
  bool operator==(const Signal& o) const noexcept {
    auto same_sine = [](const Sine& a, const Sine& b) {
      return a.amplitude == b.amplitude && a.omega == b.omega && a.phase == b.phase;
    };
    auto same_step = [](const Step& a, const Step& b) {
      return a.time == b.time && a.height == b.height && a.omega == b.omega && a.order == b.order;
    };
    auto same_table = [](const Table& a, const Table& b) { return a.t() == b.t() && a.values() == b.values(); };
    return constant_ == o.constant_ && std::equal(sines_.begin(), sines_.end(), o.sines_.begin(), o.sines_.end(), same_sine) &&
           std::equal(tables_.begin(), tables_.end(), o.tables_.begin(), o.tables_.end(), same_table) &&
           std::equal(steps_.begin(), steps_.end(), o.steps_.begin(), o.steps_.end(), same_step);
  }
  bool operator!=(const Signal& o) const noexcept { return !(*this == o); }

 private:
  double constant_ = 0.0;
  std::vector<Sine> sines_;
  std::vector<Table> tables_;
  std::vector<Step> steps_;
  std::vector<StepShape> shapes_;  // steps_ in closed form
};

/// Signals sampled on the half-step grid of a fixed-step RK4 loop, t_j = (j / 2) dt for even j
/// and (j / 2) dt + dt / 2 for odd j (the stage times t_i, t_i + dt/2, t_{i+1} of step i, computed
/// as the loops compute them). A point's values depend on the point alone, never on the reads
/// before it (`advance`): a loop may read at its stages, its samples or its records and gets the
/// same values. A sine's phase is carried from one grid point to the next by a rotation (four
/// multiplications instead of a call of sin) and anchored on std::sin / std::cos at every multiple
/// of `anchor_every`, so the values agree with direct evaluation to rounding: that of at most
/// `anchor_every` rotations and that of the argument omega t + phase (which direct evaluation
/// makes too), a few ulps of amplitude * max(1, |omega| t) -- the bound
/// tests/cpp/test_signal_grid.cpp and tests/test_fast_path.py check. A shaped step's decay
/// e^-omega (t - time) is the exact value (std::exp) at its anchor -- the last multiple of
/// `decay_anchor_every` at or before the point, or the step's first point if later -- times the
/// power e^-omega k dt / 2 for the k points since, computed once (and shared by the steps of one
/// omega): one multiplication a point, with no chain of them, and so within a few ulps of direct
/// evaluation (and of the rounding of t - time, which direct evaluation makes too) times omega^k
/// for its k-th derivative.
/// Tables are evaluated directly at t_j. A grid of piecewise-constant signals (constants and
/// raw steps only) tells where nothing changes (`unchanged_until`, `changes_between`), so a reader
/// can skip it.
/// Construction may allocate; `seek` and the getters do not.
class SignalGrid {
 public:
  static constexpr long anchor_every = 32;         // a sine's exact values: every 32 points
  static constexpr long decay_anchor_every = 256;  // a decay's (each point one product: no chain)

  SignalGrid(const std::vector<Signal>& signals, double dt) : signals_(signals), dt_(dt), half_(0.5 * dt) {
    for (std::size_t c = 0; c < signals.size(); ++c) {
      Channel ch;
      ch.constant = signals[c].constant();
      ch.first = static_cast<int>(osc_.size());
      for (const Sine& s : signals[c].sines()) {
        Oscillator o;
        o.amplitude = s.amplitude;
        o.omega = s.omega;
        o.phase = s.phase;
        o.rot_sin = std::sin(s.omega * half_);
        o.rot_cos = std::cos(s.omega * half_);
        osc_.push_back(o);
      }
      ch.last = static_cast<int>(osc_.size());
      ch.direct = !signals[c].tables().empty() || !signals[c].steps().empty();
      ch.first_decay = decays_.size();
      for (const Step& st : signals[c].steps()) {
        Decay d;
        d.time = st.time;
        d.omega = st.order > 0 ? st.omega : 0.0;
        d.first = first_point_at(st.time);
        d.powers = powers_.size();
        for (const Decay& e : decays_)  // steps of one shaper share their powers
          if (e.omega == d.omega) d.powers = e.powers;
        if (d.powers == powers_.size())
          for (long k = 0; k < decay_anchor_every; ++k)
            powers_.push_back(std::exp(-d.omega * (static_cast<double>(k) * half_)));
        decays_.push_back(d);
      }
      channels_.push_back(ch);
      piecewise_constant_ = piecewise_constant_ && signals[c].piecewise_constant();
      for (const Step& st : signals[c].steps()) switches_.push_back(st.time);
    }
    std::sort(switches_.begin(), switches_.end());
    decay_values_.resize(decays_.size());
    j_ = -1;
    seek(0);  // anchored: point 0 does not follow -1 by a rotation
  }

  /// Whether some value or derivative may differ between grid points `from` and `to`: always,
  /// except for a grid of piecewise-constant signals moving forward past no step time
  /// (a step at s is on for t >= s, so nothing changes unless t_from < s <= t_to).
  bool changes_between(long from, long to) const noexcept {
    return !piecewise_constant_ || from < 0 || to < from || to > unchanged_until(from);
  }
  /// The last grid point k >= j (j >= 0) with nothing changed from j to k: for a grid of
  /// piecewise-constant signals, the point before the first one at or after the next step time
  /// (a very large point if no step comes), else j itself.
  long unchanged_until(long j) const noexcept {
    if (!piecewise_constant_) return j;
    const auto next = std::upper_bound(switches_.begin(), switches_.end(), time_of(j));
    return next == switches_.end() ? kNever : first_point_at(*next) - 1;
  }
  static constexpr long kNever = static_cast<long>(1e15);  // a grid point no loop reaches

  std::size_t size() const noexcept { return channels_.size(); }
  /// Whether every signal is constant between its raw steps (changes_between can say no).
  bool piecewise_constant() const noexcept { return piecewise_constant_; }
  double time() const noexcept { return t_; }
  /// The carried decays e^-omega (t - time) of channel c's steps at the current point (steps()
  /// order; entries of steps not yet begun unused).
  const double* decays(std::size_t c) const noexcept { return decay_values_.data() + channels_[c].first_decay; }
  /// The index q of channel c's first step among every channel's (seek_block's decays).
  std::size_t first_decay(std::size_t c) const noexcept { return channels_[c].first_decay; }
  const Signal& signal(std::size_t c) const noexcept { return signals_[c]; }

  /// Moves to grid point j (see `advance`: the values at j are the same whatever was read before).
  void seek(long j) noexcept {
    if (j == j_) return;
    if (j == j_ + 1) {  // the next point (a loop's stages in order): each term one point on
      const double t = time_of(j);
      for (Oscillator& o : osc_) walk(o, j);
      for (std::size_t i = 0; i < decays_.size(); ++i) decay_values_[i] = decay_at(decays_[i], j);
      t_ = t;
      j_ = j;
      return;
    }
    double t;
    advance(j, 1, 1, &t, nullptr);
  }

  /// Moves through grid points j, j + stride, ..., j + (n - 1) stride as n calls of seek do,
  /// writing each one's time to times[p] and the decays of every step (first_decay's order) to
  /// decays[q * n + p].
  void seek_block(long j, long n, long stride, double* times, double* decays) noexcept {
    advance(j, n, stride, times, decays);
  }
  /// The number of steps of every channel (the entries decays and seek_block give).
  std::size_t decay_count() const noexcept { return decays_.size(); }

  /// Value of channel c at the current grid point (its terms summed here, not in `seek`, so a
  /// grid read only through `derivatives` never evaluates them twice; the steps' decays are the
  /// carried ones, as in `derivatives`).
  double value(std::size_t c) const noexcept {
    const Channel& ch = channels_[c];
    double v = ch.constant;
    for (int k = ch.first; k < ch.last; ++k) {
      const Oscillator& o = osc_[static_cast<std::size_t>(k)];
      v += o.amplitude * o.sin;
    }
    return ch.direct ? v + signals_[c].tables_and_steps(t_, decay_values_.data() + ch.first_decay) : v;
  }

  /// out[k] = k-th derivative of channel c at the current grid point, k = 0..order (see
  /// Signal::derivatives).
  void derivatives(std::size_t c, int order, double* out) const noexcept {
    const Channel& ch = channels_[c];
    for (int k = 0; k <= order; ++k) out[k] = 0.0;
    out[0] = ch.constant;
    if (ch.direct) signals_[c].add_tables_and_steps_derivatives(t_, order, out, decay_values_.data() + ch.first_decay);
    for (int k = ch.first; k < ch.last; ++k) {
      const Oscillator& o = osc_[static_cast<std::size_t>(k)];
      Signal::add_sine_derivatives(o.amplitude, o.omega, o.sin, o.cos, order, out);
    }
  }

 private:
  struct Oscillator {
    double amplitude = 0.0, omega = 0.0, phase = 0.0;
    double rot_sin = 0.0, rot_cos = 1.0;  // rotation by omega dt / 2
    double sin = 0.0, cos = 1.0;          // of the phase at the current point
  };
  struct Channel {
    double constant = 0.0;
    int first = 0, last = 0;      // its oscillators
    bool direct = false;          // has tables or steps
    std::size_t first_decay = 0;  // its steps' entries of decays_
  };
  struct Decay {  // of one step: e^-omega (t - time) from t = time on (omega = 0 for a raw step)
    double time = 0.0, omega = 0.0;
    long first = 0;           // the first grid point at or after `time`
    std::size_t powers = 0;   // its e^-omega k dt / 2, k = 0 .. decay_anchor_every - 1, in powers_
    long anchor = -1;         // the point of the last exact value (-1: none yet)
    double anchor_value = 1.0;
  };
  double time_of(long j) const noexcept {  // j >= 0
    const auto u = static_cast<unsigned long>(j);
    const double t = static_cast<double>(u / 2) * dt_;
    return (u % 2 == 0) ? t : t + half_;
  }
  /// The last multiple of `every` (anchor_every unless said) at or before point (>= 0).
  template <long every = anchor_every>
  static long anchor_of(long point) noexcept {
    return point - static_cast<long>(static_cast<unsigned long>(point) % every);
  }
  static bool anchored(long point) noexcept { return anchor_of(point) == point; }
  /// Sine o from point - 1 to `point`: one rotation, or anchored on its exact value.
  void walk(Oscillator& o, long point) const noexcept {
    if (!anchored(point)) {
      const double s = o.sin * o.rot_cos + o.cos * o.rot_sin;
      const double c = o.cos * o.rot_cos - o.sin * o.rot_sin;
      o.sin = s;
      o.cos = c;
    } else {
      const double theta = o.omega * time_of(point) + o.phase;
      o.sin = std::sin(theta);
      o.cos = std::cos(theta);
    }
  }
  /// The first grid point j >= 0 with time_of(j) >= t.
  long first_point_at(double t) const noexcept {
    if (!(t > 0.0)) return 0;
    const double guess = std::ceil(t / half_);
    if (!(guess < static_cast<double>(kNever))) return kNever;
    long j = static_cast<long>(guess);
    while (j > 0 && time_of(j - 1) >= t) --j;
    while (time_of(j) < t) ++j;
    return j;
  }
  /// Decay d at `point`: from its first point on, the exact value at the anchor a (the last
  /// multiple of decay_anchor_every at or before the point, or the first point if later) times the
  /// power e^-omega (point - a) dt / 2; before it, 1 (not read: the step has not begun).
  double decay_at(Decay& d, long point) const noexcept {
    if (point < d.first) return 1.0;
    const long a = std::max(d.first, anchor_of<decay_anchor_every>(point));
    if (a != d.anchor) {
      d.anchor = a;
      d.anchor_value = std::exp(-d.omega * (time_of(a) - d.time));
    }
    return d.anchor_value * powers_[d.powers + static_cast<std::size_t>(point - a)];
  }
  /// To points j, j + stride, ..., j + (n - 1) stride (n, stride >= 1; point j may be the
  /// current one). The sines walk every grid point on the way: one rotation from the point before,
  /// anchored on the exact value at a multiple of anchor_every; the walk starts at the current
  /// point if it lies between the last multiple of anchor_every at or before j and j, else at that
  /// multiple. The decays are decay_at's (a function of the point; a block's points of one segment
  /// between anchors share the anchor's value). So a point's values are a function of the point
  /// alone, never of the reads before it: a jump, a stride or a read backwards gives what reading
  /// every point in order gives, to the bit, and a read costs at most anchor_every - 1 rotations
  /// and one anchoring per term. The times of the points asked for are written to `times`, with
  /// `decays` their decays of every step too (q * n + p). Out of line: a loop reads the next
  /// point (seek's own path) or a block.
  PI_ROBUST_NOINLINE void advance(long j, long n, long stride, double* times, double* decays) noexcept {
    const long from = j_;
    const long base = anchor_of(j);
    const long start = (from >= base && from <= j) ? from + 1 : base;  // the first point evaluated
    const long last = j + (n - 1) * stride;
    for (long p = 0; p < n; ++p) times[p] = time_of(j + p * stride);
    for (Oscillator& o : osc_)
      for (long point = start; point <= last; ++point) walk(o, point);
    for (std::size_t i = 0; i < decays_.size(); ++i) {
      Decay d = decays_[i];  // a local: the stores into `decays` do not make it reload
      double v;
      if (!decays) {
        v = decay_at(d, last);
      } else {  // a segment (the points up to the next anchor) at a time
        double* out = decays + static_cast<long>(i) * n;
        for (long p = 0; p < n;) {
          const long point = j + p * stride;
          out[p] = decay_at(d, point);
          if (point < d.first) {  // not begun
            ++p;
            continue;
          }
          const long left = anchor_of<decay_anchor_every>(point) + decay_anchor_every - point;  // to the next anchor
          const long count = std::min(n - p, stride == 1 ? left : (left + stride - 1) / stride);
          const double e = d.anchor_value;
          const double* power = powers_.data() + d.powers + (point - d.anchor);
          for (long q = 1; q < count; ++q) out[p + q] = e * power[q * stride];
          p += count;
        }
        v = out[n - 1];
      }
      decays_[i] = d;
      decay_values_[i] = v;
    }
    t_ = times[n - 1];
    j_ = last;
  }
  const std::vector<Signal>& signals_;
  double dt_, half_;
  std::vector<Oscillator> osc_;
  std::vector<Channel> channels_;
  std::vector<Decay> decays_;   // of every step of every channel, in channel then step order
  std::vector<double> decay_values_;  // their e^-omega (t - time) at the current point
  std::vector<double> powers_;        // each one's e^-omega k dt / 2 (Decay::powers)
  std::vector<double> switches_;      // every step time, sorted
  bool piecewise_constant_ = true;
  long j_ = 0;
  double t_ = 0.0;
};

}  // namespace pi_robust
