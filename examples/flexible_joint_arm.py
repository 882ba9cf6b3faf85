"""A single-link arm with an elastic joint (SISO, relative degree 4): the link angle tracks
0.5 rad despite torque disturbances on link and motor. Run: python examples/flexible_joint_arm.py"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-20,) * 4], bandwidth=400.0, reference=(0.5,),
            disturbance=[pr.Constant(0.2) + pr.Sine(0.1, 3), pr.Sine(0.3, 7)])


def run(**kw):
    sys_ = systems.flexible_joint_arm()
    print(f"relative degree {sys_.relative_degree}, zero dynamics dimension {sys_.zero_dynamics_dimension}")
    return _compare.compare(sys_.compile(), **CASE, **kw)


if __name__ == "__main__":
    run()
