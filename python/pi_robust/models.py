"""Plant models: the nominal dynamics and linearization terms the controller is built on."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from . import _core
from ._validation import real, vector

__all__ = ["ThreeMassChain"]


class ThreeMassChain:
    """The paper's nonlinear three-mass spring chain (section 5, eq. 23).

    ``m x1'' = k(-2 x1 + x2) + kp[-x1^3 + (x2 - x1)^3] + u1 + d1``,
    ``m x2'' = k(x1 - 2 x2 + x3) + kp[(x3 - x2)^3 - (x2 - x1)^3] + u2 + d2``,
    ``m x3'' = k(x2 - x3) + kp (x2 - x3)^3 + d3``.

    Parameters
    ----------
    m : float, default 0.5
        Mass of each body [kg], > 0.
    k : float, default 217.0
        Linear spring stiffness [N/m], > 0 (the decoupling matrix is singular for k = 0).
    kp : float, default 63.5
        Cubic spring coefficient [N/m^3], >= 0.

    Notes
    -----
    State ordering is (x1, x2, x3, x1', x2', x3'); inputs (u1, u2) are forces on masses 1 and 2;
    all displacements are measured; the controlled outputs are y1 = x1 (relative degree 2) and
    y2 = x3 (relative degree 4), so r = 6 = n. The velocity x2' is given by no output chain and
    comes from an extra observer (eq. 30). The dynamics run in C++ (``pi_robust._core``).

    Examples
    --------
    >>> plant = ThreeMassChain()
    >>> alpha, gamma = plant.linearization([0, 0, 0, 0, 0, 0])
    >>> gamma.diagonal().tolist()
    [2.0, 868.0]
    """

    state_names = ("x1", "x2", "x3", "x1'", "x2'", "x3'")
    input_names = ("u1", "u2")
    measurement_names = ("x1", "x2", "x3")
    output_names = ("x1", "x3")
    disturbance_names = ("d1", "d2", "d3")
    relative_degree = (2, 4)
    output_coordinates = (0, 2)
    extra_coordinates = (1,)
    n_states = 6
    n_inputs = 2
    n_outputs = 2
    n_measurements = 3
    n_disturbances = 3
    structure = "mechanical"
    measured_states = ()
    zero_coordinates = ()

    _core_module = _core
    _core_controllers = {"pi": _core.ThreeMassChainPIController, "luenberger": _core.ThreeMassChainLuenbergerController}

    def __init__(self, m: float = 0.5, k: float = 217.0, kp: float = 63.5) -> None:
        self._m = real(m, "m", positive=True)
        self._k = real(k, "k", positive=True)
        self._kp = real(kp, "kp", nonnegative=True)
        self._core = _core.ThreeMassChain(self._m, self._k, self._kp)

    @property
    def m(self) -> float:
        """Mass of each body [kg]."""
        return self._m

    @property
    def k(self) -> float:
        """Linear spring stiffness [N/m]."""
        return self._k

    @property
    def kp(self) -> float:
        """Cubic spring coefficient [N/m^3]."""
        return self._kp

    @property
    def parameters(self) -> dict:
        """The model parameters as a dict (m, k, kp)."""
        return {"m": self._m, "k": self._k, "kp": self._kp}

    def __repr__(self) -> str:
        return f"ThreeMassChain(m={self._m!r}, k={self._k!r}, kp={self._kp!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ThreeMassChain) and self.parameters == other.parameters

    def __hash__(self) -> int:
        return hash(("ThreeMassChain", self._m, self._k, self._kp))

    def dynamics(self, x, u, d=None) -> np.ndarray:
        """The true dynamics x' = f(x) + g(x) u + E d (eq. 23), evaluated in C++.

        Parameters
        ----------
        x : array_like (6,)
            State (x1, x2, x3, x1', x2', x3').
        u : array_like (2,)
            Forces on masses 1 and 2 [N].
        d : array_like (3,), optional
            Disturbance forces [N]; default zero.

        Returns
        -------
        ndarray (6,)

        Raises
        ------
        ValueError
            Wrong length or non-finite entries (the message names the argument).
        """
        d = np.zeros(3) if d is None else vector(d, "d", 3)
        return self._core.dynamics(vector(x, "x", 6), vector(u, "u", 2), d)

    def to_nlsys(self, disturbance=None, *, name="plant"):
        """This plant as a ``control.NonlinearIOSystem`` (:func:`pi_robust.interop.plant_nlsys`)."""
        from .interop import plant_nlsys

        return plant_nlsys(self, disturbance, name=name)

    def measure(self, x) -> np.ndarray:
        """The sensor vector of state `x` (6,): the displacements (x1, x2, x3), in C++."""
        return self._core.measure(vector(x, "x", 6))

    def output(self, x) -> np.ndarray:
        """The controlled outputs (x1, x3) of state `x` (6,), in C++."""
        return self._core.output(vector(x, "x", 6))

    @property
    def default_state(self) -> np.ndarray:
        """The initial state a simulation starts from by default: at rest at the origin."""
        return np.zeros(6)

    def linearization(self, x) -> Tuple[np.ndarray, np.ndarray]:
        """(alpha(x), Gamma(x)) with y^(r) = alpha + Gamma u for the nominal model (eq. 3, 4, 27).

        Returns
        -------
        alpha : ndarray (2,)
            ``[L_f^2 h1, L_f^4 h2]``.
        gamma : ndarray (2, 2)
            The decoupling matrix ``diag(1/m, (k + 3 kp (x2 - x3)^2) / m^2)``.
        """
        return self._core.linearization(vector(x, "x", 6))

    def decoupling_matrix(self, x) -> np.ndarray:
        """The decoupling matrix Gamma(x) of eq. 4 at state `x` (6,); see :meth:`linearization`."""
        return self.linearization(x)[1]

    def nominal_acceleration(self, x, u) -> np.ndarray:
        """The nominal accelerations f(q, q') + g u (the input of the extra observer, eq. 30).

        Parameters
        ----------
        x : array_like (6,)
        u : array_like (2,)

        Returns
        -------
        ndarray (3,)
        """
        return self._core.nominal_acceleration(vector(x, "x", 6), vector(u, "u", 2))

    def disturbance_estimate(self, x, eta) -> np.ndarray:
        """Disturbances in original coordinates from the observers' lumped inputs (section 4.2).

        ``eta`` holds (eta1, eta2, eta3): the estimates of the chain observers on x1 and x3 and of
        the extra observer on x2. Returns (d1, d2, d3) = (m eta1, m eta3, d2 - eta2 / Gamma_22):
        the inverse of eq. 24, 25 and the definition of eta3. Eq. 25 leaves out the d3''/m term of
        eta2, so for d3 = a sin(w t) the estimate of d3 is a (1 + w^2 / (m Gamma_22)) sin(w t).
        """
        return self._core.disturbance_estimate(vector(x, "x", 6), vector(eta, "eta", 3))

    def d3_bias_factor(self, omega: float, x: Optional[np.ndarray] = None) -> float:
        """The amplitude factor 1 + omega^2 / (m Gamma_22(x)) of the d3 estimate for d3 = a sin(omega t).

        Eq. 25 neglects the d3''/m term of eta2, so d3 = d2 - eta2 / Gamma_22 overestimates a sine
        of frequency `omega` by this factor (section 4.2; measured 1.229 in the paper's scenario).

        Parameters
        ----------
        omega : float
            Frequency [rad/s].
        x : array_like (6,), optional
            State at which Gamma_22 is taken (default the origin, where x2 = x3).

        Returns
        -------
        float
        """
        omega = real(omega, "omega")
        gamma22 = self.decoupling_matrix(np.zeros(6) if x is None else x)[1, 1]
        return 1.0 + omega**2 / (self._m * gamma22)
