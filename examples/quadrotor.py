"""A quadrotor (12 states; thrust and three torques; outputs X, Y, Z and the yaw) flying a
figure-eight under a constant wind force, its body 20 % heavier than its model: the vector relative
degree is not defined, one call (dynamic_extension: two integrators in front of the thrust) makes it
a system of eq. 1, then the proposed design against classical IO linearization + Luenberger.
Run: python examples/quadrotor.py [--out DIR] [--sample-time TS]"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-2.0,) * 4] * 3 + [(-2.0,) * 2], bandwidth=60.0, true={"m": 0.6}, t_final=20.0, dt=1e-3,
            settling_time=10.0,
            # wind on the body [N] (x, y, z), no torque
            disturbance=[pr.Constant(0.4), pr.Constant(-0.3), pr.Constant(0.0), pr.Constant(0.0), pr.Constant(0.0)])


def figure_eight(amplitude: float = 1.0, omega: float = 0.5):
    """X = A sin(w t), Y = A/2 sin(2 w t), Z = 0 (hover height), yaw 0."""
    return (pr.Sine(amplitude, omega), pr.Sine(amplitude / 2, 2 * omega), pr.Constant(0.0), pr.Constant(0.0))


def run(out=None, sample_time=None):
    system = systems.quadrotor()
    try:
        system.check_operating_point()
    except ValueError as exc:
        print("as written:", str(exc).splitlines()[0])
    ext = system.dynamic_extension()
    print(f"dynamic extension: integrators {ext.integrators}, relative degree {ext.system.relative_degree}")
    # the integrator states are the controller's own: measured exactly
    plant = ext.system.compile(measured_states=["T", "T_d1"])
    # sampled: the current form (ZOH-form observers of this order are stable only below about 1 ms;
    # ctrl.report(sample_time=...) states the largest stable sample time of each form)
    return _compare.compare_general(plant, **CASE, reference=figure_eight(), sample_time=sample_time,
                                    observer_form="zoh" if sample_time is None else "current", out=out,
                                    name="Quadrotor")


if __name__ == "__main__":
    _compare.main(run, __doc__)
