#pragma once
// The batch (batch.hpp's simulate_batch, with its lane loops) of one model type and observer kind
// behind the interface of erased.hpp: a batch library (one per model and observer kind, built
// by pi_robust.codegen when a batch first needs it: a generated model's, or the built-in
// ThreeMassChain's, codegen.builtin_batch) instantiates run_batch, and _core's bindings call it.

#include "erased.hpp"

#include <pi_robust/batch.hpp>

namespace pi_robust::erased {

/// One run of a batch with erased plant and controller (batch.hpp's BatchRun).
struct BatchRunSpec {
  const AnyModel* plant = nullptr;
  const AnyController* controller = nullptr;
  std::vector<Signal> disturbance, reference;
  Vector x0, z0;
  SimulationOptions options;
  std::vector<PlantChangeSpec> changes;
};

/// batch.hpp's RunSummary with dynamic vectors, and the run's log (with its outputs) if kept.
struct BatchSummary {
  bool diverged = false;
  double failure_time = 0.0;
  long steps = 0;
  std::string message, error;
  Vector max_abs_tracking_error, rms_tracking_error, final_tracking_error, max_abs_input;
  int lane_width = 1;
  double alarm_time = 0.0;
  int alarm_channel = -1;
  long alarm_samples = 0;
  Vector peak_statistic, residual_sum, residual_sum_squares, residual_count;
  bool has_log = false;
  LoopResult log;
};

/// What a batch library offers: `run` for its observer kind(s); throws std::invalid_argument for
/// bad arguments (naming the run).
struct BatchLibrary {
  int abi_version = kAbiVersion;
  std::vector<BatchSummary> (*run)(const std::string& kind, const std::vector<BatchRunSpec>& runs,
                                   const BatchOptions& options) = nullptr;
};

template <class M, class Observers>
std::vector<BatchSummary> run_batch(const std::vector<BatchRunSpec>& specs, const BatchOptions& options) {
  using C = IoLinearizingController<M, Observers>;
  using Run = BatchRun<M, Observers>;
  std::vector<Run> runs;
  runs.reserve(specs.size());
  for (std::size_t i = 0; i < specs.size(); ++i) {
    const BatchRunSpec& s = specs[i];
    const std::string at = "[" + std::to_string(i) + "]";
    std::vector<PlantChange<M>> changes;
    for (const auto& ch : s.changes)
      changes.push_back(PlantChange<M>{ch.time, typed_model<M>(*ch.plant, ("plant_changes" + at).c_str())});
    runs.push_back(Run{typed_model<M>(*s.plant, ("plants" + at).c_str()),
                       typed_controller<C>(*s.controller, ("controllers" + at).c_str()), s.disturbance, s.reference,
                       sized<typename M::State>(s.x0, ("x0" + at).c_str()),
                       sized<typename C::ObserverState>(s.z0, ("z0" + at).c_str()), s.options, std::move(changes)});
  }
  std::vector<RunSummary<M>> out = simulate_batch(runs, options);
  std::vector<BatchSummary> result(out.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    RunSummary<M>& s = out[i];
    BatchSummary& r = result[i];
    r.diverged = s.diverged;
    r.failure_time = s.failure_time;
    r.steps = s.steps;
    r.message = std::move(s.message);
    r.error = std::move(s.error);
    r.max_abs_tracking_error = s.max_abs_tracking_error;
    r.rms_tracking_error = s.rms_tracking_error;
    r.final_tracking_error = s.final_tracking_error;
    r.max_abs_input = s.max_abs_input;
    r.lane_width = s.lane_width;
    r.alarm_time = s.alarm_time;
    r.alarm_channel = s.alarm_channel;
    r.alarm_samples = s.alarm_samples;
    r.peak_statistic = s.peak_statistic;
    r.residual_sum = s.residual_sum;
    r.residual_sum_squares = s.residual_sum_squares;
    r.residual_count = s.residual_count;
    if (options.keep_logs) {
      r.has_log = true;
      r.log.output = outputs_of(runs[i].plant, s.log.x);
      r.log.log = std::move(s.log);
    }
  }
  return result;
}

}  // namespace pi_robust::erased

/// The built-in model's batch library as two translation units (pi_robust.codegen.builtin_batch:
/// two compilers at once, or one after the other): the first (its entry, the runs alone, the
/// 8-wide lane loops) declares what the second instantiates (the 2- and 4-wide lane loops).
#define PI_ROBUST_ERASED_LANES_SIGNATURE(M, Obs, W)                                                       \
  void pi_robust::detail::run_in_lanes<M, Obs, W>(const std::vector<pi_robust::BatchRun<M, Obs>>&,          \
                                                  const std::vector<std::size_t>&, const pi_robust::BatchOptions&, \
                                                  std::vector<pi_robust::RunSummary<M>>&)
#define PI_ROBUST_ERASED_EXTERN_NARROW_LANES(M, Obs)       \
  extern template PI_ROBUST_ERASED_LANES_SIGNATURE(M, Obs, 2); \
  extern template PI_ROBUST_ERASED_LANES_SIGNATURE(M, Obs, 4);
#define PI_ROBUST_ERASED_NARROW_LANES_UNIT(M, Obs)  \
  template PI_ROBUST_ERASED_LANES_SIGNATURE(M, Obs, 2); \
  template PI_ROBUST_ERASED_LANES_SIGNATURE(M, Obs, 4);
