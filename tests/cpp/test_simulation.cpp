// simulate(): the paper's scenario (section 5) in continuous time and sampled at 10 kHz tracks
// x1 -> 0.25, x3 -> 0.3 to 1e-3 after 1 s; the classical Luenberger comparison settles at the
// analytic x1 offset; a sampled run with a deliberately wrong discretization (Phi = 2 I) is
// reported as diverged, not thrown or returned as NaN; simulate_open_loop matches the exact
// solution of the linear chain (kp = 0); invalid options are rejected.

#include <pi_robust/batch.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/signals.hpp>
#include <pi_robust/simulation.hpp>

#include <array>
#include <chrono>
#include <limits>
#include <stdexcept>
#include <vector>

#include "paper_loop.hpp"
#include "test_support.hpp"

namespace {

using namespace pi_robust_test;
using pi_robust::ThreeMassChain;


/// max |x_i(t) - target| over recorded t >= t_from.
double worst_after(const pi_robust::SimulationLog& log, int i, double target, double t_from) {
  double worst = 0.0;
  for (Eigen::Index c = 0; c < log.t.size(); ++c)
    if (log.t(c) >= t_from) worst = std::max(worst, std::abs(log.x(i, c) - target));
  return worst;
}

pi_robust::SimulationLog run(bool sampled, double dt, double t_final) {
  const auto ctrl = paper_controller<true>(sampled ? 1e-4 : 0.0);
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  pi_robust::SimulationOptions opt;
  opt.t_final = t_final;
  opt.dt = dt;
  opt.sample_every = sampled ? std::lround(1e-4 / dt) : 0;
  opt.record_every = std::lround(1e-3 / dt);
  const auto t0 = std::chrono::steady_clock::now();
  auto log = pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0,
                                 ctrl.initial_observer_state(x0.head<3>()), opt);
  std::printf("%s run: %ld RK4 steps in %.3f s\n", sampled ? "sampled" : "continuous", log.steps,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return log;
}

// The sampled run's plant step: 1e-5 s (ten RK4 steps per 10 kHz sample); under AddressSanitizer
// (-O0, instrumented, about 50x slower) 1e-4 s, one step per sample: the same code paths at a
// tenth of the steps (the sanitizers look for memory errors and undefined behaviour, which do
// not depend on the step).
#if defined(__SANITIZE_ADDRESS__)
constexpr double kSampledDt = 1e-4;
#else
constexpr double kSampledDt = 1e-5;
#endif

void paper_continuous_and_sampled() {
  const pi_robust::SimulationLog cont = run(false, 1e-4, 2.0);
  PR_CHECK(!cont.diverged);
  PR_CHECK(cont.message.empty());
  PR_CHECK(cont.steps == 20000);
  PR_CHECK(cont.t.size() == 2001 && cont.x.cols() == 2001 && cont.z.rows() == 11);
  PR_CHECK_NEAR(cont.t(cont.t.size() - 1), 2.0, 1e-12);
  const double e1 = worst_after(cont, 0, 0.25, 1.0), e3 = worst_after(cont, 2, 0.3, 1.0);
  std::printf("continuous: max |x1 - 0.25| = %.3g, max |x3 - 0.3| = %.3g for t >= 1\n", e1, e3);
  PR_CHECK(e1 < 1e-3);
  PR_CHECK(e3 < 1e-3);
  // The constant d1 = 5 is estimated (section 4.2): m eta1 with eta1 = d1 / m exactly (alpha1
  // depends on the measured displacements only), so to the solver's rounding once the observer
  // has settled. Measured: max |d^1 - 5| = 4.9e-12 over t >= 1 (2.9e-14 at t = 2); the Python
  // test holds it to 1e-6 over t >= 0.5.
  double d1_error = 0.0;
  for (Eigen::Index c = 0; c < cont.t.size(); ++c)
    if (cont.t(c) >= 1.0) d1_error = std::max(d1_error, std::abs(cont.d_hat(0, c) - 5.0));
  PR_CHECK(d1_error < 5e-11);
  // The transient is not trivially small: the check above is not vacuous.
  PR_CHECK(worst_after(cont, 2, 0.3, 0.0) > 0.1);

  const pi_robust::SimulationLog samp = run(true, kSampledDt, 2.0);
  PR_CHECK(!samp.diverged);
  PR_CHECK(samp.steps == std::lround(2.0 / kSampledDt));
  const double s1 = worst_after(samp, 0, 0.25, 1.0), s3 = worst_after(samp, 2, 0.3, 1.0);
  std::printf("sampled 10 kHz: max |x1 - 0.25| = %.3g, max |x3 - 0.3| = %.3g for t >= 1\n", s1, s3);
  PR_CHECK(s1 < 1e-3);
  PR_CHECK(s3 < 1e-3);
  // After the transient, sampled and continuous loops agree closely (same recorded instants).
  PR_CHECK(samp.t.size() == cont.t.size());
  const Eigen::Index from = 500;  // t = 0.5 s
  PR_CHECK_NEAR(samp.t(from), 0.5, 1e-12);
  PR_CHECK_MAT_NEAR(samp.x.topRows(3).rightCols(samp.t.size() - from), cont.x.topRows(3).rightCols(cont.t.size() - from), 1e-3);
}

/// The sampled loop converges to the continuous one as Ts -> 0 (at least first order; the
/// transient of the first 0.3 s, where the loops differ most).
void sampled_converges_to_continuous() {
  auto run_short = [](double ts) {
    const auto ctrl = paper_controller<true>(ts);
    const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
    pi_robust::SimulationOptions opt;
    opt.t_final = 0.3;
    opt.dt = 1e-5;
    opt.sample_every = ts > 0 ? std::lround(ts / opt.dt) : 0;
    opt.record_every = 100;
    return pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0,
                               ctrl.initial_observer_state(x0.head<3>()), opt);
  };
  const auto cont = run_short(0.0);
  double previous = 0.0;
  for (double ts : {1e-4, 5e-5, 2e-5}) {
    const auto samp = run_short(ts);
    if (!PR_CHECK(!samp.diverged && samp.t.size() == cont.t.size())) {
      std::printf("%s (%ld vs %ld records)\n", samp.message.c_str(), static_cast<long>(samp.t.size()),
                  static_cast<long>(cont.t.size()));
      return;
    }
    const double diff = (samp.x.topRows(3) - cont.x.topRows(3)).cwiseAbs().maxCoeff();
    std::printf("sampled Ts = %.2e: max |x_sampled - x_continuous| = %.3e over t <= 0.3\n", ts, diff);
    if (previous > 0.0) PR_CHECK(diff < 0.5 * previous);
    previous = diff;
  }
  PR_CHECK(previous < 2e-3);
}

