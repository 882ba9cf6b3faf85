#pragma once
// A designed controller as a small text file: what Python designs with scipy (gains, the exact
// ZOH discretization, references, limits) runs unchanged in a C++ loop.
//
//   pi_robust-design <version>
//   checksum 1 <crc>               (optional, written since 2026-12-25; any version) the CRC-32
//                                  (zlib's) of every later token joined by single spaces: a file
//                                  cut short or changed after it was written is refused
//   model <name>                   the model it was designed for (load_controller checks it
//                                  against Model::model_name where the model type has one)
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
//                                  count / channels, at most kMaxNotches) and monitor_notch_quality;
//                                  (version 6) monitor_baseline_samples, the baseline learned in
//                                  the run (the notch frequencies then its sinusoids), and
//                                  monitor_baseline_memory (samples; 0 or absent: frozen)
//   extension_positions, extension_initial, extension_a, extension_b, extension_c, extension_d
//                                  (version 5, only for a design of a dynamic extension) the
//                                  integrators the controller runs (input_integrators.hpp): where
//                                  each is in the extended measurement vector, their values at
//                                  reset, and the sampled form A, B, C, D (row-major)
//
// Values are read as C numbers (strtod): inf and -inf are valid (an unlimited input bound, a
// channel the monitor does not watch).
// Written by pi_robust.IoLinearizingController.export_design (atomically). Loading is not on the
// per-step path: it allocates and throws std::runtime_error with the reason.

#include <Eigen/Core>

#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "input_integrators.hpp"
#include "io_linearizing_controller.hpp"

