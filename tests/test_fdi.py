"""Fault injection (pi_robust.faults) and fault detection and isolation (pi_robust.fdi)."""

import dataclasses
import tempfile
from pathlib import Path
import math

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import faults as F
from pi_robust import fdi
from pi_robust.batch import Scenario, simulate_batch

D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
TS = 1e-4
T_FINAL = 1.5


@pytest.fixture(scope="module")
def ctrl():
    return pr.paper_controller()


def spread(rng, n):
    return [pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05)) for _ in range(n)]


@pytest.fixture(scope="module")
def fault_free(ctrl):
    """40 sampled fault-free runs with m, k spread +-5 %."""
    return [pr.simulate(p, ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D)
            for p in spread(np.random.default_rng(7), 40)]


# ---- faults in the loop ------------------------------------------------------------------------


def test_actuator_bias_equals_a_disturbance_on_its_channel(ctrl):
    plant = pr.ThreeMassChain()
    for ts in (None, TS):
        a = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, sample_time=ts, disturbance=[0, 0, 0],
                        faults=[F.ActuatorBias("u1", 3.0, time=0.0)])
        b = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, sample_time=ts, disturbance=[3.0, 0, 0])
        np.testing.assert_array_equal(a.x, b.x)
        assert a.info["faults"] == ["ActuatorBias(input=0, value=3.0, time=0.0)"]


def test_parameter_change_switches_the_true_plant_at_its_time(ctrl):
    nominal, cracked = pr.ThreeMassChain(), pr.ThreeMassChain(k=0.8 * 217.0)
    at0 = pr.simulate(nominal, ctrl, t_final=1.0, dt=1e-4, disturbance=D, faults=[F.ParameterChange("k", 0.8 * 217.0, 0.0)])
    direct = pr.simulate(cracked, ctrl, t_final=1.0, dt=1e-4, disturbance=D)
    np.testing.assert_array_equal(at0.x, direct.x)
    later = pr.simulate(nominal, ctrl, t_final=1.0, dt=1e-4, disturbance=D,
                        faults=[F.ParameterChange("k", 0.8 * 217.0, 0.5), F.ParameterChange("m", 0.4, 0.7)])
    clean = pr.simulate(nominal, ctrl, t_final=1.0, dt=1e-4, disturbance=D)
    np.testing.assert_array_equal(later.x[:, :5000], clean.x[:, :5000])
    assert np.max(np.abs(later.x[:, 5100] - clean.x[:, 5100])) > 1e-8


def test_sensor_drift_and_bias_act_on_the_reading_only(ctrl):
    res = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=1.0, dt=1e-4, sample_time=TS, disturbance=D,
                      faults=[F.SensorDrift("x3", 2e-3, time=0.4), F.SensorBias(0, -1e-3, time=0.6)])
    t = res.t
    expected3 = res.x[2] + np.where(t >= 0.4, 2e-3 * (t - 0.4), 0.0)
    expected1 = res.x[0] + np.where(t >= 0.6 - 1e-12, -1e-3, 0.0)
    np.testing.assert_allclose(res.y[2], expected3, rtol=0, atol=1e-15)
    np.testing.assert_allclose(res.y[0], expected1, rtol=0, atol=1e-15)


def test_bad_faults_are_refused_naming_them(ctrl):
    plant = pr.ThreeMassChain()
    run = lambda faults, **kw: pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, faults=faults, **kw)
    with pytest.raises(ValueError, match=r"faults\[0\].*no input named 'u3'.*'u1', 'u2'"):
        run([F.ActuatorGain("u3", 0.7, 0.5)])
    with pytest.raises(ValueError, match=r"faults\[1\].*measured signal index.*\[0, 2\]"):
        run([F.ActuatorGain(0, 0.7, 0.5), F.SensorBias(3, 1e-3, 0.5)])
    with pytest.raises(ValueError, match=r"faults\[0\].*outside the run \[0, t_final = 1.0\]"):
        run([F.SensorBias(0, 1e-3, 2.0)])
    with pytest.raises(ValueError, match=r"no parameter 'c'.*\['k', 'kp', 'm'\]"):
        run([F.ParameterChange("c", 1.0, 0.5)])
    with pytest.raises(ValueError, match=r"faults\[0\]: k = 0.0 is not a valid value: k must be > 0"):
        run([F.ParameterChange("k", 0.0, 0.5)])
    with pytest.raises(TypeError, match="a single ActuatorBias"):
        run(F.ActuatorBias(0, 1.0, 0.5))
    with pytest.raises(TypeError, match=r"faults\[0\] must be a pi_robust.faults fault"):
        run([(0, 1.0, 0.5)])
    with pytest.raises(ValueError, match="SensorBias: time must be >= 0, got -1.0"):
        F.SensorBias(0, 1e-3, -1.0)
    with pytest.raises(TypeError, match="ActuatorGain: factor"):
        F.ActuatorGain(0, "big", 0.5)


def test_scenario_faults_noise_and_dropouts_run_as_simulate_does(ctrl):
    plant = pr.ThreeMassChain(m=0.52)
    kw = dict(disturbance=D, sample_time=TS, measurement_noise=1e-6, noise_seed=3, dropouts=[(0.3, 0.31, 1)],
              faults=[F.ActuatorGain("u2", 0.7, 0.5), F.ParameterChange("kp", 50.0, 0.6)])
    ref = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, **kw)
    out = simulate_batch([Scenario(plant, ctrl, **kw)], t_final=1.0, dt=1e-4, settling_time=0.5, record_every=1,
                         progress=False)
    np.testing.assert_array_equal(out.results[0].x, ref.x)
    np.testing.assert_array_equal(out.results[0].y, ref.y)
    assert out.results[0].info["faults"] == ref.info["faults"]
    m = ref.metrics(0.5)
    np.testing.assert_allclose(out.table["max_abs_tracking_error_x3"][0], m["max_abs_tracking_error"][1], rtol=1e-12)
    with pytest.raises(ValueError, match=r"Scenario: measurement_noise and dropouts need the sampled mode"):
        Scenario(plant, ctrl, measurement_noise=1e-6)
    with pytest.raises(ValueError, match=r"scenarios\[0\].faults\[0\].*outside the run"):
        simulate_batch([Scenario(plant, ctrl, faults=[F.SensorBias(0, 1.0, 5.0)])], t_final=1.0, dt=1e-4,
                       settling_time=0.5, progress=False)
    # dataclasses.replace keeps every field
    again = dataclasses.replace(Scenario(plant, ctrl, **kw), label="x")
    assert again.faults == Scenario(plant, ctrl, **kw).faults and again.dropouts == ((0.3, 0.31, 1),)


# ---- detectors -----------------------------------------------------------------------------------


def reference_statistics(e, kind, drift, window):
    """Pure-Python detectors on a normalized sequence (the formulas of fault_monitor.hpp)."""
    out, up, down = [], 0.0, 0.0
    for k, v in enumerate(e):
        if kind == "threshold":
            out.append(abs(v))
        elif kind == "cusum":
            up, down = max(0.0, up + v - drift), max(0.0, down - v - drift)
            out.append(max(up, down))
        else:
            best = 0.0
            for n in range(1, min(window, k + 1) + 1):
                best = max(best, sum(e[k - n + 1:k + 1]) ** 2 / (2 * n))
            out.append(best)
    return np.array(out)


