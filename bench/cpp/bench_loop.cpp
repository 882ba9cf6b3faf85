// The raw C++ loop without Python: times pi_robust::simulate (continuous-time controller, the
// paper's scenario; and simulate_into, the same into a reused log) and
// IoLinearizingController::step() alone (the sampled real-time use), plus the pieces a step is
// made of. Prints one JSON object on stdout.
//
//   bench_loop --design FILE [--t-final S] [--dt S] [--record-every N] [--min-time S] [--repeat N]
//              [--only-simulate]
//
// --design FILE (required): the design written by bench/run.py with
// IoLinearizingController.export_design (gains from pi_robust.pi_observer_gains, the exact ZOH
// discretization from pi_robust.design.discretize_observer), read through the library's own
// parser (pi_robust/design_io.hpp), so the numbers are the ones every other implementation uses
// and the benchmark exercises the C++ user's hand-off. By hand:
//   python -c "import pi_robust as pr; pr.paper_controller('pi').export_design('design.txt', 1e-4)"

#include <pi_robust/design_io.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/simulation.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

using namespace pi_robust;
using Ctrl = IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
using Clock = std::chrono::steady_clock;

namespace {

// The benchmark's design: the file run.py writes with IoLinearizingController.export_design,
// read by the library's own parser and loader (design_io.hpp); the plant is the nominal model
// of the file's parameters.
struct Design {
  ThreeMassChain plant;
  Ctrl ctrl;
  std::string source;
};

Design read_design_file(const std::string& path) {
  const DesignFile f = pi_robust::read_design(path);
  if (f.model != "ThreeMassChain" || f.observer != "pi")
    throw std::runtime_error("design file " + path + ": written for model '" + f.model + "', observer '" +
                             f.observer + "'; this benchmark needs ThreeMassChain with PI-observers");
  const auto& p = f.get("parameters", 3);
  const ThreeMassChain plant(p[0], p[1], p[2]);
  return Design{plant, load_controller<ThreeMassChain, pi_robust::PiObservers>(f, plant), path};
}

// The floor of this loop: the numba kernel of bench/loops.py (make_numba_rk4) written in plain
// C++ -- specialized to this plant and design by hand: one evaluation of f per stage shared by
// plant and law (valid here because plant and model have the same parameters and f depends on
// the positions only), the two divisions of the diagonal Gamma written out, no guards, no
// limits, no status, sines evaluated at every stage as numba does, plain arrays. Not something a
// library can do for an arbitrary model; it shows how far the generic loop is from a hand-written
// one. Returns the final joint state [x; z].
Eigen::Matrix<double, 17, 1> specialized_kernel(const Design& d, double dt, long steps) {
  constexpr int n = 17;
  const Ctrl::FeedbackGains& Kv = d.ctrl.feedback_gains();
  const Ctrl::ObserverGains& Lv = d.ctrl.observer_gains();
  const Ctrl::Output ref = d.ctrl.reference();
  const double inv_m = 1.0 / d.plant.m(), k = d.plant.k(), kp = d.plant.kp(), r1 = ref(0), r2 = ref(1);
  const double* K = Kv.data();
  const double* L = Lv.data();
  auto rhs = [&](double t, const double* X, double* dX) {
    const double y0 = X[0], y1 = X[1], y2 = X[2];
    const double* z = X + 6;
    const double v1 = -(K[0] * (y0 - r1) + K[1] * z[1] + z[2]);
    const double v2 = -(K[2] * (y2 - r2) + K[3] * z[4] + K[4] * z[5] + K[5] * z[6] + z[7]);
    const double d21 = y1 - y0, d32 = y2 - y1;
    const double f0 = inv_m * (k * (-2.0 * y0 + y1) + kp * (-y0 * y0 * y0 + d21 * d21 * d21));
    const double f1 = inv_m * (k * (y0 - 2.0 * y1 + y2) + kp * (d32 * d32 * d32 - d21 * d21 * d21));
    const double f2 = inv_m * (-k * d32 - kp * d32 * d32 * d32);
    const double d23 = y1 - y2, w23 = z[9] - z[4];
    const double c = inv_m * (k + 3.0 * kp * d23 * d23);
    const double alpha2 = 6.0 * kp * inv_m * d23 * w23 * w23 + c * (f1 - f2);
    const double u0 = (v1 - f0) / inv_m, u1 = (v2 - alpha2) / (c * inv_m);
    const double w[3] = {v1, v2, f1 + inv_m * u1};
    dX[0] = X[3];
    dX[1] = X[4];
    dX[2] = X[5];
    dX[3] = f0 + inv_m * (u0 + 5.0);
    dX[4] = f1 + inv_m * (u1 + 10.0 * std::sin(5.0 * t));
    dX[5] = f2 + inv_m * (20.0 * std::sin(10.0 * t));
    const int off[3] = {0, 3, 8}, order[3] = {2, 4, 2};
    const double yk[3] = {y0, y2, y1};
    for (int o = 0; o < 3; ++o) {
      const int b = off[o], r = order[o];
      const double e = yk[o] - z[b];
      for (int i = 0; i < r; ++i) dX[6 + b + i] = z[b + i + 1] + L[b + i] * e;
      dX[6 + b + r] = L[b + r] * e;
      dX[6 + b + r - 1] += w[o];
    }
  };
  double X[n] = {0.0}, k1[n], k2[n], k3[n], k4[n], S[n];
  const double h2 = 0.5 * dt;
  for (long i = 0; i < steps; ++i) {
    const double t = static_cast<double>(i) * dt;
    rhs(t, X, k1);
    for (int j = 0; j < n; ++j) S[j] = X[j] + h2 * k1[j];
    rhs(t + h2, S, k2);
    for (int j = 0; j < n; ++j) S[j] = X[j] + h2 * k2[j];
    rhs(t + h2, S, k3);
    for (int j = 0; j < n; ++j) S[j] = X[j] + dt * k3[j];
    rhs(t + dt, S, k4);
    for (int j = 0; j < n; ++j) X[j] += (dt / 6.0) * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
  }
  return Eigen::Map<Eigen::Matrix<double, n, 1>>(X);
}

volatile double g_sink = 0.0;  // defeats dead-code elimination

// A timing over NaN or inf (or denormal-heavy garbage) would not be representative: stop.
void check_finite(const char* what) {
  if (!std::isfinite(g_sink)) {
    std::cerr << "bench_loop: the " << what << " benchmark produced a non-finite value\n";
    std::exit(1);
  }
}

// Best over `repeat` batches of the seconds per call of f, each batch >= min_time.
template <class F>
double best_seconds_per_call(F&& f, double min_time, int repeat, long* calls_out) {
  long calls = 1;
  for (;;) {  // calibrate
    const auto t0 = Clock::now();
    for (long i = 0; i < calls; ++i) f();
    const double el = std::chrono::duration<double>(Clock::now() - t0).count();
    if (el >= min_time || calls > (1L << 40)) break;
    calls = el <= 0.0 ? calls * 10 : std::max(calls * 2, static_cast<long>(static_cast<double>(calls) * 1.2 * min_time / el));
  }
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = Clock::now();
    for (long i = 0; i < calls; ++i) f();
    best = std::min(best, std::chrono::duration<double>(Clock::now() - t0).count() / static_cast<double>(calls));
  }
  *calls_out = calls;
  return best;
}

