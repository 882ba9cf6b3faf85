#include "common.hpp"

#include <pi_robust/pi_observer.hpp>

namespace pi_robust::bindings {

// The single-chain observer kernels on dynamic sizes: what the controller runs per step, exposed
// so Python can check them against the design-time matrices.
void bind_pi_observer(py::module_& m) {
  m.def(
      "chain_observer_derivative",
      [](const Eigen::Ref<const Eigen::VectorXd>& gains, bool integral, const Eigen::Ref<const Eigen::VectorXd>& z,
         double v, double y) {
        const Eigen::Index n = gains.size();
        if (n < (integral ? 2 : 1)) throw py::value_error("gains: too few entries for a chain observer");
        if (z.size() != n) throw py::value_error("z must have as many entries as gains");
        Eigen::VectorXd dz(n);
        chain_observer_derivative(static_cast<int>(n) - (integral ? 1 : 0), integral, gains.data(), z.data(), v, y,
                                  dz.data());
        return dz;
      },
      py::arg("gains"), py::arg("integral"), py::arg("z"), py::arg("v"), py::arg("y"));
  m.def(
      "chain_observer_update",
      [](const Eigen::Ref<const Eigen::MatrixXd>& phi, const Eigen::Ref<const Eigen::VectorXd>& gv,
         const Eigen::Ref<const Eigen::VectorXd>& gy, const Eigen::Ref<const Eigen::VectorXd>& z, double v,
         double y) {
        const Eigen::Index n = z.size();
        if (phi.rows() != n || phi.cols() != n || gv.size() != n || gy.size() != n)
          throw py::value_error("phi must be (n, n) and gv, gy, z of length n");
        const Eigen::MatrixXd phi_c = phi;  // column-major copy
        Eigen::VectorXd next(n);
        chain_observer_update(static_cast<int>(n), phi_c.data(), static_cast<int>(n), gv.data(), gy.data(), z.data(),
                              v, y, next.data());
        return next;
      },
      py::arg("phi"), py::arg("gv"), py::arg("gy"), py::arg("z"), py::arg("v"), py::arg("y"));
}

}  // namespace pi_robust::bindings