/// Fig. 3's classical comparison: Luenberger observers, no disturbance rejection. x1'' = v1 + d1/m
/// exactly, so in steady state v1 = -d1/m; the observer's velocity estimate is then biased by
/// -L1 eta / L2, and x1 - ref = eta (1 + K_2 L1 / L2) / K_1 with eta = d1 / m = 10.
void luenberger_offset() {
  const auto ctrl = paper_controller<false>(0.0);
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  pi_robust::SimulationOptions opt;
  opt.t_final = 2.0;
  opt.dt = 1e-4;
  opt.record_every = 100;
  const auto log = pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0,
                                       ctrl.initial_observer_state(x0.head<3>()), opt);
  PR_CHECK(!log.diverged);
  const double L1 = ctrl.observer_gains()(0), L2 = ctrl.observer_gains()(1);
  const double offset = 10.0 * (1.0 + 20.0 * L1 / L2) / 100.0;
  const double x1_final = log.x(0, log.t.size() - 1);
  std::printf("luenberger: x1(2) - 0.25 = %.7f, analytic %.7f\n", x1_final - 0.25, offset);
  PR_CHECK_NEAR(x1_final - 0.25, offset, 1e-5);
  PR_CHECK(std::abs(x1_final - 0.35) > 1e-3);  // the bias term is visible
  PR_CHECK_MAT_NEAR(log.d_hat.col(log.t.size() - 1), Eigen::Vector3d::Zero(), 0.0);
}

