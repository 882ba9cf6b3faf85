"""pi_robust.analysis: the linearized closed loop against an independent linear model, and its
stability boundaries (sample time, model parameters) against nonlinear simulation, on both sides
of each boundary, for the paper's system and the damped two-mass example."""

import numpy as np
import pytest
import scipy.linalg

import pi_robust as pr
from pi_robust import analysis
from pi_robust.examples import paper_disturbance


# ---- helpers ----------------------------------------------------------------------------------

def paper(bw=500.0, **kw):
    return pr.paper_controller(observer_bandwidth=bw, **kw)


def local_verdict(plant, ctrl, *, sample_time=None, t_final=8.0, dt=1e-4, kick=1e-3):
    """Simulate the nonlinear loop from its equilibrium with every measured displacement
    displaced by `kick` (the observers start at rest there, as simulate does) and classify:
    "stable" if the deviation from the equilibrium over the last second is below kick / 10,
    "unstable" if the run diverges or the deviation ends above 10 kick, else "undecided"."""
    lin = analysis.closed_loop_linearization(plant, ctrl, sample_time=sample_time)
    x_eq = lin.operating_point[: plant.n_states]
    x0 = x_eq.copy()
    x0[: plant.n_measurements] += kick
    t_final = round(t_final / dt) * dt
    try:
        res = pr.simulate(plant, ctrl, t_final=t_final, dt=dt, sample_time=sample_time, x0=x0,
                          record_every=max(1, int(round(1e-3 / dt))))
    except pr.SimulationDiverged:
        return "unstable"
    dev = np.abs(res.x - x_eq[:, None]).max(axis=0)[res.t >= t_final - 1.0].max()
    return "stable" if dev < kick / 10 else "unstable" if dev > 10 * kick else "undecided"


def paper_run(plant, ctrl, **kw):
    """The paper's scenario (from rest, d1 = 5, d2 = 10 sin 5t, d3 = 20 sin 10t) over 4 s: max
    tracking error after 1 s, or None when it diverges."""
    try:
        res = pr.simulate(plant, ctrl, t_final=4.0, dt=kw.pop("dt", 1e-4), disturbance=paper_disturbance(),
                          record_every=10, **kw)
    except pr.SimulationDiverged:
        return None
    return float(np.abs(res.tracking_error[:, res.t >= 1.0]).max())


def chain_linear_loop(ctrl, m, k, gain=(1.0, 1.0)):
    """The paper's loop for a linear chain (kp = 0) built independently in numpy from the design's
    gains: plant x' = A x + B diag(gain) u; alpha = [c1 A0^2 x^, c3 A0^4 x^], Gamma = [c1 A0 B0;
    c3 A0^3 B0] of the nominal model (A0, B0); observers z' = (A_e - L C_e) z + B_e w + L y in the
    layout chain x1, chain x3, extra x2 (eq. 28-30). Returns (field, A_p, B_p, law, observer) as
    linear functions of (x, z); everything affine, so Jacobians are exact by unit vectors."""
    m0, k0 = ctrl.plant.m, ctrl.plant.k

    def plant_mats(m_, k_):
        kq = np.array([[-2 * k_, k_, 0], [k_, -2 * k_, k_], [0, k_, -k_]]) / m_
        a = np.block([[np.zeros((3, 3)), np.eye(3)], [kq, np.zeros((3, 3))]])
        b = np.vstack([np.zeros((3, 2)), np.array([[1, 0], [0, 1], [0, 0]]) / m_])
        return a, b

    a_true, b_true = plant_mats(m, k)
    b_true = b_true * np.asarray(gain)
    a0, b0 = plant_mats(m0, k0)
    c1, c3 = np.eye(6)[0], np.eye(6)[2]
    gam = np.array([c1 @ a0 @ b0, c3 @ np.linalg.matrix_power(a0, 3) @ b0])
    k1, k2 = ctrl.feedback_gains
    ref = ctrl.reference
    layout = [(0, 2, 0), (3, 4, 2), (8, 2, 1)]  # (offset, order, coordinate)
    gains = ctrl.observer_gains

    def law(x, z):
        y = x[:3]
        x_hat = np.concatenate([y, [z[1], z[9], z[4]]])
        v1 = -k1[0] * (y[0] - ref[0]) - k1[1] * z[1] - z[2]
        v2 = -k2[0] * (y[2] - ref[1]) - k2[1:] @ z[4:7] - z[7]
        alpha = np.array([c1 @ a0 @ a0 @ x_hat, c3 @ np.linalg.matrix_power(a0, 4) @ x_hat])
        u = np.linalg.solve(gam, np.array([v1, v2]) - alpha)
        w = np.array([v1, v2, (a0 @ x_hat + b0 @ u)[4]])
        return u, w

    def observer(z, w, y):
        dz = np.zeros(11)
        for kk, ((off, r, c), g) in enumerate(zip(layout, gains)):
            n = r + 1
            f = np.eye(n, k=1)
            f[:, 0] -= g
            dz[off:off + n] = f @ z[off:off + n] + g * y[c]
            dz[off + r - 1] += w[kk]
        return dz

    def field(v):
        x, z = v[:6], v[6:]
        u, w = law(x, z)
        return np.concatenate([a_true @ x + b_true @ u, observer(z, w, x[:3])])

    return field, a_true, b_true, law, observer


