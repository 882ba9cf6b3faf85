"""Tests for pi_robust.design (observer and feedback gain design)."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal
from scipy.optimize import linear_sum_assignment

from pi_robust import design
from pi_robust.design import (
    chain_closed_loop_matrix,
    chain_feedback_gains,
    chain_matrices,
    discretize_observer,
    extended_chain_matrices,
    luenberger_gains,
    observer_poles,
    pi_observer_gains,
)

ORDERS = (1, 2, 3, 4, 5)
BANDWIDTHS = (1.0, 300.0, 5000.0)


# ---------------------------------------------------------------------------
# helpers (independent of the module under test)
# ---------------------------------------------------------------------------
def _butterworth(n, w):
    k = np.arange(1, n + 1)
    return w * np.exp(1j * np.pi * (2 * k + n - 1) / (2 * n))


def _sort_by_imag(p):
    p = np.asarray(p)
    return p[np.lexsort((p.real, p.imag))]


def _assert_same_multiset(actual, expected, atol):
    actual = np.asarray(actual)
    expected = np.asarray(expected)
    assert actual.shape == expected.shape
    dist = np.abs(actual[:, None] - expected[None, :])
    rows, cols = linear_sum_assignment(dist)
    assert np.max(dist[rows, cols]) <= atol, (actual, expected)


def _ext_pair(n):
    A = np.diag(np.ones(n - 1), 1)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return A, C


def _observer_matrix(L):
    n = len(L)
    A, C = _ext_pair(n)
    return A - np.reshape(L, (n, 1)) @ C


# ---------------------------------------------------------------------------
# matrices
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("order", ORDERS)
def test_chain_matrices_structure(order):
    A, B, C = chain_matrices(order)
    assert A.shape == (order, order) and B.shape == (order, 1) and C.shape == (1, order)
    np.testing.assert_array_equal(A, np.diag(np.ones(order - 1), 1))
    np.testing.assert_array_equal(B[:, 0], np.eye(order)[-1])
    np.testing.assert_array_equal(C[0], np.eye(order)[0])


@pytest.mark.parametrize("order", ORDERS)
def test_extended_chain_matrices_structure(order):
    A_e, B_e, C_e = extended_chain_matrices(order)
    A, B, C = chain_matrices(order)
    n = order + 1
    assert A_e.shape == (n, n) and B_e.shape == (n, 1) and C_e.shape == (1, n)
    np.testing.assert_array_equal(A_e[:order, :order], A)
    np.testing.assert_array_equal(A_e[:order, order:], B)  # N = B
    np.testing.assert_array_equal(A_e[order, :], np.zeros(n))
    np.testing.assert_array_equal(B_e[:, 0], np.eye(n)[order - 1])
    np.testing.assert_array_equal(C_e[0], np.eye(n)[0])


def test_numpy_integer_order_accepted():
    A, _, _ = chain_matrices(np.int64(3))
    assert A.shape == (3, 3)
    assert pi_observer_gains(np.int32(2), bandwidth=1.0).shape == (3,)


def test_all_lists_public_functions():
    for name in ("chain_matrices", "extended_chain_matrices", "pi_observer_gains",
                 "luenberger_gains", "chain_feedback_gains", "observer_poles",
                 "discretize_observer", "chain_closed_loop_matrix"):
        assert name in design.__all__
        assert callable(getattr(design, name))


# ---------------------------------------------------------------------------
# PI-observer, bandwidth design
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("w", BANDWIDTHS)
@pytest.mark.parametrize("order", ORDERS)
def test_pi_observer_bandwidth_butterworth_poles(order, w):
    n = order + 1
    L = pi_observer_gains(order, bandwidth=w)
    assert L.shape == (n,)
    poles = observer_poles(L)
    np.testing.assert_allclose(np.abs(poles), w, rtol=1e-8)
    np.testing.assert_allclose(_sort_by_imag(poles), _sort_by_imag(_butterworth(n, w)),
                               rtol=0, atol=1e-8 * w)
    # independent of observer_poles: normalized coefficients are Butterworth's
    coeffs = np.poly(_butterworth(n, 1.0)).real[1:]
    np.testing.assert_allclose(L / w ** np.arange(1, n + 1), coeffs, rtol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
def test_pi_observer_unit_riccati_solution(order):
    n = order + 1
    A, C = _ext_pair(n)
    Q = np.zeros((n, n))
    Q[-1, -1] = 1.0
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, np.eye(1))
    residual = A @ P + P @ A.T + Q - P @ C.T @ C @ P
    assert np.max(np.abs(residual)) < 1e-10
    np.testing.assert_allclose(pi_observer_gains(order, bandwidth=1.0), P[:, 0], rtol=1e-10)
    # observability of the extended pair (A_e, C_e)
    obs = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(n)])
    assert np.linalg.matrix_rank(obs) == n


@pytest.mark.parametrize("w", (7.0, 300.0))
@pytest.mark.parametrize("order", (1, 3))
def test_pi_observer_scaled_gain_solves_riccati_at_bandwidth(order, w):
    # P_ij(w) = P_ij(1) w^(i+j-1) solves eq. 14 with q = w^(2N) and gives L(w)
    n = order + 1
    A, C = _ext_pair(n)
    Q1 = np.zeros((n, n))
    Q1[-1, -1] = 1.0
    P1 = scipy.linalg.solve_continuous_are(A.T, C.T, Q1, np.eye(1))
    i = np.arange(1, n + 1)
    Pw = P1 * w ** (i[:, None] + i[None, :] - 1)
    Qw = Q1 * w ** (2 * n)
    residual = A @ Pw + Pw @ A.T + Qw - Pw @ C.T @ C @ Pw
    assert np.max(np.abs(residual)) < 1e-10 * np.max(np.abs(Qw))
    np.testing.assert_allclose(pi_observer_gains(order, bandwidth=w), Pw[:, 0], rtol=1e-10)


@pytest.mark.parametrize("w", (1.0, 2.5, 1e4))
def test_pi_observer_order1_closed_form(w):
    np.testing.assert_allclose(pi_observer_gains(1, bandwidth=w),
                               [np.sqrt(2.0) * w, w**2], rtol=1e-12)


def test_pi_observer_order2_closed_form():
    w = 40.0
    # third-order Butterworth: s^3 + 2 w s^2 + 2 w^2 s + w^3
    np.testing.assert_allclose(pi_observer_gains(2, bandwidth=w),
                               [2 * w, 2 * w**2, w**3], rtol=1e-12)


def test_pi_observer_bandwidth_equals_explicit_weights():
    order, w = 2, 3.0
    n = order + 1
    Q = np.zeros((n, n))
    Q[-1, -1] = w ** (2 * n)
    np.testing.assert_allclose(pi_observer_gains(order, Q=Q),
                               pi_observer_gains(order, bandwidth=w), rtol=1e-8)


# ---------------------------------------------------------------------------
# explicit Q, R
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("order", (1, 2, 4))
def test_pi_observer_explicit_weights_match_direct_solve(order):
    rng = np.random.default_rng(order)
    n = order + 1
    M = rng.standard_normal((n, n))
    Q = M @ M.T + 0.1 * np.eye(n)
    R = 0.37
    L = pi_observer_gains(order, Q=Q, R=R)
    A, C = _ext_pair(n)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, np.array([[R]]))
    np.testing.assert_allclose(L, (P @ C.T / R)[:, 0], rtol=1e-9)
    assert np.all(np.linalg.eigvals(A - L[:, None] @ C).real < 0)
    assert np.all(observer_poles(L).real < 0)


def test_pi_observer_explicit_singular_q_and_r_forms():
    order = 3
    n = order + 1
    rng = np.random.default_rng(7)
    v = rng.standard_normal(n)
    Q = np.outer(v, v)  # rank one, PSD, Q[-1,-1] > 0
    L_scalar = pi_observer_gains(order, Q=Q, R=2.0)
    L_matrix = pi_observer_gains(order, Q=Q, R=np.array([[2.0]]))
    np.testing.assert_array_equal(L_scalar, L_matrix)
    A, C = _ext_pair(n)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, 2.0 * np.eye(1))
    np.testing.assert_allclose(L_scalar, P[:, 0] / 2.0, rtol=1e-9)
    assert np.all(observer_poles(L_scalar).real < 0)
    # R defaults to 1
    np.testing.assert_allclose(pi_observer_gains(order, Q=Q), pi_observer_gains(order, Q=Q, R=1.0))


# ---------------------------------------------------------------------------
# Luenberger observer
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("w", BANDWIDTHS)
@pytest.mark.parametrize("order", ORDERS)
def test_luenberger_bandwidth_butterworth_poles(order, w):
    L = luenberger_gains(order, bandwidth=w)
    assert L.shape == (order,)
    poles = observer_poles(L, integral=False)
    np.testing.assert_allclose(np.abs(poles), w, rtol=1e-8)
    np.testing.assert_allclose(_sort_by_imag(poles), _sort_by_imag(_butterworth(order, w)),
                               rtol=0, atol=1e-8 * w)


def test_luenberger_order1_and_explicit_weights():
    np.testing.assert_allclose(luenberger_gains(1, bandwidth=12.0), [12.0], rtol=1e-12)
    order = 3
    rng = np.random.default_rng(11)
    M = rng.standard_normal((order, order))
    Q = M @ M.T
    L = luenberger_gains(order, Q=Q, R=0.5)
    A, B, C = chain_matrices(order)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, 0.5 * np.eye(1))
    np.testing.assert_allclose(L, P[:, 0] / 0.5, rtol=1e-9)
    assert np.all(np.linalg.eigvals(A - L[:, None] @ C).real < 0)


def test_observer_poles_match_plain_eigvals_for_moderate_gains():
    L = np.array([3.0, 5.0, 2.0, 0.5])
    expected = np.linalg.eigvals(_observer_matrix(L))
    _assert_same_multiset(observer_poles(L), expected, atol=1e-10)
    _assert_same_multiset(observer_poles(L, integral=False), expected, atol=1e-10)
    np.testing.assert_allclose(np.sort_complex(observer_poles([0.0, 0.0])), [0.0, 0.0])


# ---------------------------------------------------------------------------
# chain feedback
# ---------------------------------------------------------------------------
def test_chain_feedback_gains_paper_values():
    np.testing.assert_array_equal(chain_feedback_gains((-50,) * 4),
                                  [6250000.0, 500000.0, 15000.0, 200.0])
    np.testing.assert_array_equal(chain_feedback_gains((-10, -10)), [100.0, 20.0])
    np.testing.assert_array_equal(chain_feedback_gains([-3.0]), [3.0])


@pytest.mark.parametrize("seed", range(6))
def test_chain_feedback_gains_against_np_poly(seed):
    rng = np.random.default_rng(seed)
    n_real = int(rng.integers(0, 4))
    n_pairs = int(rng.integers(0 if n_real else 1, 3))
    real = -rng.uniform(0.5, 20.0, n_real)
    pairs = -rng.uniform(0.5, 20.0, n_pairs) + 1j * rng.uniform(0.1, 20.0, n_pairs)
    poles = np.concatenate([real, pairs, np.conj(pairs)])
    rng.shuffle(poles)
    K = chain_feedback_gains(poles)
    assert K.dtype == float and K.shape == (poles.size,)
    np.testing.assert_allclose(K, np.poly(poles).real[1:][::-1], rtol=1e-12)
    closed = chain_closed_loop_matrix(K)
    A, B, _ = chain_matrices(poles.size)
    np.testing.assert_allclose(closed, A - B @ K[None, :])
    _assert_same_multiset(np.linalg.eigvals(closed), poles, atol=1e-6 * np.max(np.abs(poles)))


def test_chain_feedback_gains_against_place_poles():
    poles = np.array([-1.0, -2.5, -4.0, -7.0])
    A, B, _ = chain_matrices(poles.size)
    placed = scipy.signal.place_poles(A, B, poles)
    K = chain_feedback_gains(poles)
    np.testing.assert_allclose(K, placed.gain_matrix[0], rtol=1e-9)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A - B @ K[None, :]).real),
                               np.sort(poles), rtol=1e-9)


def test_chain_feedback_gains_repeated_poles_closed_loop():
    K = chain_feedback_gains((-10, -10))
    # char. polynomial of the companion matrix is (s + 10)^2
    np.testing.assert_allclose(np.poly(chain_closed_loop_matrix(K)), [1.0, 20.0, 100.0])


# ---------------------------------------------------------------------------
# discretization
# ---------------------------------------------------------------------------
def _reference_integral(F, G, ts):
    val, _ = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(F * s) @ G, 0.0, ts,
                                      epsabs=1e-13, epsrel=1e-12)
    return val


@pytest.mark.parametrize("integral", (True, False))
@pytest.mark.parametrize("order,w,ts", [(1, 20.0, 0.01), (3, 5.0, 0.1), (2, 300.0, 1e-3)])
def test_discretize_observer_against_quadrature(order, w, ts, integral):
    L = pi_observer_gains(order, bandwidth=w) if integral else luenberger_gains(order, bandwidth=w)
    n = L.size
    if integral:
        _, B, _ = extended_chain_matrices(order)
    else:
        _, B, _ = chain_matrices(order)
    F = _observer_matrix(L)
    Phi, Gv, Gy = discretize_observer(L, ts, integral=integral)
    assert Phi.shape == (n, n) and Gv.shape == (n,) and Gy.shape == (n,)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(F * ts), rtol=1e-10, atol=1e-12)
    G = np.column_stack([B[:, 0], L])
    ref = _reference_integral(F, G, ts)
    scale = np.max(np.abs(ref), axis=0)
    np.testing.assert_allclose(Gv, ref[:, 0], rtol=0, atol=1e-9 * scale[0])
    np.testing.assert_allclose(Gy, ref[:, 1], rtol=0, atol=1e-9 * scale[1])
    _assert_same_multiset(np.linalg.eigvals(Phi),
                          np.exp(observer_poles(L, integral=integral) * ts), atol=1e-8)


def test_discretize_observer_against_ode_solution():
    order, w, ts = 2, 8.0, 0.05
    L = pi_observer_gains(order, bandwidth=w)
    _, B_e, _ = extended_chain_matrices(order)
    F = _observer_matrix(L)
    rng = np.random.default_rng(3)
    z0 = rng.standard_normal(order + 1)
    v, y = 1.7, -0.4

    def rhs(_t, z):
        return F @ z + B_e[:, 0] * v + L * y

    sol = scipy.integrate.solve_ivp(rhs, (0.0, ts), z0, method="DOP853",
                                    rtol=1e-11, atol=1e-13)
    assert sol.success
    Phi, Gv, Gy = discretize_observer(L, ts)
    np.testing.assert_allclose(Phi @ z0 + Gv * v + Gy * y, sol.y[:, -1], rtol=1e-8, atol=1e-10)


def test_discretize_input_enters_at_order_minus_one():
    # with L = 0 the PI-observer is the bare extended chain: v drives index order-1
    Phi, Gv, Gy = discretize_observer([0.0, 0.0, 0.0], 0.5)
    np.testing.assert_allclose(Gv, [0.5**2 / 2, 0.5, 0.0])
    np.testing.assert_array_equal(Gy, 0.0)
    np.testing.assert_allclose(Phi, scipy.linalg.expm(0.5 * np.diag([1.0, 1.0], 1)))
    _, Gv_l, _ = discretize_observer([0.0, 0.0, 0.0], 0.5, integral=False)
    np.testing.assert_allclose(Gv_l, [0.5**3 / 6, 0.5**2 / 2, 0.5])


# ---------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("func", (chain_matrices, extended_chain_matrices))
@pytest.mark.parametrize("bad", (0, -2))
def test_order_value_error(func, bad):
    with pytest.raises(ValueError, match="order"):
        func(bad)


@pytest.mark.parametrize("bad", (True, 2.0, "3", None))
def test_order_type_error(bad):
    with pytest.raises(TypeError, match="order"):
        chain_matrices(bad)
    with pytest.raises(TypeError, match="order"):
        pi_observer_gains(bad, bandwidth=1.0)
    with pytest.raises(TypeError, match="order"):
        luenberger_gains(bad, bandwidth=1.0)


def test_order_value_error_in_gain_design():
    with pytest.raises(ValueError, match="order"):
        pi_observer_gains(0, bandwidth=1.0)
    with pytest.raises(ValueError, match="order"):
        luenberger_gains(-1, bandwidth=1.0)


@pytest.mark.parametrize("bad", (0.0, -1.0, np.nan, np.inf, -np.inf))
def test_bandwidth_value_error(bad):
    with pytest.raises(ValueError, match="bandwidth"):
        pi_observer_gains(2, bandwidth=bad)
    with pytest.raises(ValueError, match="bandwidth"):
        luenberger_gains(2, bandwidth=bad)


@pytest.mark.parametrize("bad", ("10", True, 1 + 2j))
def test_bandwidth_type_error(bad):
    with pytest.raises(TypeError, match="bandwidth"):
        pi_observer_gains(2, bandwidth=bad)


def test_bandwidth_not_scalar():
    with pytest.raises(ValueError, match="bandwidth"):
        pi_observer_gains(2, bandwidth=[1.0, 2.0])


def test_bandwidth_overflow_is_value_error():
    with pytest.raises(ValueError, match="bandwidth"):
        pi_observer_gains(5, bandwidth=1e200)


def test_exactly_one_of_bandwidth_or_q():
    with pytest.raises(ValueError, match="bandwidth"):
        pi_observer_gains(2)
    with pytest.raises(ValueError, match="Q"):
        pi_observer_gains(2, bandwidth=1.0, Q=np.eye(3))
    with pytest.raises(ValueError, match="bandwidth"):
        luenberger_gains(2, R=1.0)


def test_r_with_bandwidth_rejected():
    with pytest.raises(ValueError, match="R"):
        pi_observer_gains(2, bandwidth=1.0, R=1.0)
    with pytest.raises(ValueError, match="R"):
        luenberger_gains(2, bandwidth=1.0, R=1.0)


@pytest.mark.parametrize("Q", [
    np.eye(2),                                   # wrong shape for order 2 (N = 3)
    np.eye(3)[:2],                               # not square
    np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),  # not symmetric
    np.diag([1.0, -1.0, 1.0]),                   # indefinite
    np.diag([1.0, np.nan, 1.0]),                 # not finite
    np.diag([1.0, 0.0, 0.0]),                    # undetectable (Q[-1,-1] = 0)
    np.zeros((3, 3)),                            # undetectable
])
def test_q_value_errors(Q):
    with pytest.raises(ValueError, match="Q"):
        pi_observer_gains(2, Q=Q)


def test_q_type_error():
    with pytest.raises(TypeError, match="Q"):
        pi_observer_gains(1, Q="eye")
    with pytest.raises(TypeError, match="Q"):
        pi_observer_gains(1, Q=np.eye(2) * 1j)


def test_luenberger_q_errors():
    with pytest.raises(ValueError, match="Q"):
        luenberger_gains(2, Q=np.eye(3))
    with pytest.raises(ValueError, match="Q"):
        luenberger_gains(2, Q=np.diag([1.0, 0.0]))


@pytest.mark.parametrize("R", (0.0, -1.0, np.nan, np.inf, np.eye(2), [1.0, 2.0]))
def test_r_value_errors(R):
    with pytest.raises(ValueError, match="R"):
        pi_observer_gains(1, Q=np.eye(2), R=R)


def test_r_type_error():
    with pytest.raises(TypeError, match="R"):
        pi_observer_gains(1, Q=np.eye(2), R="1")


def test_riccati_failure_is_value_error(monkeypatch):
    def failing(*args, **kwargs):
        raise np.linalg.LinAlgError("Failed to find a finite solution.")

    monkeypatch.setattr(scipy.linalg, "solve_continuous_are", failing)
    with pytest.raises(ValueError, match="Riccati"):
        pi_observer_gains(2, Q=np.eye(3))


def test_non_stabilizing_riccati_solution_is_value_error(monkeypatch):
    # scipy can silently return a non-stabilizing P; it must not pass through
    monkeypatch.setattr(scipy.linalg, "solve_continuous_are",
                        lambda a, b, q, r: np.zeros_like(q))
    with pytest.raises(ValueError, match="stabilizing"):
        luenberger_gains(2, Q=np.diag([0.0, 1.0]))


@pytest.mark.parametrize("bad", ([1.0], [], [[1.0, 2.0]], [1.0, np.nan], [np.inf, 1.0]))
def test_gains_value_errors_pi(bad):
    with pytest.raises(ValueError, match="gains"):
        observer_poles(bad)
    with pytest.raises(ValueError, match="gains"):
        discretize_observer(bad, 0.1)


@pytest.mark.parametrize("bad", ([], [[1.0]], [np.nan], 3.0))
def test_gains_value_errors_luenberger(bad):
    with pytest.raises(ValueError, match="gains"):
        observer_poles(bad, integral=False)
    with pytest.raises(ValueError, match="gains"):
        discretize_observer(bad, 0.1, integral=False)
    with pytest.raises(ValueError, match="gains"):
        chain_closed_loop_matrix(bad)


def test_luenberger_accepts_single_gain():
    np.testing.assert_allclose(observer_poles([4.0], integral=False), [-4.0])
    Phi, Gv, Gy = discretize_observer([4.0], 0.25, integral=False)
    np.testing.assert_allclose(Phi, [[np.exp(-1.0)]])
    np.testing.assert_allclose(Gy, [1.0 - np.exp(-1.0)])
    np.testing.assert_allclose(Gv, [(1.0 - np.exp(-1.0)) / 4.0])


@pytest.mark.parametrize("bad", ("1,2", ["a", "b"], [1 + 1j, 2.0], [True, False]))
def test_gains_type_errors(bad):
    with pytest.raises(TypeError, match="gains"):
        observer_poles(bad)
    with pytest.raises(TypeError, match="gains"):
        discretize_observer(bad, 0.1)


def test_integral_flag_type_error():
    with pytest.raises(TypeError, match="integral"):
        observer_poles([1.0, 2.0], integral="yes")


@pytest.mark.parametrize("bad", (0.0, -0.1, np.nan, np.inf, [0.1, 0.2]))
def test_sample_time_value_errors(bad):
    with pytest.raises(ValueError, match="sample_time"):
        discretize_observer([2.0, 1.0], bad)


def test_sample_time_type_error():
    with pytest.raises(TypeError, match="sample_time"):
        discretize_observer([2.0, 1.0], "0.1")


@pytest.mark.parametrize("bad", (
    [],                         # empty
    [-1.0, np.nan],             # not finite
    [[-1.0, -2.0]],             # not 1-D
    -1.0,                       # 0-d
    [-1.0 + 1j, -2.0],          # unpaired complex pole
    [-1.0 + 1j, -1.0 - 2j],     # imaginary parts do not match
    [-1.0, 0.0],                # on the imaginary axis
    [-1.0, 2.0],                # right half plane
    [1j, -1j],                  # purely imaginary pair
))
def test_poles_value_errors(bad):
    with pytest.raises(ValueError, match="poles"):
        chain_feedback_gains(bad)


def test_poles_left_half_plane_message():
    with pytest.raises(ValueError, match="poles must lie in the open left half plane"):
        chain_feedback_gains([-1.0, 0.5])


def test_poles_type_error():
    with pytest.raises(TypeError, match="poles"):
        chain_feedback_gains("-1, -2")


def test_absurd_chain_order_is_refused_before_allocating():
    from pi_robust.design import MAX_ORDER, luenberger_gains, pi_observer_gains

    for fn in (pi_observer_gains, luenberger_gains):
        with pytest.raises(ValueError, match="order must be at most"):
            fn(10**6, bandwidth=1.0)
    assert pi_observer_gains(MAX_ORDER, bandwidth=1.0).size == MAX_ORDER + 1
