"""Magnetic levitation, the textbook benchmark of input-output linearization (r = n = 3, only the
gap measured, the current reconstructed in closed form): the proposed design against classical
IO linearization + Luenberger under an unknown constant force on the ball and a 20 % heavier ball.
Run: python examples/magnetic_levitation.py [--out DIR] [--sample-time TS]"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-30,) * 3], bandwidth=300.0, offset=(-0.002,), shaper=20.0, disturbance=[pr.Constant(0.1)],
            true={"m": 0.06}, t_final=1.0, dt=1e-4, settling_time=0.5, units="m")


def run(out=None, sample_time=None, reconstruction="auto", **kw):
    system = systems.magnetic_levitation()
    rec = system.reconstruction(method=reconstruction)
    print(f"relative degree {system.relative_degree}, Gamma = {system.decoupling_matrix[0]}; "
          f"reconstruction: {rec.method}")
    plant = system.compile(reconstruction=reconstruction)
    return _compare.compare_general(plant, **{**CASE, **kw}, sample_time=sample_time, out=out,
                                    name="MagneticLevitation")


if __name__ == "__main__":
    _compare.main(run, __doc__)