def linear_matrix(fun, n):
    f0 = fun(np.zeros(n))
    return np.column_stack([fun(e) - f0 for e in np.eye(n)])


def rows_close(a, b, rtol):
    """Entrywise |a - b| <= rtol * (the largest entry of b's row): finite differences err by a
    fraction of the largest term of each row."""
    scale = np.abs(b).max(axis=1, keepdims=True)
    return np.all(np.abs(a - b) <= rtol * scale)


# ---- the linearization itself ----------------------------------------------------------------

def test_equilibrium_of_the_paper_loop_under_a_constant_disturbance():
    ctrl = paper()
    lin = analysis.closed_loop_linearization(None, ctrl, disturbance=(5.0, 0.0, 0.0))
    x, z = lin.operating_point[:6], lin.operating_point[6:]
    names = dict(zip(lin.state_names, lin.operating_point))
    # outputs at their references, at rest; the x1 PI-observer's lumped input is d1 / m (eq. 24)
    np.testing.assert_allclose(x[[0, 2]], ctrl.reference, atol=1e-12)
    np.testing.assert_allclose(x[3:], 0, atol=1e-10)
    assert names["eta[x1]^"] == pytest.approx(5.0 / 0.5, rel=1e-9)
    assert lin.state_names[:8] == ("x1", "x2", "x3", "x1'", "x2'", "x3'", "x1^", "x1'^")
    np.testing.assert_allclose(ctrl.plant.dynamics(x, lin.input, [5, 0, 0]), 0, atol=1e-9)
    assert lin.stable and lin.spectral_radius is None and np.all(np.isfinite(lin.eigenvalues))
    # the feedback poles (s + 10)^2 survive the coupling almost exactly
    assert lin.spectral_abscissa == pytest.approx(-10.0, abs=1e-3)


@pytest.mark.parametrize("m, k, gain", [(0.5, 217.0, (1.0, 1.0)), (0.45, 240.0, (0.8, 1.2))])
def test_continuous_linearization_equals_an_independent_linear_model(m, k, gain):
    """For kp = 0 the loop is linear: the analysis (finite differences of the C++ law and model,
    observer structure from the gains) reproduces a loop written from the equations in numpy."""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(kp=0.0), [(-10, -10), (-50,) * 4],
                                      observer_bandwidth=500.0, reference=(0.25, 0.3))
    lin = analysis.closed_loop_linearization(pr.ThreeMassChain(m=m, k=k, kp=0.0), ctrl, input_gain=gain)
    field, *_ = chain_linear_loop(ctrl, m, k, gain)
    ref = linear_matrix(field, 17)
    assert rows_close(lin.A, ref, 1e-8)
    eig = np.linalg.eigvals(ref)
    assert lin.spectral_abscissa == pytest.approx(eig.real.max(), rel=1e-6)
    np.testing.assert_allclose(field(lin.operating_point), 0, atol=1e-6 * np.abs(ref).max())


def test_sampled_linearization_equals_an_independent_zoh_model():
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(kp=0.0), [(-10, -10), (-50,) * 4],
                                      observer_bandwidth=500.0, reference=(0.25, 0.3))
    ts = 2e-4
    lin = analysis.closed_loop_linearization(pr.ThreeMassChain(m=0.45, kp=0.0), ctrl, sample_time=ts)
    _, a_p, b_p, law, observer = chain_linear_loop(ctrl, 0.45, 217.0)
    # the plant under ZOH, the observers' exact ZOH with w and y held (one expm each)
    e = scipy.linalg.expm(np.block([[a_p, b_p], [np.zeros((2, 8))]]) * ts)
    phi, gam = e[:6, :6], e[:6, 6:]
    f_obs = linear_matrix(lambda z: observer(z, np.zeros(3), np.zeros(3)), 11)
    g_w = linear_matrix(lambda w: observer(np.zeros(11), w, np.zeros(3)), 3)
    g_y = linear_matrix(lambda y: observer(np.zeros(11), np.zeros(3), y), 3)
    eo = scipy.linalg.expm(np.block([[f_obs, g_w, g_y], [np.zeros((6, 17))]]) * ts)
    phi_o, gw_d, gy_d = eo[:11, :11], eo[:11, 11:14], eo[:11, 14:]
    lu = linear_matrix(lambda v: law(v[:6], v[6:])[0], 17)
    lw = linear_matrix(lambda v: law(v[:6], v[6:])[1], 17)
    top = np.hstack([phi, np.zeros((6, 11))]) + gam @ lu
    bottom = np.hstack([gy_d, np.zeros((11, 3)), phi_o]) + gw_d @ lw
    ref = np.vstack([top, bottom])
    assert rows_close(lin.A, ref, 1e-8)
    assert lin.spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(ref)).max(), abs=1e-8)


