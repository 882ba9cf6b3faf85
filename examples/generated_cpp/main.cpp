// A C++ loop around a model generated from sympy (pi_robust.codegen) and a controller designed in
// Python (exported with IoLinearizingController.export_design): nothing here was written by hand
// for this particular system. Build and run: python examples/generated_cpp/run.py
//
//   usage: generated_loop <design file> <t_final>

#include <pi_robust/design_io.hpp>
#include <pi_robust/rk4.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "model.hpp"  // the generated header; defines example::Model

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s <design file> <t_final>\n", argv[0]);
    return 2;
  }
  using Model = example::Model;
  const Model plant;  // the parameters of the symbolic model
  const pi_robust::DesignFile design = pi_robust::read_design(argv[1]);
  auto ctrl = pi_robust::load_controller<Model, true>(design, plant);
  const double ts = design.sample_time, dt = ts / 10.0, t_final = std::atof(argv[2]);

  Model::State x = Model::State::Zero();
  Model::Input u = Model::Input::Zero();
  Model::Disturbance d;
  ctrl.reset(x.head<Model::NQ>());
  pi_robust::Rk4<Model::NX> rk4;
  auto rhs = [&](double t, const Model::State& s, Model::State& ds) {
    d(0) = 3.0;
    d(1) = 2.0 * std::sin(4.0 * t);
    plant.dynamics(s, u, d, ds);
  };
  const long samples = std::lround(t_final / ts);
  double worst = 0.0, total_ns = 0.0;
  for (long k = 0; k < samples; ++k) {
    const auto start = std::chrono::steady_clock::now();
    u = ctrl.step(x.head<Model::NQ>());
    total_ns += std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - start).count();
    for (int j = 0; j < 10; ++j) rk4.step(rhs, (k * 10 + j) * dt, dt, x);
    const double t = (k + 1) * ts;
    if (t >= 0.5 * t_final) {
      const Model::Output ref = ctrl.reference();
      for (int i = 0; i < Model::NY; ++i)
        worst = std::fmax(worst, std::fabs(x(Model::output_coordinate[static_cast<std::size_t>(i)]) - ref(i)));
    }
  }
  std::printf("max tracking error over the second half: %.6e\n", worst);
  std::printf("mean step latency: %.1f ns\n", total_ns / static_cast<double>(samples));
  return std::isfinite(worst) ? 0 : 1;
}
