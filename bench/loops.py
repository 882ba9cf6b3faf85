"""The paper's closed loop written independently of pi_robust, the way a user of each tool would.

Every implementation here integrates the same joint ODE as pi_robust's continuous-time mode
(cpp/include/pi_robust/simulation.hpp): X = [x (6 plant states); z (11 observer states)],

    plant (eq. 23)           m q'' = spring forces + [u1, u2, 0] + d(t)
    observers (eq. 28-30)    z_k' = A_e z_k + B_e w_k + L_k (y_k - z_k[0])   per observer k
    law (eq. 26, 27, 31, 32) v = -K e - eta^,  u = Gamma(x^)^-1 (v - alpha(x^)),
                             w = (v1, v2, f2(x^) + u2/m),

evaluated at every RK4 stage. Observer layout as in C++: [x1^, x1^', eta1^ | x3^, x3^', x3^'',
x3^''', eta2^ | x2^, x2^', eta3^]. The numbers (gains, references, disturbance) come from
:class:`Problem`, which takes them from pi_robust's own design functions so that nothing here
can silently drift from the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

N_PLANT = 6
N_OBS = 11
N_JOINT = N_PLANT + N_OBS
OBS_OFFSET = (0, 3, 8)  # start of each observer in z
OBS_ORDER = (2, 4, 2)
OBS_COORD = (0, 2, 1)  # which displacement each observer watches (x1, x3, x2)
P_PLANT_M = 27  # Problem.params(): index of the true plant's mass (the rest is the nominal design)


@dataclass(frozen=True)
class Problem:
    """The benchmark scenario: the paper's example with the brief's numbers."""

    m: float = 0.5
    k: float = 217.0
    kp: float = 63.5
    reference: tuple = (0.25, 0.3)
    feedback_poles: tuple = ((-10.0, -10.0), (-50.0,) * 4)
    bandwidth: float = 500.0
    # d1 = 5, d2 = 10 sin 5t, d3 = 20 sin 10t
    d_const: float = 5.0
    d2_amp: float = 10.0
    d2_omega: float = 5.0
    d3_amp: float = 20.0
    d3_omega: float = 10.0
    K1: np.ndarray = field(init=False, repr=False, compare=False)
    K2: np.ndarray = field(init=False, repr=False, compare=False)
    L: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        import pi_robust as pr

        object.__setattr__(self, "K1", pr.chain_feedback_gains(self.feedback_poles[0]))
        object.__setattr__(self, "K2", pr.chain_feedback_gains(self.feedback_poles[1]))
        gains = tuple(pr.pi_observer_gains(r, bandwidth=self.bandwidth) for r in OBS_ORDER)
        object.__setattr__(self, "L", gains)

    @property
    def L_flat(self) -> np.ndarray:
        return np.concatenate(self.L)

    def params(self, plant_m: float = None) -> np.ndarray:
        """Everything numeric in one flat array (for the numba kernel). `plant_m`: the true
        plant's mass (default: the nominal m the controller is designed for), at P[P_PLANT_M]."""
        return np.concatenate([
            [self.m, self.k, self.kp, self.reference[0], self.reference[1],
             self.d_const, self.d2_amp, self.d2_omega, self.d3_amp, self.d3_omega],
            self.K1, self.K2, self.L_flat, [self.m if plant_m is None else plant_m],
        ])

    def pi_robust_controller(self):
        import pi_robust as pr

        return pr.IoLinearizingController(
            pr.ThreeMassChain(self.m, self.k, self.kp), self.feedback_poles, observer="pi",
            observer_gains=list(self.L), reference=self.reference)


# ------------------------------------------------------------------------------------------
# NumPy: the joint ODE as a plain Python function on numpy arrays (what solve_ivp users write)
# ------------------------------------------------------------------------------------------
def _extended_chain(order):
    n = order + 1
    A = np.eye(n, k=1)
    B = np.zeros(n)
    B[order - 1] = 1.0
    return A, B


