#pragma once
// The fault monitor (the outlook of the paper's section 5, made real): residuals from the
// PI-observers' estimates -- the disturbance estimates in original coordinates (section 4.2)
// and the output innovations y_i - y^_i -- normalized by their fault-free mean and spread, and
// a change detector per residual channel:
//
//   threshold  S_k = |e_k|
//   CUSUM      g+_k = max(0, g+_{k-1} + e_k - nu), g-_k = max(0, g-_{k-1} - e_k - nu), S_k = max(g+, g-)
//   GLR        S_k = max_{1 <= n <= W} (e_{k-n+1} + ... + e_k)^2 / (2 n)   (a mean change of unknown
//              size and onset within the last W samples, unit variance)
//
// with e_k = (f_k - mean) / scale and f_k the residual r_k after the channel's notch stage. An alarm is raised at a sample where S_k exceeds the channel's
// threshold. The thresholds come from pi_robust.fdi.Detector.calibrate (fault-free runs, a stated
// false-alarm rate). Fixed sizes and no heap: the monitor runs inside IoLinearizingController::step.
// It watches from start_sample on (the loop's settling); a restart (a new set-point, restart())
// starts that window over.
//
// The notch stage removes the disturbances one knows about, sinusoids of declared frequencies
// omega (pi_robust.fdi.Detector's disturbance_frequencies), from each residual before its
// statistic: per declared frequency one second-order section, the matched z-transform of the
// analog notch (s^2 + omega^2) / (s^2 + (omega / Q) s + omega^2) -- zeros e^(+-j omega T) on the
// unit circle, poles e^(p T) for the analog poles p -- scaled to unit gain at DC:
//
//   H(z) = g (1 - 2 cos(theta) z^-1 + z^-2) / (1 + a1 z^-1 + a2 z^-2),   theta = omega T,
//   g = (1 + a1 + a2) / (2 - 2 cos(theta)),
//
// a cascade of them per channel (direct form II transposed). The stage starts with the detector,
// at start_sample: at the channel's first watched (finite) sample r its sections are set to their
// steady state for a constant input r (so f = r there), which keeps the loop's start-up
// transient, orders of magnitude above the residuals' steady spread, out of the notches' memory.
// With no section f_k = r_k exactly.
//
// Or a baseline learned in the run (baseline_samples > 0; the issue-25 design measured in
// bench/fdi_baseline.py): the declared frequencies are then not notched but modelled. From
// start_sample on, for baseline_samples samples, each channel fits by least squares
//
//   r_n ~ c_0 + sum_j (a_j sin(theta_j n) + b_j cos(theta_j n)),   n = k - start_sample,
//
// (a Givens-updated triangular factor, so the residual sum of squares accumulates stably), then
// freezes it; from there on e_k = (r_k - fit_k) / spread, spread the fit's residual root mean
// square over the window (mean and scale are not used). While it learns the channel's statistic
// stays 0. A fault that starts during the learning is part of the baseline.
//
// With a memory M > 0 samples (baseline_memory) the baseline keeps adapting instead: the same
// terms fitted by exponentially weighted least squares, weights lambda^age, lambda = e^(-1/M)
// (the factor scaled by sqrt(lambda) before each new row), and e_k is the a-priori residual --
// r_k against the fit of the samples before it -- over the root of its own exponentially
// weighted mean square before k; baseline_samples is then the warm-up before it is watched.

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace pi_robust {

/// The change detectors of the monitor.
enum class DetectorKind : int { kThreshold = 0, kCusum = 1, kGlr = 2 };

/// The longest GLR window (samples) the fixed-size monitor holds.
inline constexpr int kMaxGlrWindow = 128;

/// The most notch sections (declared disturbance frequencies) of one residual channel.
inline constexpr int kMaxNotches = 8;

/// One notch section, H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2).
struct NotchSection {
  double b0 = 1.0, b1 = 0.0, b2 = 0.0, a1 = 0.0, a2 = 0.0;
};

/// The section of the notch at theta = omega T radians per sample (0 < theta < pi) with quality
/// Q > 0 (the analog notch's -3 dB width is omega / Q): see the header comment. No checks.
inline NotchSection notch_section(double theta, double quality) noexcept {
  // the analog poles: -sigma +- j omega sqrt(1 - 1 / (4 Q^2)), real for Q <= 1/2; per sample
  const double sigma = theta / (2.0 * quality);
  const double disc = 1.0 - 1.0 / (4.0 * quality * quality);
  const double a2 = std::exp(-2.0 * sigma);
  const double a1 = disc >= 0.0 ? -2.0 * std::exp(-sigma) * std::cos(theta * std::sqrt(disc))
                                : -2.0 * std::exp(-sigma) * std::cosh(theta * std::sqrt(-disc));
  const double c = std::cos(theta);
  const double g = (1.0 + a1 + a2) / (2.0 - 2.0 * c);
  NotchSection s;
  s.b0 = g;
  s.b1 = -2.0 * c * g;
  s.b2 = g;
  s.a1 = a1;
  s.a2 = a2;
  return s;
}

/// The notch stage of one residual channel: a cascade of up to kMaxNotches sections.
class NotchCascade {
 public:
  /// Sections for the nonzero entries of theta[0 .. kMaxNotches) (radians per sample), in order.
  template <class Row>
  void configure(const Row& theta, double quality) noexcept {
    count_ = 0;
    for (int j = 0; j < kMaxNotches; ++j)
      if (theta(j) != 0.0) sections_[static_cast<std::size_t>(count_++)] = notch_section(theta(j), quality);
    reset();
  }
  /// Feeds one sample, returns the filtered one (x itself without sections). The first sample
  /// after reset sets every section to its steady state for a constant input x (unit DC gain:
  /// each section's input and output are x; direct form II transposed: s0 = (1 - b0) x,
  /// s1 = (b2 - a2) x).
  double filter(double x) noexcept {
    if (!primed_) {
      for (int j = 0; j < count_; ++j) {
        const NotchSection& c = sections_[static_cast<std::size_t>(j)];
        state_[static_cast<std::size_t>(j)] = {(1.0 - c.b0) * x, (c.b2 - c.a2) * x};
      }
      primed_ = true;
    }
    for (int j = 0; j < count_; ++j) {
      const NotchSection& c = sections_[static_cast<std::size_t>(j)];
      std::array<double, 2>& s = state_[static_cast<std::size_t>(j)];
      const double y = c.b0 * x + s[0];
      s[0] = c.b1 * x - c.a1 * y + s[1];
      s[1] = c.b2 * x - c.a2 * y;
      x = y;
    }
    return x;
  }
  void reset() noexcept {
    for (auto& s : state_) s = {0.0, 0.0};
    primed_ = false;
  }
  int sections() const noexcept { return count_; }

 private:
  std::array<NotchSection, kMaxNotches> sections_{};
  std::array<std::array<double, 2>, kMaxNotches> state_{};
  int count_ = 0;
  bool primed_ = false;
};

/// The baseline of one residual channel learned in the run (see the header comment): a level
/// and a sinusoid per declared frequency, fitted over the first `samples` samples and frozen,
/// or, with a memory, fitted with forgetting at every sample (`samples` then the warm-up).
class RunBaseline {
 public:
  static constexpr int kMaxTerms = 1 + 2 * kMaxNotches;

  /// Terms for the nonzero entries of theta[0 .. kMaxNotches) (radians per sample); `samples`
  /// the learning window (0: off).
  template <class Row>
  void configure(const Row& theta, long samples, double memory = 0.0) noexcept {
    count_ = 0;
    for (int j = 0; j < kMaxNotches; ++j)
      if (theta(j) != 0.0) theta_[static_cast<std::size_t>(count_++)] = theta(j);
    samples_ = samples;
    lambda_ = memory > 0.0 ? std::exp(-1.0 / memory) : 1.0;
    root_lambda_ = std::sqrt(lambda_);
    adaptive_ = memory > 0.0;
    reset();
  }
  bool adaptive() const noexcept { return adaptive_; }
  bool on() const noexcept { return samples_ > 0; }
  int terms() const noexcept { return 1 + 2 * count_; }
  bool learned() const noexcept { return learned_; }
  double spread() const noexcept { return spread_; }

  void reset() noexcept {
    for (auto& row : r_) row.fill(0.0);
    qy_.fill(0.0);
    coef_.fill(0.0);
    rss_ = 0.0;
    mean_square_ = 0.0;
    fed_ = 0;
    learned_ = false;
    spread_ = 0.0;
    inv_spread_ = 0.0;
  }

  /// Feeds the finite sample r at n samples after the start; returns (r - fit) / spread once the
  /// baseline is frozen, NaN while it learns (the last learning sample freezes it).
  double update(double r, long n) noexcept {
    std::array<double, kMaxTerms> phi;
    regressors(n, phi);
    const int p = terms();
    if (adaptive_) return adapt(phi, r);
    if (!learned_) {
      add_row(phi, r);
      if (++fed_ >= samples_) freeze();
      return std::numeric_limits<double>::quiet_NaN();
    }
    double fit = 0.0;
    for (int i = 0; i < p; ++i) fit += coef_[static_cast<std::size_t>(i)] * phi[static_cast<std::size_t>(i)];
    return (r - fit) * inv_spread_;
  }

 private:
  void regressors(long n, std::array<double, kMaxTerms>& phi) const noexcept {
    phi[0] = 1.0;
    const double t = static_cast<double>(n);
    for (int j = 0; j < count_; ++j) {
      const double a = theta_[static_cast<std::size_t>(j)] * t;
      phi[static_cast<std::size_t>(1 + 2 * j)] = std::sin(a);
      phi[static_cast<std::size_t>(2 + 2 * j)] = std::cos(a);
    }
  }
  // one row (phi, y) rotated into the triangular factor R (Givens): what is left of y is the
  // row's part of the residual sum of squares
  void add_row(std::array<double, kMaxTerms>& phi, double y) noexcept {
    const int p = terms();
    for (int i = 0; i < p; ++i) {
      const std::size_t ui = static_cast<std::size_t>(i);
      if (phi[ui] == 0.0) continue;
      const double h = std::hypot(r_[ui][ui], phi[ui]);
      const double c = r_[ui][ui] / h, s = phi[ui] / h;
      r_[ui][ui] = h;
      for (int j = i + 1; j < p; ++j) {
        const std::size_t uj = static_cast<std::size_t>(j);
        const double a = r_[ui][uj];
        r_[ui][uj] = c * a + s * phi[uj];
        phi[uj] = c * phi[uj] - s * a;
      }
      const double q = qy_[ui];
      qy_[ui] = c * q + s * y;
      y = c * y - s * q;
    }
    rss_ += y * y;
  }
  // the adapting baseline: the a-priori residual against the fit so far, normalized by its own
  // running spread; then the spread and the fit take the sample in (NaN during the warm-up)
  double adapt(std::array<double, kMaxTerms>& phi, double r) noexcept {
    const int p = terms();
    double out = std::numeric_limits<double>::quiet_NaN();
    if (fed_ > 0) {
      solve();
      double fit = 0.0;
      for (int i = 0; i < p; ++i) fit += coef_[static_cast<std::size_t>(i)] * phi[static_cast<std::size_t>(i)];
      const double e = r - fit;
      if (fed_ >= samples_) out = e / std::sqrt(std::max(mean_square_, std::numeric_limits<double>::min()));
      mean_square_ = lambda_ * mean_square_ + (1.0 - lambda_) * e * e;
      learned_ = fed_ >= samples_;
    }
    for (int i = 0; i < p; ++i) {
      const std::size_t ui = static_cast<std::size_t>(i);
      for (int j = i; j < p; ++j) r_[ui][static_cast<std::size_t>(j)] *= root_lambda_;
      qy_[ui] *= root_lambda_;
    }
    add_row(phi, r);
    ++fed_;
    return out;
  }
  // back substitution R c = Q^T y (a term whose pivot is zero, never excited, gets 0)
  void solve() noexcept {
    const int p = terms();
    for (int i = p - 1; i >= 0; --i) {
      const std::size_t ui = static_cast<std::size_t>(i);
      double v = qy_[ui];
      for (int j = i + 1; j < p; ++j) v -= r_[ui][static_cast<std::size_t>(j)] * coef_[static_cast<std::size_t>(j)];
      coef_[ui] = r_[ui][ui] != 0.0 ? v / r_[ui][ui] : 0.0;
    }
  }
  void freeze() noexcept {
    const int p = terms();
    solve();
    spread_ = std::sqrt(rss_ / static_cast<double>(std::max<long>(fed_ - p, 1)));
    // a channel with no spread at all while learning: any departure counts
    inv_spread_ = 1.0 / std::max(spread_, std::numeric_limits<double>::min());
    learned_ = true;
  }

  std::array<double, kMaxNotches> theta_{};
  std::array<std::array<double, kMaxTerms>, kMaxTerms> r_{};
  std::array<double, kMaxTerms> qy_{}, coef_{};
  double rss_ = 0.0, spread_ = 0.0, inv_spread_ = 0.0, mean_square_ = 0.0;
  double lambda_ = 1.0, root_lambda_ = 1.0;
  long samples_ = 0, fed_ = 0;
  int count_ = 0;
  bool learned_ = false, adaptive_ = false;
};

inline const char* detector_name(DetectorKind kind) noexcept {
  switch (kind) {
    case DetectorKind::kThreshold: return "threshold";
    case DetectorKind::kCusum: return "cusum";
    case DetectorKind::kGlr: return "glr";
  }
  return "?";
}

namespace detail {
/// 1 / (2 n) for n = 1 .. kMaxGlrWindow (GLR's normalization, multiplied rather than divided).
constexpr std::array<double, kMaxGlrWindow> half_reciprocals() {
  std::array<double, kMaxGlrWindow> r{};
  for (std::size_t n = 0; n < r.size(); ++n) r[n] = 1.0 / (2.0 * static_cast<double>(n + 1));
  return r;
}
}  // namespace detail

/// The detector of one normalized residual channel.
class ChannelDetector {
  static constexpr std::array<double, kMaxGlrWindow> kHalfReciprocal = detail::half_reciprocals();

 public:
  /// Feeds e (a normalized residual sample) and returns the statistic S after it.
  double update(double e, DetectorKind kind, double drift, int window) noexcept {
    switch (kind) {
      case DetectorKind::kThreshold:
        return std::abs(e);
      case DetectorKind::kCusum:
        up_ = std::max(0.0, up_ + e - drift);
        down_ = std::max(0.0, down_ - e - drift);
        return std::max(up_, down_);
      case DetectorKind::kGlr: {
        buffer_[static_cast<std::size_t>(head_)] = e;
        head_ = head_ + 1 == window ? 0 : head_ + 1;
        if (count_ < window) ++count_;
        // newest first: the samples before head_, then the wrapped ones from the end
        double sum = 0.0, best = 0.0;
        int n = 0;
        for (int idx = head_ - 1; idx >= 0 && n < count_; --idx, ++n) {
          sum += buffer_[static_cast<std::size_t>(idx)];
          best = std::max(best, sum * sum * kHalfReciprocal[static_cast<std::size_t>(n)]);
        }
        for (int idx = window - 1; n < count_; --idx, ++n) {
          sum += buffer_[static_cast<std::size_t>(idx)];
          best = std::max(best, sum * sum * kHalfReciprocal[static_cast<std::size_t>(n)]);
        }
        return best;
      }
    }
    return 0.0;
  }

  void reset() noexcept {
    up_ = down_ = 0.0;
    head_ = count_ = 0;
  }

 private:
  double up_ = 0.0, down_ = 0.0;
  std::array<double, kMaxGlrWindow> buffer_{};
  int head_ = 0, count_ = 0;
};

/// The settings of a monitor over N residual channels (what a design file carries).
template <int N>
struct MonitorSettings {
  using Vector = Eigen::Matrix<double, N, 1>;
  DetectorKind kind = DetectorKind::kCusum;
  Vector mean = Vector::Zero();
  Vector scale = Vector::Ones();
  Vector threshold = Vector::Constant(std::numeric_limits<double>::infinity());  ///< inf: channel not watched
  double drift = 0.5;   ///< CUSUM's nu (in units of scale)
  int window = 32;      ///< GLR's W, 1 .. kMaxGlrWindow
  long start_sample = 0;  ///< samples after reset before the monitor watches (the loop's transient)
  /// The notch stage: per channel (row) the declared frequencies in radians per sample (omega T,
  /// in (0, pi)); 0: no section. All zero: no notch stage (the residuals unfiltered).
  Eigen::Matrix<double, N, kMaxNotches> notch = Eigen::Matrix<double, N, kMaxNotches>::Zero();
  double notch_quality = 1.0;  ///< the sections' Q (> 0)
  /// > 0: the baseline learned in the run over this many samples from start_sample, with the
  /// `notch` frequencies as its sinusoids (no notch stage; mean and scale unused); 0: off.
  long baseline_samples = 0;
  /// With the baseline: > 0 its memory in samples (it keeps adapting; baseline_samples is the
  /// warm-up), 0: learned over baseline_samples and frozen.
  double baseline_memory = 0.0;
};

/// Throws std::invalid_argument, naming the setting, unless `s` is usable.
template <int N>
void check_monitor_settings(const MonitorSettings<N>& s) {
  for (int i = 0; i < N; ++i) {
    const std::string at = " (channel " + std::to_string(i) + ")";
    if (!std::isfinite(s.mean(i))) throw std::invalid_argument("monitor mean must be finite" + at);
    if (!(s.scale(i) > 0.0) || !std::isfinite(s.scale(i)))
      throw std::invalid_argument("monitor scale must be finite and > 0" + at);
    if (!(s.threshold(i) > 0.0)) throw std::invalid_argument("monitor threshold must be > 0 (inf: not watched)" + at);
  }
  if (!(s.drift >= 0.0) || !std::isfinite(s.drift)) throw std::invalid_argument("monitor drift must be finite and >= 0");
  if (s.window < 1 || s.window > kMaxGlrWindow)
    throw std::invalid_argument("monitor window must be in [1, " + std::to_string(kMaxGlrWindow) + "], got " +
                                std::to_string(s.window));
  if (s.start_sample < 0) throw std::invalid_argument("monitor start_sample must be >= 0");
  const double pi = 3.14159265358979323846;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < kMaxNotches; ++j) {
      const double th = s.notch(i, j);
      if (th != 0.0 && !(th > 0.0 && th < pi))
        throw std::invalid_argument("monitor notch frequencies must be in (0, pi) radians per sample (0: none), got " +
                                    std::to_string(th) + " (channel " + std::to_string(i) + ")");
    }
  if (!(s.notch_quality > 0.0) || !std::isfinite(s.notch_quality))
    throw std::invalid_argument("monitor notch_quality must be finite and > 0");
  if (s.baseline_samples < 0) throw std::invalid_argument("monitor baseline_samples must be >= 0 (0: off)");
  if (!(s.baseline_memory >= 0.0) || !std::isfinite(s.baseline_memory))
    throw std::invalid_argument("monitor baseline_memory must be finite and >= 0 (0: a frozen baseline)");
  if (s.baseline_samples > 0)
    for (int i = 0; i < N; ++i) {
      int terms = 1;
      for (int j = 0; j < kMaxNotches; ++j) terms += s.notch(i, j) != 0.0 ? 2 : 0;
      if (s.baseline_samples < 2L * terms)
        throw std::invalid_argument("monitor baseline_samples must be at least twice the baseline's terms (" +
                                    std::to_string(terms) + " for channel " + std::to_string(i) + "), got " +
                                    std::to_string(s.baseline_samples));
    }
}

