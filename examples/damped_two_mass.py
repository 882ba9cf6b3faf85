"""Two masses, only the first controlled (r = 2 < n = 4): the internal dynamics of eq. 8 remain,
and the analysis shows they are stable. Run: python examples/damped_two_mass.py"""

import sys
from pathlib import Path

import pi_robust as pr
from pi_robust import systems

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _compare  # noqa: E402

CASE = dict(poles=[(-8, -8)], bandwidth=120.0, reference=(0.2,),
            disturbance=[pr.Constant(3.0), pr.Sine(2.0, 4)])


def run(**kw):
    sys_ = systems.damped_two_mass()
    zd = sys_.zero_dynamics()
    print(f"zero dynamics: dimension {zd.dimension}, eigenvalues {zd.eigenvalues.round(6).tolist()} -> {zd.verdict}")
    return _compare.compare(sys_.compile(), **CASE, **kw)


if __name__ == "__main__":
    run()
