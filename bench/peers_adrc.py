"""pi_robust against linear ADRC (pyadrc) on the same plants, in one run (issue 22).

Both controllers are sampled-data controllers stepped once per sample in one Python loop around
the same plant: the true plant (model error included) is pi_robust's own model (its generated or
built-in C++ dynamics, called from Python), integrated by the same fixed-step RK4 with the input
held between samples, with the same disturbance samples on the RK4 half-step grid and the same
measurement-noise sequence. Only the controller call differs: ``pyadrc.StateSpace`` (second-order
LADRC, discrete current-form ESO, pure Python) or pi_robust's C++ ``step`` (reached through
pybind11, i.e. what a user driving a real loop from Python calls). The loop itself is first checked
against ``pi_robust.simulate`` (the C++ loop) on every scenario, without noise.

Run: python bench/peers_adrc.py [--out FILE] [--quick] [--repeat N]
"""

from __future__ import annotations

import argparse
import datetime
import math
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

import pi_robust as pr
from pi_robust import systems

try:
    import pyadrc
except ImportError:  # pragma: no cover - depends on the environment
    pyadrc = None

TS = 1e-3  # sample time of every controller [s]
# the chain's channel 2 (x3, relative degree 4) with a second-order LADRC: b0 = Gamma_22 leaves it
# nearly open loop, so the bench also tries what a user would next: smaller b0, other bandwidths
GRID_B0, GRID_W, GRID_K = (868.0, 100.0, 20.0, 5.0, 2.0, 1.0), (2.0, 5.0, 10.0), 10.0
MAX_ABS_STATE = 1e6  # as pi_robust.simulate: a state entry above this counts as divergence


# ---------------------------------------------------------------------------------------------
# references: values and derivatives (what pi_robust's law feeds forward)
# ---------------------------------------------------------------------------------------------
def _erlang_derivatives(order: int, tau: float, n: int) -> list:
    """F_order(tau) = 1 - exp(-tau) sum_{j<order} tau^j / j! and its first n tau-derivatives,
    from dF_m/dtau = F_{m-1} - F_m (F_0 = 0)."""
    def cdf(m):
        if m <= 0:
            return 0.0
        return 1.0 - math.exp(-tau) * sum(tau**j / math.factorial(j) for j in range(m))

    coeff = {order: 1.0}
    out = []
    for _ in range(n + 1):
        out.append(sum(c * cdf(m) for m, c in coeff.items()))
        nxt: dict = {}
        for m, c in coeff.items():
            if m >= 1:
                nxt[m - 1] = nxt.get(m - 1, 0.0) + c
            nxt[m] = nxt.get(m, 0.0) - c
        coeff = nxt
    return out


def signal_derivatives(sig, t: float, n: int) -> np.ndarray:
    """[s(t), s'(t), ..., s^(n)(t)] of a pi_robust Constant, Sine, Step (raw or shaped) or Sum."""
    out = np.zeros(n + 1)
    if isinstance(sig, pr.Sum):
        for term in sig.terms:
            out += signal_derivatives(term, t, n)
    elif isinstance(sig, pr.Constant):
        out[0] = sig.value
    elif isinstance(sig, pr.Sine):
        for j in range(n + 1):
            out[j] = sig.amplitude * sig.omega**j * math.sin(sig.omega * t + sig.phase + j * math.pi / 2)
    elif isinstance(sig, pr.Step):
        if t >= sig.time:
            if sig.order == 0:
                out[0] = sig.height
            else:
                tau = sig.omega * (t - sig.time)
                for j, v in enumerate(_erlang_derivatives(sig.order, tau, n)):
                    out[j] = sig.height * sig.omega**j * v
    else:
        raise TypeError(f"signal_derivatives: unsupported signal {sig!r}")
    return out


# ---------------------------------------------------------------------------------------------
# the shared loop
# ---------------------------------------------------------------------------------------------
@dataclass
class Run:
    t: np.ndarray  # sample times
    y: np.ndarray  # true controlled outputs at the samples (ny, n)
    r: np.ndarray  # references at the samples (ny, n)
    u: np.ndarray  # inputs computed at the samples (nu, n)
    meas: np.ndarray  # measurements the controller received (nm, n)
    diverged_at: Optional[float] = None
    why: str = ""


