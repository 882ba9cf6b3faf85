#pragma once
// Many closed-loop runs (Monte-Carlo robustness studies): a metrics-only run loop that computes
// per-run figures of merit online, step by step, without keeping a trajectory, and a minimal
// thread pool that runs a vector of such runs in parallel.
//
// The metrics run repeats the arithmetic of `simulate` (simulation.hpp) operation for operation:
// the same RK4 over the same right-hand side in continuous time, the same `step` / ZOH sequence
// in sampled time, the same divergence checks and messages. Its metrics therefore equal those
// computed afterwards from a `simulate` log with record_every = 1 (up to the summation order of
// the RMS), and `simulate` itself is what a run calls when its trajectory is asked for.
//
// Lanes: runs of a lane-capable model type (model.hpp) that can share a loop are stepped W at a
// time, one per SIMD lane (lane_loops.hpp); each lane computes exactly what the scalar loop
// computes for its run, so the results do not depend on the lane width either.
//
// Determinism: every run writes only its own output slot, and nothing a run computes depends on
// which thread runs it or on the other runs (lane groups are formed from the order of the runs
// alone), so the results are bit-identical whatever the thread count and the lane width.

#include <Eigen/Core>

#include <algorithm>
#include <atomic>
#include <cfloat>
#include <cmath>
#include <cstddef>
#include <exception>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "io_linearizing_controller.hpp"
#include "lane_loops.hpp"
#include "lanes.hpp"
#include "rk4.hpp"
#include "signals.hpp"
#include "simulation.hpp"

namespace pi_robust {

/// One closed-loop run of a batch: the arguments of `simulate`, by value.
template <class Model, class Observers>
struct BatchRun {
  using Controller = IoLinearizingController<Model, Observers>;
  Model plant;                                  ///< the true system
  Controller controller;                        ///< the design (nominal model inside)
  std::vector<Signal> disturbance;              ///< one signal per disturbance channel
  std::vector<Signal> reference;                ///< one per output, or empty: the controller's own
  typename Model::State x0;                     ///< initial plant state
  typename Controller::ObserverState z0;        ///< initial observer state
  SimulationOptions options;                    ///< t_final, dt, sample_every, noise, faults, ..., as for simulate
  std::vector<PlantChange<Model>> plant_changes = {};  ///< parameter faults of the true plant, in time order
};

/// What every run of a batch shares besides its own data.
struct BatchOptions {
  double settling_time = 0.0;  ///< tracking metrics over t >= settling_time [s]
  unsigned threads = 0;        ///< worker threads; 0 = std::thread::hardware_concurrency()
  bool keep_logs = false;      ///< also keep each run's log (every options.record_every steps), same pass
  /// Runs per SIMD lane group: 0 = default_lane_width() (= max_lane_width()), 1 = every
  /// run alone in the scalar loop, or 2, 4, 8 (capped at max_lane_width(): 8 with AVX-512, 4
  /// with AVX2, 2 otherwise). Only for lane-capable models; runs with faults or kept logs always run
  /// alone. The results are the same whatever the value. A build that defines
  /// PI_ROBUST_LANE_WIDTH compiles that width only and uses it for every value > 1 (the
  /// generated models' extensions do, to build faster).
  int lanes = 0;
};

/// The outcome of one run. The metrics are NaN when the run diverged or failed.
template <class Model>
struct RunSummary {
  using OutputVector = Eigen::Matrix<double, Model::NY, 1>;
  using InputVector = Eigen::Matrix<double, Model::NU, 1>;

  bool diverged = false;
  double failure_time = std::numeric_limits<double>::quiet_NaN();
  long steps = 0;       ///< RK4 steps completed
  std::string message;  ///< why and when the run diverged; empty otherwise
  std::string error;    ///< what an exception caught in the worker said; empty otherwise

  OutputVector max_abs_tracking_error;  ///< max |y_i - y_ref,i| over t >= settling_time
  OutputVector rms_tracking_error;      ///< sqrt(mean (y_i - y_ref,i)^2) over the same samples
  OutputVector final_tracking_error;    ///< y_i - y_ref,i at t_final (signed)
  InputVector max_abs_input;            ///< max |u_j| over the whole run

  SimulationLog log;  ///< the trajectory, only with BatchOptions::keep_logs
  int lane_width = 1;  ///< the width of the lane group the run was stepped in (1: alone)

  // the fault monitor of a sampled run whose controller has one (set_monitor)
  static constexpr int NRES = Model::ND + Model::NY + Model::NE;
  using ResidualVector = Eigen::Matrix<double, NRES, 1>;
  double alarm_time = std::numeric_limits<double>::quiet_NaN();  ///< first alarm [s]; NaN if none
  int alarm_channel = -1;                 ///< its residual channel; -1 if none
  long alarm_samples = 0;                 ///< samples in alarm
  ResidualVector peak_statistic = ResidualVector::Zero();  ///< per channel, over the watched samples
  ResidualVector residual_sum = ResidualVector::Zero(), residual_sum_squares = ResidualVector::Zero(),
                 residual_count = ResidualVector::Zero();  ///< moments of the raw residuals watched