class NumpyModel:
    """f(t, X) for the joint ODE, written with numpy arrays for the observers."""

    def __init__(self, p: Problem):
        self.p = p
        self.inv_m = 1.0 / p.m
        self.obs = []
        for off, r, L in zip(OBS_OFFSET, OBS_ORDER, p.L):
            A, B = _extended_chain(r)
            self.obs.append((slice(N_PLANT + off, N_PLANT + off + r + 1), A, B, np.asarray(L, float)))

    def disturbance(self, t):
        p = self.p
        return np.array([p.d_const, p.d2_amp * math.sin(p.d2_omega * t), p.d3_amp * math.sin(p.d3_omega * t)])

    def drift(self, q):
        """Nominal accelerations f(q) (eq. 23 with u = d = 0, divided by m)."""
        p = self.p
        x1, x2, x3 = q
        d21, d32 = x2 - x1, x3 - x2
        return self.inv_m * np.array([
            p.k * (-2.0 * x1 + x2) + p.kp * (-x1 ** 3 + d21 ** 3),
            p.k * (x1 - 2.0 * x2 + x3) + p.kp * (d32 ** 3 - d21 ** 3),
            -p.k * d32 - p.kp * d32 ** 3,
        ])

    def law(self, y, z):
        """u and the observer inputs w from the measurements y = (x1, x2, x3) and observers z."""
        p = self.p
        K1, K2 = p.K1, p.K2
        x_hat = np.array([y[0], y[1], y[2], z[1], z[9], z[4]])
        v1 = -(K1[0] * (y[0] - p.reference[0]) + K1[1] * z[1] + z[2])
        v2 = -(K2[0] * (y[2] - p.reference[1]) + K2[1] * z[4] + K2[2] * z[5] + K2[3] * z[6] + z[7])
        f = self.drift(x_hat[:3])
        d23, w23 = x_hat[1] - x_hat[2], x_hat[4] - x_hat[5]
        c = self.inv_m * (p.k + 3.0 * p.kp * d23 * d23)
        alpha1 = f[0]
        alpha2 = 6.0 * p.kp * self.inv_m * d23 * w23 * w23 + c * (f[1] - f[2])
        gamma = np.array([self.inv_m, c * self.inv_m])
        u = (np.array([v1, v2]) - np.array([alpha1, alpha2])) / gamma
        w = np.array([v1, v2, f[1] + self.inv_m * u[1]])
        return u, w

    def rhs(self, t, X):
        x = X[:N_PLANT]
        y = x[:3]
        z = X[N_PLANT:]
        u, w = self.law(y, z)
        dX = np.empty(N_JOINT)
        f = self.drift(y)
        d = self.disturbance(t)
        dX[:3] = x[3:]
        dX[3] = f[0] + self.inv_m * (u[0] + d[0])
        dX[4] = f[1] + self.inv_m * (u[1] + d[1])
        dX[5] = f[2] + self.inv_m * d[2]
        for k, (sl, A, B, L) in enumerate(self.obs):
            zk = X[sl]
            dX[sl] = A @ zk + B * w[k] + L * (y[OBS_COORD[k]] - zk[0])
        return dX


def numpy_rk4(model: NumpyModel, X0, dt, steps, record_every):
    """Hand-written fixed-step RK4 of the joint ODE; returns (t, X) with X shaped (17, records)."""
    f = model.rhs
    X = np.array(X0, dtype=float)
    n_rec = steps // record_every + 1
    T = np.empty(n_rec)
    out = np.empty((N_JOINT, n_rec))
    col = 0
    h2 = 0.5 * dt
    for i in range(steps + 1):
        t = i * dt
        if i % record_every == 0:
            T[col] = t
            out[:, col] = X
            col += 1
        if i == steps:
            break
        k1 = f(t, X)
        k2 = f(t + h2, X + h2 * k1)
        k3 = f(t + h2, X + h2 * k2)
        k4 = f(t + dt, X + dt * k3)
        X = X + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
    return T, out


# ------------------------------------------------------------------------------------------
# numba: the same RK4 with scalar kernels, @njit on the whole loop
# ------------------------------------------------------------------------------------------
def make_numba_rk4():
    """Compile lazily (importing numba is itself slow). Returns the jitted loop
    ``loop(params, X0, dt, steps, record_every) -> (T, X)``."""
    return make_numba_kernels().loop


