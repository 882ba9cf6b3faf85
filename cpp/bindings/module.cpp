#include "common.hpp"

#include <pi_robust/lanes.hpp>

#include <string>

PYBIND11_MODULE(_core, m) {
  m.doc() = "pi_robust._core: the C++ core (raw bindings; use the pi_robust package instead)";
  m.attr("__version__") = PI_ROBUST_VERSION;
  using namespace pi_robust::bindings;
  bind_signals(m);
  bind_pi_observer(m);
  bind_three_mass_chain(m);
  bind_fdi(m);
  bind_input_integrators(m);
  m.def("max_lane_width", &pi_robust::max_lane_width,
        "The widest lane group simulate_batch can use on this CPU: 8 with AVX-512, 4 with AVX2, 2 otherwise.");
  m.def("default_lane_width", &pi_robust::default_lane_width,
        "The lane group simulate_batch uses by default on this CPU: max_lane_width().");
  m.def(
      "lane_isa", [](int width) { return std::string(pi_robust::lane_isa(width)); }, py::arg("width"),
      "The instruction set the lane loops of this width are compiled for.");
}
