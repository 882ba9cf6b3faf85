"""Argument checks of pi_robust.fdi, pi_robust.monitoring and pi_robust.analysis: each bad input
is refused at the call with a message naming the argument; the valid neighbours are taken."""

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import analysis, fdi, monitoring
from pi_robust.batch import BatchResult, Scenario
from pi_robust.faults import ActuatorBias

TS = 1e-4
D = [pr.Constant(5.0), 0.0, 0.0]


@pytest.fixture(scope="module")
def ctrl():
    return pr.paper_controller()


@pytest.fixture(scope="module")
def det(ctrl):
    """A detector calibrated on two short sampled runs (false_alarm_rate 0.5 needs one run)."""
    runs = [pr.simulate(pr.ThreeMassChain(m=m), ctrl, t_final=0.05, dt=TS, sample_time=TS, disturbance=D)
            for m in (0.49, 0.51)]
    return fdi.Detector(ctrl, "cusum", settling_time=0.01, disturbance_frequencies=[5.0]).calibrate(
        runs, false_alarm_rate=0.5)


@pytest.fixture(scope="module")
def faulty(ctrl):
    """A 0.05 s sampled run with a large bias on u1 from 0.02 s (it alarms)."""
    return pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.05, dt=TS, sample_time=TS, disturbance=D,
                       faults=[ActuatorBias("u1", 50.0, 0.02)])


# ---- fdi.Detector: the run --------------------------------------------------------------------

@pytest.mark.parametrize("bad", [None, "a", 5, []])
@pytest.mark.parametrize("method", ["evaluate", "statistics"])
def test_result_must_be_a_simulation_result(det, method, bad):
    with pytest.raises(TypeError, match=r"result must be a pi_robust.SimulationResult, got"):
        getattr(det, method)(bad)


@pytest.mark.parametrize("method", ["evaluate", "statistics", "isolate"])
def test_a_batch_result_is_refused_pointing_at_its_runs(det, faulty, method):
    batch = BatchResult(table={"index": np.arange(1), "diverged": np.zeros(1, dtype=bool)}, results=[faulty])
    kw = {"after": 0.03} if method == "isolate" else {}
    with pytest.raises(TypeError, match=r"result must be one pi_robust.SimulationResult, got a BatchResult: .*"
                                        r"batch.results\[i\]"):
        getattr(det, method)(batch, **kw)


# ---- fdi.Detector.evaluate: the isolation options ---------------------------------------------

@pytest.mark.parametrize("kw, err, match", [
    ({"isolate": "yes"}, TypeError, r"isolate must be True or False, got 'yes'"),
    ({"isolate": 1}, TypeError, r"isolate must be True or False, got 1"),
    ({"isolate": np.array([True])}, TypeError, r"isolate must be True or False"),
    ({"isolate": True, "min_r2": 1.5}, ValueError, r"min_r2 must be .* in \[0, 1\], got 1.5"),
    ({"isolate": True, "min_r2": -0.5}, ValueError, r"min_r2 must be .* in \[0, 1\], got -0.5"),
    ({"isolate": True, "min_r2": "0.5"}, TypeError, r"min_r2 must be a finite real number"),
    ({"isolate": True, "margin": 1.5}, ValueError, r"margin must be an R\^2 lead in \[0, 1\), got 1.5"),
    ({"isolate": True, "margin": 1.0}, ValueError, r"margin must be an R\^2 lead in \[0, 1\), got 1.0"),
    ({"isolate": True, "margin": -0.1}, ValueError, r"margin must be an R\^2 lead in \[0, 1\)"),
    ({"isolate": True, "collinearity": 0}, ValueError, r"collinearity must be a squared cosine in \(0, 1\], got 0.0"),
    ({"isolate": True, "collinearity": 1.5}, ValueError, r"collinearity must be a squared cosine in \(0, 1\]"),
    ({"isolate": True, "candidates": []}, ValueError, r"candidates must not be empty"),
    ({"isolate": True, "candidates": "ActuatorBias"}, TypeError, r"candidates must be a sequence of fault family"),
])
def test_evaluate_options_are_checked_at_the_call(det, faulty, kw, err, match):
    with pytest.raises(err, match=match):
        det.evaluate(faulty, **kw)


@pytest.mark.parametrize("kw", [{"isolate": np.bool_(True)}, {"isolate": True, "min_r2": 0.0, "margin": 0.0,
                                                                "collinearity": 1.0},
                                {"isolate": True, "min_r2": 1, "candidates": ("ActuatorBias",)}])
