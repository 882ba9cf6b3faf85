"""Analysis, compile and loop time against model size (issue 26): for n = 3 .. 10 states, a
system the package never saw (an empty model cache of its own), from `ControlAffineSystem(...)`
to the first `simulate` result, split into its stages, and the generated loop's time per RK4 step
against the built-in paper loop measured in the same process (both continuous, dt = 1e-4, best
of interleaved rounds). "system s" is ControlAffineSystem(...) with its analysis; "codegen +
compile s" is compile(): the symbolic steps of the code generation and the C++ build of the
loops part (the batch part is not built).

The system: a SISO chain of the general class (eq. 1) with a nonlinear drift and a
state-dependent input gain, relative degree n (r = n: no zero dynamics),
    x_i' = x_{i+1} (i < n),  x_n' = -sin(x_1) - x_n + (2 + cos(x_2)) u + d,
or with `--nonlinearity poly` the same chain with x_n' = -x_1^3 - x_n + (2 + x_2^2) u + d: the
generated loop's machinery without the C library's sin and cos, which the paper's polynomial
model does not call (the trigonometric chain calls each twice per RK4 stage, in the plant and
in the law).

With `--paper-model`, instead: the paper's own model generated from its equations
(`pi_robust.systems.three_mass_chain()`, compiled into an empty cache) against the built-in
ThreeMassChain, the same design, one process: what the generation costs the loop, apart from
what a model's own arithmetic costs (the chains' sin and cos); with `--sample-time TS` as well,
the sampled loop (the controller's `step()` every TS) instead of the continuous one.

With `--system NAME`, instead of the chains: one system of `pi_robust.systems` built with its
defaults (`magnetic_levitation`, the 3-state system issue 26 measured its 0.92x on), the same
stages and the same loop comparison, the loop held at the output of its operating point (feedback
poles -30, observers at 300 rad/s) under `--disturbance A` (A sin 3t on every disturbance channel,
default 0.01 in the system's units: for the magnetic levitation a force of 2 % of the ball's
weight), from an empty cache of its own. With `--sample-time TS` (the chains, `--system` and
`--paper-model` alike), the loops compared are the sampled ones, the controller's `step()` every
TS, instead of the continuous ones.

Run: python bench/model_size.py [--sizes 3 4 ...] [--repeat N] [--nonlinearity trig|poly] [--sample-time TS]
     python bench/model_size.py --system NAME [--disturbance A] [--sample-time TS] [--repeat N]
     python bench/model_size.py --paper-model [--sample-time TS] [--repeat N]
"""

import argparse
import json
import math
import tempfile
import time

import sympy as sp

import pi_robust as pr
from pi_robust.examples import PAPER
from pi_robust.symbolic import ControlAffineSystem


DISTURBANCE = [pr.Sine(0.5, 3.0)]


NONLINEARITIES = ("trig", "poly")


def chain_system(n: int, nonlinearity: str = "trig") -> ControlAffineSystem:
    if nonlinearity not in NONLINEARITIES:
        raise ValueError(f"nonlinearity must be one of {NONLINEARITIES}, got {nonlinearity!r}")
    x = sp.symbols(f"x1:{n + 1}")
    u = sp.Symbol("u")
    trig = nonlinearity == "trig"
    f = [x[i + 1] for i in range(n - 1)] + [(-sp.sin(x[0]) if trig else -x[0] ** 3) - x[n - 1]]
    g = [[0]] * (n - 1) + [[2 + (sp.cos(x[1]) if trig else x[1] ** 2)]]
    e = [[0]] * (n - 1) + [[1]]
    name = f"BenchChain{n}" if trig else f"BenchPolyChain{n}"
    return ControlAffineSystem(list(x), [u], f, g, [x[0]], E=e, disturbance_names=["d"], name=name,
                               operating_point=[0.0] * n)


def system_names() -> list:
    """The builders of `pi_robust.systems` (the functions it defines, not those it imports)."""
    from pi_robust import systems

    return sorted(n for n, f in vars(systems).items() if not n.startswith("_") and callable(f)
                  and getattr(f, "__module__", "") == systems.__name__ and not isinstance(f, type))