@pytest.mark.parametrize("kind", ["threshold", "cusum", "glr"])
def test_statistics_equal_the_formulas(kind):
    rng = np.random.default_rng(1)
    r = rng.normal(2.0, 0.5, size=(2, 300))
    r[1, 150:] += 1.0
    mean, scale = np.array([2.0, 2.0]), np.array([0.5, 0.5])
    s = pr._core.monitor_statistics(r, mean, scale, fdi.DETECTORS[kind], 0.7, 20, 10)
    for c in range(2):
        e = ((r[c] - mean[c]) * (1.0 / scale[c]))[10:]
        np.testing.assert_allclose(s[c, 10:], reference_statistics(list(e), kind, 0.7, 20), rtol=1e-12, atol=1e-12)
    assert np.all(s[:, :10] == 0)


def test_the_default_settling_time_follows_the_design():
    """Q(m, a t) = e^(-a t) sum_{j<m} (a t)^j / j! = 1e-3 for the slowest chain: the paper's
    double pole at -10 (m = 2), checked by its closed form; a reference shaper's order r + 1
    pole and a slower design move it."""
    paper = pr.paper_controller()
    t = fdi.design_settling_time(paper)
    assert math.exp(-10 * t) * (1 + 10 * t) == pytest.approx(1e-3, rel=1e-9) and 0.92 < t < 0.93
    assert fdi.Detector(paper).settling_time == t
    assert fdi.design_settling_time(paper, 1e-2) < t
    slow = pr.IoLinearizingController(pr.ThreeMassChain(), [(-5, -5), (-50,) * 4], observer_bandwidth=500.0)
    assert fdi.design_settling_time(slow) == pytest.approx(2 * t, rel=1e-12)
    shaped = pr.IoLinearizingController(pr.ThreeMassChain(), pr.PAPER["feedback_poles"], observer_bandwidth=500.0,
                                        reference_shaper=4.0)
    x = 4.0 * fdi.design_settling_time(shaped)  # the shaper's pole -4, of order r + 1 = 5 on x3's chain
    assert math.exp(-x) * sum(x**j / math.factorial(j) for j in range(5)) == pytest.approx(1e-3, rel=1e-9)
    # observers slower than the feedback (5 rad/s, poles on a circle): the slowest pair of the
    # 5th-order PI-observer of x3's chain, real part -5 cos(72 deg), a pair counted twice
    slow_observers = pr.paper_controller(observer_bandwidth=5.0)
    x = 5.0 * math.cos(math.radians(72)) * fdi.design_settling_time(slow_observers)
    assert math.exp(-x) * (1 + x) == pytest.approx(1e-3, rel=1e-9)
    with pytest.raises(ValueError, match=r"fraction must be in \(0, 1\)"):
        fdi.design_settling_time(paper, 1.0)
    with pytest.raises(TypeError, match="controller must be"):
        fdi.design_settling_time(pr.ThreeMassChain())


def test_a_bias_inside_the_spread_of_the_plants_is_found_once_the_transient_is_over(ctrl):
    """Issue 25's case: 200 fault-free runs of plants within +-5 % in m and k, 1 % false alarms,
    a 2 N bias on u1 at 1.2 s in 20 runs of new plants. Watching from the design's settling time
    (0.923 s) the GLR finds it within 100 ms in every run (measured 20 of 20, median delay 1.1 ms;
    a 0.5 N bias too, 20 of 20); watching from 0.5 s, inside the reference transient that the
    calibration then takes for fault-free spread, in 2 of 20."""
    rng = np.random.default_rng(0)
    calib = [Scenario(p, ctrl, sample_time=TS, disturbance=D) for p in spread(rng, 200)]
    faulty, healthy = spread(rng, 20), spread(rng, 40)
    found = {}
    for settling in (None, 0.5):
        det = fdi.Detector(ctrl, "glr", settling_time=settling)
        det.calibrate(calib, false_alarm_rate=0.01, t_final=T_FINAL, dt=1e-4)
        out = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det,
                                       faults=[F.ActuatorBias("u1", 2.0, 1.2)]) for p in faulty],
                             t_final=T_FINAL, dt=1e-4, settling_time=1.0, progress=False)
        at = out.table["alarm_time"]
        found[settling] = int(np.sum(np.isfinite(at) & (at >= 1.2) & (at <= 1.3)))
        if settling is None:
            new = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det) for p in healthy],
                                 t_final=T_FINAL, dt=1e-4, settling_time=1.0, progress=False)
            assert np.isfinite(new.table["alarm_time"]).sum() <= 4  # 40 runs at 1 %: P(X > 4) < 1e-4
    assert found[None] >= 19 and found[0.5] <= 5, found


def test_calibration_is_the_conformal_quantile_and_needs_enough_runs(ctrl, fault_free):
    det = fdi.Detector(ctrl, "glr", window=16).calibrate(fault_free, false_alarm_rate=0.1)
    cal = det.calibration
    n = len(fault_free)
    k = math.ceil(0.9 * (n + 1))
    assert cal["order_statistic"] == k == 37
    assert cal["score_threshold"] == sorted(cal["scores"])[k - 1]
    # evaluated offline, the calibration runs alarm exactly where their score exceeds the
    # threshold: with no ties among the 40 scores, the n - k = 3 highest (in-sample 7.5 % <= 10 %)
    assert len(set(cal["scores"])) == n
    alarms = [det.evaluate(r).detected for r in fault_free]
    assert alarms == [s > cal["score_threshold"] for s in cal["scores"]] and sum(alarms) == n - k
    with pytest.raises(ValueError, match=r"40 runs cannot support false_alarm_rate=0.01: it needs at least 99"):
        fdi.Detector(ctrl).calibrate(fault_free, false_alarm_rate=0.01)
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match=r"false_alarm_rate must be in \(0, 1\)"):
            fdi.Detector(ctrl).calibrate(fault_free, false_alarm_rate=bad)


def test_false_alarm_rate_holds_on_new_fault_free_runs(ctrl, fault_free):
    det = fdi.Detector(ctrl, "threshold").calibrate(fault_free, false_alarm_rate=0.2)
    new = [pr.simulate(p, ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D)
           for p in spread(np.random.default_rng(99), 40)]
    alarms = sum(det.evaluate(r).detected for r in new)
    # at most alpha in expectation; 40 Bernoulli(0.2): P(X > 15) < 0.5 %
    assert alarms <= 15


