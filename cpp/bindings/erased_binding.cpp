// The Python glue of every model, compiled once: a model, its controllers, the closed loop, the
// open loop and the batch behind erased.hpp's interface. The built-in ThreeMassChain comes from
// bind_three_mass_chain.cpp's library, a generated model's from the library pi_robust.codegen
// builds and loads (ModelLibrary, from the address of its `pi_robust_model_library`); every
// model's batch from a batch library codegen builds and loads (BatchLibrary, simulate_batch_with).

#include "common.hpp"

#include "erased_batch.hpp"

#include <memory>
#include <optional>
#include <tuple>

namespace pi_robust::bindings {

using namespace pi_robust::erased;

namespace {

/// A signal as plain data (constant, [(amplitude, omega, phase)], [(t, values)], [(time, height,
/// omega, order)]): what Python hands to every closed-loop binding.
using SignalSpec = std::tuple<double, std::vector<std::tuple<double, double, double>>,
                              std::vector<std::pair<std::vector<double>, std::vector<double>>>,
                              std::vector<std::tuple<double, double, double, int>>>;

std::vector<Signal> make_signals(const std::vector<SignalSpec>& specs) {
  std::vector<Signal> out;
  out.reserve(specs.size());
  for (const auto& [constant, sines, tables, steps] : specs) {
    std::vector<Sine> s;
    for (const auto& [a, w, p] : sines) s.push_back(Sine{a, w, p});
    std::vector<Table> t;
    for (const auto& [times, values] : tables) t.emplace_back(times, values);
    std::vector<Step> st;
    for (const auto& [time, height, omega, order] : steps) st.push_back(Step{time, height, omega, order});
    out.emplace_back(constant, std::move(s), std::move(t), std::move(st));
  }
  return out;
}

/// A freshly cast array made read-only (the results are records, not buffers to write into).
py::object readonly(py::object obj) {
  py::detail::array_proxy(obj.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return obj;
}

/// The log as a dict of read-only arrays, with the controlled outputs.
py::dict log_dict(LoopResult&& r) {
  SimulationLog& log = r.log;
  py::dict d;
  d["t"] = readonly(py::cast(std::move(log.t)));
  d["x"] = readonly(py::cast(std::move(log.x)));
  d["u"] = readonly(py::cast(std::move(log.u)));
  d["y"] = readonly(py::cast(std::move(log.y)));
  d["x_hat"] = readonly(py::cast(std::move(log.x_hat)));
  d["d"] = readonly(py::cast(std::move(log.d)));
  d["d_hat"] = readonly(py::cast(std::move(log.d_hat)));
  d["z"] = readonly(py::cast(std::move(log.z)));
  d["output"] = readonly(py::cast(std::move(r.output)));
  d["reference"] = readonly(py::cast(std::move(log.reference)));
  // per ControlStatus bit, lowest first: how many recorded instants carry it
  long counts[kControlStatusBits] = {};
  for (Eigen::Index i = 0; i < log.status.size(); ++i)
    for (int b = 0; b < kControlStatusBits; ++b) counts[b] += (log.status(i) >> b) & 1;
  py::tuple status_counts(kControlStatusBits);
  for (int b = 0; b < kControlStatusBits; ++b) status_counts[static_cast<std::size_t>(b)] = counts[b];
  d["status_counts"] = status_counts;  // (the per-record flags themselves: read by nobody, not returned)
  d["diverged"] = log.diverged;
  d["failure_time"] = log.failure_time;
  d["steps"] = log.steps;
  d["message"] = log.message;
  d["alarm_time"] = log.alarm_time;
  d["alarm_channel"] = log.alarm_channel;
  d["alarm_samples"] = log.alarm_samples;
  d["reference_changes"] = log.reference_changes;
  return d;
}

/// A fault on an input or a sensor as plain data: (FaultKind, index, value, time).
using FaultSpec = std::tuple<int, int, double, double>;
using DropoutSpec = std::tuple<double, double, int>;
using ChangeSpec = std::pair<double, const AnyModel*>;
/// A dynamic extension's integrators in the sampled loop (SimulationOptions::integrators): the
/// integrators, where each is in the plant state, the plant input each holds (or -1).
using IntegratorSpec = std::tuple<InputIntegrators, std::vector<int>, std::vector<int>>;

SimulationOptions make_options(double t_final, double dt, long sample_every, long record_every, double max_abs_state,
                               std::vector<double> noise_std = {}, std::uint64_t noise_seed = 0,
                               const std::vector<DropoutSpec>& dropouts = {}, long delay_steps = 0,
                               const std::vector<FaultSpec>& faults = {},
                               const std::optional<IntegratorSpec>& integrators = std::nullopt) {
  SimulationOptions o;
  if (integrators) std::tie(o.integrators, o.integrator_states, o.integrator_inputs) = *integrators;
  for (const auto& [kind, index, value, time] : faults) {
    if (kind < 0 || kind > 3) throw py::value_error("fault kind must be 0 .. 3");
    o.faults.push_back(SignalFault{static_cast<FaultKind>(kind), index, value, time});
  }
  o.delay_steps = delay_steps;
  o.noise_std = std::move(noise_std);
  o.noise_seed = noise_seed;
  for (const auto& [start, end, channel] : dropouts) o.dropouts.push_back(MeasurementDropout{start, end, channel});
  o.t_final = t_final;
  o.dt = dt;
  o.sample_every = sample_every;
  o.record_every = record_every;
  o.max_abs_state = max_abs_state;
  return o;
}

std::vector<PlantChangeSpec> make_changes(const std::vector<ChangeSpec>& changes) {
  std::vector<PlantChangeSpec> out;
  for (const auto& [time, plant] : changes) {
    if (plant == nullptr) throw py::value_error("plant_changes: every entry needs a plant, got None");
    out.push_back(PlantChangeSpec{time, plant});
  }
  return out;
}

py::dict evaluation_dict(const Evaluation& ev) {
  py::dict d;
  d["u"] = ev.u;
  d["w"] = ev.w;
  d["x_hat"] = ev.x_hat;
  d["status"] = ev.status;
  return d;
}

/// A loaded model library (a generated model's, or the built-in one), kept alive by every
/// controller type made from it.
struct LibraryRef {
  const Library* lib = nullptr;
  py::object keep;  ///< what holds the library's code loaded (codegen's ctypes handle), or None
};

/// One observer kind of a library's controllers: the callable that makes them, with their
/// layout as attributes (what a controller class with static members was before).
struct ControllerType {
  std::shared_ptr<LibraryRef> ref;
  std::string kind;
  const ControllerShape& shape() const { return ref->lib->controller_shape(kind); }
};

const Library& checked(const Library* lib) {
  if (lib == nullptr) throw py::value_error("the model library returned no library");
  if (lib->abi_version != kAbiVersion)
    throw py::value_error("the model library was built for interface version " + std::to_string(lib->abi_version) +
                          ", this pi_robust._core has version " + std::to_string(kAbiVersion) +
                          ": rebuild it (clear the model cache)");
  return *lib;
}

/// A staged library's provider (Library::set_deferred_provider): calls the Python callable it was
/// given (a py::object*), which returns the address of the second library's entry. Its failure
/// (a compiler error, say) comes back as std::runtime_error with the Python error's text.
const DeferredLibrary* deferred_library(void* context) {
  py::gil_scoped_acquire gil;
  try {
    const auto address = (*static_cast<py::object*>(context))().cast<std::uintptr_t>();
    if (address == 0) throw std::runtime_error("the second model library's entry has address 0");
    return reinterpret_cast<const DeferredLibrary* (*)()>(address)();
  } catch (py::error_already_set& e) {
    throw std::runtime_error(std::string("the model's second library (its step(), fault monitor, open loop and "
                                         "design files) is not available: ") + e.what());
  } catch (const py::cast_error&) {
    throw std::runtime_error("the model's second library: its loader did not return an address (int)");
  }
}

/// The layout attributes a controller and its type share.
template <class T, class Get>
void bind_shape(py::class_<T>& cls, Get get) {
  cls.def_property_readonly("NZ", [get](const T& t) { return get(t).nz; })
      .def_property_readonly("NB", [get](const T& t) { return get(t).nb; })
      .def_property_readonly("NZD", [get](const T& t) { return get(t).nzd; })
      .def_property_readonly("NK", [get](const T& t) { return get(t).nk; })
      .def_property_readonly("NRES", [get](const T& t) { return get(t).nres; })
      .def_property_readonly("kind", [get](const T& t) { return get(t).kind; })
      .def_property_readonly("integral", [get](const T& t) { return get(t).integral; })
      .def_property_readonly("observer_orders", [get](const T& t) { return get(t).observer_orders; })
      .def_property_readonly("observer_offsets", [get](const T& t) { return get(t).observer_offsets; })
      .def_property_readonly("observer_dims", [get](const T& t) { return get(t).observer_dims; })
      .def_property_readonly("observer_coordinates", [get](const T& t) { return get(t).observer_coordinates; })
      .def_property_readonly("reference_offsets", [get](const T& t) { return get(t).reference_offsets; });
}

py::dict batch_dict(const BatchLibrary& lib, const std::vector<const AnyModel*>& plants,
                    const std::vector<const AnyController*>& controllers,
                    const std::vector<std::vector<SignalSpec>>& disturbances,
                    const std::vector<std::vector<SignalSpec>>& references, const std::vector<Eigen::VectorXd>& x0,
                    const std::vector<Eigen::VectorXd>& z0, const std::vector<long>& sample_every, double t_final,
                    double dt, double settling_time, long record_every, double max_abs_state, unsigned threads,
                    const std::vector<long>& delay_steps, const std::vector<std::vector<FaultSpec>>& faults,
                    const std::vector<std::vector<ChangeSpec>>& plant_changes,
                    const std::vector<std::vector<double>>& noise_std, const std::vector<std::uint64_t>& noise_seed,
                    const std::vector<std::vector<DropoutSpec>>& dropouts, int lanes,
                    const std::vector<std::optional<IntegratorSpec>>& integrators) {
  if (lib.abi_version != kAbiVersion) throw py::value_error("the batch library was built for another interface version");
  const std::size_t n = plants.size();
  auto same_length = [n](std::size_t size, const char* name) {
    if (size != n) {
      std::ostringstream os;
      os << name << " must have one entry per plant (" << n << "), got " << size;
      throw py::value_error(os.str());
    }
  };
  same_length(controllers.size(), "controllers");
  same_length(disturbances.size(), "disturbances");
  same_length(references.size(), "references");
  same_length(x0.size(), "x0");
  same_length(z0.size(), "z0");
  same_length(sample_every.size(), "sample_every");
  if (!delay_steps.empty()) same_length(delay_steps.size(), "delay_steps");
  if (!faults.empty()) same_length(faults.size(), "faults");
  if (!plant_changes.empty()) same_length(plant_changes.size(), "plant_changes");
  if (!noise_std.empty()) same_length(noise_std.size(), "noise_std");
  if (!noise_seed.empty()) same_length(noise_seed.size(), "noise_seed");
  if (!dropouts.empty()) same_length(dropouts.size(), "dropouts");
  if (!integrators.empty()) same_length(integrators.size(), "integrators");
  if (record_every < 0) throw py::value_error("record_every must be >= 0 (0 = no trajectories)");
  if (n == 0) throw py::value_error("plants must hold at least one run");
  for (std::size_t i = 0; i < n; ++i)
    if (plants[i] == nullptr || controllers[i] == nullptr)
      throw py::value_error("plants and controllers must not hold None (run " + std::to_string(i) + ")");
  const std::string kind = controllers[0]->shape().kind;

  std::vector<BatchRunSpec> runs(n);
  for (std::size_t i = 0; i < n; ++i) {
    BatchRunSpec& r = runs[i];
    r.plant = plants[i];
    r.controller = controllers[i];
    r.disturbance = make_signals(disturbances[i]);
    r.reference = make_signals(references[i]);
    r.x0 = x0[i];
    r.z0 = z0[i];
    r.options = make_options(t_final, dt, sample_every[i], record_every > 0 ? record_every : 1, max_abs_state,
                             noise_std.empty() ? std::vector<double>{} : noise_std[i],
                             noise_seed.empty() ? 0 : noise_seed[i],
                             dropouts.empty() ? std::vector<DropoutSpec>{} : dropouts[i],
                             delay_steps.empty() ? 0L : delay_steps[i],
                             faults.empty() ? std::vector<FaultSpec>{} : faults[i],
                             integrators.empty() ? std::nullopt : integrators[i]);
    if (!plant_changes.empty()) r.changes = make_changes(plant_changes[i]);
  }
  BatchOptions batch;
  batch.settling_time = settling_time;
  batch.threads = threads;
  batch.keep_logs = record_every > 0;
  batch.lanes = lanes;

  std::vector<BatchSummary> out;
  {
    py::gil_scoped_release release;
    out = lib.run(kind, runs, batch);
  }
  const auto rows = static_cast<Eigen::Index>(n);
  const Eigen::Index ny = out.empty() ? 0 : out[0].max_abs_tracking_error.size();
  const Eigen::Index nu = out.empty() ? 0 : out[0].max_abs_input.size();
  const Eigen::Index nres = out.empty() ? 0 : out[0].peak_statistic.size();
  py::array_t<bool> diverged(static_cast<py::ssize_t>(n));
  Eigen::VectorXd failure_time(rows), alarm_time(rows);
  Eigen::Matrix<long long, Eigen::Dynamic, 1> steps(rows), alarm_channel(rows), alarm_samples(rows), lane_width(rows);
  Eigen::MatrixXd max_e(rows, ny), rms_e(rows, ny), final_e(rows, ny), max_u(rows, nu);
  Eigen::MatrixXd peak(rows, nres), rsum(rows, nres), rsum2(rows, nres), rcount(rows, nres);
  py::list messages, errors, logs;
  auto flag = diverged.mutable_unchecked<1>();
  for (std::size_t i = 0; i < n; ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    BatchSummary& s = out[i];
    flag(static_cast<py::ssize_t>(i)) = s.diverged;
    failure_time(r) = s.failure_time;
    steps(r) = s.steps;
    max_e.row(r) = s.max_abs_tracking_error.transpose();
    rms_e.row(r) = s.rms_tracking_error.transpose();
    final_e.row(r) = s.final_tracking_error.transpose();
    max_u.row(r) = s.max_abs_input.transpose();
    alarm_time(r) = s.alarm_time;
    alarm_channel(r) = s.alarm_channel;
    alarm_samples(r) = s.alarm_samples;
    lane_width(r) = s.lane_width;
    peak.row(r) = s.peak_statistic.transpose();
    rsum.row(r) = s.residual_sum.transpose();
    rsum2.row(r) = s.residual_sum_squares.transpose();
    rcount.row(r) = s.residual_count.transpose();
    messages.append(s.message);
    errors.append(s.error);
    if (s.has_log)
      logs.append(log_dict(std::move(s.log)));
    else
      logs.append(py::none());
  }
  py::dict d;
  d["diverged"] = diverged;
  d["failure_time"] = std::move(failure_time);
  d["steps"] = std::move(steps);
  d["message"] = messages;
  d["error"] = errors;
  d["max_abs_tracking_error"] = std::move(max_e);
  d["rms_tracking_error"] = std::move(rms_e);
  d["final_tracking_error"] = std::move(final_e);
  d["max_abs_input"] = std::move(max_u);
  d["alarm_time"] = std::move(alarm_time);
  d["alarm_channel"] = std::move(alarm_channel);
  d["alarm_samples"] = std::move(alarm_samples);
  d["lane_width"] = std::move(lane_width);
  d["peak_statistic"] = std::move(peak);
  d["residual_sum"] = std::move(rsum);
  d["residual_sum_squares"] = std::move(rsum2);
  d["residual_count"] = std::move(rcount);
  d["logs"] = logs;
  return d;
}

}  // namespace

void bind_erased(py::module_& m, const Library& builtin) {
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  using MatRef = Eigen::Ref<const Eigen::MatrixXd>;

  py::class_<AnyModel> model(m, "Model", "A model of the class of eq. 1 (built-in or generated).");
  model
      .def("measure", [](const AnyModel& s, const Vec& x) { return s.measure(x); }, py::arg("x"))
      .def("output", [](const AnyModel& s, const Vec& x) { return s.output(x); }, py::arg("x"))
      .def(
          "reconstruct",
          [](const AnyModel& s, const Vec& y, const Vec& chains, const Vec& zeta, const Vec& x_start) {
            auto [x, ok] = s.reconstruct(y, chains, zeta, x_start);
            return py::make_tuple(x, ok);
          },
          py::arg("y"), py::arg("chains"), py::arg("zeta"), py::arg("x_start"),
          "x^ from the measurements, the chain estimates (ChainLayout) and the zero-dynamics coordinates; "
          "returns (x, converged).")
      .def("dynamics", [](const AnyModel& s, const Vec& x, const Vec& u, const Vec& d) { return s.dynamics(x, u, d); },
           py::arg("x"), py::arg("u"), py::arg("d"))
      .def(
          "linearization",
          [](const AnyModel& s, const Vec& x) {
            auto [alpha, gamma] = s.linearization(x);
            return py::make_tuple(alpha, gamma);
          },
          py::arg("x"))
      .def("disturbance_estimate", [](const AnyModel& s, const Vec& x, const Vec& eta) { return s.disturbance_estimate(x, eta); },
           py::arg("x"), py::arg("eta"))
      .def(
          "nominal_acceleration",
          [](const AnyModel& s, const Vec& x, const Vec& u) {
            if (s.shape().nq < 0) throw py::attribute_error("nominal_acceleration: the model has no positions (mechanical class only)");
            return s.nominal_acceleration(x, u);
          },
          py::arg("x"), py::arg("u"))
      .def_property_readonly("parameters", &AnyModel::parameters)
      .def_property_readonly("NX", [](const AnyModel& s) { return s.shape().nx; })
      .def_property_readonly("NU", [](const AnyModel& s) { return s.shape().nu; })
      .def_property_readonly("ND", [](const AnyModel& s) { return s.shape().nd; })
      .def_property_readonly("NM", [](const AnyModel& s) { return s.shape().nm; })
      .def_property_readonly("NE", [](const AnyModel& s) { return s.shape().ne; })
      .def_property_readonly("NZD", [](const AnyModel& s) { return s.shape().nzd; })
      .def_property_readonly("NC", [](const AnyModel& s) { return s.shape().nc; })
      .def_property_readonly("NQ",
                             [](const AnyModel& s) {
                               if (s.shape().nq < 0) throw py::attribute_error("NQ: the model has no positions");
                               return s.shape().nq;
                             })
      .def_property_readonly("relative_degree", [](const AnyModel& s) { return s.shape().relative_degree; })
      .def_property_readonly("output_coordinate", [](const AnyModel& s) { return s.shape().output_coordinate; })
      .def_property_readonly("extra_coordinate", [](const AnyModel& s) { return s.shape().extra_coordinate; })
      .def_property_readonly("lane_capable", [](const AnyModel& s) { return s.shape().lane_capable; },
                             "Whether simulate_batch steps several runs of this model at once in SIMD lanes.")
      .def("copy", [](const AnyModel& s) { return s.clone(); });

  py::class_<AnyController> controller(m, "Controller",
                                       "IoLinearizingController of one model type and observer kind (C++).");
  bind_shape(controller, [](const AnyController& c) -> const ControllerShape& { return c.shape(); });
  controller.def_property_readonly("model", &AnyController::model)
      .def_property_readonly("observer_gains", &AnyController::observer_gains)
      .def_property_readonly("feedback_gains", &AnyController::feedback_gains)
      .def_property("reference", &AnyController::reference,
                    [](AnyController& c, const Vec& r) { c.set_reference(r); })
      .def("set_input_limits", [](AnyController& c, const Vec& lo, const Vec& hi) { c.set_input_limits(lo, hi); },
           py::arg("u_min"), py::arg("u_max"))
      .def_property_readonly("input_limits",
                             [](const AnyController& c) {
                               auto [lo, hi] = c.input_limits();
                               return py::make_tuple(lo, hi);
                             })
      .def_property("min_rcond", &AnyController::min_rcond, &AnyController::set_min_rcond)
      .def_property_readonly("consecutive_missing", &AnyController::consecutive_missing)
      .def_property("reference_state", &AnyController::reference_state,
                    [](AnyController& c, const Vec& r) { c.set_reference_state(r); })
      .def(
          "set_discretization",
          [](AnyController& c, const MatRef& phi, const Vec& gv, const Vec& gy, std::optional<double> sample_time) {
            if (sample_time && !(*sample_time > 0.0 && std::isfinite(*sample_time)))
              throw std::invalid_argument("sample_time must be finite and > 0 (or None), got " +
                                          std::to_string(*sample_time));
            c.set_discretization(phi, gv, gy, sample_time ? *sample_time : std::numeric_limits<double>::quiet_NaN());
          },
          py::arg("phi"), py::arg("gv"), py::arg("gy"), py::arg("sample_time") = py::none())
      .def_property_readonly("sample_time",
                             [](const AnyController& c) -> std::optional<double> {
                               if (std::isfinite(c.sample_time())) return c.sample_time();
                               return std::nullopt;
                             })
      .def("law", [](const AnyController& c, const Vec& y, const Vec& z) { return evaluation_dict(c.law(y, z)); },
           py::arg("y"), py::arg("z"))
      .def("observer_derivative", [](const AnyController& c, const Vec& y, const Vec& z) { return c.observer_derivative(y, z); },
           py::arg("y"), py::arg("z"))
      .def("disturbance_estimate",
           [](const AnyController& c, const Vec& z, const Vec& x_hat) { return c.disturbance_estimate(z, x_hat); },
           py::arg("z"), py::arg("x_hat"))
      .def("initial_observer_state", [](const AnyController& c, const Vec& y) { return c.initial_observer_state(y); },
           py::arg("y"))
      .def("reset", [](AnyController& c, const Vec& y) { c.reset(y); }, py::arg("y0"),
           "Observers at rest at the measurements y0 (finite), held input zero.")
      .def_property("observer_state", &AnyController::observer_state,
                    [](AnyController& c, const Vec& z) { c.set_observer_state(z); })
      .def("step", [](AnyController& c, const Vec& y) { return c.step(y); }, py::arg("y"))
      .def("load_deferred", &AnyController::load_deferred,
           "Loads what a generated model's library leaves to its second library (step(), the fault monitor, the "
           "open loop, design files), building it when the cache does not hold it: so that the first step() does "
           "not wait for a compiler. Nothing for a library that holds everything.")
      .def("last_evaluation", [](const AnyController& c) { return evaluation_dict(c.last_evaluation()); })
      .def("set_correction", [](AnyController& c, const Vec& mc) { c.set_correction(mc); }, py::arg("correction"),
           "The discrete-time current form: step() corrects the prediction with y_k by this gain M (stacked like "
           "the bank) before u_k is computed.")
      .def("clear_correction", &AnyController::clear_correction, "Back to the ZOH form.")
      .def_property_readonly("current_form", &AnyController::current_form)
      .def_property_readonly("correction", &AnyController::correction)
      .def_property_readonly("corrected_state", &AnyController::corrected_state)
      .def(
          "set_monitor",
          [](AnyController& c, int kind, const Vec& mean, const Vec& scale, const Vec& threshold, double drift,
             int window, long start_sample, const Eigen::MatrixXd& notch, double notch_quality,
             long baseline_samples, double baseline_memory) {
            c.set_monitor(kind, mean, scale, threshold, drift, window, start_sample, notch, notch_quality,
                          baseline_samples, baseline_memory);
          },
          py::arg("kind"), py::arg("mean"), py::arg("scale"), py::arg("threshold"), py::arg("drift"),
          py::arg("window"), py::arg("start_sample"), py::arg("notch") = Eigen::MatrixXd(),
          py::arg("notch_quality") = 1.0, py::arg("baseline_samples") = 0, py::arg("baseline_memory") = 0.0,
          "The fault monitor step() runs (fault_monitor.hpp); resets it. notch: per residual channel (row) the "
          "notch stage's frequencies in radians per sample (0: none).")
      .def("clear_monitor", &AnyController::clear_monitor)
      .def("restart_monitor", &AnyController::restart_monitor,
           "A new set-point: the monitor's settling window starts over at the next step (what it has seen "
           "stays).")
      .def("copy", &AnyController::clone, "An independent copy (state, settings, monitor).")
      .def_property_readonly("monitor",
                             [](const AnyController& c) {
                               const MonitorView mon = c.monitor();
                               py::dict d;
                               d["enabled"] = mon.enabled;
                               d["kind"] = std::string(detector_name(static_cast<DetectorKind>(mon.kind)));
                               d["statistic"] = mon.statistic;
                               d["peak_statistic"] = mon.peak_statistic;
                               d["threshold"] = mon.threshold;
                               d["notch"] = mon.notch;
                               d["notch_quality"] = mon.notch_quality;
                               d["baseline_samples"] = mon.baseline_samples;
                               d["baseline_memory"] = mon.baseline_memory;
                               d["samples"] = mon.samples;
                               d["alarm_sample"] = mon.alarm_sample;
                               d["alarm_channel"] = mon.alarm_channel;
                               d["alarm_samples"] = mon.alarm_samples;
                               d["watch_from"] = mon.watch_from;
                               return d;
                             })
      .def("residual",
           [](const AnyController& c, const Vec& y, const Vec& z, const Vec& x_hat) { return c.residual(y, z, x_hat); },
           py::arg("y"), py::arg("z"), py::arg("x_hat"),
           "The fault monitor's residuals: disturbance estimates, then the observers' innovations.")
      .def_property_readonly("discretization", [](const AnyController& c) {
        auto [phi, gv, gy] = c.discretization();
        return py::make_tuple(phi, gv, gy);
      });

  py::class_<ControllerType> type(m, "ControllerType",
                                  "The controllers of one model type and observer kind: call it with (model, "
                                  "observer_gains, feedback_gains, reference) to make one.");
  bind_shape(type, [](const ControllerType& t) -> const ControllerShape& { return t.shape(); });
  type.def(
          "__call__",
          [](const ControllerType& t, const AnyModel& model, const Vec& og, const Vec& fg, const Vec& ref) {
            return t.ref->lib->make_controller(t.kind, model, og, fg, ref);
          },
          py::arg("model"), py::arg("observer_gains"), py::arg("feedback_gains"), py::arg("reference"))
      .def(
          "load_design",
          [](const ControllerType& t, const std::string& path, const AnyModel& model) {
            try {
              return t.ref->lib->load_design(t.kind, path, model);
            } catch (const std::runtime_error& e) {
              throw py::value_error(e.what());
            }
          },
          py::arg("path"), py::arg("model"), "The controller of a design file (pi_robust/design_io.hpp).")
      .def("__repr__", [](const ControllerType& t) {
        return "<pi_robust._core.ControllerType " + std::string(t.ref->lib->name) + " '" + t.kind + "'>";
      });

  py::class_<LibraryRef, std::shared_ptr<LibraryRef>>(m, "ModelLibrary",
                                                      "A generated model's library (pi_robust.codegen loads it).")
      .def(py::init([](std::uintptr_t address, py::object keep, py::object deferred) {
             if (address == 0) throw py::value_error("address must be the address of pi_robust_model_library, got 0");
             auto entry = reinterpret_cast<const Library* (*)()>(address);
             auto ref = std::make_shared<LibraryRef>();
             ref->lib = &checked(entry());
             ref->keep = std::move(keep);
             if (!deferred.is_none()) {
               if (!PyCallable_Check(deferred.ptr()))
                 throw py::type_error("deferred must be a callable (it returns the address of the second library's "
                                      "pi_robust_deferred_library) or None");
               if (ref->lib->set_deferred_provider == nullptr)
                 throw py::value_error("deferred: this model library holds everything (it has no second library)");
               // the library keeps the callable for as long as the process runs (libraries are never unloaded)
               ref->lib->set_deferred_provider(&deferred_library, new py::object(std::move(deferred)));
             }
             return ref;
           }),
           py::arg("address"), py::arg("keep") = py::none(), py::arg("deferred") = py::none(),
           "`deferred`: for a staged library, a callable that builds (when needed) and loads its second "
           "library and returns the address of its pi_robust_deferred_library; called, with the GIL, the first "
           "time the library needs it.")
      .def_property_readonly("name", [](const LibraryRef& r) { return std::string(r.lib->name); })
      .def_property_readonly("n_parameters", [](const LibraryRef& r) { return r.lib->n_parameters; })
      .def_property_readonly("kinds", [](const LibraryRef& r) { return std::string(r.lib->kinds); },
                             "The observer kinds whose controllers it makes, quoted.")
      .def("model", [](const LibraryRef& r, const std::vector<double>& p) { return r.lib->make_model(p); },
           py::arg("parameters"))
      .def("controller_type",
           [](const std::shared_ptr<LibraryRef>& r, const std::string& kind) {
             r->lib->controller_shape(kind);  // checks the kind
             return ControllerType{r, kind};
           },
           py::arg("kind"));

  py::class_<BatchLibrary>(m, "BatchLibrary", "A model's batch library (pi_robust.codegen builds and loads it: a generated model's, the built-in one's).")
      .def(py::init([](std::uintptr_t address) {
             if (address == 0) throw py::value_error("address must be the address of pi_robust_batch_library, got 0");
             auto entry = reinterpret_cast<const BatchLibrary* (*)()>(address);
             const BatchLibrary* lib = entry();
             if (lib == nullptr || lib->abi_version != kAbiVersion)
               throw py::value_error("the batch library was built for another interface version: clear the model cache");
             return *lib;
           }),
           py::arg("address"));

  auto builtin_ref = std::make_shared<LibraryRef>();
  builtin_ref->lib = &builtin;
  m.attr("ThreeMassChainPIController") = ControllerType{builtin_ref, PiObservers::name};
  m.attr("ThreeMassChainLuenbergerController") = ControllerType{builtin_ref, LuenbergerObservers::name};

  m.def(
      "simulate",
      [](const AnyModel& plant, const AnyController& controller, const std::vector<SignalSpec>& disturbance_spec,
         const Vec& x0, const std::optional<Eigen::VectorXd>& z0, double t_final, double dt, long sample_every,
         long record_every, double max_abs_state, const std::vector<SignalSpec>& reference_spec,
         std::vector<double> noise_std, std::uint64_t noise_seed, const std::vector<DropoutSpec>& dropouts,
         long delay_steps, const std::vector<FaultSpec>& faults, const std::vector<ChangeSpec>& plant_changes,
         const std::optional<IntegratorSpec>& integrators) {
        const std::vector<Signal> disturbance = make_signals(disturbance_spec), reference = make_signals(reference_spec);
        const auto opt = make_options(t_final, dt, sample_every, record_every, max_abs_state, std::move(noise_std),
                                      noise_seed, dropouts, delay_steps, faults, integrators);
        const std::vector<PlantChangeSpec> changes = make_changes(plant_changes);
        const Eigen::VectorXd x = x0;
        LoopResult r;
        {
          py::gil_scoped_release release;
          r = controller.simulate(plant, disturbance, reference, x, z0, opt, changes);
        }
        return log_dict(std::move(r));
      },
      py::arg("plant"), py::arg("controller"), py::arg("disturbance"), py::arg("x0"), py::arg("z0"),
      py::arg("t_final"), py::arg("dt"), py::arg("sample_every") = 0, py::arg("record_every") = 1,
      py::arg("max_abs_state") = 1e6, py::arg("reference") = std::vector<SignalSpec>{},
      py::arg("noise_std") = std::vector<double>{}, py::arg("noise_seed") = 0,
      py::arg("dropouts") = std::vector<DropoutSpec>{}, py::arg("delay_steps") = 0,
      py::arg("faults") = std::vector<FaultSpec>{}, py::arg("plant_changes") = std::vector<ChangeSpec>{},
      py::arg("integrators") = std::nullopt,
      "The closed loop of `plant` under `controller` (a controller of the plant's model type); `integrators`: a "
      "dynamic extension's (InputIntegrators, their states in x, the plant input each holds or -1), run in the "
      "sampled controller.");

  m.def(
      "simulate_open_loop",
      [](const AnyModel& plant, const std::vector<SignalSpec>& input_spec, const std::vector<SignalSpec>& disturbance_spec,
         const Vec& x0, double t_final, double dt, long record_every, double max_abs_state) {
        const std::vector<Signal> input = make_signals(input_spec), disturbance = make_signals(disturbance_spec);
        const auto opt = make_options(t_final, dt, 0, record_every, max_abs_state);
        const Eigen::VectorXd x = x0;
        LoopResult r;
        {
          py::gil_scoped_release release;
          r = plant.simulate_open_loop(input, disturbance, x, opt);
        }
        return log_dict(std::move(r));
      },
      py::arg("plant"), py::arg("input"), py::arg("disturbance"), py::arg("x0"), py::arg("t_final"), py::arg("dt"),
      py::arg("record_every") = 1, py::arg("max_abs_state") = 1e6);

  m.def(
      "simulate_batch_with", &batch_dict,
      py::arg("library"), py::arg("plants"), py::arg("controllers"), py::arg("disturbances"), py::arg("references"),
      py::arg("x0"), py::arg("z0"), py::arg("sample_every"), py::arg("t_final"), py::arg("dt"),
      py::arg("settling_time"), py::arg("record_every") = 0, py::arg("max_abs_state") = 1e6, py::arg("threads") = 0,
      py::arg("delay_steps") = std::vector<long>{}, py::arg("faults") = std::vector<std::vector<FaultSpec>>{},
      py::arg("plant_changes") = std::vector<std::vector<ChangeSpec>>{},
      py::arg("noise_std") = std::vector<std::vector<double>>{}, py::arg("noise_seed") = std::vector<std::uint64_t>{},
      py::arg("dropouts") = std::vector<std::vector<DropoutSpec>>{}, py::arg("lanes") = 0,
      py::arg("integrators") = std::vector<std::optional<IntegratorSpec>>{},
      "Runs many closed loops of one model and observer type, through `library` (a model's batch library), on "
      "`threads` C++ threads (0 = all cores) with the GIL released, runs of a lane-capable model `lanes` at a time "
      "in SIMD lanes (0 = the default width, 1 = one at a time; the results are the same). Returns per-run metrics "
      "(rows = runs), per-run error messages (non-empty where the run raised) and, with record_every > 0, each "
      "run's log.");
}

}  // namespace pi_robust::bindings
