"""Gain design for integrator-chain controllers and (PI-)observers.

Exact input-output linearization turns every output of the plant into an
integrator chain ``y^(r) = v + eta`` with the new input ``v`` and the lumped
disturbance ``eta`` (Liu & Söffker).  This module designs, with plain
numpy/scipy, the gains used around such a chain:

* :func:`pi_observer_gains` -- the proportional-integral observer of eq. 12,
  which estimates the chain states *and* the disturbance, designed through
  the Riccati equation of eq. 14;
* :func:`luenberger_gains` -- the same without the disturbance state;
* :func:`chain_feedback_gains` -- the state feedback ``v = -K x`` that gives
  the closed chain prescribed poles;
* :func:`observer_poles`, :func:`discretize_observer` and
  :func:`chain_closed_loop_matrix` -- analysis and zero-order-hold
  discretization of the result.

Conventions
-----------
A chain of order ``r`` has the states ``x = [y, y', ..., y^(r-1)]`` and the
matrices returned by :func:`chain_matrices`.  The PI-observer state is
``z = [x_hat, eta_hat]`` of length ``N = r + 1``; a Luenberger observer has
``N = r``.  Observer gains are always returned as a 1-D array
``L = [L_1, ..., L_N]``; with this ordering the observer error dynamics have
the characteristic polynomial ``s^N + L_1 s^(N-1) + ... + L_N``.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.linalg

from ._validation import boolean, integer, iterable, real, real_array

__all__ = [
    "chain_matrices",
    "extended_chain_matrices",
    "pi_observer_gains",
    "luenberger_gains",
    "chain_feedback_gains",
    "observer_poles",
    "discretize_observer",
    "current_observer",
    "input_integrators",
    "integrator_chains",
    "chain_closed_loop_matrix",
]

# Relative tolerances used by the validation helpers.
_SYMMETRY_RTOL = 1e-10
_PSD_RTOL = 1e-10
#: Largest chain order the design functions accept.
MAX_ORDER = 30

_STABILITY_RTOL = 1e-9
_RESIDUAL_RTOL = 1e-6
_CONJUGATE_RTOL = 1e-9


# ---------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------
def _check_order(order, name="order"):
    """Return ``order`` as a Python int in [1, MAX_ORDER] or raise."""
    value = integer(order, name, minimum=1)
    if value > MAX_ORDER:
        raise ValueError(f"{name} must be at most {MAX_ORDER} (a chain that long is numerically meaningless: "
                         f"its gains scale as bandwidth**order), got {value}")
    return value


_check_bool = boolean
_as_real_array = real_array


def _check_positive_scalar(value, name):
    """Return ``value`` as a finite float > 0 or raise."""
    return real(value, name, positive=True)


def _check_gains(gains, min_length, name="gains", what=""):
    """Return ``gains`` as a finite 1-D float array of length >= min_length."""
    arr = _as_real_array(gains, name)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if arr.size < min_length:
        raise ValueError(f"{name} must have length >= {min_length}{what}, "
                         f"got length {arr.size}: {arr!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def _check_weights(Q, R, n):
    """Validate the Riccati weights Q (n x n, sym. PSD) and R (> 0)."""
    Qa = _as_real_array(Q, "Q")
    if Qa.shape != (n, n):
        raise ValueError(f"Q must have shape ({n}, {n}) for an observer with {n} "
                         f"states, got shape {Qa.shape}")
    if not np.all(np.isfinite(Qa)):
        raise ValueError(f"Q must be finite, got {Qa!r}")
    scale = float(np.max(np.abs(Qa)))
    asym = float(np.max(np.abs(Qa - Qa.T)))
    if asym > _SYMMETRY_RTOL * scale:
        raise ValueError(f"Q must be symmetric, got max |Q - Q.T| = {asym:.3g}: {Qa!r}")
    Qa = 0.5 * (Qa + Qa.T)
    min_eig = float(np.min(np.linalg.eigvalsh(Qa)))
    if min_eig < -_PSD_RTOL * scale:
        raise ValueError(f"Q must be positive semidefinite, got smallest "
                         f"eigenvalue {min_eig:.6g}: {Qa!r}")
    if not Qa[n - 1, n - 1] > 0.0:
        # All chain modes sit at s = 0 and only the last state direction is
        # unobservable for A.T, so (Q^(1/2), A.T) is detectable iff Q[-1, -1] > 0.
        raise ValueError(
            f"Q[{n - 1}, {n - 1}] must be > 0, got {float(Qa[n - 1, n - 1])!r}: with a zero "
            f"last diagonal entry the Riccati problem is not detectable and has no "
            f"stabilizing solution (Q={Qa!r})"
        )

    if isinstance(R, (bool, np.bool_)):
        raise TypeError(f"R must be a finite number > 0 (or a 1x1 array), got {R!r}")
    Ra = _as_real_array(R, "R")
    if Ra.shape not in ((), (1,), (1, 1)):
        raise ValueError(f"R must be a scalar or a 1x1 array (one measured output), "
                         f"got shape {Ra.shape}")
    r = float(Ra.reshape(()))
    if not np.isfinite(r) or r <= 0.0:
        raise ValueError(f"R must be a finite number > 0, got {r!r}")
    return Qa, r


# ---------------------------------------------------------------------------
# matrices
# ---------------------------------------------------------------------------
def _shift(n):
    return np.eye(n, k=1)


def chain_matrices(order):
    """State-space matrices of an integrator chain ``y^(order) = v``.

    Parameters
    ----------
    order : int
        Relative degree ``r`` of the output, an integer >= 1.

    Returns
    -------
    A : ndarray, shape (order, order)
        Shift matrix (ones on the superdiagonal).
    B : ndarray, shape (order, 1)
        Last unit column; the input ``v`` drives ``y^(r)``.
    C : ndarray, shape (1, order)
        First unit row; the measurement is ``y``.

    Raises
    ------
    TypeError
        If `order` is not an integer (bools are rejected).
    ValueError
        If `order` < 1.

    Notes
    -----
    The state is ``x = [y, y', ..., y^(r-1)]`` so that ``x' = A x + B v`` and
    ``y = C x``.

    Examples
    --------
    >>> A, B, C = chain_matrices(2)
    >>> A
    array([[0., 1.],
           [0., 0.]])
    >>> B.ravel(), C.ravel()
    (array([0., 1.]), array([1., 0.]))
    """
    r = _check_order(order)
    A = _shift(r)
    B = np.zeros((r, 1))
    B[-1, 0] = 1.0
    C = np.zeros((1, r))
    C[0, 0] = 1.0
    return A, B, C


def extended_chain_matrices(order):
    """Chain matrices extended by the disturbance state (PI-observer, eq. 12).

    Parameters
    ----------
    order : int
        Relative degree ``r`` of the output, an integer >= 1.

    Returns
    -------
    A_e : ndarray, shape (order + 1, order + 1)
        ``[[A_r, N], [0, 0]]`` with ``N = B_r``; this is the shift matrix of
        size ``order + 1``.
    B_e : ndarray, shape (order + 1, 1)
        ``[B_r; 0]``: the input ``v`` enters state index ``order - 1``.
    C_e : ndarray, shape (1, order + 1)
        ``[1, 0, ..., 0]``.

    Raises
    ------
    TypeError
        If `order` is not an integer (bools are rejected).
    ValueError
        If `order` < 1.

    Notes
    -----
    The extended state is ``z = [y, ..., y^(r-1), eta]``.  The disturbance
    ``eta`` is modelled as constant (``eta' = 0``) and enters the chain at the
    same place as ``v`` (eq. 12 of Liu & Söffker with ``N = B``).

    Examples
    --------
    >>> A_e, B_e, C_e = extended_chain_matrices(1)
    >>> A_e
    array([[0., 1.],
           [0., 0.]])
    >>> B_e.ravel(), C_e.ravel()
    (array([1., 0.]), array([1., 0.]))
    """
    r = _check_order(order)
    n = r + 1
    A_e = _shift(n)
    B_e = np.zeros((n, 1))
    B_e[r - 1, 0] = 1.0
    C_e = np.zeros((1, n))
    C_e[0, 0] = 1.0
    return A_e, B_e, C_e


def chain_closed_loop_matrix(gains):
    """Companion matrix ``A - B K`` of a chain under state feedback ``v = -K x``.

    Parameters
    ----------
    gains : array_like, shape (r,)
        Feedback gains ``K = [K_1, ..., K_r]`` (``K_1`` multiplies ``y``), as
        returned by :func:`chain_feedback_gains`.  Finite, length >= 1.

    Returns
    -------
    ndarray, shape (r, r)
        The shift matrix with last row ``-K``.

    Raises
    ------
    TypeError
        If `gains` is not numeric.
    ValueError
        If `gains` is not a finite 1-D array of length >= 1.

    Notes
    -----
    The characteristic polynomial is ``s^r + K_r s^(r-1) + ... + K_1``.

    Examples
    --------
    >>> chain_closed_loop_matrix([100.0, 20.0])
    array([[   0.,    1.],
           [-100.,  -20.]])
    """
    K = _check_gains(gains, 1)
    M = _shift(K.size)
    M[-1, :] -= K
    return M


# ---------------------------------------------------------------------------
# observer gains
# ---------------------------------------------------------------------------
def _stable_poles_of(L):
    """Eigenvalues of ``shift(N) - L e_1^T``, computed after rescaling.

    With ``w = max_i |L_i|^(1/i)`` the matrix is similar to ``w`` times the
    matrix built from ``L_i / w^i`` (all of modulus <= 1), which keeps the
    eigenvalue problem well scaled even for a very large bandwidth.
    """
    n = L.size
    idx = np.arange(1, n + 1)
    mags = np.abs(L) ** (1.0 / idx)
    w = float(np.max(mags))
    if not np.isfinite(w) or w == 0.0:
        w = 1.0
    M = _shift(n)
    M[:, 0] -= L / w**idx
    return w * np.linalg.eigvals(M)


@functools.lru_cache(maxsize=None)
def _unit_bandwidth_gains(n):
    """Riccati gains for Q = e_N e_N^T, R = 1 (bandwidth 1), as a tuple."""
    Q = np.zeros((n, n))
    Q[-1, -1] = 1.0
    return tuple(_riccati_gains(n, Q, 1.0))


def _riccati_gains(n, Q, r):
    """Solve eq. 14 for the chain of length n; verify the solution."""
    A = _shift(n)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    try:
        P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, np.array([[r]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            f"the observer Riccati equation (eq. 14) with Q={Q!r}, R={r!r} has no "
            f"stabilizing solution: scipy.linalg.solve_continuous_are failed ({exc})"
        ) from None
    if not np.all(np.isfinite(P)):
        raise ValueError(f"the observer Riccati equation (eq. 14) with Q={Q!r}, "
                         f"R={r!r} gave a non-finite solution")
    L = P[:, 0] / r
    residual = A @ P + P @ A.T + Q - np.outer(P[:, 0], P[:, 0]) / r
    scale = max(float(np.max(np.abs(Q))), float(np.max(np.abs(P))) ** 2 / r,
                float(np.max(np.abs(P))))
    poles = _stable_poles_of(L)
    pmax = float(np.max(np.abs(poles)))
    if (float(np.max(np.abs(residual))) > _RESIDUAL_RTOL * scale
            or float(np.max(poles.real)) >= -_STABILITY_RTOL * pmax
            or pmax == 0.0):
        raise ValueError(
            f"the observer Riccati equation (eq. 14) with Q={Q!r}, R={r!r} has no "
            f"stabilizing solution (observer poles {poles!r}); check that Q makes "
            f"the problem detectable"
        )
    return L


def _observer_gains(n, bandwidth, Q, R, func):
    if (bandwidth is None) == (Q is None):
        got = "neither" if bandwidth is None else "both"
        raise ValueError(f"{func}: exactly one of bandwidth or Q must be given, "
                         f"got {got} (bandwidth={bandwidth!r}, Q={Q!r})")
    if bandwidth is not None:
        if R is not None:
            raise ValueError(f"{func}: R must not be given together with bandwidth "
                             f"(R={R!r}); the bandwidth design fixes R = 1")
        w = _check_positive_scalar(bandwidth, "bandwidth")
        L1 = np.array(_unit_bandwidth_gains(n))
        with np.errstate(over="ignore"):
            L = L1 * w ** np.arange(1, n + 1)
        if not np.all(np.isfinite(L)):
            raise ValueError(f"bandwidth={w!r} is too large: the gains L_i ~ w**i "
                             f"overflow for {n} observer states")
        return L
    Qa, r = _check_weights(Q, 1.0 if R is None else R, n)
    return _riccati_gains(n, Qa, r)


def _scaled_chain(n, ts):
    """T = diag(ts**-i): the chain model expm(shift(n) ts) is T Phi_s T^-1 with Phi_s[i, j] =
    1/(j-i)! (well scaled whatever ts)."""
    idx = np.arange(n)
    phi_s = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            phi_s[i, j] = 1.0 / math.factorial(j - i)
    return phi_s, ts ** (-idx.astype(float))


def _chain_model(n, integral, ts):
    """Phi = expm(A Ts) (A the shift of n states) and the ZOH input vector of B (v enters state
    n - 2 for the PI-observer, n - 1 for Luenberger)."""
    A = _shift(n)
    B = np.zeros(n)
    B[n - 2 if integral else n - 1] = 1.0
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B
    E = scipy.linalg.expm(aug * ts)
    return E[:n, :n].copy(), E[:n, n].copy()


def _place_current(n, ts, poles_z):
    """Filter gain M of the current form such that eig(Phi - Phi M C) = poles_z (Ackermann on
    the well-scaled chain, then transformed back)."""
    phi_s, t = _scaled_chain(n, ts)
    C = np.zeros(n)
    C[0] = 1.0
    obs = np.empty((n, n))
    row = C.copy()
    for i in range(n):
        obs[i] = row
        row = row @ phi_s
    coeffs = np.real(np.poly(poles_z))
    q = np.zeros((n, n))
    power = np.eye(n)
    for c in coeffs[::-1]:
        q += c * power
        power = power @ phi_s
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    l_s = q @ np.linalg.solve(obs, e_n)  # predictor gain in scaled coordinates
    return t * np.linalg.solve(phi_s, l_s)  # M = Phi^-1 L_p, back in chain coordinates


def _observer_arguments(gains, integral, sample_time):
    """The checked (gains, integral, sample_time) of one observer to discretize."""
    integral = _check_bool(integral, "integral")
    L = _check_gains(gains, 2 if integral else 1,
                     what=" for a PI-observer (order + 1 gains)" if integral
                     else " for a Luenberger observer")
    return L, integral, _check_positive_scalar(sample_time, "sample_time")


def _chains(integrators, n_inputs):
    """The checked integrators (see input_integrators) as (M, rows, nx): M acting on (xi, v),
    d/dt (xi, v) = M (xi, v) with v constant; rows[j] the entry of (xi, v) that is plant input j
    (its chain's first state for a delayed input, v_j for an undelayed one)."""
    n_in = integer(n_inputs, "n_inputs", minimum=1)
    pairs = []
    for i, item in enumerate(iterable(integrators, "integrators", "(input index, derivative order) pairs")):
        try:
            j, k = item
        except (TypeError, ValueError):
            raise ValueError(f"integrators[{i}] must be a pair (input index, derivative order), got {item!r}") from None
        j, k = integer(j, f"integrators[{i}][0]", minimum=0), integer(k, f"integrators[{i}][1]", minimum=0)
        if j >= n_in:
            raise ValueError(f"integrators[{i}]: input index {j} is out of range for {n_in} inputs")
        pairs.append((j, k))
    position = {}
    for i, (j, k) in enumerate(pairs):
        if (j, k) in position:
            raise ValueError(f"integrators: input {j} has derivative order {k} twice")
        position[(j, k)] = i
    orders = {}
    for j, k in pairs:
        orders[j] = max(orders.get(j, -1), k)
    for j, top in orders.items():
        missing = [k for k in range(top + 1) if (j, k) not in position]
        if missing:
            raise ValueError(f"integrators: input {j} has orders up to {top} but not {missing} (each of 0 .. k - 1 once)")
    nx = len(pairs)
    n = nx + n_in
    M = np.zeros((n, n))
    for (j, k), i in position.items():
        # d/dt u_j^(k) = u_j^(k+1): the next state of the chain, or the extended input at its top
        M[i, position[(j, k + 1)] if (j, k + 1) in position else nx + j] = 1.0
    rows = [position[(j, 0)] if j in orders else nx + j for j in range(n_in)]
    return M, rows, nx


def integrator_chains(integrators, n_inputs):
    """The continuous form of a dynamic extension's integrators, for a continuous-time controller
    that runs them itself (:func:`pi_robust.interop.controller_nlsys`):

        xi' = A xi + B v
        u   = C xi + D v

    with ``u`` the plant's inputs: a delayed input is its chain's first state, an undelayed one
    ``v_j``. Arguments and errors as :func:`input_integrators` (without the sample time).

    Examples
    --------
    >>> A, B, C, D = integrator_chains([(0, 0)], 2)   # one integrator in front of input 0
    >>> [m.tolist() for m in (A, B, C, D)]
    [[[0.0]], [[1.0, 0.0]], [[1.0], [0.0]], [[0.0, 0.0], [0.0, 1.0]]]
    """
    M, rows, nx = _chains(integrators, n_inputs)
    out = np.eye(M.shape[0])[rows]
    return M[:nx, :nx].copy(), M[:nx, nx:].copy(), out[:, :nx].copy(), out[:, nx:].copy()


def input_integrators(integrators, n_inputs, sample_time):
    """The exact sampled form of a dynamic extension's integrators, for a controller that runs
    them itself (:meth:`pi_robust.IoLinearizingController.to_step`).

    A dynamic extension puts k_j integrators in front of plant input j: the states
    ``xi = (u_j, u_j', ..., u_j^(k_j - 1))`` and the extended input ``v_j = u_j^(k_j)``. With ``v``
    held over one sample (as the sampled loop holds it),

        xi_{k+1} = A xi_k + B v_k           (exact)
        u_k      = C xi_k + D v_k

    where ``u_k`` is the value the plant holds over the sample: for a delayed input, the mean of
    ``u_j(t)`` over the sample, the held value whose integral over the sample is the integrator's
    (so a plant that is linear in u_j, as a thrust is, receives the extended design's impulse
    per sample); for an undelayed input, ``v_j`` itself.

    Parameters
    ----------
    integrators : sequence of (int, int)
        Per integrator state, in the order of ``xi``: (j, k), the input's index and the state's
        derivative order; each delayed input's orders are 0 .. k_j - 1, each once.
    n_inputs : int
        The number of plant inputs (= extended inputs), >= 1.
    sample_time : float
        Finite and > 0.

    Returns
    -------
    A : ndarray (n_xi, n_xi)
    B : ndarray (n_xi, n_inputs)
    C : ndarray (n_inputs, n_xi)
    D : ndarray (n_inputs, n_inputs)

    Raises
    ------
    ValueError
        If an index is out of range, an input's orders are not 0 .. k_j - 1 each once, or
        `sample_time` is not finite and > 0.

    Notes
    -----
    One :func:`scipy.linalg.expm` of ``[[M, I], [0, 0]] Ts``, with ``M`` the continuous
    integrators acting on ``(xi, v)``, gives ``expm(M Ts)`` (A, B) and ``int_0^Ts expm(M s) ds``
    (the sample's mean: C, D).

    Examples
    --------
    >>> A, B, C, D = input_integrators([(0, 0)], 2, 0.1)   # one integrator in front of input 0
    >>> [m.round(12).tolist() for m in (A, B, C, D)]
    [[[1.0]], [[0.1, 0.0]], [[1.0], [0.0]], [[0.05, 0.0], [0.0, 1.0]]]
    """
    ts = real(sample_time, "sample_time", positive=True)
    M, rows, nx = _chains(integrators, n_inputs)
    n = M.shape[0]
    W = np.zeros((2 * n, 2 * n))
    W[:n, :n] = M
    W[:n, n:] = np.eye(n)
    E = scipy.linalg.expm(W * ts)
    step, mean = E[:n, :n], E[:n, n:] / ts
    A, B = step[:nx, :nx].copy(), step[:nx, nx:].copy()
    C, D = mean[rows, :nx].copy(), mean[rows, nx:].copy()
    return A, B, C, D


def current_observer(gains, sample_time, *, integral=True):
    """The discrete-time *current* observer form of a chain observer at sample time ``Ts``.

    At sample k the prediction is corrected with the measurement and the input is computed from
    the corrected estimate; then the chain model predicts the next sample::

        z_k|k   = z_k|k-1 + M (y_k - C z_k|k-1)
        u_k     from z_k|k
        z_k+1|k = Phi z_k|k + Gv v_k,       Phi = expm(A_e Ts), Gv = int_0^Ts expm(A_e s) ds B_e

    ``Phi``, ``Gv`` are the observer's own chain model (the constant-lumped-input model of eq. 12
    for the PI-observer) without output injection, exact for v held over the sample. The
    prediction error obeys ``e_k+1 = (Phi - Phi M C) e_k``; ``M`` places its eigenvalues at
    ``exp(p Ts)``, where ``p`` are the poles of the continuous design `gains`
    (:func:`observer_poles`), i.e. the continuous observer's bandwidth is mapped by
    z = exp(s Ts).

    Parameters
    ----------
    gains : array_like, shape (N,)
        The continuous observer gains whose poles are mapped (``N = order + 1`` for the
        PI-observer, ``order`` for Luenberger).
    sample_time : float
        ``Ts`` [s], finite and > 0.
    integral : bool, default True
        PI-observer (True) or Luenberger observer (False).

    Returns
    -------
    M : ndarray, shape (N,)
        The filter (correction) gain.
    Phi : ndarray, shape (N, N)
        ``expm(A_e Ts)``.
    Gv : ndarray, shape (N,)
        The ZOH input vector.

    Raises
    ------
    TypeError
        If `gains` or `sample_time` are not numeric or `integral` is not a bool.
    ValueError
        If `gains` is not finite of the minimum length, gives an observer not in the open left
        half plane, or `sample_time` is not finite and > 0.

    Notes
    -----
    The gain is computed by Ackermann's formula on the chain in the scaled coordinates
    ``x_i Ts^i`` (in which ``Phi`` has the entries ``1/(j-i)!`` whatever ``Ts``), so it stays
    accurate for the high-gain observers at short sample times.

    Examples
    --------
    >>> M, Phi, Gv = current_observer(pi_observer_gains(1, bandwidth=10.0), 0.01)
    >>> p = np.linalg.eigvals(Phi - np.outer(Phi @ M, [1.0, 0.0]))
    >>> q = np.exp(observer_poles(pi_observer_gains(1, bandwidth=10.0)) * 0.01)
    >>> np.allclose(np.sort_complex(p), np.sort_complex(q))
    True
    """
    L, integral, ts = _observer_arguments(gains, integral, sample_time)
    n = L.size
    poles = _stable_poles_of(L)
    if not np.all(poles.real < 0):
        raise ValueError(f"gains={L.tolist()!r} give an observer with poles {np.round(poles, 6).tolist()}, "
                         "not all in the open left half plane")
    M = _place_current(n, ts, np.exp(poles * ts))
    Phi, Gv = _chain_model(n, integral, ts)
    if not np.all(np.isfinite(M)):
        raise ValueError(f"the current-form gain for sample_time={ts!r} and gains={L.tolist()!r} is not finite")
    return M, Phi, Gv


def _discrete_gains(n, integral, bandwidth, Q, R, sample_time, func):
    ts = _check_positive_scalar(sample_time, "sample_time")
    if (bandwidth is None) == (Q is None):
        got = "neither" if bandwidth is None else "both"
        raise ValueError(f"{func}: exactly one of bandwidth or Q must be given, "
                         f"got {got} (bandwidth={bandwidth!r}, Q={Q!r})")
    if bandwidth is not None:
        L = _observer_gains(n, bandwidth, None, R, func)
        return current_observer(L, ts, integral=integral)[0]
    Qa, r = _check_weights(Q, 1.0 if R is None else R, n)
    Phi, _ = _chain_model(n, integral, ts)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    try:
        P = scipy.linalg.solve_discrete_are(Phi.T, C.T, Qa, np.array([[r]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"{func}: the discrete Riccati equation with Q={Q!r}, R={r!r}, sample_time={ts!r} "
                         f"has no stabilizing solution ({exc})") from None
    M = P[:, 0] / (P[0, 0] + r)
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi - np.outer(Phi @ M, C[0])))))
    if not (np.all(np.isfinite(M)) and rho < 1.0):
        raise ValueError(f"{func}: the discrete Riccati equation with Q={Q!r}, R={r!r}, sample_time={ts!r} "
                         f"gave no stable observer (spectral radius {rho!r}); check that Q makes the problem "
                         "detectable")
    return M


def pi_observer_gains(order, *, bandwidth=None, Q=None, R=None, sample_time=None):
    """Gains of the PI-observer of an integrator chain (eqs. 12 and 14).

    The observer of eq. 12 estimates ``z = [y, ..., y^(r-1), eta]``::

        z_hat' = A_e z_hat + B_e v + L (y - C_e z_hat)

    with the matrices of :func:`extended_chain_matrices`.  ``L`` is the
    stationary Kalman-type gain ``L = P C_e^T R^-1`` where ``P`` solves the
    Riccati equation (eq. 14)::

        A_e P + P A_e^T + Q - P C_e^T R^-1 C_e P = 0.

    Parameters
    ----------
    order : int
        Relative degree ``r`` of the chain (integer >= 1).  The observer has
        ``N = order + 1`` states.
    bandwidth : float, optional
        Observer bandwidth ``w > 0`` (rad/s).  Selects ``Q = diag(0, ..., 0, q)``
        and ``R = 1`` with ``q = w**(2N)``, which places all ``N`` observer
        poles on the circle of radius ``w`` in a Butterworth pattern.
    Q : array_like, shape (N, N), optional
        Symmetric positive semidefinite process-noise weight.  ``Q[-1, -1]``
        (the weight of the disturbance state) must be > 0, otherwise the
        problem is not detectable.
    R : float or array_like of shape (1, 1), optional
        Measurement-noise weight, > 0.  Defaults to 1 when `Q` is given; must
        not be given together with `bandwidth`.
    sample_time : float, optional
        Design in discrete time for the *current* observer form at this sample
        time ``Ts`` > 0 (see :func:`current_observer`) and return its filter
        gain ``M`` instead of ``L``.  With `bandwidth` the discrete observer
        poles are ``exp(p Ts)`` for the poles ``p`` of the continuous
        bandwidth design (the map z = exp(s Ts)); with `Q`, `R` ``M`` is the
        stationary Kalman filter gain ``P C^T (C P C^T + R)^-1`` of the
        discretized chain, ``P`` from the discrete Riccati equation
        ``P = Phi P Phi^T - Phi P C^T (C P C^T + R)^-1 C P Phi^T + Q``
        (:func:`scipy.linalg.solve_discrete_are`, the analogue of eq. 14).

    Returns
    -------
    ndarray, shape (order + 1,)
        Gains ``L = [L_1, ..., L_N]``; ``L_N`` feeds the disturbance estimate
        (with `sample_time`: the current form's filter gain ``M``).
        The error dynamics have the characteristic polynomial
        ``s^N + L_1 s^(N-1) + ... + L_N``.

    Raises
    ------
    TypeError
        If `order` is not an integer, or `bandwidth`, `Q`, `R` are not numeric.
    ValueError
        If not exactly one of `bandwidth` and `Q` is given, `R` is given with
        `bandwidth`, `order` < 1, `bandwidth` is not finite and > 0, `Q` is not
        symmetric PSD of shape (N, N), `R` is not > 0, or the Riccati equation
        has no stabilizing solution.

    See Also
    --------
    luenberger_gains : the same without the disturbance state.
    observer_poles : eigenvalues of ``A_e - L C_e``.

    Notes
    -----
    This is a thin wrapper of :func:`scipy.linalg.solve_continuous_are`,
    called as ``solve_continuous_are(A_e.T, C_e.T, Q, R)`` (the observer
    problem is the dual of the LQR problem).  The returned solution is
    checked (finite, small residual, all poles in the open left half plane);
    scipy may silently return a non-stabilizing solution, which is reported
    here as ValueError.

    For the bandwidth design the symmetric root locus of the chain,
    ``1 + q / ((-1)^N s^(2N)) = 0``, has its stable roots at radius
    ``q**(1/(2N))`` with the Butterworth angles.  Because the roots scale with
    ``w``, the Riccati equation is solved once at ``w = 1`` and the gains are
    scaled as ``L_i(w) = L_i(1) * w**i``; this avoids the badly conditioned
    solve with ``q = w**(2N)`` for large ``w``.

    Examples
    --------
    >>> L = pi_observer_gains(1, bandwidth=10.0)
    >>> np.allclose(L, [np.sqrt(2) * 10.0, 100.0])
    True
    >>> np.allclose(abs(observer_poles(pi_observer_gains(3, bandwidth=50.0))), 50.0)
    True
    """
    r = _check_order(order)
    if sample_time is not None:
        return _discrete_gains(r + 1, True, bandwidth, Q, R, sample_time, "pi_observer_gains")
    return _observer_gains(r + 1, bandwidth, Q, R, "pi_observer_gains")


def luenberger_gains(order, *, bandwidth=None, Q=None, R=None, sample_time=None):
    """Gains of a plain (Luenberger) observer of an integrator chain.

    Same design as :func:`pi_observer_gains` (Riccati equation of eq. 14)
    but for the chain ``(A_r, C_r)`` of :func:`chain_matrices` without the
    disturbance state::

        x_hat' = A_r x_hat + B_r v + L (y - C_r x_hat).

    Parameters
    ----------
    order : int
        Relative degree ``r`` of the chain (integer >= 1); the observer has
        ``N = order`` states.
    bandwidth : float, optional
        Observer bandwidth ``w > 0``; places the ``N`` poles on the circle of
        radius ``w`` in a Butterworth pattern (``Q = diag(0, ..., 0, w**(2N))``,
        ``R = 1``).
    Q : array_like, shape (N, N), optional
        Symmetric positive semidefinite weight with ``Q[-1, -1] > 0``.
    R : float or array_like of shape (1, 1), optional
        Weight > 0, default 1 when `Q` is given; not allowed with `bandwidth`.
    sample_time : float, optional
        Discrete design for the current observer form at this ``Ts`` > 0, as in
        :func:`pi_observer_gains`: returns its filter gain ``M``.

    Returns
    -------
    ndarray, shape (order,)
        Gains ``L = [L_1, ..., L_N]``; characteristic polynomial of the error
        dynamics ``s^N + L_1 s^(N-1) + ... + L_N``.

    Raises
    ------
    TypeError
        If `order` is not an integer, or `bandwidth`, `Q`, `R` are not numeric.
    ValueError
        For invalid arguments, see :func:`pi_observer_gains`.

    Notes
    -----
    Thin wrapper of :func:`scipy.linalg.solve_continuous_are` with
    ``(A_r.T, C_r.T, Q, R)``; the bandwidth design solves at ``w = 1`` and
    scales ``L_i(w) = L_i(1) * w**i``.

    Examples
    --------
    >>> np.allclose(luenberger_gains(2, bandwidth=3.0), [3.0 * np.sqrt(2), 9.0])
    True
    """
    r = _check_order(order)
    if sample_time is not None:
        return _discrete_gains(r, False, bandwidth, Q, R, sample_time, "luenberger_gains")
    return _observer_gains(r, bandwidth, Q, R, "luenberger_gains")


# ---------------------------------------------------------------------------
# state feedback
# ---------------------------------------------------------------------------
def chain_feedback_gains(poles):
    """State-feedback gains that give an integrator chain prescribed poles.

    Parameters
    ----------
    poles : array_like, shape (r,)
        Desired closed-loop poles; repeated poles are allowed, complex poles
        must come in conjugate pairs, and all must lie in the open left half
        plane.

    Returns
    -------
    ndarray, shape (r,)
        ``K = [K_1, ..., K_r]`` with
        ``s^r + K_r s^(r-1) + ... + K_2 s + K_1 = prod_i (s - p_i)``, so that
        the closed chain ``y^(r) = -K [y, y', ..., y^(r-1)]`` has exactly
        these poles.

    Raises
    ------
    TypeError
        If `poles` is not numeric (e.g. a string).
    ValueError
        If `poles` is empty, not 1-D, not finite, has a complex pole without
        its conjugate partner, or a pole with real part >= 0.

    Notes
    -----
    For a single-input chain the gain is unique (Ackermann) and equals the
    coefficients of the desired polynomial; unlike
    :func:`scipy.signal.place_poles` repeated poles are fine.  The product is
    built from real first- and second-order factors, so the gains are real.

    Examples
    --------
    >>> chain_feedback_gains((-50,) * 4).tolist()
    [6250000.0, 500000.0, 15000.0, 200.0]
    >>> chain_feedback_gains([-10, -10])
    array([100.,  20.])
    >>> chain_feedback_gains([-1 + 1j, -1 - 1j])
    array([2., 2.])
    """
    if isinstance(poles, (str, bytes)):
        raise TypeError(f"poles must be an array of numbers, got the string {poles!r}")
    try:
        p = np.asarray(poles)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"poles must be a 1-D array of numbers, got {poles!r} "
                         f"({exc})") from None
    if p.dtype.kind not in "iufc" and p.dtype.kind != "O":
        raise TypeError(f"poles must be numbers, got {poles!r} of dtype {p.dtype}")
    try:
        p = np.asarray(p, dtype=complex)
    except (TypeError, ValueError):
        raise TypeError(f"poles must be numbers, got {poles!r}") from None
    if p.ndim != 1:
        raise ValueError(f"poles must be a 1-D array, got shape {p.shape}")
    if p.size == 0:
        raise ValueError("poles must contain at least one pole, got an empty array")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"poles must be finite, got {p!r}")
    if np.any(p.real >= 0.0):
        raise ValueError(f"poles must lie in the open left half plane "
                         f"(real part < 0), got {p!r}")

    real = p[p.imag == 0.0].real
    upper = p[p.imag > 0.0]
    lower = p[p.imag < 0.0]
    if upper.size != lower.size:
        raise ValueError(f"complex poles must come in conjugate pairs, got {p!r}")
    if upper.size:
        from scipy.optimize import linear_sum_assignment

        dist = np.abs(upper[:, None] - np.conj(lower)[None, :])
        rows, cols = linear_sum_assignment(dist)
        tol = _CONJUGATE_RTOL * np.maximum(np.abs(upper[rows]), 1.0)
        if np.any(dist[rows, cols] > tol):
            raise ValueError(f"complex poles must come in conjugate pairs, got {p!r}")

    coeffs = np.array([1.0])
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below, as ValueError
        for q in real:
            coeffs = np.convolve(coeffs, [1.0, -q])
        for q in upper:
            coeffs = np.convolve(coeffs, [1.0, -2.0 * q.real, abs(q) ** 2])
    gains = coeffs[1:][::-1].copy()
    if not np.all(np.isfinite(gains)):
        raise ValueError(f"poles are too large: the feedback gains overflow (poles {list(poles)!r})")
    return gains


