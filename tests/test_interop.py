"""pi_robust.interop: the plant and the controller as python-control systems, linearizations as
StateSpace objects."""

import builtins
import importlib
import sys

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import interop

control = importlib.import_module("control")

DIST = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]


@pytest.fixture(scope="module")
def setup():
    plant = pr.ThreeMassChain()
    ctrl = pr.paper_controller()
    return plant, ctrl


def test_signal_names_match_and_interconnect_by_name(setup):
    plant, ctrl = setup
    ps = interop.plant_nlsys(plant, disturbance=DIST)
    cs = interop.controller_nlsys(ctrl)
    assert ps.input_labels == ["u1", "u2"] and cs.output_labels == ["u1", "u2"]
    assert ps.output_labels == list(plant.measurement_names) == cs.input_labels == ["x1", "x2", "x3"]
    assert ps.state_labels == list(plant.state_names)
    assert cs.nstates == ctrl.to_core().NZ == 11
    loop = control.interconnect([ps, cs], inplist=[], outlist=ps.output_labels)
    assert loop.ninputs == 0 and loop.noutputs == 3 and loop.nstates == 6 + 11


def test_closed_loop_reproduces_simulate(setup):
    """The interconnection integrated by solve_ivp with tight tolerances equals pr.simulate's
    continuous loop (RK4) to a few 1e-9: plant states absolutely, observer states relative to their size."""
    plant, ctrl = setup
    true_plant = pr.ThreeMassChain(k=240.0)  # model error: plant and design differ
    res = pr.simulate(true_plant, ctrl, t_final=0.05, dt=1e-5, disturbance=DIST)
    ps = interop.plant_nlsys(true_plant, disturbance=DIST)
    loop = control.interconnect([ps, interop.controller_nlsys(ctrl)], inplist=[], outlist=ps.output_labels)
    x0 = interop.initial_state(true_plant, ctrl)
    np.testing.assert_allclose(x0[6:], res.z[:, 0], atol=0)
    resp = control.input_output_response(loop, res.t, initial_state=x0, return_states=True,
                                         solve_ivp_method="RK45",
                                         solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    # measured: plant states 5.2e-10 (of velocities up to 12.7), observer states 2.5e-10, outputs
    # 1.1e-12 (solve_ivp's rtol 1e-10 dominates; RK4 at dt = 1e-5 is closer); held to 10x that
    assert np.max(np.abs(resp.states[:6] - res.x)) < 5e-9
    scale = np.maximum(1.0, np.max(np.abs(res.z), axis=1, keepdims=True))
    assert np.max(np.abs(resp.states[6:] - res.z) / scale) < 3e-9
    assert np.max(np.abs(resp.outputs - res.y)) < 1e-11
    assert np.max(np.abs(res.x)) > 1e-3  # the run moved: the comparison means something


def test_exogenous_disturbance_inputs(setup):
    plant, _ = setup
    ps = interop.plant_nlsys(plant)
    assert ps.input_labels == ["u1", "u2", "d1", "d2", "d3"]
    x = np.array([0.1, 0.2, -0.1, 0.0, 0.3, 0.0])
    u, d = np.array([1.0, -2.0]), np.array([5.0, 0.5, -1.0])
    np.testing.assert_array_equal(ps.updfcn(0.0, x, np.r_[u, d], None), plant.dynamics(x, u, d))
    np.testing.assert_array_equal(ps.outfcn(0.0, x, np.r_[u, d], None), x[:3])
    # the same with the disturbance inside, evaluated at t
    inside = interop.plant_nlsys(plant, disturbance=DIST)
    t = 0.3
    d_t = np.array([s(t) for s in DIST])
    np.testing.assert_array_equal(inside.updfcn(t, x, u, None), plant.dynamics(x, u, d_t))


def test_controller_output_is_the_law(setup):
    _, ctrl = setup
    cs = interop.controller_nlsys(ctrl)
    core = ctrl.to_core()
    y = np.array([0.01, 0.02, 0.03])
    z = np.linspace(-1, 1, 11)
    np.testing.assert_array_equal(cs.outfcn(0.0, z, y, None), core.law(y, z)["u"])
    np.testing.assert_array_equal(cs.updfcn(0.0, z, y, None), core.observer_derivative(y, z))


def test_statespace_from_tuple_and_object():
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    D = np.zeros((1, 1))
    sys_ = interop.statespace((A, B, C, D), name="chain")
    assert isinstance(sys_, control.StateSpace) and sys_.name == "chain"
    np.testing.assert_allclose(sorted(np.real(sys_.poles())), [-2.0, -1.0])
    assert control.dcgain(sys_) == pytest.approx(0.5)  # 1 / (s^2 + 3 s + 2) at s = 0

    class Lin:  # A only, with names and a sample time, like analysis.ClosedLoopLinearization
        def __init__(self):
            self.A = 0.5 * np.eye(2)
            self.state_names = ("x1", "z1")
            self.sample_time = 1e-3

    dsys = interop.statespace(Lin())
    assert dsys.dt == 1e-3 and dsys.ninputs == 0 and dsys.noutputs == 2
    assert dsys.state_labels == ["x1", "z1"] and dsys.output_labels == ["x1", "z1"]


@pytest.mark.parametrize(("bad", "exc", "pattern"), [
    ((np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1))), ValueError, r"B must have 2 rows"),
    ((np.eye(2), np.ones((2, 1)), np.ones((1, 3)), np.zeros((1, 1))), ValueError, r"C must have 2 columns"),
    ((np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 1))), ValueError, r"D must have shape \(1, 1\)"),
    ((np.ones((2, 3)), None, None, None), ValueError, r"A must be square"),
    ((np.eye(2), None), ValueError, r"linearization must be \(A, B, C, D\)"),
    ((np.eye(2) * np.nan, None, None, None), ValueError, r"A must be finite"),
    (("A", None, None, None), TypeError, r"A must be"),
    (42, TypeError, r"linearization must be \(A, B, C, D\) or an object with an attribute A"),
])
def test_statespace_validates(bad, exc, pattern):
    with pytest.raises(exc, match=pattern):
        interop.statespace(bad)


