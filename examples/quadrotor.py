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
    true_plant = plant.with_parameters(**CASE["true"])
    # sampled: the current form (ZOH-form observers of this order are stable only below about 1 ms;
    # ctrl.report(sample_time=...) states the largest stable sample time of each form)
    form = "zoh" if sample_time is None else "current"
    results, metrics = {}, {}
    for observer in ("pi", "luenberger"):
        ctrl = pr.IoLinearizingController(plant, CASE["poles"], observer=observer, observer_bandwidth=CASE["bandwidth"],
                                          reference=figure_eight(), observer_form=form)
        res = pr.simulate(true_plant, ctrl, t_final=CASE["t_final"], dt=CASE["dt"], disturbance=CASE["disturbance"],
                          sample_time=sample_time, record_every=10)
        results[observer], metrics[observer] = res, res.metrics(settling_time=CASE["settling_time"])
    mode = "continuous time" if sample_time is None else f"sampled at {sample_time:g} s, {form} form"
    _compare.print_table(f"Quadrotor ({mode})", plant, metrics, CASE["settling_time"])
    if out is not None:
        _compare._figure(results, plant, CASE["settling_time"], out, "Quadrotor", "")
    return {"results": results, "metrics": metrics}


if __name__ == "__main__":
    _compare.main(run, __doc__)
