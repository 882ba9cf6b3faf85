"""Property-based tests: random and hostile input to the public API. Every call either works and
returns finite numbers, or raises ValueError/TypeError; nothing else, no hang, no silent NaN.

Where a strategy has a valid half (drawn to be accepted), a valid call must work and its result
must agree with an independent computation: eq. 23 written out in numpy, scipy's analog
Butterworth filter, numpy's polynomial from roots, RK4 in numpy. Each such test counts its
examples by branch (Branches) and fails after the run if either half ran too rarely: before, the
"works" branch ran 0 of 400, 0 of 400, 0 of 300 and 2 of 800 times, so only "raises" was tested."""

import math
import os

import numpy as np
import pytest
import scipy.signal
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


class Branches:
    """The examples of one property test by outcome, counted while hypothesis runs them and
    checked after the run (in the same test, so the same process under pytest-xdist): each of
    the "works" and the "raises" halves must have run on at least `share` of the examples."""

    def __init__(self):
        self.works = 0
        self.raises = 0

    def check(self, share):
        total = self.works + self.raises
        assert total > 0
        assert self.works >= share * total, f"the 'works' branch ran {self.works} of {total} times"
        assert self.raises >= share * total, f"the 'raises' branch ran {self.raises} of {total} times"


def butterworth(n, w):
    """[L_1, ..., L_n] of s^n + L_1 s^(n-1) + ... + L_n with the roots on the circle of radius w
    at the Butterworth angles: the denominator of scipy's analog Butterworth filter."""
    _, a = scipy.signal.butter(n, w, analog=True)
    return a[1:]


def eq23(params, x, u, d):
    """The three-mass chain of eq. 23, written out independently of the package: x' and, per
    entry, the same sum over the magnitudes of every factor (the scale its rounding error is
    relative to, whatever the order of the operations)."""
    m, k, kp = params
    x1, x2, x3, v1, v2, v3 = x
    a1, a2, a3 = np.abs(x[:3])
    dx = np.array([
        v1, v2, v3,
        (k * (-2 * x1 + x2) + kp * (-(x1**3) + (x2 - x1) ** 3) + u[0] + d[0]) / m,
        (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u[1] + d[1]) / m,
        (k * (x2 - x3) + kp * (x2 - x3) ** 3 + d[2]) / m,
    ])
    scale = np.array([
        abs(v1), abs(v2), abs(v3),
        (k * (2 * a1 + a2) + kp * (a1**3 + (a2 + a1) ** 3) + abs(u[0]) + abs(d[0])) / m,
        (k * (a1 + 2 * a2 + a3) + kp * ((a3 + a2) ** 3 + (a2 + a1) ** 3) + abs(u[1]) + abs(d[1])) / m,
        (k * (a2 + a3) + kp * (a2 + a3) ** 3 + abs(d[2])) / m,
    ])
    return dx, scale


def tagged(valid, hostile):
    """(True, a valid draw) or (False, a hostile one), each half about as often."""
    return st.one_of(valid.map(lambda a: (True, a)), hostile.map(lambda a: (False, a)))


# The agreement measured over the fixed profile's valid examples, and the tolerances held, 10x
# above: the dynamics 4.2e-16 of the terms' scale (results below 1e-290 aside: in the subnormal
# range the absolute error is below 1e-310, TINY); the feedback gains 5.5e-16 relative to np.poly;
# a sampled interval of the loop against RK4 on eq. 23 with the input held, in numpy, 4.1e-16 of
# the states' scale. The observer gains relative to scipy's Butterworth denominators (themselves
# within 1e-14 of the closed form at any order) lose about half a digit per state (the Riccati
# solve at w = 1): measured 3e-16, 1.3e-12, 1.1e-11, 2.4e-9, 2.1e-5, 1e-2 at N = 2, 9, 12, 16, 24,
# 29 states, held to 1e-15 * 3^N (7x to 50x of that).
RTOL_DYNAMICS = 4e-15
TINY = 1e-300
RTOL_POLY = 5e-15
RTOL_LOOP = 4e-15


def rtol_gains(states):
    return 1e-15 * 3.0**states

valid_gain_args = st.tuples(st.integers(1, 8), st.floats(1e-2, 1e4))


def test_observer_gains():
    seen = Branches()

    @SETTINGS
    @given(args=tagged(valid_gain_args, st.tuples(hostile_number, hostile_number)))
    def check(args):
        valid, (order, bandwidth) = args
        for fn, states in ((pr.pi_observer_gains, 1), (pr.luenberger_gains, 0)):
            try:
                gains = fn(order, bandwidth=bandwidth)
            except OK:
                assert not valid, (fn.__name__, order, bandwidth)
                seen.raises += 1
                continue
            seen.works += 1
            assert finite(gains)
            # chain order + 1 states for the PI-observer (eq. 12), + 0 for Luenberger
            n = int(order) + states
            np.testing.assert_allclose(gains, butterworth(n, float(bandwidth)), rtol=rtol_gains(n))

    check()
    seen.check(0.25)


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


