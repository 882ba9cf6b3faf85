#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "controller_binding.hpp"

namespace pi_robust::bindings {

void bind_three_mass_chain(py::module_& m) {
  using M = ThreeMassChain;
  py::class_<M> cls(m, "ThreeMassChain");
  cls.def(py::init<double, double, double>(), py::arg("m") = 0.5, py::arg("k") = 217.0, py::arg("kp") = 63.5)
      .def_property_readonly("m", &M::m)
      .def_property_readonly("k", &M::k)
      .def_property_readonly("kp", &M::kp)
      .def(py::pickle([](const M& s) { return py::make_tuple(s.m(), s.k(), s.kp()); },
                      [](const py::tuple& t) { return M(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>()); }))
      .def("__repr__", [](const M& s) {
        std::ostringstream os;
        os << "_core.ThreeMassChain(m=" << s.m() << ", k=" << s.k() << ", kp=" << s.kp() << ")";
        return os.str();
      });
  register_model(m, cls, "ThreeMassChain");
}

}  // namespace pi_robust::bindings
