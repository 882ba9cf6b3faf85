#pragma once
// The batch's lane loops: W runs of one lane-capable model type (model.hpp, "Scalar type")
// stepped together, one run per lane of Lanes<W> (lanes.hpp), with the online metrics and the
// divergence checks of the scalar loops per lane.
//
// They are the loops of simulation.hpp (continuous_loop, sampled_loop) with the scalar type
// Lanes<W>: the same RK4 formulas over the same right-hand sides, the plant, the law and the
// observers from the same templates (the model's and IoLinearizingController's), the signals
// of each lane from its own SignalGrid. So every lane computes, operation for operation, what
// the scalar loop computes for that run, and its metrics are bit-identical to the scalar run's.
// What differs is the control flow around them:
//   - a lane that diverges is recorded (the scalar loop's message, at the same step) and goes
//     on computing in its own lane, which no other lane reads; the group stops when all have;
//   - a group holds W lanes: a group of fewer runs repeats its last run in the spare lanes,
//     whose results are dropped.
// Runs with faults (faults.hpp) or kept trajectories take the scalar loops (batch.hpp).

#include <Eigen/Core>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "io_linearizing_controller.hpp"
#include "lanes.hpp"
#include "rk4.hpp"
#include "signals.hpp"
#include "simulation.hpp"

namespace pi_robust {

template <class Model, class Observers>
struct BatchRun;
template <class Model>
struct RunSummary;

namespace detail {

/// N signals of W runs on the half-step grid, lane l from run l's SignalGrid; one grid for all
/// lanes when their signals are the same (then every lane gets the values its own grid would
/// compute: the same arithmetic).
template <int N, int W>
class LaneGridSignals {
 public:
  using Value = Eigen::Matrix<Lanes<W>, N, 1>;
  explicit LaneGridSignals(const std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)>& signals,
                           double dt) {
    bool shared = true;
    for (int l = 1; l < W; ++l) shared = shared && *detail::at(signals, l) == *detail::at(signals, 0);
    const int grids = shared ? 1 : W;
    grids_.reserve(static_cast<std::size_t>(grids));
    for (int l = 0; l < grids; ++l) grids_.emplace_back(*detail::at(signals, l), dt);
  }
  const Value& at(long j) noexcept {
    if (j != j_) refill(j);
    return value_;
  }

 private:
  // out of line: scalar work per lane, kept out of the flattened vector loop (compile time)
  PI_ROBUST_COLD void refill(long j) noexcept {
    if (grids_.size() == 1) {
      const Eigen::Matrix<double, N, 1>& v = grids_[0].at(j);
      for (int i = 0; i < N; ++i) value_(i) = Lanes<W>(v(i));
    } else {
      for (int l = 0; l < W; ++l) set_lane_of(value_, l, grids_[static_cast<std::size_t>(l)].at(j));
    }
    j_ = j;
  }
  std::vector<GridSignals<N>> grids_;
  Value value_ = Value::Zero();
  long j_ = -1;
};

/// The references of W runs on the half-step grid: a lane with reference signals from its
/// grid, the others at their controller's constant reference (the gathered controller's).
template <class C, class Model, int W, class LaneReference>
class LaneGridReference {
 public:
  LaneGridReference(const std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)>& signals,
                    const std::array<const C*, static_cast<std::size_t>(W)>& controllers, const LaneReference& constant,
                    double dt)
      : value_(constant) {
    grids_.reserve(W);
    for (int l = 0; l < W; ++l) {
      grids_.emplace_back(*detail::at(signals, l), *detail::at(controllers, l), dt);
      varying_ = varying_ || grids_.back().varying();
    }
  }
  bool varying() const noexcept { return varying_; }
  const LaneReference& at(long j) noexcept {
    if (varying_ && j != j_) refill(j);
    return value_;
  }
  /// Lane l's GridReference::change_samples.
  std::vector<long> change_samples(int l, long every, double dt, long last) const {
    return grids_[static_cast<std::size_t>(l)].change_samples(every, dt, last);
  }

