"""Symbolic descriptions of systems for the general method (:mod:`pi_robust.symbolic`): the
paper's example and three it never saw. Each returns an analysed
:class:`~pi_robust.symbolic.ControlAffineSystem`; ``.compile()`` gives a plant for the C++ loop.
"""

from __future__ import annotations

import sympy as sp

from .symbolic import ControlAffineSystem, mechanical_system

__all__ = ["damped_two_mass", "flexible_joint_arm", "three_mass_chain", "two_link_manipulator"]


def three_mass_chain(m: float = 0.5, k: float = 217.0, kp: float = 63.5) -> ControlAffineSystem:
    """The paper's plant (eq. 23), described symbolically: the cross-check of the general path
    against the hand-written :class:`pi_robust.ThreeMassChain`."""
    x1, x2, x3, w1, w2, w3, u1, u2 = sp.symbols("x1 x2 x3 x1' x2' x3' u1 u2")
    M, K, KP = sp.symbols("m k kp")
    acc = [
        (K * (-2 * x1 + x2) + KP * (-(x1**3) + (x2 - x1) ** 3) + u1) / M,
        (K * (x1 - 2 * x2 + x3) + KP * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u2) / M,
        (K * (x2 - x3) + KP * (x2 - x3) ** 3) / M,
    ]
    return mechanical_system([x1, x2, x3], [w1, w2, w3], acc, [u1, u2], [x1, x3],
                             disturbance_matrix=sp.eye(3) / M, params={M: m, K: k, KP: kp},
                             name="ThreeMassChainSym")


def flexible_joint_arm(inertia_link: float = 0.031, inertia_motor: float = 0.004, stiffness: float = 7.0,
                       mgl: float = 0.8) -> ControlAffineSystem:
    """Single-link robot arm with an elastic joint (Spong's model): SISO, relative degree 4.

    ``I q1'' + MgL sin q1 + K (q1 - q2) = d1``, ``J q2'' - K (q1 - q2) = u + d2``; both angles
    measured, the link angle q1 controlled. r = n = 4: no zero dynamics; the motor velocity q2'
    comes from an extra observer. Disturbance torques d1 (link), d2 (motor).
    """
    q1, q2, w1, w2, u = sp.symbols("q1 q2 q1' q2' u")
    I, J, K, MGL = sp.symbols("I J K MgL")
    acc = [(-MGL * sp.sin(q1) - K * (q1 - q2)) / I, (K * (q1 - q2) + u) / J]
    return mechanical_system([q1, q2], [w1, w2], acc, [u], [q1],
                             disturbance_matrix=sp.diag(1 / I, 1 / J),
                             params={I: inertia_link, J: inertia_motor, K: stiffness, MGL: mgl},
                             name="FlexibleJointArm")


def two_link_manipulator(m1: float = 1.0, m2: float = 0.8, l1: float = 0.5, lc1: float = 0.25,
                         lc2: float = 0.2, i1: float = 0.02, i2: float = 0.015,
                         gravity: float = 9.81) -> ControlAffineSystem:
    """Two-link planar manipulator in a vertical plane: MIMO, r = (2, 2), torques at both joints.

    ``M(q) q'' + C(q, q') q' + G(q) = tau + d``, i.e. q'' = M^-1 (tau + d - C q' - G): the
    decoupling matrix is M(q)^-1 and the disturbance torques enter every channel through M^-1,
    here taken as acceleration disturbances (E_a = I) so the mechanical class of eq. 19 applies.
    """
    q1, q2, w1, w2, t1, t2 = sp.symbols("q1 q2 q1' q2' tau1 tau2")
    M1, M2, L1, LC1, LC2, I1, I2, G = sp.symbols("m1 m2 l1 lc1 lc2 I1 I2 g")
    a = M1 * LC1**2 + M2 * (L1**2 + LC2**2) + I1 + I2
    b = M2 * L1 * LC2
    dd = M2 * LC2**2 + I2
    Mq = sp.Matrix([[a + 2 * b * sp.cos(q2), dd + b * sp.cos(q2)], [dd + b * sp.cos(q2), dd]])
    h = -b * sp.sin(q2)
    Cq = sp.Matrix([[h * w2, h * (w1 + w2)], [-h * w1, 0]])
    Gq = sp.Matrix([(M1 * LC1 + M2 * L1) * G * sp.cos(q1) + M2 * LC2 * G * sp.cos(q1 + q2),
                    M2 * LC2 * G * sp.cos(q1 + q2)])
    Minv = Mq.inv()
    Minv = Minv.applyfunc(sp.simplify)
    drift = Minv * (-Cq * sp.Matrix([w1, w2]) - Gq)
    return mechanical_system([q1, q2], [w1, w2], list(drift), [t1, t2], [q1, q2], input_matrix=Minv,
                             params={M1: m1, M2: m2, L1: l1, LC1: lc1, LC2: lc2, I1: i1, I2: i2, G: gravity},
                             name="TwoLinkManipulator")


def damped_two_mass(m1: float = 1.0, m2: float = 0.5, k1: float = 40.0, k: float = 20.0, c: float = 2.0,
                    kp: float = 50.0) -> ControlAffineSystem:
    """Two masses, force on mass 1, only x1 controlled: r = 2 < n = 4, so the internal dynamics
    of eq. 8 (mass 2) remain; they are stable because of the damper.

    ``m1 x1'' = -k1 x1 - k (x1 - x2) - c (x1' - x2') + u + d1``,
    ``m2 x2'' = k (x1 - x2) + c (x1' - x2') - kp (x2 - x1)^3 + d2``.
    With x1 held at 0 the zero dynamics are m2 x2'' = -k x2 - c x2' - kp x2^3: linearized,
    eigenvalues the roots of m2 s^2 + c s + k.
    """
    x1, x2, w1, w2, u = sp.symbols("x1 x2 x1' x2' u")
    M1, M2, K1, K, C, KP = sp.symbols("m1 m2 k1 k c kp")
    acc = [(-K1 * x1 - K * (x1 - x2) - C * (w1 - w2) + u) / M1,
           (K * (x1 - x2) + C * (w1 - w2) - KP * (x2 - x1) ** 3) / M2]
    return mechanical_system([x1, x2], [w1, w2], acc, [u], [x1], disturbance_matrix=sp.diag(1 / M1, 1 / M2),
                             params={M1: m1, M2: m2, K1: k1, K: k, C: c, KP: kp}, name="DampedTwoMass")