/// A sampled run with Phi = 2 I: the observer state doubles each sample, the log says so.
void divergence_reported() {
  auto ctrl = paper_controller<true>(1e-4);
  using Ctrl = decltype(ctrl);
  ctrl.set_discretization(2.0 * Ctrl::ObserverMatrix::Identity(), Ctrl::ObserverState::Zero(),
                          Ctrl::ObserverState::Zero());
  ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  x0(0) = 0.01;
  pi_robust::SimulationOptions opt;
  opt.t_final = 2.0;
  opt.dt = 1e-5;
  opt.sample_every = 10;
  opt.record_every = 10;
  const auto log = pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0,
                                       ctrl.initial_observer_state(x0.head<3>()), opt);
  std::printf("wrong discretization: %s\n", log.message.c_str());
  PR_CHECK(log.diverged);
  PR_CHECK(log.message.find("diverged at t =") != std::string::npos);
  PR_CHECK(std::isfinite(log.failure_time) && log.failure_time > 0.0 && log.failure_time < opt.t_final);
  PR_CHECK(log.steps > 0 && log.steps < 200000);
  PR_CHECK(log.t.size() == log.x.cols() && log.t.size() == log.u.cols() && log.t.size() == log.z.cols());
  PR_CHECK(log.t.size() >= 1 && log.t(log.t.size() - 1) <= log.failure_time);
  PR_CHECK(log.x.allFinite());
}

/// kp = 0, u = d = 0: a linear chain x'' = -(k/m) S x whose exact solution is exp(A t) x0.
void open_loop_linear() {
  const double m = 0.5, k = 217.0;
  const ThreeMassChain plant(m, k, 0.0);
  ThreeMassChain::State x0;
  x0 << 0.01, -0.02, 0.015, 0.0, 0.1, 0.0;
  pi_robust::SimulationOptions opt;
  opt.t_final = 0.5;
  opt.dt = 1e-4;
  opt.record_every = 1000;
  const std::vector<pi_robust::Signal> zero2(2), zero3(3);
  const auto log = pi_robust::simulate_open_loop(plant, zero2, zero3, x0, opt);
  PR_CHECK(!log.diverged && log.t.size() == 6);
  MatrixXd A = MatrixXd::Zero(6, 6);
  A.topRightCorner(3, 3).setIdentity();
  Eigen::Matrix3d S;
  S << 2, -1, 0, -1, 2, -1, 0, -1, 1;
  A.bottomLeftCorner(3, 3) = -(k / m) * S;
  for (Eigen::Index c = 0; c < log.t.size(); ++c) {
    const VectorXd exact = expm_taylor(A * log.t(c)) * VectorXd(x0);
    PR_CHECK_MAT_NEAR(VectorXd(log.x.col(c)), exact, 1e-9);
  }
}

