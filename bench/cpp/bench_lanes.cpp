// The library's runs in SIMD lanes (issue 14): pi_robust::simulate_batch of N runs of the paper's
// loop (continuous-time controller, RK4, metrics only) with BatchOptions::lanes = 1 (every run
// alone in the scalar loop), 2, 4, 8 on one thread, timed interleaved round by round (the order
// of the lane widths rotates from round to round), best of the rounds. Prints one JSON object.
//
//   bench_lanes --design FILE [--runs N] [--t-final S] [--dt S] [--settling S] [--rounds R]
//               [--threads T] [--lanes LIST]
//
// --design FILE (required): a design written by IoLinearizingController.export_design, read
// through the library's parser (pi_robust/design_io.hpp), as bench_loop reads it:
//   python -c "import pi_robust as pr; pr.paper_controller('pi').export_design('design.txt', 1e-4)"
// The controller keeps the file's nominal model; every run's true plant is the file's with its
// mass drawn uniformly in +-10 % (std::mt19937_64, seed 14), the paper's disturbances
// d = (5, 10 sin 5t, 20 sin 10t), x0 = 0. Defaults: 64 runs, 1 s, dt = 1e-4, settling time
// min(1, t_final / 2), 5 rounds, 1 thread, --lanes 1,2,4,8 (0 = the library's default width).
//
// Checked on every call, before anything is printed: each RunSummary (every double of it:
// failure time, the four metric vectors, the monitor's statistics; and the flags, step count,
// messages) is bit-identical (memcmp) to the first lanes=1 call's; no run diverges.
// lanes = W above max_lane_width() runs at max_lane_width() (the library caps it): the JSON
// gives the width each value ran at and the instruction set its loop is compiled for.

#include <pi_robust/batch.hpp>
#include <pi_robust/design_io.hpp>
#include <pi_robust/lanes.hpp>
#include <pi_robust/models/three_mass_chain.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <limits>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

using pi_robust::ThreeMassChain;
using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
using Run = pi_robust::BatchRun<ThreeMassChain, pi_robust::PiObservers>;
using Summary = pi_robust::RunSummary<ThreeMassChain>;
using Clock = std::chrono::steady_clock;

