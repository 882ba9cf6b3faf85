#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "batch_binding.hpp"

// The batch (its lane loops: three widths, each compiled for its instruction set) is
// instantiated in bind_three_mass_chain_batch.cpp, one file per observer kind, so that the
// build compiles them in parallel with this one.
#define PI_ROBUST_THREE_MASS_BATCH(Observers)                                                    \
  extern template std::vector<pi_robust::RunSummary<pi_robust::ThreeMassChain>> pi_robust::simulate_batch( \
      const std::vector<pi_robust::BatchRun<pi_robust::ThreeMassChain, Observers>>&, const pi_robust::BatchOptions&);
PI_ROBUST_THREE_MASS_BATCH(pi_robust::PiObservers)
PI_ROBUST_THREE_MASS_BATCH(pi_robust::LuenbergerObservers)
#undef PI_ROBUST_THREE_MASS_BATCH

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