std::string num(double x, const char* fmt = "%.2f") {
  if (!std::isfinite(x)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, x);
  return buf;
}

std::string json_vec(const Eigen::Ref<const Eigen::VectorXd>& v) {
  std::ostringstream os;
  os.precision(17);
  os << '[';
  for (Eigen::Index i = 0; i < v.size(); ++i) os << (i ? ", " : "") << v(i);
  os << ']';
  return os.str();
}

}  // namespace

int main(int argc, char** argv) {
  std::string design_path;
  double t_final = 2.0, dt = 1e-4, min_time = 0.2;
  long record_every = 10;
  int repeat = 5;
  bool only_simulate = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "missing value after " << a << "\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--design") design_path = next();
    else if (a == "--t-final") t_final = std::stod(next());
    else if (a == "--dt") dt = std::stod(next());
    else if (a == "--record-every") record_every = std::stol(next());
    else if (a == "--min-time") min_time = std::stod(next());
    else if (a == "--repeat") repeat = std::stoi(next());
    else if (a == "--only-simulate") only_simulate = true;
    else {
      std::cerr << "usage: bench_loop --design FILE [--t-final S] [--dt S] [--record-every N] [--min-time S] "
                   "[--repeat N] [--only-simulate]\n";
      return 2;
    }
  }

  if (design_path.empty()) {
    std::cerr << "bench_loop: --design FILE is required (a design written by "
                 "IoLinearizingController.export_design; bench/run.py writes one)\n";
    return 2;
  }
  std::optional<Design> loaded;
  try {
    loaded.emplace(read_design_file(design_path));
  } catch (const std::exception& e) {
    std::cerr << "bench_loop: " << e.what() << "\n";
    return 1;
  }
  const Design& d = *loaded;

  const ThreeMassChain& plant = d.plant;
  const Ctrl& ctrl = d.ctrl;
  const Ctrl::Output reference = ctrl.reference();
  const std::vector<Signal> dist{Signal(5.0), Signal(0.0, {Sine{10.0, 5.0, 0.0}}), Signal(0.0, {Sine{20.0, 10.0, 0.0}})};
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  const Ctrl::ObserverState z0 = ctrl.initial_observer_state(x0.head<3>());

  SimulationOptions opt;
  opt.t_final = t_final;
  opt.dt = dt;
  opt.record_every = record_every;

  // 1. the whole closed loop, as pi_robust.simulate runs it (continuous-time controller)
  SimulationLog log = simulate(plant, ctrl, dist, x0, z0, opt);
  if (log.diverged) {
    std::cerr << "bench_loop: " << log.message << "\n";
    return 1;
  }
  long sim_calls = 0;
  const double sim_s = best_seconds_per_call(
      [&] {
        SimulationLog l = simulate(plant, ctrl, dist, x0, z0, opt);
        g_sink = g_sink + l.x(0, l.x.cols() - 1);
      },
      min_time, repeat, &sim_calls);
  check_finite("sim");
  // 1a. the same into one log reused from call to call (simulate_into): no allocation and no page
  // faults for the log after the first call
  SimulationLog reused;
  simulate_into(reused, plant, ctrl, dist, {}, x0, z0, opt);
  if (!(reused.x == log.x && reused.z == log.z)) {
    std::cerr << "bench_loop: simulate_into disagrees with simulate\n";
    return 1;
  }
  long into_calls = 0;
  const double into_s = best_seconds_per_call(
      [&] {
        simulate_into(reused, plant, ctrl, dist, {}, x0, z0, opt);
        g_sink = g_sink + reused.x(0, reused.x.cols() - 1);
      },
      min_time, repeat, &into_calls);
  check_finite("sim_into");
  const long steps = log.steps;
  double e1 = 0.0, e3 = 0.0;
  for (Eigen::Index c = 0; c < log.t.size(); ++c)
    if (log.t(c) >= 1.0 - 1e-12) {
      e1 = std::max(e1, std::abs(log.x(0, c) - reference(0)));
      e3 = std::max(e3, std::abs(log.x(2, c) - reference(1)));
    }
  Eigen::VectorXd final_state(ThreeMassChain::NX + Ctrl::NZ);
  final_state << log.x.col(log.x.cols() - 1), log.z.col(log.z.cols() - 1);

  // 1b. the hand-specialized kernel, same scenario; it must end in the same state
  const Eigen::Matrix<double, 17, 1> kernel_final = specialized_kernel(d, dt, steps);
  const double kernel_diff = (kernel_final - final_state).cwiseAbs().maxCoeff() / std::max(1.0, final_state.cwiseAbs().maxCoeff());
  if (!(kernel_diff <= 1e-9)) {
    std::cerr << "bench_loop: the specialized kernel disagrees with pi_robust::simulate (" << kernel_diff << ")\n";
    return 1;
  }
  long kernel_calls = 0;
  const double kernel_s = best_seconds_per_call(
      [&] { g_sink = g_sink + specialized_kernel(d, dt, steps)(0); }, min_time, repeat, &kernel_calls);
  check_finite("kernel");

  // Measurements along the simulated trajectory, replayed below so that step() and the pieces
  // see realistic numbers.
  const Eigen::Index ncol = log.y.cols();
  std::vector<Ctrl::Measurement> ys(static_cast<std::size_t>(ncol));
  std::vector<Ctrl::ObserverState> zs(static_cast<std::size_t>(ncol));
  for (Eigen::Index c = 0; c < ncol; ++c) {
    ys[static_cast<std::size_t>(c)] = log.y.col(c);
    zs[static_cast<std::size_t>(c)] = log.z.col(c);
  }

  double step_s = NAN, law_s = NAN, obs_s = NAN, dyn_s = NAN, sin_s = NAN;
  long step_calls = 0;
  const long n_inner = 1000;
  if (!only_simulate) {
  // 2. IoLinearizingController::step(): law + exact discrete observer update (one sample).
  // The controller alone is a nonlinear system (its extra observer's input depends on its own
  // state), so it is replayed on the measurements of a sampled closed-loop run at its own sample
  // time: from reset(y_0) the same y_k give exactly that run's controller trajectory.
  SimulationOptions sopt = opt;
  sopt.sample_every = std::max(1L, std::lround(ctrl.sample_time() / dt));
  sopt.record_every = sopt.sample_every;
  SimulationLog slog;
  try {  // e.g. --dt that does not divide the design's sample time
    slog = simulate(plant, ctrl, dist, x0, z0, sopt);
  } catch (const std::exception& e) {
    std::cerr << "bench_loop: sampled run (use --only-simulate to skip it): " << e.what() << "\n";
    return 1;
  }
  if (slog.diverged) {
    std::cerr << "bench_loop: sampled run: " << slog.message << "\n";
    return 1;
  }
  std::vector<Ctrl::Measurement> yk(static_cast<std::size_t>(slog.y.cols()));
  for (Eigen::Index c = 0; c < slog.y.cols(); ++c) yk[static_cast<std::size_t>(c)] = slog.y.col(c);
  Ctrl sampled(ctrl);
  sampled.reset(yk[0]);
  std::size_t k = 0;
  step_s = best_seconds_per_call(
                            [&] {
                              double acc = 0.0;
                              for (long j = 0; j < n_inner; ++j) {
                                const Ctrl::Input& u = sampled.step(yk[k]);
                                acc += u(0);
                                if (++k == yk.size()) {
                                  k = 0;
                                  sampled.reset(yk[0]);
                                }
                              }
                              g_sink = g_sink + acc;
                            },
                            min_time, repeat, &step_calls) /
                        static_cast<double>(n_inner);
  // the replay must reproduce the sampled run's inputs (same y_k, same controller)
  {
    Ctrl check(ctrl);
    check.reset(yk[0]);
    double du = 0.0;
    for (std::size_t j = 0; j < yk.size(); ++j) {
      const Ctrl::Input& u = check.step(yk[j]);
      du = std::max(du, (u - slog.u.col(static_cast<Eigen::Index>(j))).cwiseAbs().maxCoeff());
    }
    if (!(du <= 1e-9 * (1.0 + slog.u.cwiseAbs().maxCoeff()))) {
      std::cerr << "bench_loop: replaying step() does not reproduce the sampled run (max |du| = " << du << ")\n";
      return 1;
    }
  }
  std::size_t idx = 0;
  check_finite("step");

  // 3. the pieces of one continuous-time RK4 stage
  Ctrl::Evaluation ev;
  long law_calls = 0;
  law_s = best_seconds_per_call(
                           [&] {
                             double acc = 0.0;
                             for (long j = 0; j < n_inner; ++j) {
                               ctrl.law(ys[idx], zs[idx], ev);
                               acc += ev.u(1);
                               if (++idx == ys.size()) idx = 0;
                             }
                             g_sink = g_sink + acc;
                           },
                           min_time, repeat, &law_calls) /
                       static_cast<double>(n_inner);
  check_finite("law");
  Ctrl::ObserverState dz;
  long obs_calls = 0;
  obs_s = best_seconds_per_call(
                           [&] {
                             double acc = 0.0;
                             for (long j = 0; j < n_inner; ++j) {
                               ctrl.observer_derivative(ys[idx], zs[idx], ev, dz);
                               acc += dz(7);
                               if (++idx == ys.size()) idx = 0;
                             }
                             g_sink = g_sink + acc;
                           },
                           min_time, repeat, &obs_calls) /
                       static_cast<double>(n_inner);
  check_finite("obs");
  ThreeMassChain::State xs, dx;
  xs.setZero();
  const ThreeMassChain::Input u0 = ev.u;
  ThreeMassChain::Disturbance dv;
  dv << 5.0, 1.0, 2.0;
  long dyn_calls = 0;
  dyn_s = best_seconds_per_call(
                           [&] {
                             double acc = 0.0;
                             for (long j = 0; j < n_inner; ++j) {
                               xs.head<3>() = ys[idx];
                               plant.dynamics(xs, u0, dv, dx);
                               acc += dx(4);
                               if (++idx == ys.size()) idx = 0;
                             }
                             g_sink = g_sink + acc;
                           },
                           min_time, repeat, &dyn_calls) /
                       static_cast<double>(n_inner);
  check_finite("dyn");
  long sin_calls = 0;
  double tt = 0.0;
  sin_s = best_seconds_per_call(
                           [&] {
                             double acc = 0.0;
                             for (long j = 0; j < n_inner; ++j) {
                               acc += dist[1](tt) + dist[2](tt);
                               tt += 1e-4;
                             }
                             g_sink = g_sink + acc;
                           },
                           min_time, repeat, &sin_calls) /
                       static_cast<double>(n_inner);
  check_finite("sin");
  }  // !only_simulate

  std::printf("{\n");
  std::printf("  \"design\": \"%s\",\n", d.source.c_str());