void invalid_options() {
  const auto ctrl = paper_controller<true>(0.0);
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  auto throws = [&](pi_robust::SimulationOptions opt, std::vector<pi_robust::Signal> d) {
    try {
      pi_robust::simulate(ThreeMassChain(), ctrl, d, x0, ctrl.initial_observer_state(x0.head<3>()), opt);
    } catch (const std::invalid_argument&) {
      return true;
    }
    return false;
  };
  pi_robust::SimulationOptions ok;
  ok.t_final = 1e-3;
  PR_CHECK(!throws(ok, paper_disturbance()));
  PR_CHECK(throws(ok, std::vector<pi_robust::Signal>(2)));
  auto bad = ok;
  bad.dt = 0.0;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad = ok;
  bad.t_final = -1.0;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad = ok;
  bad.record_every = 0;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad = ok;
  bad.sample_every = -1;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad = ok;  // a computation delay needs the sampled mode and at most one sample
  bad.delay_steps = 1;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad.sample_every = 10;
  bad.delay_steps = 11;
  PR_CHECK(throws(bad, paper_disturbance()));
  bad.delay_steps = -1;
  PR_CHECK(throws(bad, paper_disturbance()));
  // A non-finite start is refused up front (not reported as a divergence at t = 0).
  ThreeMassChain::State x_bad = x0;
  x_bad(4) = std::numeric_limits<double>::quiet_NaN();
  auto z_bad = ctrl.initial_observer_state(x0.head<3>());
  z_bad(2) = std::numeric_limits<double>::infinity();
  const auto z_ok = ctrl.initial_observer_state(x0.head<3>());
  auto sampled = ok;
  sampled.sample_every = 1;
  const auto ctrl_sampled = paper_controller<true>(ok.dt);
  PR_CHECK(throws_invalid([&] { pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x_bad, z_ok, ok); },
                          "x0 must be finite; entry 4 is nan"));
  PR_CHECK(throws_invalid([&] { pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0, z_bad, ok); },
                          "z0 must be finite; entry 2 is inf"));
  PR_CHECK(throws_invalid(
      [&] { pi_robust::simulate(ThreeMassChain(), ctrl_sampled, paper_disturbance(), x0, z_bad, sampled); },
      "z0 must be finite"));
  PR_CHECK(throws_invalid(
      [&] { pi_robust::simulate_open_loop(ThreeMassChain(), std::vector<pi_robust::Signal>(2), paper_disturbance(), x_bad, ok); },
      "x0 must be finite"));
  PR_CHECK(throws_invalid(
      [&] { pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), std::vector<pi_robust::Signal>(1), x0, z_ok, ok); },
      "reference must have 2 signals or none, got 1"));
  // The batch makes the same checks for every run before any thread starts, naming the run: a
  // continuous-time run with measurement noise is refused, not reported as that run's error.
  using Run = pi_robust::BatchRun<ThreeMassChain, pi_robust::PiObservers>;
  auto noisy = ok;
  noisy.noise_std = {1e-3, 1e-3, 1e-3};
  const std::vector<Run> runs{Run{ThreeMassChain(), ctrl, paper_disturbance(), {}, x0, z_ok, ok},
                              Run{ThreeMassChain(), ctrl, paper_disturbance(), {}, x0, z_ok, noisy}};
  PR_CHECK(throws_invalid([&] { pi_robust::simulate_batch(runs, pi_robust::BatchOptions{}); },
                          "run 1: measurement noise and dropouts need the sampled mode"));
  PR_CHECK(pi_robust::simulate_batch(std::vector<Run>{runs[0]}, pi_robust::BatchOptions{}).front().error.empty());
}

/// A controller discretized for one sample time is refused by the sampled loop at another (it
/// would run observers designed for Ts at a different rate); with the sample time unknown (NaN,
/// the three-argument set_discretization) the loop trusts the caller.
void sample_time_checked() {
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  pi_robust::SimulationOptions opt;
  opt.t_final = 2e-3;
  opt.dt = 1e-5;
  opt.sample_every = 10;  // Ts = 1e-4
  auto run = [&](const auto& ctrl) {
    return pi_robust::simulate(ThreeMassChain(), ctrl, paper_disturbance(), x0,
                               ctrl.initial_observer_state(x0.head<3>()), opt);
  };
  const auto right = paper_controller<true>(1e-4);
  PR_CHECK(right.sample_time() == 1e-4);
  PR_CHECK(!run(right).diverged);
  const auto wrong = paper_controller<true>(2e-4);
  bool threw = false;
  try {
    run(wrong);
  } catch (const std::invalid_argument& e) {
    threw = std::string(e.what()).find("discretized for a sample time of 0.0002 s, the loop samples every 0.0001 s") !=
            std::string::npos;
  }
  PR_CHECK(threw);
  auto unknown = wrong;
  unknown.set_discretization(wrong.discretization_matrix(), wrong.discretization_gv(), wrong.discretization_gy());
  PR_CHECK(std::isnan(unknown.sample_time()));
  PR_CHECK(!run(unknown).diverged);
  PR_CHECK(std::isnan(paper_controller<true>(0.0).sample_time()));  // never discretized
}

