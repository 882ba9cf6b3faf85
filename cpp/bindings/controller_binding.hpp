#pragma once
// Binding templates for a controller and its closed loop over one model type, so every model
// (built-in or generated) is exposed the same way. The batch's are in batch_binding.hpp (a
// generated model builds them apart, and a change of the batch's headers rebuilds only that part).

#include "common.hpp"

#include "model_binding.hpp"

#include <pi_robust/design_io.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/simulation.hpp>

#include <optional>

namespace pi_robust::bindings {

template <class Model, class Observers>
void bind_controller(py::module_& m, const char* name, bool local = true) {
  using C = IoLinearizingController<Model, Observers>;
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  auto evaluation_dict = [](const typename C::Evaluation& ev) {
    py::dict d;
    d["u"] = Eigen::VectorXd(ev.u);
    d["w"] = Eigen::VectorXd(ev.w);
    d["x_hat"] = Eigen::VectorXd(ev.x_hat);
    d["status"] = ev.status;
    return d;
  };
  py::class_<C>(m, name, py::module_local(local))
      .def(py::init([](const Model& model, const Vec& observer_gains, const Vec& feedback_gains, const Vec& reference) {
             return C(model, sized<typename C::ObserverGains>(observer_gains, "observer_gains"),
                      sized<typename C::FeedbackGains>(feedback_gains, "feedback_gains"),
                      sized<typename C::Output>(reference, "reference"));
           }),
           py::arg("model"), py::arg("observer_gains"), py::arg("feedback_gains"), py::arg("reference"))
      .def_property_readonly_static("NZ", [](py::object) { return C::NZ; })
      .def_property_readonly_static("NB", [](py::object) { return C::NB; })
      .def_property_readonly_static("NZD", [](py::object) { return C::NZD; })
      .def_property_readonly_static("kind", [](py::object) { return std::string(Observers::name); })
      .def_property_readonly_static("NK", [](py::object) { return C::NK; })
      .def_property_readonly_static("integral", [](py::object) { return C::integral; })
      .def_property_readonly_static("observer_orders", [](py::object) { return C::layout.order; })
      .def_property_readonly_static("observer_offsets", [](py::object) { return C::layout.offset; })
      .def_property_readonly_static("observer_dims", [](py::object) { return C::layout.dim; })
      .def_property_readonly_static("observer_coordinates", [](py::object) { return C::coordinate; })
      .def_property_readonly("model", &C::model)
      .def_property_readonly("observer_gains", [](const C& c) { return Eigen::VectorXd(c.observer_gains()); })
      .def_property_readonly("feedback_gains", [](const C& c) { return Eigen::VectorXd(c.feedback_gains()); })
      .def_property("reference", [](const C& c) { return Eigen::VectorXd(c.reference()); },
                    [](C& c, const Vec& r) { c.set_reference(sized<typename C::Output>(r, "reference")); })
      .def(
          "set_input_limits",
          [](C& c, const Vec& lo, const Vec& hi) {
            c.set_input_limits(sized<typename C::Input>(lo, "u_min"), sized<typename C::Input>(hi, "u_max"));
          },
          py::arg("u_min"), py::arg("u_max"))
      .def_property_readonly("input_limits", [](const C& c) {
        return py::make_tuple(Eigen::VectorXd(c.input_min()), Eigen::VectorXd(c.input_max()));
      })
      .def_property("min_rcond", &C::min_rcond, &C::set_min_rcond)
      .def_property_readonly("consecutive_missing", &C::consecutive_missing)
      .def_property_readonly_static("reference_offsets", [](py::object) { return C::reference_offset; })
      .def_property(
          "reference_state", [](const C& c) { return Eigen::VectorXd(c.reference_state()); },
          [](C& c, const Vec& r) { c.set_reference_state(sized<typename C::ReferenceState>(r, "reference_state")); })
      .def(
          "set_discretization",
          [](C& c, const Eigen::Ref<const Eigen::MatrixXd>& phi, const Vec& gv, const Vec& gy,
             std::optional<double> sample_time) {
            if (sample_time && !(*sample_time > 0.0 && std::isfinite(*sample_time)))
              throw std::invalid_argument("sample_time must be finite and > 0 (or None), got " +
                                          std::to_string(*sample_time));
            c.set_discretization(sized_matrix<typename C::ObserverMatrix>(phi, "phi"),
                                 sized<typename C::ObserverGains>(gv, "gv"), sized<typename C::ObserverGains>(gy, "gy"),
                                 sample_time ? *sample_time : std::numeric_limits<double>::quiet_NaN());
          },
          py::arg("phi"), py::arg("gv"), py::arg("gy"), py::arg("sample_time") = py::none())
      .def_property_readonly("sample_time",
                             [](const C& c) -> std::optional<double> {
                               if (std::isfinite(c.sample_time())) return c.sample_time();
                               return std::nullopt;
                             })
      .def(
          "law",
          [evaluation_dict](const C& c, const Vec& y, const Vec& z) {
            typename C::Evaluation ev = c.initial_evaluation();
            c.law(sized<typename C::Measurement>(y, "y"), sized<typename C::ObserverState>(z, "z"), ev);
            return evaluation_dict(ev);
          },
          py::arg("y"), py::arg("z"))
      .def(
          "observer_derivative",
          [](const C& c, const Vec& y_in, const Vec& z_in) {
            const auto y = sized<typename C::Measurement>(y_in, "y");
            const auto z = sized<typename C::ObserverState>(z_in, "z");
            typename C::Evaluation ev = c.initial_evaluation();
            c.law(y, z, ev);
            typename C::ObserverState dz;
            c.observer_derivative(y, z, ev, dz);
            return Eigen::VectorXd(dz);
          },
          py::arg("y"), py::arg("z"))
      .def(
          "disturbance_estimate",
          [](const C& c, const Vec& z, const Vec& x_hat) {
            typename Model::Disturbance d;
            c.disturbance_estimate(sized<typename C::ObserverState>(z, "z"), sized<typename Model::State>(x_hat, "x_hat"),
                                   d);
            return Eigen::VectorXd(d);
          },
          py::arg("z"), py::arg("x_hat"))
      .def(
          "initial_observer_state",
          [](const C& c, const Vec& y) {
            return Eigen::VectorXd(c.initial_observer_state(sized<typename C::Measurement>(y, "y")));
          },
          py::arg("y"))
      .def(
          "reset",
          [](C& c, const Vec& y) {
            const auto y0 = sized<typename C::Measurement>(y, "y0");
            detail::require_finite(y0, "y0");
            c.reset(y0);
          },
          py::arg("y0"), "Observers at rest at the measurements y0 (finite), held input zero.")
      .def_property(
          "observer_state", [](const C& c) { return Eigen::VectorXd(c.observer_state()); },
          [](C& c, const Vec& z) { c.set_observer_state(sized<typename C::ObserverState>(z, "z")); })
      .def(
          "step",
          [](C& c, const Vec& y_in) {
            const auto y = sized<typename C::Measurement>(y_in, "y");
            if (!c.discretized())
              throw py::value_error(
                  "step() needs the observers' discretization: build the controller with "
                  "IoLinearizingController.to_core(sample_time=...) or call set_discretization first");
            return Eigen::VectorXd(c.step(y));
          },
          py::arg("y"))
      .def("last_evaluation", [evaluation_dict](const C& c) { return evaluation_dict(c.last_evaluation()); })
      .def(
          "set_correction",
          [](C& c, const Vec& m) { c.set_correction(sized<typename C::ObserverGains>(m, "correction")); },
          py::arg("correction"),
          "The discrete-time current form: step() corrects the prediction with y_k by this gain M (stacked like "
          "the bank) before u_k is computed.")
      .def("clear_correction", &C::clear_correction, "Back to the ZOH form.")
      .def_property_readonly("current_form", &C::current_form)
      .def_property_readonly("correction", [](const C& c) { return Eigen::VectorXd(c.correction()); })
      .def_property_readonly("corrected_state", [](const C& c) { return Eigen::VectorXd(c.corrected_state()); })
      .def_property_readonly_static("NRES", [](py::object) { return C::NRES; })
      .def(
          "set_monitor",
          [](C& c, int kind, const Vec& mean, const Vec& scale, const Vec& threshold, double drift, int window,
             long start_sample, const Eigen::MatrixXd& notch, double notch_quality) {
            if (kind < 0 || kind > 2) throw py::value_error("kind must be 0 (threshold), 1 (cusum) or 2 (glr)");
            typename C::Monitor::Settings st;
            st.kind = static_cast<DetectorKind>(kind);
            st.mean = sized<typename C::Residual>(mean, "mean");
            st.scale = sized<typename C::Residual>(scale, "scale");
            st.threshold = sized<typename C::Residual>(threshold, "threshold");
            st.drift = drift;
            st.window = window;
            st.start_sample = start_sample;
            if (notch.size() != 0) {
              if (notch.rows() != C::NRES || notch.cols() > kMaxNotches)
                throw py::value_error("notch must have " + std::to_string(C::NRES) + " rows (residual channels) and at "
                                      "most " + std::to_string(kMaxNotches) + " columns, got " +
                                      std::to_string(notch.rows()) + " x " + std::to_string(notch.cols()));
              st.notch.leftCols(notch.cols()) = notch;
            }
            st.notch_quality = notch_quality;
            c.set_monitor(st);
          },
          py::arg("kind"), py::arg("mean"), py::arg("scale"), py::arg("threshold"), py::arg("drift"),
          py::arg("window"), py::arg("start_sample"), py::arg("notch") = Eigen::MatrixXd(),
          py::arg("notch_quality") = 1.0,
          "The fault monitor step() runs (fault_monitor.hpp); resets it. notch: per residual channel (row) the "
          "notch stage's frequencies in radians per sample (0: none).")
      .def("clear_monitor", &C::clear_monitor)
      .def("copy", [](const C& c) { return C(c); }, "An independent copy (state, settings, monitor).")
      .def_property_readonly("monitor", [](const C& c) {
        const auto& mon = c.monitor();
        py::dict d;
        d["enabled"] = mon.enabled();
        d["kind"] = std::string(detector_name(mon.settings().kind));
        d["statistic"] = Eigen::VectorXd(mon.statistic());
        d["peak_statistic"] = Eigen::VectorXd(mon.peak_statistic());
        d["threshold"] = Eigen::VectorXd(mon.settings().threshold);
        d["notch"] = Eigen::MatrixXd(mon.settings().notch);
        d["notch_quality"] = mon.settings().notch_quality;
        d["samples"] = mon.samples();
        d["alarm_sample"] = mon.alarm_sample();
        d["alarm_channel"] = mon.alarm_channel();
        d["alarm_samples"] = mon.alarm_samples();
        return d;
      })
      .def(
          "residual",
          [](const C& c, const Vec& y, const Vec& z, const Vec& x_hat) {
            typename C::Residual r;
            c.residual(sized<typename C::Measurement>(y, "y"), sized<typename C::ObserverState>(z, "z"),
                       sized<typename Model::State>(x_hat, "x_hat"), r);
            return Eigen::VectorXd(r);
          },
          py::arg("y"), py::arg("z"), py::arg("x_hat"),
          "The fault monitor's residuals: disturbance estimates, then the observers' innovations.")
      .def_property_readonly("discretization", [](const C& c) {
        return py::make_tuple(Eigen::MatrixXd(c.discretization_matrix()), Eigen::VectorXd(c.discretization_gv()),
                              Eigen::VectorXd(c.discretization_gy()));
      })
      .def_static(
          "load_design",
          [](const std::string& path, const Model& model) {
            try {
              return load_controller<Model, Observers>(path, model);
            } catch (const std::runtime_error& e) {
              throw py::value_error(e.what());
            }
          },
          py::arg("path"), py::arg("model"), "The controller of a design file (pi_robust/design_io.hpp).");
}

/// A signal as plain data (constant, [(amplitude, omega, phase)], [(t, values)]): what Python
/// hands to every closed-loop binding, so extensions built separately (generated models) need
/// no shared pybind11 type registry.
using SignalSpec = std::tuple<double, std::vector<std::tuple<double, double, double>>,
                              std::vector<std::pair<std::vector<double>, std::vector<double>>>,
                              std::vector<std::tuple<double, double, double, int>>>;

inline std::vector<Signal> make_signals(const std::vector<SignalSpec>& specs) {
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
inline py::object readonly(py::object obj) {
  py::detail::array_proxy(obj.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return obj;
}

/// The log as a dict of read-only arrays, with the controlled outputs (rows of x) added.
template <class Model>
py::dict log_dict(const Model& plant, SimulationLog&& log) {
  Eigen::MatrixXd output(Model::NY, log.x.cols());
  for (Eigen::Index j = 0; j < log.x.cols(); ++j) {
    typename Model::Output y;
    plant.output(log.x.col(j), y);
    output.col(j) = y;
  }
  py::dict d;
  d["t"] = readonly(py::cast(std::move(log.t)));
  d["x"] = readonly(py::cast(std::move(log.x)));
  d["u"] = readonly(py::cast(std::move(log.u)));
  d["y"] = readonly(py::cast(std::move(log.y)));
  d["x_hat"] = readonly(py::cast(std::move(log.x_hat)));
  d["d"] = readonly(py::cast(std::move(log.d)));
  d["d_hat"] = readonly(py::cast(std::move(log.d_hat)));
  d["z"] = readonly(py::cast(std::move(log.z)));
  d["output"] = readonly(py::cast(std::move(output)));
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
  return d;
}

template <class Model>
typename Model::Measurement measured(const Model& plant, const typename Model::State& x) {
  typename Model::Measurement y;
  plant.measure(x, y);
  return y;
}

/// A fault on an input or a sensor as plain data: (FaultKind, index, value, time).
using FaultSpec = std::tuple<int, int, double, double>;

template <class Model>
std::vector<PlantChange<Model>> make_changes(const std::vector<std::pair<double, Model>>& changes) {
  std::vector<PlantChange<Model>> out;
  out.reserve(changes.size());
  for (const auto& [time, plant] : changes) out.push_back(PlantChange<Model>{time, plant});
  return out;
}

inline SimulationOptions make_options(double t_final, double dt, long sample_every, long record_every,
                                      double max_abs_state, std::vector<double> noise_std = {},
                                      std::uint64_t noise_seed = 0,
                                      const std::vector<std::tuple<double, double, int>>& dropouts = {},
                                      long delay_steps = 0, const std::vector<FaultSpec>& faults = {}) {
  SimulationOptions o;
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

template <class Model, class Observers>
void bind_closed_loop(py::module_& m) {
  using C = IoLinearizingController<Model, Observers>;
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  m.def(
      "simulate",
      [](const Model& plant, const C& controller, const std::vector<SignalSpec>& disturbance_spec, const Vec& x0_in,
         const std::optional<Vec>& z0_in, double t_final, double dt, long sample_every, long record_every,
         double max_abs_state, const std::vector<SignalSpec>& reference_spec, std::vector<double> noise_std,
         std::uint64_t noise_seed, const std::vector<std::tuple<double, double, int>>& dropouts, long delay_steps,
         const std::vector<FaultSpec>& faults, const std::vector<std::pair<double, Model>>& plant_changes) {
        const std::vector<Signal> disturbance = make_signals(disturbance_spec), reference = make_signals(reference_spec);
        const auto x0 = sized<typename Model::State>(x0_in, "x0");
        // z0 = None: the observers at rest at the measured initial positions
        const auto z0 = z0_in ? sized<typename C::ObserverState>(*z0_in, "z0")
                              : controller.initial_observer_state(measured(plant, x0));
        const auto opt = make_options(t_final, dt, sample_every, record_every, max_abs_state, std::move(noise_std),
                                      noise_seed, dropouts, delay_steps, faults);
        const std::vector<PlantChange<Model>> changes = make_changes(plant_changes);
        SimulationLog log;
        {
          py::gil_scoped_release release;
          log = simulate(plant, controller, disturbance, reference, x0, z0, opt, changes);
        }
        return log_dict(plant, std::move(log));
      },
      py::arg("plant"), py::arg("controller"), py::arg("disturbance"), py::arg("x0"), py::arg("z0"),
      py::arg("t_final"), py::arg("dt"), py::arg("sample_every") = 0, py::arg("record_every") = 1,
      py::arg("max_abs_state") = 1e6, py::arg("reference") = std::vector<SignalSpec>{},
      py::arg("noise_std") = std::vector<double>{}, py::arg("noise_seed") = 0,
      py::arg("dropouts") = std::vector<std::tuple<double, double, int>>{}, py::arg("delay_steps") = 0,
      py::arg("faults") = std::vector<FaultSpec>{}, py::arg("plant_changes") = std::vector<std::pair<double, Model>>{});
}

template <class Model>
void bind_open_loop(py::module_& m) {
  using Vec = Eigen::Ref<const Eigen::VectorXd>;
  m.def(
      "simulate_open_loop",
      [](const Model& plant, const std::vector<SignalSpec>& input_spec, const std::vector<SignalSpec>& disturbance_spec,
         const Vec& x0_in, double t_final, double dt, long record_every, double max_abs_state) {
        const std::vector<Signal> input = make_signals(input_spec), disturbance = make_signals(disturbance_spec);
        const auto x0 = sized<typename Model::State>(x0_in, "x0");
        const auto opt = make_options(t_final, dt, 0, record_every, max_abs_state);
        SimulationLog log;
        {
          py::gil_scoped_release release;
          log = simulate_open_loop(plant, input, disturbance, x0, opt);
        }
        return log_dict(plant, std::move(log));
      },
      py::arg("plant"), py::arg("input"), py::arg("disturbance"), py::arg("x0"), py::arg("t_final"), py::arg("dt"),
      py::arg("record_every") = 1, py::arg("max_abs_state") = 1e6);
}

/// What Python needs of one model type to simulate it: the model's methods on `cls` (whose
/// constructor and pickling the caller defines), its two controllers (`<prefix>PIController`,
/// `<prefix>LuenbergerController`), the closed loops (`simulate`) and the open loop
/// (`simulate_open_loop`), overloaded on the model type. `local`: the controller types are
/// registered for this extension alone (the built-in models), or globally, so that a generated
/// model's batch extension, built later, takes the controllers this one made (the generated
/// models, whose C++ types are unique per build). In two halves (register_model_loops_pi, then
/// register_model_loops_luenberger), so that a generated model can compile them as two
/// translation units at once, one per core (pi_robust.codegen).
template <class Model>
void register_model_loops_pi(py::module_& m, py::class_<Model>& cls, const std::string& prefix, bool local = true) {
  bind_model_methods(cls);
  // whether simulate_batch steps several runs of this model at once in SIMD lanes (model.hpp)
  cls.attr("lane_capable") = detail::has_lanes<Model>::value;
  bind_controller<Model, PiObservers>(m, (prefix + "PIController").c_str(), local);
  bind_closed_loop<Model, PiObservers>(m);
}

/// The second half of register_model_loops: the Luenberger controller, its closed loop and the
/// open loop (after register_model_loops_pi, which registers the model type).
template <class Model>
void register_model_loops_luenberger(py::module_& m, const std::string& prefix, bool local = true) {
  bind_controller<Model, LuenbergerObservers>(m, (prefix + "LuenbergerController").c_str(), local);
  bind_closed_loop<Model, LuenbergerObservers>(m);
  bind_open_loop<Model>(m);
}

template <class Model>
void register_model_loops(py::module_& m, py::class_<Model>& cls, const std::string& prefix, bool local = true) {
  register_model_loops_pi(m, cls, prefix, local);
  register_model_loops_luenberger<Model>(m, prefix, local);
}

}  // namespace pi_robust::bindings
