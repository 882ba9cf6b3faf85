// The sampled controller of a design file in C++, from the plant's measurements to the plant's
// inputs (pi_robust::load_step, input_integrators.hpp): for a design of a dynamic extension (a
// quadrotor, a unicycle) the extension's integrators run inside the step, so the program feeds the
// plant's own measurements and gets the plant's own inputs (a quadrotor: X, Y, Z, psi in; thrust
// and torques out). It replays measurements from a file, one sample per line, and prints the
// inputs, one sample per line: what a C++ loop around real sensors and actuators would call.
// Generic over the generated model (model.hpp defines example::Model). Used by
// tests/test_sampled_step.py, which compares it with pi_robust.SampledStep.
//
//   usage: replay_step <design file> <measurements file>
//   (the first line of the measurements is y0, for reset; every line after it one step)

#include <pi_robust/design_io.hpp>
#include <pi_robust/input_integrators.hpp>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "model.hpp"  // the generated header; defines example::Model

int main(int argc, char** argv) {
  using Model = example::Model;
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s <design file> <measurements file>\n", argv[0]);
    return 2;
  }
  try {
    auto step = pi_robust::load_step<Model, pi_robust::PiObservers>(std::string(argv[1]), Model());
    std::ifstream in(argv[2]);
    if (!in) throw std::runtime_error(std::string("cannot open ") + argv[2]);
    std::string line;
    bool first = true;
    Eigen::VectorXd y(step.plant_measurements());
    while (std::getline(in, line)) {
      std::istringstream row(line);
      for (Eigen::Index i = 0; i < y.size(); ++i)
        if (!(row >> y(i))) throw std::runtime_error("a measurement line with fewer than " + std::to_string(y.size()) +
                                                     " values");
      if (first) {
        step.reset(y);
        first = false;
        continue;
      }
      const Model::Input& u = step.step(y);
      for (Eigen::Index j = 0; j < u.size(); ++j) std::printf(j ? " %.17g" : "%.17g", u(j));
      std::printf(" %u\n", static_cast<unsigned>(step.controller().last_evaluation().status));
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "replay_step: %s\n", e.what());
    return 1;
  }
  return 0;
}
