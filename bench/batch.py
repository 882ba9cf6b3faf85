#!/usr/bin/env python3
"""Monte-Carlo throughput (issue 14): many runs of the paper's loop, metrics only, in SIMD lanes.

    python bench/batch.py              # 256 runs, then the series 1, 4, ..., 4096 (3-4 minutes on 2 cores)
    python bench/batch.py --quick      # smoke run: 0.2 s simulated, series up to 64 runs (under a minute)
    python bench/batch.py --markdown   # also print the tables in Markdown

The scenario is bench/run.py's (plant eq. 23, three PI-observers, continuous-time controller
evaluated at every RK4 stage, dt = 1e-4, 2 s), with the true plant's mass spread uniformly over
+-10 % of the nominal 0.5 (the controller keeps the nominal model). Each run yields two
metrics, max |x1 - 0.25| and max |x3 - 0.3| over every RK4 instant with t >= 1 s (the window
of simulate_batch's ``max_abs_tracking_error_*`` columns); no trajectory is kept. The same runs
go through, timed in one run, interleaved round by round:

  (a) ``pr.simulate_batch`` on 1 C++ thread with ``lanes=1`` (every run alone in the scalar
      loop), 2, 4, 8 (runs stepped W at a time, one per SIMD lane; capped at
      ``pr.batch.max_lane_width()``) and the default (``lanes=None``:
      ``pr.batch.default_lane_width()``); on 2 threads with the default lanes and with
      ``lanes=1`` (scenarios built beforehand, untimed);
  (b) numba: bench/loops.py's serial @njit loop over the runs (metrics_loop: the kernel and the
      RK4 of bench/run.py, with the plant's own mass);
  (c) JAX: ``jax.vmap`` over the runs of a ``lax.scan`` RK4 loop, float64, on the CPU (XLA's
      default threading); its compile time is measured apart (ahead-of-time ``lower().compile()``
      per number of runs and steps) and excluded from the timings.

The issue's targets, as ratios of best times from the same run: numba serial / simulate_batch
(default lanes, 1 thread) >= 4x, and JAX / simulate_batch (default lanes, 2 threads) >= 4x.

Checks before any time is printed: all implementations agree on every run's metrics (see
METRIC_RTOL), and every simulate_batch table (every call timed, every thread count and lanes
value) is bit-identical, column by column, to the table of the first 1-thread lanes=1 call.

Timing: every variant once per round, in turn, best of the rounds; a variant whose call takes
less than MIN_SAMPLE_S is called repeatedly within its turn (the count fixed by its first call)
and its time per call is the sample's mean. ns per run-step = best time per call / (runs x RK4
steps). The series against the number of runs keeps 2 s per run up to 256 runs and shortens the
simulated time above (at most 256 x 20000 run-steps per call; the settling time then half of
it), as the table says. Everything goes to bench/results/batch.json.
"""

from __future__ import annotations

import argparse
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
from pi_robust import _core, codegen  # noqa: E402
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
# At most this many run-steps per call in the series against the number of runs (256 runs x 2 s
# at dt = 1e-4): above 256 runs the simulated time is shortened.
MAX_RUN_STEPS = 256 * 20000
MIN_SAMPLE_S = 0.05  # a call shorter than this is repeated within its turn of a round

# The simulate_batch variants: name -> (threads, lanes); lanes None = the default width.
BATCH = {
    "batch_1t_lanes1": (1, 1),
    "batch_1t_lanes2": (1, 2),
    "batch_1t_lanes4": (1, 4),
    "batch_1t_lanes8": (1, 8),
    "batch_1t_default": (1, None),
    "batch_2t_default": (2, None),
    "batch_2t_lanes1": (2, 1),
}
REFERENCE = "batch_1t_lanes1"