namespace {

template <class M>
bool same_bits(const M& a, const M& b) {
  return std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

/// The first field in which two summaries differ (bitwise), or nullptr.
const char* difference(const Summary& a, const Summary& b) {
  if (a.diverged != b.diverged) return "diverged";
  if (std::memcmp(&a.failure_time, &b.failure_time, sizeof(double)) != 0) return "failure_time";
  if (a.steps != b.steps) return "steps";
  if (a.message != b.message) return "message";
  if (a.error != b.error) return "error";
  if (!same_bits(a.max_abs_tracking_error, b.max_abs_tracking_error)) return "max_abs_tracking_error";
  if (!same_bits(a.rms_tracking_error, b.rms_tracking_error)) return "rms_tracking_error";
  if (!same_bits(a.final_tracking_error, b.final_tracking_error)) return "final_tracking_error";
  if (!same_bits(a.max_abs_input, b.max_abs_input)) return "max_abs_input";
  if (std::memcmp(&a.alarm_time, &b.alarm_time, sizeof(double)) != 0) return "alarm_time";
  if (a.alarm_channel != b.alarm_channel) return "alarm_channel";
  if (a.alarm_samples != b.alarm_samples) return "alarm_samples";
  if (!same_bits(a.peak_statistic, b.peak_statistic)) return "peak_statistic";
  if (!same_bits(a.residual_sum, b.residual_sum)) return "residual_sum";
  if (!same_bits(a.residual_sum_squares, b.residual_sum_squares)) return "residual_sum_squares";
  if (!same_bits(a.residual_count, b.residual_count)) return "residual_count";
  return nullptr;
}

/// The doubles memcmp compares per summary (for the JSON).
constexpr int doubles_per_summary = 2 + 3 * ThreeMassChain::NY + ThreeMassChain::NU + 4 * Summary::NRES;

std::vector<int> parse_list(const std::string& s) {
  std::vector<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(std::stoi(item));
  return out;
}

int width_of(int lanes) {
  if (lanes == 0) return pi_robust::default_lane_width();
  return std::min(lanes, pi_robust::max_lane_width());
}

}  // namespace

int main(int argc, char** argv) {
  std::string design_path, lanes_arg = "1,2,4,8";
  long n_runs = 64;
  double t_final = 1.0, dt = 1e-4, settling = -1.0;
  int rounds = 5;
  unsigned threads = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "missing value after " << a << "\n";
        std::exit(2);
      }
      return argv[++i];
    };
    try {
      if (a == "--design") design_path = next();
      else if (a == "--runs") n_runs = std::stol(next());
      else if (a == "--t-final") t_final = std::stod(next());
      else if (a == "--dt") dt = std::stod(next());
      else if (a == "--settling") settling = std::stod(next());
      else if (a == "--rounds") rounds = std::stoi(next());
      else if (a == "--threads") threads = static_cast<unsigned>(std::stoul(next()));
      else if (a == "--lanes") lanes_arg = next();
      else throw std::invalid_argument(a);
    } catch (const std::exception&) {
      std::cerr << "usage: bench_lanes --design FILE [--runs N] [--t-final S] [--dt S] [--settling S] "
                   "[--rounds R] [--threads T] [--lanes LIST, e.g. 1,2,4,8; 0 = the default width]\n";
      return 2;
    }
  }
  std::vector<int> lanes;
  try {
    lanes = parse_list(lanes_arg);
  } catch (const std::exception&) {
    lanes.clear();
  }
  bool lanes_ok = !lanes.empty() && lanes[0] == 1;
  for (int l : lanes) lanes_ok = lanes_ok && (l == 0 || l == 1 || l == 2 || l == 4 || l == 8);
  if (design_path.empty() || n_runs <= 0 || rounds <= 0 || threads == 0 || !lanes_ok) {
    std::cerr << "bench_lanes: --design FILE is required (a design written by IoLinearizingController."
                 "export_design), --runs, --rounds and --threads must be positive, --lanes a comma-separated "
                 "list of 0, 1, 2, 4, 8 starting with 1 (the reference)\n";
    return 2;
  }
  if (settling < 0.0) settling = std::min(1.0, 0.5 * t_final);

  std::optional<Ctrl> loaded;
  double k = 0.0, kp = 0.0, m_nominal = 0.0;
  try {
    const pi_robust::DesignFile f = pi_robust::read_design(design_path);
    if (f.model != "ThreeMassChain" || f.observer != "pi")
      throw std::runtime_error("written for model '" + f.model + "', observer '" + f.observer +
                               "'; this benchmark needs ThreeMassChain with PI-observers");
    const auto& p = f.get("parameters", 3);
    m_nominal = p[0];
    k = p[1];
    kp = p[2];
    loaded.emplace(pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(f, ThreeMassChain(p[0], p[1], p[2])));
  } catch (const std::exception& e) {
    std::cerr << "bench_lanes: " << design_path << ": " << e.what() << "\n";
    return 1;
  }
  const Ctrl& ctrl = *loaded;

  // the runs: the true mass uniform in +-10 % of the nominal, the paper's disturbances
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> spread(0.9, 1.1);
  const std::vector<pi_robust::Signal> dist{pi_robust::Signal(5.0),
                                            pi_robust::Signal(0.0, {pi_robust::Sine{10.0, 5.0, 0.0}}),
                                            pi_robust::Signal(0.0, {pi_robust::Sine{20.0, 10.0, 0.0}})};
  pi_robust::SimulationOptions opt;
  opt.t_final = t_final;
  opt.dt = dt;
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  std::vector<Run> runs;
  double m_min = std::numeric_limits<double>::infinity(), m_max = -m_min;
  try {
    for (long r = 0; r < n_runs; ++r) {
      const double m = m_nominal * spread(rng);
      m_min = std::min(m_min, m);
      m_max = std::max(m_max, m);
      runs.push_back({ThreeMassChain(m, k, kp), ctrl, dist, {}, x0, ctrl.initial_observer_state(x0.head<3>()), opt});
    }
  } catch (const std::exception& e) {
    std::cerr << "bench_lanes: " << e.what() << "\n";
    return 1;
  }

  const std::size_t nl = lanes.size();
  std::vector<double> best(nl, std::numeric_limits<double>::infinity());
  std::vector<std::vector<double>> per_round(nl);
  std::vector<Summary> reference;
  long calls_checked = 0;
  for (int round = 0; round < rounds; ++round) {
    for (std::size_t j = 0; j < nl; ++j) {
      // round 0 starts with lanes[0] = 1 (the reference); later rounds rotate the order
      const std::size_t v = (j + static_cast<std::size_t>(round)) % nl;
      pi_robust::BatchOptions bo;
      bo.settling_time = settling;
      bo.threads = threads;
      bo.lanes = lanes[v];
      std::vector<Summary> out;
      double s = 0.0;
      try {
        const auto t0 = Clock::now();
        out = pi_robust::simulate_batch(runs, bo);
        s = std::chrono::duration<double>(Clock::now() - t0).count();
      } catch (const std::exception& e) {
        std::cerr << "bench_lanes: simulate_batch(lanes = " << lanes[v] << "): " << e.what() << "\n";
        return 1;
      }
      best[v] = std::min(best[v], s);
      per_round[v].push_back(s);
      if (reference.empty()) {  // the first call: lanes = 1
        for (std::size_t r = 0; r < out.size(); ++r)
          if (out[r].diverged || !out[r].error.empty()) {
            std::cerr << "bench_lanes: run " << r << " failed: " << out[r].message << out[r].error << "\n";
            return 1;
          }
        reference = std::move(out);
        ++calls_checked;
        continue;
      }
      for (std::size_t r = 0; r < out.size(); ++r)
        if (const char* what = difference(out[r], reference[r])) {
          std::cerr << "bench_lanes: lanes = " << lanes[v] << ", run " << r << ": " << what
                    << " differs from lanes = 1 (not bit-identical)\n";
          return 1;
        }
      ++calls_checked;
    }
  }

  const long steps = reference[0].steps;
  const double run_steps = static_cast<double>(n_runs) * static_cast<double>(steps);
  double e1[2] = {1e300, -1e300}, e3[2] = {1e300, -1e300};
  for (const Summary& s : reference) {
    e1[0] = std::min(e1[0], s.max_abs_tracking_error(0));
    e1[1] = std::max(e1[1], s.max_abs_tracking_error(0));
    e3[0] = std::min(e3[0], s.max_abs_tracking_error(1));
    e3[1] = std::max(e3[1], s.max_abs_tracking_error(1));
  }
  std::printf("{\n  \"program\": \"bench_lanes\",\n");