# ---------------------------------------------------------------------------
# analysis and discretization
# ---------------------------------------------------------------------------
def observer_poles(gains, *, integral=True):
    """Eigenvalues of the observer error dynamics.

    Parameters
    ----------
    gains : array_like, shape (N,)
        Observer gains ``L`` as returned by :func:`pi_observer_gains`
        (``integral=True``, N >= 2) or :func:`luenberger_gains`
        (``integral=False``, N >= 1).  The chain order is inferred from
        ``len(gains)``.
    integral : bool, optional
        True (default) for the PI-observer, matrix ``A_e - L C_e`` with
        ``order = N - 1``; False for a Luenberger observer, ``A - L C`` with
        ``order = N``.

    Returns
    -------
    ndarray of complex, shape (N,)
        The observer poles.

    Raises
    ------
    TypeError
        If `gains` is not numeric or `integral` is not a bool.
    ValueError
        If `gains` is not a finite 1-D array of length >= 2 (PI) or >= 1
        (Luenberger).

    Notes
    -----
    Both matrices are the shift matrix of size N minus ``L e_1^T``, a
    companion form with characteristic polynomial
    ``s^N + L_1 s^(N-1) + ... + L_N``.  The eigenvalues are computed after a
    diagonal similarity that normalizes the coefficients, so gains for a
    very large bandwidth give accurate poles.

    Examples
    --------
    >>> p = observer_poles([np.sqrt(2.0), 1.0])
    >>> np.allclose(np.sort_complex(p), [-(1 + 1j) / np.sqrt(2), -(1 - 1j) / np.sqrt(2)])
    True
    """
    integral = _check_bool(integral, "integral")
    L = _check_gains(gains, 2 if integral else 1,
                     what=" for a PI-observer (order + 1 gains)" if integral
                     else " for a Luenberger observer")
    return _stable_poles_of(L)