def test_input_delay_of_one_sample_and_of_none():
    """tau = Ts is a one-sample delay: x_{k+1} = Phi x_k + Gamma u_{k-1}; tau -> 0 adds only
    eigenvalues at zero to the delay-free loop."""
    ctrl, ts = paper(), 1e-4
    free = analysis.closed_loop_linearization(None, ctrl, sample_time=ts)
    a_p, b_p = free.plant_matrices
    e = scipy.linalg.expm(np.block([[a_p, b_p], [np.zeros((2, 8))]]) * ts)
    phi, gam = e[:6, :6], e[:6, 6:]
    c = free.controller_jacobian  # rows (u_k, z_{k+1}), columns (x_k, z_k)
    one_sample = np.block([[phi, np.zeros((6, 11)), gam], [c[2:], np.zeros((11, 2))], [c[:2], np.zeros((2, 2))]])
    full = analysis.closed_loop_linearization(None, ctrl, sample_time=ts, input_delay=ts)
    assert full.state_names[-2:] == ("u1[k-1]", "u2[k-1]") and full.input_delay == ts
    assert rows_close(full.A, one_sample, 1e-12)
    tiny = analysis.closed_loop_linearization(None, ctrl, sample_time=ts, input_delay=1e-9 * ts)
    assert tiny.spectral_radius == pytest.approx(free.spectral_radius, abs=1e-6)
    half = analysis.closed_loop_linearization(None, ctrl, sample_time=ts, input_delay=0.5 * ts)
    assert free.spectral_radius < half.spectral_radius < full.spectral_radius
    # the mode that goes unstable at the sample-time limit is slow (about 20 rad/s: the sampled
    # observer-law loop, not the plant), so a computation delay of up to 0.1 ms barely moves it
    limit = analysis.max_stable_sample_time(None, ctrl)
    crit = analysis.closed_loop_linearization(None, ctrl, sample_time=limit).eigenvalues
    crit = crit[np.argmax(np.abs(crit))]
    assert 10 < abs(np.angle(crit)) / limit < 40
    assert analysis.max_stable_sample_time(None, ctrl, input_delay=1e-4) == pytest.approx(limit, rel=2e-3)


# ---- boundaries against simulation: the paper's system ---------------------------------------

@pytest.mark.parametrize("bw, low, high", [(500.0, 2.2e-4, 2.8e-4), (300.0, 6.0e-4, 8.0e-4)])
def test_max_stable_sample_time_agrees_with_simulation(bw, low, high):
    ctrl = paper(bw)
    ts = analysis.max_stable_sample_time(None, ctrl, rtol=1e-3)
    assert low < ts < high
    assert analysis.closed_loop_linearization(None, ctrl, sample_time=ts).stable
    assert not analysis.closed_loop_linearization(None, ctrl, sample_time=ts * 1.002).stable
    plant = pr.ThreeMassChain()
    for factor, expected in ((0.95, "stable"), (1.05, "unstable")):
        sample = round(ts * factor, 6)  # whole microseconds, 10 RK4 steps per sample
        assert local_verdict(plant, ctrl, sample_time=sample, dt=sample / 10, t_final=6.0) == expected, factor


def test_mass_interval_agrees_with_the_issue_and_simulation():
    ctrl = paper()
    iv = analysis.stability_interval(ctrl, "m")
    assert 0.415 < iv.low < 0.42 and 0.7 < iv.high < 0.8
    assert iv.low_reason == iv.high_reason == "unstable" and iv.sample_time is None and 0.5 in iv
    # the issue's runs: the paper's scenario tracks at m = 0.42 and diverges at m = 0.415
    assert paper_run(pr.ThreeMassChain(m=0.42), ctrl) < 1e-3
    assert paper_run(pr.ThreeMassChain(m=0.415), ctrl) is None
    for m, expected in ((iv.low * 0.97, "unstable"), (iv.low * 1.03, "stable"),
                        (iv.high * 0.97, "stable"), (iv.high * 1.03, "unstable")):
        assert local_verdict(pr.ThreeMassChain(m=m), ctrl) == expected, m


def test_stiffness_interval_agrees_with_simulation():
    ctrl = paper()
    iv = analysis.stability_interval(ctrl, "k", rtol=1e-3)
    assert 50 < iv.low < 217 < iv.high < 400
    for k, expected in ((iv.low * 0.97, "unstable"), (iv.low * 1.03, "stable"),
                        (iv.high * 0.97, "stable"), (iv.high * 1.03, "unstable")):
        assert local_verdict(pr.ThreeMassChain(k=k), ctrl) == expected, k


