"""The closed loop: integrator accuracy and order, the designed linear dynamics, both modes,
divergence, and bad input."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pi_robust as pr

POLES = [(-10, -10), (-50,) * 4]
PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]


def eq23_rhs(plant, u_fn, d_fn):
    m, k, kp = plant.m, plant.k, plant.kp

    def rhs(t, x):
        x1, x2, x3, v1, v2, v3 = x
        u, d = u_fn(t), d_fn(t)
        return [v1, v2, v3,
                (k * (-2 * x1 + x2) + kp * (-(x1**3) + (x2 - x1) ** 3) + u[0] + d[0]) / m,
                (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u[1] + d[1]) / m,
                (k * (x2 - x3) + kp * (x2 - x3) ** 3 + d[2]) / m]

    return rhs


def test_open_loop_rk4_agrees_with_solve_ivp():
    plant = pr.ThreeMassChain()
    u = [pr.Sine(3.0, 2.0), pr.Constant(-1.0)]
    x0 = np.array([0.1, -0.05, 0.2, 0.0, 0.3, 0.0])
    t, x = pr.simulate_open_loop(plant, t_final=1.0, dt=1e-4, input=u, disturbance=PAPER_D, x0=x0, record_every=100)
    ref = solve_ivp(eq23_rhs(plant, lambda s: [u[0](s), u[1](s)], lambda s: [d(s) for d in PAPER_D]),
                    (0.0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-13, t_eval=t)
    np.testing.assert_allclose(x, ref.y, rtol=0, atol=1e-9)


def test_open_loop_rk4_is_fourth_order():
    plant = pr.ThreeMassChain()
    x0 = np.array([0.3, -0.2, 0.25, 0.0, 0.0, 0.0])
    ref = solve_ivp(eq23_rhs(plant, lambda s: [0, 0], lambda s: [d(s) for d in PAPER_D]), (0.0, 0.5), x0,
                    method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    errors = []
    for dt in (4e-3, 2e-3, 1e-3):
        _, x = pr.simulate_open_loop(plant, t_final=0.5, dt=dt, disturbance=PAPER_D, x0=x0)
        errors.append(np.abs(x[:, -1] - ref).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14) & (ratios < 18)), ratios


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
def test_exact_estimates_give_the_designed_linear_dynamics(observer):
    """d = 0 and x0 = 0: the observers start exact and stay exact, so the law is fed the true
    state and y1, y2 follow the closed chains (s + 10)^2 and (s + 50)^4 exactly."""
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, observer=observer, reference=(0.25, 0.3))
    res = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, record_every=10)
    t = res.t
    y1 = 0.25 * (1 - (1 + 10 * t) * np.exp(-10 * t))
    s = 50 * t
    y2 = 0.3 * (1 - np.exp(-s) * (1 + s + s**2 / 2 + s**3 / 6))
    np.testing.assert_allclose(res.output[0], y1, atol=1e-9)
    np.testing.assert_allclose(res.output[1], y2, atol=1e-9)
    np.testing.assert_allclose(res.x_hat, res.x, atol=1e-7)


@pytest.mark.parametrize("bandwidth", [100.0, 500.0])
@pytest.mark.parametrize("disturbance", ["d1 only", "paper"])
def test_classical_steady_error_matches_observer_equilibrium(bandwidth, disturbance):
    """Luenberger: the x1 observer's error equilibrium is e1 = eta/l2, e2 = l1 eta/l2, so
    v1 = -20 x1hat' - 100 (x1 - 0.25) = -eta settles at x1 - 0.25 = (d1/m)(1 + 20 l1/l2)/100."""
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, observer="luenberger", observer_bandwidth=bandwidth,
                                      reference=(0.25, 0.3))
    d = [pr.Constant(5.0), 0.0, 0.0] if disturbance == "d1 only" else PAPER_D
    res = pr.simulate(plant, ctrl, t_final=3.0, dt=1e-4, disturbance=d, record_every=100)
    l1, l2 = ctrl.observer_gains[0]
    predicted = (5.0 / plant.m) * (1 + 20 * l1 / l2) / 100
    # measured within 1e-11 relative (the (s + 10)^2 transient at t = 3 s is below that)
    assert res.tracking_error[0, -1] == pytest.approx(predicted, rel=1e-10)
    # and with the Butterworth gains of the bandwidth, l1 = sqrt(2) w, l2 = w^2, independently of
    # the design code: 0.1 (1 + 20 sqrt(2) / w), which tends to d1 / (m 100) = 0.1 as w grows
    assert res.tracking_error[0, -1] == pytest.approx(0.1 * (1 + 20 * np.sqrt(2) / bandwidth), rel=1e-10)


