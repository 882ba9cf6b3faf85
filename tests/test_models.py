"""ThreeMassChain against eq. 23 and against Lie derivatives computed independently by sympy."""

import numpy as np
import pytest
import sympy as sp

import pi_robust as pr


def eq23(x, u, d, m=0.5, k=217.0, kp=63.5):
    x1, x2, x3, v1, v2, v3 = x
    a1 = (k * (-2 * x1 + x2) + kp * (-x1**3 + (x2 - x1) ** 3) + u[0] + d[0]) / m
    a2 = (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u[1] + d[1]) / m
    a3 = (k * (x2 - x3) + kp * (x2 - x3) ** 3 + d[2]) / m
    return np.array([v1, v2, v3, a1, a2, a3])


def test_dynamics_match_eq23():
    rng = np.random.default_rng(1)
    for params in [(0.5, 217.0, 63.5), (1.3, 50.0, 0.0), (0.2, 400.0, 500.0)]:
        plant = pr.ThreeMassChain(*params)
        for _ in range(20):
            x, u, d = rng.normal(size=6), rng.normal(size=2) * 10, rng.normal(size=3) * 5
            np.testing.assert_allclose(plant.dynamics(x, u, d), eq23(x, u, d, *params), rtol=1e-13, atol=1e-12)


@pytest.fixture(scope="module")
def lie_terms():
    """alpha and Gamma from repeated Lie derivatives of h along f, g (eq. 3-5), by sympy."""
    m, k, kp = sp.Rational(1, 2), sp.Float(217.0), sp.Float(63.5)
    q = sp.symbols("x1 x2 x3")
    w = sp.symbols("w1 w2 w3")
    x = sp.Matrix([*q, *w])
    x1, x2, x3 = q
    f = sp.Matrix(
        [
            *w,
            (k * (-2 * x1 + x2) + kp * (-(x1**3) + (x2 - x1) ** 3)) / m,
            (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3)) / m,
            (k * (x2 - x3) + kp * (x2 - x3) ** 3) / m,
        ]
    )
    g = sp.Matrix([[0, 0], [0, 0], [0, 0], [1 / m, 0], [0, 1 / m], [0, 0]])

    def lie(phi, field):
        return (sp.Matrix([phi]).jacobian(x) * field)[0, 0]

    alphas, rows = [], []
    for h, r in ((x1, 2), (x3, 4)):
        phi = h
        for _ in range(r - 1):
            assert all(sp.simplify(lie(phi, g[:, j])) == 0 for j in range(2))  # no input before order r
            phi = lie(phi, f)
        rows.append([sp.simplify(lie(phi, g[:, j])) for j in range(2)])
        alphas.append(lie(phi, f))
    fa = sp.lambdify([x], sp.Matrix(alphas), "numpy")
    fg = sp.lambdify([x], sp.Matrix(rows), "numpy")
    return fa, fg


def test_linearization_matches_sympy_lie_derivatives(lie_terms):
    fa, fg = lie_terms
    plant = pr.ThreeMassChain()
    rng = np.random.default_rng(2)
    for _ in range(200):
        x = rng.uniform(-1, 1, size=6) * np.array([0.5, 0.5, 0.5, 3, 3, 3])
        alpha, gamma = plant.linearization(x)
        np.testing.assert_allclose(alpha, np.asarray(fa(x), dtype=float).ravel(), rtol=1e-11, atol=1e-8)
        np.testing.assert_allclose(gamma, np.asarray(fg(x), dtype=float), rtol=1e-12, atol=1e-12)


def test_decoupling_matrix_is_the_documented_diagonal():
    plant = pr.ThreeMassChain(m=0.7, k=100.0, kp=20.0)
    x = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(plant.decoupling_matrix(x), np.diag([1 / 0.7, (100 + 3 * 20 * 0.25) / 0.49]))


def test_disturbance_estimate_inverts_eq24_25():
    plant = pr.ThreeMassChain()
    x = np.array([0.2, 0.1, 0.3, 0.0, 0.0, 0.0])
    d = np.array([5.0, -3.0, 7.0])
    b = plant.decoupling_matrix(x)[1, 1]
    eta = np.array([d[0] / plant.m, b * (d[1] - d[2]), d[1] / plant.m])
    np.testing.assert_allclose(plant.disturbance_estimate(x, eta), d, rtol=1e-13)


def test_d3_bias_factor():
    plant = pr.ThreeMassChain()
    assert plant.d3_bias_factor(10.0) == pytest.approx(1 + 100 / (0.5 * 217 / 0.25))


@pytest.mark.parametrize(
    "kwargs, name",
    [({"m": -1.0}, "m"), ({"m": 0.0}, "m"), ({"k": 0.0}, "k"), ({"kp": -1.0}, "kp"), ({"m": float("nan")}, "m"),
     ({"k": float("inf")}, "k")],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        pr.ThreeMassChain(**kwargs)


def test_bad_parameter_type_raises():
    with pytest.raises(TypeError, match="m"):
        pr.ThreeMassChain(m="heavy")


def test_wrong_shapes_raise():
    plant = pr.ThreeMassChain()
    with pytest.raises(ValueError, match="x must have 6"):
        plant.dynamics(np.zeros(5), np.zeros(2))
    with pytest.raises(ValueError, match="u must have 2"):
        plant.dynamics(np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match="d must have 3"):
        plant.dynamics(np.zeros(6), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="x must be finite"):
        plant.linearization([0, 0, np.nan, 0, 0, 0])
