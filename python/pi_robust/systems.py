"""Symbolic descriptions of systems for the general method (:mod:`pi_robust.symbolic`): the
paper's example and systems it never saw, mechanical (eq. 19-22) and of the general class of
eq. 1 (electro-mechanical, process, relative degree 1). Each returns an analysed
:class:`~pi_robust.symbolic.ControlAffineSystem`; ``.compile()`` gives a plant for the C++ loop.

Every physical keyword is checked at the call and named in the message by its keyword: a
``TypeError`` for what is not a real number (a bool, a str, None; a 0-d numpy array is one), a
``ValueError`` for a non-finite value or one of the wrong sign. Masses, lengths, inertias,
stiffnesses, resistances, inductances, areas and the gap must be > 0; a friction or a cubic
stiffness coefficient may be 0; a builder's docstring names the keywords of any sign (a damping,
a speed, a gain whose sign is a model).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from ._validation import _short, real
from .symbolic import ControlAffineSystem, mechanical_system

__all__ = ["damped_two_mass", "field_controlled_dc_motor", "flexible_joint_arm", "magnetic_levitation",
           "quadrotor", "quadruple_tank", "three_mass_chain", "two_link_manipulator", "unicycle"]


def _numbers(value, name: str, size: int, what: str) -> list:
    """`value` as `size` finite real numbers > 0, each checked by :func:`real` with its index
    (``inertia[1]``), so a bad entry is named by its place in the builder's keyword."""
    if isinstance(value, (str, bytes, bool, np.bool_)) or value is None:
        raise TypeError(f"{name} must be {size} real numbers > 0 {what}, got {_short(value)}")
    items = np.asarray(value, dtype=object) if not isinstance(value, np.ndarray) else value
    if items.shape != (size,):
        raise ValueError(f"{name} must be {size} real numbers > 0 {what}, got {_short(value)}")
    return [real(item, f"{name}[{k}]", positive=True) for k, item in enumerate(items)]


