"""The general method on systems the paper never saw: each compiled from its symbolic model and
run with the PI design and the classical one under the same disturbances."""

import numpy as np
import pytest

import pi_robust as pr

CASES = {
    # name: (feedback poles, observer bandwidth, reference, disturbance)
    "flexible_joint_arm": ([(-20,) * 4], 400.0, (0.5,), [pr.Constant(0.2) + pr.Sine(0.1, 3), pr.Sine(0.3, 7)]),
    "two_link_manipulator": ([(-10, -10), (-10, -10)], 300.0, (0.6, -0.4), [pr.Constant(2.0), pr.Sine(5.0, 4)]),
    "damped_two_mass": ([(-8, -8)], 120.0, (0.2,), [pr.Constant(3.0), pr.Sine(2.0, 4)]),
}


def run(plant, name, observer):
    poles, bw, ref, dist = CASES[name]
    ctrl = pr.IoLinearizingController(plant, poles, observer=observer, observer_bandwidth=bw, reference=ref)
    return pr.simulate(plant, ctrl, t_final=3.0, dt=1e-4, disturbance=dist, record_every=10)


@pytest.mark.parametrize("name", sorted(CASES))
def test_pi_design_beats_classical(compiled, name):
    plant = compiled[name]
    pi, cl = run(plant, name, "pi"), run(plant, name, "luenberger")
    e_pi = pi.metrics(settling_time=1.5)["max_abs_tracking_error"]
    e_cl = cl.metrics(settling_time=1.5)["max_abs_tracking_error"]
    ref_size = np.abs(CASES[name][2]).max()
    assert max(e_pi) < 0.02 * ref_size, e_pi
    assert max(e_cl) > 5 * max(e_pi), (e_pi, e_cl)


def test_flexible_arm_disturbance_reconstruction(compiled):
    """Both torques identifiable: chain r = 4 on the link angle plus the extra motor observer."""
    res = run(compiled["flexible_joint_arm"], "flexible_joint_arm", "pi")
    late = res.t >= 1.5
    # d2 enters the motor channel the extra observer sees directly (relative degree 2)
    assert np.abs(res.d_hat[1, late] - res.d[1, late]).max() < 0.05 * 0.3


def test_two_link_estimates_constant_torque_exactly(compiled):
    res = run(compiled["two_link_manipulator"], "two_link_manipulator", "pi")
    late = res.t >= 1.5
    np.testing.assert_allclose(res.d_hat[0, late], 2.0, atol=1e-3)
    assert np.abs(res.d_hat[1, late] - res.d[1, late]).max() < 0.1 * 5.0


def test_internal_dynamics_stay_bounded_and_match_the_zero_dynamics(compiled):
    """r = 2 < n = 4: with x1 held at its reference, mass 2 obeys its own (stable) dynamics."""
    plant = compiled["damped_two_mass"]
    assert plant.system.zero_dynamics().verdict == "stable"
    poles, bw, ref, _ = CASES["damped_two_mass"]
    ctrl = pr.IoLinearizingController(plant, poles, observer_bandwidth=bw, reference=ref)
    res = pr.simulate(plant, ctrl, t_final=6.0, dt=1e-4, record_every=10)  # no disturbance
    # x2 settles where m2 x2'' = k (x1 - x2) - kp (x2 - x1)^3 + c (...)' = 0, i.e. x2 = x1 = 0.2
    assert abs(res.x[1, -1] - 0.2) < 1e-3
    # and it converges at the rate of the zero dynamics' eigenvalues (Re = -2): error ~ e^{-2 t}
    e = np.abs(res.x[1] - 0.2)
    t = res.t
    decay = e[(t > 3.0) & (t < 3.2)].max() / e[(t > 1.0) & (t < 1.2)].max()
    assert decay < np.exp(-2 * 2.0) * 3