def test_evaluate_takes_the_valid_ends(det, faulty, kw):
    report = det.evaluate(faulty, **kw)
    assert report.detected and report.isolation is not None
    if "candidates" in kw:
        assert [c[0] for c in report.isolation.candidates] == ["ActuatorBias(u1)", "ActuatorBias(u2)"]


# ---- fdi.Detector.isolate ---------------------------------------------------------------------

@pytest.mark.parametrize("kw, err, match", [
    ({"parameters": "m"}, TypeError, r"parameters must be a sequence of parameter names .*got 'm'"),
    ({"parameters": 5}, TypeError, r"parameters must be a sequence of parameter names"),
    ({"parameters": []}, ValueError, r"parameters must not be empty"),
    ({"candidates": []}, ValueError, r"candidates must not be empty"),
    ({"candidates": "ParameterChange"}, TypeError, r"candidates must be a sequence of fault family names"),
    ({"margin": 1.0}, ValueError, r"margin must be an R\^2 lead in \[0, 1\)"),
])
def test_isolate_names_and_options(det, faulty, kw, err, match):
    with pytest.raises(err, match=match):
        det.isolate(faulty, after=0.03, **kw)


def test_isolate_after_the_end_of_the_run_says_where_it_ends(det, faulty):
    with pytest.raises(ValueError, match=r"result: the run ends at 0.05 s, before after = 0.15 s"):
        det.isolate(faulty, after=0.15)
    iso = det.isolate(faulty, after=0.03, parameters=["m"], candidates=["ParameterChange"])
    assert [c[0] for c in iso.candidates] == ["ParameterChange(m)"]


# ---- fdi.Detector: the sample time --------------------------------------------------------------

def test_notch_sections_refuses_a_sample_time_it_was_not_calibrated_on(det, ctrl):
    with pytest.raises(ValueError, match=r"sample_time: the detector was calibrated on sampled runs with period "
                                         r"0.0001 s; the online monitor needs a calibration on runs sampled every "
                                         r"0.001 s"):
        det.notch_sections(1e-3)
    # before calibration any sample time designs the stage
    assert set(fdi.Detector(ctrl, disturbance_frequencies=[5.0]).notch_sections(1e-3)) == set(det.channel_names)


def test_the_settings_a_detector_hands_out_run_where_the_detector_does(det, ctrl):
    """A loop sampled at the float32 of the calibration period takes the detector (above) and so
    the settings it hands out for that period: one tolerance, monitoring.SAMPLE_TIME_RTOL."""
    from pi_robust import monitoring

    ts32 = float(np.float32(TS))
    assert ts32 != TS and monitoring.resolve(det, ctrl, ts32).sample_time == TS
    settings = det.monitor_settings(ts32)
    assert monitoring.resolve(settings, ctrl, ts32) is settings
    assert monitoring.resolve(settings, ctrl, TS) is settings
    with pytest.raises(ValueError, match=r"^monitor: the settings are for sample_time 0\.0001 s, the loop samples "
                                         r"every 0\.0002 s"):
        monitoring.resolve(settings, ctrl, 2 * TS)


@pytest.mark.parametrize("method", ["monitor_settings", "settings", "design_lines", "notch_sections"])
def test_a_float32_of_the_calibration_sample_time_is_that_sample_time(det, method):
    a, b = getattr(det, method)(np.float32(TS)), getattr(det, method)(TS)
    if method == "monitor_settings":
        assert a.sample_time == b.sample_time == TS and a.start_sample == b.start_sample == 100
    elif method == "settings":
        assert a["start_sample"] == b["start_sample"] and np.array_equal(a["threshold"], b["threshold"])
    elif method == "design_lines":
        assert a == b
    else:
        assert a.keys() == b.keys() and all(len(a[k]) == len(b[k]) for k in a)
        assert all(np.array_equal(x, y) for k in a for s, t in zip(a[k], b[k]) for x, y in zip(s, t))
    with pytest.raises(ValueError, match=r"sample_time: the detector was calibrated on sampled runs"):
        getattr(det, method)(TS * (1 + 1e-5))


# ---- monitoring.resolve -----------------------------------------------------------------------

@pytest.mark.parametrize("bad", [None, "C"])
def test_resolve_names_the_controller(det, bad):
    with pytest.raises(TypeError, match=r"controller must be a pi_robust.IoLinearizingController"):
        monitoring.resolve(det, bad, TS)