def test_online_monitor_alarms_when_offline_evaluation_does(ctrl, fault_free):
    det = fdi.Detector(ctrl, "cusum", drift=3.0).calibrate(fault_free, false_alarm_rate=0.1)
    res = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D,
                      faults=[F.ActuatorGain("u2", 0.7, 1.0)], monitor=det)
    report = det.evaluate(res, fault_time=1.0)
    assert report.detected and 0 <= report.delay < 0.05
    assert res.info["monitor"]["alarm_time"] == pytest.approx(report.detection_time, abs=1e-12)
    assert det.channel_names[res.info["monitor"]["alarm_channel"]] == report.residual
    assert res.info["status_counts"]["fault_alarm"] == res.info["monitor"]["alarm_samples"] > 0
    # statistics offline, peak by peak: the same arithmetic as the C++ monitor
    t, s = det.statistics(res)
    assert np.all(s[:, t < 0.5 - 1e-12] == 0)
    over = (s > det.thresholds[:, None]).any(axis=0)  # the samples in alarm, offline
    assert over.sum() == res.info["monitor"]["alarm_samples"] and t[over][0] == report.detection_time
    # the monitor's own peaks per channel (the batch reports them) equal the offline maxima, bit for bit
    out = simulate_batch([Scenario(pr.ThreeMassChain(), ctrl, disturbance=D, sample_time=TS, monitor=det,
                                   faults=[F.ActuatorGain("u2", 0.7, 1.0)])],
                         t_final=T_FINAL, dt=1e-4, settling_time=0.5, progress=False)
    np.testing.assert_array_equal(out.info["monitor"]["peak_statistic"][0], s.max(axis=1))
    assert out.table["alarm_samples"][0] == over.sum()
    # the detector's plain settings value runs the same monitor (what the loops consume)
    settings = det.monitor_settings(TS)
    assert settings.channel_names == det.channel_names and settings.sample_time == TS
    again = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D,
                        faults=[F.ActuatorGain("u2", 0.7, 1.0)], monitor=settings)
    assert again.info["monitor"] == res.info["monitor"]
    with pytest.raises(ValueError, match="the settings are for sample_time 0.0001 s, the loop samples every 0.0002"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=2e-4, disturbance=D,
                    monitor=settings)
    with pytest.raises(ValueError, match="made for the 'pi' observer, this controller runs the 'luenberger' one"):
        pr.simulate(pr.ThreeMassChain(), pr.paper_controller("luenberger"), t_final=T_FINAL, dt=1e-4, sample_time=TS,
                    disturbance=D, monitor=settings)
    with pytest.raises(TypeError, match="monitor must be a calibrated pi_robust.fdi.Detector or None, got dict"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D,
                    monitor=settings.as_dict())


def test_a_reference_step_restarts_the_settling_window(ctrl, fault_free):
    """Issue 25, item 1: a new set-point is a transient of the loop, not a fault. At the first
    sample that sees a reference step the monitor's settling window starts over (watched again
    a settling time later, its detector fresh), online in simulate and in the batch's lane loops
    and offline alike; without the restart the step's transient alarms within 4 ms."""
    det = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)

    def stepped(at):
        return pr.IoLinearizingController(ctrl.plant, ctrl.feedback_poles, observer_bandwidth=ctrl.observer_bandwidth,
                                          reference=[pr.Constant(0.25), pr.Constant(0.3) + pr.Step(0.05, at)])

    plant = pr.ThreeMassChain(m=0.51, k=214.0)
    run = lambda c, **kw: pr.simulate(plant, c, t_final=2.6, dt=1e-4, sample_time=TS, disturbance=D, monitor=det, **kw)
    res = run(stepped(1.0))
    assert res.info["reference_changes"] == [pytest.approx(1.0, abs=1e-12)]
    t, s = det.statistics(res)
    window = (t >= 1.0 - 1e-12) & (t < 1.0 + det.settling_time - 1e-9)
    assert np.all(s[:, window] == 0) and np.all(s[:, t > 1.0 + det.settling_time + 0.01].max(axis=1) > 0)
    assert res.info["monitor"]["alarm_time"] is None and not det.evaluate(res).detected
    _, r, restarts = det._residuals(res)
    assert restarts == [int(np.flatnonzero(t >= 1.0 - 1e-12)[0])]
    without = det._statistics(r, TS) > det.thresholds[:, None]  # the same samples, never restarted
    first = t[without.any(axis=0)][0]
    assert 1.0 <= first < 1.004
    # a fault after the restarted window: found, online at the sample offline finds it
    faulty = run(stepped(1.0), faults=[F.ActuatorBias("u1", 2.0, 2.2)])
    report = det.evaluate(faulty, fault_time=2.2)
    assert report.detected and 0 <= report.delay < 0.1
    assert faulty.info["monitor"]["alarm_time"] == pytest.approx(report.detection_time, abs=1e-12)
    # the lane loops (fault-free runs) restart each lane at its own steps: the monitor's peaks of
    # the runs one by one, bit for bit
    cases = [stepped(1.0), stepped(1.3), ctrl, stepped(2.15)]
    batch = lambda lanes: simulate_batch(
        [Scenario(plant, c, disturbance=D, sample_time=TS, monitor=det) for c in cases], t_final=2.6, dt=1e-4,
        settling_time=0.5, progress=False, lanes=lanes)
    lanes, alone = batch(4), batch(1)
    assert list(lanes.info["lane_width"]) == [4] * 4 and list(alone.info["lane_width"]) == [1] * 4
    np.testing.assert_array_equal(lanes.info["monitor"]["peak_statistic"], alone.info["monitor"]["peak_statistic"])
    np.testing.assert_array_equal(lanes.info["monitor"]["residual_count"], alone.info["monitor"]["residual_count"])
    assert np.all(np.isnan(lanes.table["alarm_time"]))
    # the later a step, the fewer samples watched (each window a settling time long)
    count = alone.info["monitor"]["residual_count"][:, 0]
    n_settle = det.monitor_settings(TS).start_sample
    assert count[2] - count[0] == n_settle and count[2] - count[1] == n_settle
    # a step 50 ms before a fault hides it: its window is still running (the price of the restart)
    hidden = run(stepped(2.15), faults=[F.ActuatorBias("u1", 2.0, 2.2)])
    assert hidden.info["monitor"]["alarm_time"] is None and not det.evaluate(hidden).detected
    # a loop of one's own restarts the core's monitor where it changes the set-point
    settings = det.monitor_settings(TS)
    core = ctrl.to_core(TS)
    y0 = np.zeros(3)
    core.reset(y0)
    settings.install(core)
    for _ in range(25):
        core.step(y0)
    assert core.monitor["samples"] == 25 and core.monitor["watch_from"] == settings.start_sample
    core.restart_monitor()
    assert core.monitor["watch_from"] == 25 + settings.start_sample and core.monitor["samples"] == 25


def test_the_watched_samples_are_the_monitors_own_rule(ctrl, fault_free):
    """_core.monitor_watched (what calibrate and the step test treat as watched): from
    start_sample on, and after a restart before sample k from k + start_sample on; the samples
    the online monitor watches (its watch_from) over a run of steps with the same restarts."""
    w = pr._core.monitor_watched(12, 3, [5, 7])
    assert w.dtype == bool
    np.testing.assert_array_equal(w, [k >= 3 and not 5 <= k < 10 for k in range(12)])
    # a restart inside the first window moves it on; start 0 watches everything
    np.testing.assert_array_equal(pr._core.monitor_watched(6, 3, [1]), [False] * 4 + [True] * 2)
    np.testing.assert_array_equal(pr._core.monitor_watched(4, 0), [True] * 4)
    assert pr._core.monitor_watched(0, 2).shape == (0,)
    # the online monitor watches exactly these samples
    det = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)
    settings = det.monitor_settings(TS)
    core = ctrl.to_core(TS)
    y0 = np.array([0.0, 0.0, 0.0])
    core.reset(y0)
    settings.install(core)
    n, restarts, online = settings.start_sample + 40, [7, settings.start_sample + 30], []
    for k in range(n):
        if k in restarts:
            core.restart_monitor()
        core.step(y0)
        online.append(k >= core.monitor["watch_from"])
    watched = det._watched_samples(n, TS, restarts)
    assert watched.sum() == 23  # start + 7 .. start + 29
    np.testing.assert_array_equal(watched, online)
    for bad, match in [((-1, 0), "samples must be >= 0"), ((5, -1), "start_sample must be >= 0"),
                       ((5, 0, [3, 2]), "restarts must be increasing")]:
        with pytest.raises(ValueError, match=match):
            pr._core.monitor_watched(*bad)


