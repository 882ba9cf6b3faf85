#pragma once
// The closed loop (DESIGN.md): plant integrated by fixed-step RK4 at dt, the controller either
// in continuous time (observers integrated jointly with the plant, the law evaluated at every
// RK4 stage) or sampled (every `sample_every` steps: read y_k, compute u_k, hold it, advance
// the observers by their exact ZOH discretization). One controller type serves both.

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "faults.hpp"
#include "input_integrators.hpp"
#include "io_linearizing_controller.hpp"
#include "lanes.hpp"
#include "rk4.hpp"
#include "signals.hpp"

namespace pi_robust {

/// A sensor dropout: measurement `channel` is missing (NaN) for samples with t in [start, end).
struct MeasurementDropout {
  double start = 0.0;
  double end = 0.0;
  int channel = 0;
};

struct SimulationOptions {
  double t_final = 1.0;        ///< simulated time [s], an integer multiple of dt
  double dt = 1e-4;            ///< RK4 step [s]
  long sample_every = 0;       ///< controller sample time in RK4 steps; 0 = continuous time
  long record_every = 1;       ///< log every this many RK4 steps
  double max_abs_state = 1e6;  ///< |x_i| above this counts as divergence
  // sampled mode only:
  std::vector<double> noise_std;              ///< white Gaussian measurement noise per channel (empty: none)
  std::uint64_t noise_seed = 0;               ///< seed of the noise generator (runs are reproducible)
  std::vector<MeasurementDropout> dropouts;   ///< missing samples
  long delay_steps = 0;  ///< computation delay in RK4 steps (0 .. sample_every): u_k acts from t_k + delay
  std::vector<SignalFault> faults;  ///< actuator and sensor faults of the true loop (faults.hpp)
  /// A dynamic extension's integrators (pi_robust.ControlAffineSystem.dynamic_extension) in the
  /// controller, as SampledStep runs them; none (states() == 0) for any other plant. The model's
  /// integrator states then belong to the controller: at each sample their measurements are the
  /// integrators' values (no noise, dropout or sensor fault reaches them), v_k gives
  /// u_k = C xi_k + D v_k and xi_k+1 = A xi_k + B v_k, and over the sample the plant holds u_k
  /// (a delayed input's state is set to its held value, the integrator states do not move), as
  /// a real loop holds the plant's inputs. Sampled mode only.
  InputIntegrators integrators;
  std::vector<int> integrator_states;  ///< where integrator i is in the plant state x
  std::vector<int> integrator_inputs;  ///< the plant input integrator i holds (its chain's first state), else -1
};

/// The log: one column per recorded instant (signals x times). If the run diverged the columns
/// hold everything recorded before, `diverged` is set and `message` says when and why.
struct SimulationLog {
  Eigen::VectorXd t;
  Eigen::VectorXi status;  ///< ControlStatus flags of the evaluation logged at each instant
  Eigen::MatrixXd x, u, y, x_hat, d, d_hat, z, reference;
  bool diverged = false;
  double failure_time = std::numeric_limits<double>::quiet_NaN();
  long steps = 0;  ///< RK4 steps completed
  std::string message;
  // the fault monitor (sampled mode, IoLinearizingController::set_monitor):
  double alarm_time = std::numeric_limits<double>::quiet_NaN();  ///< its first alarm [s]; NaN if none
  int alarm_channel = -1;  ///< the residual channel of that alarm; -1 if none
  long alarm_samples = 0;  ///< samples with some channel in alarm
  std::vector<double> reference_changes;  ///< when the reference changed [s] (LoopOutcome)
};

namespace detail {

inline long checked_steps(const SimulationOptions& o) {
  if (!(o.dt > 0.0) || !std::isfinite(o.dt)) throw std::invalid_argument("dt must be finite and > 0");
  if (!(o.t_final > 0.0) || !std::isfinite(o.t_final)) throw std::invalid_argument("t_final must be finite and > 0");
  if (o.record_every < 1) throw std::invalid_argument("record_every must be >= 1");
  if (o.sample_every < 0) throw std::invalid_argument("sample_every must be >= 0");
  if (o.delay_steps < 0 || o.delay_steps > o.sample_every)
    throw std::invalid_argument("input_delay (delay_steps) must be between 0 and one sample (sample_every steps), and "
                                "only in the sampled mode");
  if (!(o.max_abs_state > 0.0)) throw std::invalid_argument("max_abs_state must be > 0");
  const double n = std::round(o.t_final / o.dt);
  if (n > 1e12) throw std::invalid_argument("t_final / dt is too large");
  return static_cast<long>(n);
}

/// Throws unless there are n signals (or none, if `or_none`); the message names `what`.
inline void require_signal_count(const std::vector<Signal>& signals, int n, const char* what, bool or_none = false) {
  if (static_cast<int>(signals.size()) == n || (or_none && signals.empty())) return;
  throw std::invalid_argument(std::string(what) + " must have " + std::to_string(n) + " signals" +
                              (or_none ? " or none" : "") + ", got " + std::to_string(signals.size()));
}

/// N signals of a fixed-step loop (disturbances, open-loop inputs) on its half-step grid
/// (SignalGrid): point j is t_j. The count is the caller's to check (require_signal_count).
template <int N>
class GridSignals {
 public:
  GridSignals(const std::vector<Signal>& signals, double dt) : grid_(signals, dt) {}
  const Eigen::Matrix<double, N, 1>& at(long j) noexcept {
    if (j < j_ || j > hold_) {  // constants and raw steps: as they were up to hold_
      grid_.seek(j);
      for (int i = 0; i < N; ++i) value_(i) = grid_.value(static_cast<std::size_t>(i));
      j_ = j;
      hold_ = grid_.unchanged_until(j);
    }
    return value_;
  }

 private:
  SignalGrid grid_;
  Eigen::Matrix<double, N, 1> value_ = Eigen::Matrix<double, N, 1>::Zero();
  long j_ = 0, hold_ = -1;  // value_ is that of points j_ .. hold_
};

/// The references of a controller (values and derivatives up to r_i) on the half-step grid of
/// a fixed-step loop; with no signals, the controller's constant reference. The count (NY or
/// none) is the caller's to check (require_signal_count).
template <class Ctrl, class Model>
class GridReference {
 public:
  using ReferenceState = typename Ctrl::ReferenceState;
  /// Grid points evaluated together when the loop reads the grid in order (32 steps of RK4:
  /// the paper's loop with reference_shaper=20 took 1.15x the constant set-point's time per step
  /// with blocks of 16 points, 1.09-1.11x with 64, 1.10-1.12x with 128 and 256; bench/README.md).
  static constexpr long kBlock = 64;