def named_system(name: str) -> ControlAffineSystem:
    """The system `pi_robust.systems.<name>()`, built with its defaults."""
    from pi_robust import systems

    if name not in system_names():
        raise ValueError(f"system must be one of {', '.join(system_names())}, got {name!r}")
    return getattr(systems, name)()


def loop_ns(plant, ctrl, repeat: int, t_final: float = 1.0, dt: float = 1e-4, **kw) -> float:
    steps = round(t_final / dt)
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        pr.simulate(plant, ctrl, t_final=t_final, dt=dt, record_every=steps, **kw)
        best = min(best, time.perf_counter() - start)
    return 1e9 * best / steps


def held_design(system: ControlAffineSystem, plant, amplitude: float) -> tuple:
    """A named system's design for the loop comparison: feedback poles -30 and observers at
    300 rad/s, the reference held at the output of the operating point, and its disturbance
    (amplitude sin 3t on every channel): (controller, disturbance)."""
    held = tuple(float(v) for v in plant.output(plant.operating_point))
    ctrl = pr.IoLinearizingController(plant, [(-30.0,) * r for r in system.relative_degree],
                                      observer_bandwidth=300.0, reference=held)
    return ctrl, [pr.Sine(amplitude, 3.0)] * system.n_disturbances


def first_result(n: int, nonlinearity: str, cache, system=None, amplitude: float = 0.01) -> tuple:
    """The chain of n states (or `system`, a name of pi_robust.systems) from its equations to a
    first `simulate` (0.5 s), built into the model cache `cache`: (plant, controller, its
    disturbance, seconds of the system, of compile(), of the design and the simulate)."""
    t0 = time.perf_counter()
    symbolic = chain_system(n, nonlinearity) if system is None else named_system(system)
    t1 = time.perf_counter()
    plant = symbolic.compile(cache_dir=cache, quiet=True)
    t2 = time.perf_counter()
    if system is None:
        # held at the operating point against a sinusoidal disturbance: every size runs the
        # same way (a set-point step kicks the high orders' gains, 20^n, out of the state bound)
        ctrl = pr.IoLinearizingController(plant, [(-20.0,) * n], observer_bandwidth=200.0, reference=(0.0,))
        disturbance = DISTURBANCE
    else:
        ctrl, disturbance = held_design(symbolic, plant, amplitude)
    pr.simulate(plant, ctrl, t_final=0.5, dt=1e-4, disturbance=disturbance)
    t3 = time.perf_counter()
    return plant, ctrl, disturbance, t1 - t0, t2 - t1, t3 - t2


def paper_design(plant):
    """The paper's design (section 5: pi_robust.examples.PAPER) for the three-mass chain `plant`,
    built-in or generated."""
    return pr.IoLinearizingController(plant, PAPER["feedback_poles"], observer_bandwidth=PAPER["observer_bandwidth"],
                                      reference=PAPER["reference"])


def measure_paper_model(repeat: int, rounds: int = 7, sample_time=None) -> dict:
    """The generated three-mass chain's and the built-in one's ns per RK4 step (best of `rounds`
    interleaved rounds of `repeat` runs each, dt = 1e-4, continuous or sampled every
    `sample_time`), and their ratio."""
    from pi_robust import systems

    with tempfile.TemporaryDirectory() as cache:
        generated = systems.three_mass_chain().compile(cache_dir=cache, quiet=True)
        built_in = pr.ThreeMassChain()
        gen_ctrl, ref_ctrl = paper_design(generated), paper_design(built_in)
        gen, ref = [], []
        for _ in range(rounds):
            gen.append(loop_ns(generated, gen_ctrl, repeat, sample_time=sample_time))
            ref.append(loop_ns(built_in, ref_ctrl, repeat, sample_time=sample_time))
    return {"generated_ns": min(gen), "built_in_ns": min(ref), "ratio": min(gen) / min(ref),
            "round_ratios": [g / r for g, r in zip(gen, ref)]}