def test_calibration_from_scenarios_equals_calibration_from_results(ctrl, fault_free):
    plants = spread(np.random.default_rng(7), 40)
    scen = [Scenario(p, ctrl, disturbance=D, sample_time=TS) for p in plants]
    a = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)
    b = fdi.Detector(ctrl, "glr").calibrate(scen, false_alarm_rate=0.1, t_final=T_FINAL, dt=1e-4)
    np.testing.assert_allclose(b.mean, a.mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.scale, a.scale, rtol=1e-6)
    np.testing.assert_allclose(b.thresholds, a.thresholds, rtol=1e-5)
    # the batch with the calibrated monitor: one alarm column per run, the faulty one detected
    runs = [Scenario(pr.ThreeMassChain(), ctrl, disturbance=D, sample_time=TS, monitor=b,
                     faults=[F.ActuatorGain("u2", 0.7, 1.0)]),
            Scenario(pr.ThreeMassChain(), ctrl, disturbance=D, sample_time=TS, monitor=b)]
    out = simulate_batch(runs, t_final=T_FINAL, dt=1e-4, settling_time=0.5, progress=False)
    assert 1.0 <= out.table["alarm_time"][0] < 1.05 and out.table["alarm_channel"][0] == "d_hat:d2"
    assert np.isnan(out.table["alarm_time"][1]) and out.table["alarm_channel"][1] is None
    with pytest.raises(ValueError, match="needs t_final and dt"):
        fdi.Detector(ctrl).calibrate(scen, false_alarm_rate=0.1)
    with pytest.raises(ValueError, match="without a sample_time"):
        fdi.Detector(ctrl).calibrate([Scenario(p, ctrl, disturbance=D) for p in plants], false_alarm_rate=0.1,
                                     t_final=1.0, dt=1e-4)


def derived_gain_theta(res, det, after, factor, window=0.5, points=400):
    """The ActuatorGain(u2) estimate of Detector.isolate derived from the truth: over its samples
    (at most `points` in [after, after + window]), the least-squares factor of u2 / scale in
    (d_eq - mean) / scale, with d_eq the true equivalent disturbance of channel d2 in the
    nominal model: m (x2''(true plant, x, u applied) - x2''(nominal, x, u commanded, d = 0))."""
    nominal = det.controller.plant
    t = np.asarray(res.t)
    sel = np.flatnonzero((t >= after - 1e-12) & (t <= after + window + 1e-12))
    sel = sel[np.unique(np.linspace(0, sel.size - 1, min(points, sel.size)).round().astype(int))]
    plant = pr.ThreeMassChain(**{k: res.info["plant"][k] for k in ("m", "k", "kp")})
    d_eq = np.array([nominal.m * (plant.dynamics(res.x[:, n], res.u[:, n] * [1.0, factor], res.d[:, n])[4]
                                  - nominal.dynamics(res.x[:, n], res.u[:, n], np.zeros(3))[4]) for n in sel])
    u2 = res.u[1, sel]
    return float(np.sum(u2 * (d_eq - det.mean[1])) / np.sum(u2 * u2))


def test_collinear_signatures_are_ambiguous_never_one_of_them_certain(ctrl, fault_free):
    """Issue 25, item 3: a 2 N bias on u1 in a plant of the spread. Its departure of d^ is fitted
    best by ParameterChange(m), by 12 % of R^2, but the signatures of the mass change, the bias
    and kp are collinear over the window (squared cosines 0.97): the result is ambiguous, none
    named. The old rule (R^2 margin alone: collinearity=1) named the mass change, the wrong
    fault, as certain."""
    det = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)
    res = pr.simulate(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS,
                      disturbance=D, faults=[F.ActuatorBias("u1", 2.0, 1.0)])
    report = det.evaluate(res, fault_time=1.0, isolate=True)
    iso = report.isolation
    assert report.detected and report.delay < 0.05
    assert iso.ambiguous and report.fault is None
    assert {"ParameterChange(m)", "ActuatorBias(u1)"} <= set(iso.tied)
    assert iso.overlaps[0] == pytest.approx(1.0) and all(0.0 <= o <= 1.0 + 1e-12 for o in iso.overlaps)
    assert iso.candidates[0][1] - iso.candidates[1][1] > 0.05  # the R^2 margin alone would name it
    old = det.evaluate(res, fault_time=1.0, isolate=True, collinearity=1.0)
    assert old.fault == "ParameterChange(m)" and not old.isolation.ambiguous
    # an overlap against its closed form: the bias and the loss of effectiveness of u1 act on d1
    # alone through the constant E^+ df/du1, as s and s u1, so their squared cosine over the
    # window's samples is (sum u1)^2 / (N sum u1^2)
    after = report.detection_time
    iso = det.isolate(res, after=after, candidates=["ActuatorBias", "ActuatorGain"])
    names = [c[0] for c in iso.candidates]
    assert names[0] == "ActuatorBias(u1)"
    t = np.asarray(res.t)
    sel = np.flatnonzero((t >= after - 1e-12) & (t <= after + 0.5 + 1e-12))
    sel = sel[np.unique(np.linspace(0, sel.size - 1, min(400, sel.size)).round().astype(int))]
    u1 = res.u[0, sel]
    assert iso.overlaps[names.index("ActuatorGain(u1)")] == pytest.approx(np.sum(u1) ** 2 / (u1.size * np.sum(u1**2)),
                                                                         rel=1e-9)
    for bad in (1.5, -0.1):
        with pytest.raises(ValueError, match="collinearity"):
            det.isolate(res, after=after, collinearity=bad)


