#pragma once
// A designed controller as a small text file: what Python designs with scipy (gains, the exact
// ZOH discretization, references, limits) runs unchanged in a C++ loop.
//
//   pi_robust-design <version>
//   model <name>
//   observer pi|luenberger
//   sample_time <Ts>
//   <key> <count> <values...>      for parameters, observer_gains, feedback_gains, reference,
//                                  phi (row-major), gv, gy, u_min, u_max, min_rcond
//   monitor threshold|cusum|glr    (version 3, optional) the calibrated fault monitor, with
//                                  monitor_mean, monitor_scale, monitor_threshold (per residual
//                                  channel; inf: not watched), monitor_drift, monitor_window,
//                                  monitor_start_sample; (version 4) with its notch stage,
//                                  monitor_notch_frequencies (per residual channel K declared
//                                  disturbance frequencies in rad/s, row by row, 0: none; K =
//                                  count / channels, at most kMaxNotches) and monitor_notch_quality
//
// Values are read as C numbers (strtod): inf and -inf are valid (an unlimited input bound, a
// channel the monitor does not watch).
// Written by pi_robust.IoLinearizingController.export_design (atomically). Loading is not on the
// per-step path: it allocates and throws std::runtime_error with the reason.

#include <Eigen/Core>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "io_linearizing_controller.hpp"

namespace pi_robust {

/// 1: the ZOH form; 2: adds `observer_form zoh|current` and, for the current form, the
/// correction gain `correction` (version-1 files are read as the ZOH form); 3: adds the fault
/// monitor (`monitor <kind>` and its settings), optional; 4: adds the monitor's notch stage
/// (written only by a monitor that has one, so that an older reader refuses the file rather than
/// run the monitor without the filter its thresholds were calibrated for).
inline constexpr int kDesignFormatVersion = 4;

/// The parsed file: header fields and named vectors.
struct DesignFile {
  int version = 0;
  std::string model;
  std::string observer;
  std::string observer_form = "zoh";
  std::string monitor;  ///< the fault monitor's detector (threshold, cusum, glr); empty: none
  double sample_time = 0.0;
  std::map<std::string, std::vector<double>> values;