def closed_loop(plant, x0, controller, *, t_final, dt, disturbance, references, noise) -> Run:
    """Sampled loop: at t_k = k * TS the sensors are read (plus noise[:, k]), u_k = controller(k, y_k)
    is held over TS / dt RK4 steps of the true plant. `disturbance` holds the disturbance on the
    RK4 half-step grid, shape (nd, 2 * steps + 1), as pi_robust's loop evaluates it."""
    steps = int(round(t_final / dt))
    every = int(round(TS / dt))
    n = steps // every + 1
    x = np.array(x0, dtype=float)
    ny, nu, nm = plant.n_outputs, plant.n_inputs, plant.n_measurements
    t_log, y_log, r_log = np.zeros(n), np.full((ny, n), np.nan), np.full((ny, n), np.nan)
    u_log, m_log = np.full((nu, n), np.nan), np.full((nm, n), np.nan)
    run = Run(t_log, y_log, r_log, u_log, m_log)
    f = plant.dynamics
    for k in range(n):
        i = k * every
        t = i * dt
        y_meas = plant.measure(x) + noise[:, k]
        u = np.asarray(controller(k, t, y_meas), dtype=float)
        t_log[k], y_log[:, k], u_log[:, k], m_log[:, k] = t, plant.output(x), u, y_meas
        r_log[:, k] = [ref(t) for ref in references]
        if not np.all(np.isfinite(u)):
            run.diverged_at, run.why = t, "non-finite input"
            break
        if i == steps:
            break
        for j in range(i, i + every):
            k1 = f(x, u, disturbance[:, 2 * j])
            k2 = f(x + 0.5 * dt * k1, u, disturbance[:, 2 * j + 1])
            k3 = f(x + 0.5 * dt * k2, u, disturbance[:, 2 * j + 1])
            k4 = f(x + dt * k3, u, disturbance[:, 2 * j + 2])
            x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not (np.all(np.isfinite(x)) and np.max(np.abs(x)) <= MAX_ABS_STATE):
            run.diverged_at, run.why = (i + every) * dt, "plant state beyond 1e6 or non-finite"
            break
    return run


class PiRobustStep:
    """pi_robust's sampled controller (C++ ``step`` through pybind11), with the reference and its
    derivatives up to r_i set before every step when the reference varies."""

    def __init__(self, ctrl: pr.IoLinearizingController, plant_x0, references):
        self.core = ctrl.to_core(TS)
        self.core.observer_state = self.core.initial_observer_state(ctrl.plant.measure(plant_x0))
        self.refs = references  # None: the controller's constant reference
        self.orders = ctrl.plant.relative_degree
        self.calls = []

    def __call__(self, k, t, y):
        if self.refs is not None:
            rs = np.concatenate([signal_derivatives(s, t, r) for s, r in zip(self.refs, self.orders)])
            self.core.reference_state = rs
        else:
            rs = None
        self.calls.append((rs, np.array(y)))
        return self.core.step(y)


class AdrcStep:
    """One ``pyadrc.StateSpace`` per channel, called as its docs say: ``u_k = adrc(y_k, u_{k-1}, r_k)``.
    `channels` is a list of (adrc, index in the measurement vector, reference signal); `inner` an
    optional cascade: (adrc, index) per channel, a LADRC that takes the outer output as its
    reference and gives the plant input."""

    def __init__(self, channels, inner=None, u0=None):
        self.channels = channels
        self.inner = inner or []
        n = len(channels)
        self.u_prev = np.zeros(n) if u0 is None else np.array(u0[0], dtype=float)
        self.v_prev = None if inner is None else np.array(u0[1], dtype=float)
        self.objects = [c[0] for c in channels] + [c[0] for c in self.inner]
        self.calls = []  # (object index, y, u_prev, r): the replay for the timing

    def __call__(self, k, t, y):
        u = np.empty(len(self.channels))
        for c, (adrc, idx, ref) in enumerate(self.channels):
            args = (float(y[idx]), float(self.u_prev[c]), float(ref(t)))
            self.calls.append((c, *args))
            u[c] = adrc(*args)
        self.u_prev = u
        if not self.inner:
            return u
        v = np.empty(len(self.inner))
        for c, (adrc, idx) in enumerate(self.inner):
            args = (float(y[idx]), float(self.v_prev[c]), float(u[c]))
            self.calls.append((len(self.channels) + c, *args))
            v[c] = adrc(*args)
        self.v_prev = v
        return v