def discretize_observer(gains, sample_time, *, integral=True):
    """Exact zero-order-hold discretization of a (PI-)observer.

    The continuous observer
    ``z' = (A_e - L C_e) z + B_e v + L y`` (eq. 12), with ``v`` and ``y``
    held constant over one sample, becomes
    ``z_{k+1} = Phi z_k + Gv v_k + Gy y_k``.

    Parameters
    ----------
    gains : array_like, shape (N,)
        Observer gains ``L``; the order is inferred from ``len(gains)``
        (``N = order + 1`` for ``integral=True``, ``N = order`` otherwise).
    sample_time : float
        Sample time ``Ts``, finite and > 0.
    integral : bool, optional
        True (default) for the PI-observer (``A_e, B_e, C_e`` of
        :func:`extended_chain_matrices`); False for the Luenberger observer
        (``A, B, C`` of :func:`chain_matrices`).

    Returns
    -------
    Phi : ndarray, shape (N, N)
        ``expm(F Ts)`` with ``F = A_e - L C_e``.
    Gv : ndarray, shape (N,)
        ``int_0^Ts expm(F s) ds B_e``.
    Gy : ndarray, shape (N,)
        ``int_0^Ts expm(F s) ds L``.

    Raises
    ------
    TypeError
        If `gains` or `sample_time` are not numeric or `integral` is not a
        bool.
    ValueError
        If `gains` is not a finite 1-D array of the minimum length (2 for PI,
        1 for Luenberger) or `sample_time` is not finite and > 0.

    Notes
    -----
    One :func:`scipy.linalg.expm` of the augmented matrix
    ``[[F, G], [0, 0]] * Ts`` with ``G = [B_e, L]`` gives
    ``[[Phi, Gamma], [0, I]]``, ``Gamma = [Gv, Gy]``; this is exact also when
    ``F`` is singular.  The eigenvalues of ``Phi`` are
    ``exp(observer_poles(gains) * Ts)``.

    Examples
    --------
    >>> Phi, Gv, Gy = discretize_observer([3.0, 2.0], 0.01)  # poles -1, -2
    >>> Phi.shape, Gv.shape, Gy.shape
    ((2, 2), (2,), (2,))
    >>> np.allclose(np.sort(np.linalg.eigvals(Phi).real), np.exp([-0.02, -0.01]))
    True
    """
    L, integral, ts = _observer_arguments(gains, integral, sample_time)
    n = L.size
    F = _shift(n)
    F[:, 0] -= L
    B = np.zeros(n)
    B[n - 2 if integral else n - 1] = 1.0
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = F
    M[:n, n] = B
    M[:n, n + 1] = L
    E = scipy.linalg.expm(M * ts)
    Phi = E[:n, :n].copy()
    Gv = E[:n, n].copy()
    Gy = E[:n, n + 1].copy()
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(Gv))
            and np.all(np.isfinite(Gy))):
        raise ValueError(f"discretization with sample_time={ts!r} and gains={L!r} "
                         f"overflowed; the observer is too fast or unstable for "
                         f"this sample time")
    return Phi, Gv, Gy
