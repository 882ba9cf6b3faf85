"""Stability analysis of the closed loop: linearization at the equilibrium the loop settles to,
the largest stable sample time, the robustness interval of each model parameter, and a design
report that puts them together.

Everything is computed from the same C++ models and controller code the simulated loop runs:
the true plant's ``dynamics``, the controller core's ``law``, ``observer_derivative`` and (for
the sampled loop) ``step``. Jacobians are central finite differences of those functions; the
matrix exponential, root finding and eigenvalues come from scipy and numpy.

The closed loop (continuous time, the paper's setting) is the joint system::

    x' = f(x, u) + E d,                 the true plant (eq. 1), which may differ from the model
    z' = observer_derivative(y(x), z),  the PI- (or Luenberger) observers (eq. 12, 30)
    u  = law(y(x), z),                  eq. 3 and 15: u = Gamma(x^)^-1 (-K x^ - d^ - alpha(x^))

and its sampled-data version holds u_k over one sample (ZOH) while the observers advance by their
exact discretization, optionally with a computation delay: u_k reaches the plant `input_delay`
seconds after the sample y_k was taken, and the previous input acts until then.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
import sys
import warnings
from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from ._validation import integer, is_real_scalar, multiple_of, real, vector
from .batch import Scenario, simulate_batch
from .controller import require_controller
from .examples import PAPER, paper_controller, paper_disturbance
from .faults import ActuatorGain
from .loop import loop_plant
from .signals import Constant
from .simulate import SimulationDiverged, simulate

__all__ = [
    "ClosedLoopLinearization",
    "DesignReport",
    "StabilityInterval",
    "NoEquilibrium",
    "chain_linearization",
    "closed_loop_linearization",
    "design_report",
    "main_analyze",
    "scenario_interval",
    "max_stable_sample_time",
    "sampled_loop_stability",
    "stability_interval",
]

#: Relative step of the central finite differences of the plant (per coordinate: step * max(1, |value|)).
FD_STEP = 1e-6
#: The same for the law: u and w are linear in z with gains up to ~1e7 plus mild nonlinearities
#: (alpha, Gamma), so a larger step keeps the rounding of the large terms small.
LAW_FD_STEP = 1e-4
#: A refined equilibrium is accepted when the last Newton correction of every coordinate is below
#: this times max(1, |value|).
EQUILIBRIUM_TOL = 1e-9
#: A requested operating point must lie this close (times max(1, |value|)) to the equilibrium.
OPERATING_POINT_TOL = 1e-5


# ---- the few assumptions about models, each in one place -----------------------------------------

class NoEquilibrium(ValueError):
    """The loop has no equilibrium to linearize about: its reference is a trajectory, none was
    found, or the law is singular at the one there is (:func:`design_report` then analyses the
    design's linear part, :func:`chain_linearization`)."""


def _measure(plant, x) -> np.ndarray:
    """The measurement vector y of plant state `x` (what the controller's law and observers read).

    The models measure their displacements, the first ``n_measurements`` states; a model with its
    own ``measure`` method is asked instead. Every use of this assumption goes through here.
    """
    measure = getattr(plant, "measure", None)
    if callable(measure):
        return np.asarray(measure(x), dtype=float)
    return np.asarray(x, dtype=float)[: plant.n_measurements]


def _parameters(plant) -> dict:
    params = getattr(plant, "parameters", None)
    if not isinstance(params, dict):
        raise TypeError(f"plant must be a pi_robust model with a parameters dict, got {type(plant).__name__}")
    return params


def _with_parameter(plant, name, value):
    """`plant` with parameter `name` set to `value`, the others unchanged.

    Generated models (:class:`pi_robust.codegen.CompiledModel`) change parameters without a
    rebuild (``with_parameters``); hand-written ones (:class:`pi_robust.ThreeMassChain`) are
    constructed anew from their parameter dict.
    """
    params = _parameters(plant)
    if not isinstance(name, str) or name not in params:
        raise ValueError(
            f"parameter must be one of the model's parameters {sorted(params)} or ('input_gain', j) with "
            f"0 <= j < {plant.n_inputs}, got {name!r}"
        )
    value = real(value, name)
    if hasattr(plant, "with_parameters"):
        return plant.with_parameters(**{name: value})
    return type(plant)(**{**params, name: value})


def _check_plant(plant, controller):
    require_controller(controller)
    if plant is None:
        return controller.plant
    return loop_plant(plant, controller, "plant")


def _constant_reference(controller) -> np.ndarray:
    """The constant reference the loop settles to, or ValueError for a time-varying one."""
    refs = controller.reference_signals()
    if refs is not None and controller.reference_shaper is None and not all(isinstance(r, Constant) for r in refs):
        raise NoEquilibrium(
            "controller: the analysis linearizes about an equilibrium, which needs a constant reference; "
            f"this controller tracks {refs!r} (use controller.with_reference(constants))"
        )
    return np.asarray(controller.reference, dtype=float)


def _disturbance(plant, disturbance) -> np.ndarray:
    nd = plant.n_disturbances
    if disturbance is None:
        return np.zeros(nd)
    if isinstance(disturbance, (str, bytes)) or not isinstance(disturbance, Sequence) and np.ndim(disturbance) != 1:
        raise TypeError(f"disturbance must be {nd} constant values (floats or pi_robust.Constant), got {disturbance!r}")
    values = []
    for i, d in enumerate(disturbance):
        if isinstance(d, Constant):
            values.append(d.value)
        elif isinstance(d, numbers.Real) or (isinstance(d, np.generic) and np.isrealobj(d)):
            values.append(real(d, f"disturbance[{i}]"))
        else:
            raise TypeError(
                f"disturbance[{i}] must be a constant (float or pi_robust.Constant): the analysis linearizes "
                f"about an equilibrium, got {d!r}"
            )
    if len(values) != nd:
        raise ValueError(f"disturbance must hold {nd} values (one per channel {plant.disturbance_names}), "
                         f"got {len(values)}")
    return np.array(values)


def _input_gain(plant, input_gain) -> np.ndarray:
    if input_gain is None:
        return np.ones(plant.n_inputs)
    g = vector(input_gain, "input_gain", plant.n_inputs)
    if np.any(g == 0):
        raise ValueError(f"input_gain must be nonzero for every input, got {g.tolist()}")
    return g


def _delay(input_delay, sample_time) -> float:
    tau = real(input_delay, "input_delay", nonnegative=True)
    if tau > 0 and sample_time is None:
        raise ValueError(f"input_delay = {tau!r} needs the sampled-data loop: give sample_time (>= input_delay)")
    if sample_time is not None and tau > sample_time * (1 + 1e-12):
        raise ValueError(f"input_delay must satisfy 0 <= input_delay <= sample_time = {sample_time!r}, got {tau!r}")
    return min(tau, sample_time) if sample_time is not None else 0.0


def _observer_state_names(plant, controller) -> Tuple[str, ...]:
    coords = tuple(plant.output_coordinates) + tuple(plant.extra_coordinates)
    names = []
    for coord, order in zip(coords, controller.observer_orders):
        c = plant.measurement_names[coord]
        names += [c + "'" * j + "^" for j in range(order)]
        if controller.integral:
            names.append(f"eta[{c}]^")
    return tuple(names)


def _jacobian(fun, v, step=None) -> np.ndarray:
    """Central differences of `fun` at `v`, step `step` (default FD_STEP) times max(1, |v_i|) per
    coordinate, made exactly representable so the quotient divides by the step really taken."""
    v = np.asarray(v, dtype=float)
    h = (FD_STEP if step is None else step) * np.maximum(1.0, np.abs(v))
    h = (v + h) - v
    cols = []
    for i in range(v.size):
        vp, vm = v.copy(), v.copy()
        vp[i] += h[i]
        vm[i] -= h[i]
        cols.append((np.asarray(fun(vp), dtype=float) - np.asarray(fun(vm), dtype=float)) / (2.0 * h[i]))
    jac = np.column_stack(cols)
    if not np.all(np.isfinite(jac)):
        raise ValueError("the closed loop's Jacobian is not finite at the operating point (the law or the "
                         "model overflows there)")
    return jac


class _Loop:
    """The continuous closed loop of a true plant (inputs scaled by `gain`) and a controller core.

    The observers are linear in (z, w, y) with matrices known exactly from the design (eq. 12:
    z' = (A_e - L C_e) z + B_e w + L y per observer, or its exact discretization), so only the
    law (u and the observer inputs w, nonlinear through alpha and Gamma) and the true plant are
    differentiated numerically. Differencing the observer update itself would not do: its rows
    mix gains up to ~1e13 with entries of order one, and the rounding of the large terms swamps
    the small ones (the spectral radius near the stability boundary moved by 1e-3 with the step).
    The structure is checked against the C++ observer code at the operating point.
    """

    def __init__(self, plant, controller, disturbance, gain):
        self.plant = plant
        self.controller = controller
        self.core = controller.to_core()
        self.d = disturbance
        self.gain = gain
        self.n = plant.n_states
        self.nz = int(self.core.NZ)
        self.nu = plant.n_inputs
        self.nq = plant.n_measurements
        coords = tuple(plant.output_coordinates) + tuple(plant.extra_coordinates)
        extra = 1 if controller.integral else 0
        dims = [r + extra for r in controller.observer_orders]
        if tuple(getattr(plant, "zero_coordinates", ())):
            raise ValueError(
                f"plant: the analysis does not cover models whose zero dynamics the controller integrates "
                f"({list(plant.zero_coordinates)} of {plant!r}); measure those states (measured_states=...) to "
                "analyse the loop")
        if sum(dims) != self.nz or len(coords) != len(dims):
            raise RuntimeError(f"the controller's observer layout (dimensions {dims}, NZ = {self.nz}) is not the "
                               "one pi_robust.analysis assumes")
        self.blocks = []  # (offset, dim, order, coordinate)
        off = 0
        for dim, r, c in zip(dims, controller.observer_orders, coords):
            self.blocks.append((off, dim, r, c))
            off += dim
        self.obs_f = np.zeros((self.nz, self.nz))
        self.obs_w = np.zeros((self.nz, len(dims)))
        self.obs_y = np.zeros((self.nz, self.nq))
        for k, ((off, dim, r, c), gains) in enumerate(zip(self.blocks, controller.observer_gains)):
            blk = np.eye(dim, k=1)
            blk[:, 0] -= gains
            self.obs_f[off:off + dim, off:off + dim] = blk
            self.obs_w[off + r - 1, k] = 1.0
            self.obs_y[off:off + dim, c] = gains
        self._discrete = {}

    def split(self, v):
        return v[: self.n], v[self.n:]

    def plant_field(self, x, u):
        return self.plant.dynamics(x, np.asarray(u) * self.gain, self.d)

    def law(self, v):
        x, z = self.split(v)
        return self.core.law(_measure(self.plant, x), z)

    def field(self, v):
        x, z = self.split(v)
        y = _measure(self.plant, x)
        ev = self.core.law(y, z)
        return np.concatenate([self.plant_field(x, ev["u"]), self.core.observer_derivative(y, z)])

    def structural_guess(self, reference):
        x = np.array(getattr(self.plant, "default_state", np.zeros(self.n)), dtype=float)
        if getattr(self.plant, "structure", "mechanical") == "mechanical":
            x[list(self.plant.output_coordinates)] = reference
        return np.concatenate([x, self.core.initial_observer_state(_measure(self.plant, x))])

    def discrete_observer(self, ts):
        """(Phi, G_w, G_y) with z_{k+1} = Phi z_k + G_w w_k + G_y y_k (the controller's exact ZOH)."""
        if ts not in self._discrete:
            phi, gv, gy = self.controller.discretization(ts)
            g_w = np.zeros_like(self.obs_w)
            g_y = np.zeros_like(self.obs_y)
            for k, (off, dim, _r, c) in enumerate(self.blocks):
                g_w[off:off + dim, k] = gv[off:off + dim]
                g_y[off:off + dim, c] = gy[off:off + dim]
            self._discrete[ts] = (np.asarray(phi), g_w, g_y)
        return self._discrete[ts]

    def correction(self, ts):
        """(K_z, K_y) of the current form's correction z_k|k = K_z z_k|k-1 + K_y y_k at sample
        time `ts` (K_z = I - M C per block, K_y = M into the watched measurement); None for the
        ZOH form."""
        m = self.controller.correction(ts)
        if m is None:
            return None
        k_z = np.eye(self.nz)
        k_y = np.zeros((self.nz, self.nq))
        for off, dim, _r, c in self.blocks:
            k_z[off:off + dim, off] -= m[off:off + dim]
            k_y[off:off + dim, c] = m[off:off + dim]
        return k_z, k_y

    def pieces(self, v, ts=None):
        """Everything the linearizations are composed of, at loop state `v` (with `ts` of a
        current-form controller: the law at the corrected estimate z_k|k, as ``step`` computes it)."""
        x, z = self.split(v)
        y = _measure(self.plant, x)
        corr = None if ts is None else self.correction(ts)
        z_law = z if corr is None else corr[0] @ z + corr[1] @ y
        ev = self.core.law(y, z_law)
        u, w = np.asarray(ev["u"], dtype=float), np.asarray(ev["w"], dtype=float)
        m_x = _jacobian(lambda xx: _measure(self.plant, xx), x)

        def law_out(p):
            e = self.core.law(p[: self.nq], p[self.nq:])
            return np.concatenate([e["u"], e["w"]])

        jl = _jacobian(law_out, np.concatenate([y, z_law]), step=LAW_FD_STEP)
        nu = self.nu
        return dict(x=x, z=z, z_law=z_law, correction=corr, y=y, u=u, w=w, status=ev["status"], m_x=m_x,
                    u_y=jl[:nu, : self.nq], u_z=jl[:nu, self.nq:], w_y=jl[nu:, : self.nq], w_z=jl[nu:, self.nq:],
                    a_p=_jacobian(lambda xx: self.plant_field(xx, u), x),
                    b_p=_jacobian(lambda uu: self.plant_field(x, uu), u))

    def check_observer(self, p, ts=None):
        """The observer structure against the C++ code at the point (RuntimeError if they differ)."""
        x, z, y, w = p["x"], p["z"], p["y"], p["w"]
        if ts is None:
            ours = self.obs_f @ z + self.obs_w @ w + self.obs_y @ y
            size = np.abs(self.obs_f) @ np.abs(z) + np.abs(self.obs_w) @ np.abs(w) + np.abs(self.obs_y) @ np.abs(y)
            theirs = self.core.observer_derivative(y, z)
        else:
            phi, g_w, g_y = self.discrete_observer(ts)
            ours = phi @ p["z_law"] + g_w @ w + g_y @ y  # z_law = z for the ZOH form
            z_size = np.abs(z)
            if p["correction"] is not None:  # the rounding of the correction's terms
                z_size = np.abs(p["correction"][0]) @ z_size + np.abs(p["correction"][1]) @ np.abs(y)
            size = np.abs(phi) @ z_size + np.abs(g_w) @ np.abs(w) + np.abs(g_y) @ np.abs(y)
            core = self.controller.to_core(sample_time=ts)
            core.observer_state = z
            core.step(y)
            theirs = core.observer_state
        if np.any(np.abs(ours - theirs) > 1e-9 * (size + 1e-300)):
            raise RuntimeError("the controller's observers do not follow the structure pi_robust.analysis assumes "
                               f"(eq. 12): {ours.tolist()} != {theirs.tolist()}")

    def jacobian(self, v, p=None):
        """d(x', z')/d(x, z) of the continuous loop."""
        p = self.pieces(v) if p is None else p
        m_x, a_p, b_p = p["m_x"], p["a_p"], p["b_p"]
        return np.block([[a_p + b_p @ p["u_y"] @ m_x, b_p @ p["u_z"]],
                         [(self.obs_w @ p["w_y"] + self.obs_y) @ m_x, self.obs_f + self.obs_w @ p["w_z"]]])


def _settled_guess(plant, controller, loop, gain):
    """The state the simulated continuous loop settles to (from rest, constant disturbances), or
    None when it cannot be simulated (scaled inputs) or diverges."""
    if np.any(gain != 1.0):
        return None
    fastest = max([abs(complex(p)) for ps in controller.feedback_poles for p in ps]
                  + [float(np.max(np.abs(p))) for p in controller.observer_poles()])
    slowest = min(abs(complex(p)) for ps in controller.feedback_poles for p in ps)
    dt = min(1e-4, 0.25 / fastest)
    steps = int(math.ceil(15.0 / slowest / dt))
    try:
        res = simulate(plant, controller, t_final=steps * dt, dt=dt, disturbance=[Constant(v) for v in loop.d],
                       record_every=steps)
    except SimulationDiverged:
        return None
    return np.concatenate([res.x[:, -1], res.z[:, -1]])


def _newton_step(loop, v):
    jac = loop.jacobian(v)
    f = loop.field(v)
    scale = np.max(np.abs(jac), axis=1)
    scale[scale == 0] = 1.0
    try:
        step = np.linalg.solve(jac / scale[:, None], f / scale)
    except np.linalg.LinAlgError:
        return None, jac
    return step, jac


def _equilibrium(loop, guess) -> np.ndarray:
    """The equilibrium F(x, z) = 0 near `guess`: scipy's root (hybr, with the finite-difference
    Jacobian), polished by Newton steps; ValueError when it does not converge."""
    from scipy.optimize import root

    v = np.asarray(guess, dtype=float)
    # convergence is checked below, by the size of a Newton correction: root's own warnings
    # ("not making good progress") and floating-point warnings on the way say nothing more
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            sol = root(loop.field, v, jac=loop.jacobian, method="hybr")
            if np.all(np.isfinite(sol.x)):
                v = sol.x
        except ValueError:
            pass
    for _ in range(4):
        try:
            step, _jac = _newton_step(loop, v)
        except ValueError:
            step = None
        if step is None or not np.all(np.isfinite(step)):
            break
        v = v - step
        if np.all(np.abs(step) <= EQUILIBRIUM_TOL * np.maximum(1.0, np.abs(v))):
            return v
    raise NoEquilibrium(
        f"no equilibrium of the closed loop near {np.round(guess[:loop.n], 6).tolist()} (plant state) for "
        f"reference {loop.controller.reference.tolist()} and disturbance {loop.d.tolist()}: root finding did not "
        "converge"
    )


@dataclass(frozen=True)
class ClosedLoopLinearization:
    """The closed loop linearized at an equilibrium.

    Attributes
    ----------
    A : ndarray (N, N)
        Continuous time: the Jacobian of (x', z') with respect to (x, z). Sampled: the transition
        matrix of (x_k, z_k[, u_{k-1}]) over one sample.
    eigenvalues : ndarray (N,), complex
        Of `A`, never NaN.
    state_names : tuple of str
        The plant's states, then the observer states (``x1^``, ``x1'^``, ..., ``eta[x1]^`` for
        each observer), then with a delay the previous inputs (``u1[k-1]``, ...).
    operating_point : ndarray (n_states + NZ,)
        The equilibrium (x*, z*).
    input : ndarray (n_inputs,)
        The input u* at the equilibrium (as computed by the law, before any input gain).
    sample_time : float or None
        None for the continuous loop.
    input_delay : float
        Computation delay [s] of the sampled loop (0 when none or continuous).
    stable : bool
        Spectral abscissa < 0 (continuous) or spectral radius < 1 (sampled).
    spectral_abscissa : float or None
        max Re(eigenvalues) (continuous loop).
    spectral_radius : float or None
        the largest eigenvalue magnitude (sampled loop).
    plant_matrices : (ndarray, ndarray)
        (df/dx, df/du) of the true plant at the equilibrium (continuous time; u before the gain).
    controller_jacobian : ndarray
        Continuous: d u / d(x, z) of the law. Sampled: d (u_k, z_{k+1}) / d(x_k, z_k) of ``step``.
    """

    A: np.ndarray
    eigenvalues: np.ndarray
    state_names: Tuple[str, ...]
    operating_point: np.ndarray
    input: np.ndarray
    sample_time: Optional[float]
    input_delay: float
    stable: bool
    spectral_abscissa: Optional[float]
    spectral_radius: Optional[float]
    plant_matrices: Tuple[np.ndarray, np.ndarray] = field(repr=False)
    controller_jacobian: np.ndarray = field(repr=False)

    def to_statespace(self):
        """As a ``control.StateSpace``: the loop's own dynamics A, no input, all states as
        outputs, named; discrete with this sample time where sampled
        (:func:`pi_robust.interop.statespace`)."""
        from .interop import statespace

        return statespace(self)

    @property
    def discrete(self) -> bool:
        """True for the sampled-data loop."""
        return self.sample_time is not None


def _frozen(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


def _resolve_point(loop, operating_point, controller, plant, reference):
    n, nz = loop.n, loop.nz
    if operating_point is None:
        guess = _settled_guess(plant, controller, loop, loop.gain)
        if guess is None:
            guess = loop.structural_guess(reference)
        return _equilibrium(loop, guess)
    req = vector(operating_point, "operating_point")
    if req.size == n:
        guess = np.concatenate([req, loop.core.initial_observer_state(_measure(plant, req))])
        # the observer's disturbance and input states are not given: start from the settled loop
        settled = _settled_guess(plant, controller, loop, loop.gain)
        if settled is not None:
            guess[n:] = settled[n:]
        compare = slice(0, n)
    elif req.size == n + nz:
        guess = req
        compare = slice(0, n + nz)
    else:
        raise ValueError(
            f"operating_point must hold the plant state ({n} entries: {list(plant.state_names)}) or the plant "
            f"and observer state ({n + nz} entries), got {req.size}"
        )
    try:
        v = _equilibrium(loop, guess)
    except ValueError:
        v = None
    if v is None or np.any(np.abs(v[compare] - req[compare]) > OPERATING_POINT_TOL * np.maximum(1.0, np.abs(req[compare]))):
        nearest = "" if v is None else f"; the nearest equilibrium is at x = {np.round(v[:n], 6).tolist()}"
        raise ValueError(
            f"no equilibrium of the closed loop at operating_point {np.round(req[:n], 6).tolist()} (reference "
            f"{reference.tolist()}, disturbance {loop.d.tolist()}){nearest}; linearizing away from an "
            "equilibrium says nothing about stability"
        )
    return v


def _zoh(a, b, t):
    """(expm(A t), int_0^t expm(A s) ds B) by one matrix exponential of [[A, B], [0, 0]] t."""
    n, m = b.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n], blk[:n, n:] = a, b
    e = scipy.linalg.expm(blk * t)
    return e[:n, :n], e[:n, n:]


def _eigen(a, what):
    if not np.all(np.isfinite(a)):
        raise ValueError(f"the {what} matrix is not finite (the loop overflows at this operating point)")
    eig = np.linalg.eigvals(a)
    if not np.all(np.isfinite(eig)):
        raise ValueError(f"the eigenvalues of the {what} matrix are not finite")
    return eig


def _linearize(loop, v, sample_time, delay, names):
    plant = loop.plant
    p = loop.pieces(v, sample_time)
    if p["status"] != 0:
        raise NoEquilibrium(
            f"the law is not smooth at the operating point (controller status {p['status']}: singular "
            "decoupling matrix, saturation or a non-finite input), so it cannot be linearized there"
        )
    loop.check_observer(p, sample_time)
    return _compose(loop, p, v, sample_time, delay, names, plant.input_names)


def _compose(loop, p, v, sample_time, delay, names, input_names):
    """The loop's linearization from its pieces (`p`, as _Loop.pieces gives them: the plant's
    Jacobians a_p, b_p, m_x, the law's u_y, u_z, w_y, w_z, the current form's correction) at
    loop state `v`: continuous, or sampled with the observers' exact discretization and the
    plant under a zero-order hold, delayed by `delay`."""
    nz, nu = loop.nz, p["b_p"].shape[1]
    u, a_p, b_p, m_x = p["u"], p["a_p"], p["b_p"], p["m_x"]
    ux, uz = p["u_y"] @ m_x, p["u_z"]
    if sample_time is None:
        a = loop.jacobian(v, p)
        eig = _eigen(a, "closed-loop")
        abscissa = float(np.max(eig.real))
        return ClosedLoopLinearization(
            A=_frozen(a), eigenvalues=_frozen(eig), state_names=names, operating_point=_frozen(v), input=_frozen(u),
            sample_time=None, input_delay=0.0, stable=abscissa < 0.0, spectral_abscissa=abscissa,
            spectral_radius=None, plant_matrices=(_frozen(a_p), _frozen(b_p)),
            controller_jacobian=_frozen(np.hstack([ux, uz])))

    phi_o, g_w, g_y = loop.discrete_observer(sample_time)
    if p["correction"] is None:  # ZOH form: z_k+1 = Phi z_k + G_w w_k + G_y y_k, u_k = law(y_k, z_k)
        zx = (g_w @ p["w_y"] + g_y) @ m_x
        zz_ = phi_o + g_w @ p["w_z"]
    else:  # current form: z_c = K_z z_k + K_y y_k, u_k = law(y_k, z_c), z_k+1 = Phi z_c + G_w w_k
        if not loop.controller.integral:
            raise ValueError("controller: the sampled analysis of the current observer form covers PI-observers "
                             "(whose equilibrium, y = y^, is the continuous loop's); a Luenberger observer's is not")
        k_z, k_y = p["correction"]
        ux = (p["u_y"] + p["u_z"] @ k_y) @ m_x
        uz = p["u_z"] @ k_z
        zx = (phi_o @ k_y + g_w @ (p["w_y"] + p["w_z"] @ k_y) + g_y) @ m_x
        zz_ = (phi_o + g_w @ p["w_z"]) @ k_z
    ctrl_jac = np.block([[ux, uz], [zx, zz_]])
    phi = scipy.linalg.expm(a_p * sample_time)
    if delay <= 0.0:
        _, gamma = _zoh(a_p, b_p, sample_time)
        a = np.block([[phi + gamma @ ux, gamma @ uz], [zx, zz_]])
    else:
        phi_late, gamma0 = _zoh(a_p, b_p, sample_time - delay)   # u_k acts over [t_k + delay, t_k+1)
        _, g_early = _zoh(a_p, b_p, delay)                        # u_{k-1} over [t_k, t_k + delay)
        gamma1 = phi_late @ g_early
        a = np.block([[phi + gamma0 @ ux, gamma0 @ uz, gamma1],
                      [zx, zz_, np.zeros((nz, nu))],
                      [ux, uz, np.zeros((nu, nu))]])
        names = names + tuple(f"{s}[k-1]" for s in input_names)
    eig = _eigen(a, "sampled closed-loop")
    radius = float(np.max(np.abs(eig)))
    return ClosedLoopLinearization(
        A=_frozen(a), eigenvalues=_frozen(eig), state_names=names, operating_point=_frozen(v), input=_frozen(u),
        sample_time=float(sample_time), input_delay=float(delay), stable=radius < 1.0, spectral_abscissa=None,
        spectral_radius=radius, plant_matrices=(_frozen(a_p), _frozen(b_p)), controller_jacobian=_frozen(ctrl_jac))


def _setup(plant, controller, disturbance, input_gain):
    plant = _check_plant(plant, controller)
    reference = _constant_reference(controller)
    d = _disturbance(plant, disturbance)
    gain = _input_gain(plant, input_gain)
    loop = _Loop(plant, controller, d, gain)
    names = tuple(plant.state_names) + _observer_state_names(plant, controller)
    if len(names) != loop.n + loop.nz:  # a layout this module does not know: plain names
        names = tuple(plant.state_names) + tuple(f"z{i}" for i in range(loop.nz))
    return plant, reference, loop, names


def closed_loop_linearization(plant, controller, *, sample_time=None, operating_point=None, input_delay=0.0,
                              disturbance=None, input_gain=None) -> ClosedLoopLinearization:
    """The closed loop of `plant` and `controller` linearized at an equilibrium.

    The loop is the true plant (eq. 1, its parameters may differ from the controller's model),
    the observers (eq. 12, 30) and the law (eq. 3, 15). Without `sample_time` it is the paper's
    continuous-time loop; with it, the exact sampled-data loop: the plant under a zero-order hold
    (matrix exponential of the linearized plant), the observers' exact discretization as the C++
    ``step`` applies it, and a computation delay if `input_delay` > 0.

    Parameters
    ----------
    plant : model or None
        The true plant, the same model type as ``controller.plant``; None for the nominal model.
    controller : IoLinearizingController
        The design; its reference must be constant (it defines the equilibrium).
    sample_time : float, optional
        Sample time Ts [s] > 0 of the sampled loop; default the continuous loop.
    operating_point : array_like, optional
        Default: the equilibrium the loop settles to for the controller's reference under the
        constant `disturbance` (simulated from rest, then refined by root finding). Otherwise the
        plant state x (n_states entries) or the full loop state (x, z) (n_states + NZ entries) at
        which the loop must be in equilibrium; it is refined to the exact equilibrium near it, and
        a point that is not one raises ValueError.
    input_delay : float, default 0
        Computation delay tau [s], 0 <= tau <= sample_time: u_k, computed from y_k, reaches the
        plant at t_k + tau, and u_{k-1} acts until then. The state is augmented by u_{k-1}:
        x_{k+1} = Phi x_k + Gamma_0 u_k + Gamma_1 u_{k-1} with Gamma_0 = int_0^{Ts - tau} e^{As} ds B
        and Gamma_1 = e^{A (Ts - tau)} int_0^tau e^{As} ds B. tau = Ts is a one-sample delay.
    disturbance : sequence of float or pi_robust.Constant, optional
        Constant disturbance per channel (default zero); it moves the equilibrium. Any other
        signal (a Sine, a Step) is a TypeError naming its index.
    input_gain : array_like (n_inputs,), optional
        Factor on each input of the true plant (actuator gain mismatch), default ones. Only the
        analysis can apply it (the simulated loop cannot).

    Returns
    -------
    ClosedLoopLinearization

    Raises
    ------
    ValueError
        A sample time that is not > 0, a delay outside [0, sample_time], an operating point of the
        wrong size or not at an equilibrium, no equilibrium found, a law that is singular or
        saturated at the point, a non-finite Jacobian.
    TypeError
        A plant of another model type than the controller's, a time-varying disturbance.

    Examples
    --------
    >>> import pi_robust as pr
    >>> ctrl = pr.paper_controller()
    >>> lin = closed_loop_linearization(None, ctrl)
    >>> lin.stable, lin.A.shape
    (True, (17, 17))
    """
    if sample_time is not None:
        sample_time = real(sample_time, "sample_time", positive=True)
    delay = _delay(input_delay, sample_time)
    plant, reference, loop, names = _setup(plant, controller, disturbance, input_gain)
    v = _resolve_point(loop, operating_point, controller, plant, reference)
    return _linearize(loop, v, sample_time, delay, names)


def chain_linearization(controller, *, sample_time=None, input_delay=0.0) -> ClosedLoopLinearization:
    """The design's linear part, which needs no equilibrium: each output chain exactly linearized,
    y_i^(r_i) = v_i (+ d_i), its observer (eq. 12, 30, in the controller's sampled form), and the
    law v_i = -K_i e_i - d^_i (eq. 15: e_i the measured y_i and the estimated derivatives), in
    error coordinates (the reference and its feedforward drop out of a linear loop).

    Continuous, this is the loop of every trajectory of the nominal plant: the exact linearization
    makes it so. Sampled, v is held over the sample here, where the controller holds u = Gamma^-1
    (v - alpha): alpha and Gamma drift within the sample as the state moves, a term of the order
    of Ts times their rate along the trajectory that enters the chains where the lumped unknown
    input does, and that this analysis leaves out. It is what :func:`design_report` analyses for a
    loop with no equilibrium (a trajectory to track, a unicycle that only has one at rest, where
    its dynamic extension is singular). The law's structure is checked against the C++ code
    (RuntimeError if they differ) at the model's operating point.

    Parameters
    ----------
    controller : IoLinearizingController
    sample_time : float, optional
        Sample time Ts [s] of the sampled loop; default the continuous loop.
    input_delay : float, default 0
        Computation delay [s], 0 <= input_delay <= sample_time (as :func:`closed_loop_linearization`).

    Returns
    -------
    ClosedLoopLinearization
        States: the chains' (``y``, ``y'``, ...), the observers', then with a delay the previous
        v; `operating_point` and `input` zeros (error coordinates); `plant_matrices` the chains'.

    Raises
    ------
    TypeError
        `controller` is not an IoLinearizingController.
    ValueError
        A sample time that is not > 0, a delay outside [0, sample_time], a sampled current form
        with Luenberger observers (as :func:`closed_loop_linearization`).
    """
    require_controller(controller)
    if sample_time is not None:
        sample_time = real(sample_time, "sample_time", positive=True)
    return _chain_part(controller)(sample_time, _delay(input_delay, sample_time))


def _chain_part(controller):
    """chain_linearization's pieces, built and checked once: a function of (sample_time, delay)
    (both checked by the caller) giving the linearization."""
    plant = controller.plant
    loop = _Loop(plant, controller, np.zeros(plant.n_disturbances), np.ones(plant.n_inputs))
    m, nq, nz = len(controller.observer_orders), loop.nq, loop.nz
    if plant.extra_coordinates or m != plant.n_outputs:
        raise ValueError("controller: the chain analysis covers observers on the output chains only; this plant has "
                         f"extra velocity observers on {list(plant.extra_coordinates)}")
    orders = list(controller.observer_orders)
    n = sum(orders)
    a_p, b_p, m_x = np.zeros((n, n)), np.zeros((n, m)), np.zeros((nq, n))
    u_z, u_y = np.zeros((m, nz)), np.zeros((m, nq))
    names, first = [], 0
    for k, ((off, _dim, r, c), gains) in enumerate(zip(loop.blocks, controller.feedback_gains)):
        a_p[first:first + r, first:first + r] = np.eye(r, k=1)
        b_p[first + r - 1, k] = 1.0
        m_x[c, first] = 1.0
        names += [plant.measurement_names[c] + "'" * j for j in range(r)]
        u_y[k, c] = -gains[0]  # the law's e_i: the measured y_i, then the estimated derivatives
        u_z[k, off + 1:off + r] = -np.asarray(gains[1:r])
        if controller.integral:
            u_z[k, off + r] = -1.0
        first += r
    _check_chain_law(loop, u_y, u_z)
    state_names = tuple(names) + _observer_state_names(plant, controller)
    v_names = tuple(f"v{i + 1}" for i in range(m))

    def at(sample_time, delay):
        corr = None if sample_time is None else loop.correction(sample_time)
        p = dict(u=np.zeros(m), a_p=a_p, b_p=b_p, m_x=m_x, u_y=u_y, u_z=u_z, w_y=u_y, w_z=u_z, correction=corr)
        return _compose(loop, p, np.zeros(n + nz), sample_time, delay, state_names, v_names)

    return at


def _model_operating_point(plant) -> np.ndarray:
    """The model's operating point where it has one (a compiled model), else the origin."""
    return np.asarray(getattr(plant, "operating_point", np.zeros(plant.n_states)), dtype=float)


def _check_chain_law(loop, u_y, u_z):
    """The chain law's derivatives against the C++ law's chain inputs w (= v where nothing
    saturates) at the model's operating point, the observers at rest there."""
    plant = loop.plant
    x = _model_operating_point(plant)
    y = _measure(plant, x)
    z = loop.core.initial_observer_state(y)
    if loop.core.law(y, z)["status"] != 0:
        return  # the law is not smooth there (a singular Gamma, saturation): nothing to compare
    jac = _jacobian(lambda q: np.asarray(loop.core.law(q[: loop.nq], q[loop.nq:])["w"], dtype=float),
                    np.concatenate([y, z]), step=LAW_FD_STEP)
    ours = np.hstack([u_y, u_z])
    if np.any(np.abs(jac - ours) > 1e-5 * (1.0 + np.abs(ours))):
        raise RuntimeError("the controller's law does not follow the structure pi_robust.analysis assumes "
                           f"(v = -K e - d^): {jac.tolist()} != {ours.tolist()}")


def _fastest_rate(controller) -> float:
    return max([abs(complex(p)) for ps in controller.feedback_poles for p in ps]
               + [float(np.max(np.abs(p))) for p in controller.observer_poles()])


def sampled_loop_stability(controller, sample_time, *, input_delay=0.0):
    """Whether `controller`'s sampled loop at `sample_time` is stable on its own model, as
    :func:`design_report` reads it: ``(linearization, linear_part)``, the loop on the nominal model
    (no disturbance) linearized at its equilibrium (:func:`closed_loop_linearization`), or, where
    it has none (a trajectory reference, no regular equilibrium), the design's linear part
    (:func:`chain_linearization`, then ``linear_part`` is True). ``linearization.stable`` and
    ``.spectral_radius`` say it. The exports (``export_design``, ``export_c``) warn from it; about
    6 ms for the paper's loop. Raises ValueError, with both reasons, when neither applies (no
    regular equilibrium, and extra velocity observers, which the linear part does not cover)."""
    require_controller(controller)
    ts = real(sample_time, "sample_time", positive=True)
    lin, why = _equilibrium_or_linear_part(None, controller, ts, _delay(input_delay, ts), None)
    return lin, bool(why)


def _equilibrium_or_linear_part(plant, controller, sample_time, delay, disturbance):
    """The loop linearized at its equilibrium and "", or, where it has none, the design's linear
    part and why not; ValueError with both reasons where the linear part cannot stand for it."""
    try:
        return closed_loop_linearization(plant, controller, sample_time=sample_time, input_delay=delay,
                                         disturbance=disturbance), ""
    except NoEquilibrium as exc:  # a trajectory, or no (regular) equilibrium: the design's linear part
        why = str(exc)
    try:
        return chain_linearization(controller, sample_time=sample_time, input_delay=delay), why
    except ValueError as exc:
        raise ValueError(f"the loop has no equilibrium to linearize about ({why}), and the design's linear part "
                         f"cannot stand for it ({exc})") from None


def max_stable_sample_time(plant, controller, *, upper=None, rtol=1e-3, input_delay=0.0, disturbance=None,
                           operating_point=None, input_gain=None, linear_part=False) -> float:
    """The largest sample time at which the linearized sampled-data loop is stable [s].

    The sampled loop of :func:`closed_loop_linearization` (with `linear_part`, of
    :func:`chain_linearization`: the design's linear part, no equilibrium needed) is evaluated on
    a geometric grid of sample times (ratio 1.15) from 0.02 / w to `upper`, w the fastest observer or feedback pole
    magnitude; between the last stable and the first unstable grid point the boundary is bisected
    until the bracket is narrower than `rtol` times its lower end, which is returned (stable; the
    boundary lies within ``[Ts, Ts (1 + rtol)]``). Only the first crossing is sought: a loop that
    is unstable on an interval of sample times and stable again beyond it reports the first.

    Parameters
    ----------
    plant, controller, disturbance, operating_point, input_gain
        As for :func:`closed_loop_linearization` (`plant` None: the nominal model).
    upper : float, optional
        Largest sample time tried [s]; default 4 / w for the ZOH observer form, 40 / w for the
        current form (which stays stable far longer: 10.2 ms at 500 rad/s for the paper's design,
        against 0.246 ms).
    rtol : float, default 1e-3
        Relative tolerance of the boundary, in (0, 0.5].
    input_delay : float, default 0
        Computation delay [s]; only sample times >= it are considered.
    linear_part : bool, default False
        Analyse :func:`chain_linearization` instead (`plant`, `disturbance`, `operating_point`
        and `input_gain` must then be None: the linear part is the design's alone).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        If the loop is stable up to `upper` (raise `upper`), unstable at the smallest sample time
        tried (is the continuous loop stable?), or for the errors of
        :func:`closed_loop_linearization`.

    Examples
    --------
    >>> import pi_robust as pr
    >>> ts = max_stable_sample_time(None, pr.paper_controller(observer_bandwidth=500.0))
    >>> 2e-4 < ts < 3e-4
    True
    """
    rtol = real(rtol, "rtol", positive=True)
    if rtol > 0.5:
        raise ValueError(f"rtol must be in (0, 0.5], got {rtol!r}")
    if not isinstance(linear_part, bool):
        raise TypeError(f"linear_part must be a bool, got {linear_part!r}")
    tau = real(input_delay, "input_delay", nonnegative=True)
    if linear_part:
        given = [name for name, value in (("plant", plant), ("disturbance", disturbance),
                                          ("operating_point", operating_point), ("input_gain", input_gain))
                 if value is not None]
        if given:
            raise ValueError(f"linear_part=True analyses the design's linear part alone: {', '.join(given)} must be "
                             "None")

        require_controller(controller)
        linearization = _chain_part(controller)  # built and checked once for every sample time tried
    else:
        plant, reference, loop, names = _setup(plant, controller, disturbance, input_gain)
        v = _resolve_point(loop, operating_point, controller, plant, reference)

        def linearization(ts, delay):
            return _linearize(loop, v, ts, delay, names)
    w = _fastest_rate(controller)
    default_upper = (4.0 if getattr(controller, "observer_form", "zoh") == "zoh" else 40.0) / w
    upper = default_upper if upper is None else real(upper, "upper", positive=True)
    lowest = max(0.02 / w, tau)
    if upper <= lowest:
        raise ValueError(f"upper must exceed the smallest sample time tried ({lowest:g} s), got {upper!r}")

    def stable(ts):
        return linearization(ts, min(tau, ts)).stable

    if not stable(lowest):
        cont = linearization(None, 0.0)
        raise ValueError(
            f"the sampled loop is unstable already at sample_time = {lowest:g} s (the continuous loop is "
            f"{'stable' if cont.stable else 'unstable'}, spectral abscissa {cont.spectral_abscissa:.4g})"
        )
    lo, hi = lowest, None
    ts = lowest
    while ts < upper:
        ts = min(ts * 1.15, upper)
        if stable(ts):
            lo = ts
        else:
            hi = ts
            break
    if hi is None:
        raise ValueError(f"the sampled loop is stable up to upper = {upper:g} s; give a larger upper")
    while hi - lo > rtol * lo:
        mid = math.sqrt(lo * hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclass(frozen=True)
class StabilityInterval:
    """The interval of a true-plant parameter over which the loop holds: the loop linearized at its
    equilibrium is stable (``kind="local"``, :func:`stability_interval`), or a simulated scenario
    neither diverges nor loses its tracking (``kind="scenario"``, :func:`scenario_interval`).

    The local interval is the equilibrium's: it says nothing of the transient from the initial
    state or of large reference steps, which may leave the region where the linearization holds
    (the paper's scenario with unshaped references diverges at m = 0.79, inside the local
    interval). The scenario interval covers exactly one scenario.

    Attributes
    ----------
    parameter : str or (str, int)
        A model parameter name, or ``("input_gain", j)``.
    nominal : float
        The value the search starts from (the plant's; 1 for an input gain).
    low, high : float
        The ends of the stable interval containing `nominal`: the last stable values found, within
        `rtol` (relative) of the boundary, or the bracket end when stable up to it.
    low_reason, high_reason : str
        Why the interval ends there. Local: "unstable" (an eigenvalue crosses), "no equilibrium"
        (none found beyond). Scenario: "diverged" (the run beyond diverges), "tracking error" (its
        tracking error after the settling time exceeds the tolerance). Both: "bracket" (holds up
        to the search bracket: the true end lies beyond).
    bracket : (float, float)
        The search bracket.
    sample_time : float or None
        None for the continuous loop.
    label : str
        The parameter as printed (``"m"``, ``"input gain of u2"``).
    kind : {"local", "scenario"}
        How it was found (see above).
    """

    parameter: object
    nominal: float
    low: float
    high: float
    low_reason: str
    high_reason: str
    bracket: Tuple[float, float]
    sample_time: Optional[float]
    label: str = ""
    kind: str = "local"

    def __contains__(self, value) -> bool:
        return self.low <= value <= self.high

    def __str__(self) -> str:
        def end(value, reason, side):
            mark = {"unstable": "", "no equilibrium": " (no equilibrium beyond)", "diverged": " (diverges beyond)",
                "tracking error": " (tracking lost beyond)", "bracket": f" (holds to the {side} bracket end)"}
            return f"{value:.6g}{mark[reason]}"

        name = self.label or str(self.parameter)
        return (f"{name}: [{end(self.low, self.low_reason, 'lower')}, {end(self.high, self.high_reason, 'upper')}] "
                f"(nominal {self.nominal:.6g}; {self.low / self.nominal - 1:+.1%} / {self.high / self.nominal - 1:+.1%})"
                if self.nominal != 0 else
                f"{name}: [{end(self.low, self.low_reason, 'lower')}, {end(self.high, self.high_reason, 'upper')}] "
                f"(nominal 0)")


def _parse_parameter(plant, parameter):
    """(kind, name or input index, nominal value)."""
    if isinstance(parameter, tuple) and len(parameter) == 2 and parameter[0] == "input_gain":
        j = integer(parameter[1], "parameter[1] (input index)", minimum=0)
        if j >= plant.n_inputs:
            raise ValueError(f"parameter ('input_gain', j) needs 0 <= j < {plant.n_inputs} (inputs "
                             f"{list(plant.input_names)}), got j = {j}")
        return "input_gain", j, 1.0
    params = _parameters(plant)
    if not isinstance(parameter, str) or parameter not in params:
        raise ValueError(
            f"parameter must be one of the model's parameters {sorted(params)} or ('input_gain', j) with "
            f"0 <= j < {plant.n_inputs}, got {parameter!r}"
        )
    return "parameter", parameter, float(params[parameter])


def _scan_points(nominal, end, count):
    """`count` points from `nominal` (excluded) to `end` (included), dense near the nominal value:
    quadratic spacing in log scale when both are > 0, else in linear scale."""
    s = (np.arange(1, count + 1) / count) ** 2
    if nominal > 0 and end > 0:
        return nominal * (end / nominal) ** s
    return nominal + (end - nominal) * s


def _bracket(bracket, kind, nominal, plant=None, key=None):
    """The search range (low, high) checked; default (nominal / 100, 100 nominal), (0.01, 100)
    for an input gain. A given bracket of a model parameter must hold values the model takes
    (`plant` builds one at each end: its own check of the parameter's range)."""
    given = bracket is not None
    if bracket is None:
        bracket = (0.01, 100.0) if kind == "input_gain" else (
            (nominal / 100.0, nominal * 100.0) if nominal > 0 else (nominal - 1.0, nominal + 1.0) if nominal == 0
            else (nominal * 100.0, nominal / 100.0))
    try:
        b_lo, b_hi = bracket
    except (TypeError, ValueError):
        raise ValueError(f"bracket must be (low, high), got {bracket!r}") from None
    b_lo, b_hi = real(b_lo, "bracket[0]"), real(b_hi, "bracket[1]")
    if not b_lo < nominal < b_hi:
        raise ValueError(f"bracket must satisfy low < nominal ({nominal!r}) < high, got {bracket!r}")
    if given and kind == "parameter" and plant is not None:
        for end, value in (("low", b_lo), ("high", b_hi)):
            try:
                _with_parameter(plant, key, value)
            except ValueError as exc:
                raise ValueError(f"bracket: the model refuses {key} = {value!r} (its {end} end): {exc}") from None
    return b_lo, b_hi


def _search_options(rtol, scan):
    """The interval searches' `rtol` in (0, 1) and `scan`, an integer >= 2, checked."""
    rtol = real(rtol, "rtol")
    if not 0.0 < rtol < 1.0:
        raise ValueError(f"rtol must be in (0, 1), got {rtol!r}")
    return rtol, integer(scan, "scan", minimum=2)


def stability_interval(controller, parameter, *, plant=None, sample_time=None, input_delay=0.0, bracket=None,
                       rtol=1e-3, scan=16, disturbance=None) -> StabilityInterval:
    """The interval of a parameter of the true plant over which the loop linearized at its
    equilibrium is stable: a local interval (see :class:`StabilityInterval`); the transient from
    the initial state and large reference steps are not covered (:func:`scenario_interval`
    simulates them).

    Every other parameter stays at its value in `plant`. For each candidate value the equilibrium
    is found again (root finding from the neighbouring one) and the loop linearized there
    (:func:`closed_loop_linearization`, continuous or sampled). From the nominal value the search
    walks towards each end of `bracket` over `scan` points (dense near the nominal value); between
    the last stable and the first unstable point the boundary is bisected to `rtol`.

    Parameters
    ----------
    controller : IoLinearizingController
    parameter : str or ("input_gain", j)
        A name of ``plant.parameters`` (e.g. "m", "k", "kp" of the three-mass chain), or
        ``("input_gain", j)``: input j of the true plant multiplied by a factor (nominal 1), an
        actuator-gain mismatch only the analysis can apply.
    plant : model, optional
        The true plant around which to vary (default the controller's nominal model).
    sample_time : float, optional
        Analyse the sampled-data loop at this sample time; default the continuous loop.
    input_delay : float, default 0
        Computation delay of the sampled loop [s].
    bracket : (float, float), optional
        Search range (low < nominal < high); default (nominal / 100, 100 nominal), or (0.01, 100)
        for an input gain. For a model parameter both ends must be values the model takes (its
        own range check, e.g. m > 0), else ValueError naming bracket.
    rtol : float, default 1e-3
        Relative tolerance of each boundary, in (0, 1).
    scan : int, default 16
        Points per side before the bisection (>= 2); a narrower unstable pocket between them is
        missed.
    disturbance : sequence of float or pi_robust.Constant, optional
        Constant disturbances of the equilibrium (default zero).

    Returns
    -------
    StabilityInterval

    Raises
    ------
    ValueError
        A parameter the model does not have, a bracket that does not contain the nominal value, a
        loop unstable at the nominal value, and the errors of :func:`closed_loop_linearization`.

    Examples
    --------
    >>> import pi_robust as pr
    >>> iv = stability_interval(pr.paper_controller(), "m")
    >>> 0.41 < iv.low < 0.42 < 0.7 < iv.high < 0.8
    True
    """
    base = _check_plant(plant, controller)
    kind, key, nominal = _parse_parameter(base, parameter)
    if sample_time is not None:
        sample_time = real(sample_time, "sample_time", positive=True)
    delay = _delay(input_delay, sample_time)
    rtol, scan = _search_options(rtol, scan)
    b_lo, b_hi = _bracket(bracket, kind, nominal, base, key)
    d = _disturbance(base, disturbance)
    reference = _constant_reference(controller)

    def loop_at(value):
        if kind == "input_gain":
            gain = np.ones(base.n_inputs)
            gain[key] = value
            true = base
        else:
            gain = np.ones(base.n_inputs)
            true = _with_parameter(base, key, value)
        return _Loop(true, controller, d, gain)

    names = tuple(base.state_names) + _observer_state_names(base, controller)
    nominal_loop = loop_at(nominal)
    if len(names) != nominal_loop.n + nominal_loop.nz:
        names = tuple(base.state_names) + tuple(f"z{i}" for i in range(nominal_loop.nz))
    v0 = _resolve_point(nominal_loop, None, controller, nominal_loop.plant, reference)
    lin0 = _linearize(nominal_loop, v0, sample_time, delay, names)
    if not lin0.stable:
        raise ValueError(f"the loop is unstable at the nominal {parameter!r} = {nominal!r} "
                         f"({'spectral radius' if lin0.discrete else 'spectral abscissa'} "
                         f"{lin0.spectral_radius if lin0.discrete else lin0.spectral_abscissa:.4g}); no interval around it")

    def evaluate(value, guess):
        """(stable, equilibrium or None, reason)."""
        loop = loop_at(value)
        try:
            v = _equilibrium(loop, guess)
        except ValueError:
            return False, None, "no equilibrium"
        return _linearize(loop, v, sample_time, delay, names).stable, v, "unstable"

    def side(end):
        last, last_v = nominal, v0
        for p in _scan_points(nominal, end, scan):
            ok, v, reason = evaluate(p, last_v)
            if ok:
                last, last_v = p, v
                continue
            bad = p
            while abs(bad - last) > rtol * max(abs(last), abs(bad)):
                mid = math.sqrt(last * bad) if last > 0 and bad > 0 else 0.5 * (last + bad)
                ok, v, why = evaluate(mid, last_v)
                if ok:
                    last, last_v = mid, v
                else:
                    bad, reason = mid, why
            return last, reason
        return last, "bracket"

    low, low_reason = side(b_lo)
    high, high_reason = side(b_hi)
    return StabilityInterval(parameter=parameter, nominal=nominal, low=float(low), high=float(high),
                             low_reason=low_reason, high_reason=high_reason, bracket=(b_lo, b_hi),
                             sample_time=sample_time,
                             label=key if kind == "parameter" else f"input gain of {base.input_names[key]}")


@dataclass(frozen=True)
class DesignReport:
    """What :func:`design_report` found; ``str(report)`` is the readable printout.

    Attributes
    ----------
    design : str
        ``repr`` of the controller.
    plant : str
        ``repr`` of the true plant analysed.
    feedback_poles : tuple
        Per output chain (eq. 31, 32).
    observer_poles : tuple of ndarray
        Per observer: chains in output order, then extra velocity observers (eq. 13).
    observer_names : tuple of str
    linearization : ClosedLoopLinearization
        At the equilibrium; sampled when a sample time was given. For a loop with no equilibrium
        (see `no_equilibrium`) the design's linear part (:func:`chain_linearization`).
    continuous_abscissa : float
        Spectral abscissa of the continuous loop.
    max_sample_time : float or None
        :func:`max_stable_sample_time` (None if it could not be bracketed; see `notes`).
    intervals : tuple of StabilityInterval
        Each model parameter, then the input gain of each input: the local intervals (the loop
        linearized at its equilibrium); empty for a loop with no equilibrium.
    scenario_intervals : tuple of StabilityInterval
        The same, for the simulated scenario (:func:`scenario_interval`); empty without one.
    scenario : str
        The scenario simulated, as printed.
    disturbance : tuple of float
        The constant disturbances of the equilibrium.
    max_condition : float
        The largest 2-norm condition number of the model's Gamma on the operating region.
    max_condition_state : ndarray
        Where it occurs.
    region : str
        What the operating region is.
    notes : tuple of str
    no_equilibrium : str
        Why the loop has no equilibrium to linearize about (its reference is a trajectory, none
        was found, the law is singular at it), when it has none; empty otherwise.
    """

    design: str
    plant: str
    feedback_poles: tuple
    observer_poles: tuple
    observer_names: Tuple[str, ...]
    linearization: ClosedLoopLinearization
    continuous_abscissa: float
    max_sample_time: Optional[float]
    intervals: Tuple[StabilityInterval, ...]
    max_condition: float
    max_condition_state: np.ndarray
    region: str
    sample_time: Optional[float]
    input_delay: float
    notes: Tuple[str, ...] = ()
    scenario_intervals: Tuple[StabilityInterval, ...] = ()
    scenario: str = ""
    disturbance: Tuple[float, ...] = ()
    no_equilibrium: str = ""

    def __str__(self) -> str:
        def poles(ps):
            ps = np.asarray(ps)
            uniq = []
            for p in ps:
                text = f"{p.real:.4g}" if abs(p.imag) < 1e-9 * max(1.0, abs(p)) else f"{p.real:.4g}{p.imag:+.4g}j"
                uniq.append(text)
            return ", ".join(uniq)

        lin = self.linearization
        lines = ["pi_robust design report", "=" * 23, f"design: {self.design}", f"true plant: {self.plant}", ""]
        lines.append("feedback poles (eq. 31, 32):")
        for i, ps in enumerate(self.feedback_poles):
            lines.append(f"  chain {i + 1}: {poles(np.array(ps, dtype=complex))}")
        lines.append("observer poles (eq. 13):")
        for name, ps in zip(self.observer_names, self.observer_poles):
            lines.append(f"  {name}: {poles(ps)}  (|p| = {np.max(np.abs(ps)):.4g} rad/s)")
        lines.append("")
        d = ", ".join(f"{v:g}" for v in self.disturbance)
        if self.no_equilibrium:
            lines.append(f"no equilibrium: {self.no_equilibrium}")
            lines.append("analysed: the design's linear part (each output chain y^(r) = v + d, its observer, "
                         "v = -K e - d^; chain_linearization), the loop of every trajectory of the nominal plant in "
                         "continuous time; sampled, v is held where the controller holds u, and the drift of alpha "
                         "and Gamma within a sample is left out")
        else:
            lines.append(f"operating point (the equilibrium under the constant disturbance d = ({d})): " + ", ".join(
                f"{n} = {v:.6g}" for n, v in zip(lin.state_names, lin.operating_point) if "^" not in n)
                + "; u = " + ", ".join(f"{v:.6g}" for v in lin.input))
        lines.append(f"continuous closed loop: spectral abscissa {self.continuous_abscissa:.6g} 1/s "
                     f"({'stable' if self.continuous_abscissa < 0 else 'UNSTABLE'})")
        if self.sample_time is not None:
            delay = f", input delay {self.input_delay:g} s" if self.input_delay else ""
            lines.append(f"sampled loop at Ts = {self.sample_time:g} s{delay}: spectral radius "
                         f"{lin.spectral_radius:.6g} ({'stable' if lin.stable else 'UNSTABLE'})")
        if self.max_sample_time is not None:
            form = "current-form observers" if "observer_form='current'" in self.design else "ZOH observers"
            lines.append(f"largest stable sample time ({form}): {self.max_sample_time * 1e3:.4g} ms")
        lines.append("")
        where = "continuous loop" if self.sample_time is None else f"sampled loop, Ts = {self.sample_time:g} s"
        lines.append(f"stability intervals of the true plant, each parameter alone (the others nominal; {where}):")
        if self.no_equilibrium:
            lines.append("  local: not given -- they linearize the loop at an equilibrium, which it has not")
        else:
            lines.append("  local: the loop linearized at the equilibrium above; it covers small deviations from it,")
            lines.append("  not the transient from the initial state or large reference steps")
            lines += ["  " + row for row in _interval_table(self.intervals)]
        if self.scenario_intervals:
            lines.append(f"  scenario: {self.scenario}")
            lines += ["  " + row for row in _interval_table(self.scenario_intervals)]
        elif self.scenario:
            lines.append(f"  scenario: {self.scenario}")
            lines.append("  no scenario interval could be found (see the notes below)")
        lines.append("")
        state = ", ".join(f"{v:.4g}" for v in self.max_condition_state)
        lines.append(f"largest condition number of Gamma on {self.region}: {self.max_condition:.4g} at x = ({state})")
        for note in self.notes:
            lines.append(f"note: {note}")
        return "\n".join(lines)


#: Refinement points per side and round of :func:`scenario_interval` (one batch per round).
_REFINE = 8


def scenario_interval(scenario, parameter, *, t_final, dt, settling_time=None, tolerance=None, bracket=None,
                      rtol=1e-3, scan=16, threads=None) -> StabilityInterval:
    """The interval of a parameter of the true plant over which `scenario`, simulated, holds.

    A run holds when it does not diverge and, for every controlled output, its largest tracking
    error over ``t >= settling_time`` is at most `tolerance`. From the scenario's plant the search
    walks towards each end of `bracket` over `scan` points (dense near the nominal value, as
    :func:`stability_interval` does), then narrows the step between the last value that holds and
    the first that does not to `rtol`, each round simulating 8 points per side. Every round is one
    :func:`pi_robust.batch.simulate_batch` call, so the runs share the C++ threads and SIMD lanes:
    for the paper's 2 s scenario about 80 runs, a few seconds.

    Unlike the local interval this one covers the whole run -- the start from `scenario.x0`, the
    reference steps, the disturbances -- and nothing else: another scenario has its own.

    Parameters
    ----------
    scenario : pi_robust.batch.Scenario
        The run: controller, true plant (the values varied from), disturbances, initial state,
        sample time, noise, faults.
    parameter : str or ("input_gain", j)
        A name of ``scenario.plant.parameters``, or ``("input_gain", j)``: input j of the true
        plant multiplied by a factor (nominal 1; simulated as an
        :class:`~pi_robust.faults.ActuatorGain` from t = 0).
    t_final, dt : float
        The run's length and RK4 step [s].
    settling_time : float, optional
        Where the tracking is judged from [s]; default t_final / 2.
    tolerance : float or array_like, optional
        The largest tracking error [output units] a run that holds may have, one value or one per
        output; default 10 times the scenario's own (at the nominal value), per output.
        ``float("inf")``: a run holds unless it diverges.
    bracket : (float, float), optional
        Search range (low < nominal < high); default (nominal / 100, 100 nominal), (0.01, 100)
        for an input gain. For a model parameter both ends must be values the model takes (its
        own range check, e.g. m > 0), else ValueError naming bracket.
    rtol : float, default 1e-3
        Relative width each end is narrowed to, in (0, 1).
    scan : int, default 16
        Points per side before the narrowing (>= 2); a narrower failing pocket between them is
        missed.
    threads : int, optional
        C++ threads (default all cores).

    Returns
    -------
    StabilityInterval
        With ``kind="scenario"``; reasons "diverged", "tracking error" or "bracket".

    Raises
    ------
    TypeError
        `scenario` is not a Scenario.
    ValueError
        A parameter the model does not have, a bracket that does not contain the nominal value, a
        scenario that does not hold at the nominal value, and the errors of ``simulate_batch``.

    Examples
    --------
    >>> import pi_robust as pr
    >>> from pi_robust.batch import Scenario
    >>> s = Scenario(pr.ThreeMassChain(), pr.paper_controller(), disturbance=pr.examples.paper_disturbance())
    >>> iv = scenario_interval(s, "m", t_final=2.0, dt=1e-4, settling_time=1.0)   # doctest: +SKIP
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a pi_robust.batch.Scenario, got {type(scenario).__name__}")
    t_final = real(t_final, "t_final", positive=True)
    settling_time = 0.5 * t_final if settling_time is None else real(settling_time, "settling_time", nonnegative=True)
    base = scenario.plant
    kind, key, nominal = _parse_parameter(base, parameter)
    b_lo, b_hi = _bracket(bracket, kind, nominal, base, key)
    rtol, scan = _search_options(rtol, scan)
    outputs = list(base.output_names)
    tol = None if tolerance is None else _tolerance(tolerance, len(outputs))

    def variant(value):
        if kind == "input_gain":
            return dataclasses.replace(scenario, faults=tuple(scenario.faults) + (ActuatorGain(key, value, 0.0),))
        return dataclasses.replace(scenario, plant=_with_parameter(base, key, value))

    def errors(values):
        """(diverged, per-output largest tracking error) of the runs at `values`."""
        out = simulate_batch([variant(v) for v in values], t_final=t_final, dt=dt, settling_time=settling_time,
                             threads=threads, progress=False)
        err = np.column_stack([out.table[f"max_abs_tracking_error_{o}"] for o in outputs])
        return np.asarray(out.table["diverged"]), err

    diverged, err0 = errors([nominal])
    if diverged[0]:
        raise ValueError(f"scenario: the run diverges at the nominal {parameter!r} = {nominal!r}; no interval around it")
    if tolerance is None:
        tol = 10.0 * np.maximum(err0[0], 1e-12)
    else:
        if np.any(err0[0] > tol):
            raise ValueError(f"scenario: the tracking error at the nominal {parameter!r} = {nominal!r} "
                             f"({err0[0].tolist()}) already exceeds the tolerance {tol.tolist()}")

    def verdicts(values):
        """(holds, reason) per value."""
        div, err = errors(values)
        ok = ~div & np.all(err <= tol, axis=1)
        return ok, np.where(div, "diverged", "tracking error")

    # scan both sides in one batch: the first failing point of each side from the nominal value
    sides = [_scan_points(nominal, b_lo, scan), _scan_points(nominal, b_hi, scan)]
    ok, why = verdicts(np.concatenate(sides))
    state = []  # per side: [last holding, first failing, reason] (failing None: holds to the bracket)
    for j, points in enumerate(sides):
        part, reasons = ok[j * scan:(j + 1) * scan], why[j * scan:(j + 1) * scan]
        first = int(np.argmin(part)) if not part.all() else None
        last = nominal if first in (None, 0) else points[first - 1]
        state.append([last if first is not None else points[-1], None if first is None else points[first],
                      "bracket" if first is None else str(reasons[first])])

    def narrow(last, bad):
        return abs(bad - last) > rtol * max(abs(last), abs(bad))

    while any(bad is not None and narrow(last, bad) for last, bad, _ in state):
        active = [j for j, (last, bad, _) in enumerate(state) if bad is not None and narrow(last, bad)]
        grids = []
        for j in active:
            last, bad, _ = state[j]
            f = np.arange(1, _REFINE + 1) / (_REFINE + 1)
            grids.append(last * (bad / last) ** f if last > 0 and bad > 0 else last + (bad - last) * f)
        ok, why = verdicts(np.concatenate(grids))
        for n, j in enumerate(active):
            part, reasons = ok[n * _REFINE:(n + 1) * _REFINE], why[n * _REFINE:(n + 1) * _REFINE]
            first = int(np.argmin(part)) if not part.all() else None
            if first is None:
                state[j][0] = grids[n][-1]
            else:
                if first > 0:
                    state[j][0] = grids[n][first - 1]
                state[j][1], state[j][2] = grids[n][first], str(reasons[first])
    (low, _, low_reason), (high, _, high_reason) = state
    return StabilityInterval(parameter=parameter, nominal=nominal, low=float(low), high=float(high),
                             low_reason=low_reason, high_reason=high_reason, bracket=(b_lo, b_hi),
                             sample_time=scenario.sample_time,
                             label=key if kind == "parameter" else f"input gain of {base.input_names[key]}",
                             kind="scenario")


def _tolerance(tolerance, n: int) -> np.ndarray:
    """scenario_interval's `tolerance` as n values > 0: one real number (inf allowed) or n finite
    ones."""
    if is_real_scalar(tolerance):
        tol = np.full(n, float(tolerance))
    elif isinstance(tolerance, (list, tuple, np.ndarray)):
        tol = vector(tolerance, "tolerance", n)
    else:
        raise TypeError(f"tolerance must be a real number > 0 (inf allowed) or {n} of them (one per output), got "
                        f"{tolerance!r} of type {type(tolerance).__name__}")
    if np.any(~(tol > 0)):
        raise ValueError(f"tolerance must be > 0 (inf allowed), got {np.asarray(tolerance).tolist()}")
    return tol


def _interval_table(intervals) -> list:
    """The intervals as aligned rows: parameter, nominal, low, why, high, why."""
    rows = [("parameter", "nominal", "low", "ends because", "high", "ends because")]
    for iv in intervals:
        rows.append((iv.label or str(iv.parameter), f"{iv.nominal:.6g}", f"{iv.low:.6g}", iv.low_reason,
                     f"{iv.high:.6g}", iv.high_reason))
    widths = [max(len(r[c]) for r in rows) for c in range(6)]
    right = (False, True, True, False, True, False)
    return ["  ".join(cell.rjust(w) if r else cell.ljust(w) for cell, w, r in zip(row, widths, right)).rstrip()
            for row in rows]


def design_report(controller, plant=None, sample_time=None, *, input_delay=0.0, disturbance=None,
                  t_final=None, scenario=None, scenario_t_final=None, scenario_dt=None,
                  scenario_settling_time=None) -> DesignReport:
    """Observer and feedback poles, the stability of the loop, its largest stable sample time,
    the stability interval of every model parameter and input gain, and the conditioning of the
    decoupling matrix, in one report (``print(report)``).

    Parameters
    ----------
    controller : IoLinearizingController
    plant : model, optional
        The true plant (default the controller's nominal model).
    sample_time : float, optional
        Analyse the sampled loop at this sample time (default continuous).
    input_delay : float, default 0
        Computation delay of the sampled loop [s].
    disturbance : sequence of float or pi_robust.Constant, optional
        Constant disturbances of the equilibrium (default zero).
    t_final : float, optional
        Length [s] of the simulated run from rest whose states make the operating region for the
        condition number of Gamma (eq. 4); default 15 over the slowest feedback pole magnitude.
    scenario : pi_robust.batch.Scenario, optional
        A run to simulate: the report then gives, next to each local interval, the interval over
        which this scenario holds (:func:`scenario_interval`, default tolerance).
    scenario_t_final, scenario_dt : float
        The scenario's length and RK4 step [s] (needed with `scenario`): finite, > 0,
        `scenario_t_final` an integer multiple of `scenario_dt`; checked at the call.
    scenario_settling_time : float, optional
        Where its tracking is judged from [s], in [0, scenario_t_final]; default half of
        `scenario_t_final`.

    Returns
    -------
    DesignReport
        A parameter whose scenario interval cannot be found (e.g. the run diverges at the nominal
        plant) has none in ``scenario_intervals``; the reason is in ``notes``, and the printout
        says when the scenario gave no interval at all.

    Raises
    ------
    TypeError, ValueError
        For an argument of the wrong type or out of range (the message names it), a scenario
        without its `scenario_t_final` and `scenario_dt`.
    """
    plant = _check_plant(plant, controller)
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a pi_robust.batch.Scenario or None, got {type(scenario).__name__}")
        if scenario_t_final is None or scenario_dt is None:
            raise ValueError("scenario needs scenario_t_final and scenario_dt (the run's length and RK4 step)")
        scenario_dt = real(scenario_dt, "scenario_dt", positive=True)
        scenario_t_final = real(scenario_t_final, "scenario_t_final", positive=True)
        multiple_of(scenario_t_final, scenario_dt, "scenario_t_final", "scenario_dt")
        if scenario_settling_time is not None:
            scenario_settling_time = real(scenario_settling_time, "scenario_settling_time", nonnegative=True)
            if scenario_settling_time > scenario_t_final:
                raise ValueError(f"scenario_settling_time must lie in [0, scenario_t_final = {scenario_t_final!r}], "
                                 f"got {scenario_settling_time!r}")
    if sample_time is not None:
        sample_time = real(sample_time, "sample_time", positive=True)
    delay = _delay(input_delay, sample_time)
    notes = []
    d = _disturbance(plant, disturbance)
    lin, why = _equilibrium_or_linear_part(plant, controller, sample_time, delay, disturbance)
    linear_part = bool(why)
    if linear_part:
        cont = lin if sample_time is None else chain_linearization(controller)
    else:
        cont = lin if sample_time is None else closed_loop_linearization(plant, controller, disturbance=disturbance)
    try:
        ts_max = max_stable_sample_time(None if linear_part else plant, controller,
                                        input_delay=delay if sample_time is not None else 0.0,
                                        disturbance=None if linear_part else disturbance, linear_part=linear_part)
    except ValueError as exc:
        ts_max = None
        notes.append(f"largest stable sample time: {exc}")
    intervals = []
    targets = list(_parameters(plant)) + [("input_gain", j) for j in range(plant.n_inputs)]
    for target in [] if linear_part else targets:
        try:
            intervals.append(stability_interval(controller, target, plant=plant, sample_time=sample_time,
                                                input_delay=delay, disturbance=disturbance))
        except ValueError as exc:
            notes.append(f"interval of {target!r}: {exc}")
    scenario_intervals, described = [], ""
    if scenario is not None:
        settle = 0.5 * scenario_t_final if scenario_settling_time is None else scenario_settling_time
        for target in targets:
            try:
                scenario_intervals.append(scenario_interval(scenario, target, t_final=scenario_t_final, dt=scenario_dt,
                                                            settling_time=settle))
            except ValueError as exc:
                notes.append(f"scenario interval of {target!r}: {exc}")
        described = (f"{scenario.label or repr(scenario)} simulated for {scenario_t_final:g} s; it holds while it does not diverge and "
                     f"its tracking error after {settle:g} s stays within 10x the nominal plant's")

    slowest = min(abs(complex(p)) for ps in controller.feedback_poles for p in ps)
    w = _fastest_rate(controller)
    dt = min(1e-4, 0.25 / w)
    t_final = 15.0 / slowest if t_final is None else real(t_final, "t_final", positive=True)
    steps = max(1, int(math.ceil(t_final / dt)))
    start = "the model's operating point" if linear_part else "the equilibrium"
    states = [_model_operating_point(plant) if linear_part else lin.operating_point[: plant.n_states]]
    region = start
    try:
        res = simulate(plant, controller, t_final=steps * dt, dt=dt, disturbance=[Constant(v) for v in d],
                       record_every=max(1, steps // 2000))
        states += list(res.x.T)
        region = (f"the continuous run from the operating point along the reference ({steps * dt:.3g} s)" if linear_part
                  else f"the continuous run from rest to the reference ({steps * dt:.3g} s) and the equilibrium")
    except SimulationDiverged as exc:
        notes.append(f"the continuous run from rest diverged ({exc}); Gamma evaluated at {start} only")
    conds = [np.linalg.cond(controller.plant.decoupling_matrix(x)) for x in states]
    k = int(np.argmax(conds))

    coords = tuple(controller.plant.output_coordinates) + tuple(controller.plant.extra_coordinates)
    kinds = ["chain"] * controller.plant.n_outputs + ["extra velocity"] * len(controller.plant.extra_coordinates)
    names = tuple(f"{kind} observer on {controller.plant.state_names[c]}" for kind, c in zip(kinds, coords))
    return DesignReport(
        design=repr(controller), plant=repr(plant), feedback_poles=controller.feedback_poles,
        observer_poles=controller.observer_poles(), observer_names=names, linearization=lin,
        continuous_abscissa=float(cont.spectral_abscissa), max_sample_time=ts_max, intervals=tuple(intervals),
        max_condition=float(conds[k]), max_condition_state=_frozen(states[k]), region=region,
        sample_time=sample_time, input_delay=delay, notes=tuple(notes), scenario_intervals=tuple(scenario_intervals),
        scenario=described, disturbance=tuple(float(v) for v in d), no_equilibrium=why)


def main_analyze(argv: Optional[Sequence[str]] = None) -> int:
    """``pi-robust analyze``: print the design report of the paper's design (section 5).

    Returns the exit status (0, or 2 with the error on stderr for bad arguments). `argv` is
    the list of command-line arguments (default ``sys.argv[1:]``); anything but a sequence of
    str (a bare str, a number) is a TypeError.
    """
    if argv is not None:
        if isinstance(argv, (str, bytes)) or not isinstance(argv, Sequence):
            raise TypeError(f"argv must be a sequence of str (e.g. ['--no-scenario']) or None, got {argv!r}")
        for i, a in enumerate(argv):
            if not isinstance(a, str):
                raise TypeError(f"argv must be a sequence of str, got {a!r} of type {type(a).__name__} at index {i}")
    parser = argparse.ArgumentParser(
        prog="pi-robust analyze",
        description="Stability analysis of the paper's design: poles, largest stable sample time, "
                    "robustness intervals of m, k, kp and the input gains (local, at the equilibrium, and for "
                    "the paper's scenario simulated), conditioning of Gamma.")
    parser.add_argument("--observer", choices=("pi", "luenberger"), default="pi",
                        help="the proposed design (PI-observers) or the classical one (Luenberger); default pi")
    parser.add_argument("--observer-bandwidth", type=float, default=None, metavar="W",
                        help="observer bandwidth [rad/s] (default the paper design's 500)")
    parser.add_argument("--sample-time", type=float, default=None, metavar="TS",
                        help="analyse the sampled loop at this sample time [s] (default continuous)")
    parser.add_argument("--input-delay", type=float, default=0.0, metavar="TAU",
                        help="computation delay of the sampled loop [s] (default 0)")
    parser.add_argument("--observer-form", choices=("zoh", "current"), default="zoh",
                        help="observer form of the sampled loop (default zoh)")
    parser.add_argument("--no-scenario", action="store_true",
                        help="skip the intervals of the paper's scenario simulated (a few seconds)")
    args = parser.parse_args(argv)
    try:
        overrides = {} if args.observer_bandwidth is None else {"observer_bandwidth": args.observer_bandwidth}
        overrides["observer_form"] = args.observer_form
        ctrl = paper_controller(args.observer, **overrides)
        scenario = None if args.no_scenario else Scenario(
            ctrl.plant, ctrl, disturbance=paper_disturbance(), sample_time=args.sample_time,
            input_delay=args.input_delay or None,
            label="the paper's scenario (from rest, unshaped references, d = (5, 10 sin 5t, 20 sin 10t))")
        # the equilibrium under the constant part of the paper's disturbance (d1 = 5; the sines
        # have none); the scenario runs the whole disturbance from rest, unshaped references
        report = design_report(ctrl, sample_time=args.sample_time, input_delay=args.input_delay,
                               disturbance=(5.0, 0.0, 0.0), scenario=scenario, scenario_t_final=PAPER["t_final"],
                               scenario_dt=PAPER["dt"], scenario_settling_time=1.0)
    except (ValueError, TypeError) as exc:
        print(f"pi-robust analyze: error: {exc}", file=sys.stderr)
        return 2
    print(report)
    return 0