def test_sampled_step_from_python_equals_simulated_loop():
    """Driving the C++ controller's step() by hand reproduces the sampled simulation's inputs."""
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    ts, dt = 1e-4, 1e-5
    res = pr.simulate(plant, ctrl, t_final=0.01, dt=dt, sample_time=ts, disturbance=PAPER_D, record_every=10)
    core = ctrl.to_core(sample_time=ts)
    core.reset(res.y[:, 0])
    for k in range(res.t.size):
        np.testing.assert_allclose(core.step(res.y[:, k]), res.u[:, k], rtol=1e-12, atol=1e-9)


def test_sampled_converges_to_continuous_as_sample_time_shrinks():
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    dt = 1e-5
    cont = pr.simulate(plant, ctrl, t_final=0.5, dt=dt, disturbance=PAPER_D, record_every=100)
    errs = []
    for ts in (4e-5, 2e-5, 1e-5):
        res = pr.simulate(plant, ctrl, t_final=0.5, dt=dt, sample_time=ts, disturbance=PAPER_D, record_every=100)
        errs.append(np.abs(res.output - cont.output).max())
    # measured: the gap in the outputs shrinks with Ts^2 (a factor 4 per halving)
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5, errs
    assert errs[-1] < 5e-4


def test_continuous_mode_is_fourth_order_in_dt():
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, observer_bandwidth=200.0, reference=(0.25, 0.3))
    kw = dict(t_final=0.2, disturbance=PAPER_D)
    ref = pr.simulate(plant, ctrl, dt=1e-5, record_every=160, **kw)
    errors = []
    for dt in (1.6e-3, 8e-4, 4e-4, 2e-4):
        res = pr.simulate(plant, ctrl, dt=dt, record_every=int(round(1.6e-3 / dt)), **kw)
        errors.append(np.abs(res.x - ref.x).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14) & (ratios < 18)), ratios


def test_too_long_sample_time_is_reported_as_divergence():
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, observer_bandwidth=300.0, reference=(0.25, 0.3))
    with pytest.raises(pr.SimulationDiverged, match=r"diverged at t = [0-9.e+-]+ s") as info:
        pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4, sample_time=1e-3, disturbance=PAPER_D)
    exc = info.value
    assert 0.0 < exc.time < 2.0
    partial = exc.result
    assert partial.t[-1] <= exc.time and np.all(np.isfinite(partial.x))
    assert partial.t.size > 10


def test_max_abs_state_bound_is_enforced():
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    with pytest.raises(pr.SimulationDiverged, match="above max_abs_state = 0.1"):
        pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, max_abs_state=0.1)