/// The monitor of N residual channels: statistics, alarms, the first alarm latched.
template <int N>
class FaultMonitor {
 public:
  using Vector = Eigen::Matrix<double, N, 1>;
  using Settings = MonitorSettings<N>;

  /// Watches with these settings from the next reset on (checked: std::invalid_argument).
  void configure(const Settings& s) {
    check_monitor_settings(s);
    settings_ = s;
    inv_scale_ = s.scale.cwiseInverse();
    const Eigen::Matrix<double, N, kMaxNotches> none = Eigen::Matrix<double, N, kMaxNotches>::Zero();
    const bool baseline = s.baseline_samples > 0;  // the declared frequencies modelled, not notched
    for (int i = 0; i < N; ++i) {
      filters_[static_cast<std::size_t>(i)].configure((baseline ? none : s.notch).row(i), s.notch_quality);
      baselines_[static_cast<std::size_t>(i)].configure(s.notch.row(i), s.baseline_samples, s.baseline_memory);
    }
    enabled_ = true;
    reset();
  }
  void disable() noexcept {
    enabled_ = false;
    reset();
  }
  bool enabled() const noexcept { return enabled_; }
  const Settings& settings() const noexcept { return settings_; }

  void reset() noexcept {
    restart_detectors();
    watch_from_ = settings_.start_sample;
    peak_.setZero();
    sum_.setZero();
    sum_squares_.setZero();
    count_.setZero();
    samples_ = 0;
    alarm_sample_ = -1;
    alarm_channel_ = -1;
    alarm_samples_ = 0;
  }

