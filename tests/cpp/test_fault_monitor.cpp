// The fault monitor (fault_monitor.hpp) and the injected faults (faults.hpp), in C++ alone:
// - the detectors' statistics against their closed forms and a brute-force GLR;
// - inside IoLinearizingController::step (without and with a notch stage): the alarm bit and the latched first alarm, equal to
//   the offline statistics of the same residuals, and no heap allocation;
// - a restart (a new set-point) starts the settling window over, online as offline;
// - a version-3 design file carries the monitor (inf thresholds included) into load_controller;
// - in the loop: an actuator bias equals a disturbance on the same channel, a plant change at
//   t = 0 equals the changed plant, a sensor bias leaves the true output off by the bias.

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "this test must be compiled with -DEIGEN_RUNTIME_NO_MALLOC"
#endif

#include <pi_robust/design_io.hpp>
#include <pi_robust/fault_monitor.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/simulation.hpp>

#include <sstream>

#include "paper_loop.hpp"
#include "test_support.hpp"

#include "counting_new.hpp"

namespace {

using namespace pi_robust_test;
using pi_robust::ChannelDetector;
using pi_robust::DetectorKind;
using pi_robust::ThreeMassChain;
using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;

void detectors_match_their_closed_forms() {
  // CUSUM on a constant e = c > nu: g+ = n (c - nu); on -c: g- the same
  ChannelDetector up, down;
  double s_up = 0.0, s_down = 0.0;
  for (int n = 1; n <= 10; ++n) {
    s_up = up.update(2.0, DetectorKind::kCusum, 0.5, 1);
    s_down = down.update(-2.0, DetectorKind::kCusum, 0.5, 1);
  }
  PR_CHECK(std::abs(s_up - 15.0) < 1e-12 && std::abs(s_down - 15.0) < 1e-12);
  // ... and below the drift it stays at zero
  ChannelDetector quiet;
  double s_quiet = 1.0;
  for (int n = 0; n < 50; ++n) s_quiet = quiet.update(n % 2 ? 0.4 : -0.4, DetectorKind::kCusum, 0.5, 1);
  PR_CHECK(s_quiet == 0.0);
  // threshold: |e|
  ChannelDetector th;
  PR_CHECK(th.update(-3.5, DetectorKind::kThreshold, 0.0, 1) == 3.5);
  // GLR: max over the last n <= W samples of (sum)^2 / (2 n), against brute force
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  const int W = 16;
  std::vector<double> e;
  ChannelDetector glr;
  double worst = 0.0;
  for (int k = 0; k < 200; ++k) {
    e.push_back(g(rng) + (k >= 120 ? 1.5 : 0.0));
    const double s = glr.update(e.back(), DetectorKind::kGlr, 0.0, W);
    double best = 0.0, sum = 0.0;
    for (int n = 1; n <= W && n <= k + 1; ++n) {
      sum += e[static_cast<std::size_t>(k + 1 - n)];
      best = std::max(best, sum * sum / (2.0 * n));
    }
    worst = std::max(worst, std::abs(s - best) / std::max(1.0, best));
  }
  PR_CHECK(worst < 1e-12);
  // a clean step of 1.5 after 200 zeros: (1.5 n)^2 / (2 n) = 1.125 n grows to n = W = 16, i.e.
  // 16 * 1.5^2 / 2 = 18, and stays there (the window is W: 17 samples would give 19.125)
  ChannelDetector clean;
  for (int k = 0; k < 200; ++k) PR_CHECK(clean.update(0.0, DetectorKind::kGlr, 0.0, W) == 0.0);
  double s_clean = 0.0;
  for (int n = 1; n <= W; ++n) s_clean = clean.update(1.5, DetectorKind::kGlr, 0.0, W);
  PR_CHECK(std::abs(s_clean - 18.0) < 1e-12);
  PR_CHECK(std::abs(clean.update(1.5, DetectorKind::kGlr, 0.0, W) - 18.0) < 1e-12);
}

void settings_are_checked() {
  pi_robust::FaultMonitor<2> m;
  pi_robust::MonitorSettings<2> s;
  s.scale << 1.0, 0.0;
  PR_CHECK(throws_invalid([&] { m.configure(s); }, "scale"));
  s.scale.setOnes();
  s.threshold << 1.0, -1.0;
  PR_CHECK(throws_invalid([&] { m.configure(s); }, "threshold"));
  s.threshold.setOnes();
  s.window = pi_robust::kMaxGlrWindow + 1;
  PR_CHECK(throws_invalid([&] { m.configure(s); }, "window"));
  s.window = 8;
  s.drift = -1.0;
  PR_CHECK(throws_invalid([&] { m.configure(s); }, "drift"));
  s.drift = 0.5;
  m.configure(s);  // the positive control
  PR_CHECK(m.enabled());
}

/// The monitor in step: statistics equal the offline ones of the same residuals, the alarm bit
/// is set from the first sample above a threshold on, the first alarm is latched, no heap.
// with `notch`, the notch stage of disturbance frequencies 5 and 10 rad/s on every channel too;
// with `baseline`, those frequencies in a baseline learned in the run instead (from 0.5 s, over
// 0.3 s), the threshold then ten times the largest fault-free statistic of the offline run
void monitor_in_step(bool notch, bool baseline = false, double memory = 0.0) {
  const double ts = 1e-4;
  Ctrl ctrl = paper_controller(ts);
  typename Ctrl::Monitor::Settings s;
  s.kind = DetectorKind::kCusum;
  s.mean.setZero();
  s.mean(0) = 5.0;  // d1's fault-free mean: the constant 5 N
  s.scale.setConstant(0.5);
  s.threshold.setConstant(std::numeric_limits<double>::infinity());
  s.threshold(1) = 40.0;  // watch d2 only
  s.drift = 1.0;
  s.start_sample = 5000;  // from t = 0.5 s
  if (notch || baseline) {
    s.notch.col(0).setConstant(5.0 * ts);
    s.notch.col(1).setConstant(10.0 * ts);
  }
  if (baseline) {
    s.baseline_samples = 3000;
    s.baseline_memory = memory;  // > 0: the adapting baseline, 3000 samples its warm-up
  }
  const ThreeMassChain plant;
  ThreeMassChain::State x = ThreeMassChain::State::Zero();
  ThreeMassChain::Input u = ThreeMassChain::Input::Zero();
  pi_robust::Rk4<ThreeMassChain::NX> rk4;
  ctrl.reset(x.head<3>());
  const int steps = 15000;
  Eigen::MatrixXd residuals(Ctrl::NRES, steps), online(Ctrl::NRES, steps);
  Eigen::VectorXi alarm(steps);
  auto run = [&]() {
    for (int i = 0; i < steps; ++i) {
      const double t = i * ts;
      // an actuator bias of -3 N on u2 from t = 1 s (the fault the monitor must see on d2)
      const ThreeMassChain::Disturbance d(5.0, t >= 1.0 ? -3.0 : 0.0, 0.0);
      const typename Ctrl::Measurement y = x.head<3>();
      u = ctrl.step(y);
      online.col(i) = ctrl.monitor().statistic();
      alarm(i) = (ctrl.last_evaluation().status & pi_robust::kFaultAlarm) ? 1 : 0;
      auto rhs = [&](double, const ThreeMassChain::State& sx, ThreeMassChain::State& ds) { plant.dynamics(sx, u, d, ds); };
      rk4.step(rhs, t, ts, x);
    }
  };
  // the residuals step() feeds: recomputed by a second controller, stepped alike
  Ctrl twin = paper_controller(ts);
  {
    ThreeMassChain::State xt = ThreeMassChain::State::Zero();
    twin.reset(xt.head<3>());
    for (int i = 0; i < steps; ++i) {
      const double t = i * ts;
      const ThreeMassChain::Disturbance d(5.0, t >= 1.0 ? -3.0 : 0.0, 0.0);
      const typename Ctrl::Measurement y = xt.head<3>();
      const typename Ctrl::ObserverState z = twin.observer_state();
      const ThreeMassChain::Input ut = twin.step(y);
      typename Ctrl::Residual r;
      twin.residual(y, z, twin.last_evaluation().x_hat, r);
      residuals.col(i) = r;
      auto rhs = [&](double, const ThreeMassChain::State& sx, ThreeMassChain::State& ds) { plant.dynamics(sx, ut, d, ds); };
      rk4.step(rhs, t, ts, xt);
    }
  }
  auto statistics = [&]() {
    return pi_robust::monitor_statistics(residuals, s.mean, s.scale, s.kind, s.drift, s.window, s.start_sample,
                                         Eigen::MatrixXd(s.notch), s.notch_quality, s.baseline_samples,
                                         s.baseline_memory);
  };
  if (baseline) {
    const Eigen::MatrixXd probe = statistics();
    PR_CHECK(probe.block(1, 0, 1, 8000).maxCoeff() == 0.0);  // not watched while it learns
    s.threshold(1) = 10.0 * probe.block(1, 0, 1, 10000).maxCoeff();
  }
  ctrl.set_monitor(s);
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  run();
  Eigen::internal::set_is_malloc_allowed(true);
  PR_CHECK(g_news.load() == before);
  const Eigen::MatrixXd offline = statistics();
  PR_CHECK_MAT_NEAR(online, offline, 0.0);
  const auto& mon = ctrl.monitor();
  PR_CHECK(mon.alarm_sample() >= 10000 && mon.alarm_sample() < 10300);  // after the onset, within 30 ms
  PR_CHECK(mon.alarm_channel() == 1);
  PR_CHECK(alarm.head(10000).sum() == 0);
  PR_CHECK(alarm(static_cast<Eigen::Index>(mon.alarm_sample())) == 1);
  long first = -1;
  for (int i = 0; i < steps && first < 0; ++i)
    if (offline(1, i) > s.threshold(1)) first = i;
  PR_CHECK(first == mon.alarm_sample());
  // the fault-free part of d2's statistic stays below the threshold (the positive control of the alarm)
  PR_CHECK(offline.block(1, 0, 1, 10000).maxCoeff() < s.threshold(1));
  std::printf("monitor%s: first alarm at sample %ld (t = %.4f s), channel %d\n",
              baseline ? (memory > 0 ? " (adapting baseline 5, 10 rad/s, memory 0.01 s)" : " (baseline 5, 10 rad/s learned in the run)")
                       : notch ? " (notch 5, 10 rad/s)" : "",
              mon.alarm_sample(), static_cast<double>(mon.alarm_sample()) * ts, mon.alarm_channel());
}

// A restart (a new set-point) starts the settling window over: the samples of the next
// start_sample are not watched, the detectors start afresh, what was seen stays; the offline
// statistics and filter with the same restarts equal the online monitor sample by sample
// (notch stage and CUSUM, adapting baseline and GLR); no heap; bad restarts refused. And
// GridReference::change_samples against its rule by brute force.
void restart_starts_the_window_over() {
  pi_robust::FaultMonitor<2> m;
  pi_robust::MonitorSettings<2> s;
  s.kind = DetectorKind::kCusum;
  s.drift = 0.0;
  s.start_sample = 3;
  s.threshold(0) = 10.0;
  m.configure(s);
  const Eigen::Vector2d one(1.0, 1.0), big(100.0, 100.0);
  for (int k = 0; k < 8; ++k) PR_CHECK(!m.update(one));  // watched from 3: CUSUM 1, 2, 3, 4, 5
  PR_CHECK(m.statistic()(0) == 5.0 && m.watch_from() == 3);
  const long before = g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  m.restart();
  PR_CHECK(m.watch_from() == 11 && m.statistic()(0) == 0.0);
  for (int k = 8; k < 11; ++k) PR_CHECK(!m.update(big));  // not watched: no statistic, no alarm
  PR_CHECK(m.statistic()(0) == 0.0 && m.alarm_sample() < 0 && m.peak_statistic()(0) == 5.0);
  PR_CHECK(!m.update(one) && m.statistic()(0) == 1.0);  // afresh: 1, not 6
  PR_CHECK(m.update(Eigen::Vector2d(20.0, 0.0)) && m.alarm_sample() == 12);
  m.restart();
  PR_CHECK(m.alarm_sample() == 12 && m.peak_statistic()(0) == 21.0 && m.samples() == 13);  // what was seen stays
  Eigen::internal::set_is_malloc_allowed(true);
  PR_CHECK(g_news.load() == before);

  // online = offline with restarts, for both residual paths
  std::mt19937_64 rng(3);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const int n = 3000;
  Eigen::MatrixXd r(2, n);
  for (int k = 0; k < n; ++k) r.col(k) = Eigen::Vector2d(2.0 + 0.3 * std::sin(0.05 * k) + 0.1 * gauss(rng),
                                                         -1.0 + 0.1 * gauss(rng) + (k >= 2200 ? 0.5 : 0.0));
  r(1, 900) = std::numeric_limits<double>::quiet_NaN();  // a missing sample, in and out of a window
  r(0, 1505) = std::numeric_limits<double>::quiet_NaN();
  const std::vector<long> restarts{700, 1500, 1520};
  for (int variant = 0; variant < 2; ++variant) {
    pi_robust::MonitorSettings<2> v;
    v.start_sample = 50;
    v.mean = Eigen::Vector2d(2.0, -1.0);
    v.scale = Eigen::Vector2d(0.1, 0.1);
    if (variant == 0) {
      v.kind = DetectorKind::kCusum;
      v.notch.col(0).setConstant(0.05);
    } else {
      v.kind = DetectorKind::kGlr;
      v.notch(0, 0) = 0.05;
      v.baseline_samples = 40;
      v.baseline_memory = 80.0;
    }
    pi_robust::FaultMonitor<2> on;
    on.configure(v);
    Eigen::MatrixXd online(2, n), filtered = r;
    std::size_t next = 0;
    for (int k = 0; k < n; ++k) {
      if (next < restarts.size() && restarts[next] == k) {
        on.restart();
        ++next;
      }
      on.update(r.col(k));
      online.col(k) = on.statistic();
      for (int i = 0; i < 2; ++i)
        if (k >= on.watch_from() && std::isfinite(r(i, k))) filtered(i, k) = on.filtered()(i);
    }
    const Eigen::MatrixXd offline =
        pi_robust::monitor_statistics(r, v.mean, v.scale, v.kind, v.drift, v.window, v.start_sample,
                                      Eigen::MatrixXd(v.notch), v.notch_quality, v.baseline_samples,
                                      v.baseline_memory, restarts);
    PR_CHECK_MAT_NEAR(online, offline, 0.0);
    PR_CHECK(offline.block(0, 1500, 2, 70).cwiseAbs().maxCoeff() == 0.0);  // the windows of 1500 and 1520
    PR_CHECK(offline.block(0, 1650, 2, 10).cwiseAbs().maxCoeff() > 0.0);  // watched again (learned: 1610)
    if (variant == 0)
      PR_CHECK_MAT_NEAR(pi_robust::monitor_filter(r, Eigen::MatrixXd(v.notch), v.notch_quality, v.start_sample,
                                                  restarts),
                        filtered, 0.0);
  }
  PR_CHECK(throws_invalid(
      [&] {
        pi_robust::monitor_statistics(r, Eigen::Vector2d::Zero(), Eigen::Vector2d::Ones(), DetectorKind::kCusum, 0.5,
                                      8, 0, Eigen::MatrixXd(), 1.0, 0, 0.0, {5, 5});
      },
      "restarts must be increasing sample indices >= 0, got 5 at position 1"));
  PR_CHECK(throws_invalid([&] { pi_robust::monitor_filter(r, Eigen::MatrixXd(), 1.0, 0, {-1}); },
                          "restarts must be increasing"));

  // change_samples: the first sample k (t = (k every) dt) with t >= each step time > 0
  const Ctrl ctrl = paper_controller(1e-3);
  using pi_robust::Signal;
  using pi_robust::Step;
  const std::vector<Signal> refs{Signal(0.25, {}, {}, {Step{0.0, 1.0}, Step{0.25, 0.1}, Step{0.0123456, 0.1}}),
                                 Signal(0.3, {}, {}, {Step{0.25, -0.1, 20.0, 5}, Step{0.7, 0.1}, Step{5.0, 0.1}})};
  const double dt = 1e-4;
  for (long every : {1L, 10L, 7L}) {
    pi_robust::detail::GridReference<Ctrl, ThreeMassChain> grid(refs, ctrl, dt);
    const long last = 20000 / every;
    std::vector<long> want;
    for (double time : {0.0123456, 0.25, 0.7}) {
      long k = 1;
      while (static_cast<double>(k * every) * dt < time) ++k;
      if (want.empty() || want.back() != k) want.push_back(k);
    }
    PR_CHECK(grid.change_samples(every, dt, last) == want);
    PR_CHECK(grid.change_samples(every, dt, 5000 / every).size() == 2);  // 0.7 s is beyond the run
  }
}

/// RunBaseline against its closed form: r = 3 + 0.7 sin(theta n + 0.4) plus a small term at
/// another frequency (the "noise"), learned over 2000 samples; afterwards the same signal leaves
/// e of the order of 1, a step of 1e-3 on it about 1e-3 / spread; the spread is the noise's
/// root mean square. Settings that cannot be fitted are refused.
void run_baseline_fits_a_level_and_sinusoids() {
  const double theta = 10.0 * 1e-4, noise = 1e-6;
  Eigen::Matrix<double, 1, pi_robust::kMaxNotches> row = Eigen::Matrix<double, 1, pi_robust::kMaxNotches>::Zero();
  row(0) = theta;
  pi_robust::RunBaseline b;
  b.configure(row, 2000);
  PR_CHECK(b.on() && b.terms() == 3);
  auto signal = [&](long n) {
    const double t = static_cast<double>(n);
    return 3.0 + 0.7 * std::sin(theta * t + 0.4) + noise * std::sin(1.7 * t);
  };
  bool learning = true;
  for (long n = 0; n < 2000; ++n) learning = learning && std::isnan(b.update(signal(n), n));
  PR_CHECK(learning && b.learned());
  PR_CHECK(std::abs(b.spread() - noise / std::sqrt(2.0)) < 0.05 * noise);
  double worst = 0.0;
  for (long n = 2000; n < 4000; ++n) worst = std::max(worst, std::abs(b.update(signal(n), n)));
  PR_CHECK(worst < 3.0);
  const double stepped = b.update(signal(4000) + 1e-3, 4000);
  PR_CHECK(std::abs(stepped * b.spread() - 1e-3) < 5.0 * noise);
  b.reset();
  PR_CHECK(!b.learned() && std::isnan(b.update(1.0, 0)));
  pi_robust::MonitorSettings<1> s;
  s.notch(0, 0) = theta;
  s.baseline_samples = 5;  // 3 terms need at least 6
  PR_CHECK(throws_invalid([&] { pi_robust::check_monitor_settings(s); }, "at least twice the baseline's terms (3"));
  s.baseline_samples = -1;
  PR_CHECK(throws_invalid([&] { pi_robust::check_monitor_settings(s); }, "baseline_samples must be >= 0"));
}

/// The adapting RunBaseline (memory M samples): on a level and a sinusoid at the declared
/// frequency plus a small term at another, the a-priori residual over its running spread stays of
/// order 1 after the warm-up (the fit of the samples before predicts each one); a step of 1e-3 on
/// the signal gives about 1e-3 / spread at that very sample; afterwards the baseline takes it in.
void adapting_baseline_predicts_and_sees_a_step() {
  const double theta = 10.0 * 1e-4, noise = 1e-6;
  Eigen::Matrix<double, 1, pi_robust::kMaxNotches> row = Eigen::Matrix<double, 1, pi_robust::kMaxNotches>::Zero();
  row(0) = theta;
  pi_robust::RunBaseline b;
  b.configure(row, 1000, 500.0);
  PR_CHECK(b.on() && b.adaptive());
  auto signal = [&](long n) {
    const double t = static_cast<double>(n);
    return 3.0 + 0.7 * std::sin(theta * t + 0.4) + noise * std::sin(1.7 * t);
  };
  bool warm = true;
  for (long n = 0; n < 1000; ++n) warm = warm && std::isnan(b.update(signal(n), n));
  PR_CHECK(warm);
  double worst = 0.0;
  for (long n = 1000; n < 4000; ++n) worst = std::max(worst, std::abs(b.update(signal(n), n)));
  PR_CHECK(worst > 0.1 && worst < 5.0);
  const double jump = b.update(signal(4000) + 1e-3, 4000);
  PR_CHECK(jump > 300.0);  // 1e-3 against a spread of about 1e-6
  for (long n = 4001; n < 9000; ++n) (void)b.update(signal(n) + 1e-3, n);  // ten memories on the step
  double later = 0.0;
  for (long n = 9000; n < 10000; ++n) later = std::max(later, std::abs(b.update(signal(n) + 1e-3, n)));
  PR_CHECK(later < 5.0);  // taken in: the fit's level moved to the step
  pi_robust::MonitorSettings<1> s;
  s.baseline_samples = 10;
  s.baseline_memory = -1.0;
  PR_CHECK(throws_invalid([&] { pi_robust::check_monitor_settings(s); }, "baseline_memory must be finite and >= 0"));
}

void design_file_carries_the_monitor() {
  const std::string common = paper_design_file(3) + "u_min 2 -inf -50\nu_max 2 inf 50\n";
  const std::string monitor =
      "monitor glr\nmonitor_mean 6 5 0 0 0 0 0\nmonitor_scale 6 1 1 1 1 1 1\n"
      "monitor_threshold 6 inf 7.5 inf inf inf inf\nmonitor_drift 1 0.5\nmonitor_window 1 24\n"
      "monitor_start_sample 1 100\n";
  std::istringstream in(common + monitor);
  const Ctrl c = pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(in),
                                                                                   ThreeMassChain());
  const auto& st = c.monitor().settings();
  PR_CHECK(c.monitor().enabled() && st.kind == DetectorKind::kGlr && st.window == 24 && st.start_sample == 100);
  PR_CHECK(st.threshold(1) == 7.5 && std::isinf(st.threshold(0)) && st.mean(0) == 5.0);
  PR_CHECK(std::isinf(c.input_min()(0)) && c.input_min()(0) < 0 && c.input_max()(1) == 50.0);
  // without the monitor lines: no monitor
  std::istringstream plain(common);
  const Ctrl unmonitored = pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(
      pi_robust::read_design(plain), ThreeMassChain());
  PR_CHECK(!unmonitored.monitor().enabled());
  // a bad detector name and a bad window are refused with the reason
  auto fails = [&](const std::string& text, const std::string& needle) {
    try {
      std::istringstream bad(text);
      pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(pi_robust::read_design(bad), ThreeMassChain());
    } catch (const std::runtime_error& e) {
      return std::string(e.what()).find(needle) != std::string::npos;
    }
    return false;
  };
  PR_CHECK(fails(common + "monitor sprt\n", "monitor must be"));
  std::istringstream learned(common + monitor + "monitor_baseline_samples 1 3000\n");
  const Ctrl with_baseline = pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(
      pi_robust::read_design(learned), ThreeMassChain());
  PR_CHECK(with_baseline.monitor().settings().baseline_samples == 3000);
  PR_CHECK(with_baseline.monitor().settings().baseline_memory == 0.0);
  std::istringstream adapting(common + monitor + "monitor_baseline_samples 1 1000\nmonitor_baseline_memory 1 100\n");
  const Ctrl with_memory = pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(
      pi_robust::read_design(adapting), ThreeMassChain());
  PR_CHECK(with_memory.monitor().settings().baseline_memory == 100.0);
  PR_CHECK(fails(common + monitor + "monitor_baseline_samples 1 2.5\n", "monitor_baseline_samples must be an integer"));
  std::string bad_window = monitor;
  bad_window.replace(bad_window.find("window 1 24"), 11, "window 1 999");
  PR_CHECK(fails(common + bad_window, "monitor_window"));
  PR_CHECK(fails(common + "monitor_mean 2 1 x\n", "not a number"));
}