def test_sampled_interval_differs_from_the_continuous_one_as_simulation_does():
    """At Ts = 0.2 ms the lighter end moves in and the heavier end out: a plant of m = 0.82 is
    unstable in continuous time and stable sampled, in the analysis and in simulation."""
    ctrl = paper()
    cont = analysis.stability_interval(ctrl, "m", scan=6)
    sampled = analysis.stability_interval(ctrl, "m", sample_time=2e-4, scan=6)
    assert sampled.sample_time == 2e-4
    assert cont.low < sampled.low < 0.5 < cont.high < 0.82 < sampled.high
    plant = pr.ThreeMassChain(m=0.82)
    assert local_verdict(plant, ctrl, t_final=4.0) == "unstable"
    assert local_verdict(plant, ctrl, sample_time=2e-4, dt=2e-5, t_final=4.0) == "stable"


def test_input_gain_intervals_agree_with_an_independent_linear_model():
    """Input-gain mismatch cannot be simulated; for the linear chain (kp = 0) the numpy loop of
    chain_linear_loop decides stability independently on both sides of every finite end."""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(kp=0.0), [(-10, -10), (-50,) * 4],
                                      observer_bandwidth=500.0, reference=(0.25, 0.3))
    ends = 0
    for j in (0, 1):
        iv = analysis.stability_interval(ctrl, ("input_gain", j), rtol=1e-4)
        assert iv.nominal == 1.0 and iv.low < 1.0 < iv.high
        for value, reason, inside, outside in ((iv.low, iv.low_reason, 1.01, 0.99), (iv.high, iv.high_reason, 0.99, 1.01)):
            if reason == "bracket":
                continue
            ends += 1
            for factor, stable in ((inside, True), (outside, False)):
                gain = np.ones(2)
                gain[j] = value * factor
                field, *_ = chain_linear_loop(ctrl, 0.5, 217.0, gain)
                assert (np.linalg.eigvals(linear_matrix(field, 17)).real.max() < 0) == stable, (j, value, factor)
    assert ends >= 3  # u2 bounded on both sides, u1 above


# ---- an example system: the damped two-mass (r = 2 < n = 4) ----------------------------------

@pytest.fixture(scope="module")
def two_mass():
    from pi_robust import systems

    plant = systems.damped_two_mass().compile()
    ctrl = pr.IoLinearizingController(plant, [(-8, -8)], observer_bandwidth=120.0, reference=(0.2,))
    return plant, ctrl


def test_two_mass_eigenvalues_hold_the_design_and_the_zero_dynamics(two_mass):
    plant, ctrl = two_mass
    lin = analysis.closed_loop_linearization(plant, ctrl, disturbance=(3.0, 0.0))
    np.testing.assert_allclose(lin.operating_point[:4], [0.2, 0.2, 0, 0], atol=1e-10)
    eig = lin.eigenvalues

    def has(p, tol):
        return np.min(np.abs(eig - p)) < tol

    # with the exact model: feedback (s + 8)^2, the internal dynamics m2 s^2 + c s + k (eq. 8),
    # and the x1 observer's poles on the 120 rad/s circle
    roots = np.roots([plant.parameters["m2"], plant.parameters["c"], plant.parameters["k"]])
    assert has(-8.0, 1e-3) and all(has(r, 1e-6) for r in roots)
    assert all(has(p, 1e-6) for p in ctrl.observer_poles()[0])


def test_two_mass_boundaries_agree_with_simulation(two_mass):
    plant, ctrl = two_mass
    iv = analysis.stability_interval(ctrl, "m1", rtol=1e-3)
    assert 0.1 < iv.low < 1.0 < iv.high
    for m1, expected in ((iv.low * 0.95, "unstable"), (iv.low * 1.05, "stable")):
        assert local_verdict(plant.with_parameters(m1=m1), ctrl, t_final=6.0) == expected, m1
    # the damper: with x1 held, mass 2 obeys m2 s^2 + c s + k, so the loop is stable down to
    # (about) c = 0 -- the coupling through the x1 loop moves the end slightly below zero
    c_iv = analysis.stability_interval(ctrl, "c", bracket=(-1.0, 10.0), scan=8)
    assert -0.2 < c_iv.low < 0.0 and c_iv.high_reason == "bracket"
    ts = analysis.max_stable_sample_time(plant, ctrl)
    assert 1e-3 < ts < 5e-2
    for factor, expected in ((0.9, "stable"), (1.1, "unstable")):
        sample = round(ts * factor, 5)
        assert local_verdict(plant, ctrl, sample_time=sample, dt=sample / 20, t_final=10.0) == expected, factor


# ---- the report and the command ---------------------------------------------------------------

