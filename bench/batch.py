#!/usr/bin/env python3
"""Monte-Carlo throughput (issue 14, item 3): many runs of the paper's loop, metrics only.

    python bench/batch.py              # 256 runs, then the series 1, 4, ..., 4096 (a few minutes)
    python bench/batch.py --quick      # smoke run: 0.2 s simulated, series up to 64 runs
    python bench/batch.py --markdown   # also print the tables in Markdown

The scenario is bench/run.py's (plant eq. 23, three PI-observers, continuous-time controller
evaluated at every RK4 stage, dt = 1e-4, 2 s), with the true plant's mass spread uniformly over
+-10 % of the nominal 0.5 (the controller keeps the nominal model). Each run yields two
metrics, max |x1 - 0.25| and max |x3 - 0.3| over every RK4 instant with t >= 1 s (the window
of simulate_batch's ``max_abs_tracking_error_*`` columns); no trajectory is kept. The same runs
go through

  (a) ``pr.simulate_batch`` on 1 and on 2 C++ threads (scenarios built beforehand, untimed);
  (b) numba: bench/loops.py's serial @njit loop over the runs (metrics_loop: the kernel and the
      RK4 of bench/run.py, with the plant's own mass);
  (c) JAX: ``jax.vmap`` over the runs of a ``lax.scan`` RK4 loop, float64, on the CPU (XLA's
      default threading); its compile time is measured apart (ahead-of-time ``lower().compile()``
      per number of runs) and excluded from the timings.

All implementations must agree on every run's metrics (see METRIC_RTOL) before any time is
printed; simulate_batch's tables on 1 and 2 threads must be bit-identical. Timings are
interleaved round by round (a transient load hits all alike), best of the rounds; ns per
run-step = best wall time / (runs x RK4 steps). Everything goes to bench/results/batch.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import loops  # noqa: E402
import pi_robust as pr  # noqa: E402
from run import _write, busy, fnum, fratio, machine_info, render  # noqa: E402

DT = 1e-4
SETTLING = 1.0
SPREAD = 0.10  # true mass uniform in [0.9, 1.1] x nominal
SEED = 14
# Agreement of the metrics between implementations, relative per run and metric. The
# implementations differ only in the order of floating-point operations (pi_robust's model
# divides k / m once, the kernels multiply by 1 / m, the signals come from a grid, ...); with
# observer gains up to 500^5 ~ 3e13 such rounding differences reach ~1e-10 of the scaled states
# (bench/run.py's check, whose tolerance is 1e-9) and measured ~1e-11 relative on these metrics
# (2 s runs). Real differences are far above 1e-9 (measured with simulate_batch): a plant mass
# off by 1e-6 relative moves both metrics by 2-3e-7 relative, a metrics window starting one RK4
# step late moves max|x1 - 0.25| by 9e-4.
METRIC_RTOL = 1e-9


class Disagreement(RuntimeError):
    pass


# ---- the runs -------------------------------------------------------------------------------------
def masses(problem: loops.Problem, n: int) -> np.ndarray:
    return problem.m * np.random.default_rng(SEED).uniform(1.0 - SPREAD, 1.0 + SPREAD, n)


def window_start(steps: int, dt: float, settling: float) -> int:
    """First RK4 instant of the metrics window: t_i >= settling with the tolerance of
    simulate_batch's window (batch.hpp window_start)."""
    tol = 4.0 * np.finfo(float).eps * max(steps * dt, settling, 1.0)
    return next(i for i in range(steps + 1) if i * dt >= settling - tol)


class Batch:
    """(a) pr.simulate_batch on a fixed number of threads."""

    def __init__(self, problem: loops.Problem, ms: np.ndarray, t_final: float):
        ctrl = problem.pi_robust_controller()
        dist = [pr.Constant(problem.d_const), pr.Sine(problem.d2_amp, problem.d2_omega),
                pr.Sine(problem.d3_amp, problem.d3_omega)]
        self.scenarios = [pr.Scenario(pr.ThreeMassChain(m=float(m), k=problem.k, kp=problem.kp), ctrl,
                                      disturbance=dist) for m in ms]
        self.t_final = t_final

    def run(self, threads: int):
        out = pr.simulate_batch(self.scenarios, t_final=self.t_final, dt=DT, settling_time=SETTLING,
                                threads=threads, progress=False)
        if out.table["diverged"].any():
            raise Disagreement(f"simulate_batch: {int(out.table['diverged'].sum())} runs diverged")
        return out

    @staticmethod
    def metrics(out) -> np.ndarray:
        return np.column_stack([out.table["max_abs_tracking_error_x1"], out.table["max_abs_tracking_error_x3"]])