def test_arguments_are_validated(setup):
    plant, ctrl = setup
    with pytest.raises(TypeError, match=r"plant must be a pi_robust model"):
        interop.plant_nlsys(object())
    with pytest.raises(ValueError, match=r"disturbance must have exactly 3 items"):
        interop.plant_nlsys(plant, disturbance=[1.0])
    with pytest.raises(TypeError, match=r"name must be a str or None"):
        interop.plant_nlsys(plant, name=3)
    with pytest.raises(TypeError, match=r"controller must be a pi_robust.IoLinearizingController"):
        interop.controller_nlsys(plant)
    shaped = pr.IoLinearizingController(plant, [(-10, -10), (-50,) * 4], observer_bandwidth=300.0,
                                        reference=(0.25, 0.3), reference_shaper=20.0)
    with pytest.raises(ValueError, match=r"constant references without reference_shaper"):
        interop.controller_nlsys(shaped)
    with pytest.raises(ValueError, match=r"x0 must have 6 entries"):
        interop.initial_state(plant, ctrl, x0=[0.0])


def test_missing_python_control_names_the_extra(setup, monkeypatch):
    plant, ctrl = setup
    real_import = builtins.__import__

    def no_control(name, *args, **kwargs):
        if name == "control" or name.startswith("control."):
            raise ImportError("No module named 'control'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "control", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_control)
    for call in (lambda: interop.plant_nlsys(plant), lambda: interop.controller_nlsys(ctrl),
                 lambda: interop.statespace((np.eye(1),) * 4)):
        with pytest.raises(ImportError, match=r'pip install "pi_robust\[control\]"'):
            call()


def test_methods_on_models_and_controller(setup, compiled):
    """plant.to_nlsys / controller.to_nlsys are the interop functions, also for a compiled model
    of the general class (the sensor vector: output, then the measured current)."""
    plant, ctrl = setup
    assert plant.to_nlsys(disturbance=DIST).output_labels == interop.plant_nlsys(plant, DIST).output_labels
    assert ctrl.to_nlsys().input_labels == ["x1", "x2", "x3"]
    motor = compiled["dc_motor_measured"]
    ps = motor.to_nlsys(disturbance=[0.0])
    assert ps.output_labels == ["w", "i_a"] and ps.input_labels == ["u"]
    mc = pr.IoLinearizingController(motor, [(-20, -20)], observer_bandwidth=200.0,
                                    reference=(motor.operating_point[2],))
    cs = mc.to_nlsys()
    assert cs.input_labels == ["w", "i_a"] and cs.output_labels == ["u"]
    x0 = motor.operating_point
    np.testing.assert_allclose(ps.dynamics(0.0, x0, [motor.operating_point[0] * 20.0]),
                               motor.dynamics(x0, [motor.operating_point[0] * 20.0]), rtol=1e-12)


def test_a_dynamic_extension_s_controller_carries_its_integrators_and_drives_the_plant_as_written(compiled):
    """Issue 21: the extended unicycle's design as a python-control system takes the plant's own
    measurements (x, y) and gives the plant's own inputs (v, w), the speed integrator among its
    states. Interconnected with the unicycle as written (numpy, 3 states, the heading slip inside)
    it is the closed loop of the extended plant: solve_ivp of the extended model under the C++ law
    (the integrator a plant state) gives the same trajectories (measured 2.6e-15 m, the observers
    1.7e-13; held to 1e-10), and pr.simulate's RK4 loop agrees to its own accuracy at dt = 1e-4
    (3.9e-5 m)."""
    from scipy.integrate import solve_ivp

    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=(1.0, 0.3))
    slip, tol = 0.1, {"rtol": 1e-10, "atol": 1e-12}
    res = pr.simulate(plant, ctrl, t_final=1.0, dt=1e-4, disturbance=[pr.Constant(slip)], record_every=100)
    cs = interop.controller_nlsys(ctrl)
    core = ctrl.to_core()
    nz = core.NZ
    assert cs.input_labels == ["x", "y"] and cs.output_labels == ["v", "w"]
    assert cs.state_labels[-1] == "v" and cs.nstates == nz + 1

    def written(t, x, u, params):  # the unicycle as written: (x, y, th), inputs (v, w)
        return [u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1] + slip]

    ps = control.nlsys(written, lambda t, x, u, params: x[:2], inputs=["v", "w"], outputs=["x", "y"],
                       states=["x", "y", "th"], name="unicycle")
    loop = control.interconnect([ps, cs], inplist=[], outlist=["x", "y"])
    x0 = interop.initial_state(plant, ctrl, plant.operating_point)
    np.testing.assert_array_equal(x0[3:3 + nz], res.z[:, 0])
    assert x0[-1] == 0.5  # the integrator: the extension's operating speed
    resp = control.input_output_response(loop, res.t, initial_state=x0, return_states=True,
                                         solve_ivp_method="RK45", solve_ivp_kwargs=tol)

    def extended(t, q):  # the extended plant (the speed a plant state) under the C++ law
        x, z = q[:4], q[4:]
        y = plant.measure(x)
        return np.concatenate([plant.dynamics(x, np.asarray(core.law(y, z)["u"]), np.array([slip])),
                               core.observer_derivative(y, z)])

    ref = solve_ivp(extended, (0.0, 1.0), np.concatenate([res.x[:, 0], res.z[:, 0]]), t_eval=res.t, method="RK45",
                    **tol).y
    np.testing.assert_allclose(resp.states[:3], ref[:3], rtol=0, atol=1e-10)
    np.testing.assert_allclose(resp.states[-1], ref[3], rtol=0, atol=1e-10)
    np.testing.assert_allclose(resp.states[3:3 + nz], ref[4:], rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(resp.states[:3], res.x[:3], rtol=0, atol=1e-4)
    assert np.ptp(res.x[3]) > 0.05 and np.ptp(res.x[0]) > 0.1  # the speed and the position moved
