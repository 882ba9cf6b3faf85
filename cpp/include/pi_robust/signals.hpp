#pragma once
// Disturbance and reference signals: per channel a constant, a sum of sines and a sum of
// tabulated signals (linear interpolation, end values held), so measured profiles can be
// replayed. Construction validates and may allocate; evaluation does neither.

#include <algorithm>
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

/// constant + sum of sines + sum of tables.
class Signal {
 public:
  Signal() = default;
  explicit Signal(double constant, std::vector<Sine> sines = {}, std::vector<Table> tables = {})
      : constant_(constant), sines_(std::move(sines)), tables_(std::move(tables)) {
    if (!std::isfinite(constant_)) throw std::invalid_argument("Signal: constant must be finite");
    for (const Sine& s : sines_)
      if (!std::isfinite(s.amplitude) || !std::isfinite(s.omega) || !std::isfinite(s.phase))
        throw std::invalid_argument("Signal: sine amplitude, omega and phase must be finite");
  }

  double operator()(double t) const noexcept {
    double value = constant_;
    for (const Sine& s : sines_) value += s.amplitude * std::sin(s.omega * t + s.phase);
    for (const Table& tab : tables_) value += tab(t);
    return value;
  }

  double constant() const noexcept { return constant_; }
  const std::vector<Sine>& sines() const noexcept { return sines_; }
  const std::vector<Table>& tables() const noexcept { return tables_; }

 private:
  double constant_ = 0.0;
  std::vector<Sine> sines_;
  std::vector<Table> tables_;
};

}  // namespace pi_robust
