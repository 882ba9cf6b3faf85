#include "common.hpp"

#include <pi_robust/models/three_mass_chain.hpp>

namespace pi_robust::bindings {

void bind_three_mass_chain(py::module_& m) {
  using M = ThreeMassChain;
  py::class_<M>(m, "ThreeMassChain")
      .def(py::init<double, double, double>(), py::arg("m") = 0.5, py::arg("k") = 217.0, py::arg("kp") = 63.5)
      .def_property_readonly("m", &M::m)
      .def_property_readonly("k", &M::k)
      .def_property_readonly("kp", &M::kp)
      .def_property_readonly_static("NQ", [](py::object) { return M::NQ; })
      .def_property_readonly_static("NU", [](py::object) { return M::NU; })
      .def_property_readonly_static("ND", [](py::object) { return M::ND; })
      .def_property_readonly_static("relative_degree", [](py::object) { return M::relative_degree; })
      .def_property_readonly_static("output_coordinate", [](py::object) { return M::output_coordinate; })
      .def_property_readonly_static("extra_coordinate", [](py::object) { return M::extra_coordinate; })
      .def(
          "dynamics",
          [](const M& self, const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::Ref<const Eigen::VectorXd>& u,
             const Eigen::Ref<const Eigen::VectorXd>& d) {
            M::State dx;
            self.dynamics(sized<M::State>(x, "x"), sized<M::Input>(u, "u"), sized<M::Disturbance>(d, "d"), dx);
            return Eigen::VectorXd(dx);
          },
          py::arg("x"), py::arg("u"), py::arg("d"))
      .def(
          "nominal_acceleration",
          [](const M& self, const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::Ref<const Eigen::VectorXd>& u) {
            M::Position a;
            self.nominal_acceleration(sized<M::State>(x, "x"), sized<M::Input>(u, "u"), a);
            return Eigen::VectorXd(a);
          },
          py::arg("x"), py::arg("u"))
      .def(
          "linearization",
          [](const M& self, const Eigen::Ref<const Eigen::VectorXd>& x) {
            M::Output alpha;
            M::Decoupling gamma;
            self.linearization(sized<M::State>(x, "x"), alpha, gamma);
            return py::make_tuple(Eigen::VectorXd(alpha), Eigen::MatrixXd(gamma));
          },
          py::arg("x"))
      .def(
          "disturbance_estimate",
          [](const M& self, const Eigen::Ref<const Eigen::VectorXd>& x, const Eigen::Ref<const Eigen::VectorXd>& eta) {
            M::Disturbance d;
            self.disturbance_estimate(sized<M::State>(x, "x"), sized<M::Estimates>(eta, "eta"), d);
            return Eigen::VectorXd(d);
          },
          py::arg("x"), py::arg("eta"))
      .def(py::pickle([](const M& s) { return py::make_tuple(s.m(), s.k(), s.kp()); },
                      [](const py::tuple& t) { return M(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>()); }))
      .def("__repr__", [](const M& s) {
        std::ostringstream os;
        os << "_core.ThreeMassChain(m=" << s.m() << ", k=" << s.k() << ", kp=" << s.kp() << ")";
        return os.str();
      });
}

}  // namespace pi_robust::bindings