namespace pi_robust {

/// 1: the ZOH form; 2: adds `observer_form zoh|current` and, for the current form, the
/// correction gain `correction` (version-1 files are read as the ZOH form); 3: adds the fault
/// monitor (`monitor <kind>` and its settings), optional; 4: adds the monitor's notch stage
/// (written only by a monitor that has one, so that an older reader refuses the file rather than
/// run the monitor without the filter its thresholds were calibrated for); 5: adds a dynamic
/// extension's integrators (`extension_*`, written only for such a design, read by load_step); 6:
/// the monitor's baseline learned in the run (`monitor_baseline_samples`, written only when on).
inline constexpr int kDesignFormatVersion = 6;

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

/// CRC-32 (IEEE 802.3's polynomial, as zlib.crc32) of `data`: a design file's checksum.
inline std::uint32_t design_crc32(const std::string& data) noexcept {
  std::uint32_t c = 0xFFFFFFFFu;
  for (const char ch : data) {
    c ^= static_cast<std::uint32_t>(static_cast<unsigned char>(ch));
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

namespace detail {
/// A `checksum 1 <crc>` entry right after the header must match the tokens after it (a reader
/// without this check takes the entry for a vector it does not use, so older readers still load
/// the file).
inline void check_design_checksum(const std::string& text) {
  std::istringstream tokens(text);
  std::string magic, version, key;
  if (!(tokens >> magic >> version >> key) || key != "checksum") return;
  std::string count, value, token, rest;
  if (!(tokens >> count >> value) || count != "1")
    throw std::runtime_error("design file: 'checksum' must hold one value");
  while (tokens >> token) rest += (rest.empty() ? "" : " ") + token;
  char* end = nullptr;
  const double want = std::strtod(value.c_str(), &end);
  if (end == value.c_str() || *end != '\0' || want != static_cast<double>(design_crc32(rest)))
    throw std::runtime_error(
        "design file: its contents do not match its checksum: the file was cut short or changed after it was "
        "written (export it again; to load a file edited by hand, delete its checksum line)");
}
}  // namespace detail

inline DesignFile read_design(std::istream& source) {
  const std::string text((std::istreambuf_iterator<char>(source)), std::istreambuf_iterator<char>());
  detail::check_design_checksum(text);
  std::istringstream in(text);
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

namespace detail {
/// Whether a model type names itself (`static constexpr const char* model_name`, as the built-in
/// and the generated models do): then a design file's `model` line must be that name.
template <class M, class = void>
struct has_model_name : std::false_type {};
template <class M>
struct has_model_name<M, std::void_t<decltype(M::model_name)>> : std::true_type {};
}  // namespace detail

/// The controller of a design file for `model` (whose parameters the file does not change). A
/// model type that names itself (`Model::model_name`) refuses a file written for another model.
template <class Model, class Observers = PiObservers>
IoLinearizingController<Model, Observers> load_controller(const DesignFile& f, const Model& model) {
  using C = IoLinearizingController<Model, Observers>;
  if constexpr (detail::has_model_name<Model>::value) {
    if (f.model != Model::model_name)
      throw std::runtime_error("design file: written for model '" + f.model + "', this model is '" +
                               std::string(Model::model_name) + "'");
  }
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
    if (f.values.count("monitor_baseline_samples")) {
      const double b = f.get("monitor_baseline_samples", 1)[0];
      if (!(b >= 0.0 && b < 1e15) || b != std::floor(b))
        throw std::runtime_error("design file: monitor_baseline_samples must be an integer >= 0");
      mon.baseline_samples = static_cast<long>(b);
    }
    if (f.values.count("monitor_baseline_memory")) mon.baseline_memory = f.get("monitor_baseline_memory", 1)[0];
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

/// The integrators of a design file's dynamic extension for a model with `inputs` plant inputs
/// (none, u = v, for a file without `extension_positions`).
inline InputIntegrators load_integrators(const DesignFile& f, int inputs) {
  if (!f.values.count("extension_positions")) {
    for (const char* key : {"extension_initial", "extension_a", "extension_b", "extension_c", "extension_d"})
      if (f.values.count(key)) throw std::runtime_error(std::string("design file: '") + key + "' without 'extension_positions'");
    return InputIntegrators(inputs);
  }
  const std::vector<double>& pos = f.values.at("extension_positions");
  const Eigen::Index n = static_cast<Eigen::Index>(pos.size()), m = inputs;
  std::vector<int> positions;
  for (double p : pos) {
    if (!(p >= 0.0 && p < 1e6) || p != std::floor(p))
      throw std::runtime_error("design file: extension_positions must be integers >= 0");
    positions.push_back(static_cast<int>(p));
  }
  const auto mat = [&f](const std::string& key, Eigen::Index rows, Eigen::Index cols) {
    const std::vector<double>& v = f.get(key, static_cast<std::size_t>(rows * cols));
    return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(v.data(), rows,
                                                                                                   cols)
        .eval();
  };
  try {
    return InputIntegrators(mat("extension_a", n, n), mat("extension_b", n, m), mat("extension_c", m, n),
                            mat("extension_d", m, m), positions, mat("extension_initial", n, 1));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("design file: ") + e.what());
  }
}

/// The sampled step of a design file for `model`, from the plant's measurements to the plant's
/// inputs: load_controller's controller with the dynamic extension's integrators the file
/// carries (a file without them: the controller's own step). `Model` is the model the design was
/// made for (for an extension, the extended one, as pi_robust.codegen generates it).
template <class Model, class Observers = PiObservers>
SampledStep<IoLinearizingController<Model, Observers>> load_step(const DesignFile& f, const Model& model) {
  auto controller = load_controller<Model, Observers>(f, model);
  InputIntegrators integrators = load_integrators(f, Model::NU);
  try {
    return SampledStep<IoLinearizingController<Model, Observers>>(std::move(controller), std::move(integrators));
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(std::string("design file: ") + e.what());
  }
}

template <class Model, class Observers = PiObservers>
SampledStep<IoLinearizingController<Model, Observers>> load_step(const std::string& path, const Model& model) {
  return load_step<Model, Observers>(read_design(path), model);
}

}  // namespace pi_robust