class FeedForward:
    """A single-channel AdrcStep with (Kd r' + r'') / b0 added to its output, and the sum passed
    back to it as u_k-1 (what a user completing pyadrc's law by hand would write)."""

    def __init__(self, base: AdrcStep, ref, b0: float):
        self.base, self.ref, self.b0 = base, ref, b0
        self.objects, self.calls = base.objects, base.calls

    def __call__(self, k, t, y):
        u = self.base(k, t, y)
        d = signal_derivatives(self.ref, t, 2)
        u = u + (self.base.objects[0].Kd * d[1] + d[2]) / self.b0
        self.base.u_prev = u
        return u


# ---------------------------------------------------------------------------------------------
# scenarios
# ---------------------------------------------------------------------------------------------
@dataclass
class Scenario:
    name: str
    plant_text: str
    true_plant: object
    nominal: object
    x0: np.ndarray
    t_final: float
    dt: float
    settle: float
    disturbance: list
    references: list  # pi_robust signals, one per output
    noise_std: list
    make_pi: Callable
    make_adrc: list  # [(label, factory)] -> AdrcStep
    adrc_text: str = ""
    pi_text: str = ""
    adrc_grid: Optional[Callable] = None  # channel 2 of the chain: (b0, w_cl, k_eso) -> AdrcStep
    window: Optional[tuple] = None  # (start, end) of a set-point change, for its own max abs(e)


def pendulum_model():
    import sympy as sp
    from pi_robust.symbolic import mechanical_system

    theta, omega, u = sp.symbols("theta omega u")
    m, l, g, b = sp.symbols("m l g b")
    accel = (-m * g * l * sp.sin(theta) - b * omega + u) / (m * l**2)
    system = mechanical_system([theta], [omega], [accel], inputs=[u], outputs=[theta],
                               disturbance_matrix=[[1 / (m * l**2)]],
                               params={m: 0.4, l: 0.3, g: 9.81, b: 0.02}, name="Pendulum")
    return system.compile(quiet=True)


def pendulum_scenarios(t_final: float) -> list:
    nominal = pendulum_model()
    true = nominal.with_parameters(m=0.44, b=0.03)  # mass 10 % heavier, friction 50 % higher
    p = nominal.parameters
    b0 = 1.0 / (p["m"] * p["l"] ** 2)  # input gain of theta'' from the nominal model
    dist = [pr.Constant(0.05) + pr.Sine(0.03, 4.0)]
    out = []
    for name, ref in (("pendulum, hold 1.0 rad", pr.Constant(1.0)),
                      ("pendulum, track 1.2 sin 1.5t", pr.Sine(1.2, 1.5))):
        tracking = isinstance(ref, pr.Sine)

        def make_pi(ref=ref, tracking=tracking):
            reference = [ref] if tracking else (1.0,)
            return pr.IoLinearizingController(nominal, [(-10, -10)], observer_bandwidth=100.0, reference=reference,
                                            observer_form="current")

        def adrc_plain(ref=ref):
            return AdrcStep([(pyadrc.StateSpace(2, TS, b0, 10.0, 10.0), 0, ref)])

        def adrc_ff(ref=ref):
            # not in pyadrc's API: the reference's feed-forward (Kd r' + r'') / b0 added by hand
            # to pyadrc's u (its law is u = (Kp r - Kp x1^ - Kd x2^ - x3^) / b0)
            return FeedForward(AdrcStep([(pyadrc.StateSpace(2, TS, b0, 10.0, 10.0), 0, ref)]), ref, b0)

        adrcs = [("pyadrc", adrc_plain)]
        if tracking:
            adrcs.append(("pyadrc + hand-added feed-forward", adrc_ff))
        out.append(Scenario(
            name=name, plant_text="m l^2 th'' = -m g l sin th - b th' + u + d; true m +10 %, b +50 %",
            true_plant=true, nominal=nominal, x0=np.zeros(2), t_final=t_final, dt=TS, settle=3.0,
            disturbance=dist, references=[ref], noise_std=[1e-4], make_pi=make_pi, make_adrc=adrcs,
            pi_text="poles (-10, -10), PI-observer poles at -100 (bandwidth 100), observer_form='current'",
            adrc_text=f"StateSpace(order=2, b0={b0:.4g} = 1/(m l^2) nominal, w_cl=10, k_eso=10)"))
    return out