  GridReference(const std::vector<Signal>& signals, const Ctrl& controller, double dt)
      : grid_(signals, dt), value_(controller.reference_state()) {
    for (std::size_t i = 0; i < grid_.size() && i < shaped_.size(); ++i) {
      shaped_[i] = grid_.signal(i).shaped_steps_only(detail::at(Model::relative_degree, static_cast<int>(i)) + 1);
      steps_[i] = grid_.signal(i).steps().size();
      all_shaped_ = all_shaped_ && shaped_[i];
    }
    varying_ = grid_.size() > 0;
    all_shaped_ = all_shaped_ && varying_;
    block_.fill(value_);
    if (all_shaped_) {
      times_.resize(static_cast<std::size_t>(kBlock));
      decays_.resize(grid_.decay_count() * static_cast<std::size_t>(kBlock));
    }
  }
  /// The largest gap between reads [grid points] that is evaluated in blocks at that stride
  /// (a wider one reads a point at a time: anchor_every - 1 carried points at most).
  static constexpr long kMaxStride = SignalGrid::anchor_every;
  bool varying() const noexcept { return varying_; }
  const ReferenceState& at(long j) noexcept {
    if (!varying_) return value_;
    const long p = j - first_;
    if (stride_ == 1 && p >= 0 && p < filled_) {  // the continuous loop's stages
      last_ = j;
      return block_[static_cast<std::size_t>(p)];
    }
    if (j >= first_ && j <= hold_) {  // constants and raw steps: as they were up to hold_
      last_ = j;
      return block_[0];
    }
    return read(j);
  }
  /// at(j), for a loop that reads at a stride (a sampled loop's samples and records): the same
  /// values, the block's point read last or the next one at its stride found in line (in at,
  /// that code made the continuous loop's step 50 instructions longer, 2006 -> 2059).
  const ReferenceState& strided_at(long j) noexcept {
    if (varying_ && stride_ > 1) {
      if (j == next_ + stride_ && j <= j_) next_ = j, ++index_;
      if (j == next_) {
        last_ = j;
        return block_[static_cast<std::size_t>(index_)];
      }
    }
    return at(j);
  }
  /// The samples at which the reference changes -- where a fault monitor's settling window
  /// starts over (FaultMonitor::restart): for every step, raw or shaped, of the signals at a time
  /// s > 0, the first sample k of a loop sampled every `every` RK4 steps of `dt` (sample k at
  /// t = (k every) dt, the loop's own arithmetic) with t >= s, up to sample `last`; increasing,
  /// each once. Steps at or before t = 0 are the start, whose window is the monitor's
  /// start_sample. Sines and tables are trajectories the loop tracks, not changes.
  std::vector<long> change_samples(long every, double dt, long last) const {
    std::vector<long> out;
    const double period = static_cast<double>(every) * dt;
    for (std::size_t c = 0; c < grid_.size(); ++c)
      for (const Step& st : grid_.signal(c).steps()) {
        if (!(st.time > 0.0) || st.time > static_cast<double>(last) * period) continue;
        long k = std::max(1L, static_cast<long>(std::ceil(st.time / period)));
        while (k > 1 && static_cast<double>((k - 1) * every) * dt >= st.time) --k;
        while (static_cast<double>(k * every) * dt < st.time) ++k;
        if (k <= last) out.push_back(k);
      }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

 private:
  // Any read but a block's next point at stride 1 (the continuous loop's) or a held value: a point
  // of the block at its stride, else the grid refreshed at j.
  PI_ROBUST_NOINLINE const ReferenceState& read(long j) noexcept {
    if (j >= first_ && j <= j_ && stride_ > 1) {
      if (j < next_) next_ = first_, index_ = 0;  // read backwards: the block from its start
      while (next_ < j) next_ += stride_, ++index_;
      if (next_ == j) {
        last_ = j;
        return block_[static_cast<std::size_t>(index_)];
      }
    }
    refresh(j);
    last_ = j;
    return block_[0];
  }
  // Out of the loop's line (its caller is flattened), itself flattened with each output's order
  // a constant: the signal terms' loops unrolled. A read one to kMaxStride points past the one
  // before it (the continuous loop's stages: 1; a sampled loop's samples and records: 2 sample_every
  // or the like) evaluates kBlock points ahead at that stride, the grid's terms brought to them
  // term by term (SignalGrid::seek_block); any other read, one point. Since the grid's values at a point do
  // not depend on the reads before it, neither block size nor stride changes a value: a loop whose
  // records read the reference gets the same values as one whose records do not. An output whose
  // signal is a constant and shaped steps of order r_i + 1 (what reference_shaper makes) skips
  // the general evaluation's dispatch: the same terms, summed in the same order, with the number
  // of terms and the derivative order compile-time constants, into a local; when every output's
  // is, the block goes through evaluate_shaped_block (issue 26; the paper's loop, continuous:
  // 2468 -> 2175 instructions per RK4 step, 1.235x -> 1.084x the constant set-point; sampled every
  // step: 1.077x, bench/README.md).
  PI_ROBUST_NOINLINE PI_ROBUST_FLATTEN void refresh(long j) noexcept {
    const long gap = j - last_;
    const bool ahead = gap >= 1 && gap <= kMaxStride && !grid_.piecewise_constant();
    const long n = ahead ? kBlock : 1, stride = ahead ? gap : 1;
    if (ahead && all_shaped_) {
      grid_.seek_block(j, kBlock, stride, times_.data(), decays_.data());
      evaluate_shaped_block();
    } else {
      for (long p = 0; p < n; ++p) {
        grid_.seek(j + p * stride);
        evaluate(block_[static_cast<std::size_t>(p)]);
      }
    }
    first_ = next_ = j;
    index_ = 0;
    filled_ = n;
    stride_ = stride;
    j_ = j + (n - 1) * stride;
    hold_ = grid_.unchanged_until(j);  // j itself unless piecewise constant
  }
  // Every output a constant and shaped steps of order r_i + 1 (what reference_shaper makes):
  // the block's points W at a time in the lanes of a Lanes<4> (one AVX2 vector where the CPU
  // has it), each lane the arithmetic of `evaluate` (the same terms in the same order, so the
  // same values to the bit), each step's constants loaded once a block.
  PI_ROBUST_LANE_CLONES_4 void evaluate_shaped_block() noexcept {
#if defined(PI_ROBUST_HAS_LANES)
    using S = Lanes<4>;
#else
    using S = double;
#endif
    constexpr int W = lane_width_v<S>;
    const auto load = [](const double* v) {
      S x;
      if constexpr (W == 1) {
        x = v[0];
      } else {
        for (int l = 0; l < W; ++l) x.set(l, v[l]);
      }
      return x;
    };
    static_for<Model::NY>([&](auto index) {
      constexpr int i = decltype(index)::value;
      constexpr int r = detail::at(Model::relative_degree, i);
      constexpr int off = detail::at(Ctrl::reference_offset, i);
      constexpr long groups = kBlock / W;  // of W points
      if constexpr (r + 1 <= kMaxDerivative) {
        const Signal& sig = grid_.signal(static_cast<std::size_t>(i));
        const double* decay = decays_.data() + grid_.first_decay(static_cast<std::size_t>(i)) * kBlock;
        // acc[q (r + 1) + k]: derivative k at the points of group q (a local, so the stores into
        // it do not make the compiler reload the step's constants)
        std::array<S, static_cast<std::size_t>(groups * (r + 1))> acc;
        for (long q = 0; q < groups; ++q)
          for (int k = 0; k <= r; ++k) acc[static_cast<std::size_t>(q * (r + 1) + k)] = k == 0 ? sig.constant() : 0.0;
        for (std::size_t s = 0; s < steps_[static_cast<std::size_t>(i)]; ++s) {
          const Signal::StepShape shape = sig.shape(s);
          const double* ds = decay + static_cast<long>(s) * kBlock;
          for (long q = 0; q < groups; ++q) {
            const long p = q * W;
            S* out = acc.data() + q * (r + 1);
            if (times_[static_cast<std::size_t>(p)] >= shape.time()) {
              shape.template add_begun<r + 1>(load(times_.data() + p), r, load(ds + p), out);
            } else if (times_[static_cast<std::size_t>(p + W - 1)] >= shape.time()) {  // begins within the group
              for (int l = 0; l < W; ++l) {
                std::array<double, static_cast<std::size_t>(r + 1)> one{};
                shape.template add_known<r + 1>(times_[static_cast<std::size_t>(p + l)], r, ds[p + l], one.data());
                for (int k = 0; k <= r; ++k) {
                  if constexpr (W == 1) {
                    out[k] += one[static_cast<std::size_t>(k)];
                  } else {
                    out[k].set(l, out[k][l] + one[static_cast<std::size_t>(k)]);
                  }
                }
              }
            }
          }
        }
        for (long q = 0; q < groups; ++q)
          for (int l = 0; l < W; ++l) {
            double* value = block_[static_cast<std::size_t>(q * W + l)].data() + off;
            for (int k = 0; k <= r; ++k) {
              if constexpr (W == 1) {
                value[k] = acc[static_cast<std::size_t>(q * (r + 1) + k)];
              } else {
                value[k] = acc[static_cast<std::size_t>(q * (r + 1) + k)][l];
              }
            }
          }
      }
    });
  }
  void evaluate(ReferenceState& value) noexcept {
    static_for<Model::NY>([&](auto index) {
      constexpr int i = decltype(index)::value;
      constexpr int r = detail::at(Model::relative_degree, i);
      double* out = value.data() + detail::at(Ctrl::reference_offset, i);
      if constexpr (r + 1 > kMaxDerivative) {  // no shaped step has that order
        grid_.derivatives(static_cast<std::size_t>(i), r, out);
      } else if (shaped_[static_cast<std::size_t>(i)]) {
        const Signal& sig = grid_.signal(static_cast<std::size_t>(i));
        const double* decay = grid_.decays(static_cast<std::size_t>(i));
        const double t = grid_.time();
        std::array<double, static_cast<std::size_t>(r + 1)> acc{};  // a local: no stores through out per term
        acc[0] = sig.constant();
        for (std::size_t s = 0; s < steps_[static_cast<std::size_t>(i)]; ++s)
          sig.shape(s).template add_known<r + 1>(t, r, decay[s], acc.data());
        for (int k = 0; k <= r; ++k) out[k] = acc[static_cast<std::size_t>(k)];
      } else {
        grid_.derivatives(static_cast<std::size_t>(i), r, out);
      }
    });
  }
  SignalGrid grid_;
  ReferenceState value_;  // the controller's constant reference (no signals)
  std::array<ReferenceState, static_cast<std::size_t>(kBlock)> block_;  // grid points first_ .. first_ + filled_ - 1
  std::array<bool, static_cast<std::size_t>(Model::NY)> shaped_{};
  std::array<std::size_t, static_cast<std::size_t>(Model::NY)> steps_{};  // each signal's steps
  bool varying_ = false;          // there are signals
  bool all_shaped_ = true;        // every output's signal a constant and shaped steps of order r_i + 1
  std::vector<double> times_, decays_;  // seek_block's, when all_shaped_
  long first_ = 0, filled_ = 0, stride_ = 1;  // block_[p]: grid point first_ + p stride_
  long next_ = 0, index_ = 0;                 // a point of the block (stride_ > 1) and its entry
  long last_ = -1;                            // the point read last
  long hold_ = -1;                            // block_[0] holds up to here (SignalGrid::unchanged_until)
  long j_ = -1;                               // the grid's point, the block's last
};

inline std::string describe_failure(double t, long step, long steps, const std::string& why) {
  char head[160];
  std::snprintf(head, sizeof head, "simulation diverged at t = %.9g s (RK4 step %ld of %ld): ", t, step, steps);
  return head + why;
}

template <class V>
std::string state_problem(const V& x, double bound, const char* what) {
  if (!x.allFinite()) return std::string(what) + " became non-finite (NaN or inf)";
  const double peak = x.cwiseAbs().maxCoeff();
  if (peak > bound) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "%s reached |x|_inf = %.3g, above max_abs_state = %.3g", what, peak, bound);
    return buf;
  }
  return {};
}

/// A sampled loop must call `step` at the rate the controller was discretized for, when known.
template <class Ctrl>
void check_sample_time(const Ctrl& controller, const SimulationOptions& opt) {
  if (opt.sample_every <= 0 || !std::isfinite(controller.sample_time())) return;
  const double ts = static_cast<double>(opt.sample_every) * opt.dt;
  if (!(std::abs(controller.sample_time() - ts) <= 1e-8 * ts)) {  // looser than Python's multiple_of
    char msg[200];
    std::snprintf(msg, sizeof msg,
                  "the controller was discretized for a sample time of %.9g s, the loop samples every %.9g s "
                  "(sample_every * dt)",
                  controller.sample_time(), ts);
    throw std::invalid_argument(msg);
  }
}

/// Throws unless opt's integrators fit the model (SimulationOptions::integrators), naming what
/// does not.
template <class Model>
void check_integrators(const SimulationOptions& opt) {
  const InputIntegrators& xi = opt.integrators;
  const auto n = static_cast<std::size_t>(xi.states());
  const auto fail = [](const std::string& why) { throw std::invalid_argument("integrators: " + why); };
  if (n == 0) {
    if (!opt.integrator_states.empty() || !opt.integrator_inputs.empty())
      fail("integrator_states and integrator_inputs must be empty without integrators");
    return;
  }
  if (opt.sample_every == 0)
    fail("the controller's integrators need the sampled mode (in continuous time they are states of the plant)");
  if (xi.inputs() != Model::NU)
    fail("they act on " + std::to_string(xi.inputs()) + " inputs, the model has " + std::to_string(Model::NU));
  if (opt.integrator_states.size() != n || opt.integrator_inputs.size() != n)
    fail("integrator_states and integrator_inputs must have one entry per integrator (" + std::to_string(n) +
         "), got " + std::to_string(opt.integrator_states.size()) + " and " +
         std::to_string(opt.integrator_inputs.size()));
  for (std::size_t i = 0; i < n; ++i) {
    const int s = opt.integrator_states[i], u = opt.integrator_inputs[i], p = xi.position(static_cast<int>(i));
    if (s < 0 || s >= Model::NX) fail("integrator_states must be in [0, " + std::to_string(Model::NX) + ")");
    for (std::size_t j = 0; j < i; ++j)
      if (opt.integrator_states[j] == s) fail("state " + std::to_string(s) + " is given twice");
    if (u < -1 || u >= Model::NU) fail("integrator_inputs must be -1 or in [0, " + std::to_string(Model::NU) + ")");
    if (p >= Model::NM)
      fail("integrator " + std::to_string(i) + " at measurement position " + std::to_string(p) +
           ", the model measures " + std::to_string(Model::NM) + " signals");
    for (std::size_t k = 0; k < opt.faults.size(); ++k) {
      const SignalFault& f = opt.faults[k];
      const bool actuator = f.kind == FaultKind::kActuatorBias || f.kind == FaultKind::kActuatorGain;
      if ((actuator && u >= 0 && f.index == u) || (!actuator && f.index == p))
        throw std::invalid_argument("faults[" + std::to_string(k) + "]: " +
                                    (actuator ? "input " : "measured signal ") + std::to_string(f.index) +
                                    " is a dynamic extension's integrator, the controller's own (known exactly, no "
                                    "sensor, no actuator of its own): a fault cannot act on it");
    }
  }
}

/// Every argument check of a closed-loop run: run_closed_loop makes them, and simulate_batch
/// makes them for each run before any thread starts. Returns the number of RK4 steps.
template <class Model, class Observers>
long check_run(const IoLinearizingController<Model, Observers>& controller, const std::vector<Signal>& disturbance,
               const std::vector<Signal>& reference, const typename Model::State& x0,
               const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
               const SimulationOptions& opt, const std::vector<PlantChange<Model>>& changes = {}) {
  constexpr int NM = Model::NM;
  const long steps = checked_steps(opt);
  require_finite(x0, "x0");
  require_finite(z0, "z0");
  require_signal_count(disturbance, Model::ND, "disturbance");
  require_signal_count(reference, Model::NY, "reference", true);
  if (opt.sample_every == 0 && (!opt.noise_std.empty() || !opt.dropouts.empty()))
    throw std::invalid_argument("measurement noise and dropouts need the sampled mode (a sample time)");
  if (!opt.noise_std.empty() && static_cast<int>(opt.noise_std.size()) != NM)
    throw std::invalid_argument("noise_std must have " + std::to_string(NM) + " entries (one per measured signal)");
  for (const MeasurementDropout& drop : opt.dropouts)
    if (drop.channel < 0 || drop.channel >= NM)
      throw std::invalid_argument("dropout channel must be in [0, " + std::to_string(NM) + ")");
  check_sample_time(controller, opt);
  check_faults<Model>(opt.faults, changes, static_cast<double>(steps) * opt.dt);
  check_integrators<Model>(opt);
  return steps;
}

inline void truncate(SimulationLog& log, Eigen::Index n) {
  log.t.conservativeResize(n);
  if (log.status.size() > 0) log.status.conservativeResize(n);
  for (Eigen::MatrixXd* m : {&log.x, &log.u, &log.y, &log.x_hat, &log.d, &log.d_hat, &log.z, &log.reference})
    m->conservativeResize(m->rows(), n);
}

}  // namespace detail