def test_design_report_of_the_paper_design(capsys):
    ctrl = paper()
    rep = analysis.design_report(ctrl)
    assert rep.max_sample_time == pytest.approx(analysis.max_stable_sample_time(None, ctrl), rel=1e-12)
    names = [iv.parameter for iv in rep.intervals]
    assert names == ["m", "k", "kp", ("input_gain", 0), ("input_gain", 1)]
    m_iv = rep.intervals[0]
    assert 0.415 < m_iv.low < 0.42
    # Gamma = diag(1/m, (k + 3 kp (x2 - x3)^2) / m^2): its condition number is at least 868 / 2
    assert rep.max_condition >= 434.0
    text = str(rep)
    for piece in ("feedback poles", "observer poles", "largest stable sample time",
                  "input gain of u2", "condition number of Gamma", "chain observer on x3", "local: the loop linearized"):
        assert piece in text, piece
    # the interval table: parameter, nominal, low, why, high, why
    row = next(line.split() for line in text.splitlines() if line.split()[:1] == ["m"])
    assert row[1] == "0.5" and float(row[2]) == pytest.approx(m_iv.low, rel=1e-5) and row[3] == "unstable"
    assert float(row[4]) == pytest.approx(m_iv.high, rel=1e-5) and row[5] == "unstable"
    assert not rep.scenario_intervals and "scenario:" not in text
    assert analysis.main_analyze(["--no-scenario"]) == 0
    out = capsys.readouterr().out
    assert "largest stable sample time (ZOH observers): 0.24" in out
    # the equilibrium's disturbance is said on the operating-point line it explains
    assert "operating point (the equilibrium under the constant disturbance d = (5, 0, 0)): x1 = 0.25" in out
    assert analysis.main_analyze(["--sample-time", "-1"]) == 2
    assert "sample_time must be > 0" in capsys.readouterr().err


def scenario_error(m, ctrl):
    """The paper's 2 s scenario at true mass m, judged as scenario_interval does (independently,
    through simulate at every RK4 step): max tracking error per output after 1 s, None if it
    diverges."""
    try:
        res = pr.simulate(pr.ThreeMassChain(m=m), ctrl, t_final=2.0, dt=1e-4, disturbance=paper_disturbance())
    except pr.SimulationDiverged:
        return None
    return np.abs(res.tracking_error[:, res.t >= 1.0]).max(axis=1)


def test_scenario_interval_ends_where_the_simulated_scenario_stops_holding():
    from pi_robust.batch import Scenario

    ctrl = paper()
    scenario = Scenario(pr.ThreeMassChain(), ctrl, disturbance=paper_disturbance())
    local = analysis.stability_interval(ctrl, "m")
    run = dict(t_final=2.0, dt=1e-4, settling_time=1.0)
    # divergence alone: the issue's runs diverge at m = 0.79 and 0.794, inside the local interval
    div = analysis.scenario_interval(scenario, "m", tolerance=float("inf"), **run)
    assert div.kind == "scenario" and div.low_reason == div.high_reason == "diverged"
    assert div.high < 0.79 < local.high
    for m, holds in ((div.low * 0.99, False), (div.low * 1.01, True), (div.high * 0.99, True),
                     (div.high * 1.01, False)):
        assert (scenario_error(m, ctrl) is not None) == holds, m
    # the default: tracking within 10x the nominal plant's error
    nominal = scenario_error(0.5, ctrl)
    iv = analysis.scenario_interval(scenario, "m", **run)
    assert div.low <= iv.low < 0.5 < iv.high <= div.high
    for m, holds in ((iv.low * 0.99, False), (iv.low * 1.01, True), (iv.high * 0.99, True), (iv.high * 1.01, False)):
        err = scenario_error(m, ctrl)
        assert (err is not None and bool(np.all(err <= 10 * nominal))) == holds, m


def test_scenario_interval_of_an_input_gain_and_bad_input():
    from pi_robust.batch import Scenario

    ctrl = paper()
    scenario = Scenario(pr.ThreeMassChain(), ctrl, disturbance=paper_disturbance())
    iv = analysis.scenario_interval(scenario, ("input_gain", 0), t_final=2.0, dt=1e-4, settling_time=1.0,
                                    tolerance=float("inf"))
    assert iv.label == "input gain of u1" and iv.low < 1.0 < iv.high

    def gain_run(g):  # the same gain as a fault from t = 0, through simulate
        try:
            pr.simulate(pr.ThreeMassChain(), ctrl, t_final=2.0, dt=1e-4, disturbance=paper_disturbance(),
                        faults=[pr.faults.ActuatorGain(0, g, 0.0)], record_every=100)
        except pr.SimulationDiverged:
            return False
        return True

    if iv.high_reason == "diverged":
        assert gain_run(iv.high * 0.99) and not gain_run(iv.high * 1.01)
    else:
        assert iv.high_reason == "bracket" and gain_run(iv.high)
    with pytest.raises(TypeError, match="scenario must be a pi_robust.batch.Scenario"):
        analysis.scenario_interval(ctrl, "m", t_final=2.0, dt=1e-4)
    with pytest.raises(ValueError, match="tolerance must be > 0"):
        analysis.scenario_interval(scenario, "m", t_final=2.0, dt=1e-4, tolerance=0.0)
    with pytest.raises(ValueError, match="already exceeds the tolerance"):
        analysis.scenario_interval(scenario, "m", t_final=2.0, dt=1e-4, settling_time=1.0, tolerance=1e-12)
    with pytest.raises(ValueError, match="diverges at the nominal"):
        analysis.scenario_interval(Scenario(pr.ThreeMassChain(), ctrl, x0=[1e7, 0, 0, 0, 0, 0]), "m",
                                   t_final=0.1, dt=1e-4)
    with pytest.raises(ValueError, match="parameter must be one of"):
        analysis.scenario_interval(scenario, "mass", t_final=2.0, dt=1e-4)


