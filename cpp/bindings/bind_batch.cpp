#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "controller_binding.hpp"

namespace pi_robust::bindings {

void bind_batch(py::module_& m) {
  bind_closed_loop_batch<ThreeMassChain, true>(m);
  bind_closed_loop_batch<ThreeMassChain, false>(m);
}

}  // namespace pi_robust::bindings
