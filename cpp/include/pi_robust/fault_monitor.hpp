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
// with e_k = (r_k - mean) / scale. An alarm is raised at a sample where S_k exceeds the channel's
// threshold. The thresholds come from pi_robust.fdi.Detector.calibrate (fault-free runs, a stated
// false-alarm rate). Fixed sizes and no heap: the monitor runs inside IoLinearizingController::step.

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace pi_robust {

/// The change detectors of the monitor.
enum class DetectorKind : int { kThreshold = 0, kCusum = 1, kGlr = 2 };

/// The longest GLR window (samples) the fixed-size monitor holds.
inline constexpr int kMaxGlrWindow = 128;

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
    for (ChannelDetector& c : channels_) c.reset();
    statistic_.setZero();
    peak_.setZero();
    sum_.setZero();
    sum_squares_.setZero();
    count_.setZero();
    samples_ = 0;
    alarm_sample_ = -1;
    alarm_channel_ = -1;
    alarm_samples_ = 0;
  }

  /// One sample of the residuals. Returns whether some watched channel's statistic exceeds its
  /// threshold at this sample. A non-finite residual entry leaves its channel's detector as it
  /// was (a missing sample is no evidence).
  bool update(const Vector& r) noexcept {
    const long k = samples_++;
    if (!enabled_ || k < settings_.start_sample) return false;
    bool alarm = false;
    double worst = 0.0;
    int worst_channel = -1;
    for (int i = 0; i < N; ++i) {
      if (!std::isfinite(r(i))) continue;
      sum_(i) += r(i);
      sum_squares_(i) += r(i) * r(i);
      count_(i) += 1.0;
      const double e = (r(i) - settings_.mean(i)) * inv_scale_(i);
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
  /// The largest statistic of each channel since reset (what calibration reads).
  const Vector& peak_statistic() const noexcept { return peak_; }
  /// Sums of the watched (finite, from start_sample on) raw residual samples, of their squares,
  /// and their count, per channel: the fault-free mean and spread for calibration.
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
  Settings settings_;
  Vector inv_scale_ = Vector::Ones();
  std::array<ChannelDetector, static_cast<std::size_t>(N)> channels_{};
  Vector statistic_ = Vector::Zero(), peak_ = Vector::Zero();
  Vector sum_ = Vector::Zero(), sum_squares_ = Vector::Zero(), count_ = Vector::Zero();
  long samples_ = 0, alarm_sample_ = -1, alarm_samples_ = 0;
  int alarm_channel_ = -1;
  bool enabled_ = false;
};

}  // namespace pi_robust

namespace pi_robust {

/// The statistics of a recorded residual sequence, offline (rows: channels, columns: samples),
/// computed by the same arithmetic as FaultMonitor::update, so that an alarm found here from a
/// log is the alarm the monitor raises online from the same samples. Columns before
/// `start_sample` are 0 (not watched). Not on the per-step path: allocates; throws
/// std::invalid_argument for mismatched sizes or invalid settings.
inline Eigen::MatrixXd monitor_statistics(const Eigen::MatrixXd& residuals, const Eigen::VectorXd& mean,
                                          const Eigen::VectorXd& scale, DetectorKind kind, double drift, int window,
                                          long start_sample) {
  const Eigen::Index n = residuals.rows();
  if (mean.size() != n || scale.size() != n)
    throw std::invalid_argument("mean and scale must have one entry per residual channel (" + std::to_string(n) + ")");
  MonitorSettings<1> probe;
  probe.kind = kind;
  probe.drift = drift;
  probe.window = window;
  probe.start_sample = start_sample;
  check_monitor_settings(probe);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, residuals.cols());
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!(scale(i) > 0.0) || !std::isfinite(scale(i)) || !std::isfinite(mean(i)))
      throw std::invalid_argument("scale must be finite and > 0 and mean finite (channel " + std::to_string(i) + ")");
    ChannelDetector c;
    const double inv = 1.0 / scale(i);
    double s = 0.0;
    for (Eigen::Index k = start_sample; k < residuals.cols(); ++k) {
      const double r = residuals(i, k);
      if (std::isfinite(r)) s = c.update((r - mean(i)) * inv, kind, drift, window);
      out(i, k) = s;
    }
  }
  return out;
}

}  // namespace pi_robust