 private:
  PI_ROBUST_COLD void refill(long j) noexcept {
    for (int l = 0; l < W; ++l) {
      GridReference<C, Model>& g = grids_[static_cast<std::size_t>(l)];
      if (g.varying()) set_lane_of(value_, l, g.at(j));
    }
    j_ = j;
  }
  std::vector<GridReference<C, Model>> grids_;
  LaneReference value_;
  bool varying_ = false;
  long j_ = -1;
};

/// The online metrics of MetricsAccumulator, per lane (the same operations in each).
template <class LC, class LM>
class LaneMetrics {
 public:
  using S = typename LC::Scalar;
  LaneMetrics(const LM& plant, double window_start) : plant_(plant), start_(window_start) {
    max_e_.setZero();
    sum_e2_.setZero();
    last_e_.setZero();
    max_u_.setZero();
  }
  void add(double t, const typename LM::State& x, const typename LC::Evaluation& ev,
           const typename LC::ReferenceState& r) noexcept {
    typename LM::Output y;
    plant_.output(x, y);
    const bool in_window = t >= start_;
    for (int i = 0; i < LM::NY; ++i) {
      const S e = y(i) - r(LC::reference_offset[static_cast<std::size_t>(i)]);
      last_e_(i) = e;
      if (in_window) {
        max_e_(i) = max(max_e_(i), abs(e));
        sum_e2_(i) += e * e;
      }
    }
    if (in_window) ++count_;
    for (int j = 0; j < LM::NU; ++j) max_u_(j) = max(max_u_(j), abs(ev.u(j)));
  }
  template <class Summary>
  void finish(Summary& s, int l) const {
    s.max_abs_tracking_error = lane_of(max_e_, l);
    s.rms_tracking_error = (lane_of(sum_e2_, l) / static_cast<double>(count_)).cwiseSqrt();
    s.final_tracking_error = lane_of(last_e_, l);
    s.max_abs_input = lane_of(max_u_, l);
  }

 private:
  const LM& plant_;
  double start_;
  typename LM::Output max_e_, sum_e2_, last_e_;
  typename LM::Input max_u_;
  long count_ = 0;
};

/// What a lane group needs of its runs and where it writes.
template <class Model, class Observers, int W>
struct LaneGroup {
  using Run = BatchRun<Model, Observers>;
  using C = IoLinearizingController<Model, Observers>;
  using LM = typename Model::template Rebind<Lanes<W>>;
  using LC = IoLinearizingController<LM, Observers>;
  std::array<const Run*, static_cast<std::size_t>(W)> runs{};  ///< spare lanes repeat the last run
  std::array<RunSummary<Model>*, static_cast<std::size_t>(W)> out{};  ///< nullptr for a spare lane
  long steps = 0;
  double window_start = 0.0;

  std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)> disturbances() const {
    std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)> s{};
    for (int l = 0; l < W; ++l) detail::at(s, l) = &detail::at(runs, l)->disturbance;
    return s;
  }
  std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)> references() const {
    std::array<const std::vector<Signal>*, static_cast<std::size_t>(W)> s{};
    for (int l = 0; l < W; ++l) detail::at(s, l) = &detail::at(runs, l)->reference;
    return s;
  }
  LM plant() const {
    const Model* p[static_cast<std::size_t>(W)];
    for (int l = 0; l < W; ++l) p[l] = &detail::at(runs, l)->plant;
    return LM::gather(p);
  }
  /// Records lane l's outcome (and its metrics when it completed).
  template <class Metrics>
  PI_ROBUST_COLD void finish(int l, const LoopOutcome& o, const Metrics& metrics) const {
    RunSummary<Model>* s = detail::at(out, l);
    if (s == nullptr) return;
    s->lane_width = W;
    s->diverged = o.diverged;
    s->failure_time = o.failure_time;
    s->steps = o.steps;
    s->message = o.message;
    s->alarm_time = o.alarm_time;
    s->alarm_channel = o.alarm_channel;
    s->alarm_samples = o.alarm_samples;
    if (!o.diverged) metrics.finish(*s, l);
  }
};

