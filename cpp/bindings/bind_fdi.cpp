// The fault monitor's offline statistics (pi_robust.fdi): the same arithmetic as the monitor
// inside IoLinearizingController::step, over a recorded residual sequence.

#include "common.hpp"

#include <pi_robust/fault_monitor.hpp>

namespace pi_robust::bindings {

void bind_fdi(py::module_& m) {
  m.def(
      "monitor_statistics",
      [](const Eigen::MatrixXd& residuals, const Eigen::VectorXd& mean, const Eigen::VectorXd& scale, int kind,
         double drift, int window, long start_sample, const Eigen::MatrixXd& notch, double notch_quality,
         long baseline_samples, double baseline_memory, const std::vector<long>& restarts) {
        if (kind < 0 || kind > 2) throw py::value_error("kind must be 0 (threshold), 1 (cusum) or 2 (glr)");
        py::gil_scoped_release release;
        return monitor_statistics(residuals, mean, scale, static_cast<DetectorKind>(kind), drift, window,
                                  start_sample, notch, notch_quality, baseline_samples, baseline_memory, restarts);
      },
      py::arg("residuals"), py::arg("mean"), py::arg("scale"), py::arg("kind"), py::arg("drift"), py::arg("window"),
      py::arg("start_sample"), py::arg("notch") = Eigen::MatrixXd(), py::arg("notch_quality") = 1.0,
      py::arg("baseline_samples") = 0, py::arg("baseline_memory") = 0.0, py::arg("restarts") = std::vector<long>(),
      "Detector statistics of a residual sequence (rows: channels, columns: samples), as the online monitor "
      "computes them: the notch stage (per channel the frequencies in radians per sample, 0: none) and the "
      "detector from start_sample; with baseline_samples > 0 the baseline learned in the run over that many "
      "samples, those frequencies its sinusoids, instead of the notch stage and mean/scale (baseline_memory > 0: "
      "an adapting baseline of that memory in samples, baseline_samples its warm-up); the monitor restarted "
      "before the samples in restarts (increasing: the reference changes).");
  m.def(
      "monitor_filter",
      [](const Eigen::MatrixXd& residuals, const Eigen::MatrixXd& notch, double notch_quality, long start_sample,
         const std::vector<long>& restarts) {
        py::gil_scoped_release release;
        return monitor_filter(residuals, notch, notch_quality, start_sample, restarts);
      },
      py::arg("residuals"), py::arg("notch"), py::arg("notch_quality"), py::arg("start_sample"),
      py::arg("restarts") = std::vector<long>(),
      "The residuals after the monitor's notch stage (rows: channels; per channel the frequencies in radians per "
      "sample, 0: none) from start_sample on, the monitor restarted before the samples in restarts, as the online "
      "monitor filters them (the columns it does not watch as they are).");
  m.def(
      "monitor_watched",
      [](long samples, long start_sample, const std::vector<long>& restarts) {
        return monitor_watched(samples, start_sample, restarts);
      },
      py::arg("samples"), py::arg("start_sample"), py::arg("restarts") = std::vector<long>(),
      "Which of `samples` samples the monitor watches (a bool per sample), by its own rule: from start_sample on, "
      "and after a restart before sample k (restarts, increasing) from k + start_sample on.");
  m.def(
      "notch_section",
      [](double theta, double quality) {
        MonitorSettings<1> probe;  // the monitor's own checks of a notch frequency and its Q
        probe.notch(0, 0) = theta;
        probe.notch_quality = quality;
        if (!(theta > 0.0)) throw py::value_error("theta must be in (0, pi) radians per sample, got " +
                                                  std::to_string(theta));
        check_monitor_settings(probe);
        const NotchSection c = notch_section(theta, quality);
        return py::make_tuple(std::vector<double>{c.b0, c.b1, c.b2}, std::vector<double>{1.0, c.a1, c.a2});
      },
      py::arg("theta"), py::arg("quality"),
      "The coefficients (b, a) of the monitor's notch section at theta = omega T radians per sample with quality Q, "
      "as H(z) = (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2).");
  m.attr("MAX_NOTCHES") = kMaxNotches;
  m.attr("MAX_GLR_WINDOW") = kMaxGlrWindow;
}

}  // namespace pi_robust::bindings