def measure(n: int, repeat: int, nonlinearity: str = "trig", system=None, amplitude: float = 0.01,
            sample_time=None) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        plant, ctrl, disturbance, system_s, compile_s, simulate_s = first_result(n, nonlinearity, cache, system,
                                                                                 amplitude)
        paper = pr.ThreeMassChain()
        paper_ctrl = paper_design(paper)
        gen, ref = [], []
        for _ in range(3):  # interleaved: the generated loop and the paper loop in turn
            gen.append(loop_ns(plant, ctrl, repeat, disturbance=disturbance, sample_time=sample_time))
            ref.append(loop_ns(paper, paper_ctrl, repeat, sample_time=sample_time))
    return {"states": plant.n_states, "system": system or f"{nonlinearity} chain", "system_s": system_s,
            "compile_s": compile_s, "first_simulate_s": simulate_s,
            "first_result_s": system_s + compile_s + simulate_s, "loop_ns": min(gen), "paper_loop_ns": min(ref),
            "ratio": min(gen) / min(ref)}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--sizes", type=int, nargs="+", default=list(range(3, 11)), help="state counts (>= 2)")
    parser.add_argument("--repeat", type=int, default=5, help="runs per timing (best is kept)")
    parser.add_argument("--nonlinearity", choices=NONLINEARITIES, default="trig",
                        help="the chain's drift and input gain: sin/cos (default) or polynomial")
    parser.add_argument("--sample-time", type=float, default=None,
                        help="the sampled loops at this sample time [s] instead of the continuous ones "
                             "(a multiple of 1e-4; the paper's design is stable up to 0.246 ms)")
    parser.add_argument("--system", default=None,
                        help="a system of pi_robust.systems by name (e.g. magnetic_levitation) instead of the chains")
    parser.add_argument("--disturbance", type=float, default=None,
                        help="with --system: the amplitude of the sinusoidal disturbance on every channel "
                             "(default 0.01)")
    parser.add_argument("--paper-model", action="store_true",
                        help="the paper's model generated from its equations against the built-in one instead")
    args = parser.parse_args()
    if any(n < 2 for n in args.sizes) or args.repeat < 1:
        parser.error("--sizes must be >= 2 and --repeat >= 1")
    if args.sample_time is not None and not args.sample_time > 0:
        parser.error(f"--sample-time must be > 0, got {args.sample_time}")
    if args.system is not None:
        if args.paper_model:
            parser.error("--system and --paper-model are two different comparisons: give one")
        if args.system not in system_names():
            parser.error(f"--system must be one of {', '.join(system_names())}, got {args.system!r}")
        args.sizes = [None]
    elif args.disturbance is not None:
        parser.error("--disturbance goes with --system (the chains run their own, 0.5 sin 3t)")
    if args.disturbance is None:
        args.disturbance = 0.01
    elif not math.isfinite(args.disturbance):
        parser.error(f"--disturbance must be finite, got {args.disturbance}")
    if args.paper_model:
        r = measure_paper_model(args.repeat, sample_time=args.sample_time)
        print(f"generated three-mass chain {r['generated_ns']:.0f} ns per RK4 step, built-in {r['built_in_ns']:.0f} ns: "
              f"{r['ratio']:.3f}x (rounds {', '.join(f'{x:.2f}' for x in r['round_ratios'])})")
        print(json.dumps(r, indent=1))
        raise SystemExit(0)
    rows = []
    print("| states | system s | codegen + compile s | first simulate s | first result s | loop ns/step | paper ns/step | ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for n in args.sizes:
        r = measure(n, args.repeat, args.nonlinearity, args.system, args.disturbance, args.sample_time)
        rows.append(r)
        print(f"| {r['states']} | {r['system_s']:.2f} | {r['compile_s']:.1f} | {r['first_simulate_s']:.2f} | "
              f"{r['first_result_s']:.1f} | {r['loop_ns']:.0f} | {r['paper_loop_ns']:.0f} | {r['ratio']:.2f} |",
              flush=True)
    print(json.dumps(rows, indent=1))
