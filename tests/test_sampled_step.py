"""IoLinearizingController.to_step (SampledStep): the sampled controller from the plant's
measurements to the plant's inputs, with a dynamic extension's integrators inside (issue 21)."""

import math

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import design

TS = 1e-3


def test_input_integrators_are_the_exact_zoh_of_the_chains_and_their_sample_means():
    """Analytic values: a double integrator in front of input 0 of four (the quadrotor's thrust
    T, T'), and two chains whose states interleave (as two extension steps append them)."""
    ts = 2e-3
    A, B, C, D = design.input_integrators([(0, 0), (0, 1)], 4, ts)
    B_ref, C_ref, D_ref = np.zeros((2, 4)), np.zeros((4, 2)), np.eye(4)
    B_ref[:, 0] = [ts ** 2 / 2, ts]  # T_k+1 = T + Ts T' + Ts^2/2 T'', T'_k+1 = T' + Ts T''
    C_ref[0] = [1.0, ts / 2]  # the thrust's mean over the sample: T + Ts/2 T' + Ts^2/6 T''
    D_ref[0, 0] = ts ** 2 / 6
    np.testing.assert_allclose(A, [[1.0, ts], [0.0, 1.0]], rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(B, B_ref, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(C, C_ref, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(D, D_ref, rtol=1e-13, atol=1e-18)
    # xi = (u1, u0, u1'): input 1 twice delayed, input 0 once
    A, B, C, D = design.input_integrators([(1, 0), (0, 0), (1, 1)], 2, ts)
    np.testing.assert_allclose(A, [[1, 0, ts], [0, 1, 0], [0, 0, 1]], rtol=1e-14, atol=1e-18)
    np.testing.assert_allclose(B, [[0, ts ** 2 / 2], [ts, 0], [0, ts]], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(C, [[0, 1, 0], [1, 0, ts / 2]], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(D, [[ts / 2, 0], [0, ts ** 2 / 6]], rtol=1e-13, atol=1e-18)
    # their continuous form (controller_nlsys): xi' = A xi + B v, u = C xi + D v, exactly
    A, B, C, D = design.integrator_chains([(1, 0), (0, 0), (1, 1)], 2)
    np.testing.assert_array_equal(A, [[0, 0, 1], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(B, [[0, 0], [1, 0], [0, 1]])
    np.testing.assert_array_equal(C, [[0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(D, np.zeros((2, 2)))
    np.testing.assert_array_equal(design.integrator_chains([(0, 0)], 2)[3], [[0, 0], [0, 1]])


@pytest.mark.parametrize("integrators, n_inputs, ts, match", [
    ([(0, 1)], 1, TS, r"input 0 has orders up to 1 but not \[0\]"),
    ([(2, 0)], 2, TS, "input index 2 is out of range for 2 inputs"),
    ([(0, 0), (0, 0)], 1, TS, "input 0 has derivative order 0 twice"),
    ([(0,)], 1, TS, r"integrators\[0\] must be a pair"),
    ([(0, 0)], 0, TS, "n_inputs"),
    ([(0, 0)], 1, 0.0, "sample_time"),
])
def test_input_integrators_refuse_what_is_no_chain(integrators, n_inputs, ts, match):
    with pytest.raises(ValueError, match=match):
        design.input_integrators(integrators, n_inputs, ts)


def _circle():
    return (pr.Sine(1.0, 0.5), pr.Constant(1.0) + pr.Sine(1.0, 0.5, -math.pi / 2))


def _unicycle_rhs(k_w, slip):
    """The plant as written (x, y, th; inputs v, w), and its extension (x, y, th, v; inputs v', w),
    in numpy: independent of the generated code."""
    def plant(x, u):
        return np.array([u[0] * math.cos(x[2]), u[0] * math.sin(x[2]), k_w * u[1] + slip])

    def extended(x, a):
        return np.array([x[3] * math.cos(x[2]), x[3] * math.sin(x[2]), k_w * a[1] + slip, a[0]])

    return plant, extended


def _rk4(rhs, x, u, dt, n):
    for _ in range(n):
        k1 = rhs(x, u)
        k2 = rhs(x + dt / 2 * k1, u)
        k3 = rhs(x + dt / 2 * k2, u)
        k4 = rhs(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_the_unicycle_s_step_takes_positions_returns_speed_and_turn_rate_and_runs_the_real_plant(compiled):
    """The extended unicycle (an integrator in front of its speed) on the circle, slip 0.1 rad/s,
    heading gain 15 % off, sampled at 1 kHz. The plant as written -- (x, y, th) in numpy, (x, y)
    in, (v, w) out, held over each sample -- driven by the step is pr.simulate's sampled loop
    (issue 21: the integrators run in the controller, the plant holds the real inputs): the same
    trajectory to rounding (1e-14 m measured; the extended plant driven by v_k instead, the
    speed moving within the sample, was 7.3e-8 m away) and result.plant_inputs are the step's
    outputs. The speed is the integrator's mean over each sample (the held value whose integral
    is the integrator's), and it tracks the circle to 3.7e-4 m after 10 s."""
    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=_circle())
    step = ctrl.to_step(TS)
    assert step.measurement_names == ("x", "y") and step.input_names == ("v", "w")
    np.testing.assert_array_equal(step.integrator_state, [0.5])  # the extension's operating point
    k_w, slip, t_final, dt = 1.15, 0.1, 12.0, 5e-4
    sub = round(TS / dt)
    samples = round(t_final / TS)
    ref = pr.simulate(plant.with_parameters(k_w=k_w), ctrl, t_final=t_final, dt=dt, sample_time=TS,
                      disturbance=[pr.Constant(slip)], record_every=sub)
    real_rhs, _ = _unicycle_rhs(k_w, slip)
    # what the plant as written receives in the simulation: the held speed (the state v), w
    assert ref.plant_input_names == list(step.input_names) == ["v", "w"] and ref.names("u")[1] == "w"
    np.testing.assert_array_equal(ref.plant_inputs, np.vstack([ref.x[3], ref.u[1]]))

    x = np.zeros(3)
    step.reset(x[:2])
    real, inputs = np.empty((samples + 1, 3)), np.empty((samples, 2))
    real[0] = x
    for k in range(samples):
        xi = step.integrator_state[0]
        inputs[k] = step.step(x[:2])
        a = step.last_evaluation()["u"]
        assert inputs[k, 1] == a[1] and inputs[k, 0] == pytest.approx(xi + TS / 2 * a[0], rel=1e-14)
        x = _rk4(real_rhs, x, inputs[k], dt, sub)
        real[k + 1] = x
    assert step.time == pytest.approx(t_final, rel=1e-12)
    assert np.ptp(inputs[:, 0]) > 0.1  # the integrator moves the speed
    np.testing.assert_allclose(real.T, ref.x[:3], rtol=0, atol=1e-11)
    np.testing.assert_allclose(inputs.T, ref.plant_inputs[:, :-1], rtol=0, atol=1e-10)
    late = ref.t >= 10.0
    # measured 2026-12-24: 3.687e-4 m
    assert np.hypot(*(ref.output - ref.reference)[:, late]).max() < 1.5e-3


def test_a_delayed_sampled_loop_holds_the_previous_samples_real_inputs(compiled):
    """input_delay of one sample with the integrators in the controller: u_k (the speed's mean,
    the turn rate) reaches the plant as written at t_k+1, as a real loop with a computation delay
    applies it; pr.simulate gives the numpy loop's trajectory to rounding. A delay of half a sample
    against the same loop with the switch mid-sample."""
    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=(1.0, 0.3))
    dt, t_final = 5e-4, 2.0
    sub, samples = round(TS / dt), round(t_final / TS)
    real_rhs, _ = _unicycle_rhs(1.0, 0.0)
    for delay_steps in (sub, 1):
        res = pr.simulate(plant, ctrl, t_final=t_final, dt=dt, sample_time=TS, input_delay=delay_steps * dt,
                          record_every=sub)
        step = ctrl.to_step(TS)
        x = np.zeros(3)
        step.reset(x[:2])
        held, real = np.array([0.5, 0.0]), [x.copy()]  # until u_0 applies: x0's speed, no turn (u = 0)
        for k in range(samples):
            u = step.step(x[:2]).copy()
            x = _rk4(real_rhs, x, held, dt, delay_steps)  # the previous input until the delay is over
            x = _rk4(real_rhs, x, u, dt, sub - delay_steps)
            held = u
            real.append(x.copy())
        np.testing.assert_allclose(np.array(real).T, res.x[:3], rtol=0, atol=1e-11, err_msg=f"delay {delay_steps}")
        assert np.ptp(res.x[0]) > 0.5


def test_the_sampled_loop_s_integrators_are_checked_by_name(compiled):
    """A sampled run of an extension whose integrators are not measured is refused with the call
    that fixes it (the controller must know them); faults on an integrator (no sensor, no actuator
    of its own) and a malformed integrator spec reaching the C++ loop are refused, named."""
    from types import SimpleNamespace

    from pi_robust import _core, faults as F, loop as _loop, systems

    system = systems.unicycle().dynamic_extension(operating_point={"v": 0.5}).system
    unmeasured = SimpleNamespace(system=system, measurement_names=("x", "y"), state_names=("x", "y", "th", "v"),
                                 input_names=("v_d1", "w"))
    with pytest.raises(ValueError, match=r"simulate \(sampled\): the dynamic extension's integrators \['v'\] .* "
                                         r"measured_states=\['v'\]"):
        _loop._integrators(SimpleNamespace(plant=unmeasured, sample_time=TS), np.zeros(4), "")
    assert _loop._integrators(SimpleNamespace(plant=unmeasured, sample_time=None), np.zeros(4), "") is None

    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=(1.0, 0.3))
    with pytest.raises(ValueError, match=r"faults\[0\]: input 0 is a dynamic extension's integrator"):
        pr.simulate(plant, ctrl, t_final=0.1, dt=5e-4, sample_time=TS, faults=[F.ActuatorBias(0, 0.1, 0.05)])
    with pytest.raises(ValueError, match=r"faults\[0\]: measured signal 2 is a dynamic extension's integrator"):
        pr.simulate(plant, ctrl, t_final=0.1, dt=5e-4, sample_time=TS, faults=[F.SensorBias(2, 0.1, 0.05)])
    # the turn rate's actuator is the plant's own: a fault on it runs, and acts
    faulty = pr.simulate(plant, ctrl, t_final=0.1, dt=5e-4, sample_time=TS, faults=[F.ActuatorBias(1, 0.1, 0.05)])
    clean = pr.simulate(plant, ctrl, t_final=0.1, dt=5e-4, sample_time=TS)
    assert abs(faulty.x[2, -1] - clean.x[2, -1]) > 1e-3  # the heading: 0.1 rad/s more for 0.05 s

    loop = _loop.Loop(plant, ctrl, sample_time=TS)
    run = _loop.lower(loop, 0.1, 5e-4)
    xi, states, inputs = run.integrators
    assert (states, inputs, xi.positions) == ([3], [0], [2])

    def core(integrators, sample_every=run.sample_every):
        return _core.simulate(run.plant, run.core, run.disturbance, run.x0, run.z0, 0.1, 5e-4, sample_every,
                              integrators=integrators)

    for spec, match in [((xi, [4], [0]), r"integrator_states must be in \[0, 4\)"),
                        ((xi, [3], [2]), r"integrator_inputs must be -1 or in \[0, 2\)"),
                        ((xi, [3, 2], [0, -1]), r"integrator_states and integrator_inputs must have one entry per "
                                                r"integrator \(1\), got 2 and 2"),
                        ((_core.InputIntegrators(*design.input_integrators([(0, 0)], 3, TS), [2], [0.5]), [3], [0]),
                         "they act on 3 inputs, the model has 2"),
                        ((_core.InputIntegrators(2), [3], [0]),
                         "integrator_states and integrator_inputs must be empty without integrators")]:
        with pytest.raises(ValueError, match=f"integrators: {match}"):
            core(spec)
    with pytest.raises(ValueError, match=r"integrators: the controller's integrators need the sampled mode"):
        core(run.integrators, sample_every=0)
    np.testing.assert_array_equal(core(run.integrators)["x"], pr.simulate(plant, ctrl, t_final=0.1, dt=5e-4,
                                                                           sample_time=TS).x)


def test_a_plant_without_extension_steps_as_its_core_and_bad_measurements_are_refused():
    """The paper's model: no integrators, the step is the C++ step (bit for bit), the same
    measurement names; a wrong length names y; a missing sample is the C++ step's."""
    ctrl = pr.paper_controller("pi")
    step, core = ctrl.to_step(1e-4), ctrl.to_core(1e-4)
    assert step.input_names == ("u1", "u2") and step.measurement_names == ("x1", "x2", "x3")
    res = pr.simulate(pr.ThreeMassChain(), ctrl, t_final=0.01, dt=1e-4)
    assert res.info["extension_integrators"] is None and res.plant_input_names == ["u1", "u2"]
    np.testing.assert_array_equal(res.plant_inputs, res.u)
    assert step.integrator_state.size == 0 and step.A.shape == (0, 0)
    step.reset([0.0, 0.0, 0.0])
    core.reset([0.0, 0.0, 0.0])
    rng = np.random.default_rng(3)
    for _ in range(50):
        y = rng.normal(scale=1e-3, size=3)
        np.testing.assert_array_equal(step.step(y), core.step(y))
    y = np.array([np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(step.step(y), core.step(y))
    assert step.last_evaluation()["status"] & pr.loop.STATUS_BITS["measurement_missing"]
    with pytest.raises(ValueError, match=r"y must have 3 entries \(\['x1', 'x2', 'x3'\]\), got shape \(2,\)"):
        step.step([0.0, 0.0])
    with pytest.raises(ValueError, match="y0 must be finite"):
        step.reset([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="integrators must have 0 entries"):
        step.reset([0.0, 0.0, 0.0], integrators=[1.0])
    with pytest.raises(ValueError, match="sample_time"):
        ctrl.to_step(-1.0)


def test_the_quadrotor_s_step_returns_the_hover_thrust_and_torques(compiled):
    """The extended quadrotor (two integrators in front of the thrust): the step takes X, Y, Z,
    psi and returns (T, tau_x, tau_y, tau_z); at hover on its reference it holds T = m g and no
    torque, and its thrust integrators stay there."""
    plant = compiled["quadrotor"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0,) * 4] * 3 + [(-2.0,) * 2], observer_bandwidth=60.0)
    step = ctrl.to_step(TS)
    assert plant.system.extension_integrators == ((12, 0, 0), (13, 0, 1))  # T, T' (T'' the new input)
    assert step.measurement_names == ("X", "Y", "Z", "psi") and step.input_names == ("T", "tau_x", "tau_y", "tau_z")
    m, g = plant.parameters["m"], plant.parameters["g"]
    np.testing.assert_allclose(step.integrator_state, [m * g, 0.0], rtol=1e-14, atol=0)
    step.reset(np.zeros(4))
    for _ in range(20):
        u = step.step(np.zeros(4))
    np.testing.assert_allclose(u, [m * g, 0.0, 0.0, 0.0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(step.integrator_state, [m * g, 0.0], rtol=1e-12, atol=1e-9)


def test_an_extension_whose_integrators_are_not_measured_is_refused_with_the_call_that_fixes_it():
    """The integrators are the controller's own states: a plant compiled without them among its
    measured states would have the observers estimate what the controller knows. (The check
    to_step makes, on a stand-in for a plant compiled without measured states: another build of
    the unicycle would cost 40 s of the suite.) And to_step's controller must be one."""
    from types import SimpleNamespace

    from pi_robust import systems
    from pi_robust.controller import _extension_measurements

    ext = systems.unicycle().dynamic_extension(operating_point={"v": 0.5})
    assert ext.system.extension_integrators == ((3, 0, 0),)
    assert systems.unicycle().extension_integrators == ()
    plant = SimpleNamespace(system=ext.system, measurement_names=("x", "y"), state_names=("x", "y", "th", "v"))
    with pytest.raises(ValueError, match=r"integrators \['v'\] .* measured_states=\['v'\] \(this one measures "
                                         r"\['x', 'y'\]\)"):
        _extension_measurements(plant)
    measured = SimpleNamespace(system=ext.system, measurement_names=("x", "y", "v"), state_names=plant.state_names)
    assert _extension_measurements(measured) == (((3, 0, 0),), [2])
    with pytest.raises(TypeError, match="controller must be a pi_robust.IoLinearizingController, got SimpleNamespace"):
        pr.SampledStep(SimpleNamespace(_plant=plant), TS)


def test_a_quadrotor_run_starting_at_zero_thrust_is_refused_by_name(compiled):
    """The extension's own singularity (issue 21, item 4): at zero thrust no torque reaches X or
    Y (Gamma's rank drops) and the attitude cannot be read off the chains (the reconstruction
    divides by T). A run starting there is refused before it starts, naming the state. (A run
    whose thrust crosses zero mid-flight: the next test.)"""
    plant = compiled["quadrotor"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0,) * 4] * 3 + [(-2.0,) * 2], observer_bandwidth=60.0)
    x0 = np.array(plant.operating_point, dtype=float)
    x0[12] = 0.0  # T = 0: falling
    with pytest.raises(ValueError, match=r"x0: the state reconstruction fails at the initial state x0 = \[0\.0, "):
        pr.simulate(plant, ctrl, t_final=1.0, dt=1e-3, x0=x0)
    x0[12] = 1e-3 * plant.parameters["m"] * plant.parameters["g"]  # just above: the run starts
    res = pr.simulate(plant, ctrl, t_final=0.05, dt=1e-3, x0=x0)
    assert np.isfinite(res.u).all() and res.t[-1] == pytest.approx(0.05)


@pytest.mark.parametrize("sample_time", [None, 1e-3])
def test_a_quadrotor_whose_thrust_crosses_zero_mid_flight_is_stopped_by_name(compiled, sample_time):
    """det Gamma = c T**2 cos(phi) / cos(theta) keeps its sign through T = 0, and the discrete
    evaluations step over the surface, where Gamma is regular again: a 20 m drop asked in one Z
    step drove T to -16 N with no flag before the law watched the sign of T (a factor of det
    Gamma, ControlAffineSystem.singular_factors). Now the run stops at the crossing, in both loop
    modes, naming the factor and its values, with T within 5 % of m g of zero at the last record
    (sampled: T crosses within a hold); a 1 m drop, whose thrust stays above 3.8 N, runs through."""
    plant = compiled["quadrotor"]
    poles = [(-4.0,) * 4] * 3 + [(-4.0,) * 2]
    mg = plant.parameters["m"] * plant.parameters["g"]
    drop = pr.IoLinearizingController(plant, poles, observer_bandwidth=60.0, reference=(0.0, 0.0, -20.0, 0.0))
    with pytest.raises(pr.SimulationDiverged, match=r"x\^ crossed a surface where it is singular .* factors of det "
                                                     r"Gamma that can vanish, .*: T = 4\.905 -> ") as stop:
        pr.simulate(plant, drop, t_final=1.0, dt=1e-4, sample_time=sample_time)
    thrust = stop.value.result.x[12]
    assert abs(thrust[-1]) < 0.05 * mg and thrust.min() > -0.05 * mg
    assert 0.05 < stop.value.time < 0.1
    assert plant.singular_factor_values(np.array(plant.operating_point)) == pytest.approx([mg, 1.0, 1.0], rel=1e-14)
    # the run's first record: at hover (sampled: the thrust the plant holds over the first sample,
    # the integrator's mean over it, as the descent begins)
    assert plant.singular_factor_values(stop.value.result.x[:, 0]) == pytest.approx(
        [mg, 1.0, 1.0], rel=1e-14 if sample_time is None else 1e-3)
    gentle = pr.IoLinearizingController(plant, poles, observer_bandwidth=60.0, reference=(0.0, 0.0, -1.0, 0.0))
    res = pr.simulate(plant, gentle, t_final=2.0, dt=1e-4, sample_time=sample_time)
    assert res.t[-1] == pytest.approx(2.0) and res.x[12].min() > 3.5 and -1.5 < res.x[2, -1] < -0.5


def test_the_design_file_carries_the_integrators_and_the_cpp_step_replays_python_s(compiled, tmp_path):
    """Issue 21: export_design of the extended unicycle writes the integrators (format version
    5: positions, initial values, A, B, C, D, equal to to_step's), and the C++ program
    examples/generated_cpp/replay_step.cpp -- pi_robust::load_step on the generated model, plant
    measurements in, plant inputs out -- returns what SampledStep returns over a closed-loop run
    of the plant as written (300 samples; the same arithmetic in both, so to 1e-13 relative),
    with the same status bits. A plant that does not measure its integrators cannot be
    exported (the message names export_design)."""
    import subprocess
    from pathlib import Path
    from types import SimpleNamespace

    from pi_robust import codegen, systems

    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=(1.0, 0.3))
    path = ctrl.export_design(tmp_path / "design.txt", TS)
    back = pr.load_design(path)
    step = ctrl.to_step(TS)
    assert back["version"] == 5 < pr.controller.DESIGN_FORMAT_VERSION
    np.testing.assert_array_equal(back["extension_positions"], [2])  # v, after x and y
    np.testing.assert_array_equal(back["extension_initial"], [0.5])
    for key, m in (("a", step.A), ("b", step.B), ("c", step.C), ("d", step.D)):
        np.testing.assert_array_equal(back[f"extension_{key}"], m.ravel())

    # a closed loop of the plant as written, through Python's SampledStep
    real_rhs, _ = _unicycle_rhs(1.0, 0.1)
    x, ys, us, flags = np.zeros(3), [], [], []
    step.reset(x[:2])
    ys.append(x[:2].copy())
    for _ in range(300):
        ys.append(x[:2].copy())
        us.append(step.step(x[:2]))
        flags.append(step.last_evaluation()["status"])
        x = _rk4(real_rhs, x, us[-1], 5e-4, 2)
    assert np.ptp(np.array(us)[:, 0]) > 0.1  # the integrator moves the speed

    system = systems.unicycle().dynamic_extension(operating_point={"v": 0.5}).system
    header = codegen.generate_header(system, measured_states=["v"])
    (tmp_path / "model.hpp").write_text(header + f"\nnamespace example {{ using Model = pi_robust::generated::"
                                                 f"{system.name}; }}\n")
    measurements = tmp_path / "y.txt"
    measurements.write_text("\n".join(" ".join(repr(float(v)) for v in y) for y in ys) + "\n")
    exe = tmp_path / "replay_step"
    source = Path(__file__).resolve().parent.parent / "examples" / "generated_cpp" / "replay_step.cpp"
    subprocess.run([*codegen._compiler(), "-O1", "-std=c++17", "-ffp-contract=off", f"-I{pr.get_include()}",
                    f"-I{codegen.eigen_include()}", f"-I{tmp_path}", str(source), "-o", str(exe)], check=True)
    out = subprocess.run([str(exe), str(path), str(measurements)], check=True, capture_output=True, text=True).stdout
    rows = np.array([[float(v) for v in line.split()] for line in out.splitlines()])
    assert rows.shape == (300, 3)
    np.testing.assert_allclose(rows[:, :2], np.array(us), rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(rows[:, 2], flags)

    unmeasured = SimpleNamespace(system=system, measurement_names=("x", "y"), state_names=("x", "y", "th", "v"))
    fake = object.__new__(pr.IoLinearizingController)
    fake.__dict__.update(ctrl.__dict__, _plant=unmeasured)
    with pytest.raises(ValueError, match=r"export_design: the dynamic extension's integrators \['v'\] .* "
                                         r"measured_states=\['v'\]"):
        fake.export_design(tmp_path / "never.txt", TS)
    assert not (tmp_path / "never.txt").exists()


def test_the_cpp_integrators_refuse_wrong_sizes_by_name():
    """_core.InputIntegrators (what SampledStep and load_step run): the quadrotor's T, T' at
    positions 4 and 5 of six measurements; a v or y of the wrong length, repeated positions and a
    B of the wrong shape are refused, naming them."""
    from pi_robust import _core

    A, B, C, D = design.input_integrators([(0, 0), (0, 1)], 4, TS)
    xi = _core.InputIntegrators(A, B, C, D, [4, 5], [4.905, 0.0])
    np.testing.assert_array_equal(xi.extend(np.arange(4.0)), [0, 1, 2, 3, 4.905, 0])
    with pytest.raises(ValueError, match=r"v must have 4 entries \(the extended inputs\), got 3"):
        xi.advance(np.zeros(3))
    with pytest.raises(ValueError, match="y: 3 plant measurements and 2 integrators make 5 measurements, an "
                                         "integrator sits at position 5"):
        xi.extend(np.zeros(3))
    with pytest.raises(ValueError, match="position 4 is given twice"):
        _core.InputIntegrators(A, B, C, D, [4, 4], [0.0, 0.0])
    with pytest.raises(ValueError, match="B must be 2 x 4, got 1 x 4"):
        _core.InputIntegrators(A, B[:1], C, D, [4, 5], [0.0, 0.0])
