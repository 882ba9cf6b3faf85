#pragma once
// Faults injected into a simulated loop (pi_robust.faults): they act on the true plant and its
// sensors only; the controller does not know them. Each acts from its `time` on, evaluated at
// the time of every RK4 stage and of every sample (so a fault is not rounded to the step grid).
//
//   actuator bias   u_j -> u_j + value
//   actuator gain   u_j -> value * u_j          (loss of effectiveness: value < 1)
//   sensor bias     y_i -> y_i + value
//   sensor drift    y_i -> y_i + value (t - time)
//   plant change    from `time` on the loop integrates another plant of the same model type
//                   (a parameter jump: a cracked spring, a lost mass)

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace pi_robust {

enum class FaultKind : int { kActuatorBias = 0, kActuatorGain = 1, kSensorBias = 2, kSensorDrift = 3 };

/// A fault on an input or a sensor signal (FaultKind), from `time` [s] on.
struct SignalFault {
  FaultKind kind = FaultKind::kActuatorBias;
  int index = 0;       ///< the input (actuator faults) or the measured signal (sensor faults)
  double value = 0.0;  ///< the bias, the gain factor, or the drift rate [unit / s]
  double time = 0.0;   ///< onset [s]
};

/// From `time` [s] on, the loop integrates `plant` (the same model type, other parameters).
template <class Model>
struct PlantChange {
  double time = 0.0;
  Model plant;
};

namespace detail {

/// The faults of one run, as the loops apply them. Built once per run (checked there); with no
/// faults, `any()` is false and the loops take their fault-free path.
template <class Model>
class FaultedPlant {
 public:
  using Input = typename Model::Input;
  using Measurement = typename Model::Measurement;

  FaultedPlant(const Model& plant, const std::vector<PlantChange<Model>>& changes,
               const std::vector<SignalFault>& faults, double dt)
      : plant_(plant), changes_(changes), faults_(faults), tol_(1e-9 * dt) {
    for (const SignalFault& f : faults_) {
      (f.kind == FaultKind::kActuatorBias || f.kind == FaultKind::kActuatorGain ? actuator_ : sensor_) = true;
    }
  }

  bool any() const noexcept { return actuator_ || sensor_ || !changes_.empty(); }

  /// The plant integrated at time t: the last change whose time has come (changes in time order).
  const Model& at(double t) const noexcept {
    const Model* p = &plant_;
    for (const PlantChange<Model>& c : changes_) {
      if (t >= c.time - tol_) p = &c.plant;
    }
    return *p;
  }

  /// The input that reaches the plant at time t for the computed input u.
  void input(double t, const Input& u, Input& out) const noexcept {
    out = u;
    if (!actuator_) return;
    for (const SignalFault& f : faults_) {
      if (t < f.time - tol_) continue;
      if (f.kind == FaultKind::kActuatorGain) out(f.index) *= f.value;
      if (f.kind == FaultKind::kActuatorBias) out(f.index) += f.value;
    }
  }

  /// The sensor signals at time t for the true ones in y (in place).
  void sensor(double t, Measurement& y) const noexcept {
    if (!sensor_) return;
    for (const SignalFault& f : faults_) {
      if (t < f.time - tol_) continue;
      if (f.kind == FaultKind::kSensorBias) y(f.index) += f.value;
      if (f.kind == FaultKind::kSensorDrift) y(f.index) += f.value * std::max(0.0, t - f.time);
    }
  }

 private:
  const Model& plant_;
  const std::vector<PlantChange<Model>>& changes_;
  const std::vector<SignalFault>& faults_;
  double tol_;
  bool actuator_ = false, sensor_ = false;
};

/// Throws std::invalid_argument, naming the fault, unless every fault refers to an existing
/// input or measured signal, has a finite value and an onset in [0, t_final], and the plant
/// changes come in time order within the run.
template <class Model>
void check_faults(const std::vector<SignalFault>& faults, const std::vector<PlantChange<Model>>& changes,
                  double t_final) {
  for (std::size_t k = 0; k < faults.size(); ++k) {
    const SignalFault& f = faults[k];
    const std::string at = "faults[" + std::to_string(k) + "]";
    const bool actuator = f.kind == FaultKind::kActuatorBias || f.kind == FaultKind::kActuatorGain;
    const bool sensor = f.kind == FaultKind::kSensorBias || f.kind == FaultKind::kSensorDrift;
    if (!actuator && !sensor) throw std::invalid_argument(at + ": unknown fault kind");
    const int n = actuator ? Model::NU : Model::NM;
    if (f.index < 0 || f.index >= n)
      throw std::invalid_argument(at + ": " + (actuator ? "input" : "measured signal") + " index must be in [0, " +
                                  std::to_string(n) + "), got " + std::to_string(f.index));
    if (!std::isfinite(f.value)) throw std::invalid_argument(at + ": value must be finite");
    if (!(f.time >= 0.0 && f.time <= t_final))
      throw std::invalid_argument(at + ": time must be within the run [0, t_final = " + std::to_string(t_final) +
                                  "], got " + std::to_string(f.time));
  }
  for (std::size_t k = 0; k < changes.size(); ++k) {
    const double t = changes[k].time;
    if (!(t >= 0.0 && t <= t_final))
      throw std::invalid_argument("plant_changes[" + std::to_string(k) + "]: time must be within the run [0, " +
                                  std::to_string(t_final) + "], got " + std::to_string(t));
    if (k > 0 && t < changes[k - 1].time)
      throw std::invalid_argument("plant_changes must be in time order (entry " + std::to_string(k) + ")");
  }
}

}  // namespace detail
}  // namespace pi_robust