#ifdef PI_ROBUST_BENCH_FLAGS
  std::printf("  \"flags\": \"%s\",\n", PI_ROBUST_BENCH_FLAGS);
#endif
#if defined(__clang__)
  std::printf("  \"compiler\": \"clang %s\",\n", __clang_version__);
#elif defined(__GNUC__)
  std::printf("  \"compiler\": \"g++ %s\",\n", __VERSION__);
#endif
  std::printf("  \"max_lane_width\": %d, \"default_lane_width\": %d,\n", pi_robust::max_lane_width(),
              pi_robust::default_lane_width());
  std::printf("  \"design\": \"%s\", \"runs\": %ld, \"steps\": %ld, \"t_final\": %.17g, \"dt\": %.17g, "
              "\"settling_time\": %.17g, \"threads\": %u, \"rounds\": %d,\n",
              design_path.c_str(), n_runs, steps, t_final, dt, settling, threads, rounds);
  std::printf("  \"mass_range\": [%.17g, %.17g],\n", m_min, m_max);
  std::printf("  \"metrics_range\": {\"max_abs_x1\": [%.6e, %.6e], \"max_abs_x3\": [%.6e, %.6e]},\n", e1[0], e1[1],
              e3[0], e3[1]);
  std::printf("  \"check\": {\"bit_identical_across_lanes\": true, \"calls_checked\": %ld, \"runs_per_call\": %ld, "
              "\"doubles_per_run\": %d},\n",
              calls_checked, n_runs, doubles_per_summary);
  std::printf("  \"lanes\": [\n");
  const double ref_best = best[0];
  for (std::size_t v = 0; v < nl; ++v) {
    const int w = width_of(lanes[v]);
    std::printf("    {\"lanes\": %d, \"width_used\": %d, \"isa\": \"%s\", \"best_s\": %.6e, \"ns_per_run_step\": %.2f, "
                "\"run_steps_per_s\": %.4e, \"speedup_vs_lanes_1\": %.3f, \"ns_per_run_step_per_round\": [",
                lanes[v], w, w > 1 ? pi_robust::lane_isa(w) : "scalar", best[v], 1e9 * best[v] / run_steps,
                run_steps / best[v], ref_best / best[v]);
    for (std::size_t r = 0; r < per_round[v].size(); ++r)
      std::printf("%s%.2f", r ? ", " : "", 1e9 * per_round[v][r] / run_steps);
    std::printf("]}%s\n", v + 1 < nl ? "," : "");
  }
  std::printf("  ]\n}\n");
  return 0;
}
