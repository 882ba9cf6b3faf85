"""Issue 12, the rest: the discrete-time current observer form (designed in discrete time), the
computation delay of the sampled loop, and the analysis of both against simulation."""

import numpy as np
import pytest
import scipy.linalg

import pi_robust as pr
from pi_robust import _core, analysis, design
from pi_robust.batch import Scenario, simulate_batch
from test_cpp_handoff import edited  # a design file edited by hand, its checksum line deleted

POLES = [(-10, -10), (-50,) * 4]
PAPER_D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]


def controller(form="current", bw=500.0, observer="pi"):
    return pr.IoLinearizingController(pr.ThreeMassChain(), POLES, observer=observer, observer_form=form,
                                      observer_bandwidth=bw, reference=(0.25, 0.3))


# ---- the discrete design ---------------------------------------------------------------------


@pytest.mark.parametrize("integral", [True, False])
@pytest.mark.parametrize("order, bw, ts", [(1, 10.0, 0.01), (2, 500.0, 1e-3), (4, 500.0, 1e-3), (4, 1500.0, 1e-4)])
def test_current_form_poles_are_the_continuous_ones_mapped_by_exp(order, bw, ts, integral):
    gains = (design.pi_observer_gains if integral else design.luenberger_gains)(order, bandwidth=bw)
    m, phi, gv = design.current_observer(gains, ts, integral=integral)
    n = gains.size
    a = np.eye(n, k=1)
    b = np.zeros(n)
    b[n - 2 if integral else n - 1] = 1.0
    np.testing.assert_allclose(phi, scipy.linalg.expm(a * ts), rtol=1e-12, atol=1e-15)
    aug = scipy.linalg.expm(np.block([[a, b[:, None]], [np.zeros((1, n + 1))]]) * ts)
    np.testing.assert_allclose(gv, aug[:n, n], rtol=1e-12, atol=1e-18)
    c = np.zeros(n)
    c[0] = 1.0
    got = np.sort_complex(np.linalg.eigvals(phi - np.outer(phi @ m, c)))        # prediction error
    got_filtered = np.sort_complex(np.linalg.eigvals((np.eye(n) - np.outer(m, c)) @ phi))
    want = np.sort_complex(np.exp(design.observer_poles(gains, integral=integral) * ts))
    np.testing.assert_allclose(got, want, atol=1e-7)
    np.testing.assert_allclose(got_filtered, want, atol=1e-7)
    # pi_observer_gains(..., sample_time=) is this gain
    fn = design.pi_observer_gains if integral else design.luenberger_gains
    np.testing.assert_array_equal(fn(order, bandwidth=bw, sample_time=ts), m)


def test_discrete_riccati_design_is_scipys_kalman_filter():
    order, ts = 2, 1e-3
    q = np.diag([0.0, 0.0, 1e9])
    m = design.pi_observer_gains(order, Q=q, R=1e-2, sample_time=ts)
    phi = scipy.linalg.expm(np.eye(3, k=1) * ts)
    c = np.array([[1.0, 0.0, 0.0]])
    p = scipy.linalg.solve_discrete_are(phi.T, c.T, q, np.array([[1e-2]]))
    np.testing.assert_allclose(m, (p @ c.T / (c @ p @ c.T + 1e-2)).ravel(), rtol=1e-10)
    # the DARE's residual vanishes and the observer is stable
    k = phi @ p @ c.T / (c @ p @ c.T + 1e-2)
    residual = phi @ p @ phi.T - k @ (c @ p @ c.T + 1e-2) @ k.T + q - p
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(p))
    assert np.max(np.abs(np.linalg.eigvals(phi - np.outer(phi @ m, c[0])))) < 1.0


@pytest.mark.parametrize("bad, match", [(0.0, "sample_time"), (-1e-3, "sample_time"), (float("nan"), "sample_time")])
def test_bad_sample_time_of_the_discrete_design(bad, match):
    with pytest.raises(ValueError, match=match):
        design.pi_observer_gains(2, bandwidth=100.0, sample_time=bad)
    with pytest.raises(ValueError, match=match):
        design.current_observer(design.pi_observer_gains(2, bandwidth=100.0), bad)
    with pytest.raises(ValueError, match=match):
        controller().discretization(bad)


def test_current_observer_refuses_unstable_gains():
    with pytest.raises(ValueError, match="open left half plane"):
        design.current_observer([-1.0, 1.0], 1e-3)