  RunSummary() { set_nan(); }
  void set_nan() {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    max_abs_tracking_error.setConstant(nan);
    rms_tracking_error.setConstant(nan);
    final_tracking_error.setConstant(nan);
    max_abs_input.setConstant(nan);
  }
};

namespace detail {

/// The metrics window t >= settling_time, with the tolerance SimulationResult.metrics uses.
inline double window_start(double settling_time, long steps, double dt) {
  const double t_last = static_cast<double>(steps) * dt;
  const double tol = 4.0 * DBL_EPSILON * std::max(std::max(t_last, settling_time), 1.0);
  return (0.0 + settling_time) - tol;
}

/// window_start for a settling time that is checked first: finite, >= 0, and leaving at least
/// one instant of the run in the window.
inline double checked_window_start(double settling_time, long steps, double dt) {
  if (!std::isfinite(settling_time) || settling_time < 0.0)
    throw std::invalid_argument("settling_time must be finite and >= 0");
  const double start = window_start(settling_time, steps, dt);
  if (!(static_cast<double>(steps) * dt >= start))
    throw std::invalid_argument("settling_time leaves no sample in the metrics window (it exceeds t_final)");
  return start;
}

/// Online metrics, a sink of run_closed_loop: every RK4 instant, as if every step were recorded.
template <class Ctrl, class Model>
class MetricsAccumulator {
 public:
  MetricsAccumulator(const Model& plant, double window_start) : plant_(plant), start_(window_start) {
    max_e_.setZero();
    sum_e2_.setZero();
    last_e_.setZero();
    max_u_.setZero();
  }

  bool wants(long) const noexcept { return true; }

  void add(double t, const typename Model::State& x, const typename Ctrl::ObserverState&,
           const typename Ctrl::Evaluation& ev, const typename Ctrl::Measurement&,
           const typename Ctrl::ReferenceState& r, const typename Model::Disturbance&) noexcept {
    const typename Model::Input& u = ev.u;
    typename Model::Output y;
    plant_.output(x, y);
    for (int i = 0; i < Model::NY; ++i) {
      const auto k = static_cast<std::size_t>(i);
      const double e = y(i) - r(Ctrl::reference_offset[k]);
      last_e_(i) = e;
      if (t >= start_) {
        max_e_(i) = std::max(max_e_(i), std::abs(e));
        sum_e2_(i) += e * e;
      }
    }
    if (t >= start_) ++count_;
    max_u_ = max_u_.cwiseMax(u.cwiseAbs());
  }

  void finish(RunSummary<Model>& s) const {
    s.max_abs_tracking_error = max_e_;
    s.rms_tracking_error = (sum_e2_ / static_cast<double>(count_)).cwiseSqrt();
    s.final_tracking_error = last_e_;
    s.max_abs_input = max_u_;
  }