def maglev_scenario(t_final: float, y1: float = 0.005) -> Scenario:
    system = systems.magnetic_levitation()
    nominal = system.compile(measured_states=["i"], quiet=True)  # gap and coil current measured, for both
    true = nominal.with_parameters(m=0.06)  # ball 20 % heavier
    p = nominal.parameters
    x0 = np.array(nominal.default_state)  # at rest at 10 mm, holding current i0 = 1 A
    y0, i0 = float(x0[0]), float(x0[2])
    # at rest at y the input gain of y'' in i is -2 sqrt(k g / m) / y: halving the gap doubles it
    ref = pr.Constant(y0) + pr.Step(y1 - y0, 0.5, omega=20.0, order=4)
    dist = [pr.Constant(0.1)]  # unknown force on the ball [N]
    b_outer = -2.0 * p["k"] * i0 / (p["m"] * y0**2)  # d(y'')/di at the nominal operating point
    b_inner = 1.0 / p["L"]  # di/dt = -R/L i + u / L

    def make_pi():
        return pr.IoLinearizingController(nominal, [(-30, -30, -30)], observer_bandwidth=300.0, reference=[ref],
                                          observer_form="current")

    def make_adrc():
        outer = pyadrc.StateSpace(2, TS, b_outer, 30.0, 10.0, eso_init=(y0, 0.0, -b_outer * i0))
        u0 = p["R"] * i0
        inner = pyadrc.StateSpace(1, TS, b_inner, 200.0, 5.0, eso_init=(i0, -b_inner * u0))
        return AdrcStep([(outer, 0, ref)], inner=[(inner, 1)], u0=([i0], [u0]))

    return Scenario(
        name=f"maglev, gap {y0 * 1e3:g} -> {y1 * 1e3:g} mm", plant_text="y'' = g - k i^2/(m y^2) + d/m, L i' = -R i + u; true m +20 %",
        true_plant=true, nominal=nominal, x0=x0, t_final=t_final, dt=2.5e-4, settle=1.5,
        disturbance=dist, references=[ref], noise_std=[1e-6, 1e-3], make_pi=make_pi, window=(0.5, 1.0),
        make_adrc=[("pyadrc cascade", make_adrc)],
        pi_text="poles (-30)^3, observer bandwidth 300, observer_form='current', gap and current measured",
        adrc_text=(f"outer StateSpace(2, b0={b_outer:.4g} = -2 k i0/(m y0^2) at 10 mm, w_cl=30, k_eso=10) -> "
                   f"current command; inner StateSpace(1, b0={b_inner:g} = 1/L, w_cl=200, k_eso=5) -> voltage"))