/// The continuous-time loop of W runs (continuous_loop with Lanes<W>, no faults). Built (the
/// gathered plant and controller, the signal grids) outside the flattened entry run_lanes_W,
/// whose body is `run`: what is inlined and compiled for the width's instruction set is the
/// loop alone (flattening the set-up and the failure reports too made the build 7x slower).
template <class Model, class Observers, int W>
struct ContinuousLanes {
  using G = LaneGroup<Model, Observers, W>;
  using LM = typename G::LM;
  using LC = typename G::LC;
  using C = typename G::C;
  using State = typename LM::State;
  using ObserverState = typename LC::ObserverState;
  using Disturbance = typename LM::Disturbance;
  using ReferenceState = typename LC::ReferenceState;
  using Mask = LaneMask<W>;

  const G& group;
  const SimulationOptions& opt;
  const LM plant;
  const LC controller;
  LaneGridSignals<Model::ND, W> dist;
  LaneGridReference<C, Model, W, ReferenceState> refs;
  LaneMetrics<LC, LM> metrics;
  State x0;
  ObserverState z0;

  PI_ROBUST_COLD explicit ContinuousLanes(const G& g)
      : group(g),
        opt(g.runs[0]->options),
        plant(g.plant()),
        controller(LC::gather(controllers(g).data())),
        dist(g.disturbances(), opt.dt),
        refs(g.references(), controllers(g), controller.reference_state(), opt.dt),
        metrics(plant, g.window_start) {
    for (int l = 0; l < W; ++l) {
      set_lane_of(x0, l, detail::at(g.runs, l)->x0);
      set_lane_of(z0, l, detail::at(g.runs, l)->z0);
    }
  }
  static std::array<const C*, static_cast<std::size_t>(W)> controllers(const G& g) {
    std::array<const C*, static_cast<std::size_t>(W)> cs{};
    for (int l = 0; l < W; ++l) detail::at(cs, l) = &detail::at(g.runs, l)->controller;
    return cs;
  }

  /// The lanes not `ok` (and not dead yet) diverged at the end of step i: their messages, as
  /// continuous_loop words them.
  PI_ROBUST_COLD void diverged(const Mask& ok, Mask& dead, const State& x, const ObserverState& z,
                               const StatusOf<Lanes<W>>& status, long i, double t_next) const {
    for (int l = 0; l < W; ++l) {
      if (ok[l]) continue;
      const Eigen::Matrix<double, Model::NX, 1> xl = lane_of(x, l);
      std::string why = state_problem(xl, opt.max_abs_state, "the plant state");
      if (why.empty() && !lane_of(z, l).allFinite()) why = "the observer state became non-finite";
      if (why.empty()) why = stop_message(status[l]);
      group.finish(l, failed(group.steps, t_next, i + 1, why), metrics);
      dead.set(l, true);
    }
  }

