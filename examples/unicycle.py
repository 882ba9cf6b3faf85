"""A unicycle (states x, y, heading; inputs speed and turn rate; outputs x, y) tracking a circle
under a constant slip of its heading, its heading rate 15 % stronger than its model: the vector
relative degree is not defined, one call (dynamic_extension: an integrator in front of the speed,
started in motion, since the extension is singular at rest) makes it a system of eq. 1, then the
proposed design against classical IO linearization + Luenberger.
Run: python examples/unicycle.py [--out DIR] [--sample-time TS]"""

import math
import sys
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

RADIUS, RATE = 1.0, 0.5  # m, rad/s: the circle's speed R w = 0.5 m/s
CASE = dict(poles=[(-2.0, -2.0)] * 2, bandwidth=30.0, true={"k_w": 1.15}, t_final=30.0, dt=1e-3,
            settling_time=10.0,
            # a slip of the heading [rad/s]
            disturbance=[pr.Constant(0.1)])


def circle(radius: float = RADIUS, rate: float = RATE):
    """x = R sin(w t), y = R (1 - cos(w t)): from the origin, heading along x at speed R w,
    counter-clockwise."""
    return (pr.Sine(radius, rate), pr.Constant(radius) + pr.Sine(radius, rate, -math.pi / 2))


def extended():
    """The unicycle extended once in its speed, started on the circle: at the origin, heading 0,
    moving at R w (at rest, the default, the extension's Gamma is singular: det Gamma = k_w v)."""
    system = systems.unicycle()
    try:
        system.check_operating_point()
    except ValueError as exc:
        print("as written:", str(exc).splitlines()[0])
    try:
        system.dynamic_extension().system.check_operating_point()
    except ValueError as exc:
        print("extended, at rest:", str(exc)[str(exc).index("det Gamma"):])
    return system.dynamic_extension(operating_point={"v": RADIUS * RATE})


def run(out=None, sample_time=None):
    ext = extended()
    print(f"dynamic extension: integrators {ext.integrators}, relative degree {ext.system.relative_degree}, "
          f"operating point {dict(zip(map(str, ext.system.states), ext.system.operating_point.tolist()))}")
    # the integrator state v is the controller's own: measured exactly (the heading then comes from
    # both velocity chains, th = atan2(y', x'), on the whole circle)
    plant = ext.system.compile(measured_states=["v"])
    # sampled: the ZOH form suffices at 1 kHz (measured: tracks as well up to 2 ms, degrades at 5 ms;
    # the current form far beyond). The loop has no equilibrium (at rest, its only one, Gamma is
    # singular), so ctrl.report(sample_time=...) analyses the design's linear part: its largest
    # stable sample time, 38.2 ms, is where the circle is lost in simulation
    out_ = _compare.compare_general(plant, **CASE, reference=circle(), sample_time=sample_time,
                                    observer_form="zoh", out=out, name="Unicycle", units="m")
    position, lowest = {}, {}
    for observer, res in out_["results"].items():
        late = res.t >= CASE["settling_time"]
        position[observer] = float(np.hypot(*(res.output - res.reference)[:, late]).max())
        lowest[observer] = float(res.x[3].min())
    print(f"  position error |(x, y) - ref| after {CASE['settling_time']:g} s: PI-observer "
          f"{position['pi']:.3e} m, classical {position['luenberger']:.3e} m "
          f"({position['luenberger'] / position['pi']:.0f}x)")
    print(f"  lowest speed: PI-observer {lowest['pi']:.3f} m/s, classical {lowest['luenberger']:.3f} m/s "
          "(the observers start at rest, their speed estimate 0 for a true 0.5 m/s: the PI design brakes in "
          "the first second, towards the singularity at v = 0)")
    out_["position_error"], out_["lowest_speed"] = position, lowest
    return out_


if __name__ == "__main__":
    _compare.main(run, __doc__)