def chain_scenario(t_final: float) -> Scenario:
    nominal = pr.ThreeMassChain()
    true = pr.ThreeMassChain(m=0.55)  # masses 10 % heavier
    gamma = nominal.decoupling_matrix(np.zeros(6))
    refs = [pr.Constant(0.25), pr.Constant(0.3)]
    dist = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]

    def make_pi():
        return pr.IoLinearizingController(nominal, [(-10, -10), (-50,) * 4], observer_bandwidth=500.0,
                                          reference=(0.25, 0.3), observer_form="current")

    def make_adrc(b02=float(gamma[1, 1]), w2=10.0, k2=50.0):
        return AdrcStep([(pyadrc.StateSpace(2, TS, float(gamma[0, 0]), 10.0, 50.0), 0, refs[0].__call__),
                         (pyadrc.StateSpace(2, TS, b02, w2, k2), 2, refs[1].__call__)])

    return Scenario(
        name="three-mass chain (MIMO)", plant_text="eq. 23, paper's d1..d3; true m +10 %",
        true_plant=true, nominal=nominal, x0=np.zeros(6), t_final=t_final, dt=2.5e-4, settle=1.0,
        disturbance=dist, references=refs, noise_std=[1e-6] * 3, make_pi=make_pi,
        make_adrc=[("pyadrc, one per channel", make_adrc)], adrc_grid=make_adrc,
        pi_text="paper's poles (-10, -10), (-50)^4, observer bandwidth 500, observer_form='current' (the default 'zoh' diverges at 1 ms)",
        adrc_text=(f"u1: StateSpace(2, b0={gamma[0, 0]:g} = Gamma_11, w_cl=10, k_eso=50) on x1; "
                   f"u2: StateSpace(2, b0={gamma[1, 1]:g} = Gamma_22, w_cl=10, k_eso=50) on x3"))


# ---------------------------------------------------------------------------------------------
# running, checking, timing
# ---------------------------------------------------------------------------------------------
def _grid(signals, t_final, dt):
    tt = np.arange(2 * int(round(t_final / dt)) + 1) * (dt / 2)
    return np.array([np.asarray(s(tt), dtype=float) for s in signals])


def check_loop(sc: Scenario, ctrl) -> float:
    """Our Python loop with pi_robust's step against pi_robust.simulate (the C++ loop), both without
    noise: the largest difference of the controlled outputs at the samples."""
    every = int(round(TS / sc.dt))
    res = pr.simulate(sc.true_plant, ctrl, t_final=sc.t_final, dt=sc.dt, sample_time=TS,
                      disturbance=sc.disturbance, x0=sc.x0, record_every=every)
    refs = None if all(isinstance(r, pr.Constant) for r in sc.references) else sc.references
    n = int(round(sc.t_final / TS)) + 1
    run = closed_loop(sc.true_plant, sc.x0, PiRobustStep(ctrl, sc.x0, refs), t_final=sc.t_final, dt=sc.dt,
                      disturbance=_grid(sc.disturbance, sc.t_final, sc.dt), references=sc.references,
                      noise=np.zeros((sc.true_plant.n_measurements, n)))
    return float(np.max(np.abs(run.y - np.asarray(res.output))))


def metrics(run: Run, settle: float, window=None) -> dict:
    after = run.t >= settle - 1e-12
    e = run.y - run.r
    ok = np.all(np.isfinite(e), axis=0)
    m = {"diverged_at": run.diverged_at, "why": run.why}
    if run.diverged_at is not None:
        return m
    ea = e[:, after]
    m["max_e"] = np.max(np.abs(ea), axis=1)
    m["rms_e"] = np.sqrt(np.mean(ea**2, axis=1))
    u = run.u[:, ok]
    m["rms_u"] = np.sqrt(np.mean(u**2, axis=1))
    m["peak_u"] = np.max(np.abs(u), axis=1)
    m["rms_u_after"] = np.sqrt(np.mean(run.u[:, after] ** 2, axis=1))
    m["peak_du"] = np.max(np.abs(np.diff(run.u, axis=1)), axis=1)
    m["window_e"] = None
    if window is not None:
        inside = (run.t >= window[0]) & (run.t <= window[1])
        m["window_e"] = np.max(np.abs(e[:, inside]), axis=1)
    return m