@pytest.mark.parametrize("fault, expected", [
    (F.ActuatorGain("u2", 0.7, 1.0), "ActuatorGain(u2)"),
    (F.ParameterChange("k", 0.8 * 217.0, 1.0), "ParameterChange(k)"),
    (F.SensorBias("x3", 1e-3, 1.0), "SensorFault(x3)"),
    # the signature test named this one ParameterChange(m) before the step test came first
    (F.SensorBias("x1", 1e-3, 1.0), "SensorFault(x1)"),
    (F.SensorBias("x2", 1e-3, 1.0), "SensorFault(x2)"),
])
def test_detection_and_isolation_of_the_issue_faults(ctrl, fault_free, fault, expected):
    det = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)
    res = pr.simulate(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS,
                      disturbance=D, faults=[fault])
    report = det.evaluate(res, fault_time=1.0, isolate=True)
    assert report.detected and report.delay < 0.05
    if expected.startswith("ParameterChange"):
        # among all candidates the stiffness loss ties with a loss of effectiveness on u1 here (u1
        # holds mass 1 against the same spring force); the parameter test names the parameter
        assert report.fault == expected or expected in report.isolation.tied
        report = det.evaluate(res, fault_time=1.0, isolate=True, candidates=["ParameterChange"])
    assert report.fault == expected
    if expected.startswith("ActuatorGain"):
        name, r2, theta = report.isolation.candidates[0]
        assert report.channel == 1
        # theta is not factor - 1 = -0.3 (measured -0.383): d^2 departs from the fault-free mean by
        # the fault's -0.3 u2 and by d2(t) itself and the model error, which the fit onto u2 also
        # projects. The same fit of the true equivalent disturbance of channel d2 over the same
        # samples, m (x2''(true plant, applied u) - x2''(nominal, commanded u, d = 0)), gives
        # -0.382; what is left, 1.0e-3, is the observer's estimation error (held to 10x that).
        assert theta == pytest.approx(derived_gain_theta(res, det, report.detection_time, 0.7), abs=1e-2)
    if expected.startswith("SensorFault"):
        assert f"SensorFault({ctrl.plant.measurement_names[report.sensor]})" == expected
        assert report.sensor_step > 0.9  # the step test: the bias is one jump of the measurement
        assert f"SensorBias({expected[12:-1]})" not in report.isolation.refuted


def test_an_innovation_that_grows_over_many_samples_is_no_sensor_fault(ctrl, fault_free):
    """The step test of SensorFault (fdi.SENSOR_STEP_FRACTION): watching x1's innovation alone,
    a 2 N bias on u1 alarms there first, and no signature explains d^ alone; the innovation grows
    over many samples (the mass accelerates), its largest one-sample increment a small fraction
    of its largest departure around the alarm (0.04 measured), so no sensor fault is named --
    before the test, 4 of 20 such runs in bench/fdi_isolation.py were named SensorFault(x1). The
    same fraction for a 1 mm bias of the x3 sensor is about 1."""
    det = fdi.Detector(ctrl, "glr", channels=["innovation:x1"]).calibrate(fault_free, false_alarm_rate=0.1)
    res = pr.simulate(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS,
                      disturbance=D, faults=[F.ActuatorBias("u1", 2.0, 1.0)])
    report = det.evaluate(res, fault_time=1.0, isolate=True, candidates=["SensorBias"])
    assert report.detected and report.residual == "innovation:x1" and report.delay < 0.05
    assert 0.0 < report.sensor_step < fdi.SENSOR_STEP_FRACTION / 2
    assert report.fault is None
    # no innovation jumped: every sensor-bias candidate is refuted, none ranked
    assert report.isolation.refuted == ("SensorBias(x1)", "SensorBias(x2)", "SensorBias(x3)")
    assert report.isolation.candidates == ()
    # the fraction against its definition, from the recorded innovation
    t, r = det.residuals(res)
    k = int(np.flatnonzero(np.isclose(t, report.detection_time, rtol=0, atol=1e-9))[0])
    w = fdi.SENSOR_STEP_WINDOW
    x1 = r[det.channel_names.index("innovation:x1")]
    around = x1[k - w:k + w + 1]
    expected = np.abs(np.diff(around)).max() / np.abs(around - x1[k - 2 * w:k - w].mean()).max()
    assert report.sensor_step == pytest.approx(expected, rel=1e-12)


def test_detector_refuses_what_it_was_not_made_for(ctrl, fault_free):
    det = fdi.Detector(ctrl, "threshold")
    with pytest.raises(ValueError, match="not calibrated"):
        det.evaluate(fault_free[0])
    det.calibrate(fault_free, false_alarm_rate=0.1)
    lue = pr.paper_controller("luenberger")
    other = pr.simulate(pr.ThreeMassChain(), lue, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D)
    with pytest.raises(ValueError, match="'luenberger' observer"):
        det.evaluate(other)
    continuous = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, disturbance=D)
    with pytest.raises(ValueError, match="calibrated on runs sampled every 0.0001 s, this run is one of continuous-time"):
        det.evaluate(continuous)
    with pytest.raises(ValueError, match="monitor: .*sampled mode"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, disturbance=D, monitor=det)
    with pytest.raises(ValueError, match="calibrated on sampled runs with period 0.0001"):
        pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=2e-4, disturbance=D, monitor=det)
    with pytest.raises(ValueError, match=r"fault_free_runs\[1\] was run with the 'luenberger' observer"):
        fdi.Detector(ctrl).calibrate([fault_free[0], other] * 5, false_alarm_rate=0.2)
    with pytest.raises(ValueError, match="kind must be one of"):
        fdi.Detector(ctrl, "sprt")
    with pytest.raises(ValueError, match=r"window must be in \[1, 128\]"):
        fdi.Detector(ctrl, "glr", window=500)
    with pytest.raises(ValueError, match="no residual channel 'd4'"):
        fdi.Detector(ctrl, channels=["d4"])


def test_detector_on_another_model_refuses(compiled, ctrl, fault_free):
    model = compiled["three_mass_chain"]  # the same physics, generated: another model type
    other = pr.IoLinearizingController(model, [(-10, -10), (-50,) * 4], reference=(0.25, 0.3))
    res = pr.simulate(model, other, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D)
    det = fdi.Detector(ctrl, "threshold").calibrate(fault_free, false_alarm_rate=0.1)
    with pytest.raises(ValueError, match="run of another model"):
        det.evaluate(res)
    with pytest.raises(ValueError, match=r"fault_free_runs\[0\] is a run of another model"):
        fdi.Detector(ctrl).calibrate([res] * 10, false_alarm_rate=0.2)


def test_design_file_carries_the_calibrated_monitor(tmp_path, ctrl, fault_free):
    det = fdi.Detector(ctrl, "cusum", drift=3.0, channels=["d_hat:d1", "d_hat:d2", "d_hat:d3"])
    det.calibrate(fault_free, false_alarm_rate=0.1)
    path = ctrl.export_design(tmp_path / "design.txt", TS, monitor=det)
    data = pr.load_design(path)
    assert data["version"] == 3 and data["monitor"] == "cusum"
    np.testing.assert_array_equal(data["monitor_threshold"], det.thresholds)
    assert np.isinf(data["monitor_threshold"][3:]).all()
    core = ctrl._core_type.load_design(str(path), ctrl.plant._core)
    mon = core.monitor
    assert mon["enabled"] and mon["kind"] == "cusum"
    np.testing.assert_array_equal(mon["threshold"], det.thresholds)
    # the loaded controller raises the alarm the Python-configured one raises
    res = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D,
                      faults=[F.ActuatorGain("u2", 0.7, 1.0)], monitor=det)
    y = res.y
    core.reset(y[:, 0])
    alarm = None
    for k in range(res.t.size):  # replay the recorded measurements through the loaded controller
        core.step(y[:, k])
        if core.last_evaluation()["status"] & 64 and alarm is None:
            alarm = res.t[k]
    assert alarm == pytest.approx(res.info["monitor"]["alarm_time"], abs=1e-12)
    with pytest.raises(ValueError, match="calibrated on sampled runs with period 0.0001"):
        ctrl.export_design(tmp_path / "d2.txt", 2e-4, monitor=det)


