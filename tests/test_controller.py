"""IoLinearizingController: the design (gains), the law against its formulas, and bad input."""

import numpy as np
import pytest

import pi_robust as pr

POLES = [(-10, -10), (-50,) * 4]


@pytest.fixture
def plant():
    return pr.ThreeMassChain()


def test_paper_gains(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, observer_bandwidth=400.0, reference=(0.25, 0.3))
    np.testing.assert_array_equal(ctrl.feedback_gains[0], [100.0, 20.0])
    np.testing.assert_array_equal(ctrl.feedback_gains[1], [6250000.0, 500000.0, 15000.0, 200.0])
    assert ctrl.observer_orders == (2, 4, 2)
    assert [g.size for g in ctrl.observer_gains] == [3, 5, 3]
    for poles in ctrl.observer_poles():
        np.testing.assert_allclose(np.abs(poles), 400.0, rtol=1e-9)


def test_default_bandwidth_is_ten_times_fastest_pole(plant):
    ctrl = pr.IoLinearizingController(plant, POLES)
    assert ctrl.observer_bandwidth == (500.0, 500.0, 500.0)
    np.testing.assert_array_equal(ctrl.reference, [0.0, 0.0])


def test_luenberger_gain_sizes(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, observer="luenberger", observer_bandwidth=[100, 200, 300])
    assert [g.size for g in ctrl.observer_gains] == [2, 4, 2]
    np.testing.assert_allclose(np.abs(ctrl.observer_poles()[1]), 200.0, rtol=1e-9)


def law_by_hand(plant, ctrl, y, z):
    """The law of eq. 15, 26, 27, 31, 32 written out for the PI layout [z_a(3), z_b(5), z_c(3)]."""
    za, zb, zc = z[0:3], z[3:8], z[8:11]
    x_hat = np.array([y[0], y[1], y[2], za[1], zc[1], zb[1]])
    k1, k2 = ctrl.feedback_gains
    r1, r2 = ctrl.reference
    v1 = -(k1[0] * (y[0] - r1) + k1[1] * za[1]) - za[2]
    v2 = -(k2[0] * (y[2] - r2) + k2[1] * zb[1] + k2[2] * zb[2] + k2[3] * zb[3]) - zb[4]
    m, k, kp = plant.m, plant.k, plant.kp
    x1, x2, x3, _, w2, w3 = x_hat
    f1 = (k * (-2 * x1 + x2) + kp * (-(x1**3) + (x2 - x1) ** 3)) / m
    f2 = (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3)) / m
    f3 = (k * (x2 - x3) + kp * (x2 - x3) ** 3) / m
    u1 = m * (v1 - f1)  # eq. 26
    b = (k + 3 * kp * (x2 - x3) ** 2) / m**2
    a = 6 * kp * (x2 - x3) * (w2 - w3) ** 2 / m + (k + 3 * kp * (x2 - x3) ** 2) / m * (f2 - f3)
    u2 = (v2 - a) / b  # eq. 27 (corrected, docs/paper_notes.rst)
    a_extra = f2 + u2 / m  # v3 of eq. 30
    return x_hat, np.array([u1, u2]), np.array([v1, v2, a_extra])


def test_law_matches_hand_written_formulas(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, observer_bandwidth=300.0, reference=(0.25, 0.3))
    core = ctrl.to_core()
    rng = np.random.default_rng(3)
    for _ in range(50):
        y = rng.uniform(-0.4, 0.4, size=3)
        z = rng.normal(size=11)
        ev = core.law(y, z)
        x_hat, u, w = law_by_hand(plant, ctrl, y, z)
        np.testing.assert_allclose(ev["x_hat"], x_hat, rtol=1e-14)
        np.testing.assert_allclose(ev["u"], u, rtol=1e-10)
        np.testing.assert_allclose(ev["w"], w, rtol=1e-10)


