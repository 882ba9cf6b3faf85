#include "common.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "pi_robust._core: the C++ core (raw bindings; use the pi_robust package instead)";
  m.attr("__version__") = PI_ROBUST_VERSION;
  using namespace pi_robust::bindings;
  bind_signals(m);
  bind_pi_observer(m);
  bind_three_mass_chain(m);
  bind_fdi(m);
}
