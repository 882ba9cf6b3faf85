#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "erased.hpp"

// the built-in library holds everything (no staged build): its deferred operations are its own
PI_ROBUST_ERASED_DEFERRED_HERE(pi_robust::ThreeMassChain, pi_robust::PiObservers)
PI_ROBUST_ERASED_DEFERRED_HERE(pi_robust::ThreeMassChain, pi_robust::LuenbergerObservers)
PI_ROBUST_ERASED_DEFERRED_MODEL_HERE(pi_robust::ThreeMassChain)

namespace pi_robust::bindings {

void bind_erased(py::module_& m, const erased::Library& builtin);

namespace {
using M = ThreeMassChain;
using Impl = erased::ModelImpl<M>;

std::unique_ptr<erased::AnyModel> make_model(const std::vector<double>& p) {
  if (p.size() != 3)
    throw std::invalid_argument("parameters must be (m, k, kp), got " + std::to_string(p.size()) + " entries");
  return std::make_unique<Impl>(M(p[0], p[1], p[2]));
}

}  // namespace

void bind_three_mass_chain(py::module_& m) {
  // the built-in model's library: what a generated model's library offers, compiled into _core
  static const erased::Library library = erased::LibraryOf<M, PiObservers, LuenbergerObservers>::make("ThreeMassChain", 3, &make_model);
  bind_erased(m, library);
  py::class_<Impl, erased::AnyModel>(m, "ThreeMassChain")
      .def(py::init([](double mass, double k, double kp) { return std::make_unique<Impl>(M(mass, k, kp)); }),
           py::arg("m") = 0.5, py::arg("k") = 217.0, py::arg("kp") = 63.5)
      .def_property_readonly("m", [](const Impl& s) { return s.get().m(); })
      .def_property_readonly("k", [](const Impl& s) { return s.get().k(); })
      .def_property_readonly("kp", [](const Impl& s) { return s.get().kp(); })
      .def(py::pickle([](const Impl& s) { return py::make_tuple(s.get().m(), s.get().k(), s.get().kp()); },
                      [](const py::tuple& t) {
                        return std::make_unique<Impl>(M(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>()));
                      }))
      .def("__repr__", [](const Impl& s) {
        std::ostringstream os;
        os << "_core.ThreeMassChain(m=" << s.get().m() << ", k=" << s.get().k() << ", kp=" << s.get().kp() << ")";
        return os.str();
      });
}

}  // namespace pi_robust::bindings