def test_step_is_law_then_exact_update(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, observer_bandwidth=300.0, reference=(0.25, 0.3))
    ts = 1e-4
    core = ctrl.to_core(sample_time=ts)
    phi, gv, gy = ctrl.discretization(ts)
    rng = np.random.default_rng(4)
    z = rng.normal(size=11) * 0.01
    core.observer_state = z
    y = np.array([0.01, -0.02, 0.03])
    u = core.step(y)
    _, u_hand, w = law_by_hand(plant, ctrl, y, z)
    np.testing.assert_allclose(u, u_hand, rtol=1e-10)
    y_chain = y[[0, 2, 1]]
    w_full = np.repeat(w, [3, 5, 3])
    y_full = np.repeat(y_chain, [3, 5, 3])
    np.testing.assert_allclose(core.observer_state, phi @ z + gv * w_full + gy * y_full, rtol=1e-10, atol=1e-12)


def test_luenberger_law_has_no_disturbance_term(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, observer="luenberger", reference=(0.25, 0.3))
    core = ctrl.to_core()
    z = np.zeros(8)
    ev = core.law(np.zeros(3), z)
    # v1 = -100 (0 - 0.25) = 25, v2 = -6.25e6 (0 - 0.3)
    np.testing.assert_allclose(ev["w"][:2], [25.0, 1875000.0])
    np.testing.assert_array_equal(core.disturbance_estimate(z, ev["x_hat"]), np.zeros(3))


def test_injected_observer_gains_are_used(plant):
    gains = [pr.pi_observer_gains(2, bandwidth=100.0), pr.pi_observer_gains(4, bandwidth=200.0),
             pr.pi_observer_gains(2, bandwidth=150.0)]
    ctrl = pr.IoLinearizingController(plant, POLES, observer_gains=gains)
    assert ctrl.observer_bandwidth is None
    np.testing.assert_array_equal(ctrl.to_core().observer_gains, np.concatenate(gains))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"feedback_poles": [(-10, -10)]}, ValueError, "feedback_poles must hold one pole tuple per output"),
        ({"feedback_poles": [(-10,), (-50,) * 4]}, ValueError, r"feedback_poles\[0\] must hold 2 poles"),
        ({"feedback_poles": [(-10, 10), (-50,) * 4]}, ValueError, r"feedback_poles\[0\].*left half plane"),
        ({"feedback_poles": [(-10, np.nan), (-50,) * 4]}, ValueError, r"feedback_poles\[0\]"),
        ({"observer": "kalman"}, ValueError, "observer must be one of"),
        ({"observer_bandwidth": -5.0}, ValueError, "observer_bandwidth"),
        ({"observer_bandwidth": [100.0, 200.0]}, ValueError, "observer_bandwidth must have 3"),
        ({"observer_bandwidth": 100.0, "observer_gains": [[1, 1, 1]] * 3}, ValueError, "not both"),
        ({"observer_gains": [[1.0, 2.0, 1.0]] * 2}, ValueError, "observer_gains must hold 3"),
        ({"observer_gains": [[1.0, 2.0], [1, 1, 1, 1, 1], [1, 1, 1]]}, ValueError, r"observer_gains\[0\] must have 3"),
        ({"observer_gains": [[1.0, np.inf, 1.0], [1, 1, 1, 1, 1], [1, 1, 1]]}, ValueError, r"observer_gains\[0\] must be finite"),
        ({"observer_gains": [[-1.0, 1.0, 1.0], [1, 1, 1, 1, 1], [1, 1, 1]]}, ValueError, r"observer_gains\[0\] gives an unstable"),
        ({"reference": (0.1,)}, ValueError, "reference must have 2"),
        ({"reference": (0.1, np.nan)}, ValueError, "reference must be finite"),
    ],
)
def test_bad_input_raises(plant, kwargs, exc, match):
    args = {"feedback_poles": POLES, **kwargs}
    with pytest.raises(exc, match=match):
        pr.IoLinearizingController(plant, args.pop("feedback_poles"), **args)


def test_plant_must_be_a_model():
    with pytest.raises(TypeError, match="plant must be a pi_robust model"):
        pr.IoLinearizingController(object(), POLES)


def test_discretization_validates_sample_time(plant):
    ctrl = pr.IoLinearizingController(plant, POLES)
    with pytest.raises(ValueError, match="sample_time must be > 0"):
        ctrl.discretization(0.0)
