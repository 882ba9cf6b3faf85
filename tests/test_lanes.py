"""Runs in SIMD lanes (issue 14): simulate_batch steps runs of a lane-capable model W at a time,
and every lane must compute bit for bit what the run alone computes (lanes=1), whatever the
width, the thread count, the mix of scenarios and the model (built-in or generated)."""

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import codegen, faults
from pi_robust.batch import Scenario, default_lane_width, max_lane_width, simulate_batch

from conftest import piecewise_spring
from test_batch import PAPER_D, assert_tables_equal, mixed_scenarios

RUN = dict(t_final=0.4, dt=1e-4, settling_time=0.2, progress=False)

#: lanes = 8 is capped to the CPU's widest group: below AVX-512 it repeats the lanes = 4 case
EIGHT = pytest.param(8, marks=pytest.mark.skipif(
    max_lane_width() < 8, reason="lanes=8 runs 4 wide without AVX-512: the same as the lanes=4 case"))


def expected_lane_widths(runs, lanes):
    """The width of the lane group each run must be stepped in (``info["lane_width"]``), from the
    documented plan: runs of one model type and observer kind (one C++ call) that share the
    step grid (sample time, observer form, input delay) fill groups of the width in input order;
    a group of one, a run with faults, and every run with lanes=1 run alone (1)."""
    width = 1 if lanes == 1 else min(lanes or default_lane_width(), max_lane_width())
    out = np.ones(len(runs), dtype=np.int64)
    if width == 1:
        return out
    keys = {}
    for i, s in enumerate(runs):
        if not s.faults:
            sampled = s.sample_time is not None
            key = (type(s.plant._core), s.controller.observer, s.sample_time,
                   s.controller.observer_form if sampled else None, s.input_delay)
            keys.setdefault(key, []).append(i)
    for members in keys.values():
        for j in range(0, len(members), width):
            group = members[j:j + width]
            if len(group) > 1:
                out[group] = width
    return out


def assert_lane_widths(out, runs, lanes):
    """The runs really ran in lanes (a silent fallback to the scalar loop would give the same
    table), and as many as the plan says."""
    np.testing.assert_array_equal(out.info["lane_width"], expected_lane_widths(runs, lanes))


def sampled_scenarios(n=11, seed=3):
    """Sampled runs with per-run noise, seeds, dropouts and fault monitors, one run diverging."""
    rng = np.random.default_rng(seed)
    base = pr.paper_controller("pi")
    healthy = [Scenario(pr.ThreeMassChain(m=0.5 * rng.uniform(0.9, 1.1)), base, disturbance=PAPER_D,
                        sample_time=1e-4) for _ in range(40)]
    detector = pr.fdi.Detector(base, "cusum", settling_time=0.05).calibrate(healthy, false_alarm_rate=0.2,
                                                                          t_final=0.4, dt=1e-4)
    out = []
    for i in range(n):
        out.append(Scenario(
            pr.ThreeMassChain(m=0.5 * rng.uniform(0.9, 1.1), k=217.0 * rng.uniform(0.95, 1.05)),
            pr.paper_controller("pi", observer_bandwidth=400.0) if i % 2 else base, disturbance=PAPER_D,
            sample_time=2e-4 if i % 4 == 3 else 1e-4,  # the monitored (even) runs at the calibrated 1e-4
            measurement_noise=[1e-6 * (i % 3), 1e-6, 2e-6], noise_seed=10 + i,
            dropouts=[(0.1, 0.11, 2)] if i % 3 == 0 else [],
            monitor=detector if i % 2 == 0 else None,
            x0=[5e6 if i == 4 else 0.0, 0, 0, 0, 0, 0],  # run 4 diverges at once, inside a lane group
        ))
    return out


