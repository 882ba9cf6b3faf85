"""Johansson's quadruple-tank process (relative degree 1 in both outputs, the two upper tanks a
two-dimensional zero dynamics the controller integrates, not measured): the proposed design
against classical IO linearization + Luenberger under unknown inflows and a 10 % larger outlet.
Run: python examples/quadruple_tank.py [--out DIR] [--sample-time TS]"""

import sys
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-0.05,), (-0.05,)], bandwidth=0.5, offset=(1.0, 1.0), shaper=0.1,
            disturbance=[pr.Constant(2.0), pr.Constant(-1.5)], true={"a1": 0.071 * 1.1}, t_final=600.0, dt=0.01,
            settling_time=300.0, record_every=100, units="cm")


def run(out=None, sample_time=None, **kw):
    system = systems.quadruple_tank()
    zd = system.zero_dynamics()
    rec = system.reconstruction()
    print(f"relative degree {system.relative_degree}; zero dynamics {zd.verdict}, eigenvalues "
          f"{np.round(zd.eigenvalues, 5).tolist()} 1/s; integrated: {[str(system.states[k]) for k in rec.zero_coordinates]}")
    plant = system.compile()
    return _compare.compare_general(plant, **{**CASE, **kw}, sample_time=sample_time, out=out, name="QuadrupleTank")


if __name__ == "__main__":
    _compare.main(run, __doc__)