# ---- disturbances one knows about, removed (issue 25, item 2) -------------------------------------


def test_notch_sections_zero_at_declared_frequencies_and_one_at_dc(ctrl):
    from scipy import signal

    det = fdi.Detector(ctrl, "glr", disturbance_frequencies=[5.0, 10.0])
    secs = det.notch_sections(TS)
    assert set(secs) == set(det.channel_names) and det.disturbance_frequencies["d_hat:d1"] == (5.0, 10.0)
    for (b, a), w in zip(secs["d_hat:d1"], (5.0, 10.0)):
        _, h = signal.freqz(b, a, worN=[0.0, w * TS, 3.0 * w * TS])
        assert abs(h[0]) == pytest.approx(1.0, abs=1e-12) and abs(h[1]) < 1e-8
        assert 0.5 < abs(h[2]) < 1.0  # and it passes what is away from the notch
    # the cascade is what scipy's lfilter computes from the same coefficients
    rng = np.random.default_rng(3)
    r = rng.normal(size=(6, 4000)) + 2.0
    out = pr._core.monitor_filter(r, np.full((6, 2), [5.0 * TS, 10.0 * TS]), 1.0, 100)
    ref = r[:, 100:].copy()
    for b, a in secs["d_hat:d1"]:
        zi = signal.lfilter_zi(b, a)
        ref = np.array([signal.lfilter(b, a, row, zi=zi * row[0])[0] for row in ref])
    np.testing.assert_allclose(out[:, 100:], ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(out[:, :100], r[:, :100])


def test_a_declared_sinusoid_is_removed_and_a_step_passes():
    t = np.arange(0.0, 6.0, TS)
    sine = 3.0 * np.sin(5.0 * t + 0.4) + 1.5 * np.sin(10.0 * t)
    step = np.where(t >= 2.0, 0.7, 0.0)
    notch = np.full((2, 2), [5.0 * TS, 10.0 * TS])
    out = pr._core.monitor_filter(np.vstack([sine, step]), notch, fdi.NOTCH_QUALITY, 0)
    late = t >= 4.0
    assert np.max(np.abs(out[0, late])) < 1e-3 * 3.0  # the sinusoids gone once the notches settle
    assert np.max(np.abs(out[1, t < 2.0])) == 0.0 and out[1, t >= 2.0][0] == pytest.approx(0.7, rel=1e-3)
    assert out[1, -1] == pytest.approx(0.7, rel=1e-3)  # unit DC gain: the step passes
    assert np.min(out[1, t >= 2.0]) > fdi.MIN_STEP_PASSAGE * 0.7


def test_declared_frequencies_alarm_online_where_offline_and_calibrate_alike(ctrl, fault_free):
    det = fdi.Detector(ctrl, "glr", disturbance_frequencies=[5.0, 10.0]).calibrate(fault_free, false_alarm_rate=0.1)
    # the calibrated moments are those of the filtered residuals (what the statistic sees)
    start = int(math.ceil(det.settling_time / TS - 1e-9))
    pooled = np.hstack([det.residuals(r, filtered=True)[1][:, start:] for r in fault_free])
    np.testing.assert_allclose(det.mean, pooled.mean(axis=1), rtol=1e-9, atol=1e-15)
    raw = np.hstack([det.residuals(r)[1][:, start:] for r in fault_free])
    assert det.scale[2] < 0.2 * raw.std(axis=1)[2]  # d^3 = 20 sin 10t + ...: mostly removed
    faulty = [F.ActuatorBias("u1", 1.0, 1.2)]
    res = pr.simulate(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, t_final=1.3, dt=1e-4, sample_time=TS,
                      disturbance=D, faults=faulty, monitor=det)
    report = det.evaluate(res, fault_time=1.2)
    assert report.detected and 0 <= report.delay < 0.05
    assert res.info["monitor"]["alarm_time"] == pytest.approx(report.detection_time, abs=1e-12)
    assert det.channel_names[res.info["monitor"]["alarm_channel"]] == report.residual
    t, s = det.statistics(res)
    over = (s > det.thresholds[:, None]).any(axis=0)
    assert over.sum() == res.info["monitor"]["alarm_samples"]
    # calibrated from scenarios (the monitor's own two passes): the same normalization
    plants = spread(np.random.default_rng(7), 40)
    b = fdi.Detector(ctrl, "glr", disturbance_frequencies=[5.0, 10.0]).calibrate(
        [Scenario(p, ctrl, disturbance=D, sample_time=TS) for p in plants], false_alarm_rate=0.1, t_final=T_FINAL,
        dt=1e-4)
    np.testing.assert_allclose(b.mean, det.mean, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(b.thresholds, det.thresholds, rtol=1e-5)
    # the signature test weighs d^ by the raw residuals' spread, not the filtered one: with or
    # without a declaration, and from results or scenarios, the same weights
    np.testing.assert_allclose(det._isolation_scale, raw.std(axis=1), rtol=1e-9)
    np.testing.assert_allclose(det._isolation_mean, raw.mean(axis=1), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(b._isolation_scale, det._isolation_scale, rtol=1e-6)
    np.testing.assert_allclose(b._isolation_mean, det._isolation_mean, rtol=1e-6, atol=1e-12)
    plain = fdi.Detector(ctrl, "glr").calibrate(fault_free, false_alarm_rate=0.1)
    np.testing.assert_allclose(plain._isolation_scale, plain.scale, rtol=1e-12)
    np.testing.assert_allclose(plain._isolation_scale, det._isolation_scale, rtol=1e-12)
    np.testing.assert_allclose(plain._isolation_mean, det._isolation_mean, rtol=1e-12, atol=1e-15)
    # so the signature test is the same with or without the declaration
    worse = pr.simulate(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, t_final=1.8, dt=1e-4, sample_time=TS,
                        disturbance=D, faults=[F.ActuatorBias("u1", 2.0, 1.2)])
    assert det.isolate(worse, after=1.2015) == plain.isolate(worse, after=1.2015)
    out = simulate_batch([Scenario(pr.ThreeMassChain(m=0.51, k=212.0), ctrl, disturbance=D, sample_time=TS,
                                   monitor=det, faults=faulty)], t_final=1.3, dt=1e-4, settling_time=1.0,
                         progress=False)
    np.testing.assert_array_equal(out.info["monitor"]["peak_statistic"][0], s.max(axis=1))


def test_design_file_carries_the_declared_frequencies(tmp_path, ctrl, fault_free):
    det = fdi.Detector(ctrl, "cusum", drift=3.0, disturbance_frequencies={"d_hat:d2": [5.0], "d_hat:d3": [10.0, 5.0]})
    det.calibrate(fault_free, false_alarm_rate=0.1)
    assert det.disturbance_frequencies == {"d_hat:d2": (5.0,), "d_hat:d3": (10.0, 5.0)}
    path = ctrl.export_design(tmp_path / "design.txt", TS, monitor=det)
    data = pr.load_design(path)
    assert data["version"] == 4 and data["monitor_notch_quality"][0] == fdi.NOTCH_QUALITY
    np.testing.assert_array_equal(data["monitor_notch_frequencies"].reshape(6, 2)[1:3], [[5.0, 0.0], [10.0, 5.0]])
    core = ctrl._core_type.load_design(str(path), ctrl.plant._core)
    np.testing.assert_array_equal(core.monitor["notch"][:, :2], det.monitor_settings(TS).notch_theta())
    res = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D,
                      faults=[F.ActuatorGain("u2", 0.7, 1.0)], monitor=det)
    y = res.y
    core.reset(y[:, 0])
    alarm = None
    for k in range(res.t.size):  # the loaded controller raises the alarm the Python-configured one raises
        core.step(y[:, k])
        if core.last_evaluation()["status"] & 64 and alarm is None:
            alarm = res.t[k]
    assert alarm is not None and alarm == pytest.approx(res.info["monitor"]["alarm_time"], abs=1e-12)
    # nothing declared: the file stays at version 3
    plain = fdi.Detector(ctrl, "cusum", drift=3.0).calibrate(fault_free, false_alarm_rate=0.1)
    assert pr.load_design(ctrl.export_design(tmp_path / "plain.txt", TS, monitor=plain))["version"] == 3


def test_bad_declarations_are_refused_naming_the_argument(ctrl, fault_free):
    for bad, err, match in [
            ([5.0, -1.0], ValueError, r"disturbance_frequencies entry must be > 0, got -1.0"),
            ([float("inf")], ValueError, r"disturbance_frequencies entry must be finite"),
            ([5.0, 5.0], ValueError, r"disturbance_frequencies: a frequency is declared twice"),
            (5.0, TypeError, r"disturbance_frequencies must be a sequence of frequencies"),
            ({"d9": [5.0]}, ValueError, r"disturbance_frequencies: no residual channel 'd9'; valid: \['d_hat:d1'"),
            (list(range(1, 10)), ValueError, r"at most 8 frequencies per residual channel, got 9")]:
        with pytest.raises(err, match=match):
            fdi.Detector(ctrl, disturbance_frequencies=bad)
    # too wide notches blind a channel to a step: it says which and what would pass
    with pytest.raises(ValueError, match=r"notch_quality=0.5 make channel d_hat:d1 blind to a step fault: a step "
                                         r"passes at 0.0\d+ of its size .*\(at least 0.1 is needed\)"):
        fdi.Detector(ctrl, disturbance_frequencies={"d_hat:d1": [5.0, 10.0]}, notch_quality=0.5)
    with pytest.raises(ValueError, match="notch_quality must be > 0"):
        fdi.Detector(ctrl, disturbance_frequencies=[5.0], notch_quality=0.0)
    # at or above the Nyquist rate of the residual sampling, where the sample period is known
    fast = fdi.Detector(ctrl, disturbance_frequencies=[5.0, 40000.0])
    with pytest.raises(ValueError, match=r"40000.0 rad/s is at or above the Nyquist rate pi / T = 31415.9 rad/s of "
                                         r"the residuals sampled every T = 0.0001 s \(calibrate\)"):
        fast.calibrate(fault_free, false_alarm_rate=0.1)
    with pytest.raises(ValueError, match=r"Nyquist rate .* \(calibrate\)"):
        fast.calibrate([Scenario(pr.ThreeMassChain(), ctrl, disturbance=D, sample_time=TS)] * 10,
                       false_alarm_rate=0.1, t_final=1.0, dt=1e-4)
    with pytest.raises(ValueError, match=r"Nyquist rate pi / T = 15708 rad/s .* \(notch_sections\)"):
        fast.notch_sections(2e-4)
    det = fdi.Detector(ctrl, disturbance_frequencies=[5.0, 10.0]).calibrate(fault_free, false_alarm_rate=0.1)
    with pytest.raises(ValueError, match=r"Nyquist .* \(residuals\)"):
        fdi.Detector(ctrl, disturbance_frequencies=[40000.0]).residuals(fault_free[0], filtered=True)
    # too few calibration runs for the rate: the same message with the notch stage
    with pytest.raises(ValueError, match=r"40 runs cannot support false_alarm_rate=0.01: it needs at least 99"):
        det.calibrate(fault_free, false_alarm_rate=0.01)


# ---- a baseline learned in the run (issue 25, item 1) --------------------------------------------


def test_a_baseline_learned_in_the_run_finds_the_mass_change_the_population_cannot(ctrl):
    """Issue 25's scenario, 1 % false alarms calibrated on 200 fault-free runs of the spread, the
    10 rad/s disturbance declared. Against the fault-free runs' mean and spread (with a notch at
    10 rad/s) the mass change 0.5 -> 0.6 kg at 1.2 s is not found within 200 ms; against a
    baseline learned in each run over [0.923, 1.199] s it is, in every run (measured 20 of 20,
    the first alarms 1.7-2.6 ms after the onset; with a 0.25 s window, 8 of 20). New fault-free
    runs stay within the rate (measured 0 to 2 of 200 for the three detector kinds). The online
    monitor's first alarm is the offline evaluation's."""
    rng = np.random.default_rng(3)

    def scenarios(n, **kw):
        return [Scenario(p, ctrl, sample_time=TS, disturbance=D, **kw) for p in spread(rng, n)]

    calibration = scenarios(200)
    run = fdi.Detector(ctrl, "threshold", baseline="run", disturbance_frequencies=[10.0], learning_time=0.276,
                       memory=None)
    population = fdi.Detector(ctrl, "threshold", disturbance_frequencies=[10.0])
    for det in (run, population):
        det.calibrate(calibration, false_alarm_rate=0.01, t_final=T_FINAL, dt=TS)
    assert run.monitor_settings(TS).baseline_samples == 2760 and run.baseline == "run"
    mass = [F.ParameterChange("m", 0.6, 1.2)]
    plants = spread(rng, 20)
    found = {}
    for name, det in (("run", run), ("population", population)):
        out = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det, faults=mass) for p in plants],
                             t_final=T_FINAL, dt=TS, settling_time=1.0, progress=False)
        at = out.table["alarm_time"]
        found[name] = int((np.isfinite(at) & (at >= 1.2 - 1e-12) & (at <= 1.4 + 1e-12)).sum())
    assert found["run"] >= 19 and found["population"] <= 2, found
    healthy = simulate_batch([Scenario(s.plant, ctrl, sample_time=TS, disturbance=D, monitor=run)
                              for s in scenarios(100)], t_final=T_FINAL, dt=TS, settling_time=1.0, progress=False)
    assert int(np.isfinite(healthy.table["alarm_time"]).sum()) <= 4  # 1 % of 100; P(> 4) = 0.003
    res = pr.simulate(plants[0], ctrl, t_final=T_FINAL, dt=TS, sample_time=TS, disturbance=D, monitor=run, faults=mass)
    report = run.evaluate(res, fault_time=1.2)
    assert report.detected and report.detection_time == pytest.approx(res.info["monitor"]["alarm_time"], abs=1e-12)
    assert report.residual == run.channel_names[res.info["monitor"]["alarm_channel"]] == "innovation:x2"
    # the statistic is 0 while the baseline learns (from the settling time, for 2760 samples)
    t, s = run.statistics(res)
    assert np.all(s[:, t < 0.923 + 0.276 - 1e-9] == 0.0) and s[:, t >= 1.2].max() > 0


