"""How often the signature test names the wrong fault as certain (issue 25, item 3), with the
collinearity rule (``collinearity=fdi.COLLINEARITY``, 0.9, the default) and without it
(``collinearity=1.0``: the R^2 margin alone), on issue 25's scenario: the paper's loop sampled at 10 kHz under the paper's
disturbances, plants with m and k drawn within +-5 %, a GLR detector calibrated for 1 % false
alarms, faults at t = 1.2 s in new plants from the same spread.

    python bench/fdi_isolation.py [--runs N] [--faulty M] [--seed S]

Prints, per fault and rule, the counts of: not detected, named correctly, reported ambiguous (no
fault named), and named wrongly as certain (with the names).
"""

import argparse
import collections

import numpy as np

import pi_robust as pr
from pi_robust import faults as F
from pi_robust import fdi
from pi_robust.batch import Scenario

D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
TS, T_FINAL, ONSET = 1e-4, 1.6, 1.2
FAULTS = {
    "2 N bias on u1": (F.ActuatorBias("u1", 2.0, ONSET), "ActuatorBias(u1)"),
    "30 % loss on u2": (F.ActuatorGain("u2", 0.7, ONSET), "ActuatorGain(u2)"),
    "mass 0.5 -> 0.6 kg": (F.ParameterChange("m", 0.6, ONSET), "ParameterChange(m)"),
    "1 mm bias of the x2 sensor": (F.SensorBias("x2", 1e-3, ONSET), "SensorFault(x2)"),
}


def main(runs: int = 120, faulty: int = 10, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    ctrl = pr.paper_controller()

    def plants(n):
        return [pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05)) for _ in range(n)]

    det = fdi.Detector(ctrl, "glr").calibrate([Scenario(p, ctrl, disturbance=D, sample_time=TS) for p in plants(runs)],
                                              false_alarm_rate=0.01, t_final=T_FINAL, dt=1e-4)
    out = {}
    for name, (fault, truth) in FAULTS.items():
        counts = {rule: collections.Counter() for rule in (fdi.COLLINEARITY, 1.0)}
        for p in plants(faulty):
            res = pr.simulate(p, ctrl, t_final=T_FINAL, dt=1e-4, sample_time=TS, disturbance=D, faults=[fault])
            for rule in counts:
                r = det.evaluate(res, fault_time=ONSET, isolate=True, collinearity=rule)
                if not r.detected:
                    counts[rule]["not detected"] += 1
                elif r.fault == truth:
                    counts[rule]["correct"] += 1
                elif r.fault is None:
                    counts[rule]["ambiguous or unexplained"] += 1
                else:
                    counts[rule][f"wrong, certain: {r.fault}"] += 1
        out[name] = {str(rule): dict(c) for rule, c in counts.items()}
        for rule, c in counts.items():
            print(f"{name:20s} collinearity={rule:<4} " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--runs", type=int, default=120, help="fault-free calibration runs (>= 99 for 1 %%)")
    parser.add_argument("--faulty", type=int, default=10, help="faulty runs per fault")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    if args.runs < 99 or args.faulty < 1:
        parser.error("--runs must be >= 99 (1 % false alarms) and --faulty >= 1")
    main(args.runs, args.faulty, args.seed)
