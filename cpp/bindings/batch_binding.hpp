#pragma once
// Binding templates for the batch (`simulate_batch`, with its lane loops) over one model type:
// the built-in ThreeMassChain binds them with its loops (register_model), a generated model in
// its batch extension (pi_robust.codegen), built apart from its loops extension.

#include "controller_binding.hpp"

#include <pi_robust/batch.hpp>

namespace pi_robust::bindings {

/// `simulate_batch` for one model and observer type: written like bind_closed_loop (plain-data
/// signals, no shared type registry needed) so that a generated model's extension can bind it too.
template <class Model, class Observers>
void bind_closed_loop_batch(py::module_& m) {
  using C = IoLinearizingController<Model, Observers>;
  using Run = BatchRun<Model, Observers>;
  m.def(
      "simulate_batch",
      [](std::vector<Model> plants, std::vector<C> controllers,
         const std::vector<std::vector<SignalSpec>>& disturbances,
         const std::vector<std::vector<SignalSpec>>& references, const std::vector<Eigen::VectorXd>& x0,
         const std::vector<Eigen::VectorXd>& z0, const std::vector<long>& sample_every, double t_final, double dt,
         double settling_time, long record_every, double max_abs_state, unsigned threads,
         const std::vector<long>& delay_steps, const std::vector<std::vector<FaultSpec>>& faults,
         const std::vector<std::vector<std::pair<double, Model>>>& plant_changes,
         const std::vector<std::vector<double>>& noise_std, const std::vector<std::uint64_t>& noise_seed,
         const std::vector<std::vector<std::tuple<double, double, int>>>& dropouts, int lanes) {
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
        if (record_every < 0) throw py::value_error("record_every must be >= 0 (0 = no trajectories)");

        std::vector<Run> runs;
        runs.reserve(n);
        for (std::size_t i = 0; i < n; ++i) {
          const std::string at = "[" + std::to_string(i) + "]";
          runs.push_back(Run{std::move(plants[i]), std::move(controllers[i]), make_signals(disturbances[i]),
                             make_signals(references[i]), sized<typename Model::State>(x0[i], ("x0" + at).c_str()),
                             sized<typename C::ObserverState>(z0[i], ("z0" + at).c_str()),
                             make_options(t_final, dt, sample_every[i], record_every > 0 ? record_every : 1,
                                          max_abs_state, noise_std.empty() ? std::vector<double>{} : noise_std[i],
                                          noise_seed.empty() ? 0 : noise_seed[i],
                                          dropouts.empty() ? std::vector<std::tuple<double, double, int>>{}
                                                           : dropouts[i],
                                          delay_steps.empty() ? 0L : delay_steps[i],
                                          faults.empty() ? std::vector<FaultSpec>{} : faults[i]),
                             plant_changes.empty() ? std::vector<PlantChange<Model>>{}
                                                   : make_changes(plant_changes[i])});
        }
        BatchOptions batch;
        batch.settling_time = settling_time;
        batch.threads = threads;
        batch.keep_logs = record_every > 0;
        batch.lanes = lanes;

        std::vector<RunSummary<Model>> out;
        {
          py::gil_scoped_release release;
          out = simulate_batch(runs, batch);
        }
        const auto rows = static_cast<Eigen::Index>(n);
        py::array_t<bool> diverged(static_cast<py::ssize_t>(n));
        Eigen::VectorXd failure_time(rows);
        Eigen::Matrix<long long, Eigen::Dynamic, 1> steps(rows);
        Eigen::MatrixXd max_e(rows, Model::NY), rms_e(rows, Model::NY), final_e(rows, Model::NY),
            max_u(rows, Model::NU);
        constexpr int NRES = RunSummary<Model>::NRES;
        Eigen::VectorXd alarm_time(rows);
        Eigen::Matrix<long long, Eigen::Dynamic, 1> alarm_channel(rows), alarm_samples(rows), lane_width(rows);
        Eigen::MatrixXd peak(rows, NRES), rsum(rows, NRES), rsum2(rows, NRES), rcount(rows, NRES);
        py::list messages, errors, logs;
        auto flag = diverged.mutable_unchecked<1>();
        for (std::size_t i = 0; i < n; ++i) {
          const auto r = static_cast<Eigen::Index>(i);
          RunSummary<Model>& s = out[i];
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
          if (batch.keep_logs)
            logs.append(log_dict(runs[i].plant, std::move(s.log)));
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
      },
      py::arg("plants"), py::arg("controllers"), py::arg("disturbances"), py::arg("references"), py::arg("x0"),
      py::arg("z0"),
      py::arg("sample_every"), py::arg("t_final"), py::arg("dt"), py::arg("settling_time"),
      py::arg("record_every") = 0, py::arg("max_abs_state") = 1e6, py::arg("threads") = 0,
      py::arg("delay_steps") = std::vector<long>{}, py::arg("faults") = std::vector<std::vector<FaultSpec>>{},
      py::arg("plant_changes") = std::vector<std::vector<std::pair<double, Model>>>{},
      py::arg("noise_std") = std::vector<std::vector<double>>{}, py::arg("noise_seed") = std::vector<std::uint64_t>{},
      py::arg("dropouts") = std::vector<std::vector<std::tuple<double, double, int>>>{}, py::arg("lanes") = 0,
      "Runs many closed loops of one model and observer type on `threads` C++ threads (0 = all cores) with the "
      "GIL released, runs of a lane-capable model `lanes` at a time in SIMD lanes (0 = the default width, 1 = one "
      "at a time; the results are the same). Returns per-run metrics (rows = runs), per-run error messages (non-empty where the run raised) "
      "and, with record_every > 0, each run's log.");
}

/// The batch of one model type (`simulate_batch`, overloaded on the observer type): with its
/// lane loops, the largest part of a model's build, so a generated model builds it only when a
/// batch first needs it (pi_robust.codegen).
template <class Model>
void register_model_batch(py::module_& m) {
  bind_closed_loop_batch<Model, PiObservers>(m);
  bind_closed_loop_batch<Model, LuenbergerObservers>(m);
}

/// Everything Python needs of one model type, in one call: register_model_loops and
/// register_model_batch. The built-in ThreeMassChain is registered by it; a new observer kind is
/// one more pair of lines in the two functions above.
template <class Model>
void register_model(py::module_& m, py::class_<Model>& cls, const std::string& prefix) {
  register_model_loops(m, cls, prefix);
  register_model_batch<Model>(m);
}

}  // namespace pi_robust::bindings
