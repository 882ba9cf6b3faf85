#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "controller_binding.hpp"

namespace pi_robust::bindings {

void bind_io_linearizing_controller(py::module_& m) {
  bind_controller<ThreeMassChain, true>(m, "ThreeMassChainPIController");
  bind_controller<ThreeMassChain, false>(m, "ThreeMassChainLuenbergerController");
}

}  // namespace pi_robust::bindings