def time_pi(make_ctrl, x0, calls, repeat):
    """Best-of-`repeat` time per step of pi_robust's step replayed on the recorded measurements."""
    best = math.inf
    for _ in range(repeat):
        core = make_ctrl().to_core(TS)
        core.observer_state = core.initial_observer_state(calls[0][1])
        step = core.step
        t0 = time.perf_counter()
        if calls[0][0] is None:
            for _, y in calls:
                step(y)
        else:
            for rs, y in calls:
                core.reference_state = rs
                step(y)
        best = min(best, time.perf_counter() - t0)
    return best / len(calls)


def time_adrc(make_adrc, calls, samples, repeat):
    """Best-of-`repeat` time per sample of the pyadrc controllers (all channels, and the inner
    loop of a cascade) replayed on fresh instances with the calls recorded in the closed loop."""
    best = math.inf
    for _ in range(repeat):
        objs = make_adrc().objects
        t0 = time.perf_counter()
        for j, y, u, r in calls:
            objs[j](y, u, r)
        best = min(best, time.perf_counter() - t0)
    return best / samples


def _fmt(v, digits=3):
    if v is None:
        return ""
    if isinstance(v, (list, tuple, np.ndarray)):
        return ", ".join(_fmt(x, digits) for x in v)
    return f"{v:.{digits}g}"