def test_report_and_analyze_show_both_intervals(capsys):
    assert analysis.main_analyze([]) == 0
    out = capsys.readouterr().out
    assert "scenario: the paper's scenario" in out and "tracking error" in out
    local, scenario = [[float(w) for w in line.split()[1:] if w[0].isdigit()]
                       for line in out.splitlines() if line.split()[:1] == ["m"]]
    assert local[0] == scenario[0] == 0.5  # nominal, low, high
    assert 0.78 < scenario[2] < 0.79 < local[2]  # the scenario's upper end lies inside the local one


def test_sampled_report_mentions_its_sample_time():
    rep = analysis.design_report(paper(), sample_time=1e-4)
    assert rep.linearization.discrete and rep.sample_time == 1e-4
    assert "sampled loop at Ts = 0.0001 s" in str(rep)


# ---- bad input --------------------------------------------------------------------------------

def test_bad_input_is_refused_naming_it():
    ctrl = paper()
    with pytest.raises(ValueError, match="sample_time must be > 0"):
        analysis.closed_loop_linearization(None, ctrl, sample_time=0.0)
    with pytest.raises(ValueError, match="sample_time must be > 0"):
        analysis.stability_interval(ctrl, "m", sample_time=-1e-4)
    with pytest.raises(ValueError, match=r"operating_point must hold the plant state \(6 entries"):
        analysis.closed_loop_linearization(None, ctrl, operating_point=np.zeros(5))
    with pytest.raises(ValueError, match="no equilibrium of the closed loop at operating_point"):
        analysis.closed_loop_linearization(None, ctrl, operating_point=[0.1, 0.3, 0.3, 0, 0, 0])
    with pytest.raises(ValueError, match=r"parameter must be one of the model's parameters \['k', 'kp', 'm'\]"):
        analysis.stability_interval(ctrl, "mass")
    with pytest.raises(ValueError, match=r"0 <= j < 2"):
        analysis.stability_interval(ctrl, ("input_gain", 2))
    with pytest.raises(ValueError, match="input_delay must satisfy 0 <= input_delay <= sample_time"):
        analysis.closed_loop_linearization(None, ctrl, sample_time=1e-4, input_delay=2e-4)
    with pytest.raises(ValueError, match="input_delay .* needs the sampled-data loop"):
        analysis.closed_loop_linearization(None, ctrl, input_delay=1e-4)
    with pytest.raises(ValueError, match="bracket must satisfy low < nominal"):
        analysis.stability_interval(ctrl, "m", bracket=(0.6, 1.0))
    with pytest.raises(ValueError, match="stable up to upper"):
        analysis.max_stable_sample_time(None, ctrl, upper=1e-4)
    with pytest.raises(ValueError, match="constant reference"):
        analysis.closed_loop_linearization(None, paper(reference=[pr.Sine(0.1, 2.0), 0.3]))
    with pytest.raises(TypeError, match=r"disturbance\[1\] must be a constant"):
        analysis.closed_loop_linearization(None, ctrl, disturbance=[5.0, pr.Sine(10, 5), 0.0])
    with pytest.raises(ValueError, match="disturbance must hold 3 values"):
        analysis.closed_loop_linearization(None, ctrl, disturbance=[5.0])
    with pytest.raises(TypeError, match="plant must be the same model"):
        analysis.closed_loop_linearization(object(), ctrl)


def test_an_unstable_nominal_loop_has_no_interval():
    ctrl = paper()
    with pytest.raises(ValueError, match="unstable at the nominal 'm' = 0.4"):
        analysis.stability_interval(ctrl, "m", plant=pr.ThreeMassChain(m=0.4))
    lin = analysis.closed_loop_linearization(pr.ThreeMassChain(m=0.4), ctrl)
    assert not lin.stable and lin.spectral_abscissa > 0 and np.all(np.isfinite(lin.eigenvalues))


