"""Time-varying references with feed-forward, and the set-point shaper."""

import numpy as np
import pytest
import sympy as sp

import pi_robust as pr

POLES = [(-10, -10), (-50,) * 4]
PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]


def core_signal(sig):
    return sig._to_core()


@pytest.mark.parametrize("order", [1, 2, 3, 5, 8])
def test_shaped_step_derivatives_match_sympy(order):
    t = sp.Symbol("t")
    h, t0, w = 0.7, 0.2, 15.0
    tau = w * (t - t0)
    expr = h * (1 - sp.exp(-tau) * sum(tau**j / sp.factorial(j) for j in range(order)))
    sig = pr.Step(h, t0, omega=w, order=order)
    core = core_signal(sig)
    for tv in (0.21, 0.3, 0.5, 1.0):
        expected = [float(sp.diff(expr, t, k).subs(t, tv)) for k in range(6)]
        np.testing.assert_allclose(core.derivatives(tv, 5), expected, rtol=1e-9, atol=1e-9 * w**5)
        assert sig(tv) == pytest.approx(expected[0], rel=1e-12)
    np.testing.assert_array_equal(core.derivatives(0.1, 5), np.zeros(6))  # before the step


def test_sine_and_table_derivatives():
    sig = pr.Sine(2.0, 3.0, 0.4) + pr.Table([0.0, 1.0, 2.0], [0.0, 4.0, -1.0]) + pr.Constant(1.0)
    core = core_signal(sig)
    tv = 1.5
    expected = [2 * np.sin(3 * tv + 0.4) + 1.5 + 1.0, 6 * np.cos(3 * tv + 0.4) - 5.0, -18 * np.sin(3 * tv + 0.4),
                -54 * np.cos(3 * tv + 0.4)]
    np.testing.assert_allclose(core.derivatives(tv, 3), expected, rtol=1e-12)


def test_feed_forward_tracks_a_sine_exactly_with_exact_estimates():
    """d = 0, observers start exact: e1 obeys e'' + 20 e' + 100 e = 0 with e(0) = 0, e'(0) = -0.2,
    i.e. y1 = 0.1 sin 2t - 0.2 t exp(-10 t), and y2 the (s + 50)^4 step response to 0.3."""
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=[pr.Sine(0.1, 2.0), pr.Constant(0.3)])
    res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4, record_every=10)
    t = res.t
    np.testing.assert_allclose(res.output[0], 0.1 * np.sin(2 * t) - 0.2 * t * np.exp(-10 * t), atol=1e-9)
    s = 50 * t
    np.testing.assert_allclose(res.output[1], 0.3 * (1 - np.exp(-s) * (1 + s + s**2 / 2 + s**3 / 6)), atol=1e-9)
    # the loop carries the sine by rotations on the RK4 half-step grid (SignalGrid): equal to
    # rounding of the amplitude, 0.1 * (64 eps + 4 eps * 2 * 2) = 1.8e-15 (test_fast_path.py)
    np.testing.assert_allclose(res.reference[0], 0.1 * np.sin(2 * t), rtol=0, atol=1.8e-15)


def test_feed_forward_tracks_under_disturbances_in_both_modes():
    plant = pr.ThreeMassChain()
    ref = [pr.Sine(0.1, 2.0), pr.Constant(0.3) + pr.Sine(0.05, 3.0)]
    ctrl = pr.IoLinearizingController(plant, POLES, reference=ref)
    # sampled: the ZOH error of the law grows with Ts (measured 1.7e-3 on x3 at Ts = 1e-4, 3.8e-4 at 2e-5)
    for kw in ({"dt": 1e-4}, {"dt": 1e-5, "sample_time": 2e-5}):
        res = pr.simulate(plant, ctrl, t_final=2.0, disturbance=PAPER_D, record_every=10, **kw)
        assert np.abs(res.tracking_error[:, res.t >= 1.0]).max() < 1e-3, kw


def test_set_point_shaper_removes_the_input_kick():
    plant = pr.ThreeMassChain()
    raw = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    shaped = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), reference_shaper=20.0)
    r_raw = pr.simulate(plant, raw, t_final=2.0, dt=1e-4, disturbance=PAPER_D, record_every=10)
    r_sh = pr.simulate(plant, shaped, t_final=2.0, dt=1e-4, disturbance=PAPER_D, record_every=10)
    peak_raw = np.abs(r_raw.u[1]).max()
    peak_sh = np.abs(r_sh.u[1]).max()
    assert peak_raw == pytest.approx(0.3 * 6.25e6 / 868.0, rel=1e-3)  # the step through K1 at t = 0
    assert peak_sh < peak_raw / 10
    assert np.abs(r_sh.tracking_error[:, r_sh.t >= 1.0]).max() < 1e-3
    # the logged reference is the shaped transition from the initial output (0) to 0.3, order r + 1 = 5
    expected = pr.Step(0.3, 0.0, omega=20.0, order=5)(r_sh.t)
    np.testing.assert_allclose(r_sh.reference[1], expected, atol=1e-12)


def test_shaper_handles_later_steps_and_starts_from_the_initial_output():
    plant = pr.ThreeMassChain()
    ref = [pr.Constant(0.1) + pr.Step(0.1, 1.0), pr.Constant(0.2)]
    ctrl = pr.IoLinearizingController(plant, POLES, reference=ref, reference_shaper=20.0)
    x0 = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4, x0=x0, record_every=10)
    expected = 0.05 + pr.Step(0.05, 0.0, omega=20.0, order=3)(res.t) + pr.Step(0.1, 1.0, omega=20.0, order=3)(res.t)
    np.testing.assert_allclose(res.reference[0], expected, atol=1e-12)
    assert abs(res.output[0, -1] - 0.2) < 1e-3


def test_reference_validation():
    plant = pr.ThreeMassChain()
    with pytest.raises(ValueError, match="reference_shaper applies to piecewise-constant"):
        pr.IoLinearizingController(plant, POLES, reference=[pr.Sine(1, 1), 0.3], reference_shaper=10.0)
    with pytest.raises(ValueError, match="reference_shaper must be > 0"):
        pr.IoLinearizingController(plant, POLES, reference=(0.1, 0.2), reference_shaper=-1.0)
    with pytest.raises(ValueError, match="reference"):
        pr.IoLinearizingController(plant, POLES, reference=[pr.Sine(1, 1)])
    with pytest.raises(ValueError, match="give both omega and order"):
        pr.Step(1.0, omega=3.0)
    with pytest.raises(ValueError, match="order must be an integer in"):
        pr.Step(1.0, omega=3.0, order=13)
