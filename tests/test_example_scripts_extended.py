"""The scripts under examples/ of the systems that need a dynamic extension (the quadrotor and the
unicycle) run and show what their docstrings claim, also through simulate_batch. (A file of its
own: pytest-xdist runs a file on one worker, and these are the longest of the example scripts.)"""

import runpy
from pathlib import Path

import numpy as np
import pytest

import pi_robust as pr

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.mark.parametrize("sample_time", [None, 1e-3])
def test_quadrotor_takes_one_extra_call_and_the_pi_design_is_ten_times_better(compiled, sample_time, tmp_path,
                                                                                capsys):
    """Issue 21: the quadrotor's Gamma is singular everywhere, dynamic_extension() fixes it, and on
    the figure-eight under wind with a 20 % heavier body the PI design's error after the transient
    is at least 10x smaller on every output, continuous and sampled at 1 kHz (measured 2026-12-22:
    21x to 43x)."""
    module = runpy.run_path(str(EXAMPLES / "quadrotor.py"), run_name="example")
    out = module["run"](out=tmp_path if sample_time is None else None, sample_time=sample_time)
    printed = capsys.readouterr().out
    assert "singular at every state" in printed and "relative degree (4, 4, 4, 2)" in printed
    pi = out["metrics"]["pi"]["max_abs_tracking_error"]
    classical = out["metrics"]["luenberger"]["max_abs_tracking_error"]
    assert all(c >= 10 * p for p, c in zip(pi, classical)), (pi, classical)
    assert max(pi[:3]) < 1e-3  # metres, after 10 s
    if sample_time is None:
        assert (tmp_path / "quadrotor.png").stat().st_size > 1000


@pytest.mark.parametrize("sample_time", [None, 1e-3])
def test_unicycle_on_a_circle_under_slip_the_pi_design_is_fifteen_times_better(compiled, sample_time, tmp_path,
                                                                                capsys):
    """Issue 21: the unicycle's Gamma is singular everywhere, dynamic_extension(operating_point=
    {"v": 0.5}) extends it in motion (at rest, the default, it is singular: the example prints
    why), and on the circle under a constant heading slip with a 15 % stronger heading rate the
    PI design's position error after 10 s is at least 15x smaller, continuous and sampled at
    1 kHz with the ZOH form (measured 2026-12-22: 6.76e-4 m vs 2.09e-2 m, 31x; sampled 3.69e-4 m
    vs 2.10e-2 m, 57x)."""
    module = runpy.run_path(str(EXAMPLES / "unicycle.py"), run_name="example")
    out = module["run"](out=tmp_path if sample_time is None else None, sample_time=sample_time)
    printed = capsys.readouterr().out
    assert "singular at every state" in printed and "relative degree (2, 2)" in printed
    assert "det Gamma = v, which vanishes there" in printed and "(in motion" in printed
    pi, classical = out["position_error"]["pi"], out["position_error"]["luenberger"]
    assert classical >= 15 * pi, (pi, classical)
    assert pi < 1.5e-3 and classical > 1e-2  # metres
    # on the per-output table too
    e_pi, e_cl = out["metrics"]["pi"]["max_abs_tracking_error"], out["metrics"]["luenberger"]["max_abs_tracking_error"]
    assert all(c >= 15 * p for p, c in zip(e_pi, e_cl)), (e_pi, e_cl)
    res = out["results"]["pi"]
    # more than two turns (the heading through +-pi/2 and beyond pi: the reconstruction's atan2),
    # never at the singularity v = 0
    assert res.x[2].max() > 4 * np.pi and out["lowest_speed"]["pi"] > 0.05
    if sample_time is None:
        assert (tmp_path / "unicycle.png").stat().st_size > 10000


@pytest.mark.parametrize("script, model, reference, sampled_form, factor", [
    ("unicycle.py", "unicycle", "circle", "zoh", 15.0),
    ("quadrotor.py", "quadrotor", "figure_eight", "current", 10.0),
])
def test_the_extended_systems_through_simulate_batch(compiled, script, model, reference, sampled_form, factor):
    """Issue 21, item 3: the unicycle's and the quadrotor's cases of their examples through
    simulate_batch: both designs, continuous and sampled at 1 kHz (the examples' observer forms),
    in one batch; each run's trajectory is simulate's to the bit, and on the batch's own metrics
    the PI design's error after the settling time is the smaller by the examples' factors on
    every output."""
    from pi_robust.batch import Scenario, simulate_batch

    module = runpy.run_path(str(EXAMPLES / script), run_name="example")
    case, ref = module["CASE"], module[reference]()
    plant = compiled[model]
    true = plant.with_parameters(**case["true"])
    scenarios = []
    for sample_time in (None, 1e-3):
        for observer in ("pi", "luenberger"):
            ctrl = pr.IoLinearizingController(plant, case["poles"], observer=observer,
                                              observer_bandwidth=case["bandwidth"], reference=ref,
                                              observer_form="zoh" if sample_time is None else sampled_form)
            scenarios.append(Scenario(true, ctrl, disturbance=case["disturbance"], sample_time=sample_time,
                                      label=f"{observer} {sample_time}"))
    run = dict(t_final=case["t_final"], dt=case["dt"])
    out = simulate_batch(scenarios, settling_time=case["settling_time"], record_every=50, progress=False, **run)
    for s, res in zip(scenarios, out.results):
        alone = pr.simulate(s.plant, s.controller, disturbance=case["disturbance"], sample_time=s.sample_time,
                            record_every=50, **run)
        np.testing.assert_array_equal(res.x, alone.x, err_msg=s.label)
    assert not out.table["diverged"].any()
    errors = np.array([[out.table[f"max_abs_tracking_error_{name}"][i] for name in plant.output_names]
                       for i in range(len(scenarios))])
    for pi, classical in ((errors[0], errors[1]), (errors[2], errors[3])):
        assert np.all(classical >= factor * pi), (pi, classical)