  const std::vector<double>& get(const std::string& key, std::size_t expected) const {
    const auto it = values.find(key);
    if (it == values.end()) throw std::runtime_error("design file: missing '" + key + "'");
    if (it->second.size() != expected)
      throw std::runtime_error("design file: '" + key + "' has " + std::to_string(it->second.size()) +
                               " values, the model needs " + std::to_string(expected));
    return it->second;
  }
};

inline DesignFile read_design(std::istream& in) {
  DesignFile f;
  std::string magic;
  if (!(in >> magic >> f.version) || magic != "pi_robust-design")
    throw std::runtime_error("design file: not a pi_robust design (no 'pi_robust-design <version>' header)");
  if (f.version > kDesignFormatVersion)
    throw std::runtime_error("design file: format version " + std::to_string(f.version) +
                             " was written by a newer pi_robust (this one reads up to " +
                             std::to_string(kDesignFormatVersion) + ")");
  std::string key, previous = "the header";
  while (in >> key) {
    if (!key.empty() && (std::isdigit(static_cast<unsigned char>(key[0])) || key[0] == '-' || key[0] == '+' ||
                         key[0] == '.'))
      throw std::runtime_error("design file: a value '" + key + "' where a key was expected: '" + previous +
                               "' has more values than its count");
    previous = key;
    if (key == "model") {
      in >> f.model;
    } else if (key == "observer") {
      in >> f.observer;
    } else if (key == "observer_form") {
      in >> f.observer_form;
      if (f.observer_form != "zoh" && f.observer_form != "current")
        throw std::runtime_error("design file: observer_form must be 'zoh' or 'current', got '" + f.observer_form + "'");
    } else if (key == "monitor") {
      in >> f.monitor;
      if (f.monitor != "threshold" && f.monitor != "cusum" && f.monitor != "glr")
        throw std::runtime_error("design file: monitor must be 'threshold', 'cusum' or 'glr', got '" + f.monitor + "'");
    } else if (key == "sample_time") {
      in >> f.sample_time;
    } else {
      std::size_t n = 0;
      if (!(in >> n)) throw std::runtime_error("design file: '" + key + "' needs a count");
      std::vector<double> v(n);
      std::string token;
      for (double& x : v) {
        if (!(in >> token)) throw std::runtime_error("design file: '" + key + "' has fewer than " + std::to_string(n) + " values");
        char* end = nullptr;
        x = std::strtod(token.c_str(), &end);
        if (end == token.c_str() || *end != '\0')
          throw std::runtime_error("design file: '" + key + "' has a value '" + token + "' that is not a number");
      }
      f.values[key] = std::move(v);
    }
    if (!in) throw std::runtime_error("design file: malformed entry '" + key + "'");
  }
  if (!(f.sample_time > 0.0)) throw std::runtime_error("design file: sample_time must be > 0");
  return f;
}

inline DesignFile read_design(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("design file: cannot open '" + path + "'");
  return read_design(in);
}

/// The controller of a design file for `model` (whose parameters the file does not change).
template <class Model, class Observers = PiObservers>
IoLinearizingController<Model, Observers> load_controller(const DesignFile& f, const Model& model) {
  using C = IoLinearizingController<Model, Observers>;
  const std::string kind = Observers::name;
  if (f.observer != kind)
    throw std::runtime_error("design file: observer '" + f.observer + "', this controller type is '" + kind + "'");
  const auto vec = [&f](const std::string& key, int n) {
    const std::vector<double>& v = f.get(key, static_cast<std::size_t>(n));
    return Eigen::Map<const Eigen::VectorXd>(v.data(), n);
  };
  C c(model, vec("observer_gains", C::NB), vec("feedback_gains", C::NK), vec("reference", C::NY));
  const std::vector<double>& phi = f.get("phi", static_cast<std::size_t>(C::NB * C::NB));
  typename C::ObserverMatrix m;
  for (int i = 0; i < C::NB; ++i)
    for (int j = 0; j < C::NB; ++j) m(i, j) = phi[static_cast<std::size_t>(i * C::NB + j)];
  c.set_discretization(m, vec("gv", C::NB), vec("gy", C::NB), f.sample_time);
  if (f.observer_form == "current") {
    c.set_correction(vec("correction", C::NB));
  } else if (f.values.count("correction")) {
    throw std::runtime_error("design file: a 'correction' gain belongs to observer_form current, the file says zoh");
  }
  if (f.values.count("u_min")) c.set_input_limits(vec("u_min", C::NU), vec("u_max", C::NU));
  if (f.values.count("min_rcond")) c.set_min_rcond(f.get("min_rcond", 1)[0]);
  if (!f.monitor.empty()) {
    typename C::Monitor::Settings mon;
    mon.kind = f.monitor == "threshold" ? DetectorKind::kThreshold
                                      : (f.monitor == "cusum" ? DetectorKind::kCusum : DetectorKind::kGlr);
    mon.mean = vec("monitor_mean", C::NRES);
    mon.scale = vec("monitor_scale", C::NRES);
    mon.threshold = vec("monitor_threshold", C::NRES);
    mon.drift = f.get("monitor_drift", 1)[0];
    const double window = f.get("monitor_window", 1)[0], start = f.get("monitor_start_sample", 1)[0];
    if (!(window >= 1.0 && window <= kMaxGlrWindow) || window != std::floor(window))
      throw std::runtime_error("design file: monitor_window must be an integer in [1, " +
                               std::to_string(kMaxGlrWindow) + "]");
    if (!(start >= 0.0 && start < 1e15) || start != std::floor(start))
      throw std::runtime_error("design file: monitor_start_sample must be an integer >= 0");
    mon.window = static_cast<int>(window);
    mon.start_sample = static_cast<long>(start);
    if (f.values.count("monitor_notch_frequencies")) {
      const std::vector<double>& w = f.values.at("monitor_notch_frequencies");
      const std::size_t rows = static_cast<std::size_t>(C::NRES);
      if (w.empty() || w.size() % rows != 0 || w.size() / rows > static_cast<std::size_t>(kMaxNotches))
        throw std::runtime_error("design file: monitor_notch_frequencies must hold K values per residual channel (" +
                                 std::to_string(C::NRES) + " channels, 1 <= K <= " + std::to_string(kMaxNotches) +
                                 "), got " + std::to_string(w.size()));
      const std::size_t k = w.size() / rows;
      for (std::size_t i = 0; i < rows; ++i)
        for (std::size_t j = 0; j < k; ++j)
          mon.notch(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = w[i * k + j] * f.sample_time;
      mon.notch_quality = f.get("monitor_notch_quality", 1)[0];
    } else if (f.values.count("monitor_notch_quality")) {
      throw std::runtime_error("design file: monitor_notch_quality without monitor_notch_frequencies");
    }
    try {
      c.set_monitor(mon);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(std::string("design file: ") + e.what());
    }
  }
  return c;
}

template <class Model, class Observers = PiObservers>
IoLinearizingController<Model, Observers> load_controller(const std::string& path, const Model& model) {
  return load_controller<Model, Observers>(read_design(path), model);
}

}  // namespace pi_robust
