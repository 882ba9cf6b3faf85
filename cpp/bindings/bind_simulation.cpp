#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "controller_binding.hpp"

namespace pi_robust::bindings {

void bind_simulation(py::module_& m) {
  bind_closed_loop<ThreeMassChain, true>(m);
  bind_closed_loop<ThreeMassChain, false>(m);
  bind_open_loop<ThreeMassChain>(m);
}

}  // namespace pi_robust::bindings
