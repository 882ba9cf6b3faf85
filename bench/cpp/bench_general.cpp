// A generated model of the general class against the same model written by hand (issue 11):
// pi_robust::simulate_into of the continuous loop (PI-observers, the law at every RK4 stage) for
//   hand     bench::HandMagLev (bench/cpp/hand_maglev.hpp)
//   closed   the generated MagneticLevitation, closed-form reconstruction
//   newton   the generated MagneticLevitationNewton, Newton reconstruction
// and the reconstruction alone (closed form vs Newton from a warm start). bench/general.py writes
// the two generated headers and the design (IoLinearizingController.export_design, read here
// through pi_robust/design_io.hpp for each of the three model types), builds this with the
// extension's flags and runs it. Prints one JSON object.
//
//   bench_general <design file> <repeat>

#include <pi_robust/design_io.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/simulation.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include "generated_closed.hpp"
#include "generated_newton.hpp"
#include "hand_maglev.hpp"

using Clock = std::chrono::steady_clock;

namespace {

template <class Model>
double loop_ns(const Model& model, const pi_robust::DesignFile& design, int repeat, double& checksum) {
  using Ctrl = pi_robust::IoLinearizingController<Model, pi_robust::PiObservers>;
  // one design for the three models of the same equations: the Newton model is generated under
  // another name, which load_controller checks against the file's 'model' line
  pi_robust::DesignFile same = design;
  if constexpr (pi_robust::detail::has_model_name<Model>::value) same.model = Model::model_name;
  const Ctrl ctrl = pi_robust::load_controller<Model, pi_robust::PiObservers>(same, model);
  typename Model::State x0;
  model.operating_point(x0);
  typename Model::Measurement y0;
  model.measure(x0, y0);
  const typename Ctrl::ObserverState z0 = ctrl.initial_observer_state(y0);
  pi_robust::SimulationOptions opt;
  opt.t_final = 1.0;
  opt.dt = 1e-4;
  opt.record_every = 100;
  const std::vector<pi_robust::Signal> d{pi_robust::Signal(0.1)};
  pi_robust::SimulationLog log;
  double best = 1e300;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = Clock::now();
    pi_robust::simulate_into(log, model, ctrl, d, {}, x0, z0, opt);
    const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / 10000.0;
    best = std::min(best, ns);
    if (log.diverged) {
      std::fprintf(stderr, "diverged: %s\n", log.message.c_str());
      std::exit(1);
    }
  }
  checksum = log.x(0, log.x.cols() - 1);
  return best;
}

template <class Model>
double reconstruct_ns(const Model& model, int repeat) {
  typename Model::State x, start;
  model.operating_point(start);
  typename Model::Measurement y;
  model.measure(start, y);
  typename Model::Chains c;
  typename Model::ZeroState zeta;
  const int n = 200000;
  double best = 1e300, sink = 0.0;
  for (int r = 0; r < repeat; ++r) {
    const auto t0 = Clock::now();
    for (int k = 0; k < n; ++k) {
      // a chain estimate that moves a little from call to call, the warm start the previous x^
      c << 0.01 + 1e-7 * (k & 15), 1e-5 * (k & 7), -0.5 + 1e-3 * (k & 31);
      x = start;
      model.reconstruct(y, c, zeta, x);
      sink += x(2);
      start(2) = x(2);
    }
    best = std::min(best, std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / n);
  }
  if (!(sink == sink)) std::printf("nan\n");
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s <design file> <repeat>\n", argv[0]);
    return 2;
  }
  pi_robust::DesignFile g;
  try {
    g = pi_robust::read_design(argv[1]);
    if (g.model != "MagneticLevitation" || g.observer != "pi")
      throw std::runtime_error("written for model '" + g.model + "', observer '" + g.observer +
                               "'; this benchmark needs MagneticLevitation with PI-observers");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_general: %s: %s\n", argv[1], e.what());
    return 2;
  }
  const int repeat = std::atoi(argv[2]);
  const bench::HandMagLev hand;
  const pi_robust::generated::MagneticLevitation closed;
  const pi_robust::generated::MagneticLevitationNewton newton;
  double c_hand = 0, c_closed = 0, c_newton = 0;
  double hand_ns = 1e300, closed_ns = 1e300, newton_ns = 1e300;
  for (int round = 0; round < 5; ++round) {  // interleaved, best of all rounds
    hand_ns = std::min(hand_ns, loop_ns(hand, g, repeat, c_hand));
    closed_ns = std::min(closed_ns, loop_ns(closed, g, repeat, c_closed));
    newton_ns = std::min(newton_ns, loop_ns(newton, g, repeat, c_newton));
  }
  std::printf(
      "{\"hand_step_ns\": %.2f, \"generated_closed_step_ns\": %.2f, \"generated_newton_step_ns\": %.2f, "
      "\"reconstruct_hand_ns\": %.2f, \"reconstruct_closed_ns\": %.2f, \"reconstruct_newton_ns\": %.2f, "
      "\"final_gap\": [%.15g, %.15g, %.15g]}\n",
      hand_ns, closed_ns, newton_ns, reconstruct_ns(hand, repeat), reconstruct_ns(closed, repeat),
      reconstruct_ns(newton, repeat), c_hand, c_closed, c_newton);
  return 0;
}
