"""A two-link planar manipulator in a vertical plane (MIMO, r = (2, 2)), disturbance torques on
both joints. Run: python examples/two_link_manipulator.py"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-10, -10), (-10, -10)], bandwidth=300.0, reference=(0.6, -0.4),
            disturbance=[pr.Constant(2.0), pr.Sine(5.0, 4)])


def run(**kw):
    sys_ = systems.two_link_manipulator()
    report = sys_.check_regularity({"q2": (-3.14, 3.14)}, samples=500)
    print(report)
    return _compare.compare(sys_.compile(), **CASE, **kw)


if __name__ == "__main__":
    run()