  void run() {
    const long steps = group.steps;
    const double h = opt.dt, half = 0.5 * opt.dt, sixth = opt.dt / 6.0;
    State x = x0, xs, k1x, k2x, k3x, k4x;
    ObserverState z = z0, zs, k1z, k2z, k3z, k4z;
    typename LC::Evaluation ev = controller.initial_evaluation(), e = ev;
    Disturbance d0 = dist.at(0), dm, d1;
    ReferenceState r0 = refs.at(0), rm, r1;
    StatusOf<Lanes<W>> status;
    Mask dead(false);
    auto stage = [&](const State& xk, const ObserverState& zk, const Disturbance& d, const ReferenceState& r,
                     typename LC::Evaluation& out, State& dx, ObserverState& dz) {
      typename LC::Measurement y;
      plant.measure(xk, y);
      controller.law(y, zk, r, out);
      status |= out.status;
      controller.observer_derivative(y, zk, out, dz);
      plant.dynamics(xk, out.u, d, dx);
    };
    for (long i = 0;; ++i) {
      const double t = static_cast<double>(i) * h;
      if (i == steps) {
        typename LC::Measurement y;
        plant.measure(x, y);
        controller.law(y, z, r0, ev);
        metrics.add(t, x, ev, r0);
        break;
      }
      status = StatusOf<Lanes<W>>();
      stage(x, z, d0, r0, ev, k1x, k1z);
      metrics.add(t, x, ev, r0);
      dm = dist.at(2 * i + 1);
      rm = refs.at(2 * i + 1);
      xs = x + half * k1x;
      zs = z + half * k1z;
      stage(xs, zs, dm, rm, e, k2x, k2z);
      xs = x + half * k2x;
      zs = z + half * k2z;
      stage(xs, zs, dm, rm, e, k3x, k3z);
      const double t_next = static_cast<double>(i + 1) * h;
      d1 = dist.at(2 * i + 2);
      r1 = refs.at(2 * i + 2);
      xs = x + h * k3x;
      zs = z + h * k3z;
      stage(xs, zs, d1, r1, e, k4x, k4z);
      x += sixth * (k1x + 2.0 * (k2x + k3x) + k4x);
      z += sixth * (k1z + 2.0 * (k2z + k3z) + k4z);
      d0 = d1;
      r0 = r1;
      const Mask ok = (all_within(x, opt.max_abs_state) & all_finite(z) & none_of_flags(status, kStopFlags)) | dead;
      if (!all_of(ok)) {
        diverged(ok, dead, x, z, status, i, t_next);
        if (all_of(dead)) return;
      }
    }
    complete(dead);
  }

  PI_ROBUST_COLD void complete(const Mask& dead) const {
    for (int l = 0; l < W; ++l)
      if (!dead[l]) group.finish(l, completed(group.steps), metrics);
  }
};

/// The sampled-data loop of W runs (sampled_loop with Lanes<W>, no faults): noise from each
/// run's own generator and seed, its own dropouts, its own fault monitor. Built like
/// ContinuousLanes: `run` is the part the flattened entry compiles for the width's ISA.
template <class Model, class Observers, int W>
struct SampledLanes {
  using G = LaneGroup<Model, Observers, W>;
  using LM = typename G::LM;
  using LC = typename G::LC;
  using C = typename G::C;
  using State = typename LM::State;
  using Mask = LaneMask<W>;

  const G& group;
  const SimulationOptions& opt;
  const LM plant;
  std::vector<C> prepared;  // each lane's controller as sampled_loop prepares it
  LC ctrl;
  LaneGridSignals<Model::ND, W> dist;
  LaneGridReference<C, Model, W, typename LC::ReferenceState> refs;
  LaneMetrics<LC, LM> metrics;
  State x0;
  std::vector<std::mt19937_64> rng;
  std::vector<std::normal_distribution<double>> gauss;
  bool noisy = false, dropouts = false;

  PI_ROBUST_COLD explicit SampledLanes(const G& g)
      : group(g),
        opt(g.runs[0]->options),
        plant(g.plant()),
        prepared(prepare(g)),
        ctrl(LC::gather(pointers(prepared).data())),
        dist(g.disturbances(), opt.dt),
        refs(g.references(), pointers(prepared), ctrl.reference_state(), opt.dt),
        metrics(plant, g.window_start),
        gauss(static_cast<std::size_t>(W), std::normal_distribution<double>(0.0, 1.0)) {
    for (int l = 0; l < W; ++l) {
      const BatchRun<Model, Observers>& r = *detail::at(g.runs, l);
      set_lane_of(x0, l, r.x0);
      rng.emplace_back(r.options.noise_seed);
      noisy = noisy || !r.options.noise_std.empty();
      dropouts = dropouts || !r.options.dropouts.empty();
    }
  }
  /// A fresh start at the lane's measurement of x0, then its z0 (as sampled_loop).
  static std::vector<C> prepare(const G& g) {
    std::vector<C> out;
    out.reserve(W);
    for (int l = 0; l < W; ++l) {
      const BatchRun<Model, Observers>& r = *detail::at(g.runs, l);
      out.push_back(r.controller);
      typename Model::Measurement y0;
      r.plant.measure(r.x0, y0);
      out.back().reset(y0);
      out.back().set_observer_state(r.z0);
    }
    return out;
  }
  static std::array<const C*, static_cast<std::size_t>(W)> pointers(const std::vector<C>& cs) {
    std::array<const C*, static_cast<std::size_t>(W)> p{};
    for (int l = 0; l < W; ++l) detail::at(p, l) = &cs[static_cast<std::size_t>(l)];
    return p;
  }

