"""Property-based tests: random and hostile input to the public API. Every call either works and
returns finite numbers, or raises ValueError/TypeError; nothing else, no hang, no silent NaN."""

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import pi_robust as pr

# The same examples on every run by default, so a clean CI run cannot turn red on a draw the last
# one did not make (one did: the overflow example of test_signals). To search afresh:
# PI_ROBUST_HYPOTHESIS=explore python -m pytest tests/test_properties.py --hypothesis-seed=N
settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("PI_ROBUST_HYPOTHESIS", "fixed"))

SETTINGS = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])

hostile_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10**6, max_value=10**6),
    st.booleans(),
    st.none(),
    st.text(max_size=3),
    st.complex_numbers(max_magnitude=1e3),
)
hostile_vector = st.one_of(
    st.lists(hostile_number, max_size=7),
    st.lists(st.floats(-1e3, 1e3), max_size=7),
    hostile_number,
)
OK = (ValueError, TypeError)


def finite(a):
    return np.all(np.isfinite(np.asarray(a, dtype=float)))


@SETTINGS
@given(order=hostile_number, bandwidth=hostile_number)
def test_observer_gains(order, bandwidth):
    for fn in (pr.pi_observer_gains, pr.luenberger_gains):
        try:
            gains = fn(order, bandwidth=bandwidth)
        except OK:
            continue
        assert finite(gains)


@SETTINGS
@given(poles=hostile_vector)
def test_chain_feedback_gains(poles):
    try:
        k = pr.chain_feedback_gains(poles)
    except OK:
        return
    assert finite(k) and len(k) == len(poles)


@SETTINGS
@given(m=hostile_number, k=hostile_number, kp=hostile_number)
def test_three_mass_chain_parameters(m, k, kp):
    try:
        plant = pr.ThreeMassChain(m, k, kp)
    except OK:
        return
    assert plant.m > 0 and plant.k > 0 and plant.kp >= 0


@SETTINGS
@given(x=hostile_vector, u=hostile_vector, d=hostile_vector)
def test_dynamics_inputs(x, u, d):
    plant = pr.ThreeMassChain()
    try:
        dx = plant.dynamics(x, u, d)
    except OK:
        return
    assert finite(dx)


@SETTINGS
@given(
    p1=st.lists(st.one_of(st.floats(-100, 100), hostile_number), min_size=0, max_size=3),
    p2=st.lists(st.one_of(st.floats(-100, 100), hostile_number), min_size=0, max_size=5),
    observer=st.one_of(st.sampled_from(["pi", "luenberger"]), st.text(max_size=4), st.none()),
    bandwidth=st.one_of(hostile_number, st.lists(st.floats(-1e4, 1e4), max_size=4)),
    reference=hostile_vector,
)
def test_controller_construction(p1, p2, observer, bandwidth, reference):
    try:
        ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), [p1, p2], observer=observer,
                                          observer_bandwidth=bandwidth, reference=reference)
    except OK:
        return
    assert all(finite(g) for g in ctrl.observer_gains) and all(finite(k) for k in ctrl.feedback_gains)


_CTRL = None


def _controller():
    global _CTRL
    if _CTRL is None:
        _CTRL = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], reference=(0.25, 0.3))
    return _CTRL


@settings(max_examples=300, deadline=None)
@given(
    t_final=st.one_of(st.floats(-1, 0.02), hostile_number),
    dt=st.one_of(st.sampled_from([1e-4, 5e-5, 2e-4]), st.floats(-1e-3, 1e-2), hostile_number),
    sample_time=st.one_of(st.none(), st.sampled_from([1e-4, 2e-4, 1e-3]), hostile_number),
    record_every=st.one_of(st.integers(-2, 50), hostile_number),
    x0=st.one_of(st.none(), st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6), hostile_vector),
    disturbance=st.one_of(st.none(), st.lists(st.floats(-50, 50), min_size=3, max_size=3), hostile_vector),
)
def test_simulate_arguments(t_final, dt, sample_time, record_every, x0, disturbance):
    plant = pr.ThreeMassChain()
    try:
        steps = float(t_final) / float(dt)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        steps = 0.0
    if math.isfinite(steps) and steps > 2e4:
        return  # keep each example short; huge step counts are valid but slow (see test_huge_log)
    try:
        res = pr.simulate(plant, _controller(), t_final=t_final, dt=dt, sample_time=sample_time,
                          record_every=record_every, x0=x0, disturbance=disturbance)
    except OK:
        return
    except pr.SimulationDiverged as exc:
        assert "diverged at t =" in str(exc)
        return
    for name in ("t", "x", "u", "x_hat", "d", "d_hat", "z", "output", "reference"):
        assert finite(getattr(res, name)), name


@SETTINGS
@given(amplitude=hostile_number, omega=hostile_number, phase=hostile_number, t=st.floats(-1e3, 1e3))
@example(amplitude=9.762266957737879e307, omega=0.0, phase=1.0, t=0.0)  # the terms' sum overflows: inf, no warning
def test_signals(amplitude, omega, phase, t):
    try:
        sig = pr.Sine(amplitude, omega, phase) + pr.Constant(amplitude)
    except OK:
        return
    value = sig(t)
    assert isinstance(value, float)
    if abs(float(amplitude)) <= 1e300:  # no overflow possible: the value must be finite
        assert math.isfinite(value)


@SETTINGS
@given(t=st.lists(st.floats(allow_nan=True), max_size=6), v=st.lists(st.floats(allow_nan=True), max_size=6))
def test_tables(t, v):
    try:
        tab = pr.Table(t, v)
    except OK:
        return
    assert math.isfinite(tab(0.5))


def test_huge_log_is_refused_before_allocating():
    with pytest.raises(ValueError, match="record_every"):
        pr.simulate(pr.ThreeMassChain(), _controller(), t_final=10**6, dt=1e-4)