/// How a closed-loop run ended.
struct LoopOutcome {
  bool diverged = false;
  double failure_time = std::numeric_limits<double>::quiet_NaN();
  long steps = 0;  ///< RK4 steps completed
  std::string message;
  double alarm_time = std::numeric_limits<double>::quiet_NaN();  ///< the fault monitor's first alarm [s]
  int alarm_channel = -1;  ///< its residual channel; -1 if none
  long alarm_samples = 0;  ///< samples with some channel in alarm
  /// The instants [s] at which the reference changed (GridReference::change_samples: the
  /// samples, or in continuous time the RK4 instants, first to see a step), up to where the
  /// run got; in the sampled mode the monitor restarted at each.
  std::vector<double> reference_changes;
};

namespace detail {

inline LoopOutcome failed(long steps, double t, long i, const std::string& why) {
  LoopOutcome out;
  out.diverged = true;
  out.failure_time = t;
  out.steps = i;
  out.message = describe_failure(t, i, steps, why);
  return out;
}

/// The instants [s] of the change samples `k` (of a loop sampled every `every` RK4 steps of `dt`)
/// that a run of `done` RK4 steps reached: LoopOutcome::reference_changes.
inline std::vector<double> change_times(const std::vector<long>& k, long every, double dt, long done) {
  std::vector<double> out;
  for (long c : k)
    if (c * every <= done) out.push_back(static_cast<double>(c * every) * dt);
  return out;
}

inline LoopOutcome completed(long steps) {
  LoopOutcome out;
  out.steps = steps;
  return out;
}

/// Completes a log with the outcome; truncated to the `recorded` records if the run diverged.
inline void finish_log(SimulationLog& log, const LoopOutcome& outcome, Eigen::Index recorded) {
  log.diverged = outcome.diverged;
  log.failure_time = outcome.failure_time;
  log.steps = outcome.steps;
  log.message = outcome.message;
  log.alarm_time = outcome.alarm_time;
  log.alarm_channel = outcome.alarm_channel;
  log.alarm_samples = outcome.alarm_samples;
  log.reference_changes = outcome.reference_changes;
  if (outcome.diverged) truncate(log, recorded);
}

/// The evaluations that stop a simulated run: the law could not give an input (a real loop
/// holds the previous one and goes on; a simulation says so and stops).
constexpr unsigned kStopFlags = kSingularDecoupling | kNonFiniteInput | kReconstructionFailed;

inline std::string stop_message(unsigned status) {
  if (status & kReconstructionFailed)
    return "the state reconstruction x^ = Phi^-1(chains, measured states, zero-dynamics coordinates) failed (no "
           "convergence or a singular Jacobian): the estimates left the region where the chain map can be inverted";
  return "the decoupling matrix Gamma(x^) became singular to working precision (rcond below min_rcond), x^ crossed "
         "a surface where it is singular (a factor of det Gamma changed sign: the model's singular_factors), or the "
         "law gave a non-finite input";
}

// The two loops of run_closed_loop, each a function of its own, so that the continuous one can be
// flattened (PI_ROBUST_FLATTEN) without inlining the sampled branch's generators into it. Measured
// with the LogSink and a null sink in one program, pinned to one CPU: 156-164 ns a step without
// flattening, 117-121 (null sink) and 127-131 (LogSink) with it.

#if defined(__GNUC__) || defined(__clang__)
#define PI_ROBUST_COLD __attribute__((noinline, cold))
#else
#define PI_ROBUST_COLD
#endif

/// One continuous-time stage of a loop with faults (faults.hpp) at the stage time ts; returns
/// the evaluation's status. Out of line, so that the flattened fault-free loop is the code it
/// was before faults existed (measured with callgrind: inlined, it cost 7 % more instructions
/// per step without any fault).
template <class Model, class Observers>
PI_ROBUST_COLD unsigned faulty_stage(const FaultedPlant<Model>& faults,
                                     const IoLinearizingController<Model, Observers>& controller, double ts,
                                     const typename Model::State& xk,
                                     const typename IoLinearizingController<Model, Observers>::ObserverState& zk,
                                     const typename Model::Disturbance& d,
                                     const typename IoLinearizingController<Model, Observers>::ReferenceState& r,
                                     typename IoLinearizingController<Model, Observers>::Evaluation& out,
                                     typename Model::State& dx,
                                     typename IoLinearizingController<Model, Observers>::ObserverState& dz) {
  typename Model::Measurement y;
  const Model& true_plant = faults.at(ts);
  true_plant.measure(xk, y);
  faults.sensor(ts, y);
  controller.law(y, zk, r, out);
  controller.observer_derivative(y, zk, out, dz);
  typename Model::Input acting;
  faults.input(ts, out.u, acting);
  true_plant.dynamics(xk, acting, d, dx);
  return out.status;
}

template <class Model>
PI_ROBUST_COLD void faulty_measure(const FaultedPlant<Model>& faults, double t, typename Model::Measurement& y) {
  faults.sensor(t, y);
}

// Continuous time: [x; z] is one ODE, integrated by the classical RK4 (the formulas of
// Rk4<N>, written out here over x and z side by side so nothing is packed or copied), with
// the law evaluated at every stage. The first stage of step i is the evaluation at instant
// i, so a sink gets it without an extra law evaluation. Signals come from the half-step
// grid (SignalGrid): the last stage is at t_{i+1} = (i + 1) dt (not t_i + dt, which may
// differ in the last bit), shared with the next step's first stage.
template <class Model, class Observers, class Sink>
PI_ROBUST_FLATTEN LoopOutcome continuous_loop(
    const Model& plant, const IoLinearizingController<Model, Observers>& controller, GridSignals<Model::ND>& dist,
    GridReference<IoLinearizingController<Model, Observers>, Model>& refs, const typename Model::State& x0,
    const typename IoLinearizingController<Model, Observers>::ObserverState& z0, const SimulationOptions& opt,
    long steps, Sink& sink, const FaultedPlant<Model>& faults) {
  using Ctrl = IoLinearizingController<Model, Observers>;
  using State = typename Model::State;
  using ObserverState = typename Ctrl::ObserverState;
  using Disturbance = typename Model::Disturbance;
  using ReferenceState = typename Ctrl::ReferenceState;
  const double h = opt.dt, half = 0.5 * opt.dt, sixth = opt.dt / 6.0;
  State x = x0, xs, k1x, k2x, k3x, k4x;
  ObserverState z = z0, zs, k1z, k2z, k3z, k4z;
  typename Ctrl::Evaluation ev = controller.initial_evaluation(), e = ev;
  Disturbance d0 = dist.at(0), dm, d1;
  ReferenceState r0 = refs.at(0), rm, r1;
  unsigned status = 0;
  const bool faulty = faults.any();
  // ts: the stage's time, for the faults only (the signals come from the grid)
  auto stage = [&](double ts, const State& xk, const ObserverState& zk, const Disturbance& d,
                   const ReferenceState& r, typename Ctrl::Evaluation& out, State& dx, ObserverState& dz) {
    if (faulty) {
      status |= faulty_stage(faults, controller, ts, xk, zk, d, r, out, dx, dz);
      return;
    }
    typename Ctrl::Measurement y;
    plant.measure(xk, y);
    controller.law(y, zk, r, out);
    status |= out.status;
    controller.observer_derivative(y, zk, out, dz);
    plant.dynamics(xk, out.u, d, dx);
  };
  for (long i = 0;; ++i) {
    const double t = static_cast<double>(i) * h;
    typename Ctrl::Measurement y;
    plant.measure(x, y);
    if (faulty) faulty_measure(faults, t, y);
    if (i == steps) {
      if (sink.wants(i)) {
        controller.law(y, z, r0, ev);
        sink.add(t, x, z, ev, y, r0, d0);
      }
      break;
    }
    status = 0;
    stage(t, x, z, d0, r0, ev, k1x, k1z);
    if (sink.wants(i)) sink.add(t, x, z, ev, y, r0, d0);
    dm = dist.at(2 * i + 1);
    rm = refs.at(2 * i + 1);
    xs = x + half * k1x;
    zs = z + half * k1z;
    stage(t + half, xs, zs, dm, rm, e, k2x, k2z);
    xs = x + half * k2x;
    zs = z + half * k2z;
    stage(t + half, xs, zs, dm, rm, e, k3x, k3z);
    const double t_next = static_cast<double>(i + 1) * h;
    d1 = dist.at(2 * i + 2);
    r1 = refs.at(2 * i + 2);
    xs = x + h * k3x;
    zs = z + h * k3z;
    stage(t_next, xs, zs, d1, r1, e, k4x, k4z);
    x += sixth * (k1x + 2.0 * (k2x + k3x) + k4x);
    z += sixth * (k1z + 2.0 * (k2z + k3z) + k4z);
    d0 = d1;
    r0 = r1;
    if (!((x.array().abs() <= opt.max_abs_state).all() && z.allFinite()) ||
        (status & kStopFlags)) {
      std::string why = detail::state_problem(x, opt.max_abs_state, "the plant state");
      if (why.empty() && !z.allFinite()) why = "the observer state became non-finite";
      if (why.empty()) why = stop_message(status);
      return failed(steps, t_next, i + 1, why);
    }
  }
  return completed(steps);
}

// A dynamic extension's integrators in the sampled loop (SimulationOptions::integrators).
/// The integrators at x0's values of their states.
template <class State>
PI_ROBUST_COLD void start_integrators(InputIntegrators& xi, const SimulationOptions& opt, const State& x0) {
  Eigen::VectorXd start(xi.states());
  for (int k = 0; k < xi.states(); ++k) start(k) = x0(opt.integrator_states[static_cast<std::size_t>(k)]);
  xi.reset(start);
}
/// The integrators' measurements: their values, known exactly.
template <class Measurement>
void measure_integrators(const InputIntegrators& xi, Measurement& y) noexcept {
  for (int k = 0; k < xi.states(); ++k) y(xi.position(k)) = xi.state()(k);
}
/// The integrators' states in x at this sample (a delayed input's own state is set when its held
/// value applies, hold_inputs), then u_k = C xi_k + D v_k and xi_k+1.
template <class Input, class State>
void advance_integrators(InputIntegrators& xi, const SimulationOptions& opt, const Input& v, Input& u,
                         State& x) noexcept {
  for (int k = 0; k < xi.states(); ++k)
    if (opt.integrator_inputs[static_cast<std::size_t>(k)] < 0)
      x(opt.integrator_states[static_cast<std::size_t>(k)]) = xi.state()(k);
  xi.advance(v, u);
}
/// The plant's delayed inputs held at u: each is its chain's first state.
template <class Input, class State>
void hold_inputs(const SimulationOptions& opt, const Input& u, State& x) noexcept {
  for (std::size_t k = 0; k < opt.integrator_inputs.size(); ++k)
    if (opt.integrator_inputs[k] >= 0) x(opt.integrator_states[k]) = u(opt.integrator_inputs[k]);
}

// Sampled data: y_k read (noise, dropouts), u_k computed and held over sample_every RK4 steps.
template <class Model, class Observers, class Sink>
LoopOutcome sampled_loop(const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                         GridSignals<Model::ND>& dist,
                         GridReference<IoLinearizingController<Model, Observers>, Model>& refs,
                         const typename Model::State& x0,
                         const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                         const SimulationOptions& opt, long steps, Sink& sink, const FaultedPlant<Model>& faults,
                         typename IoLinearizingController<Model, Observers>::Monitor* monitor_out) {
  using Ctrl = IoLinearizingController<Model, Observers>;
  using State = typename Model::State;
  const bool faulty = faults.any();
  Ctrl ctrl(controller);
  State x = x0;
  typename Ctrl::Measurement y_k;
  plant.measure(x, y_k);
  ctrl.reset(y_k);  // a fresh start: held input zero, x^ at the model's warm start
  ctrl.set_observer_state(z0);
  typename Ctrl::ObserverState z_k = z0;
  typename Model::Input u = Model::Input::Zero();
  typename Ctrl::Evaluation ev = ctrl.last_evaluation();  // set at the first sample (i = 0)
  const double h = opt.dt;
  Rk4<Model::NX> rk4;
  std::mt19937_64 rng(opt.noise_seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  long next_sample = 0;
  typename Model::Input u_pending = Model::Input::Zero();  // computed, not yet applied (input_delay)
  long apply_at = -1;
  // a dynamic extension's integrators in the controller (SimulationOptions::integrators), from x0's
  InputIntegrators xi = opt.integrators;
  const bool integrators = xi.states() > 0;
  typename Model::Input held = Model::Input::Zero();  // u_k = C xi_k + D v_k, the plant's inputs
  if (integrators) start_integrators(xi, opt, x0);
  // a reference step restarts the monitor's settling window at the first sample that sees it
  const std::vector<long> changes = refs.change_samples(opt.sample_every, h, steps / opt.sample_every);
  std::size_t next_change = 0;
  // the outcome with what the fault monitor saw (sample k of the monitor is at t = k * Ts) and
  // the reference changes the run got to
  auto with_monitor = [&](LoopOutcome out) {
    out.reference_changes = change_times(changes, opt.sample_every, h, out.steps);
    const auto& mon = ctrl.monitor();
    if (mon.alarm_sample() >= 0) {
      out.alarm_time = static_cast<double>(mon.alarm_sample() * opt.sample_every) * h;
      out.alarm_channel = mon.alarm_channel();
    }
    out.alarm_samples = mon.alarm_samples();
    if (monitor_out) *monitor_out = mon;
    return out;
  };
  for (long i = 0;; ++i) {
    const double t = static_cast<double>(i) * h;
    if (i == apply_at) {  // before a new sample: a delay of one sample applies u_k-1 at t_k
      u = u_pending;
      if (integrators) hold_inputs(opt, held, x);
    }
    if (i == next_sample) {
      next_sample += opt.sample_every;
      if (faulty) {
        faults.at(t).measure(x, y_k);
        faults.sensor(t, y_k);
      } else {
        plant.measure(x, y_k);
      }
      for (std::size_t j = 0; j < opt.noise_std.size(); ++j)
        y_k(static_cast<Eigen::Index>(j)) += opt.noise_std[j] * gauss(rng);
      for (const MeasurementDropout& drop : opt.dropouts)
        if (t >= drop.start && t < drop.end) y_k(drop.channel) = std::numeric_limits<double>::quiet_NaN();
      if (integrators) measure_integrators(xi, y_k);
      z_k = ctrl.observer_state();
      if (refs.varying()) ctrl.set_reference_state(refs.strided_at(2 * i));
      if (next_change < changes.size() && changes[next_change] * opt.sample_every == i) {
        ctrl.restart_monitor();
        ++next_change;
      }
      if (opt.delay_steps == 0) {
        u = ctrl.step(y_k);
        if (integrators) {
          advance_integrators(xi, opt, u, held, x);
          hold_inputs(opt, held, x);
        }
      } else {
        u_pending = ctrl.step(y_k);
        if (integrators) advance_integrators(xi, opt, u_pending, held, x);  // held from apply_at on
        apply_at = i + opt.delay_steps;
      }
      if (ctrl.current_form()) z_k = ctrl.corrected_state();  // the state u_k was computed from
      ev = ctrl.last_evaluation();
      if (!ctrl.observer_state().allFinite())
        return with_monitor(failed(steps, t, i, "the controller produced a non-finite observer state"));
      if (ev.status & kStopFlags) return with_monitor(failed(steps, t, i, stop_message(ev.status)));
    }
    if (sink.wants(i)) sink.add(t, x, z_k, ev, y_k, refs.strided_at(2 * i), dist.at(2 * i));
    if (i == steps) break;
    // the plant over one step with u held, its disturbances on the signal grid
    if (faulty || integrators) {
      rk4.step_on_grid(
          [&](int k, const State& s, State& ds) {
            const double ts = k == 2 ? static_cast<double>(i + 1) * h : t + 0.5 * k * h;
            if (faulty) {
              typename Model::Input acting;
              faults.input(ts, u, acting);
              faults.at(ts).dynamics(s, acting, dist.at(2 * i + k), ds);
            } else {
              plant.dynamics(s, u, dist.at(2 * i + k), ds);
            }
            for (const int state : opt.integrator_states) ds(state) = 0.0;  // the controller's: held
          },
          h, x);
    } else {
      rk4.step_on_grid([&](int k, const State& s, State& ds) { plant.dynamics(s, u, dist.at(2 * i + k), ds); }, h, x);
    }
    if (!(x.array().abs() <= opt.max_abs_state).all())
      return with_monitor(failed(steps, static_cast<double>(i + 1) * h, i + 1,
                                 detail::state_problem(x, opt.max_abs_state, "the plant state")));
  }
  return with_monitor(completed(steps));
}

}  // namespace detail

/// The closed loop, once for every consumer of it (the log of `simulate`, the online metrics of
/// the batch). At every RK4 instant i (t = i dt, i = 0 .. steps) it asks `sink.wants(i)`; if so
/// it calls `sink.add(t, x, z, ev, y, ref, d)` with the plant state, the observer state the
/// evaluation used, the evaluation (u, x^, observer inputs, status), the measurement the
/// controller received, the references (values and derivatives) and the disturbance. In
/// continuous time the evaluation handed over is the first RK4 stage's (no extra law
/// evaluation), except at the final instant, which has no step after it.
///
/// The plant (the "true" system) may differ from the controller's nominal model, e.g. in its
/// parameters. `reference`: one signal per output (values and derivatives are fed forward), or
/// empty for the controller's constant reference. `opt.faults` and `plant_changes` (in time
/// order) inject faults into the true loop (faults.hpp); the controller does not know them.
/// Throws std::invalid_argument for invalid options, faults or a non-finite x0 / z0; never on
/// divergence: the outcome says when and why. In the sampled mode, a monitor set on the
/// controller (set_monitor) runs in every step; the outcome carries its first alarm, and
/// `monitor_out`, if given, receives its final state (statistics' peaks, residual moments).
template <class Model, class Observers, class Sink>
LoopOutcome run_closed_loop(const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                            const std::vector<Signal>& disturbance, const std::vector<Signal>& reference,
                            const typename Model::State& x0,
                            const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                            const SimulationOptions& opt, Sink& sink,
                            const std::vector<PlantChange<Model>>& plant_changes = {},
                            typename IoLinearizingController<Model, Observers>::Monitor* monitor_out = nullptr) {
  using Ctrl = IoLinearizingController<Model, Observers>;
  const long steps = detail::check_run(controller, disturbance, reference, x0, z0, opt, plant_changes);
  detail::GridSignals<Model::ND> dist(disturbance, opt.dt);
  detail::GridReference<Ctrl, Model> refs(reference, controller, opt.dt);
  const detail::FaultedPlant<Model> faults(plant, plant_changes, opt.faults, opt.dt);
  if (opt.sample_every > 0)
    return detail::sampled_loop(plant, controller, dist, refs, x0, z0, opt, steps, sink, faults, monitor_out);
  LoopOutcome out = detail::continuous_loop(plant, controller, dist, refs, x0, z0, opt, steps, sink, faults);
  out.reference_changes = detail::change_times(refs.change_samples(1, opt.dt, steps), 1, opt.dt, out.steps);
  return out;
}

namespace detail {

/// The sink of `simulate`: every record_every-th instant into a SimulationLog.
template <class Model, class Observers>
class LogSink {
 public:
  using Ctrl = IoLinearizingController<Model, Observers>;