def test_with_parameter_handles_both_model_kinds(two_mass):
    plant, _ = two_mass
    assert analysis._with_parameter(pr.ThreeMassChain(), "k", 250.0) == pr.ThreeMassChain(k=250.0)
    assert analysis._with_parameter(plant, "c", 1.5).parameters["c"] == 1.5
    with pytest.raises(ValueError, match=r"one of the model's parameters \['c', 'k', 'k1', 'kp', 'm1', 'm2'\]"):
        analysis._with_parameter(plant, "stiffness", 1.0)


# ---- the figures script --------------------------------------------------------------------------

def test_analysis_figures_script_runs_and_its_points_agree(tmp_path):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "examples" / "analysis_figures.py"
    module = runpy.run_path(str(script), run_name="example")
    out = module["main"](tmp_path / "figs", n_sample_times=3, n_bandwidths=2, n_masses=4, t_final=2.0)
    for name, (path, _) in out.items():
        assert path.name == f"{name}.png" and path.stat().st_size > 10_000
    _, ts_data = out["tracking_vs_sample_time"]
    assert set(ts_data) == {(f, bw) for f in ("zoh", "current") for bw in (300.0, 500.0)}
    # the current form stays stable to a far longer sample time than the ZOH form
    assert ts_data[("current", 500.0)]["ts_max"] > 20 * ts_data[("zoh", 500.0)]["ts_max"]
    for (_form, bw), d in ts_data.items():
        # grid 0.1, 0.36, 1.3 times the predicted limit: tracks well below it, diverges beyond
        assert np.isfinite(d["errors"][:2]).all() and d["errors"][0] < 2 * d["continuous"]
        assert not np.isfinite(d["errors"][-1])
    _, region = out["stable_region"]
    for m, bw, tracks in region["points"]:
        k = list(region["bandwidths"]).index(bw)
        low, high = region["low"][k], region["high"][k]
        if m < 0.95 * low or m > 1.05 * high:
            assert not tracks, (m, bw)
    assert any(tracks for *_, tracks in region["points"])


# ---------------------------------------------------------------------------
# A loop with no equilibrium: the design's linear part (issue 21)

def test_the_linear_part_is_the_equilibrium_analysis_at_the_quadrotor_s_hover(compiled):
    """At an equilibrium of an exactly linearized loop, the sampled chains with v held
    (chain_linearization) and the full loop under a zero-order hold of u have the same spectral
    radius (measured 1e-13 apart at 1 ms) and the same largest stable sample time (0.894 ms, ZOH
    PI-observers at 60 rad/s, poles at -3): the quadrotor at hover has one, and both analyses run."""
    plant = compiled["quadrotor"]
    ctrl = pr.IoLinearizingController(plant, [(-3.0,) * 4] * 3 + [(-3.0,) * 2], observer_bandwidth=60.0,
                                      reference=(1.0, 0.5, 0.2, 0.1))
    chain = analysis.chain_linearization(ctrl, sample_time=1e-3)
    full = analysis.closed_loop_linearization(None, ctrl, sample_time=1e-3)
    assert chain.spectral_radius == pytest.approx(full.spectral_radius, abs=1e-9)
    assert chain.A.shape == (14 + 18, 14 + 18) and chain.state_names[:5] == ("X", "X'", "X''", "X'''", "Y")
    ts_chain = analysis.max_stable_sample_time(None, ctrl, linear_part=True)
    assert ts_chain == pytest.approx(analysis.max_stable_sample_time(None, ctrl), rel=2e-3)
    assert 0.85e-3 < ts_chain < 0.95e-3


def test_the_report_of_a_loop_with_no_equilibrium_analyses_its_linear_part_and_simulation_agrees(compiled):
    """The unicycle on a circle has no equilibrium (a trajectory; at rest, its only equilibrium,
    the extension is singular): report(sample_time) analyses the design's linear part and says so.
    Its largest stable sample time (38.2 ms for ZOH PI-observers at 30 rad/s, poles at -2) is the
    sampled loop's boundary in simulation: at 0.9 of it the circle is tracked, the error bounded
    (0.46 m measured at 5-10 s, 0.42 m at 25-30 s), at 1.1 of it the loop diverges."""
    from test_sampled_step import _circle

    plant = compiled["unicycle"]
    ctrl = pr.IoLinearizingController(plant, [(-2.0, -2.0)] * 2, observer_bandwidth=30.0, reference=_circle())
    with pytest.raises(analysis.NoEquilibrium, match="needs a constant reference"):
        analysis.closed_loop_linearization(None, ctrl)
    report = ctrl.report(sample_time=1e-3)
    text = str(report)
    assert "no equilibrium: controller: the analysis linearizes about an equilibrium" in text
    assert "analysed: the design's linear part" in text and "local: not given" in text
    assert report.intervals == () and report.linearization.stable and report.continuous_abscissa < 0
    ts_max = report.max_sample_time
    assert ts_max == analysis.max_stable_sample_time(None, ctrl, linear_part=True)
    assert 0.035 < ts_max < 0.041
    inside = pr.simulate(plant, ctrl, t_final=30.0, dt=1e-3, sample_time=round(0.9 * ts_max, 3))
    error = np.hypot(*(inside.output - inside.reference))
    early, late = error[(inside.t > 5) & (inside.t < 10)].max(), error[inside.t > 25].max()
    assert late < 1.0 and late < 1.1 * early
    with pytest.raises(pr.SimulationDiverged):
        pr.simulate(plant, ctrl, t_final=30.0, dt=1e-3, sample_time=round(1.1 * ts_max, 3))
    # a constant reference the unicycle would reach at rest, where its extension is singular
    at_rest = ctrl.with_reference((1.0, 0.3))
    assert "no equilibrium of the closed loop near" in at_rest.report().no_equilibrium