def test_resolve_names_the_monitor_that_is_not_calibrated(ctrl, det):
    with pytest.raises(ValueError, match=r"^monitor: this detector is not calibrated: call detector.calibrate"):
        monitoring.resolve(fdi.Detector(ctrl, settling_time=0.01), ctrl, TS)
    with pytest.raises(ValueError, match=r"^Scenario: monitor: this detector is not calibrated"):
        monitoring.resolve(fdi.Detector(ctrl, settling_time=0.01), ctrl, TS, "Scenario: ")
    assert monitoring.resolve(det, ctrl, TS).sample_time == TS


# ---- analysis ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, match", [
    ({"bracket": (-1.0, 1.0)}, r"bracket: the model refuses m = -1.0 \(its low end\): m must be > 0"),
    ({"bracket": (0.0, 1.0)}, r"bracket: the model refuses m = 0.0"),
    ({"bracket": (0.6, 0.1)}, r"bracket must satisfy low < nominal \(0.5\) < high"),
    ({"rtol": 1.5}, r"rtol must be in \(0, 1\), got 1.5"),
    ({"rtol": 0.0}, r"rtol must be in \(0, 1\), got 0.0"),
    ({"scan": 1}, r"scan must be an integer >= 2, got 1"),
])
@pytest.mark.parametrize("which", ["stability_interval", "scenario_interval"])
def test_interval_searches_check_bracket_rtol_scan(ctrl, which, kw, match):
    with pytest.raises(ValueError, match=match):
        if which == "stability_interval":
            analysis.stability_interval(ctrl, "m", **kw)
        else:
            analysis.scenario_interval(Scenario(pr.ThreeMassChain(), ctrl), "m", t_final=0.05, dt=TS, threads=1, **kw)


@pytest.mark.parametrize("tolerance, err, match", [
    (True, TypeError, r"tolerance must be a real number > 0 \(inf allowed\) or 2 of them .*got True"),
    ("a", TypeError, r"tolerance must be a real number > 0 \(inf allowed\) or 2 of them .*got 'a'"),
    (float("nan"), ValueError, r"tolerance must be > 0 \(inf allowed\), got nan"),
    ([1.0], ValueError, r"tolerance must have 2 entries"),
])
def test_scenario_interval_tolerance(ctrl, tolerance, err, match):
    with pytest.raises(err, match=match):
        analysis.scenario_interval(Scenario(pr.ThreeMassChain(), ctrl), "m", t_final=0.05, dt=TS, threads=1,
                                   tolerance=tolerance)


BAD_TIMES = [(float("nan"), ValueError, "must be finite"), (float("inf"), ValueError, "must be finite"),
             (0, ValueError, "must be > 0"), (-0.5, ValueError, "must be > 0"),
             (True, TypeError, "must be a finite real number > 0"), ("0.5", TypeError, "must be a finite real number"),
             ([0.5], ValueError, r"must be a real number \(a scalar\)"),
             (np.array([0.5]), ValueError, r"must be a real number \(a scalar\)")]


@pytest.mark.parametrize("value, err, match", BAD_TIMES)
@pytest.mark.parametrize("name", ["scenario_t_final", "scenario_dt"])
def test_design_report_checks_the_scenario_times_at_the_call(ctrl, name, value, err, match):
    kw = {"scenario_t_final": 0.05, "scenario_dt": TS, name: value}
    with pytest.raises(err, match=f"^{name} {match}"):
        analysis.design_report(ctrl, scenario=Scenario(pr.ThreeMassChain(), ctrl), **kw)


@pytest.mark.parametrize("kw, err, match", [
    ({"scenario_t_final": 0.05, "scenario_dt": 0.03}, ValueError,
     r"scenario_t_final = 0.05 must be a positive integer multiple of scenario_dt = 0.03"),
    ({"scenario_t_final": 0.05, "scenario_dt": TS, "scenario_settling_time": 1.0}, ValueError,
     r"scenario_settling_time must lie in \[0, scenario_t_final = 0.05\], got 1.0"),
    ({"scenario_t_final": 0.05}, ValueError, r"scenario needs scenario_t_final and scenario_dt"),
])
def test_design_report_checks_the_scenario_grid(ctrl, kw, err, match):
    with pytest.raises(err, match=match):
        analysis.design_report(ctrl, scenario=Scenario(pr.ThreeMassChain(), ctrl), **kw)
    with pytest.raises(TypeError, match=r"scenario must be a pi_robust.batch.Scenario or None, got "
                                        r"IoLinearizingController"):
        analysis.design_report(ctrl, scenario=ctrl, scenario_t_final=0.05, scenario_dt=TS)