  /// Records into `out`, sized for the run; storage of the same size is reused (Eigen's resize
  /// keeps it), so a log simulated into again allocates nothing.
  LogSink(const Ctrl& controller, long steps, long record_every, SimulationLog& out)
      : log(out), controller_(controller), every_(record_every) {
    const Eigen::Index records = steps / record_every + 1;
    log.t.resize(records);
    log.status.resize(records);
    log.x.resize(Model::NX, records);
    log.u.resize(Model::NU, records);
    log.y.resize(Model::NM, records);
    log.x_hat.resize(Model::NX, records);
    log.d.resize(Model::ND, records);
    log.d_hat.resize(Model::ND, records);
    log.z.resize(Ctrl::NZ, records);
    log.reference.resize(Model::NY, records);
  }

  bool wants(long i) const noexcept { return i == next_; }  // every_-th instants, without a division

  void add(double t, const typename Model::State& x, const typename Ctrl::ObserverState& z,
           const typename Ctrl::Evaluation& ev, const typename Ctrl::Measurement& y,
           const typename Ctrl::ReferenceState& ref, const typename Model::Disturbance& d) {
    log.t(col_) = t;
    log.status(col_) = static_cast<int>(ev.status);
    put<Model::NX>(log.x, x);
    put<Model::NU>(log.u, ev.u);
    put<Model::NM>(log.y, y);
    put<Model::NX>(log.x_hat, ev.x_hat);
    put<Model::ND>(log.d, d);
    typename Model::Disturbance d_hat;
    controller_.disturbance_estimate(z, ev.x_hat, d_hat);
    put<Model::ND>(log.d_hat, d_hat);
    put<Ctrl::NZ>(log.z, z);
    put<Model::NY>(log.reference, Ctrl::reference_values(ref));
    ++col_;
    next_ += every_;
  }

