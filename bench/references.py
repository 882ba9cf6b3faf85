"""What a reference feature costs per RK4 step of the paper's loop (issue 26): the constant
set-point, the same set-point shaped (`reference_shaper=20.0`, the README's remedy for the
start-up kick), a raw `pr.Step` reference and a tracked sine, best of interleaved rounds in one
process, as ns per step and as ratios against the constant set-point; with --sample-time, the
sampled loop (the controller run every T seconds, the plant by RK4 steps of dt in between).

Run: python bench/references.py [--repeat N] [--t-final T] [--sample-time T]
"""

import argparse
import json
import time

import pi_robust as pr

POLES = [(-10, -10), (-50,) * 4]
DISTURBANCE = [pr.Constant(5), pr.Sine(10, 5), pr.Sine(20, 10)]


def cases():
    plant = pr.ThreeMassChain()

    def design(reference, **kw):
        return pr.IoLinearizingController(plant, POLES, observer="pi", observer_bandwidth=500.0, reference=reference,
                                          **kw)

    return plant, {
        "constant": design((0.25, 0.3)),
        "shaped (reference_shaper=20)": design((0.25, 0.3), reference_shaper=20.0),
        "pr.Step": design((pr.Constant(0.25), pr.Step(0.3, 0.5))),
        "pr.Sine": design((pr.Constant(0.25), pr.Sine(0.1, 2.0) + pr.Constant(0.3))),
    }


def main(repeat: int = 7, t_final: float = 2.0, dt: float = 1e-4, sample_time: float | None = None) -> dict:
    plant, runs = cases()
    steps = round(t_final / dt)
    best = {name: float("inf") for name in runs}
    for _ in range(repeat):
        for name, ctrl in runs.items():
            start = time.perf_counter()
            pr.simulate(plant, ctrl, t_final=t_final, dt=dt, disturbance=DISTURBANCE, record_every=steps,
                        sample_time=sample_time)
            best[name] = min(best[name], time.perf_counter() - start)
    ns = {name: 1e9 * b / steps for name, b in best.items()}
    base = ns["constant"]
    loop = "continuous" if sample_time is None else f"sampled every {sample_time:g} s"
    print(f"paper loop, {loop}, dt = {dt:g}, {steps} steps, best of {repeat} interleaved rounds:")
    for name, value in ns.items():
        print(f"  {name:30s} {value:7.1f} ns per step   {value / base:5.2f}x the constant set-point")
    return {"ns_per_step": ns, "ratio": {name: v / base for name, v in ns.items()}, "repeat": repeat, "steps": steps,
            "sample_time": sample_time}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--repeat", type=int, default=7, help="interleaved rounds (best of them is reported)")
    parser.add_argument("--t-final", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--sample-time", type=float, default=None,
                        help="run the sampled loop with this sample time [s] (a multiple of dt = 1e-4)")
    args = parser.parse_args()
    if args.repeat < 1 or not args.t_final > 0:
        parser.error("--repeat must be >= 1 and --t-final > 0")
    if args.sample_time is not None and not args.sample_time > 0:
        parser.error("--sample-time must be > 0 (a multiple of dt = 1e-4)")
    print(json.dumps(main(args.repeat, args.t_final, sample_time=args.sample_time), indent=1))