def test_observer_form_is_validated():
    with pytest.raises(ValueError, match="observer_form must be one of"):
        controller(form="tustin")
    with pytest.raises(ValueError, match="observer_form must be one of"):
        controller(form=None)


# ---- the controller's step -------------------------------------------------------------------


def test_step_is_correct_then_compute_then_predict():
    ctrl = controller()
    ts = 1e-3
    core = ctrl.to_core(sample_time=ts)
    assert core.current_form and not controller(form="zoh").to_core(sample_time=ts).current_form
    phi, gv, gy = ctrl.discretization(ts)
    assert not np.any(gy)
    m = ctrl.correction(ts)
    assert ctrl.correction(ts) is m and controller(form="zoh").correction(ts) is None
    plant = pr.ThreeMassChain()
    y = plant.measure(np.zeros(6))
    core.reset(y)
    z = core.observer_state
    blocks = [(0, 3, 0), (3, 5, 2), (8, 3, 1)]  # (offset, dim, measured coordinate): x1, x3, x2
    for k, yk in enumerate([[0.0, 0.0, 0.0], [1e-3, 2e-4, 5e-4], [2e-3, 1e-3, 1.5e-3]]):
        yk = np.array(yk)
        zc = z.copy()
        for off, dim, c in blocks:
            zc[off:off + dim] += m[off:off + dim] * (yk[c] - z[off])
        ev = core.law(yk, zc)  # u_k from the corrected estimate
        u = core.step(yk)
        np.testing.assert_allclose(u, ev["u"], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(core.corrected_state, zc, rtol=1e-12, atol=1e-15)
        w = np.asarray(ev["w"])
        wz = np.concatenate([np.full(3, w[0]), np.full(5, w[1]), np.full(3, w[2])])
        np.testing.assert_allclose(core.observer_state, phi @ zc + gv * wz, rtol=1e-12, atol=1e-12)
        z = core.observer_state


def test_correction_is_checked():
    core = controller().to_core(sample_time=1e-3)
    with pytest.raises(ValueError, match="correction"):
        core.set_correction(np.full(11, np.nan))
    with pytest.raises(ValueError, match="correction"):
        core.set_correction(np.ones(10))
    core.clear_correction()
    assert not core.current_form


# ---- the paper's scenario at Ts = 1 ms -------------------------------------------------------


def test_paper_scenario_at_1ms_meets_a_millimetre_with_the_current_form_only():
    plant = pr.ThreeMassChain()
    res = pr.simulate(plant, controller("current"), t_final=2.0, dt=1e-4, sample_time=1e-3, disturbance=PAPER_D)
    err = res.metrics(settling_time=1.0)["max_abs_tracking_error"]
    assert max(err) < 1e-3 and err[1] > 1e-4  # 8.8e-5 / 4.2e-4 measured
    with pytest.raises(pr.SimulationDiverged):
        pr.simulate(plant, controller("zoh"), t_final=2.0, dt=1e-4, sample_time=1e-3, disturbance=PAPER_D)
    res = pr.simulate(plant, controller("zoh", 200.0), t_final=2.0, dt=1e-4, sample_time=1e-3, disturbance=PAPER_D)
    assert max(res.metrics(settling_time=1.0)["max_abs_tracking_error"]) > 1e-3  # 2.4e-3: the ZOH form's best


# ---- analysis against simulation -------------------------------------------------------------


def _settles(ctrl, ts, delay=None, t_final=6.0):
    """The simulated loop decays: the tracking error of the last second is below a tenth of the
    error in [1, 2] s (and it does not diverge)."""
    plant = pr.ThreeMassChain()
    try:
        res = pr.simulate(plant, ctrl, t_final=t_final, dt=1e-4, sample_time=ts, disturbance=[pr.Constant(5.0), 0, 0],
                          input_delay=delay, record_every=10)
    except pr.SimulationDiverged:
        return False
    err = np.abs(res.output - res.reference)
    late = float(np.max(err[:, res.t > t_final - 1.0]))
    early = float(np.max(err[:, (res.t > 1.0) & (res.t <= 2.0)]))
    return late < 0.1 * early or late < 1e-12


def test_largest_stable_sample_time_of_the_current_form_matches_simulation():
    ctrl = controller()
    ts_max = analysis.max_stable_sample_time(None, ctrl, upper=0.05)
    assert 0.0100 < ts_max < 0.0105  # 10.2 ms, against 0.246 ms for the ZOH form at 500 rad/s
    assert analysis.closed_loop_linearization(None, ctrl, sample_time=0.0100).stable
    assert not analysis.closed_loop_linearization(None, ctrl, sample_time=0.0105).stable
    assert _settles(ctrl, 0.0100)
    assert not _settles(ctrl, 0.0105)


def test_delay_model_matches_simulation_on_both_sides():
    ctrl = controller()
    ts = 8e-3
    assert analysis.closed_loop_linearization(None, ctrl, sample_time=ts, input_delay=2e-4).stable  # rho 0.994
    assert not analysis.closed_loop_linearization(None, ctrl, sample_time=ts, input_delay=4e-4).stable  # 1.18
    assert _settles(ctrl, ts, 2e-4, t_final=8.0)
    assert not _settles(ctrl, ts, 4e-4, t_final=8.0)


def test_current_form_analysis_refuses_luenberger():
    with pytest.raises(ValueError, match="current observer form covers PI-observers"):
        analysis.closed_loop_linearization(None, controller(observer="luenberger"), sample_time=1e-3)


# ---- the computation delay in the loop -------------------------------------------------------


def test_one_sample_delay_holds_zero_input_over_the_first_sample():
    plant = pr.ThreeMassChain()
    ts = 1e-3
    res = pr.simulate(plant, controller(), t_final=0.01, dt=1e-4, sample_time=ts, disturbance=PAPER_D, input_delay=ts)
    t, x = pr.simulate_open_loop(plant, t_final=ts, dt=1e-4, disturbance=PAPER_D)
    np.testing.assert_array_equal(res.x[:, : t.size], x)  # u_0 acts from t_1
    undelayed = pr.simulate(plant, controller(), t_final=0.01, dt=1e-4, sample_time=ts, disturbance=PAPER_D)
    assert np.max(np.abs(undelayed.x[:, 10] - x[:, -1])) > 1e-3
    assert res.info["input_delay"] == ts and undelayed.info["input_delay"] == 0.0


def test_zero_delay_is_the_undelayed_loop_bit_for_bit():
    plant = pr.ThreeMassChain()
    kw = dict(t_final=0.1, dt=1e-4, sample_time=2e-4, disturbance=PAPER_D)
    a = pr.simulate(plant, controller("zoh"), **kw)
    b = pr.simulate(plant, controller("zoh"), input_delay=0.0, **kw)
    for f in ("x", "u", "z", "d_hat"):
        assert np.array_equal(getattr(a, f), getattr(b, f))


@pytest.mark.parametrize("kw, match", [
    (dict(sample_time=1e-3, input_delay=-1e-4), "input_delay"),
    (dict(sample_time=1e-3, input_delay=2e-3), "input_delay must be between 0 and one sample"),
    (dict(sample_time=1e-3, input_delay=1.5e-4), "input_delay"),
    (dict(input_delay=1e-4), "input_delay.*needs the sampled mode"),
    (dict(sample_time=1e-3, input_delay=float("nan")), "input_delay"),
])
def test_bad_input_delay(kw, match):
    with pytest.raises(ValueError, match=match):
        pr.simulate(pr.ThreeMassChain(), controller(), t_final=0.01, dt=1e-4, disturbance=PAPER_D, **kw)


def test_batch_scenarios_carry_the_delay():
    plant = pr.ThreeMassChain()
    ctrl = controller()
    runs = [Scenario(plant, ctrl, disturbance=PAPER_D, sample_time=1e-3, input_delay=d) for d in (None, 1e-3)]
    out = simulate_batch(runs, t_final=0.5, dt=1e-4, settling_time=0.25, threads=1)
    rows = np.column_stack([out.table["max_abs_tracking_error_x1"], out.table["max_abs_tracking_error_x3"]])
    assert not np.array_equal(rows[0], rows[1])
    for s, row in zip(runs, rows):
        res = pr.simulate(plant, ctrl, t_final=0.5, dt=1e-4, sample_time=1e-3, disturbance=PAPER_D,
                          input_delay=s.input_delay)
        np.testing.assert_allclose(row, res.metrics(settling_time=0.25)["max_abs_tracking_error"], rtol=1e-12)
    with pytest.raises(ValueError, match="input_delay.*needs the sampled mode"):
        Scenario(plant, ctrl, input_delay=1e-4)
    with pytest.raises(ValueError, match="input_delay"):
        simulate_batch([Scenario(plant, ctrl, sample_time=1e-3, input_delay=1.5e-4)], t_final=0.1, dt=1e-4)


# ---- the design file -------------------------------------------------------------------------


def test_design_file_carries_the_form_and_its_gain(tmp_path):
    ctrl = controller()
    path = ctrl.export_design(tmp_path / "d.txt", sample_time=1e-3)  # the current form is stable there
    back = pr.load_design(path)
    # a design without a monitor notch stage keeps version 3 (4, the newest, only with one)
    assert back["version"] == 3 < pr.controller.DESIGN_FORMAT_VERSION and back["observer_form"] == "current"
    np.testing.assert_array_equal(back["correction"], ctrl.correction(1e-3))
    plant = pr.ThreeMassChain()
    loaded = _core.ThreeMassChainPIController.load_design(str(path), plant._core)
    assert loaded.current_form
    np.testing.assert_array_equal(loaded.correction, ctrl.correction(1e-3))
    ours = ctrl.to_core(sample_time=1e-3)
    y = np.array([1e-3, 2e-3, 3e-4])
    loaded.reset(np.zeros(3))
    ours.reset(np.zeros(3))
    np.testing.assert_array_equal(loaded.step(y), ours.step(y))
    zoh = tmp_path / "zoh.txt"
    with pytest.warns(RuntimeWarning, match=r"is unstable \(spectral radius 1.12222 > 1\)"):
        controller("zoh").export_design(zoh, sample_time=1e-3)  # the ZOH form is not; written all the same
    assert pr.load_design(zoh)["observer_form"] == "zoh" and "correction" not in pr.load_design(zoh)
    assert not _core.ThreeMassChainPIController.load_design(str(zoh), plant._core).current_form
    bad = tmp_path / "bad.txt"
    bad.write_text(edited(path.read_text(), "observer_form current", "observer_form zoh"))
    with pytest.raises(ValueError, match="correction"):
        _core.ThreeMassChainPIController.load_design(str(bad), plant._core)


# ---- the general class: the current form keeps the integrated zero dynamics ------------------


def test_current_form_on_a_model_with_integrated_zero_dynamics():
    """The quadruple tank (zero dynamics h3, h4 integrated by the controller over each sample):
    the current form tracks as well as the ZOH form there, and its step leaves the zero-dynamics
    coordinates to the RK4 of observer_update (the correction touches only the bank)."""
    from pi_robust import systems

    plant = systems.quadruple_tank().compile(quiet=True)
    assert plant.zero_coordinates == ("h3", "h4")
    true_plant = plant.with_parameters(a1=0.071 * 1.1)
    y0 = plant.output(plant.default_state)
    errors = {}
    for form in ("zoh", "current"):
        ctrl = pr.IoLinearizingController(plant, [(-0.05,), (-0.05,)], observer_form=form, observer_bandwidth=0.5,
                                          reference=tuple(np.asarray(y0) + 1.0), reference_shaper=0.1)
        res = pr.simulate(true_plant, ctrl, t_final=600.0, dt=0.01, sample_time=0.1, record_every=100,
                          disturbance=[pr.Constant(2.0), pr.Constant(-1.5)])
        errors[form] = max(res.metrics(settling_time=300.0)["max_abs_tracking_error"])
        if form == "current":
            core = ctrl.to_core(sample_time=0.1)
            y = plant.measure(plant.default_state)
            core.reset(y)
            z0 = core.observer_state
            core.step(y + 0.01)
            nb = core.correction.size
            assert nb == core.observer_state.size - 2
            np.testing.assert_array_equal(core.corrected_state[nb:], z0[nb:])  # zeta not corrected
            assert not np.array_equal(core.observer_state[nb:], z0[nb:])     # but integrated
    assert errors["current"] < 1e-4 and errors["zoh"] < 1e-4, errors


def test_analyze_command_takes_the_form(capsys):
    assert analysis.main_analyze(["--observer-form", "current", "--sample-time", "1e-3"]) == 0
    out = capsys.readouterr().out
    assert "observer_form='current'" in out and "largest stable sample time (current-form observers): 10.2" in out
