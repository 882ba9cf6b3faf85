#include "common.hpp"

#include <pi_robust/signals.hpp>

namespace pi_robust::bindings {

void bind_signals(py::module_& m) {
  py::class_<Table>(m, "Table")
      .def(py::init<std::vector<double>, std::vector<double>>(), py::arg("t"), py::arg("values"))
      .def("__call__", &Table::operator(), py::arg("t"))
      .def_property_readonly("t", &Table::t)
      .def_property_readonly("values", &Table::values);

  py::class_<Signal>(m, "Signal")
      .def(py::init([](double constant, const std::vector<std::tuple<double, double, double>>& sines,
                       const std::vector<Table>& tables, const std::vector<std::tuple<double, double, double, int>>& steps) {
             std::vector<Sine> s;
             s.reserve(sines.size());
             for (const auto& [a, w, p] : sines) s.push_back(Sine{a, w, p});
             std::vector<Step> st;
             for (const auto& [time, height, omega, order] : steps) st.push_back(Step{time, height, omega, order});
             return Signal(constant, std::move(s), tables, std::move(st));
           }),
           py::arg("constant") = 0.0, py::arg("sines") = std::vector<std::tuple<double, double, double>>{},
           py::arg("tables") = std::vector<Table>{},
           py::arg("steps") = std::vector<std::tuple<double, double, double, int>>{})
      .def("derivatives", [](const Signal& s, double t, int order) {
        if (order < 0 || order > kMaxDerivative) throw py::value_error("order must be in [0, 12]");
        Eigen::VectorXd out(order + 1);
        s.derivatives(t, order, out.data());
        return out;
      }, py::arg("t"), py::arg("order"))
      .def("__call__", &Signal::operator(), py::arg("t"))
      .def("evaluate", [](const Signal& s, const Eigen::Ref<const Eigen::VectorXd>& t) {
        Eigen::VectorXd out(t.size());
        for (Eigen::Index i = 0; i < t.size(); ++i) out(i) = s(t(i));
        return out;
      }, py::arg("t"))
      .def_property_readonly("constant", &Signal::constant);
}

}  // namespace pi_robust::bindings