pi_robust::SimulationLog run(const std::vector<pi_robust::SignalFault>& faults,
                             const std::vector<pi_robust::PlantChange<ThreeMassChain>>& changes,
                             const std::vector<pi_robust::Signal>& disturbance, const ThreeMassChain& plant,
                             long sample_every, double t_final = 1.5) {
  const Ctrl ctrl = paper_controller(1e-4);
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  pi_robust::SimulationOptions opt;
  opt.t_final = t_final;
  opt.dt = 1e-4;
  opt.sample_every = sample_every;
  opt.faults = faults;
  return pi_robust::simulate(plant, ctrl, disturbance, {}, x0, ctrl.initial_observer_state(x0.head<3>()), opt, changes);
}

void faults_in_the_loop() {
  using pi_robust::FaultKind;
  using pi_robust::SignalFault;
  const ThreeMassChain plant;
  // The equalities below hold sample for sample, so 0.3 s runs show them (a fifth of the steps
  // of 1.5 s runs under the sanitizers, where this test took 54 s); the settling checks run 1.5 s.
  const double brief = 0.3;
  for (long sample_every : {0L, 1L}) {
    // u1 + b reaches mass 1 as a disturbance d1 = b does (the forces add)
    const auto biased = run({SignalFault{FaultKind::kActuatorBias, 0, 3.0, 0.0}}, {},
                            {pi_robust::Signal(0.0), pi_robust::Signal(0.0), pi_robust::Signal(0.0)}, plant, sample_every,
                            brief);
    const auto disturbed = run({}, {}, {pi_robust::Signal(3.0), pi_robust::Signal(0.0), pi_robust::Signal(0.0)}, plant,
                               sample_every, brief);
    PR_CHECK(!biased.diverged && !disturbed.diverged && biased.x.cols() == 3001);
    PR_CHECK(biased.x.rightCols(1).cwiseAbs().maxCoeff() > 1e-3);  // it moved: the equality is not at rest
    PR_CHECK_MAT_NEAR(biased.x, disturbed.x, 0.0);
    // a plant change at t = 0 is the changed plant
    const ThreeMassChain cracked(0.5, 0.8 * 217.0, 63.5);
    const auto changed = run({}, {{0.0, cracked}}, paper_disturbance(), plant, sample_every, brief);
    const auto direct = run({}, {}, paper_disturbance(), cracked, sample_every, brief);
    PR_CHECK_MAT_NEAR(changed.x, direct.x, 0.0);
    // and a later one only from its time on
    const auto later = run({}, {{0.2, cracked}}, paper_disturbance(), plant, sample_every, brief);
    const auto nominal = run({}, {}, paper_disturbance(), plant, sample_every, brief);
    PR_CHECK_MAT_NEAR(later.x.leftCols(2000), nominal.x.leftCols(2000), 0.0);
    PR_CHECK((later.x.rightCols(100) - nominal.x.rightCols(100)).cwiseAbs().maxCoeff() > 1e-7);
    // a sensor bias b on x3: the controller tracks the biased reading, so x3 settles at 0.3 - b
    // (a constant disturbance: the sines leave a tracking error of a few 1e-4 that would hide it)
    const auto sensor = run({SignalFault{FaultKind::kSensorBias, 2, 1e-3, 0.5}}, {},
                            {pi_robust::Signal(5.0), pi_robust::Signal(0.0), pi_robust::Signal(0.0)}, plant,
                            sample_every);
    PR_CHECK(std::abs(sensor.x(2, sensor.x.cols() - 1) - (0.3 - 1e-3)) < 5e-5);
    PR_CHECK(std::abs(sensor.y(2, sensor.y.cols() - 1) - sensor.x(2, sensor.x.cols() - 1) - 1e-3) < 1e-12);
    // a loss of effectiveness on u2 is rejected like a disturbance: x3 still tracks
    const auto gain = run({SignalFault{FaultKind::kActuatorGain, 1, 0.7, 0.5}}, {}, paper_disturbance(), plant,
                          sample_every);
    PR_CHECK(!gain.diverged && std::abs(gain.x(2, gain.x.cols() - 1) - 0.3) < 1e-3);
  }
  // bad faults are refused, naming them
  PR_CHECK(throws_invalid([&] { run({SignalFault{FaultKind::kSensorBias, 3, 1.0, 0.0}}, {}, paper_disturbance(), plant, 0); },
                          "faults[0]"));
  PR_CHECK(throws_invalid([&] { run({SignalFault{FaultKind::kActuatorGain, 0, 0.5, 2.0}}, {}, paper_disturbance(), plant, 0); },
                          "within the run"));
  PR_CHECK(throws_invalid([&] { run({}, {{1.0, plant}, {0.5, plant}}, paper_disturbance(), plant, 0); }, "time order"));
}

}  // namespace

int main() {
  detectors_match_their_closed_forms();
  settings_are_checked();
#if !defined(__SANITIZE_ADDRESS__)
  // under the sanitizers the run with a notch stage alone: it runs this one's code and the
  // notch stage's (each run is 1.5 s of the loop at 10 kHz, 10 s under ASan)
  monitor_in_step(false);
#endif
  monitor_in_step(true);
#if !defined(__SANITIZE_ADDRESS__)
  // under the sanitizers the adapting baseline's run alone (the frozen one's arithmetic is the
  // same RunBaseline's, and each run costs about 10 s there)
  monitor_in_step(false, true);
#endif
  monitor_in_step(false, true, 100.0);
  restart_starts_the_window_over();
  run_baseline_fits_a_level_and_sinusoids();
  adapting_baseline_predicts_and_sees_a_step();
  design_file_carries_the_monitor();
  faults_in_the_loop();
  return pi_robust_test::finish("test_fault_monitor");
}