/// The loop's reference (detail::GridReference): for an output whose signal is a constant and
/// shaped steps of order r_i + 1 (what reference_shaper makes) it skips the general dispatch,
/// and when every output's is, it evaluates blocks of grid points in vector lanes; the values
/// must be those of SignalGrid::derivatives bit for bit, at every grid point, before, during and
/// after the steps, also for steps that begin between two points of one lane group (the third
/// case: grid points 42.6 and 213.4); an output with another signal (a sine added, a step of
/// another order) takes the general path and agrees too. Whatever points are read, in whatever
/// order (blocks at a stride, single points), the values are the same.
void shaped_reference_equals_the_general_evaluation() {
  using pi_robust::Signal;
  using pi_robust::Step;
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
  const double dt = 1e-4;
  const Ctrl ctrl = paper_controller<true>(0.0);
  const std::vector<std::vector<Signal>> cases{
      {Signal(0.1, {}, {}, {Step{0.0, 0.25, 20.0, 3}, Step{0.01, -0.05, 50.0, 3}}),
       Signal(-0.2, {}, {}, {Step{0.002, 0.3, 20.0, 5}})},
      {Signal(0.1, {pi_robust::Sine{0.01, 5.0, 0.0}}, {}, {Step{0.0, 0.25, 20.0, 3}}),
       Signal(0.0, {}, {}, {Step{0.0, 0.3, 20.0, 4}})},
      {Signal(0.0, {}, {}, {Step{0.00213, 0.25, 300.0, 3}}),
       Signal(0.05, {}, {}, {Step{0.01067, 0.3, 400.0, 5}, Step{0.0, -0.1, 20.0, 5}})},
  };
  // the read patterns of the loops: the continuous loop's stages (every point, each end of a
  // step twice), a sampled loop's samples (every 2 and 6 points), samples and records that do not
  // coincide (sample_every 3 with record_every 5: multiples of 6 and of 10), and reads backwards
  const long points = 1600;
  std::vector<std::vector<long>> patterns(5);
  for (long i = 0; 2 * i + 2 < points; ++i) patterns[0].insert(patterns[0].end(), {2 * i, 2 * i + 1, 2 * i + 2});
  for (long j = 0; j < points; j += 2) patterns[1].push_back(j);
  for (long j = 0; j < points; j += 6) patterns[2].push_back(j);
  for (long j = 0; j < points; j += 2)
    if (j % 6 == 0 || j % 10 == 0) patterns[3].push_back(j);
  for (long j : {900L, 40L, 41L, 300L, 299L, 1500L, 7L, 8L, 10L, 12L}) patterns[4].push_back(j);
  for (const std::vector<Signal>& signals : cases) {
    pi_robust::SignalGrid grid(signals, dt);
    std::vector<std::array<double, 8>> expected(static_cast<std::size_t>(points));
    double largest = 0.0;
    for (long j = 0; j < points; ++j) {
      grid.seek(j);
      double* out = expected[static_cast<std::size_t>(j)].data();
      grid.derivatives(0, 2, out);
      grid.derivatives(1, 4, out + 3);
      for (int k = 0; k < 8; ++k) largest = std::max(largest, std::abs(out[k]));
    }
    PR_CHECK(largest > 1.0);  // the derivatives of the transitions were exercised
    for (const std::vector<long>& reads : patterns)
      for (const bool strided : {false, true}) {  // at (the continuous loop's), strided_at (the sampled loop's)
        pi_robust::detail::GridReference<Ctrl, ThreeMassChain> refs(signals, ctrl, dt);
        bool same = true;
        for (long j : reads) {
          const Ctrl::ReferenceState& r = strided ? refs.strided_at(j) : refs.at(j);
          for (int k = 0; k < 8; ++k)
            same = same && r(k) == expected[static_cast<std::size_t>(j)][static_cast<std::size_t>(k)];
        }
        PR_CHECK(same);
      }
  }
}

}  // namespace

int main() {
  shaped_reference_equals_the_general_evaluation();
  paper_continuous_and_sampled();
  sampled_converges_to_continuous();
  luenberger_offset();
  divergence_reported();
  open_loop_linear();
  invalid_options();
  sample_time_checked();
  return pi_robust_test::finish("test_simulation");
}