def test_model_error_is_a_lumped_disturbance_the_pi_design_rejects():
    """The true plant differs from the nominal model by +20% k and -20% kp."""
    nominal, true = pr.ThreeMassChain(), pr.ThreeMassChain(k=217.0 * 1.2, kp=63.5 * 0.8)
    res = {}
    for obs in ("pi", "luenberger"):
        ctrl = pr.IoLinearizingController(nominal, POLES, observer=obs, reference=(0.25, 0.3))
        res[obs] = pr.simulate(true, ctrl, t_final=2.0, dt=1e-4, disturbance=PAPER_D, record_every=10)
    e_pi = np.abs(res["pi"].tracking_error[:, res["pi"].t >= 1]).max(axis=1)
    e_cl = np.abs(res["luenberger"].tracking_error[:, res["luenberger"].t >= 1]).max(axis=1)
    assert np.all(e_pi < 2e-3) and e_cl[0] > 0.05
    assert e_cl[0] > 30 * e_pi[0]


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"dt": -1e-4}, ValueError, "dt must be > 0"),
        ({"dt": 0.0}, ValueError, "dt must be > 0"),
        ({"t_final": 0.0}, ValueError, "t_final must be > 0"),
        ({"t_final": 0.00015}, ValueError, "t_final .* must be a positive integer multiple of dt"),
        ({"sample_time": 0.0}, ValueError, "sample_time must be > 0"),
        ({"sample_time": -1e-3}, ValueError, "sample_time must be > 0"),
        ({"sample_time": 1.5e-4}, ValueError, "sample_time .* integer multiple of dt"),
        ({"x0": np.zeros(5)}, ValueError, "x0 must have 6"),
        ({"x0": [np.nan] * 6}, ValueError, "x0 must be finite"),
        ({"disturbance": [1.0, 2.0]}, ValueError, "disturbance"),
        ({"disturbance": [1.0, "a", 2.0]}, TypeError, r"disturbance\[1\]"),
        ({"record_every": 0}, ValueError, "record_every"),
        ({"max_abs_state": -1.0}, ValueError, "max_abs_state"),
        ({"dt": float("nan")}, ValueError, "dt must be finite"),
    ],
)
def test_bad_input_raises(kwargs, exc, match):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES)
    args = {"t_final": 0.01, "dt": 1e-4, **kwargs}
    with pytest.raises(exc, match=match):
        pr.simulate(plant, ctrl, **args)


def test_controller_and_plant_types_are_checked():
    plant = pr.ThreeMassChain()
    with pytest.raises(TypeError, match="controller must be"):
        pr.simulate(plant, object(), t_final=0.01, dt=1e-4)
    ctrl = pr.IoLinearizingController(plant, POLES)
    with pytest.raises(TypeError, match="plant must be the same model"):
        pr.simulate("plant", ctrl, t_final=0.01, dt=1e-4)


def test_result_save_load_round_trip(tmp_path):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    res = pr.simulate(plant, ctrl, t_final=0.05, dt=1e-4, disturbance=PAPER_D)
    path = res.save(tmp_path / "run.npz")
    back = pr.SimulationResult.load(path)
    for name in ("t", "x", "u", "y", "x_hat", "d", "d_hat", "z", "output", "reference"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name))
    assert back.info == res.info


def test_t_final_off_the_step_grid_names_the_choice_or_rounds():
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3))
    with pytest.raises(ValueError, match=r"t_final.*round_to_step=True"):
        pr.simulate(plant, ctrl, t_final=0.01005, dt=1e-4)
    res = pr.simulate(plant, ctrl, t_final=0.01004, dt=1e-4, round_to_step=True)
    assert res.t[-1] == pytest.approx(0.0100, abs=1e-15) and res.info["t_final"] == pytest.approx(0.01)
    with pytest.raises(TypeError, match="round_to_step must be True or False"):
        pr.simulate(plant, ctrl, t_final=0.01, dt=1e-4, round_to_step="yes")


def test_core_reset_names_y0():
    core = pr.IoLinearizingController(pr.ThreeMassChain(), POLES).to_core(sample_time=1e-4)
    with pytest.raises(ValueError, match="y0 must have 3 entries"):
        core.reset([0.0, 0.0])
    with pytest.raises(ValueError, match="y0 must be finite"):
        core.reset([0.0, float("nan"), 0.0])