  /// Each lane's noise (its own generator, as sampled_loop draws it) and dropouts at sample t.
  PI_ROBUST_COLD void corrupt(double t, typename LC::Measurement& y) {
    for (int l = 0; l < W; ++l) {
      const SimulationOptions& o = detail::at(group.runs, l)->options;
      for (std::size_t j = 0; j < o.noise_std.size(); ++j) {
        const auto jj = static_cast<Eigen::Index>(j);
        set_lane(y(jj), l, lane(y(jj), l) + o.noise_std[j] * gauss[static_cast<std::size_t>(l)](
                                                                    rng[static_cast<std::size_t>(l)]));
      }
      for (const MeasurementDropout& drop : o.dropouts)
        if (t >= drop.start && t < drop.end) set_lane(y(drop.channel), l, std::numeric_limits<double>::quiet_NaN());
    }
  }

  /// Lane l's outcome with what its fault monitor saw (sampled_loop's with_monitor).
  PI_ROBUST_COLD void finish_lane(int l, LoopOutcome out, Mask& dead) const {
    const typename C::Monitor& mon = detail::at(ctrl.monitor(), l);
    if (mon.alarm_sample() >= 0) {
      out.alarm_time = static_cast<double>(mon.alarm_sample() * opt.sample_every) * opt.dt;
      out.alarm_channel = mon.alarm_channel();
    }
    out.alarm_samples = mon.alarm_samples();
    group.finish(l, out, metrics);
    RunSummary<Model>* s = detail::at(group.out, l);
    if (s != nullptr) {
      s->peak_statistic = mon.peak_statistic();
      s->residual_sum = mon.residual_sum();
      s->residual_sum_squares = mon.residual_sum_squares();
      s->residual_count = mon.residual_count();
    }
    dead.set(l, true);
  }
  PI_ROBUST_COLD void controller_failed(const Mask& finite, const Mask& go, Mask& dead,
                                        const StatusOf<Lanes<W>>& status, long i, double t) const {
    for (int l = 0; l < W; ++l) {
      if (dead[l]) continue;
      if (!finite[l])
        finish_lane(l, failed(group.steps, t, i, "the controller produced a non-finite observer state"), dead);
      else if (!go[l])
        finish_lane(l, failed(group.steps, t, i, stop_message(status[l])), dead);
    }
  }
  PI_ROBUST_COLD void plant_diverged(const Mask& within, Mask& dead, const State& x, long i) const {
    for (int l = 0; l < W; ++l)
      if (!within[l])
        finish_lane(l,
                    failed(group.steps, static_cast<double>(i + 1) * opt.dt, i + 1,
                           state_problem(lane_of(x, l), opt.max_abs_state, "the plant state")),
                    dead);
  }
  /// The monitor of each lane whose next reference change is sample i / sample_every restarted.
  PI_ROBUST_COLD void restart_monitors(const std::array<std::vector<long>, static_cast<std::size_t>(W)>& changes,
                                       std::array<std::size_t, static_cast<std::size_t>(W)>& next, long i) {
    for (int l = 0; l < W; ++l) {
      const std::vector<long>& c = detail::at(changes, l);
      std::size_t& n = detail::at(next, l);
      if (n < c.size() && c[n] * opt.sample_every == i) {
        ctrl.restart_monitor(l);
        ++n;
      }
    }
  }
  PI_ROBUST_COLD void complete(Mask& dead) const {
    for (int l = 0; l < W; ++l)
      if (!dead[l]) finish_lane(l, completed(group.steps), dead);
  }

