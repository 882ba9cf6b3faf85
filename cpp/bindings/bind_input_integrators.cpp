#include "common.hpp"

#include <pi_robust/input_integrators.hpp>

#include <vector>

namespace pi_robust::bindings {

// A dynamic extension's integrators (input_integrators.hpp), bound once: pi_robust.SampledStep
// runs them around any model's C++ step, so the arithmetic exists once, in C++.
void bind_input_integrators(py::module_& m) {
  using I = InputIntegrators;
  py::class_<I>(m, "InputIntegrators",
                "A dynamic extension's integrators on the controller's side (input_integrators.hpp): "
                "u = C xi + D v, xi <- A xi + B v per sample; the plant's measurements extended by xi.")
      .def(py::init<int>(), py::arg("inputs"))
      .def(py::init([](const Eigen::Ref<const Eigen::MatrixXd>& a, const Eigen::Ref<const Eigen::MatrixXd>& b,
                       const Eigen::Ref<const Eigen::MatrixXd>& c, const Eigen::Ref<const Eigen::MatrixXd>& d,
                       const std::vector<int>& positions, const Eigen::Ref<const Eigen::VectorXd>& initial) {
             return I(a, b, c, d, positions, initial);
           }),
           py::arg("a"), py::arg("b"), py::arg("c"), py::arg("d"), py::arg("positions"), py::arg("initial"))
      .def_property_readonly("states", &I::states)
      .def_property_readonly("inputs", &I::inputs)
      .def_property_readonly("positions",
                             [](const I& s) {
                               std::vector<int> p;
                               for (int i = 0; i < s.states(); ++i) p.push_back(s.position(i));
                               return p;
                             })
      .def_property_readonly("state", [](const I& s) { return Eigen::VectorXd(s.state()); })
      .def_property_readonly("initial", [](const I& s) { return Eigen::VectorXd(s.initial()); })
      .def_property_readonly("a", [](const I& s) { return Eigen::MatrixXd(s.a()); })
      .def_property_readonly("b", [](const I& s) { return Eigen::MatrixXd(s.b()); })
      .def_property_readonly("c", [](const I& s) { return Eigen::MatrixXd(s.c()); })
      .def_property_readonly("d", [](const I& s) { return Eigen::MatrixXd(s.d()); })
      .def("reset", [](I& s) { s.reset(); }, "The integrators back at their initial values.")
      .def(
          "reset", [](I& s, const Eigen::Ref<const Eigen::VectorXd>& xi) { s.reset(xi); }, py::arg("xi"),
          "The integrators at xi.")
      .def(
          "extend",
          [](const I& s, const Eigen::Ref<const Eigen::VectorXd>& y) {
            const Eigen::Index n = y.size() + s.states();
            for (int i = 0; i < s.states(); ++i)
              if (s.position(i) >= n)
                throw py::value_error("y: " + std::to_string(y.size()) + " plant measurements and " +
                                      std::to_string(s.states()) + " integrators make " + std::to_string(n) +
                                      " measurements, an integrator sits at position " +
                                      std::to_string(s.position(i)));
            Eigen::VectorXd out(n);
            s.extend(y, out);
            return out;
          },
          py::arg("y"), "The extended model's measurements: y in order, the integrators at their positions.")
      .def(
          "advance",
          [](I& s, const Eigen::Ref<const Eigen::VectorXd>& v) {
            if (v.size() != s.inputs())
              throw py::value_error("v must have " + std::to_string(s.inputs()) + " entries (the extended inputs), got " +
                                    std::to_string(v.size()));
            Eigen::VectorXd u(s.inputs());
            s.advance(v, u);
            return u;
          },
          py::arg("v"), "u = C xi + D v (the plant's inputs over the sample), then xi <- A xi + B v.");
}

}  // namespace pi_robust::bindings
