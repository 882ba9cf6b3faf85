"""From `import pi_robust` to the first result of a system the package never saw (issue 26), as a
user's script meets it: the imports (pi_robust, sympy), `ControlAffineSystem(...)`, `compile()`
into an empty model cache of its own, a PI-observer design and a `simulate` of 0.5 s, in this
fresh process. The system is bench/model_size.py's chain (3 states unless said), or with
`--system NAME` one of `pi_robust.systems` with its defaults and model_size.py's design for it
(`magnetic_levitation`: the 3-state system issue 26 measured on). Prints each stage's seconds and
the total from before the imports.

Run: python bench/first_result.py [--states N] [--nonlinearity trig|poly]
     python bench/first_result.py --system NAME
"""

import time

START = time.perf_counter()

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import pi_robust  # noqa: E402,F401  (timed: the imports a user's script starts with)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from model_size import NONLINEARITIES, first_result, system_names  # noqa: E402  (sympy, for the equations)

IMPORTED = time.perf_counter()


def main(states: int = 3, nonlinearity: str = "trig", system=None) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        plant, _, _, system_s, compile_s, simulate_s = first_result(states, nonlinearity, cache, system)
        done = time.perf_counter()
    return {"states": plant.n_states, "system": system or f"{nonlinearity} chain", "import_s": IMPORTED - START,
            "system_s": system_s, "compile_s": compile_s, "design_and_simulate_s": simulate_s,
            "first_result_s": done - START}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--states", type=int, default=3, help="the chain's state count (>= 2)")
    parser.add_argument("--nonlinearity", choices=NONLINEARITIES, default="trig",
                        help="the chain's drift and input gain: sin/cos (default) or polynomial")
    parser.add_argument("--system", default=None,
                        help="a system of pi_robust.systems by name (e.g. magnetic_levitation) instead of the chain")
    args = parser.parse_args()
    if args.states < 2:
        parser.error(f"--states must be >= 2, got {args.states}")
    if args.system is not None and args.system not in system_names():
        parser.error(f"--system must be one of {', '.join(system_names())}, got {args.system!r}")
    result = main(args.states, args.nonlinearity, args.system)
    print(f"first result {result['first_result_s']:.2f} s: import {result['import_s']:.2f}, system "
          f"{result['system_s']:.2f}, compile {result['compile_s']:.2f}, design and simulate "
          f"{result['design_and_simulate_s']:.2f}")
    print(json.dumps(result, indent=1))