  void run() {
    const long steps = group.steps;
    State x = x0;
    typename LC::Measurement y_k;
    typename LC::ObserverState z_k = ctrl.observer_state();
    typename LM::Input u = LM::Input::Zero(), u_pending = LM::Input::Zero();
    typename LC::Evaluation ev = ctrl.last_evaluation();
    const double h = opt.dt;
    Rk4<Model::NX, Lanes<W>> rk4;
    long next_sample = 0, apply_at = -1;
    Mask dead(false);
    // each lane's reference steps restart its monitor's settling window (sampled_loop)
    std::array<std::vector<long>, static_cast<std::size_t>(W)> changes;
    std::array<std::size_t, static_cast<std::size_t>(W)> next_change{};
    bool changing = false;
    for (int l = 0; l < W; ++l) {
      detail::at(changes, l) = refs.change_samples(l, opt.sample_every, h, steps / opt.sample_every);
      changing = changing || !detail::at(changes, l).empty();
    }
    for (long i = 0;; ++i) {
      const double t = static_cast<double>(i) * h;
      if (i == apply_at) u = u_pending;
      if (i == next_sample) {
        next_sample += opt.sample_every;
        plant.measure(x, y_k);
        if (noisy || dropouts) corrupt(t, y_k);
        z_k = ctrl.observer_state();
        if (refs.varying()) ctrl.set_reference_state(refs.at(2 * i));
        if (changing) restart_monitors(changes, next_change, i);
        if (opt.delay_steps == 0) {
          u = ctrl.step(y_k);
        } else {
          u_pending = ctrl.step(y_k);
          apply_at = i + opt.delay_steps;
        }
        if (ctrl.current_form()) z_k = ctrl.corrected_state();
        ev = ctrl.last_evaluation();
        const Mask finite = all_finite(ctrl.observer_state()), go = none_of_flags(ev.status, kStopFlags);
        if (!all_of((finite & go) | dead)) {
          controller_failed(finite, go, dead, ev.status, i, t);
          if (all_of(dead)) return;
        }
      }
      metrics.add(t, x, ev, refs.at(2 * i));
      if (i == steps) break;
      rk4.step_on_grid([&](int k, const State& s, State& ds) { plant.dynamics(s, u, dist.at(2 * i + k), ds); }, h,
                       x);
      const Mask within = all_within(x, opt.max_abs_state) | dead;
      if (!all_of(within)) {
        plant_diverged(within, dead, x, i);
        if (all_of(dead)) return;
      }
    }
    complete(dead);
  }
};

// One entry per width and loop, each flattened (the loop, the controller, the model and the lane
// arithmetic inlined into it) and compiled for the instruction set of its width
// (PI_ROBUST_LANE_TARGET_W): the loops run with the CPU's vectors, the set-up around them in the
// portable build's.
#define PI_ROBUST_LANE_ENTRY(W)                                                                              \
  template <class Loop>                                                                                      \
  PI_ROBUST_LANE_TARGET_##W PI_ROBUST_FLATTEN void run_lanes_##W(Loop& loop) {                               \
    loop.run();                                                                                              \
  }
PI_ROBUST_LANE_ENTRY(2)
PI_ROBUST_LANE_ENTRY(4)
PI_ROBUST_LANE_ENTRY(8)
#undef PI_ROBUST_LANE_ENTRY

/// Runs one lane group (continuous or sampled by its first run's options).
template <class Model, class Observers, int W>
void run_lane_group(const LaneGroup<Model, Observers, W>& group) {
  auto go = [](auto& loop) {
    if constexpr (W == 2) run_lanes_2(loop);
    if constexpr (W == 4) run_lanes_4(loop);
    if constexpr (W == 8) run_lanes_8(loop);
  };
  if (group.runs[0]->options.sample_every == 0) {
    ContinuousLanes<Model, Observers, W> loop(group);
    go(loop);
  } else {
    SampledLanes<Model, Observers, W> loop(group);
    go(loop);
  }
}

}  // namespace detail
}  // namespace pi_robust