plant_parameters = st.tuples(st.floats(0.05, 5.0), st.floats(1.0, 1e3), st.floats(0.0, 200.0))
valid_dynamics_args = st.tuples(
    st.lists(st.floats(-3, 3), min_size=6, max_size=6),
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),
    st.one_of(st.none(), st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3)),
)


def test_dynamics_inputs():
    seen = Branches()

    @SETTINGS
    @given(params=plant_parameters,
           args=tagged(valid_dynamics_args, st.tuples(hostile_vector, hostile_vector, hostile_vector)))
    def check(params, args):
        valid, (x, u, d) = args
        plant = pr.ThreeMassChain(*params)
        try:
            dx = plant.dynamics(x, u, d)
        except OK:
            assert not valid, (x, u, d)
            seen.raises += 1
            return
        seen.works += 1
        assert finite(dx)
        d = np.zeros(3) if d is None else np.asarray(d, dtype=float)
        expected, scale = eq23(params, np.asarray(x, dtype=float), np.asarray(u, dtype=float), d)
        assert np.all(np.abs(dx - expected) <= RTOL_DYNAMICS * scale + TINY), (dx, expected)

    check()
    seen.check(0.25)


real_pole = st.floats(-100.0, -0.5)
conjugate_pair = st.tuples(real_pole, st.floats(0.1, 100.0)).map(lambda p: [complex(*p), complex(p[0], -p[1])])
valid_design = st.fixed_dictionaries({
    "p1": st.one_of(st.lists(real_pole, min_size=2, max_size=2), conjugate_pair),
    "p2": st.one_of(st.lists(real_pole, min_size=4, max_size=4),
                    st.tuples(conjugate_pair, st.lists(real_pole, min_size=2, max_size=2)).map(lambda p: p[0] + p[1]),
                    st.tuples(conjugate_pair, conjugate_pair).map(lambda p: p[0] + p[1])),
    "observer": st.sampled_from(["pi", "luenberger"]),
    "bandwidth": st.one_of(st.none(), st.floats(1.0, 3e3), st.lists(st.floats(1.0, 3e3), min_size=3, max_size=3)),
    "reference": st.one_of(st.none(), st.lists(st.floats(-1, 1), min_size=2, max_size=2)),
})
hostile_design = st.fixed_dictionaries({
    "p1": st.lists(st.one_of(st.floats(-100, 100), hostile_number), min_size=0, max_size=3),
    "p2": st.lists(st.one_of(st.floats(-100, 100), hostile_number), min_size=0, max_size=5),
    "observer": st.one_of(st.sampled_from(["pi", "luenberger"]), st.text(max_size=4), st.none()),
    "bandwidth": st.one_of(hostile_number, st.lists(st.floats(-1e4, 1e4), max_size=4)),
    "reference": hostile_vector,
})


def test_controller_construction():
    seen = Branches()

    @SETTINGS
    @given(args=tagged(valid_design, hostile_design))
    def check(args):
        valid, a = args
        try:
            ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), [a["p1"], a["p2"]], observer=a["observer"],
                                              observer_bandwidth=a["bandwidth"], reference=a["reference"])
        except OK:
            assert not valid, a
            seen.raises += 1
            return
        seen.works += 1
        assert all(finite(g) for g in ctrl.observer_gains) and all(finite(k) for k in ctrl.feedback_gains)
        # K_i: the coefficients of prod(s - p) from the constant term up (chain_feedback_gains)
        for k, poles in zip(ctrl.feedback_gains, (a["p1"], a["p2"])):
            np.testing.assert_allclose(k, np.real(np.poly(np.asarray(poles, dtype=complex)))[:0:-1], rtol=RTOL_POLY)
        # the observers of the chains x1 (r = 2), x3 (r = 4) and the extra one of x2' (eq. 30), at the
        # given bandwidths or 10 times the fastest feedback pole
        bw = a["bandwidth"]
        if bw is None:
            bw = 10.0 * max(abs(complex(p)) for p in (*a["p1"], *a["p2"]))
        bw = np.broadcast_to(np.asarray(bw, dtype=float), (3,))
        states = 1 if a["observer"] == "pi" else 0
        assert len(ctrl.observer_gains) == 3
        for g, r, w in zip(ctrl.observer_gains, (2, 4, 2), bw):
            np.testing.assert_allclose(g, butterworth(r + states, w), rtol=rtol_gains(r + states))
        ref = np.zeros(2) if a["reference"] is None else np.asarray(a["reference"], dtype=float)
        np.testing.assert_array_equal(ctrl.reference, ref)

    check()
    seen.check(0.25)