def test_the_run_baseline_in_the_design_file_and_bad_arguments(tmp_path, ctrl, fault_free):
    det = fdi.Detector(ctrl, "glr", baseline="run", disturbance_frequencies=[10.0], learning_time=0.2, memory=None)
    det.calibrate(fault_free, false_alarm_rate=0.1)
    assert det.notch_sections(TS) == {}  # the frequency is the baseline's, not notched
    path = ctrl.export_design(tmp_path / "design.txt", TS, monitor=det)
    data = pr.load_design(path)
    assert data["version"] == 6 == pr.controller.DESIGN_FORMAT_VERSION
    assert data["monitor_baseline_samples"][0] == 2000
    core = ctrl._core_type.load_design(str(path), ctrl.plant._core)
    assert core.monitor["baseline_samples"] == 2000
    np.testing.assert_array_equal(core.monitor["notch"][:, 0], np.full(6, 10.0 * TS))
    level = fdi.Detector(ctrl, "glr", baseline="run", memory=None).calibrate(fault_free, false_alarm_rate=0.1)
    data = pr.load_design(ctrl.export_design(tmp_path / "level.txt", TS, monitor=level))
    assert "monitor_notch_frequencies" not in data and data["monitor_baseline_samples"][0] == 2500
    with pytest.raises(ValueError, match=r"baseline must be one of \['population', 'run'\], got 'own'"):
        fdi.Detector(ctrl, baseline="own")
    with pytest.raises(ValueError, match="learning_time"):
        fdi.Detector(ctrl, baseline="run", learning_time=0.0)
    with pytest.raises(ValueError, match="baseline_samples must be at least twice the baseline's terms"):
        pr._core.monitor_statistics(np.zeros((1, 10)), np.zeros(1), np.ones(1), 0, 0.5, 8, 0, np.array([[0.1]]), 1.0,
                                    5)