def label(key: str) -> str:
    if key == "numba_serial":
        return "numba, serial @njit loop"
    if key == "jax_vmap_scan":
        return "JAX vmap + lax.scan (CPU, float64)"
    threads, lanes = BATCH[key]
    what = (f"default lanes (W = {pr.batch.default_lane_width()})" if lanes is None
            else ("lanes=1 (runs alone)" if lanes == 1 else f"lanes={lanes}"))
    return f"simulate_batch, {threads} thread{'s' if threads > 1 else ''}, {what}"


def width_used(lanes) -> int:
    return pr.batch.default_lane_width() if lanes is None else min(lanes, pr.batch.max_lane_width())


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
    """(a) pr.simulate_batch on a fixed number of threads and lanes."""

    def __init__(self, problem: loops.Problem, ms: np.ndarray, t_final: float, settling: float):
        ctrl = problem.pi_robust_controller()
        dist = [pr.Constant(problem.d_const), pr.Sine(problem.d2_amp, problem.d2_omega),
                pr.Sine(problem.d3_amp, problem.d3_omega)]
        self.scenarios = [pr.Scenario(pr.ThreeMassChain(m=float(m), k=problem.k, kp=problem.kp), ctrl,
                                      disturbance=dist) for m in ms]
        self.t_final = t_final
        self.settling = settling

    def run(self, threads: int, lanes=None):
        out = pr.simulate_batch(self.scenarios, t_final=self.t_final, dt=DT, settling_time=self.settling,
                                threads=threads, progress=False, lanes=lanes)
        if out.table["diverged"].any():
            raise Disagreement(f"simulate_batch: {int(out.table['diverged'].sum())} runs diverged")
        return out

    @staticmethod
    def metrics(out) -> np.ndarray:
        return np.column_stack([out.table["max_abs_tracking_error_x1"], out.table["max_abs_tracking_error_x3"]])


def same_table(a: dict, b: dict) -> str | None:
    """The first column in which two simulate_batch tables differ, bit for bit; None if none."""
    if list(a) != list(b):
        return "the column names"
    for col in a:
        c1, c2 = np.asarray(a[col]), np.asarray(b[col])
        if c1.dtype.kind in "fiub":
            same = c1.dtype == c2.dtype and c1.shape == c2.shape and c1.tobytes() == c2.tobytes()
        else:
            same = c1.tolist() == c2.tolist()
        if not same:
            return col
    return None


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


def interleaved(fns: dict, rounds_max: int, budget: float, min_sample: float, say, check=None):
    """Every callable once per round, in turn, until `rounds_max` rounds or `budget` seconds.
    A callable whose first call took less than `min_sample` seconds is called `reps` times in
    each later turn (reps fixed by that first call), its time per call the sample's mean. Per
    name: the best time per call, the CPU time of that sample over its wall time (cores used),
    the cores other processes used meanwhile (machine-wide busy time minus ours, over the wall
    time), reps. check(name, result), if given, sees the result of every sample's last call,
    outside the timed region. Returns (timing, result of the first call per name)."""
    best = {n: math.inf for n in fns}
    cpu = {n: None for n in fns}
    others = {n: None for n in fns}
    reps = {n: 1 for n in fns}
    first = {}
    rounds = 0
    t_start = time.perf_counter()
    while rounds < rounds_max and (rounds == 0 or time.perf_counter() - t_start < budget):
        for name, fn in fns.items():
            k = reps[name]
            m0, c0, t0 = machine_busy_seconds(), cpu_seconds(), time.perf_counter()
            for _ in range(k):
                r = fn()
            wall, c, m1 = time.perf_counter() - t0, cpu_seconds() - c0, machine_busy_seconds()
            if check is not None:
                check(name, r)
            if name not in first:
                first[name] = r
                reps[name] = max(1, math.ceil(min_sample / max(wall, 1e-9))) if wall < min_sample else 1
            if wall / k < best[name]:
                best[name], cpu[name] = wall / k, c / k
                others[name] = None if m0 is None else max(0.0, (m1 - m0) - c) / wall
        rounds += 1
    say(f"    {rounds} rounds in {time.perf_counter() - t_start:.1f} s")
    return {n: {"best_s": best[n], "cpu_s_of_best": cpu[n], "others_cores_during_best": others[n], "rounds": rounds,
                "calls_per_sample": reps[n]} for n in fns}, first