def _commit() -> str:
    try:
        here = Path(__file__).resolve().parent
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=here.parent, capture_output=True,
                               text=True, check=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run_all(quick: bool, repeat: int, log=print) -> str:
    t_pend, t_mag, t_chain = (4.0, 2.0, 1.5) if quick else (6.0, 3.0, 3.0)
    scenarios = pendulum_scenarios(t_pend) + [maglev_scenario(t_mag, 0.005), maglev_scenario(t_mag, 0.003),
                                              chain_scenario(t_chain)]
    rng = np.random.default_rng(22)
    rows, notes, checks, timing_rows = [], [], [], []
    for sc in scenarios:
        log(f"{sc.name} ...")
        n = int(round(sc.t_final / TS)) + 1
        noise = rng.standard_normal((len(sc.noise_std), n)) * np.asarray(sc.noise_std)[:, None]
        dist = _grid(sc.disturbance, sc.t_final, sc.dt)
        ctrl = sc.make_pi()
        err = check_loop(sc, ctrl)
        checks.append((sc.name, err))
        if not err <= 1e-9 * max(1.0, float(np.max(np.abs([r(0.0) for r in sc.references])))) + 1e-12:
            raise SystemExit(f"{sc.name}: the Python loop with pi_robust's step differs from pi_robust.simulate "
                             f"by {err:.3g} (no noise): the shared loop is wrong, no table")
        refs = None if all(isinstance(r, pr.Constant) for r in sc.references) else sc.references
        pi_step = PiRobustStep(ctrl, sc.x0, refs)
        runs = [("pi_robust", closed_loop(sc.true_plant, sc.x0, pi_step, t_final=sc.t_final, dt=sc.dt,
                                          disturbance=dist, references=sc.references, noise=noise), None)]
        for label, factory in sc.make_adrc:
            step = factory()
            runs.append((label, closed_loop(sc.true_plant, sc.x0, step, t_final=sc.t_final, dt=sc.dt,
                                            disturbance=dist, references=sc.references, noise=noise),
                         (factory, step)))
        if sc.adrc_grid is not None:
            best = None
            for b02 in GRID_B0:
                for w2 in GRID_W:
                    run = closed_loop(sc.true_plant, sc.x0, sc.adrc_grid(b02, w2, GRID_K), t_final=sc.t_final,
                                      dt=sc.dt, disturbance=dist, references=sc.references, noise=noise)
                    m = metrics(run, sc.settle)
                    score = math.inf if run.diverged_at is not None else float(np.max(m["max_e"]))
                    if best is None or score < best[0]:
                        best = (score, b02, w2, run)
            _, b02, w2, run = best
            runs.append((f"pyadrc, channel 2 best of {len(GRID_B0) * len(GRID_W)} settings "
                         f"(b0 = {b02:g}, w_cl = {w2:g}, k_eso = {GRID_K:g})", run, None))
        t_pi = time_pi(sc.make_pi, sc.x0, pi_step.calls, repeat)
        for label, run, extra in runs:
            m = metrics(run, sc.settle, sc.window)
            if m["diverged_at"] is not None:
                rows.append((sc.name, label, f"DIVERGED at t = {m['diverged_at']:.3f} s ({m['why']})",
                             "", "", "", "", "", ""))
            else:
                rows.append((sc.name, label, _fmt(m["max_e"]), _fmt(m["rms_e"]), _fmt(m["window_e"]),
                             _fmt(m["rms_u_after"]), _fmt(m["peak_u"]), _fmt(m["peak_du"]), ""))
            if extra is not None:
                samples = int(round(run.t[-1] / TS)) + 1 if run.diverged_at is None else \
                    len(extra[1].calls) // len(extra[1].objects)
                t_a = time_adrc(extra[0], extra[1].calls, samples, repeat)
                timing_rows.append((sc.name, label, t_a * 1e6, t_pi * 1e6, t_a / t_pi))
        notes.append(f"- **{sc.name}**: {sc.plant_text}; x0 = {np.round(sc.x0, 6).tolist()}, {sc.t_final:g} s, "
                     f"RK4 dt = {sc.dt:g} s, noise std {sc.noise_std}, metrics over t >= {sc.settle:g} s. "
                     f"pi_robust: {sc.pi_text}. pyadrc: {sc.adrc_text}.")
    head = ["plant", "controller", "max abs(e) after transient", "RMS e after transient",
            "max abs(e) during the set-point change", "RMS u after transient", "peak abs(u)", "peak abs(u_k - u_k-1)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r[:-1]) + " |" for r in rows]
    lines += ["", "Time per control step, pyadrc in Python vs pi_robust's C++ step called from Python "
              "(pybind11), replayed on each run's recorded measurements, best of "
              f"{repeat}:", "",
              "| plant | pyadrc variant | pyadrc us/step | pi_robust us/step | ratio pyadrc / pi_robust |",
              "|---|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c:.2f} | {d:.2f} | {e:.1f}x |" for a, b, c, d, e in timing_rows]
    lines += ["", "Setup (both controllers sampled at 1 ms, the same plant loop, disturbance and noise "
              "sequence; e = true output - reference):", ""] + notes
    lines += ["", "Check of the shared loop (pi_robust's step in it vs pi_robust.simulate, no noise), "
              "max abs difference of the outputs: "
              + "; ".join(f"{name} {err:.1e}" for name, err in checks)]
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines += ["", f"Measured {stamp}, commit {_commit()}, pi_robust {pr.__version__}, pyadrc "
              f"{pyadrc.__version__}, numpy {np.__version__}, Python {platform.python_version()}"
              + (", --quick" if quick else "") + "."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description="pi_robust against linear ADRC (pyadrc) on the pendulum (hold, track), the magnetic "
                    "levitation over a large gap change and the paper's MIMO three-mass chain, in one run; "
                    "prints a Markdown table.")
    parser.add_argument("--out", type=Path, default=None, help="also write the Markdown table to this file")
    parser.add_argument("--quick", action="store_true", help="shorter runs (a smoke test, about a third of the time)")
    parser.add_argument("--repeat", type=int, default=5, help="timing replays per controller, best kept (default 5)")
    ns = parser.parse_args(argv)
    if ns.repeat < 1:
        parser.error(f"--repeat must be >= 1, got {ns.repeat}")
    if ns.out is not None and ns.out.is_dir():
        parser.error(f"--out must be a file path, got the directory {ns.out}")
    if ns.out is not None and not ns.out.parent.exists():
        parser.error(f"--out: the directory {ns.out.parent} does not exist")
    if pyadrc is None:
        print("peers_adrc.py needs pyadrc: pip install pyadrc (or pip install .[peers])", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    table = run_all(ns.quick, ns.repeat, log=lambda s: print(s, file=sys.stderr, flush=True))
    print(table, end="")
    if ns.out is not None:
        ns.out.write_text(table, encoding="utf-8")
    print(f"(bench took {time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