  /// The loop's operating condition changed (a new set-point): the settling window starts over
  /// at the next sample -- the monitor watches again from start_sample samples after it, with
  /// its detectors, notch stages and baselines started afresh (the baseline learned again). What
  /// it has seen stays: the first alarm, the peaks, the residual moments, the sample count. The
  /// simulation loops call it at every step of a reference signal after the start
  /// (GridReference::change_samples); a C++ loop calls it where it commands a new set-point.
  void restart() noexcept {
    restart_detectors();
    watch_from_ = samples_ + settings_.start_sample;
  }
  /// The sample index (from reset) from which the monitor watches: start_sample, or start_sample
  /// after the last restart.
  long watch_from() const noexcept { return watch_from_; }

  /// One sample of the residuals. Returns whether some watched channel's statistic exceeds its
  /// threshold at this sample. A non-finite residual entry leaves its channel's notch stage and
  /// detector as they were (a missing sample is no evidence). The notch stage and the detectors
  /// run from start_sample on (from start_sample after the last restart).
  bool update(const Vector& r) noexcept {
    const long k = samples_++;
    if (!enabled_ || k < watch_from_) return false;
    bool alarm = false;
    double worst = 0.0;
    int worst_channel = -1;
    for (int i = 0; i < N; ++i) {
      if (!std::isfinite(r(i))) continue;
      const double f = filters_[static_cast<std::size_t>(i)].filter(r(i));
      filtered_(i) = f;
      sum_(i) += f;
      sum_squares_(i) += f * f;
      count_(i) += 1.0;
      RunBaseline& base = baselines_[static_cast<std::size_t>(i)];
      const double e = base.on() ? base.update(f, k - watch_from_) : (f - settings_.mean(i)) * inv_scale_(i);
      if (std::isnan(e)) continue;  // the baseline is still learning
      const double s = channels_[static_cast<std::size_t>(i)].update(e, settings_.kind, settings_.drift,
                                                                     settings_.window);
      statistic_(i) = s;
      peak_(i) = std::max(peak_(i), s);
      if (s > settings_.threshold(i)) {
        alarm = true;
        const double ratio = s / settings_.threshold(i);
        if (ratio > worst) {
          worst = ratio;
          worst_channel = i;
        }
      }
    }
    if (alarm) {
      ++alarm_samples_;
      if (alarm_sample_ < 0) {
        alarm_sample_ = k;
        alarm_channel_ = worst_channel;
      }
    }
    return alarm;
  }