def test_widths_are_what_the_cpu_has():
    """max_lane_width from the CPU's vector units, checked against numpy's own CPU detection."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as features
    if features.get("AVX512F"):
        assert max_lane_width() == 8
    elif features.get("AVX2"):
        assert max_lane_width() == 4
    elif features:
        assert max_lane_width() == 2
    assert default_lane_width() == max_lane_width()
    assert pr.ThreeMassChain()._core.lane_capable


@pytest.mark.parametrize("lanes", [2, 4, EIGHT, None])
def test_continuous_mixed_batch_in_lanes_equals_runs_alone(lanes):
    """Both observer kinds, other gains, tracked sines and shaped set-points, continuous and
    sampled runs mixed (grouped by type and shape), per-run disturbances."""
    runs = mixed_scenarios(n=23, seed=5)
    alone = simulate_batch(runs, threads=1, lanes=1, **RUN)
    assert (alone.info["lane_width"] == 1).all()
    got = simulate_batch(runs, threads=2, lanes=lanes, **RUN)
    assert_tables_equal(got, alone)
    assert_lane_widths(got, runs, lanes)
    assert (got.info["lane_width"] > 1).sum() >= len(runs) // 2  # most runs share lanes here


def test_sampled_batch_with_noise_dropouts_and_monitors_in_lanes_equals_runs_alone():
    runs = sampled_scenarios()
    alone = simulate_batch(runs, threads=1, lanes=1, **RUN)
    assert alone.table["diverged"][4] and not alone.table["diverged"][[0, 3, 5]].any()
    # the monitors really ran (so their agreement below is not vacuous): alarms only where one is set
    alarms = alone.table["alarm_samples"]
    assert (alarms[1::2] == 0).all() and (alarms[[0, 2, 6, 8, 10]] > 0).all(), alarms
    # lanes = 8 only where the CPU has AVX-512: elsewhere it is capped to 4 and repeats that case
    for lanes in [w for w in (2, 4, 8) if w <= max_lane_width()]:
        got = simulate_batch(runs, threads=2, lanes=lanes, **RUN)
        assert_tables_equal(got, alone)
        assert_lane_widths(got, runs, lanes)
        for k in alone.info["monitor"]:
            np.testing.assert_array_equal(got.info["monitor"][k], alone.info["monitor"][k], err_msg=k)


def test_runs_that_cannot_share_lanes_run_alone_and_agree():
    """Faults, kept trajectories: such scenarios run in the scalar loop among lane groups."""
    runs = [Scenario(pr.ThreeMassChain(m=m), pr.paper_controller("pi"), disturbance=PAPER_D, sample_time=1e-4,
                     faults=[faults.ActuatorGain("u2", 0.7, time=0.2)] if i == 2 else [])
            for i, m in enumerate(np.linspace(0.46, 0.54, 7))]
    alone = simulate_batch(runs, lanes=1, **RUN)
    got = simulate_batch(runs, lanes=4, **RUN)
    assert_tables_equal(got, alone)
    assert_lane_widths(got, runs, 4)
    assert got.info["lane_width"][2] == 1 and (got.info["lane_width"][[0, 1, 3, 4, 5, 6]] > 1).all()
    kept = simulate_batch(runs[:3], lanes=4, record_every=100, **RUN)
    assert all(r is not None for r in kept.results)
    assert (kept.info["lane_width"] == 1).all()  # kept trajectories: every run alone
    assert_tables_equal(kept, simulate_batch(runs[:3], lanes=1, record_every=100, **RUN))


@pytest.mark.parametrize("name", ["dc_motor", "magnetic_levitation_newton"])
def test_generated_models_run_in_lanes_bit_identically(compiled, name):
    """A generated model of the general class (closed-form or Newton reconstruction, integrated
    zero dynamics): the lanes reconstruct lane by lane through each lane's own model. (Two models:
    each batch part is a build of its own, about 40 s of the test command's 12-minute budget.)"""
    plant = compiled[name]
    assert plant._core.lane_capable
    assert "using Rebind" in plant.header_path.read_text()
    op = plant.operating_point
    ctrl = pr.IoLinearizingController(plant, [(-20.0,) * r for r in plant.system.relative_degree],
                                      observer_bandwidth=150.0, reference=tuple(plant.output(op)))
    rng = np.random.default_rng(7)
    runs = [Scenario(plant, ctrl, x0=op * (1 + 0.02 * rng.standard_normal(op.size)),
                     sample_time=None if i % 2 else 1e-4) for i in range(9)]
    alone = simulate_batch(runs, lanes=1, t_final=0.2, dt=1e-4, settling_time=0.1, progress=False)
    assert not alone.table["diverged"].any(), alone.table["message"]
    lanes = simulate_batch(runs, t_final=0.2, dt=1e-4, settling_time=0.1, progress=False)
    assert_tables_equal(lanes, alone)
    assert_lane_widths(lanes, runs, None)


def test_a_model_with_a_piecewise_term_is_not_lane_capable_and_still_batches(compiled):
    header = codegen.generate_header(piecewise_spring())
    assert "using Rebind" not in header and "not lane-capable" in header
    assert not codegen.lane_capable("a ? b : c") and codegen.lane_capable("math::sin(x(0)) * c_[1]")
    assert not codegen.lane_capable("std::lgamma(x(0))")
    plant = compiled["piecewise_spring"]
    assert not plant._core.lane_capable
    ctrl = pr.IoLinearizingController(plant, [(-20.0, -20.0)], observer_bandwidth=150.0, reference=(0.1,))
    # from both sides of the kink (x1 < 0: the stiffer branch), continuous and sampled
    runs = [Scenario(plant, ctrl, x0=[x, 0.0], sample_time=None if i % 2 else 1e-4)
            for i, x in enumerate(np.linspace(-0.2, 0.2, 6))]
    kw = dict(t_final=0.2, dt=1e-4, settling_time=0.1, progress=False)
    out = simulate_batch(runs, **kw)  # the default width: every run alone all the same
    assert (out.info["lane_width"] == 1).all() and out.info["lanes"] == default_lane_width()
    assert not out.table["diverged"].any(), out.table["message"]
    assert_tables_equal(simulate_batch(runs, lanes=1, **kw), out)
    for i, s in enumerate(runs):  # each run's metrics as simulate's run of it gives them
        metrics = pr.simulate(plant, ctrl, t_final=0.2, dt=1e-4, sample_time=s.sample_time, x0=s.x0).metrics(0.1)
        np.testing.assert_allclose(out.table[f"max_abs_tracking_error_{plant.output_names[0]}"][i],
                                   metrics["max_abs_tracking_error"][0], rtol=1e-12)


def test_bad_lanes_are_named():
    runs = [Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"))]
    with pytest.raises(ValueError, match=r"lanes must be None \(the default width\), 1, 2, 4 or 8, got 3"):
        simulate_batch(runs, lanes=3, **RUN)
    with pytest.raises(TypeError, match="lanes"):
        simulate_batch(runs, lanes="4", **RUN)
