#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

#include "erased_batch.hpp"

// The batch (its lane loops: three widths, each compiled for its instruction set) is
// instantiated in bind_three_mass_chain_batch_*.cpp, one file per observer kind, so that the
// build compiles them in parallel with this one.
#define PI_ROBUST_THREE_MASS_BATCH(Observers)                                                          \
  extern template std::vector<pi_robust::erased::BatchSummary>                                         \
  pi_robust::erased::run_batch<pi_robust::ThreeMassChain, Observers>(                                  \
      const std::vector<pi_robust::erased::BatchRunSpec>&, const pi_robust::BatchOptions&);
PI_ROBUST_THREE_MASS_BATCH(pi_robust::PiObservers)
PI_ROBUST_THREE_MASS_BATCH(pi_robust::LuenbergerObservers)
#undef PI_ROBUST_THREE_MASS_BATCH

// the built-in library holds everything (no staged build): its deferred operations are its own
PI_ROBUST_ERASED_DEFERRED_HERE(pi_robust::ThreeMassChain, pi_robust::PiObservers)
PI_ROBUST_ERASED_DEFERRED_HERE(pi_robust::ThreeMassChain, pi_robust::LuenbergerObservers)
PI_ROBUST_ERASED_DEFERRED_MODEL_HERE(pi_robust::ThreeMassChain)

namespace pi_robust::bindings {

void bind_erased(py::module_& m, const erased::Library& builtin, const erased::BatchLibrary& builtin_batch);

namespace {
using M = ThreeMassChain;
using Impl = erased::ModelImpl<M>;

std::unique_ptr<erased::AnyModel> make_model(const std::vector<double>& p) {
  if (p.size() != 3)
    throw std::invalid_argument("parameters must be (m, k, kp), got " + std::to_string(p.size()) + " entries");
  return std::make_unique<Impl>(M(p[0], p[1], p[2]));
}

std::vector<erased::BatchSummary> run_batch(const std::string& kind, const std::vector<erased::BatchRunSpec>& runs,
                                            const BatchOptions& options) {
  if (kind == PiObservers::name) return erased::run_batch<M, PiObservers>(runs, options);
  if (kind == LuenbergerObservers::name) return erased::run_batch<M, LuenbergerObservers>(runs, options);
  throw std::invalid_argument("observer kind must be 'pi' or 'luenberger', got '" + kind + "'");
}
}  // namespace

void bind_three_mass_chain(py::module_& m) {
  // the built-in model's library: what a generated model's library offers, compiled into _core
  static const erased::Library library = erased::LibraryOf<M, PiObservers, LuenbergerObservers>::make("ThreeMassChain", 3, &make_model);
  static const erased::BatchLibrary batch{erased::kAbiVersion, &run_batch};
  bind_erased(m, library, batch);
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