def three_mass_chain(m: float = 0.5, k: float = 217.0, kp: float = 63.5) -> ControlAffineSystem:
    """The paper's plant (eq. 23), described symbolically: the cross-check of the general path
    against the hand-written :class:`pi_robust.ThreeMassChain`. As there, m > 0, k > 0 and
    kp >= 0."""
    m, k, kp = real(m, "m", positive=True), real(k, "k", positive=True), real(kp, "kp", nonnegative=True)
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

    The inertias and the stiffness must be > 0; `mgl` (M g L) may have any sign (0: an arm in a
    horizontal plane; negative: the angle measured from the upright).
    """
    inertia_link = real(inertia_link, "inertia_link", positive=True)
    inertia_motor = real(inertia_motor, "inertia_motor", positive=True)
    stiffness = real(stiffness, "stiffness", positive=True)
    mgl = real(mgl, "mgl")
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

    The masses m1, m2, the length l1 and the centroidal inertias i1, i2 must be > 0, `gravity`
    >= 0 (0: the arm in a horizontal plane); lc1, lc2, the signed distances of the links' centres
    of mass from their joints, may have any sign (a counterweighted link).
    """
    m1, m2, l1 = real(m1, "m1", positive=True), real(m2, "m2", positive=True), real(l1, "l1", positive=True)
    lc1, lc2 = real(lc1, "lc1"), real(lc2, "lc2")
    i1, i2 = real(i1, "i1", positive=True), real(i2, "i2", positive=True)
    gravity = real(gravity, "gravity", nonnegative=True)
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

    The masses and the stiffnesses k1, k must be > 0, the cubic coefficient kp >= 0; the damping
    c may have any sign (0: critical zero dynamics; negative, an active element: unstable ones).
    """
    m1, m2 = real(m1, "m1", positive=True), real(m2, "m2", positive=True)
    k1, k = real(k1, "k1", positive=True), real(k, "k", positive=True)
    c, kp = real(c, "c"), real(kp, "kp", nonnegative=True)
    x1, x2, w1, w2, u = sp.symbols("x1 x2 x1' x2' u")
    M1, M2, K1, K, C, KP = sp.symbols("m1 m2 k1 k c kp")
    acc = [(-K1 * x1 - K * (x1 - x2) - C * (w1 - w2) + u) / M1,
           (K * (x1 - x2) + C * (w1 - w2) - KP * (x2 - x1) ** 3) / M2]
    return mechanical_system([x1, x2], [w1, w2], acc, [u], [x1], disturbance_matrix=sp.diag(1 / M1, 1 / M2),
                             params={M1: m1, M2: m2, K1: k1, K: k, C: c, KP: kp}, name="DampedTwoMass")


def magnetic_levitation(mass: float = 0.05, gravity: float = 9.81, force_constant: float = 4.905e-5,
                        resistance: float = 5.0, inductance: float = 0.1, gap: float = 0.01) -> ControlAffineSystem:
    """A steel ball held below an electromagnet: the textbook benchmark of input-output
    linearization. States gap y [m] (measured, controlled), velocity v [m/s], coil current
    i [A]; input the coil voltage u [V]:

    ``y' = v``, ``m v' = m g - k i^2 / y^2 + d``, ``L i' = -R i + u``.

    r = n = 3 (no zero dynamics), Gamma = -2 k i / (m L y^2), singular at i = 0; the chain map
    (y, y', y'') = (y, v, g - k i^2 / (m y^2)) has the closed-form inverse
    i = y sqrt(m (g - y'') / k) (the branch i > 0). `gap` sets the operating point: the ball at
    rest at y = gap with the current that holds it, i0 = gap sqrt(m g / k). The unknown input d
    is a force on the ball [N]. Every keyword must be > 0.
    """
    mass, gravity = real(mass, "mass", positive=True), real(gravity, "gravity", positive=True)
    force_constant = real(force_constant, "force_constant", positive=True)
    resistance = real(resistance, "resistance", positive=True)
    inductance = real(inductance, "inductance", positive=True)
    gap = real(gap, "gap", positive=True)
    y, v, i, u = sp.symbols("y v i u")
    m, g, k, R, L = sp.symbols("m g k R L")
    i0 = gap * math.sqrt(mass * gravity / force_constant)
    return ControlAffineSystem(
        [y, v, i], [u], [v, g - k * i**2 / (m * y**2), -R * i / L], [[0], [0], [1 / L]], [y],
        E=[[0], [1 / m], [0]], params={m: mass, g: gravity, k: force_constant, R: resistance, L: inductance},
        name="MagneticLevitation", disturbance_names=["force"], operating_point={y: gap, i: i0})


#: Johansson's quadruple-tank process (IEEE TCST 8(3), 2000), Table I and the minimum-phase
#: operating point P-: areas [cm^2], outlets [cm^2], pump gains [cm^3/(V s)], valve settings.
QUADRUPLE_TANK = {"A1": 28.0, "A2": 32.0, "A3": 28.0, "A4": 32.0, "a1": 0.071, "a2": 0.057, "a3": 0.071,
                  "a4": 0.057, "g": 981.0, "k1": 3.33, "k2": 3.35, "gamma1": 0.70, "gamma2": 0.60}


def quadruple_tank(pump_voltages=(3.0, 3.0), **overrides) -> ControlAffineSystem:
    """Johansson's quadruple-tank process: four tanks, two pumps, the two lower levels h1, h2
    [cm] measured and controlled, the upper levels h3, h4 not measured:

    ``A1 h1' = -a1 sqrt(2 g h1) + a3 sqrt(2 g h3) + gamma1 k1 v1 + d1``,
    ``A2 h2' = -a2 sqrt(2 g h2) + a4 sqrt(2 g h4) + gamma2 k2 v2 + d2``,
    ``A3 h3' = -a3 sqrt(2 g h3) + (1 - gamma2) k2 v2``,
    ``A4 h4' = -a4 sqrt(2 g h4) + (1 - gamma1) k1 v1``,

    with the published parameters (:data:`QUADRUPLE_TANK`; override any by name) in the
    minimum-phase setting gamma1 = 0.70, gamma2 = 0.60. r = (1, 1): a process with relative
    degree 1 in both outputs and a two-dimensional zero dynamics (the upper tanks), which the
    controller integrates. d1, d2 are unknown inflows into the lower tanks [cm^3/s]. The
    operating point is the equilibrium for the pump voltages `pump_voltages` [V] (3 V each:
    h close to the paper's P-, 12.3, 12.8, 1.6, 1.4 cm).

    `pump_voltages` must be 2 real numbers > 0; every parameter > 0, the valve settings gamma1,
    gamma2 in (0, 1).
    """
    v1, v2 = _numbers(pump_voltages, "pump_voltages", 2, "(v1, v2) [V]")
    p = dict(QUADRUPLE_TANK)
    for key, value in overrides.items():
        if key not in p:
            raise ValueError(f"unknown quadruple-tank parameter {key!r}; valid: {sorted(p)}")
        p[key] = real(value, key, positive=True)
        if key.startswith("gamma") and not p[key] < 1.0:
            raise ValueError(f"{key} must be in (0, 1) (the fraction of the pump's flow into a lower tank), "
                             f"got {p[key]!r}")
    h = sp.symbols("h1 h2 h3 h4")
    v = sp.symbols("v1 v2")
    P = {name: sp.Symbol(name) for name in p}
    A = [P["A1"], P["A2"], P["A3"], P["A4"]]
    a = [P["a1"], P["a2"], P["a3"], P["a4"]]
    q = [a[j] * sp.sqrt(2 * P["g"] * h[j]) for j in range(4)]
    f = [(-q[0] + q[2]) / A[0], (-q[1] + q[3]) / A[1], -q[2] / A[2], -q[3] / A[3]]
    G = [[P["gamma1"] * P["k1"] / A[0], 0], [0, P["gamma2"] * P["k2"] / A[1]],
         [0, (1 - P["gamma2"]) * P["k2"] / A[2]], [(1 - P["gamma1"]) * P["k1"] / A[3], 0]]
    # the equilibrium for the pump voltages: outflow = inflow in every tank
    flow3 = (1 - p["gamma2"]) * p["k2"] * v2
    flow4 = (1 - p["gamma1"]) * p["k1"] * v1
    flow1 = p["gamma1"] * p["k1"] * v1 + flow3
    flow2 = p["gamma2"] * p["k2"] * v2 + flow4
    level = [(flow / p[name]) ** 2 / (2 * p["g"]) for flow, name in
             ((flow1, "a1"), (flow2, "a2"), (flow3, "a3"), (flow4, "a4"))]
    return ControlAffineSystem(
        list(h), list(v), f, G, [h[0], h[1]], E=[[1 / A[0], 0], [0, 1 / A[1]], [0, 0], [0, 0]],
        params={P[name]: value for name, value in p.items()}, name="QuadrupleTank",
        disturbance_names=["inflow1", "inflow2"], operating_point=dict(zip(h, level)))


def field_controlled_dc_motor(armature_resistance: float = 1.0, armature_inductance: float = 0.02,
                              armature_voltage: float = 24.0, field_resistance: float = 20.0,
                              field_inductance: float = 1.0, motor_constant: float = 0.8, inertia: float = 0.02,
                              friction: float = 0.01, speed: float = 100.0) -> ControlAffineSystem:
    """A DC motor controlled through its field (armature at a constant voltage): states field
    current i_f, armature current i_a [A] and speed w [rad/s]; input the field voltage u [V];
    output the speed:

    ``L_f i_f' = -R_f i_f + u``, ``L_a i_a' = -R_a i_a - c i_f w + V_a``,
    ``J w' = c i_f i_a - b w + d`` (d a load torque [N m]).

    r = 2 < n = 3, Gamma = c i_a / (J L_f): a one-dimensional zero dynamics (in i_a) that the
    armature-current sensor replaces (compile with ``measured_states=["i_a"]``). Operating point:
    the equilibrium at speed `speed` on the branch of the larger armature current, where the
    zero dynamics are stable (i_a^2 > b w^2 / R_a).

    Resistances, inductances, the armature voltage, the motor constant and the inertia must be
    > 0, the friction >= 0; the speed may have any sign.
    """
    armature_resistance = real(armature_resistance, "armature_resistance", positive=True)
    armature_inductance = real(armature_inductance, "armature_inductance", positive=True)
    armature_voltage = real(armature_voltage, "armature_voltage", positive=True)
    field_resistance = real(field_resistance, "field_resistance", positive=True)
    field_inductance = real(field_inductance, "field_inductance", positive=True)
    motor_constant = real(motor_constant, "motor_constant", positive=True)
    inertia = real(inertia, "inertia", positive=True)
    friction = real(friction, "friction", nonnegative=True)
    speed = real(speed, "speed")
    i_f, i_a, w, u = sp.symbols("i_f i_a w u")
    Ra, La, Va, Rf, Lf, c, J, b = sp.symbols("R_a L_a V_a R_f L_f c J b")
    disc = armature_voltage**2 - 4 * armature_resistance * friction * speed**2
    if disc <= 0:
        raise ValueError(f"speed = {speed} rad/s cannot be held with armature_voltage = {armature_voltage} V")
    ia0 = (armature_voltage + math.sqrt(disc)) / (2 * armature_resistance)
    if0 = friction * speed / (motor_constant * ia0)
    return ControlAffineSystem(
        [i_f, i_a, w], [u], [-Rf * i_f / Lf, (-Ra * i_a - c * i_f * w + Va) / La, (c * i_f * i_a - b * w) / J],
        [[1 / Lf], [0], [0]], [w], E=[[0], [0], [1 / J]],
        params={Ra: armature_resistance, La: armature_inductance, Va: armature_voltage, Rf: field_resistance,
                Lf: field_inductance, c: motor_constant, J: inertia, b: friction},
        name="FieldControlledDcMotor", disturbance_names=["load_torque"],
        operating_point={i_f: if0, i_a: ia0, w: speed})


def quadrotor(mass: float = 0.5, gravity: float = 9.81, inertia=(4.9e-3, 4.9e-3, 8.8e-3)) -> ControlAffineSystem:
    """A quadrotor: position (X, Y, Z) [m] and its velocity, ZYX Euler angles (phi, theta, psi)
    [rad] and the body rates (p, q, r) [rad/s]; inputs the total thrust T [N] and the body torques
    (tau_x, tau_y, tau_z) [N m]; outputs X, Y, Z and the yaw psi:

    ``m (vx, vy, vz)' = T R(phi, theta, psi) e_z - m g e_z + d_force``,
    ``(phi, theta, psi)' = W(phi, theta) (p, q, r)``,
    ``I (p, q, r)' = -(p, q, r) x I (p, q, r) + tau + d_torque`` (I diagonal).

    Its vector relative degree is not defined: the thrust reaches X, Y and Z at the second
    derivative along one direction, the roll and pitch torques two derivatives later, so Gamma
    has rank 2 at every state. ``dynamic_extension()`` puts two integrators in front of the
    thrust: relative degree (4, 4, 4, 2), r = n = 14, no zero dynamics, the integrators starting
    at the hover thrust m g. The unknown inputs are a force on the body (wind, [N]) and the roll
    and pitch torques [N m] (an off-centre payload).

    `mass` and `gravity` must be > 0, `inertia` 3 numbers > 0 (Ix, Iy, Iz).
    """
    mass, gravity = real(mass, "mass", positive=True), real(gravity, "gravity", positive=True)
    inertia = _numbers(inertia, "inertia", 3, "(Ix, Iy, Iz)")
    X, Y, Z, vx, vy, vz, ph, th, ps, p, q, r = sp.symbols("X Y Z vx vy vz phi theta psi p q r")
    T, tx, ty, tz = sp.symbols("T tau_x tau_y tau_z")
    m, g, Ix, Iy, Iz = sp.symbols("m g Ix Iy Iz")
    rates = sp.Matrix([[1, sp.sin(ph) * sp.tan(th), sp.cos(ph) * sp.tan(th)], [0, sp.cos(ph), -sp.sin(ph)],
                       [0, sp.sin(ph) / sp.cos(th), sp.cos(ph) / sp.cos(th)]]) * sp.Matrix([p, q, r])
    thrust = sp.Matrix([sp.cos(ph) * sp.sin(th) * sp.cos(ps) + sp.sin(ph) * sp.sin(ps),
                        sp.cos(ph) * sp.sin(th) * sp.sin(ps) - sp.sin(ph) * sp.cos(ps), sp.cos(ph) * sp.cos(th)])
    f = [vx, vy, vz, 0, 0, -g, *rates, (Iy - Iz) / Ix * q * r, (Iz - Ix) / Iy * p * r, (Ix - Iy) / Iz * p * q]
    G = [[0] * 4 for _ in range(12)]
    E = [[0] * 5 for _ in range(12)]
    for i in range(3):
        G[3 + i][0] = thrust[i] / m
        E[3 + i][i] = 1 / m
    G[9][1], G[10][2], G[11][3] = 1 / Ix, 1 / Iy, 1 / Iz
    E[9][3], E[10][4] = 1 / Ix, 1 / Iy
    return ControlAffineSystem(
        [X, Y, Z, vx, vy, vz, ph, th, ps, p, q, r], [T, tx, ty, tz], f, G, [X, Y, Z, ps], E=E,
        params={m: mass, g: gravity, Ix: inertia[0], Iy: inertia[1], Iz: inertia[2]}, name="Quadrotor",
        disturbance_names=["force_x", "force_y", "force_z", "torque_x", "torque_y"])


def unicycle(heading_gain: float = 1.0) -> ControlAffineSystem:
    """A unicycle (a kinematic car, a differential-drive robot): position (x, y) [m] and heading
    th [rad]; inputs the speed v [m/s] and the turn rate w [rad/s]; outputs x and y:

    ``x' = v cos(th)``, ``y' = v sin(th)``, ``th' = k_w w + slip``,

    with ``k_w`` the gain of the heading rate (`heading_gain`, 1 in the model; a plant whose
    wheels turn it 15 % faster has 1.15: ``plant.with_parameters(k_w=1.15)``) and ``slip`` [rad/s]
    the unknown input, a slip of the heading.

    Its vector relative degree is not defined: v reaches x' and y' along one direction,
    (cos th, sin th), and w not before the second derivative, so Gamma has rank 1 at every state
    (``check_operating_point()`` says so and names v). ``dynamic_extension()`` puts one
    integrator in front of v (the speed becomes a state, its rate ``v_d1`` the new input):
    states (x, y, th, v), relative degree (2, 2), r = n = 4, no zero dynamics, and
    Gamma = [[cos th, -k_w v sin th], [sin th, k_w v cos th]], det Gamma = k_w v: singular at
    v = 0, which is where the default operating point (the equilibrium, at rest) puts the
    integrator. The extension needs an operating point in motion,
    ``dynamic_extension(operating_point={"v": 0.5})``; a design keeps it away from v = 0 as
    long as its reference moves. The slip reaches both outputs at the second derivative
    (x'' = ... - v sin(th) slip, y'' = ... + v cos(th) slip).

    Raises
    ------
    TypeError
        If `heading_gain` is not a real number (a bool, a str).
    ValueError
        If `heading_gain` is not finite or is 0 (at 0 the turn rate never reaches the outputs);
        a negative gain (wheels that turn it the other way) is a model like any other.
    """
    heading_gain = real(heading_gain, "heading_gain")
    if heading_gain == 0:
        raise ValueError(f"heading_gain must be a finite non-zero real number, got {heading_gain!r}")
    x, y, th, v, w, kw = sp.symbols("x y th v w k_w")
    return ControlAffineSystem([x, y, th], [v, w], [0, 0, 0], [[sp.cos(th), 0], [sp.sin(th), 0], [0, kw]], [x, y],
                               E=[[0], [0], [1]], params={kw: float(heading_gain)}, name="Unicycle",
                               disturbance_names=["slip"])