def test_a_loop_neither_analysis_covers_is_refused_with_both_reasons():
    """The paper's Luenberger design held at (0.2, 0.1) with |u1| <= 60 saturates u1 at its
    equilibrium (no regular equilibrium), and its extra velocity observer keeps the linear part
    from standing in: the report and sampled_loop_stability say both, not only the second."""
    ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], observer="luenberger",
                                      observer_form="current", observer_bandwidth=400.0, reference=(0.2, 0.1),
                                      input_limits=[(-60.0, 60.0), (-1500.0, 1500.0)])
    both = (r"the loop has no equilibrium to linearize about \(the law is not smooth at the operating point "
            r"\(controller status 2: .*saturation.*\), and the design's linear part cannot stand for it "
            r"\(controller: the chain analysis covers observers on the output chains only; this plant has extra "
            r"velocity observers on \[1\]\)")
    with pytest.raises(ValueError, match=both):
        ctrl.report(sample_time=2e-4)
    with pytest.raises(ValueError, match=both):
        analysis.sampled_loop_stability(ctrl, 2e-4)
    # without the limit it has an equilibrium, and both analyses run
    free = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4], observer="luenberger",
                                      observer_bandwidth=400.0, reference=(0.2, 0.1))
    lin, linear_part = analysis.sampled_loop_stability(free, 2e-4)
    assert not linear_part and lin.sample_time == 2e-4 and lin.spectral_radius < 1.0
    assert free.report(sample_time=2e-4).linearization.spectral_radius == pytest.approx(lin.spectral_radius)


def test_the_linear_part_s_arguments_are_checked_and_its_law_against_the_cpp_code(compiled):
    """Bad arguments are refused by name; the paper's design (extra velocity observers, not on a
    chain) is outside the chain analysis and says so; a law of another structure than v = -K e - d^
    is caught against the C++ law's derivatives."""
    paper = pr.paper_controller(observer_bandwidth=100.0)
    with pytest.raises(ValueError, match=r"extra velocity observers on \[1\]"):
        analysis.chain_linearization(paper)
    ctrl = pr.IoLinearizingController(compiled["unicycle"], [(-2.0, -2.0)] * 2, observer_bandwidth=30.0)
    with pytest.raises(ValueError, match="linear_part=True analyses the design's linear part alone: plant, "
                                         "disturbance must be None"):
        analysis.max_stable_sample_time(compiled["unicycle"], ctrl, disturbance=[0.0], linear_part=True)
    with pytest.raises(TypeError, match="linear_part must be a bool, got 'yes'"):
        analysis.max_stable_sample_time(None, ctrl, linear_part="yes")
    with pytest.raises(TypeError, match="controller must be a pi_robust.IoLinearizingController"):
        analysis.chain_linearization(object())
    with pytest.raises(ValueError, match="sample_time"):
        analysis.chain_linearization(ctrl, sample_time=-1.0)
    with pytest.raises(ValueError, match="input_delay must satisfy"):
        analysis.chain_linearization(ctrl, sample_time=1e-3, input_delay=2e-3)
    delayed = analysis.chain_linearization(ctrl, sample_time=1e-3, input_delay=1e-3)
    assert delayed.state_names[-2:] == ("v1[k-1]", "v2[k-1]") and delayed.A.shape == (12, 12)
    # continuous: the feedback poles and the observer poles, exactly (the chains are the design)
    eig = np.sort_complex(np.round(analysis.chain_linearization(ctrl).eigenvalues, 4))
    design = np.sort_complex(np.round(np.concatenate([[-2.0] * 4, *ctrl.observer_poles()]), 4))
    np.testing.assert_allclose(eig, design, atol=1e-4)
    plant = compiled["unicycle"]
    loop = analysis._Loop(plant, ctrl, np.zeros(plant.n_disturbances), np.ones(plant.n_inputs))
    with pytest.raises(RuntimeError, match=r"does not follow the structure pi_robust.analysis assumes \(v = -K e"):
        analysis._check_chain_law(loop, np.zeros((2, loop.nq)), np.zeros((2, loop.nz)))