  const Vector& statistic() const noexcept { return statistic_; }
  /// Each channel's last watched finite residual after the notch stage (the residual itself
  /// without one).
  const Vector& filtered() const noexcept { return filtered_; }
  /// The largest statistic of each channel since reset (what calibration reads).
  const Vector& peak_statistic() const noexcept { return peak_; }
  /// Sums of the watched (finite, from start_sample on) residual samples after the notch stage
  /// (the raw ones without it), of their squares, and their count, per channel: the fault-free
  /// mean and spread for calibration.
  const Vector& residual_sum() const noexcept { return sum_; }
  const Vector& residual_sum_squares() const noexcept { return sum_squares_; }
  const Vector& residual_count() const noexcept { return count_; }
  /// Samples fed since reset.
  long samples() const noexcept { return samples_; }
  /// The sample index (from reset, 0-based) of the first alarm; -1 if none.
  long alarm_sample() const noexcept { return alarm_sample_; }
  /// The channel of the first alarm (the largest statistic / threshold among the channels in
  /// alarm at that sample); -1 if none.
  int alarm_channel() const noexcept { return alarm_channel_; }
  /// Samples with some channel in alarm since reset.
  long alarm_samples() const noexcept { return alarm_samples_; }

 private:
  void restart_detectors() noexcept {
    for (ChannelDetector& c : channels_) c.reset();
    for (NotchCascade& f : filters_) f.reset();
    for (RunBaseline& b : baselines_) b.reset();
    statistic_.setZero();
    filtered_.setZero();
  }