def compare(name, M, M_ref, rtol):
    rel = np.abs(M - M_ref) / np.abs(M_ref)
    worst = float(np.max(rel))
    if not (np.all(np.isfinite(M)) and worst <= rtol):
        raise Disagreement(f"{name}: metrics differ from simulate_batch by up to {worst:.1e} relative "
                           f"(tolerance {rtol:g})")
    return worst


# ---- the run ---------------------------------------------------------------------------------------
def measure(problem, n, t_final, settling, variants, with_numba, with_jax, rounds_max, budget, min_sample, say):
    steps = round(t_final / DT)
    i_start = window_start(steps, DT, settling)
    ms = masses(problem, n)
    say(f"  {n} runs, {t_final:g} s: setting up ...")
    b = Batch(problem, ms, t_final, settling)
    fns = {}
    for key in variants:
        threads, lanes = BATCH[key]
        fns[key] = (lambda threads=threads, lanes=lanes: b.run(threads, lanes))
    entry = {"runs": n, "t_final": t_final, "settling_time": settling, "steps": steps,
             "metric_window_start_step": i_start, "mass_range": [float(ms.min()), float(ms.max())]}
    if with_numba:
        nb = Numba(problem, ms, steps, i_start)
        fns["numba_serial"] = nb.run
    if with_jax:
        jx = Jax(problem, ms, steps, i_start)
        entry["jax_compile_s"] = jx.compile_s
        fns["jax_vmap_scan"] = jx.run
    # every simulate_batch table of every timed call, bit for bit against the first lanes=1 call's
    ref = {}
    tables_checked = {k: 0 for k in variants}

    def check(name, r):
        if name not in BATCH:
            return
        if not ref:
            if name != REFERENCE:
                raise RuntimeError("the reference variant must come first")
            ref["table"] = r.table
        else:
            col = same_table(r.table, ref["table"])
            if col is not None:
                raise Disagreement(f"simulate_batch: column {col!r} of {label(name)} differs from "
                                   f"{label(REFERENCE)} ({n} runs): not bit-identical")
        tables_checked[name] += 1
        entry.setdefault("lane_width_used", {})[name] = int(r.info["lanes"])

    say(f"  {n} runs: timing {', '.join(fns)} ...")
    timing, results = interleaved(fns, rounds_max, budget, min_sample, say, check)
    entry["bit_identical_tables_checked"] = tables_checked
    M_ref = Batch.metrics(results[REFERENCE])
    entry["metrics_range"] = {"max_abs_x1": [float(M_ref[:, 0].min()), float(M_ref[:, 0].max())],
                              "max_abs_x3": [float(M_ref[:, 1].min()), float(M_ref[:, 1].max())]}
    entry["max_rel_metric_diff"] = {}
    if with_numba:
        entry["max_rel_metric_diff"]["numba_serial"] = compare("numba", results["numba_serial"], M_ref, METRIC_RTOL)
    if with_jax:
        entry["max_rel_metric_diff"]["jax_vmap_scan"] = compare("jax", results["jax_vmap_scan"], M_ref, METRIC_RTOL)
    for name, t in timing.items():
        t["ns_per_run_step"] = 1e9 * t["best_s"] / (n * steps)
        t["run_steps_per_s"] = n * steps / t["best_s"]
        t["cores_used"] = t["cpu_s_of_best"] / t["best_s"] if t["best_s"] > 0 else None
    entry["timing"] = timing
    entry["ratios"] = ratios(timing)
    return entry


