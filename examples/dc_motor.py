"""A field-controlled DC motor (r = 2 < n = 3; the armature current, a measured state besides the
speed, replaces the zero dynamics): the proposed design against classical IO linearization +
Luenberger under an unknown load-torque step and a 10 % larger inertia.
Run: python examples/dc_motor.py [--out DIR] [--sample-time TS]"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-20, -20)], bandwidth=200.0, offset=(5.0,), shaper=5.0, disturbance=[pr.Step(0.2, 0.5)],
            true={"J": 0.022}, t_final=3.0, dt=1e-4, settling_time=1.5, units="rad/s")


def run(out=None, sample_time=None, **kw):
    system = systems.field_controlled_dc_motor()
    zd = system.zero_dynamics()
    print(f"relative degree {system.relative_degree} < n = {system.n_states}; zero dynamics {zd.verdict} "
          f"({zd.eigenvalues.real.round(3).tolist()} 1/s), replaced by the armature-current sensor")
    plant = system.compile(measured_states=["i_a"])
    return _compare.compare_general(plant, **{**CASE, **kw}, sample_time=sample_time, out=out,
                                    name="FieldControlledDcMotor")


if __name__ == "__main__":
    _compare.main(run, __doc__)