  Settings settings_;
  Vector inv_scale_ = Vector::Ones();
  std::array<ChannelDetector, static_cast<std::size_t>(N)> channels_{};
  std::array<NotchCascade, static_cast<std::size_t>(N)> filters_{};
  std::array<RunBaseline, static_cast<std::size_t>(N)> baselines_{};
  Vector statistic_ = Vector::Zero(), peak_ = Vector::Zero(), filtered_ = Vector::Zero();
  Vector sum_ = Vector::Zero(), sum_squares_ = Vector::Zero(), count_ = Vector::Zero();
  long samples_ = 0, alarm_sample_ = -1, alarm_samples_ = 0, watch_from_ = 0;
  int alarm_channel_ = -1;
  bool enabled_ = false;
};

}  // namespace pi_robust

namespace pi_robust {

namespace detail {
/// The notch settings of an offline call checked (one row per channel, at most kMaxNotches
/// columns), padded to kMaxNotches columns; the entries are checked by the monitor's configure.
inline Eigen::Matrix<double, Eigen::Dynamic, kMaxNotches> offline_notch(const Eigen::MatrixXd& notch, Eigen::Index n) {
  Eigen::Matrix<double, Eigen::Dynamic, kMaxNotches> out =
      Eigen::Matrix<double, Eigen::Dynamic, kMaxNotches>::Zero(n, kMaxNotches);
  if (notch.size() == 0) return out;
  if (notch.rows() != n || notch.cols() > kMaxNotches)
    throw std::invalid_argument("notch must have one row per residual channel (" + std::to_string(n) + ") and at most " +
                                std::to_string(kMaxNotches) + " columns");
  out.leftCols(notch.cols()) = notch;
  return out;
}

/// Throws std::invalid_argument unless `restarts` are increasing sample indices >= 0.
inline void check_restarts(const std::vector<long>& restarts) {
  for (std::size_t j = 0; j < restarts.size(); ++j)
    if (restarts[j] < 0 || (j > 0 && restarts[j] <= restarts[j - 1]))
      throw std::invalid_argument("restarts must be increasing sample indices >= 0, got " +
                                  std::to_string(restarts[j]) + " at position " + std::to_string(j));
}

/// Channel i of a recorded residual sequence fed through its own FaultMonitor<1> (the online
/// monitor's arithmetic itself), restarted before the samples in `restarts`; after each
/// sample k, `seen(k, monitor, watched)`.
template <class Seen>
void replay_channel(const Eigen::MatrixXd& residuals, Eigen::Index i, const MonitorSettings<1>& settings,
                    const std::vector<long>& restarts, Seen&& seen) {
  FaultMonitor<1> m;
  m.configure(settings);
  Eigen::Matrix<double, 1, 1> r;
  std::size_t next = 0;
  for (Eigen::Index k = 0; k < residuals.cols(); ++k) {
    if (next < restarts.size() && restarts[next] == static_cast<long>(k)) {
      m.restart();
      ++next;
    }
    r(0) = residuals(i, k);
    m.update(r);
    seen(k, m, static_cast<long>(k) >= m.watch_from());
  }
}
}  // namespace detail

/// Which of `samples` samples the monitor watches, by its own rule (FaultMonitor::update and
/// restart, replayed): from `start_sample` on, and after a restart before sample k (`restarts`,
/// increasing) again only from k + start_sample on. What the offline statistics and the
/// calibration treat as watched. Allocates; throws std::invalid_argument for a negative
/// `samples` or `start_sample` or restarts that are not increasing indices >= 0.
inline Eigen::Array<bool, Eigen::Dynamic, 1> monitor_watched(long samples, long start_sample,
                                                              const std::vector<long>& restarts = {}) {
  if (samples < 0) throw std::invalid_argument("samples must be >= 0, got " + std::to_string(samples));
  detail::check_restarts(restarts);
  MonitorSettings<1> s;
  s.start_sample = start_sample;  // checked by configure
  Eigen::Array<bool, Eigen::Dynamic, 1> out(samples);
  const Eigen::MatrixXd missing = Eigen::MatrixXd::Constant(1, samples, std::numeric_limits<double>::quiet_NaN());
  detail::replay_channel(missing, 0, s, restarts,
                         [&](Eigen::Index k, const FaultMonitor<1>&, bool watched) { out(k) = watched; });
  return out;
}

/// The residuals after the notch stage (rows: channels, columns: samples), offline, by
/// FaultMonitor::update itself: each row through the cascade of its row of `notch` (radians per
/// sample, 0: no section) from column `start_sample` on, the monitor restarted before the
/// columns in `restarts` (increasing); a column the monitor does not watch (before
/// start_sample, within start_sample after a restart) and a non-finite entry are returned as
/// they are. Allocates; throws std::invalid_argument for mismatched sizes or invalid settings.
inline Eigen::MatrixXd monitor_filter(const Eigen::MatrixXd& residuals, const Eigen::MatrixXd& notch,
                                      double notch_quality, long start_sample,
                                      const std::vector<long>& restarts = {}) {
  const auto theta = detail::offline_notch(notch, residuals.rows());
  detail::check_restarts(restarts);
  Eigen::MatrixXd out = residuals;
  MonitorSettings<1> s;
  s.notch_quality = notch_quality;
  s.start_sample = start_sample;
  for (Eigen::Index i = 0; i < residuals.rows(); ++i) {
    s.notch = theta.row(i);
    if (!(s.notch.array() != 0.0).any()) continue;  // no section: f = r
    detail::replay_channel(residuals, i, s, restarts, [&](Eigen::Index k, const FaultMonitor<1>& m, bool watched) {
      if (watched && std::isfinite(residuals(i, k))) out(i, k) = m.filtered()(0);
    });
  }
  return out;
}

/// The statistics of a recorded residual sequence, offline (rows: channels, columns: samples),
/// computed by FaultMonitor::update itself, so that an alarm found here from a log is the alarm
/// the monitor raises online from the same samples: the notch stage (`notch`, `notch_quality`:
/// see MonitorSettings; empty: none) or the baseline learned in the run, and the detector from
/// `start_sample`, the monitor restarted before the columns in `restarts` (increasing: the
/// reference changes, GridReference::change_samples). A column the monitor does not watch holds the
/// statistic as it stands (0 before start_sample and after a restart). Not on the per-step
/// path: allocates; throws std::invalid_argument for mismatched sizes or invalid settings.
inline Eigen::MatrixXd monitor_statistics(const Eigen::MatrixXd& residuals, const Eigen::VectorXd& mean,
                                          const Eigen::VectorXd& scale, DetectorKind kind, double drift, int window,
                                          long start_sample, const Eigen::MatrixXd& notch = Eigen::MatrixXd(),
                                          double notch_quality = 1.0, long baseline_samples = 0,
                                          double baseline_memory = 0.0, const std::vector<long>& restarts = {}) {
  const Eigen::Index n = residuals.rows();
  if (mean.size() != n || scale.size() != n)
    throw std::invalid_argument("mean and scale must have one entry per residual channel (" + std::to_string(n) + ")");
  const auto theta = detail::offline_notch(notch, n);
  detail::check_restarts(restarts);
  MonitorSettings<1> s;
  s.kind = kind;
  s.drift = drift;
  s.window = window;
  s.start_sample = start_sample;
  s.notch_quality = notch_quality;
  s.baseline_samples = baseline_samples;
  s.baseline_memory = baseline_memory;
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, residuals.cols());
  for (Eigen::Index i = 0; i < n; ++i) {
    s.mean(0) = mean(i);
    s.scale(0) = scale(i);
    s.notch = theta.row(i);
    try {
      detail::replay_channel(residuals, i, s, restarts,
                             [&](Eigen::Index k, const FaultMonitor<1>& m, bool) { out(i, k) = m.statistic()(0); });
    } catch (const std::invalid_argument& e) {  // the monitor's own message, naming this channel
      std::string what = e.what();
      const auto at = what.find("channel 0");
      if (at == std::string::npos) throw;
      throw std::invalid_argument(what.replace(at, 9, "channel " + std::to_string(i)));
    }
  }
  return out;
}

}  // namespace pi_robust