def ratios(t):
    """The issue's two targets and what they are made of, from one entry's best times."""
    r = {}
    if "batch_1t_default" in t and REFERENCE in t:
        r["lanes_speedup_1_thread"] = t[REFERENCE]["best_s"] / t["batch_1t_default"]["best_s"]
    if "numba_serial" in t:
        if "batch_1t_default" in t:
            r["numba_vs_default_1_thread"] = t["numba_serial"]["best_s"] / t["batch_1t_default"]["best_s"]
        if REFERENCE in t:
            r["numba_vs_lanes1_1_thread"] = t["numba_serial"]["best_s"] / t[REFERENCE]["best_s"]
    if "jax_vmap_scan" in t and "batch_2t_default" in t:
        r["jax_vs_default_2_threads"] = t["jax_vmap_scan"]["best_s"] / t["batch_2t_default"]["best_s"]
    if "batch_2t_default" in t and "batch_1t_default" in t:
        r["threads_speedup_default_lanes"] = t["batch_1t_default"]["best_s"] / t["batch_2t_default"]["best_s"]
    if "jax_vmap_scan" in t and "batch_1t_default" in t:
        r["jax_vs_default_1_thread"] = t["jax_vmap_scan"]["best_s"] / t["batch_1t_default"]["best_s"]
    return r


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


def met(x):
    return "n/a" if x is None else ("met" if x >= 4.0 else "NOT met")


SHORT = {"batch_1t_lanes1": "1t lanes=1", "batch_1t_lanes2": "1t lanes=2", "batch_1t_lanes4": "1t lanes=4",
         "batch_1t_lanes8": "1t lanes=8", "batch_1t_default": "1t default", "batch_2t_default": "2t default",
         "batch_2t_lanes1": "2t lanes=1", "numba_serial": "numba", "jax_vmap_scan": "JAX"}


