// The fault monitor's cost in IoLinearizingController::step (issue 13): step() of the paper's
// controller (read through design_io.hpp) with and without the monitor of each design file,
// over a recorded measurement sequence, timed interleaved in rounds (best round kept).
//
//   bench_monitor FILE... [--samples N] [--rounds R]      prints JSON: ns per step per file
//
// Each FILE is a design written by IoLinearizingController.export_design (bench/monitor.py
// writes one without a monitor and one per detector). The measurements come from the closed
// loop run once with the first file's controller (plant eq. 23, RK4 at the sample time, the
// paper's disturbances), so every controller sees the same realistic sequence.

#include <pi_robust/design_io.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/rk4.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using pi_robust::ThreeMassChain;
using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;

int main(int argc, char** argv) {
  std::vector<std::string> files;
  long samples = 20000;
  int rounds = 7;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--samples" && i + 1 < argc) {
      samples = std::atol(argv[++i]);
    } else if (a == "--rounds" && i + 1 < argc) {
      rounds = std::atoi(argv[++i]);
    } else {
      files.push_back(a);
    }
  }
  if (files.empty() || samples < 1 || rounds < 1) {
    std::fprintf(stderr, "usage: bench_monitor FILE... [--samples N] [--rounds R]\n");
    return 2;
  }
  std::vector<Ctrl> ctrls;
  std::vector<pi_robust::DesignFile> designs;
  try {
    for (const std::string& f : files) {
      designs.push_back(pi_robust::read_design(f));
      ctrls.push_back(pi_robust::load_controller<ThreeMassChain, pi_robust::PiObservers>(designs.back(), ThreeMassChain()));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_monitor: %s\n", e.what());
    return 1;
  }
  // the measurement sequence: the closed loop once, with the first controller
  const double ts = designs[0].sample_time;
  std::vector<Ctrl::Measurement> ys(static_cast<std::size_t>(samples));
  {
    Ctrl c = ctrls[0];
    const ThreeMassChain plant;
    ThreeMassChain::State x = ThreeMassChain::State::Zero();
    pi_robust::Rk4<ThreeMassChain::NX> rk4;
    c.reset(x.head<3>());
    for (long k = 0; k < samples; ++k) {
      const double t = static_cast<double>(k) * ts;
      ys[static_cast<std::size_t>(k)] = x.head<3>();
      const ThreeMassChain::Input u = c.step(x.head<3>());
      const ThreeMassChain::Disturbance d(5.0, 10.0 * std::sin(5.0 * t), 20.0 * std::sin(10.0 * t));
      rk4.step([&](double, const ThreeMassChain::State& s, ThreeMassChain::State& ds) { plant.dynamics(s, u, d, ds); },
               t, ts, x);
    }
  }
  std::vector<double> best(files.size(), 1e300);
  std::vector<long> alarms(files.size(), 0);
  double sink = 0.0;
  for (int r = 0; r < rounds; ++r) {
    for (std::size_t f = 0; f < files.size(); ++f) {
      Ctrl c = ctrls[f];
      c.reset(ys[0]);
      const auto start = std::chrono::steady_clock::now();
      for (const Ctrl::Measurement& y : ys) sink += c.step(y)(0);
      const double ns =
          std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - start).count() /
          static_cast<double>(samples);
      best[f] = std::min(best[f], ns);
      alarms[f] = c.monitor().alarm_samples();
    }
  }
  std::printf("{\n  \"samples\": %ld,\n  \"rounds\": %d,\n  \"checksum\": %.17g,\n  \"runs\": [\n", samples, rounds, sink);
  for (std::size_t f = 0; f < files.size(); ++f)
    std::printf("    {\"file\": \"%s\", \"monitor\": \"%s\", \"ns_per_step\": %.3f, \"alarm_samples\": %ld}%s\n",
                files[f].c_str(), designs[f].monitor.empty() ? "none" : designs[f].monitor.c_str(), best[f], alarms[f],
                f + 1 < files.size() ? "," : "");
  std::printf("  ]\n}\n");
  return 0;
}