#ifdef PI_ROBUST_BENCH_FLAGS
  std::printf("  \"flags\": \"%s\",\n", PI_ROBUST_BENCH_FLAGS);
#endif
#if defined(__clang__)
  std::printf("  \"compiler\": \"clang %s\",\n", __clang_version__);
#elif defined(__GNUC__)
  std::printf("  \"compiler\": \"g++ %s\",\n", __VERSION__);
#endif
  std::printf("  \"t_final\": %.17g, \"dt\": %.17g, \"record_every\": %ld, \"steps\": %ld,\n", t_final, dt,
              record_every, steps);
  std::printf("  \"simulate\": {\"seconds\": %.6e, \"ns_per_step\": %.2f, \"calls\": %ld},\n", sim_s,
              1e9 * sim_s / static_cast<double>(steps), sim_calls);
  std::printf("  \"simulate_into\": {\"seconds\": %.6e, \"ns_per_step\": %.2f, \"calls\": %ld},\n", into_s,
              1e9 * into_s / static_cast<double>(steps), into_calls);
  std::printf("  \"specialized_kernel\": {\"seconds\": %.6e, \"ns_per_step\": %.2f, \"calls\": %ld, "
              "\"final_state_diff\": %.3e},\n",
              kernel_s, 1e9 * kernel_s / static_cast<double>(steps), kernel_calls, kernel_diff);
  std::printf("  \"step\": {\"ns_per_call\": %s, \"calls\": %ld, \"sample_time\": %.17g},\n",
              num(1e9 * step_s).c_str(), step_calls * n_inner, ctrl.sample_time());
  std::printf("  \"law\": {\"ns_per_call\": %s},\n", num(1e9 * law_s).c_str());
  std::printf("  \"observer_derivative\": {\"ns_per_call\": %s},\n", num(1e9 * obs_s).c_str());
  std::printf("  \"plant_dynamics\": {\"ns_per_call\": %s},\n", num(1e9 * dyn_s).c_str());
  std::printf("  \"two_sine_signals\": {\"ns_per_call\": %s},\n", num(1e9 * sin_s).c_str());
  std::printf("  \"metrics\": [%.17g, %.17g],\n", e1, e3);
  std::printf("  \"final_state\": %s\n", json_vec(final_state).c_str());
  std::printf("}\n");
  return 0;
}