 private:
  const Model& plant_;
  double start_;
  typename Model::Output max_e_, sum_e2_, last_e_;
  typename Model::Input max_u_;
  long count_ = 0;
};

/// Feeds two sinks: the first at every instant it wants, the second where it wants.
/// (run_closed_loop asks `wants(i)` right before the `add` of the same instant.)
template <class A, class B>
struct TeeSink {
  A& first;
  B& second;
  long instant = 0;
  bool wants(long i) noexcept {
    instant = i;
    return first.wants(i) || second.wants(i);
  }
  template <class... Args>
  void add(const Args&... args) {
    if (first.wants(instant)) first.add(args...);
    if (second.wants(instant)) second.add(args...);
  }
};

}  // namespace detail

/// One closed-loop run that keeps no trajectory, only its metrics (RunSummary). The loop is
/// `simulate`'s, operation for operation (the same arguments: `reference` one signal per output
/// or empty for the controller's constant reference); `settling_time` starts the tracking-error
/// window. Throws std::invalid_argument for invalid options or signals; never on divergence.
template <class Model, class Observers>
RunSummary<Model> simulate_metrics(const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                                   const std::vector<Signal>& disturbance, const std::vector<Signal>& reference,
                                   const typename Model::State& x0,
                                   const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                                   const SimulationOptions& opt, double settling_time, bool keep_log = false,
                                   const std::vector<PlantChange<Model>>& plant_changes = {}) {
  using Ctrl = IoLinearizingController<Model, Observers>;
  static_assert(Ctrl::NRES == RunSummary<Model>::NRES, "residual channels: ND + NY + NE");
  const long steps = detail::checked_steps(opt);
  const double start = detail::checked_window_start(settling_time, steps, opt.dt);
  detail::MetricsAccumulator<Ctrl, Model> acc(plant, start);

  RunSummary<Model> out;
  LoopOutcome outcome;
  typename Ctrl::Monitor monitor;
  if (keep_log) {  // one pass: metrics at every instant, the log at every record_every-th
    detail::LogSink<Model, Observers> log(controller, steps, opt.record_every, out.log);
    detail::TeeSink<decltype(acc), decltype(log)> both{acc, log, 0};
    outcome = run_closed_loop(plant, controller, disturbance, reference, x0, z0, opt, both, plant_changes, &monitor);
    log.finish(outcome);
  } else {
    outcome = run_closed_loop(plant, controller, disturbance, reference, x0, z0, opt, acc, plant_changes, &monitor);
  }
  out.diverged = outcome.diverged;
  out.failure_time = outcome.failure_time;
  out.steps = outcome.steps;
  out.message = outcome.message;
  out.alarm_time = outcome.alarm_time;
  out.alarm_channel = outcome.alarm_channel;
  out.alarm_samples = outcome.alarm_samples;
  out.peak_statistic = monitor.peak_statistic();
  out.residual_sum = monitor.residual_sum();
  out.residual_sum_squares = monitor.residual_sum_squares();
  out.residual_count = monitor.residual_count();
  if (!outcome.diverged) acc.finish(out);
  return out;
}

/// Runs fn(i) for i = 0 .. n-1 on up to `threads` threads (the calling thread is one of them):
/// a shared atomic counter hands out the next index. `fn` must not throw. If the system refuses
/// to start a thread the remaining ones (at least the calling thread) do all the work.
template <class Fn>
void parallel_for(std::size_t n, unsigned threads, Fn&& fn) {
  if (n == 0) return;
  if (threads == 0) threads = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t workers = std::min<std::size_t>(threads, n);
  std::atomic<std::size_t> next{0};
  auto work = [&]() noexcept {
    for (;;) {
      const std::size_t i = next.fetch_add(1, std::memory_order_relaxed);
      if (i >= n) return;
      fn(i);
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(workers - 1);
  for (std::size_t w = 1; w < workers; ++w) {
    try {
      pool.emplace_back(work);
    } catch (const std::system_error&) {
      break;
    }
  }
  work();
  for (std::thread& th : pool) th.join();
}

namespace detail {

/// What runs must share to be stepped in one lane group: the loop's shape and the observer
/// form. Everything else (plants, controllers and their gains, signals, initial states, noise,
/// dropouts, monitors) may differ lane by lane.
struct LaneKey {
  long steps, sample_every, delay_steps;
  double dt, max_abs_state;
  bool current_form, discretized;
  bool operator==(const LaneKey& o) const noexcept {
    return steps == o.steps && sample_every == o.sample_every && delay_steps == o.delay_steps && dt == o.dt &&
           max_abs_state == o.max_abs_state && current_form == o.current_form && discretized == o.discretized;
  }
};

/// The work of a batch: lane groups of up to `width` runs (indices in input order) and single
/// runs (groups of one) for the scalar loop. Depends on the order of the runs alone.
template <class Model, class Observers>
std::vector<std::vector<std::size_t>> lane_plan(const std::vector<BatchRun<Model, Observers>>& runs,
                                                const BatchOptions& batch, int width, std::vector<bool>& in_lanes) {
  std::vector<std::vector<std::size_t>> work;
  std::vector<std::pair<LaneKey, std::size_t>> open;  // key -> index of its unfilled group in `work`
  in_lanes.clear();
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const BatchRun<Model, Observers>& r = runs[i];
    // (a dynamic extension's integrators in the controller: the scalar loop, sampled_loop, runs them)
    const bool eligible = width > 1 && !batch.keep_logs && r.options.faults.empty() && r.plant_changes.empty() &&
                          r.options.integrators.states() == 0;
    if (!eligible) {
      work.push_back({i});
      in_lanes.push_back(false);
      continue;
    }
    const LaneKey key{checked_steps(r.options), r.options.sample_every, r.options.delay_steps, r.options.dt,
                      r.options.max_abs_state, r.controller.current_form(), r.controller.discretized()};
    std::size_t* slot = nullptr;
    for (auto& entry : open)
      if (entry.first == key) slot = &entry.second;
    if (slot == nullptr || work[*slot].size() == static_cast<std::size_t>(width)) {
      work.push_back({});
      in_lanes.push_back(true);
      if (slot == nullptr) {
        open.emplace_back(key, work.size() - 1);
      } else {
        *slot = work.size() - 1;
      }
      work.back().push_back(i);
    } else {
      work[*slot].push_back(i);
    }
  }
  for (std::size_t k = 0; k < work.size(); ++k)
    if (work[k].size() == 1) in_lanes[k] = false;  // a group of one runs faster alone
  return work;
}

template <class Model, class Observers, int W>
void run_in_lanes(const std::vector<BatchRun<Model, Observers>>& runs, const std::vector<std::size_t>& members,
                  const BatchOptions& batch, std::vector<RunSummary<Model>>& out) {
  LaneGroup<Model, Observers, W> group;
  for (int l = 0; l < W; ++l) {
    const std::size_t k = std::min(static_cast<std::size_t>(l), members.size() - 1);
    detail::at(group.runs, l) = &runs[members[k]];
    detail::at(group.out, l) = static_cast<std::size_t>(l) < members.size() ? &out[members[k]] : nullptr;
  }
  const SimulationOptions& opt = group.runs[0]->options;
  group.steps = checked_steps(opt);
  group.window_start = window_start(batch.settling_time, group.steps, opt.dt);
  run_lane_group(group);
}

}  // namespace detail

/// Runs every run of `runs` (metrics online, plus `simulate`'s log with keep_logs) in parallel
/// and returns one RunSummary per run, in the same order. Everything is validated before any
/// thread starts (std::invalid_argument naming the run); a diverged run is marked as such and
/// does not affect the others; an exception inside a run (e.g. std::bad_alloc for a huge log)
/// is caught and stored in that run's `error`, never propagated out of a worker thread.
template <class Model, class Observers>
std::vector<RunSummary<Model>> simulate_batch(const std::vector<BatchRun<Model, Observers>>& runs,
                                              const BatchOptions& batch) {
  if (!std::isfinite(batch.settling_time) || batch.settling_time < 0.0)
    throw std::invalid_argument("settling_time must be finite and >= 0");
  if (!(batch.lanes == 0 || batch.lanes == 1 || batch.lanes == 2 || batch.lanes == 4 || batch.lanes == 8))
    throw std::invalid_argument("lanes must be 0 (the default width), 1 (every run alone), 2, 4 or 8, got " +
                                std::to_string(batch.lanes));
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const BatchRun<Model, Observers>& r = runs[i];
    try {
      const long steps = detail::check_run(r.controller, r.disturbance, r.reference, r.x0, r.z0, r.options,
                                           r.plant_changes);
      detail::checked_window_start(batch.settling_time, steps, r.options.dt);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("run " + std::to_string(i) + ": " + e.what());
    }
  }
  std::vector<RunSummary<Model>> out(runs.size());
  int width = 1;
  if constexpr (detail::has_lanes<Model>::value)
    width = batch.lanes == 0 ? default_lane_width() : std::min(batch.lanes, max_lane_width());
  std::vector<bool> in_lanes;
  const std::vector<std::vector<std::size_t>> work = detail::lane_plan(runs, batch, width, in_lanes);
  auto fail = [&](const std::vector<std::size_t>& members, const char* what) noexcept {
    for (std::size_t i : members) {
      try {
        out[i] = RunSummary<Model>();
        out[i].error = what;
      } catch (...) {
      }
    }
  };
  parallel_for(work.size(), batch.threads, [&](std::size_t k) noexcept {
    const std::vector<std::size_t>& members = work[k];
    try {
      if (in_lanes[k]) {
        if constexpr (detail::has_lanes<Model>::value) {
#if defined(PI_ROBUST_LANE_WIDTH)  // a build with one width only (generated models: the CPU's widest)
          static_assert(PI_ROBUST_LANE_WIDTH == 2 || PI_ROBUST_LANE_WIDTH == 4 || PI_ROBUST_LANE_WIDTH == 8,
                        "PI_ROBUST_LANE_WIDTH must be 2, 4 or 8");
          detail::run_in_lanes<Model, Observers, PI_ROBUST_LANE_WIDTH>(runs, members, batch, out);
#else
          if (width == 2) detail::run_in_lanes<Model, Observers, 2>(runs, members, batch, out);
          if (width == 4) detail::run_in_lanes<Model, Observers, 4>(runs, members, batch, out);
          if (width == 8) detail::run_in_lanes<Model, Observers, 8>(runs, members, batch, out);
#endif
        }
        return;
      }
      const BatchRun<Model, Observers>& r = runs[members[0]];
      out[members[0]] = simulate_metrics(r.plant, r.controller, r.disturbance, r.reference, r.x0, r.z0, r.options,
                                         batch.settling_time, batch.keep_logs, r.plant_changes);
    } catch (const std::exception& e) {
      fail(members, e.what());
    } catch (...) {
      fail(members, "unknown exception");
    }
  });
  return out;
}

}  // namespace pi_robust