def table(data, md):
    m = data["machine"]
    head = (f"pi_robust Monte-Carlo benchmark, {m['date']} ({data['mode']} run, {data['wall_time_s']:.0f} s); "
            f"CPU: {m['cpu']} ({m['logical_cpus']} logical CPUs; lane widths: max {data['lanes']['max']}, "
            f"default {data['lanes']['default']}); pi_robust {m['pi_robust']} (checkout {m['git']}), "
            f"numba {data['versions']['numba']}, jax {data['versions']['jax']}; load average at start "
            f"{m['load_average_at_start']}, at end {m['load_average_at_end']}"
            + ("  <- the machine was busy: timings are noisy" if busy(m) else ""))
    out = [("- " if md else "") + head + "\n"]
    main = data["main"]
    t = main["timing"]
    numba = t.get("numba_serial", {}).get("best_s")
    rows = []
    for key in list(BATCH) + ["numba_serial", "jax_vmap_scan"]:
        if key not in t:
            continue
        r = t[key]
        oc = r.get("others_cores_during_best")
        check = ("reference" if key == REFERENCE else
                 "bit-identical" if key in BATCH else f"{main['max_rel_metric_diff'][key]:.0e}")
        rows.append([label(key), str(main.get("lane_width_used", {}).get(key, "")) if key in BATCH else "",
                     fnum(r["ns_per_run_step"]), fnum(r["run_steps_per_s"] / 1e6), fnum(1e3 * r["best_s"]),
                     f"{r['cores_used']:.2f}", "n/a" if oc is None else f"{oc:.2f}",
                     fratio(t[REFERENCE]["best_s"] / r["best_s"]),
                     fratio(numba / r["best_s"]) if numba else "n/a", check])
    rt = main["ratios"]
    notes = [f"{main['runs']} runs x {main['steps']} RK4 steps (dt = {DT:g} s, {main['t_final']:g} s), true mass in "
             f"[{main['mass_range'][0]:.4f}, {main['mass_range'][1]:.4f}], metrics only; best of "
             f"{t[REFERENCE]['rounds']} interleaved rounds; lanes used = the lane width simulate_batch ran at "
             f"(its info['lanes']); cores used = CPU time / wall time of the best call; others' cores = the CPU "
             f"time other processes of the machine used meanwhile / that wall time (from /proc/stat, 10 ms "
             f"resolution: meaningful for calls of a second or more; above ~0.1 the 2-core timings are not "
             f"representative)",
             f"check: simulate_batch tables bit-identical (every column, every timed call: "
             f"{sum(main['bit_identical_tables_checked'].values())} tables) to the first 1-thread lanes=1 call's; "
             f"numba and JAX: max relative difference of the two metrics to simulate_batch's, per run (tolerance "
             f"{METRIC_RTOL:g}); metrics over the runs: max|x1-0.25| in "
             f"[{main['metrics_range']['max_abs_x1'][0]:.4e}, {main['metrics_range']['max_abs_x1'][1]:.4e}], "
             f"max|x3-0.3| in [{main['metrics_range']['max_abs_x3'][0]:.4e}, "
             f"{main['metrics_range']['max_abs_x3'][1]:.4e}]"]
    if "numba_vs_default_1_thread" in rt:
        notes.append(f"TARGET numba serial / simulate_batch default lanes, 1 thread: "
                     f"{fratio(rt['numba_vs_default_1_thread'])} (issue 14: >= 4x: "
                     f"{met(rt['numba_vs_default_1_thread'])}) = numba / lanes=1 "
                     f"{fratio(rt['numba_vs_lanes1_1_thread'])} x lanes' speed-up "
                     f"{fratio(rt['lanes_speedup_1_thread'])}")
    if "jax_vs_default_2_threads" in rt:
        notes.append(f"TARGET JAX / simulate_batch default lanes, 2 threads: "
                     f"{fratio(rt['jax_vs_default_2_threads'])} (issue 14: >= 4x: "
                     f"{met(rt['jax_vs_default_2_threads'])}) = JAX / default lanes on 1 thread "
                     f"{fratio(rt['jax_vs_default_1_thread'])} x 2 threads' speed-up "
                     f"{fratio(rt['threads_speedup_default_lanes'])}; JAX compile time (excluded): "
                     f"{main['jax_compile_s']:.2f} s")
    out.append(render(f"(1) {main['runs']} runs: ns per run-step", [
        "implementation", "lanes used", "ns / run-step", "M run-steps/s", "ms per call", "cores used",
        "others' cores", "speed-up vs 1t lanes=1", "numba / this", "check"], rows, notes, md))

    # (2) against the lane width: the 1-thread rows of the main measurement
    rows = []
    for key in ("batch_1t_lanes1", "batch_1t_lanes2", "batch_1t_lanes4", "batch_1t_lanes8", "batch_1t_default"):
        if key not in t:
            continue
        w = main.get("lane_width_used", {}).get(key)
        rows.append([("default" if BATCH[key][1] is None else str(BATCH[key][1])), str(w),
                     data["lanes"]["isa"].get(str(w), "scalar") if w and w > 1 else "scalar",
                     fnum(t[key]["ns_per_run_step"]), fnum(t[key]["run_steps_per_s"] / 1e6),
                     fratio(t[REFERENCE]["best_s"] / t[key]["best_s"]),
                     fratio(numba / t[key]["best_s"]) if numba else "n/a"])
    out.append(render(f"(2) Against the lane width: simulate_batch on 1 thread, {main['runs']} runs (from (1))",
                      ["lanes", "width used", "compiled for", "ns / run-step", "M run-steps/s", "speed-up vs lanes=1",
                       "numba / this"], rows,
                      ["lanes above max_lane_width() run at max_lane_width(); default = "
                       "pr.batch.default_lane_width()"], md))

    if data.get("series"):
        keys = [k for k in SHORT if k in data["series"][0]["timing"]]
        rows = []
        for e in data["series"]:
            et, er = e["timing"], e["ratios"]
            rows.append([str(e["runs"]), f"{e['t_final']:g}"]
                        + [fnum(et[k]["run_steps_per_s"] / 1e6) for k in keys]
                        + [fratio(er.get("numba_vs_default_1_thread")), fratio(er.get("jax_vs_default_2_threads"))]
                        + ([f"{e['jax_compile_s']:.2f}"] if "jax_compile_s" in e else [])
                        + [f"{max(e['max_rel_metric_diff'].values()):.0e}" if e["max_rel_metric_diff"] else "n/a"]
                        + [others_max(e)])
        header = (["runs", "t_final s"] + [f"{SHORT[k]} M/s" for k in keys]
                  + ["numba / 1t default", "JAX / 2t default"]
                  + (["JAX compile s"] if "jax_compile_s" in data["series"][0] else [])
                  + ["max rel. metric diff", "others' cores (max)"])
        short_t = [e for e in data["series"] if e["t_final"] != data["settings"]["t_final"]]
        notes = ["M/s = million run-steps per second (best of the rounds); 1t / 2t = 1 / 2 C++ threads; "
                 "every simulate_batch table bit-identical to 1t lanes=1's in every row",
                 "rounds per row: " + ", ".join(f"{e['runs']}: {e['timing'][REFERENCE]['rounds']}"
                                                + (" (the main measurement)" if e.get("is_main") else "")
                                                for e in data["series"])]
        if short_t:
            notes.append("SHORTER RUNS: " + ", ".join(f"{e['runs']} runs at {e['t_final']:g} s ({e['steps']} steps, "
                                                     f"metrics over t >= {e['settling_time']:g} s)" for e in short_t)
                         + f", to keep a call at <= {MAX_RUN_STEPS:,} run-steps; the other rows simulate "
                         f"{data['settings']['t_final']:g} s")
        out.append(render("(3) Run-steps per second against the number of runs", header, rows, notes, md))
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
    settling = 0.1 if quick else SETTLING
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
    max_w = pr.batch.max_lane_width()
    data = {"machine": machine_info(), "versions": versions(), "mode": "quick" if quick else "full",
            "settings": {"t_final": t_final, "dt": DT, "settling_time": settling, "mass_spread": SPREAD,
                         "seed": SEED, "metric_rtol": METRIC_RTOL, "max_run_steps_per_call_in_series": MAX_RUN_STEPS,
                         "min_sample_s": MIN_SAMPLE_S},
            "lanes": {"max": max_w, "default": pr.batch.default_lane_width(),
                      "isa": {str(w): _core.lane_isa(w) for w in (2, 4, 8) if w <= max_w}}}
    problem = loops.Problem()
    # the built-in model's batch library is compiled the first time (into the model cache), as
    # numba's function is: built here, before any timing, and its time kept apart
    say("pi_robust: the built-in model's batch library ...")
    t0 = time.perf_counter()
    codegen.builtin_batch("pi")
    data["pi_robust_batch_build_s"] = time.perf_counter() - t0
    if with_numba:
        say("numba: compiling ...")
        t0 = time.perf_counter()
        Numba(problem, masses(problem, 1), 2, 0).run()
        data["numba_compile_s"] = time.perf_counter() - t0
    try:
        say(f"main measurement: {n_main} runs")
        data["main"] = measure(problem, n_main, t_final, settling, list(BATCH), with_numba, with_jax,
                               rounds_max=3 if quick else 7, budget=5.0 if quick else 60.0,
                               min_sample=0.02 if quick else MIN_SAMPLE_S, say=say)
        data["series"] = []
        for n in series:
            tf, st = t_final, settling
            if n * round(t_final / DT) > MAX_RUN_STEPS:
                tf = max(1, MAX_RUN_STEPS // n) / round(1.0 / DT)
                st = 0.5 * tf
            if n == n_main and tf == t_final:
                say(f"series: {n} runs = the main measurement")
                data["series"].append(dict(data["main"], is_main=True))
                continue
            say(f"series: {n} runs")
            data["series"].append(measure(problem, n, tf, st, list(BATCH), with_numba, with_jax,
                                          rounds_max=3 if quick else 5, budget=2.0 if quick else 30.0,
                                          min_sample=0.02 if quick else MIN_SAMPLE_S, say=say))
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