  /// Completes the log with the outcome; truncated to what was recorded if the run diverged.
  void finish(const LoopOutcome& outcome) { finish_log(log, outcome, col_); }

  SimulationLog& log;

 private:
  /// Column col_ of m (N rows by construction) through a fixed-size map: the copy of a record
  /// without the run-time size and alignment checks of a dynamic block (which cost more than
  /// the copy itself when every RK4 step is logged).
  template <int N, class V>
  void put(Eigen::MatrixXd& m, const V& v) noexcept {
    Eigen::Map<Eigen::Matrix<double, N, 1>>(m.data() + col_ * N) = v;
  }

  const Ctrl& controller_;
  long every_;
  long next_ = 0;  ///< the next instant to record
  Eigen::Index col_ = 0;
};

}  // namespace detail

/// Closed-loop simulation (see run_closed_loop) logged every `opt.record_every` RK4 steps into
/// `log`, whose storage is reused when it already has the run's sizes: a program that simulates
/// again and again into one log allocates nothing for it after the first run (a fresh log of a
/// long run can cost more in page faults than the loop, when the allocator returns it to the OS
/// each time). Everything in `log` is overwritten. Throws like run_closed_loop.
template <class Model, class Observers>
void simulate_into(SimulationLog& log, const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                   const std::vector<Signal>& disturbance, const std::vector<Signal>& reference,
                   const typename Model::State& x0,
                   const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                   const SimulationOptions& opt, const std::vector<PlantChange<Model>>& plant_changes = {}) {
  detail::LogSink<Model, Observers> sink(controller, detail::checked_steps(opt), opt.record_every, log);
  sink.finish(run_closed_loop(plant, controller, disturbance, reference, x0, z0, opt, sink, plant_changes));
}

/// Closed-loop simulation (see run_closed_loop) logged every `opt.record_every` RK4 steps.
template <class Model, class Observers>
SimulationLog simulate(const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                       const std::vector<Signal>& disturbance, const std::vector<Signal>& reference,
                       const typename Model::State& x0,
                       const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                       const SimulationOptions& opt, const std::vector<PlantChange<Model>>& plant_changes = {}) {
  SimulationLog log;
  simulate_into(log, plant, controller, disturbance, reference, x0, z0, opt, plant_changes);
  return log;
}

/// Closed-loop simulation with the controller's constant reference.
template <class Model, class Observers>
SimulationLog simulate(const Model& plant, const IoLinearizingController<Model, Observers>& controller,
                       const std::vector<Signal>& disturbance, const typename Model::State& x0,
                       const typename IoLinearizingController<Model, Observers>::ObserverState& z0,
                       const SimulationOptions& opt) {
  return simulate(plant, controller, disturbance, std::vector<Signal>{}, x0, z0, opt);
}

/// Open-loop simulation of the plant under given input signals: the check of the integrator
/// against an independent solver. The log holds t, x, u, y and d.
template <class Model>
SimulationLog simulate_open_loop(const Model& plant, const std::vector<Signal>& input,
                                 const std::vector<Signal>& disturbance, const typename Model::State& x0,
                                 const SimulationOptions& opt) {
  constexpr int NX = Model::NX, NM = Model::NM, NU = Model::NU, ND = Model::ND;
  const long steps = detail::checked_steps(opt);
  detail::require_finite(x0, "x0");
  detail::require_signal_count(disturbance, ND, "disturbance");
  detail::require_signal_count(input, NU, "input");
  detail::GridSignals<ND> dist(disturbance, opt.dt);
  detail::GridSignals<NU> inp(input, opt.dt);
  const Eigen::Index records = steps / opt.record_every + 1;
  SimulationLog log;
  log.t.resize(records);
  log.x.resize(NX, records);
  log.u.resize(NU, records);
  log.y.resize(NM, records);
  log.d.resize(ND, records);
  Eigen::Index col = 0;
  typename Model::State x = x0;
  Rk4<NX> rk4;
  for (long i = 0;; ++i) {
    const double t = static_cast<double>(i) * opt.dt;
    if (i % opt.record_every == 0) {
      log.t(col) = t;
      log.x.col(col) = x;
      log.u.col(col) = inp.at(2 * i);
      typename Model::Measurement y;
      plant.measure(x, y);
      log.y.col(col) = y;
      log.d.col(col) = dist.at(2 * i);
      ++col;
    }
    if (i == steps) break;
    rk4.step_on_grid(
        [&](int k, const typename Model::State& s, typename Model::State& ds) {
          plant.dynamics(s, inp.at(2 * i + k), dist.at(2 * i + k), ds);
        },
        opt.dt, x);
    if (!(x.array().abs() <= opt.max_abs_state).all()) {  // the message only when it is needed
      detail::finish_log(log,
                         detail::failed(steps, static_cast<double>(i + 1) * opt.dt, i + 1,
                                        detail::state_problem(x, opt.max_abs_state, "the plant state")),
                         col);
      return log;
    }
  }
  detail::finish_log(log, detail::completed(steps), col);
  return log;
}

}  // namespace pi_robust