def fault_name(fault) -> str:
    """The name Detector.evaluate gives an injected fault when it isolates it."""
    return {"ActuatorBias": "ActuatorBias(u1)", "ParameterChange": "ParameterChange(m)"}[type(fault).__name__]


def test_the_adapting_baseline_meets_the_issue_targets_with_nothing_declared(ctrl):
    """Issue 25's table re-run against its targets, nothing declared, 1 % false alarms: plants of
    the spread, faults at 1.2 s in 20 new plants, runs to 1.8 s. ``baseline="run"`` with its
    defaults (an adapting level, memory 0.01 s, watched from 0.1 s after the settling time),
    threshold and GLR detectors: the 2 N bias on u1 within 100 ms and the mass change 0.5 -> 0.6
    kg within 200 ms in at least 19 of 20 runs each (bench/fdi_curves.py measured 20 of 20 for
    both, and for biases down to 0.05 N), where the population comparison finds the mass change
    in none; wrong isolation stated as certain in at most 1 of 20 (measured 0: the bias and the
    mass change are collinear there, reported ambiguous); at most 6 alarms in 200 new fault-free
    runs (measured 3; P(>= 7) is 0.5 % at the 1 % rate); the online first alarm is the offline
    evaluation's, run by run."""
    t_final = 1.8
    rng = np.random.default_rng(3)
    calibration = [Scenario(p, ctrl, sample_time=TS, disturbance=D) for p in spread(rng, 200)]
    faults = {"bias": (F.ActuatorBias("u1", 2.0, 1.2), 0.1), "mass": (F.ParameterChange("m", 0.6, 1.2), 0.2)}
    plants = {name: spread(rng, 20) for name in faults}
    healthy = spread(rng, 200)
    detectors = {}
    for kind in ("threshold", "glr"):
        det = detectors[kind] = fdi.Detector(ctrl, kind, baseline="run")
        det.calibrate(calibration, false_alarm_rate=0.01, t_final=t_final, dt=TS)
        if kind == "threshold":
            settings = det.monitor_settings(TS)
            assert det.memory == fdi.MEMORY == 0.01 and det.learning_time == 0.1
            assert settings.baseline_samples == 1000 and settings.baseline_memory == pytest.approx(100.0)
        for name, (fault, within) in faults.items():
            found = wrong = 0
            for p in plants[name]:
                res = pr.simulate(p, ctrl, t_final=t_final, dt=TS, sample_time=TS, disturbance=D, monitor=det,
                                  faults=[fault])
                report = det.evaluate(res, fault_time=1.2, isolate=True)
                online = res.info["monitor"]["alarm_time"]
                assert (online is None and not report.detected) or online == pytest.approx(report.detection_time,
                                                                                          abs=1e-12)
                found += report.detected and report.delay is not None and report.delay <= within + 1e-12
                wrong += report.fault is not None and report.fault != fault_name(fault)
            assert found >= 19 and wrong <= 1, (kind, name, found, wrong)
        out = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det) for p in healthy],
                             t_final=t_final, dt=TS, settling_time=1.0, progress=False)
        assert int(np.isfinite(out.table["alarm_time"]).sum()) <= 6, kind
    det, rng = detectors["threshold"], np.random.default_rng(4)
    # this detector alarms within a sample or two of a bias on u1, on x1's innovation: the step
    # test looks past the alarm, so the innovation's growth is no sensor step (before, 5 of 6
    # such 0.3 N runs were named SensorFault(x1)); a 1 mm bias of the x1 sensor is one
    for p in spread(rng, 3):
        for fault, step in ((F.ActuatorBias("u1", 0.3, 1.2), False), (F.SensorBias("x1", 1e-3, 1.2), True)):
            res = pr.simulate(p, ctrl, t_final=T_FINAL, dt=TS, sample_time=TS, disturbance=D, faults=[fault])
            report = det.evaluate(res, fault_time=1.2, isolate=True)
            assert report.detected and report.residual == "innovation:x1" and report.delay < 0.002
            assert (report.sensor_step > 0.9) if step else (report.sensor_step < 0.1), report.sensor_step
            assert (report.fault == "SensorFault(x1)") == step, report.fault
    # an alarm at the run's last sample: no signature to fit after it, the step test still decides
    res = pr.simulate(spread(rng, 1)[0], ctrl, t_final=T_FINAL, dt=TS, sample_time=TS, disturbance=D,
                      faults=[F.SensorBias("x1", 1e-3, T_FINAL)])
    report = det.evaluate(res, fault_time=T_FINAL, isolate=True)
    assert report.detection_time == pytest.approx(T_FINAL, abs=1e-12) and report.isolation.candidates == ()
    assert report.fault == "SensorFault(x1)" and report.sensor_step > 0.9
    data = pr.load_design(ctrl.export_design(Path(tempfile.mkdtemp()) / "d.txt", TS, monitor=det))
    assert data["version"] == 6 and data["monitor_baseline_memory"][0] == pytest.approx(100.0)
    with pytest.raises(ValueError, match="memory"):
        fdi.Detector(ctrl, baseline="run", memory=-1.0)