_NUMBA = None


def numba_batch():
    """(b) loops.py's serial @njit metrics loop over the runs (compiled once)."""
    global _NUMBA
    if _NUMBA is None:
        _NUMBA = loops.make_numba_kernels().metrics_loop
    return _NUMBA


class Numba:
    def __init__(self, problem, ms, steps, i_start):
        self.P = np.vstack([problem.params(plant_m=float(m)) for m in ms])
        self.args = (np.zeros(loops.N_JOINT), DT, steps, i_start, problem.reference[0], problem.reference[1])

    def run(self):
        return numba_batch()(self.P, *self.args)


def make_jax_run(problem: loops.Problem, steps: int, i_start: int):
    """(c) metrics(m_plant) for one run: lax.scan over the RK4 steps; vmapped by the caller."""
    import jax
    import jax.numpy as jnp
    from jax import lax

    jax.config.update("jax_enable_x64", True)
    p = problem
    m, k, kp = p.m, p.k, p.kp
    r1, r2 = p.reference
    K1, K2, L = [float(v) for v in p.K1], [float(v) for v in p.K2], [float(v) for v in p.L_flat]
    inv_m = 1.0 / m
    dt = DT
    h2 = 0.5 * dt

    def rhs(t, X, inv_mp):
        """The joint ODE on a tuple of 17 scalars (vmapped: 17 arrays of the runs); the
        arithmetic of loops.py's numba rhs."""
        y0, y1, y2 = X[0], X[1], X[2]
        z = X[6:]
        v1 = -(K1[0] * (y0 - r1) + K1[1] * z[1] + z[2])
        v2 = -(K2[0] * (y2 - r2) + K2[1] * z[4] + K2[2] * z[5] + K2[3] * z[6] + z[7])
        d21, d32 = y1 - y0, y2 - y1
        s0 = k * (-2.0 * y0 + y1) + kp * (-y0 * y0 * y0 + d21 * d21 * d21)
        s1 = k * (y0 - 2.0 * y1 + y2) + kp * (d32 * d32 * d32 - d21 * d21 * d21)
        s2 = -k * d32 - kp * d32 * d32 * d32
        f0, f1, f2 = inv_m * s0, inv_m * s1, inv_m * s2
        d23, w23 = y1 - y2, z[9] - z[4]
        c = inv_m * (k + 3.0 * kp * d23 * d23)
        alpha2 = 6.0 * kp * inv_m * d23 * w23 * w23 + c * (f1 - f2)
        u0 = (v1 - f0) / inv_m
        u1 = (v2 - alpha2) / (c * inv_m)
        w = (v1, v2, f1 + inv_m * u1)
        dX = [X[3], X[4], X[5],
              inv_mp * s0 + inv_mp * (u0 + p.d_const),
              inv_mp * s1 + inv_mp * (u1 + p.d2_amp * jnp.sin(p.d2_omega * t)),
              inv_mp * s2 + inv_mp * (p.d3_amp * jnp.sin(p.d3_omega * t))]
        dz = [None] * loops.N_OBS
        for off, r, yk, wk in zip(loops.OBS_OFFSET, loops.OBS_ORDER, (y0, y2, y1), w):
            e = yk - z[off]
            for i in range(r):
                dz[off + i] = z[off + i + 1] + L[off + i] * e
            dz[off + r] = L[off + r] * e
            dz[off + r - 1] = dz[off + r - 1] + wk
        return tuple(dX + dz)

    def run(m_plant):
        inv_mp = 1.0 / m_plant
        zero = jnp.zeros_like(m_plant)
        X0 = tuple(zero for _ in range(loops.N_JOINT))

        def body(carry, i):
            X, e1, e3 = carry
            t = i * dt
            inside = i >= i_start
            e1 = jnp.where(inside, jnp.maximum(e1, jnp.abs(X[0] - r1)), e1)
            e3 = jnp.where(inside, jnp.maximum(e3, jnp.abs(X[2] - r2)), e3)
            k1 = rhs(t, X, inv_mp)
            k2 = rhs(t + h2, tuple(x + h2 * d for x, d in zip(X, k1)), inv_mp)
            k3 = rhs(t + h2, tuple(x + h2 * d for x, d in zip(X, k2)), inv_mp)
            k4 = rhs(t + dt, tuple(x + dt * d for x, d in zip(X, k3)), inv_mp)
            X = tuple(x + (dt / 6.0) * (a + 2.0 * (b + c) + d) for x, a, b, c, d in zip(X, k1, k2, k3, k4))
            return (X, e1, e3), None

        (X, e1, e3), _ = lax.scan(body, (X0, zero, zero), jnp.arange(steps, dtype=jnp.float64))
        e1 = jnp.maximum(e1, jnp.abs(X[0] - r1))  # the final instant (always inside the window)
        e3 = jnp.maximum(e3, jnp.abs(X[2] - r2))
        return jnp.stack([e1, e3])

    return jax, jnp, run


