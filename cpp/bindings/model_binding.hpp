#pragma once
// The Python-facing methods every model type shares (built-in or generated).

#include "common.hpp"

#include <pi_robust/model.hpp>

#include <type_traits>

namespace pi_robust::bindings {

template <class M, class = void>
struct has_positions : std::false_type {};
template <class M>
struct has_positions<M, std::void_t<decltype(M::NQ)>> : std::true_type {};

template <class M>
void bind_model_methods(py::class_<M>& cls) {
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  cls.def(
         "measure",
         [](const M& self, const Vec& x) {
           typename M::Measurement y;
           self.measure(sized<typename M::State>(x, "x"), y);
           return Eigen::VectorXd(y);
         },
         py::arg("x"))
      .def(
          "output",
          [](const M& self, const Vec& x) {
            typename M::Output y;
            self.output(sized<typename M::State>(x, "x"), y);
            return Eigen::VectorXd(y);
          },
          py::arg("x"))
      .def(
          "reconstruct",
          [](const M& self, const Vec& y, const Vec& chains, const Vec& zeta, const Vec& x_start) {
            typename M::State x = sized<typename M::State>(x_start, "x_start");
            const bool ok = self.reconstruct(sized<typename M::Measurement>(y, "y"),
                                             sized<ChainEstimates<M>>(chains, "chains"),
                                             sized<typename M::ZeroState>(zeta, "zeta"), x);
            return py::make_tuple(Eigen::VectorXd(x), ok);
          },
          py::arg("y"), py::arg("chains"), py::arg("zeta"), py::arg("x_start"),
          "x^ from the measurements, the chain estimates (ChainLayout) and the zero-dynamics coordinates; "
          "returns (x, converged).")
      .def_property_readonly_static("NX", [](py::object) { return M::NX; })
      .def_property_readonly_static("NM", [](py::object) { return M::NM; })
      .def_property_readonly_static("NE", [](py::object) { return M::NE; })
      .def_property_readonly_static("NZD", [](py::object) { return M::NZD; })
      .def_property_readonly_static("NC", [](py::object) { return ChainLayout<M>::NC; })
      .def(
         "dynamics",
         [](const M& self, const Vec& x, const Vec& u, const Vec& d) {
           typename M::State dx;
           self.dynamics(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"),
                         sized<typename M::Disturbance>(d, "d"), dx);
           return Eigen::VectorXd(dx);
         },
         py::arg("x"), py::arg("u"), py::arg("d"))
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
      .def_property_readonly_static("NU", [](py::object) { return M::NU; })
      .def_property_readonly_static("ND", [](py::object) { return M::ND; })
      .def_property_readonly_static("relative_degree", [](py::object) { return M::relative_degree; })
      .def_property_readonly_static("output_coordinate", [](py::object) { return M::output_coordinate; })
      .def_property_readonly_static("extra_coordinate", [](py::object) {
        std::vector<int> c;
        for (int j = 0; j < M::NE; ++j) c.push_back(observer_coordinate<M>(M::NY + j));
        return c;
      });
  if constexpr (has_positions<M>::value) {
    cls.def_property_readonly_static("NQ", [](py::object) { return M::NQ; })
        .def(
            "nominal_acceleration",
            [](const M& self, const Vec& x, const Vec& u) {
              Eigen::Matrix<double, M::NQ, 1> a;
              self.nominal_acceleration(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"), a);
              return Eigen::VectorXd(a);
            },
            py::arg("x"), py::arg("u"));
  }
}

}  // namespace pi_robust::bindings
