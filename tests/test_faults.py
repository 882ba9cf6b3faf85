"""Faults a real loop meets: missing samples, sensor dropouts, saturation, a singular decoupling
matrix, noise. The controller never emits a non-finite input."""

import numpy as np
import pytest

import pi_robust as pr

POLES = [(-10, -10), (-50,) * 4]
PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]


@pytest.fixture
def plant():
    return pr.ThreeMassChain()


def test_missing_sample_is_replaced_by_the_observer_prediction(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    a, b = ctrl.to_core(sample_time=1e-4), ctrl.to_core(sample_time=1e-4)
    z = np.random.default_rng(0).normal(size=11) * 1e-3
    a.observer_state = z
    b.observer_state = z
    y = np.array([0.01, np.nan, 0.02])
    u = a.step(y)
    assert np.all(np.isfinite(u))
    ev = a.last_evaluation()
    assert ev["status"] & 1 and a.consecutive_missing == 1
    # the same as a step whose x2 sample is the x2 observer's own prediction (observer c, offset 8)
    np.testing.assert_array_equal(u, b.step([0.01, z[8], 0.02]))
    np.testing.assert_array_equal(a.observer_state, b.observer_state)
    a.step([0.01, 0.0, 0.02])
    assert a.consecutive_missing == 0 and a.last_evaluation()["status"] == 0


def test_sensor_dropout_in_the_loop(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-5, sample_time=1e-4, disturbance=PAPER_D, record_every=10,
                      dropouts=[(1.0, 1.005, 2), (1.2, 1.21, 0)])
    assert res.info["status_counts"]["measurement_missing"] == 150  # 50 + 100 samples, each logged
    assert np.isnan(res.y).sum() == 150 and np.all(np.isfinite(res.u))
    assert np.abs(res.tracking_error[:, res.t >= 1.0]).max() < 1e-3


def test_saturation_with_anti_windup(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), input_limits=[(-200, 200), (-300, 300)])
    res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4, disturbance=PAPER_D, record_every=10)
    assert np.abs(res.u[1]).max() == pytest.approx(300.0)
    assert res.info["status_counts"]["saturated"] > 0
    assert np.abs(res.tracking_error[:, res.t >= 1.0]).max() < 1e-3
    np.testing.assert_allclose(res.d_hat[0, res.t >= 0.5], 5.0, atol=1e-6)


def test_saturated_observer_input_is_the_applied_one(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), input_limits=[(-1, 1), (-1, 1)])
    core = ctrl.to_core()
    z = np.zeros(11)
    ev = core.law(np.zeros(3), z)
    np.testing.assert_array_equal(np.abs(ev["u"]), [1.0, 1.0])
    alpha, gamma = plant.linearization(ev["x_hat"])
    np.testing.assert_allclose(ev["w"][:2], gamma @ ev["u"] + alpha, rtol=1e-12)
    assert ev["status"] & 2


def test_singular_decoupling_is_guarded_and_reported(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), min_rcond=1.0)  # rcond < 1 here
    core = ctrl.to_core(sample_time=1e-4)
    u = core.step([0.0, 0.0, 0.0])
    np.testing.assert_array_equal(u, [0.0, 0.0])  # the previous (initial) input is held
    assert core.last_evaluation()["status"] & 4
    with pytest.raises(pr.SimulationDiverged, match="decoupling matrix"):
        pr.simulate(plant, ctrl, t_final=0.1, dt=1e-4)
    with pytest.raises(pr.SimulationDiverged, match="decoupling matrix"):
        pr.simulate(plant, ctrl, t_final=0.1, dt=1e-5, sample_time=1e-4)


def test_measurement_noise_is_reproducible(plant):
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    kw = dict(t_final=0.2, dt=1e-5, sample_time=1e-4, record_every=10, measurement_noise=1e-6)
    a = pr.simulate(plant, ctrl, noise_seed=1, **kw)
    b = pr.simulate(plant, ctrl, noise_seed=1, **kw)
    c = pr.simulate(plant, ctrl, noise_seed=2, **kw)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.x, c.x)
    noise = a.y - a.x[:3]
    # 3 x 2001 independent draws of sigma = 1e-6: the standard error of their std is
    # sigma / sqrt(2 * 6003) = 0.9 %; measured 1.023e-6 (seed 1), held to 5 %
    assert noise.size == 6003 and 0.95e-6 < noise.std() < 1.05e-6
    assert abs(noise.mean()) < 4 * 1e-6 / np.sqrt(noise.size)  # measured 4.8e-9 (0.4 standard errors)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"measurement_noise": 1e-3}, "need the sampled mode"),
        ({"dropouts": [(0.0, 0.1, 0)]}, "need the sampled mode"),
        ({"sample_time": 1e-4, "measurement_noise": -1.0}, "measurement_noise must be >= 0, got -1.0"),
        ({"sample_time": 1e-4, "dropouts": [(0.1, 0.0, 0)]}, r"dropouts\[0\] must have start < end"),
        ({"sample_time": 1e-4, "dropouts": [(0.0, 0.1, 3)]}, r"dropouts\[0\] must have start < end and channel"),
        ({"sample_time": 1e-4, "dropouts": [(0.0, 0.1)]}, r"dropouts\[0\] must be \(start, end, channel\)"),
    ],
)
def test_fault_arguments_are_validated(plant, kwargs, match):
    ctrl = pr.IoLinearizingController(plant, POLES)
    with pytest.raises(ValueError, match=match):
        pr.simulate(plant, ctrl, t_final=0.01, dt=1e-4, **kwargs)


@pytest.mark.parametrize(
    "limits, match",
    [([(-1, 1)], "one \\(low, high\\) pair per input"), ([(1, -1), (-1, 1)], "low < high"),
     ([(0, 0), (-1, 1)], "low < high")],
)
def test_input_limits_are_validated(plant, limits, match):
    with pytest.raises(ValueError, match=match):
        pr.IoLinearizingController(plant, POLES, input_limits=limits)


def test_step_without_discretization_is_refused(plant):
    core = pr.IoLinearizingController(plant, POLES).to_core()  # no sample_time
    with pytest.raises(ValueError, match="needs the observers' discretization"):
        core.step([0.0, 0.0, 0.0])