def make_numba_kernels():
    """The jitted pieces (new functions, compiled on first call): ``rhs(t, X, P, dX)``, the
    logged ``loop`` of :func:`make_numba_rk4` and ``metrics_loop(P_all, X0, dt, steps, i_start,
    r1, r2) -> (runs, 2)``, the same RK4 over the rows of P_all keeping two tracking metrics
    (bench/batch.py). ``P`` is
    :meth:`Problem.params`: the nominal model (m, k, kp) for the law, the true plant's mass at
    P[P_PLANT_M] (equal to the nominal one in bench/run.py; bench/batch.py spreads it)."""
    from types import SimpleNamespace

    from numba import njit

    @njit(cache=False, fastmath=False)
    def rhs(t, X, P, dX):
        m, k, kp, r1, r2 = P[0], P[1], P[2], P[3], P[4]
        dc, a2, w2, a3, w3 = P[5], P[6], P[7], P[8], P[9]
        # K1 = P[10:12], K2 = P[12:16], L = P[16:27]
        inv_m = 1.0 / m
        y0, y1, y2 = X[0], X[1], X[2]
        z = X[6:]
        # law from x^ = (y, z1, z9, z4)
        xh3, xh4, xh5 = z[1], z[9], z[4]
        v1 = -(P[10] * (y0 - r1) + P[11] * z[1] + z[2])
        v2 = -(P[12] * (y2 - r2) + P[13] * z[4] + P[14] * z[5] + P[15] * z[6] + z[7])
        d21 = y1 - y0
        d32 = y2 - y1
        # spring forces; f = forces / m (the nominal m for the law, the true one for the plant)
        s0 = k * (-2.0 * y0 + y1) + kp * (-y0 * y0 * y0 + d21 * d21 * d21)
        s1 = k * (y0 - 2.0 * y1 + y2) + kp * (d32 * d32 * d32 - d21 * d21 * d21)
        s2 = -k * d32 - kp * d32 * d32 * d32
        f0 = inv_m * s0
        f1 = inv_m * s1
        f2 = inv_m * s2
        d23 = y1 - y2
        w23 = xh4 - xh5
        c = inv_m * (k + 3.0 * kp * d23 * d23)
        alpha1 = f0
        alpha2 = 6.0 * kp * inv_m * d23 * w23 * w23 + c * (f1 - f2)
        u0 = (v1 - alpha1) / inv_m
        u1 = (v2 - alpha2) / (c * inv_m)
        wv0 = v1
        wv1 = v2
        wv2 = f1 + inv_m * u1
        # plant: x^ and x share the measured positions, so the forces are the same; divided by
        # the true mass (equal to the nominal one in bench/run.py: then fp* = f* to the bit)
        inv_mp = 1.0 / P[P_PLANT_M]
        fp0 = inv_mp * s0
        fp1 = inv_mp * s1
        fp2 = inv_mp * s2
        dX[0] = X[3]
        dX[1] = X[4]
        dX[2] = X[5]
        dX[3] = fp0 + inv_mp * (u0 + dc)
        dX[4] = fp1 + inv_mp * (u1 + a2 * math.sin(w2 * t))
        dX[5] = fp2 + inv_mp * (a3 * math.sin(w3 * t))
        # observers
        for kk in range(3):
            if kk == 0:
                off, r, yk, wk = 0, 2, y0, wv0
            elif kk == 1:
                off, r, yk, wk = 3, 4, y2, wv1
            else:
                off, r, yk, wk = 8, 2, y1, wv2
            n = r + 1
            e = yk - z[off]
            for i in range(n - 1):
                dX[6 + off + i] = z[off + i + 1] + P[16 + off + i] * e
            dX[6 + off + n - 1] = P[16 + off + n - 1] * e
            dX[6 + off + r - 1] += wk

    @njit(cache=False, fastmath=False)
    def loop(P, X0, dt, steps, record_every):
        n = X0.size
        X = X0.copy()
        n_rec = steps // record_every + 1
        T = np.empty(n_rec)
        out = np.empty((n, n_rec))
        k1 = np.empty(n)
        k2 = np.empty(n)
        k3 = np.empty(n)
        k4 = np.empty(n)
        S = np.empty(n)
        h2 = 0.5 * dt
        col = 0
        for i in range(steps + 1):
            t = i * dt
            if i % record_every == 0:
                T[col] = t
                out[:, col] = X
                col += 1
            if i == steps:
                break
            rhs(t, X, P, k1)
            for j in range(n):
                S[j] = X[j] + h2 * k1[j]
            rhs(t + h2, S, P, k2)
            for j in range(n):
                S[j] = X[j] + h2 * k2[j]
            rhs(t + h2, S, P, k3)
            for j in range(n):
                S[j] = X[j] + dt * k3[j]
            rhs(t + dt, S, P, k4)
            for j in range(n):
                X[j] += (dt / 6.0) * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
        return T, out

    # The same RK4 over many runs (one row of P_all each), keeping only max |x1 - r1| and
    # max |x3 - r2| over the instants i >= i_start (bench/batch.py). The step is written out
    # here as in `loop`: called as a separate jitted function taking the work arrays, it ran
    # 1.3-1.5x slower (measured 2026-12-16).
    @njit(cache=False, fastmath=False)
    def metrics_loop(P_all, X0, dt, steps, i_start, r1, r2):
        n_runs = P_all.shape[0]
        n = X0.size
        out = np.empty((n_runs, 2))
        X = np.empty(n)
        k1 = np.empty(n)
        k2 = np.empty(n)
        k3 = np.empty(n)
        k4 = np.empty(n)
        S = np.empty(n)
        h2 = 0.5 * dt
        for r in range(n_runs):
            P = P_all[r]
            for j in range(n):
                X[j] = X0[j]
            e1 = 0.0
            e3 = 0.0
            for i in range(steps + 1):
                t = i * dt
                if i >= i_start:
                    e1 = max(e1, abs(X[0] - r1))
                    e3 = max(e3, abs(X[2] - r2))
                if i == steps:
                    break
                rhs(t, X, P, k1)
                for j in range(n):
                    S[j] = X[j] + h2 * k1[j]
                rhs(t + h2, S, P, k2)
                for j in range(n):
                    S[j] = X[j] + h2 * k2[j]
                rhs(t + h2, S, P, k3)
                for j in range(n):
                    S[j] = X[j] + dt * k3[j]
                rhs(t + dt, S, P, k4)
                for j in range(n):
                    X[j] += (dt / 6.0) * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
            out[r, 0] = e1
            out[r, 1] = e3
        return out

    return SimpleNamespace(rhs=rhs, loop=loop, metrics_loop=metrics_loop)