def test_a_scenario_without_intervals_is_stated_in_the_report(ctrl):
    diverging = Scenario(pr.ThreeMassChain(), ctrl, x0=[1e7, 0, 0, 0, 0, 0])
    report = analysis.design_report(ctrl, scenario=diverging, scenario_t_final=0.01, scenario_dt=TS)
    assert report.scenario_intervals == ()
    text = str(report)
    assert "no scenario interval could be found (see the notes below)" in text
    assert "note: scenario interval of 'm': scenario: the run diverges at the nominal 'm'" in text


@pytest.mark.parametrize("argv, match", [
    ("abc", r"argv must be a sequence of str .*got 'abc'"),
    (5, r"argv must be a sequence of str .*got 5"),
    ([5], r"argv must be a sequence of str, got 5 of type int at index 0"),
])
def test_main_analyze_argv(argv, match):
    with pytest.raises(TypeError, match=match):
        analysis.main_analyze(argv)
    with pytest.raises(SystemExit) as exit_:  # a tuple of str is a sequence of str
        analysis.main_analyze(("--help",))
    assert exit_.value.code == 0


def test_closed_loop_linearization_disturbance_takes_constants_only(ctrl):
    with pytest.raises(TypeError, match=r"disturbance\[0\] must be a constant .*got Sine"):
        analysis.closed_loop_linearization(None, ctrl, disturbance=[pr.Sine(1.0, 2.0), 0.0, 0.0])
    by_signal = analysis.closed_loop_linearization(None, ctrl, disturbance=[pr.Constant(1.0)] * 3)
    by_number = analysis.closed_loop_linearization(None, ctrl, disturbance=[1.0] * 3)
    np.testing.assert_array_equal(by_signal.operating_point, by_number.operating_point)


# ---- another design of the same model, a fault time or a run outside what the detector watches ----

@pytest.mark.parametrize("other, differ", [
    (lambda: pr.paper_controller(observer_bandwidth=300.0), "observer_gains"),
    (lambda: pr.IoLinearizingController(pr.ThreeMassChain(m=0.6), [(-10, -10), (-50,) * 4], observer_bandwidth=500.0,
                                        reference=(0.25, 0.3)), "nominal_model"),
    (lambda: pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], observer_bandwidth=500.0,
                                        observer_form="current", reference=(0.25, 0.3)), "observer_form"),
    (lambda: pr.IoLinearizingController(pr.ThreeMassChain(), [(-20, -20), (-50,) * 4], observer_bandwidth=500.0,
                                        reference=(0.25, 0.3)), "feedback_gains"),
])
def test_a_run_or_controller_of_another_design_of_the_model_is_refused(det, other, differ):
    ctrl = other()
    run = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.05, dt=TS, sample_time=TS, disturbance=D)
    with pytest.raises(ValueError, match=rf"^result is a run of another design of this model: its .*{differ}"):
        det.evaluate(run)
    with pytest.raises(ValueError, match=rf"monitor: the detector was calibrated for another design of this model: "
                                         rf"its .*{differ}"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.05, dt=TS, sample_time=TS, disturbance=D, monitor=det)


def test_another_reference_is_the_same_design(det, ctrl, tmp_path):
    # the reference is not part of what the statistics are calibrated for (a set-point change is a use)
    run = pr.simulate(pr.ThreeMassChain(), ctrl.with_reference([0.2, 0.3]), t_final=0.05, dt=TS, sample_time=TS,
                      disturbance=D)
    report = det.evaluate(run)  # accepted (another design raises, above)
    # accepted, not fitted: the statistics were calibrated on the nominal set-point's transient, and
    # this (two-run, 50 %) detector alarms on the other one soon after its watch opens at 0.01 s,
    # where the run at the nominal reference does not alarm
    assert report.detected and report.detection_time == pytest.approx(0.0178, abs=TS)
    nominal = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.05, dt=TS, sample_time=TS, disturbance=D)
    assert not det.evaluate(nominal).detected
    saved = pr.SimulationResult.load(run.save(tmp_path / "r.npz"))
    assert det.evaluate(saved) == report  # the design read back from a file compares equal


def test_a_fault_time_beyond_the_run_or_a_run_ending_before_the_watch_is_refused(det, faulty):
    with pytest.raises(ValueError, match=r"^fault_time must lie within the run \(it ends at 0\.05 s\), got 3\.0$"):
        det.evaluate(faulty, fault_time=3.0)
    assert det.evaluate(faulty, fault_time=0.02).delay is not None
    short = pr.simulate(pr.ThreeMassChain(), det.controller, t_final=0.005, dt=TS, sample_time=TS, disturbance=D)
    with pytest.raises(ValueError, match=r"^result: the run ends at 0\.005 s, before the detector watches \(from "
                                         r"0\.01 s"):
        det.evaluate(short)