class Jax:
    def __init__(self, problem, ms, steps, i_start):
        jax, jnp, run = make_jax_run(problem, steps, i_start)
        self.jax = jax
        self.m = jnp.asarray(ms, dtype=jnp.float64)
        t0 = time.perf_counter()
        self.fn = jax.jit(jax.vmap(run)).lower(self.m).compile()
        self.compile_s = time.perf_counter() - t0

    def run(self):
        return np.asarray(self.fn(self.m).block_until_ready())


# ---- timing ---------------------------------------------------------------------------------------
def cpu_seconds():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def machine_busy_seconds():
    """CPU seconds all processes of the machine have used (Linux /proc/stat; None elsewhere):
    with cpu_seconds(), how much of the machine others took during a timing."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()[1:]
    except OSError:
        return None
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def interleaved(fns: dict, rounds_max: int, budget: float, say):
    """Every callable once per round, in turn, until `rounds_max` rounds or `budget` seconds;
    per name the best wall time, the CPU time of that call (cores used = cpu / wall), the cores
    other processes used meanwhile (machine-wide busy time minus ours, over the wall time), the
    result of the first call."""
    best = {n: math.inf for n in fns}
    cpu = {n: None for n in fns}
    others = {n: None for n in fns}
    first = {}
    rounds = 0
    t_start = time.perf_counter()
    while rounds < rounds_max and (rounds == 0 or time.perf_counter() - t_start < budget):
        for name, fn in fns.items():
            m0, c0, t0 = machine_busy_seconds(), cpu_seconds(), time.perf_counter()
            r = fn()
            wall, c, m1 = time.perf_counter() - t0, cpu_seconds() - c0, machine_busy_seconds()
            if name not in first:
                first[name] = r
            if wall < best[name]:
                best[name], cpu[name] = wall, c
                others[name] = None if m0 is None else max(0.0, (m1 - m0) - c) / wall
        rounds += 1
    say(f"    {rounds} rounds in {time.perf_counter() - t_start:.1f} s")
    return {n: {"best_s": best[n], "cpu_s_of_best": cpu[n], "others_cores_during_best": others[n], "rounds": rounds}
            for n in fns}, first


def compare(name, M, M_ref, rtol):
    rel = np.abs(M - M_ref) / np.abs(M_ref)
    worst = float(np.max(rel))
    if not (np.all(np.isfinite(M)) and worst <= rtol):
        raise Disagreement(f"{name}: metrics differ from simulate_batch by up to {worst:.1e} relative "
                           f"(tolerance {rtol:g})")
    return worst


# ---- the run ---------------------------------------------------------------------------------------
def measure(problem, n, t_final, with_numba, with_jax, rounds_max, budget, say):
    steps = round(t_final / DT)
    i_start = window_start(steps, DT, SETTLING)
    ms = masses(problem, n)
    say(f"  {n} runs: setting up ...")
    b = Batch(problem, ms, t_final)
    fns = {"batch_1_thread": lambda: b.run(1), "batch_2_threads": lambda: b.run(2)}
    entry = {"runs": n, "steps": steps, "metric_window_start_step": i_start,
             "mass_range": [float(ms.min()), float(ms.max())]}
    if with_numba:
        nb = Numba(problem, ms, steps, i_start)
        fns["numba_serial"] = nb.run
    if with_jax:
        jx = Jax(problem, ms, steps, i_start)
        entry["jax_compile_s"] = jx.compile_s
        fns["jax_vmap_scan"] = jx.run
    say(f"  {n} runs: timing {', '.join(fns)} ...")
    timing, results = interleaved(fns, rounds_max, budget, say)
    # agreement before anything is reported
    one, two = results["batch_1_thread"], results["batch_2_threads"]
    for col in one.table:
        c1, c2 = np.asarray(one.table[col]), np.asarray(two.table[col])
        same = np.array_equal(c1, c2, equal_nan=True) if c1.dtype.kind == "f" else c1.tolist() == c2.tolist()
        if not same:
            raise Disagreement(f"simulate_batch: column {col!r} differs between 1 and 2 threads ({n} runs)")
    M_ref = Batch.metrics(one)
    entry["metrics_range"] = {"max_abs_x1": [float(M_ref[:, 0].min()), float(M_ref[:, 0].max())],
                              "max_abs_x3": [float(M_ref[:, 1].min()), float(M_ref[:, 1].max())]}
    entry["max_rel_metric_diff"] = {}
    if with_numba:
        entry["max_rel_metric_diff"]["numba_serial"] = compare("numba", results["numba_serial"], M_ref, METRIC_RTOL)
    if with_jax:
        entry["max_rel_metric_diff"]["jax_vmap_scan"] = compare("jax", results["jax_vmap_scan"], M_ref, METRIC_RTOL)
    for name, t in timing.items():
        t["ns_per_run_step"] = 1e9 * t["best_s"] / (n * steps)
        t["cores_used"] = t["cpu_s_of_best"] / t["best_s"] if t["best_s"] > 0 else None
    entry["timing"] = timing
    return entry


def versions():
    out = {}
    for mod in ("numba", "jax", "jaxlib"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            out[mod] = None
    return out


def others_max(entry):
    vals = [t.get("others_cores_during_best") for t in entry["timing"].values()]
    vals = [v for v in vals if v is not None]
    return f"{max(vals):.2f}" if vals else "n/a"


def table(data, md):
    names = {"batch_1_thread": "simulate_batch, 1 thread", "batch_2_threads": "simulate_batch, 2 threads",
             "numba_serial": "numba, serial @njit loop", "jax_vmap_scan": "JAX vmap + lax.scan (CPU, float64)"}
    m = data["machine"]
    head = (f"pi_robust Monte-Carlo benchmark, {m['date']} ({data['mode']} run, {data['wall_time_s']:.0f} s); "
            f"CPU: {m['cpu']} ({m['logical_cpus']} logical CPUs); pi_robust {m['pi_robust']} (checkout {m['git']}), "
            f"numba {data['versions']['numba']}, jax {data['versions']['jax']}; load average at start "
            f"{m['load_average_at_start']}, at end {m['load_average_at_end']}"
            + ("  <- the machine was busy: timings are noisy" if busy(m) else ""))
    out = [("- " if md else "") + head + "\n"]
    main = data["main"]
    t = main["timing"]
    rows = []
    for key, lab in names.items():
        if key not in t:
            continue
        r = t[key]
        oc = r.get("others_cores_during_best")
        rows.append([lab, fnum(r["ns_per_run_step"]), fnum(1e3 * r["best_s"]), f"{r['cores_used']:.2f}",
                     "n/a" if oc is None else f"{oc:.2f}",
                     fratio(r["ns_per_run_step"] / t["batch_1_thread"]["ns_per_run_step"]),
                     "reference" if key == "batch_1_thread" else
                     ("bit-identical" if key == "batch_2_threads" else
                      f"{main['max_rel_metric_diff'][key]:.0e}")])
    ratios = []
    if "numba_serial" in t:
        ratios.append(f"numba / simulate_batch 1 thread: {fratio(t['numba_serial']['best_s'] / t['batch_1_thread']['best_s'])} "
                      f"(issue 14 target: >= 4x)")
    if "jax_vmap_scan" in t:
        ratios.append(f"JAX / simulate_batch 2 threads: {fratio(t['jax_vmap_scan']['best_s'] / t['batch_2_threads']['best_s'])} "
                      f"(issue 14 target: >= 4x); JAX compile time (excluded): {main['jax_compile_s']:.2f} s")
    notes = [f"{main['runs']} runs x {main['steps']} RK4 steps (dt = {DT:g} s), true mass in "
             f"[{main['mass_range'][0]:.4f}, {main['mass_range'][1]:.4f}], metrics only; best of "
             f"{t['batch_1_thread']['rounds']} interleaved rounds; cores used = CPU time / wall time of the best call; "
             f"others' cores = the CPU time other processes of the machine used meanwhile / that wall time "
             f"(from /proc/stat, 10 ms resolution: meaningful for calls of a second or more; above ~0.1 the 2-core "
             f"timings are not representative)",
             f"check: max relative difference of the two metrics to simulate_batch's, per run (tolerance "
             f"{METRIC_RTOL:g}); metrics over the runs: max|x1-0.25| in "
             f"[{main['metrics_range']['max_abs_x1'][0]:.4e}, {main['metrics_range']['max_abs_x1'][1]:.4e}], "
             f"max|x3-0.3| in [{main['metrics_range']['max_abs_x3'][0]:.4e}, "
             f"{main['metrics_range']['max_abs_x3'][1]:.4e}]", *ratios]
    out.append(render(f"(1) {main['runs']} runs: ns per run-step", ["implementation", "ns / run-step", "total ms",
                      "cores used", "others' cores", "x slower than simulate_batch 1 thread", "check"], rows,
                      notes, md))
    if data.get("series"):
        keys = [k for k in names if k in data["series"][0]["timing"]]
        rows = []
        for e in data["series"]:
            rows.append([str(e["runs"])] + [fnum(1e9 / e["timing"][k]["ns_per_run_step"] / 1e6) for k in keys]
                        + ([f"{e['jax_compile_s']:.2f}"] if "jax_compile_s" in e else [])
                        + [f"{max(e['max_rel_metric_diff'].values()):.0e}" if e["max_rel_metric_diff"] else "n/a"]
                        + [others_max(e)])
        header = ["runs"] + [f"{names[k]}: M run-steps/s" for k in keys] + (
            ["JAX compile s"] if "jax_compile_s" in data["series"][0] else []) + ["max rel. metric diff",
                                                                                 "others' cores (max)"]
        e0 = data["series"][0]
        out.append(render("(2) Run-steps per second against the number of runs", header, rows,
                          [f"{e0['steps']} RK4 steps per run; rounds per row: "
                           + ", ".join(f"{e['runs']}: {e['timing']['batch_1_thread']['rounds']}" for e in data["series"])],
                          md))
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 0.2 s simulated, series 1, 4, 16, 64")
    ap.add_argument("--runs", type=int, default=None, help="runs of the main measurement (default 256; quick 64)")
    ap.add_argument("--series", type=str, default=None,
                    help="comma-separated numbers of runs (default 1,4,16,64,256,1024,4096; quick 1,4,16,64; "
                         "'none' to skip)")
    ap.add_argument("--no-numba", action="store_true")
    ap.add_argument("--no-jax", action="store_true")
    ap.add_argument("--markdown", action="store_true", help="print the tables in Markdown too")
    ap.add_argument("--output", type=Path, default=HERE / "results" / "batch.json")
    args = ap.parse_args(argv)
    quick = args.quick
    t_final = 0.2 if quick else 2.0
    global SETTLING
    if quick:
        SETTLING = 0.1
    n_main = args.runs or (64 if quick else 256)
    series = args.series or ("1,4,16,64" if quick else "1,4,16,64,256,1024,4096")
    series = [] if series == "none" else [int(s) for s in series.split(",")]
    say = lambda *a: print(*a, file=sys.stderr, flush=True)  # noqa: E731
    with_numba, with_jax = not args.no_numba, not args.no_jax
    if with_numba:
        try:
            import numba  # noqa: F401
        except ImportError:
            with_numba = False
            say("numba not installed: skipped")
    if with_jax:
        try:
            import jax  # noqa: F401
        except ImportError:
            with_jax = False
            say("jax not installed: skipped")
    t_start = time.perf_counter()
    data = {"machine": machine_info(), "versions": versions(), "mode": "quick" if quick else "full",
            "settings": {"t_final": t_final, "dt": DT, "settling_time": SETTLING, "mass_spread": SPREAD,
                         "seed": SEED, "metric_rtol": METRIC_RTOL}}
    problem = loops.Problem()
    if with_numba:
        say("numba: compiling ...")
        t0 = time.perf_counter()
        Numba(problem, masses(problem, 1), 2, 0).run()
        data["numba_compile_s"] = time.perf_counter() - t0
    try:
        say(f"main measurement: {n_main} runs")
        data["main"] = measure(problem, n_main, t_final, with_numba, with_jax, rounds_max=3 if quick else 7,
                               budget=5.0 if quick else 20.0, say=say)
        data["series"] = []
        for n in series:
            say(f"series: {n} runs")
            data["series"].append(measure(problem, n, t_final, with_numba, with_jax,
                                          rounds_max=3 if quick else (5 if n <= 256 else 2),
                                          budget=2.0 if quick else 10.0, say=say))
    except Disagreement as exc:
        data["status"] = "disagreement"
        data["error"] = str(exc)
        _write(args.output, data)
        print(f"\nABORTED: an implementation disagrees, so no timing is reported.\n  {exc}", file=sys.stderr)
        return 1
    data["status"] = "ok"
    data["wall_time_s"] = time.perf_counter() - t_start
    data["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    data["table_markdown"] = table(data, True)
    _write(args.output, data)
    print(table(data, False))
    if args.markdown:
        print("\n===== Markdown =====\n")
        print(table(data, True))
    print(f"(results written to {args.output})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
