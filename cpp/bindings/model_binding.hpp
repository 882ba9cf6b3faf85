#pragma once
// The Python-facing methods every model type shares (built-in or generated).

#include "common.hpp"

namespace pi_robust::bindings {

template <class M>
void bind_model_methods(py::class_<M>& cls) {
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  cls.def(
         "dynamics",
         [](const M& self, const Vec& x, const Vec& u, const Vec& d) {
           typename M::State dx;
           self.dynamics(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"),
                         sized<typename M::Disturbance>(d, "d"), dx);
           return Eigen::VectorXd(dx);
         },
         py::arg("x"), py::arg("u"), py::arg("d"))
      .def(
          "nominal_acceleration",
          [](const M& self, const Vec& x, const Vec& u) {
            typename M::Position a;
            self.nominal_acceleration(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"), a);
            return Eigen::VectorXd(a);
          },
          py::arg("x"), py::arg("u"))
      .def(
          "linearization",
          [](const M& self, const Vec& x) {
            typename M::Output alpha;
            typename M::Decoupling gamma;
            self.linearization(sized<typename M::State>(x, "x"), alpha, gamma);
            return py::make_tuple(Eigen::VectorXd(alpha), Eigen::MatrixXd(gamma));
          },
          py::arg("x"))
      .def(
          "disturbance_estimate",
          [](const M& self, const Vec& x, const Vec& eta) {
            typename M::Disturbance d;
            self.disturbance_estimate(sized<typename M::State>(x, "x"), sized<typename M::Estimates>(eta, "eta"), d);
            return Eigen::VectorXd(d);
          },
          py::arg("x"), py::arg("eta"))
      .def_property_readonly_static("NQ", [](py::object) { return M::NQ; })
      .def_property_readonly_static("NU", [](py::object) { return M::NU; })
      .def_property_readonly_static("ND", [](py::object) { return M::ND; })
      .def_property_readonly_static("relative_degree", [](py::object) { return M::relative_degree; })
      .def_property_readonly_static("output_coordinate", [](py::object) { return M::output_coordinate; })
      .def_property_readonly_static("extra_coordinate", [](py::object) { return M::extra_coordinate; });
}

}  // namespace pi_robust::bindings
