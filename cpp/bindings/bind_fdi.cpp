// The fault monitor's offline statistics (pi_robust.fdi): the same arithmetic as the monitor
// inside IoLinearizingController::step, over a recorded residual sequence.

#include "common.hpp"

#include <pi_robust/fault_monitor.hpp>

namespace pi_robust::bindings {

void bind_fdi(py::module_& m) {
  m.def(
      "monitor_statistics",
      [](const Eigen::MatrixXd& residuals, const Eigen::VectorXd& mean, const Eigen::VectorXd& scale, int kind,
         double drift, int window, long start_sample) {
        if (kind < 0 || kind > 2) throw py::value_error("kind must be 0 (threshold), 1 (cusum) or 2 (glr)");
        py::gil_scoped_release release;
        return monitor_statistics(residuals, mean, scale, static_cast<DetectorKind>(kind), drift, window,
                                  start_sample);
      },
      py::arg("residuals"), py::arg("mean"), py::arg("scale"), py::arg("kind"), py::arg("drift"), py::arg("window"),
      py::arg("start_sample"),
      "Detector statistics of a residual sequence (rows: channels, columns: samples), as the online monitor "
      "computes them.");
  m.attr("MAX_GLR_WINDOW") = kMaxGlrWindow;
}

}  // namespace pi_robust::bindings
