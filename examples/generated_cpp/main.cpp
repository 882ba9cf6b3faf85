// A C++ loop around a model generated from sympy (pi_robust.codegen) and a controller designed in
// Python (exported with IoLinearizingController.export_design): nothing here was written by hand
// for a particular system, and no Python runs here. Works for every model of the concept in
// pi_robust/model.hpp: the mechanical class and the general class of eq. 1 (measured states,
// integrated zero dynamics). Build and run: python examples/generated_cpp/run.py
//
//   usage: generated_loop <design file> <t_final> [d_1 ... d_ND]   (constant unknown inputs)

#include <pi_robust/design_io.hpp>
#include <pi_robust/model.hpp>
#include <pi_robust/rk4.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "model.hpp"  // the generated header; defines example::Model

// At rest at the operating point, if the model has one (the general class), else at the origin.
template <class M>
typename M::State initial_state(const M& model) {
  typename M::State x = M::State::Zero();
  if constexpr (pi_robust::detail::has_operating_point<M>::value) model.operating_point(x);
  return x;
}

int main(int argc, char** argv) {
  using Model = example::Model;
  if (argc != 3 && argc != 3 + Model::ND) {
    std::fprintf(stderr, "usage: %s <design file> <t_final> [d_1 ... d_%d]\n", argv[0], Model::ND);
    return 2;
  }
  const Model plant;  // the parameters of the symbolic model
  const pi_robust::DesignFile design = pi_robust::read_design(argv[1]);
  auto ctrl = pi_robust::load_controller<Model, pi_robust::PiObservers>(design, plant);
  const double ts = design.sample_time, dt = ts / 10.0, t_final = std::atof(argv[2]);

  Model::State x = initial_state(plant);
  Model::Input u = Model::Input::Zero();
  Model::Disturbance d = Model::Disturbance::Zero();
  for (int k = 0; k + 3 < argc; ++k) d(k) = std::atof(argv[3 + k]);
  Model::Measurement y;
  plant.measure(x, y);
  ctrl.reset(y);
  pi_robust::Rk4<Model::NX> rk4;
  auto rhs = [&](double, const Model::State& s, Model::State& ds) { plant.dynamics(s, u, d, ds); };
  const long samples = std::lround(t_final / ts);
  double worst = 0.0, total_ns = 0.0;
  unsigned flags = 0;
  for (long k = 0; k < samples; ++k) {
    plant.measure(x, y);
    const auto start = std::chrono::steady_clock::now();
    u = ctrl.step(y);
    total_ns += std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - start).count();
    flags |= ctrl.last_evaluation().status;
    for (int j = 0; j < 10; ++j) rk4.step(rhs, static_cast<double>(k * 10 + j) * dt, dt, x);
    const double t = static_cast<double>(k + 1) * ts;
    if (t >= 0.5 * t_final) {
      Model::Output out;
      plant.output(x, out);
      const Model::Output ref = ctrl.reference();
      for (int i = 0; i < Model::NY; ++i) worst = std::fmax(worst, std::fabs(out(i) - ref(i)));
    }
  }
  std::printf("max tracking error over the second half: %.6e\n", worst);
  std::printf("mean step latency: %.1f ns\n", total_ns / static_cast<double>(samples));
  std::printf("status flags seen: %u\n", flags);
  return std::isfinite(worst) ? 0 : 1;
}