# ------------------------------------------------------------------------------------------
# python-control: plant and controller(+observers) as nlsys, closed by interconnect
# ------------------------------------------------------------------------------------------
def make_control_system(p: Problem):
    """The closed loop as a python-control user builds it: two ``nlsys`` blocks connected by
    signal name. The disturbance is a known function of time inside the plant (as in pi_robust),
    so the model is exactly the same; the controller block holds the three observers and
    evaluates the law in its output function (direct feedthrough of y)."""
    import control as ct

    nm = NumpyModel(p)

    def plant_update(t, x, u, params):
        f = nm.drift(x[:3])
        d = nm.disturbance(t)
        inv_m = nm.inv_m
        return np.array([x[3], x[4], x[5],
                         f[0] + inv_m * (u[0] + d[0]),
                         f[1] + inv_m * (u[1] + d[1]),
                         f[2] + inv_m * d[2]])

    def plant_output(t, x, u, params):
        return x[:3]

    def ctrl_update(t, z, y, params):
        _, w = nm.law(y, z)
        dz = np.empty(N_OBS)
        for k, (sl, A, B, L) in enumerate(nm.obs):
            s = slice(sl.start - N_PLANT, sl.stop - N_PLANT)
            zk = z[s]
            dz[s] = A @ zk + B * w[k] + L * (y[OBS_COORD[k]] - zk[0])
        return dz

    def ctrl_output(t, z, y, params):
        u, _ = nm.law(y, z)
        return u

    plant = ct.nlsys(plant_update, plant_output, name="plant", inputs=["u1", "u2"],
                     outputs=["y1", "y2", "y3"], states=[f"x{i}" for i in range(N_PLANT)])
    ctrl = ct.nlsys(ctrl_update, ctrl_output, name="ctrl", inputs=["y1", "y2", "y3"],
                    outputs=["u1", "u2"], states=[f"z{i}" for i in range(N_OBS)])
    return ct.interconnect([plant, ctrl], inplist=[], outlist=["y1", "y2", "y3"], name="closed_loop")