_CTRL = None


def _controller():
    global _CTRL
    if _CTRL is None:
        _CTRL = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], reference=(0.25, 0.3))
    return _CTRL


@st.composite
def valid_run(draw):
    """A short run that must work: t_final a multiple of dt, at least one record interval (and so
    one sample) long; sampled runs recorded once a sample."""
    dt = draw(st.sampled_from([1e-4, 5e-5, 2e-4]))
    per_sample = draw(st.sampled_from([None, 1, 2, 5]))
    record_every = per_sample or draw(st.integers(1, 50))
    return {
        "t_final": draw(st.integers(record_every, 200)) * dt,
        "dt": dt,
        "sample_time": None if per_sample is None else per_sample * dt,
        "record_every": record_every,
        "x0": draw(st.one_of(st.none(), st.lists(st.floats(-0.05, 0.05), min_size=6, max_size=6))),
        "disturbance": draw(st.one_of(st.none(), st.lists(st.floats(-50, 50), min_size=3, max_size=3))),
    }


hostile_run = st.fixed_dictionaries({
    "t_final": st.one_of(st.floats(-1, 0.02), hostile_number),
    "dt": st.one_of(st.sampled_from([1e-4, 5e-5, 2e-4]), st.floats(-1e-3, 1e-2), hostile_number),
    "sample_time": st.one_of(st.none(), st.sampled_from([1e-4, 2e-4, 1e-3]), hostile_number),
    "record_every": st.one_of(st.integers(-2, 50), hostile_number),
    "x0": st.one_of(st.none(), st.lists(st.floats(-0.5, 0.5), min_size=6, max_size=6), hostile_vector),
    "disturbance": st.one_of(st.none(), st.lists(st.floats(-50, 50), min_size=3, max_size=3), hostile_vector),
})


def rk4(f, x, h, steps):
    """Classical RK4 (the loop's integrator), in numpy."""
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def check_run(res, kw):
    """A run against what its arguments fix: the record grid, x0, the constant disturbance, the
    outputs and references, and, where every record is a sample instant (the input held between
    records), the plant over the intervals (first, middle, last): RK4 of eq. 23 in numpy with
    the recorded input (solve_ivp instead would differ by the truncation error, up to 1e-10)."""
    dt, every = float(kw["dt"]), int(kw["record_every"])
    steps = round(float(kw["t_final"]) / dt)
    np.testing.assert_allclose(res.t, np.arange(0, steps + 1, every) * dt, rtol=1e-12, atol=1e-15)
    x0 = np.zeros(6) if kw["x0"] is None else np.asarray(kw["x0"], dtype=float)
    np.testing.assert_array_equal(res.x[:, 0], x0)
    d = np.zeros(3) if kw["disturbance"] is None else np.asarray(kw["disturbance"], dtype=float)
    np.testing.assert_array_equal(res.d, np.repeat(d[:, None], res.t.size, axis=1))
    np.testing.assert_array_equal(res.output, res.x[[0, 2]])
    np.testing.assert_array_equal(res.reference, np.repeat([[0.25], [0.3]], res.t.size, axis=1))
    ts = kw["sample_time"]
    if ts is None or round(float(ts) / dt) != every or res.t.size < 2:
        return
    params = (0.5, 217.0, 63.5)
    for i in sorted({0, (res.t.size - 1) // 2, res.t.size - 2}):
        u = res.u[:, i]
        x = rk4(lambda x: eq23(params, x, u, d)[0], res.x[:, i], dt, every)
        scale = np.abs(res.x[:, i]).max() + np.abs(res.x[:, i + 1]).max()
        assert np.abs(x - res.x[:, i + 1]).max() <= RTOL_LOOP * scale, (i, x, res.x[:, i + 1])


def test_simulate_arguments():
    plant = pr.ThreeMassChain()
    seen = Branches()

    @settings(max_examples=300, deadline=None)
    @given(args=tagged(valid_run(), hostile_run))
    def check(args):
        valid, kw = args
        try:
            steps = float(kw["t_final"]) / float(kw["dt"])
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            steps = 0.0
        if math.isfinite(steps) and steps > 2e4:
            return  # keep each example short; huge step counts are valid but slow (see test_huge_log)
        try:
            res = pr.simulate(plant, _controller(), **kw)
        except OK:
            assert not valid, kw
            seen.raises += 1
            return
        except pr.SimulationDiverged as exc:
            assert not valid, kw
            assert "diverged at t =" in str(exc)
            seen.raises += 1
            return
        seen.works += 1
        for name in ("t", "x", "u", "x_hat", "d", "d_hat", "z", "output", "reference"):
            assert finite(getattr(res, name)), name
        check_run(res, kw)

    check()
    seen.check(0.25)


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
