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
/// as the loops compute them), visited in order. A sine's phase is carried from one grid point
/// to the next by a rotation (four multiplications instead of a call of sin) and re-anchored on
/// std::sin / std::cos every `anchor_every` points, so the values agree with direct evaluation
/// to rounding: that of at most `anchor_every` rotations and that of the argument omega t + phase
/// (which direct evaluation makes too), a few ulps of amplitude * max(1, |omega| t) -- the bound
/// tests/cpp/test_signal_grid.cpp and tests/test_fast_path.py check. A shaped step's decay
/// e^-omega (t - time) is carried the same way (one multiplication a point, re-anchored on
/// std::exp), and so agrees with direct evaluation to a few ulps of its height times omega^k.
/// Tables are evaluated directly at t_j. A grid of piecewise-constant signals (constants and
/// raw steps only) tells where nothing changes (`changes_between`), so a reader can skip it.
/// Construction may allocate; `seek` and the getters do not.
class SignalGrid {
 public:
  static constexpr long anchor_every = 32;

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
        d.rot = std::exp(-d.omega * half_);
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
    if (!piecewise_constant_ || from < 0 || to < from) return true;
    const auto next = std::upper_bound(switches_.begin(), switches_.end(), time_of(from));
    return next != switches_.end() && *next <= time_of(to);
  }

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

  /// Moves to grid point j: one rotation from the previous point, else an exact anchoring.
  void seek(long j) noexcept {
    double t;
    if (j != j_) advance(j, 1, &t, nullptr);
  }

  /// Moves through grid points j, j + 1, ..., j + n - 1 as n calls of seek do, writing each
  /// point's time to times[p] and the decays of every step (first_decay's order) to
  /// decays[q * n + p].
  void seek_block(long j, long n, double* times, double* decays) noexcept { advance(j, n, times, decays); }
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
    double rot = 1.0;  // e^-omega dt / 2
    bool on = false;   // t >= time at the current point
  };
  double time_of(long j) const noexcept {  // j >= 0
    const auto u = static_cast<unsigned long>(j);
    const double t = static_cast<double>(u / 2) * dt_;
    return (u % 2 == 0) ? t : t + half_;
  }
  /// Through points j .. j + n - 1 (n >= 1; point j may be the current one, which then stays as
  /// it is), as n calls of seek: a point one past the previous one is carried by one rotation
  /// unless it is a multiple of anchor_every, any other anchored on the exact value; each term
  /// carried by its own loop. The points' times are written to `times`, with `decays` the
  /// decays of every step at every point too (seek_block).
  void advance(long j, long n, double* times, double* decays) noexcept {
    const long from = j_;
    const auto carried = [&](long p) {
      return (p > 0 || j == from + 1) && static_cast<unsigned long>(j + p) % anchor_every != 0;
    };
    const bool stays = j == from;  // point j is the current one
    for (long p = 0; p < n; ++p) times[p] = p == 0 && stays ? t_ : time_of(j + p);
    for (Oscillator& o : osc_)
      for (long p = stays ? 1 : 0; p < n; ++p) {
        if (carried(p)) {
          const double s = o.sin * o.rot_cos + o.cos * o.rot_sin;
          const double c = o.cos * o.rot_cos - o.sin * o.rot_sin;
          o.sin = s;
          o.cos = c;
        } else {
          const double theta = o.omega * times[p] + o.phase;
          o.sin = std::sin(theta);
          o.cos = std::cos(theta);
        }
      }
    for (std::size_t i = 0; i < decays_.size(); ++i) {
      Decay& d = decays_[i];
      const double rot = d.rot, begin = d.time, omega = d.omega;
      double v = decay_values_[i];
      bool on = d.on;
      double* out = decays ? decays + static_cast<long>(i) * n : nullptr;
      if (stays && out) out[0] = v;
      for (long p = stays ? 1 : 0; p < n; ++p) {
        if (on && carried(p)) {
          v *= rot;
        } else {
          on = times[p] >= begin;
          if (on) v = std::exp(-omega * (times[p] - begin));
        }
        if (out) out[p] = v;
      }
      d.on = on;
      decay_values_[i] = v;
    }
    t_ = times[n - 1];
    j_ = j + n - 1;
  }
  const std::vector<Signal>& signals_;
  double dt_, half_;
  std::vector<Oscillator> osc_;
  std::vector<Channel> channels_;
  std::vector<Decay> decays_;   // of every step of every channel, in channel then step order
  std::vector<double> decay_values_;  // their e^-omega (t - time) at the current point
  std::vector<double> switches_;      // every step time, sorted
  bool piecewise_constant_ = true;
  long j_ = 0;
  double t_ = 0.0;
};

}  // namespace pi_robust
