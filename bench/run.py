#!/usr/bin/env python3
"""Benchmark harness (issue 4): the paper's closed loop in pi_robust against the same loop built
with python-control, scipy's solve_ivp, a hand-written NumPy RK4, the same RK4 under numba, and
pi_robust's raw C++ loop without Python.

    python bench/run.py              # full run (a few minutes on 2 cores)
    python bench/run.py --quick      # smoke run (< 1 minute)
    python bench/run.py --markdown   # also print the tables in Markdown (for bench/README.md)

Every implementation integrates the same joint ODE (plant eq. 23 + three PI-observers, the
linearizing law at every RK4 stage / RHS evaluation) with the same gains; they are checked
against pi_robust before any number is printed, and the run aborts if one disagrees. Results go
to bench/results/latest.json. See bench/README.md for the method and what each column means.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

# Every implementation compared here is single-threaded except simulate_batch's 2-thread run
# (c3); BLAS worker threads left spinning after a NumPy/SciPy call would take a core from it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))

import loops  # noqa: E402
import pi_robust as pr  # noqa: E402

# ---- the scenario and the acceptance rules ------------------------------------------------------
T_FINAL = 2.0          # simulated time [s]
DT = 1e-4              # pi_robust's default RK4 step; "same step size" comparisons use it
GRID = 1e-3            # every implementation reports its states on this time grid
METRIC_T0 = 1.0        # tracking metrics are max |x1 - 0.25|, max |x3 - 0.3| over t >= METRIC_T0
REL_TOL, ABS_TOL = 1e-2, 1e-6   # "same answer": each metric within 1 % relative or 1e-6 absolute
FINAL_TOL = 1e-5       # ... and the final plant state (6 entries) within this, absolute
EQUAL_DT_TOL = 1e-9    # fixed-step at equal dt: max |X - X_ref| / max(1, max|X_ref|) per state
DT_LADDER = (1e-3, 5e-4, 2.5e-4, 2e-4, 1e-4)  # fixed-step candidates, coarse first (divide GRID)
TOL_LADDER = ((1e-3, 1e-6), (1e-4, 1e-7), (1e-5, 1e-8), (1e-6, 1e-9), (1e-7, 1e-10), (1e-8, 1e-11))
LONG_RUN = 60.0        # a setting estimated above this many seconds is run shorter, extrapolated


class Disagreement(RuntimeError):
    pass


# ---- timing -----------------------------------------------------------------------------------------
class Timer:
    """Best of N with N adaptive: a call shorter than `min_time` is repeated in batches that each
    take >= min_time; long calls are repeated while the total stays within `budget` seconds."""

    def __init__(self, min_time: float, repeat: int, budget: float):
        self.min_time, self.repeat, self.budget = min_time, repeat, budget

    def __call__(self, fn, *, first_counts=True):
        t0 = time.perf_counter()
        result = fn()
        first = time.perf_counter() - t0
        samples = [first] if first_counts else []
        if first >= self.min_time:
            number = 1
            more = min(self.repeat - len(samples), int(self.budget / max(first, 1e-12)) - len(samples))
            more = max(more, 0 if samples else 1, 1 if first < 20.0 else 0)  # best of >= 2 unless very long
            for _ in range(more):
                t0 = time.perf_counter()
                fn()
                samples.append(time.perf_counter() - t0)
        else:
            number = max(1, math.ceil(self.min_time / max(first, 1e-9)))
            samples = []
            for _ in range(self.repeat):
                t0 = time.perf_counter()
                for _ in range(number):
                    fn()
                samples.append((time.perf_counter() - t0) / number)
        best = min(samples)
        return best, {"best_s": best, "number": number, "repeats": len(samples), "first_call_s": first}, result

    def many(self, fns: dict, extra=(), *, number=None, repeat=None):
        """Like __call__ for several cheap functions, interleaved round by round, so that a
        transient load on the machine hits all of them alike. Each callable of `extra` (a
        benchmark that times itself, e.g. the C++ executable) is called once per round too.
        `number` (calls per round; default: enough for `min_time`) and `repeat` (rounds) may be
        fixed: single calls (number=1) suit calls that need the whole machine -- a 2-thread batch
        needs both CPUs free for all of its ~40 ms, and in rounds of 5 calls it was hit by the
        other CPU's load far more often than the 1-thread run, which needs one.
        Returns {name: (best, info, result)}."""
        repeat = self.repeat if repeat is None else repeat
        counts, results, firsts = {}, {}, {}
        for name, fn in fns.items():
            t0 = time.perf_counter()
            results[name] = fn()
            firsts[name] = time.perf_counter() - t0
            counts[name] = number or max(1, math.ceil(self.min_time / max(firsts[name], 1e-9)))
        samples = {name: [] for name in fns}
        for _ in range(repeat):
            for name, fn in fns.items():
                t0 = time.perf_counter()
                for _ in range(counts[name]):
                    fn()
                samples[name].append((time.perf_counter() - t0) / counts[name])
            for fn in extra:
                fn()
        return {name: (min(samples[name]), {"best_s": min(samples[name]), "number": counts[name],
                                            "repeats": repeat, "first_call_s": firsts[name],
                                            "interleaved_with": [n for n in fns if n != name]}, results[name])
                for name in fns}


# ---- the implementations: each returns (t, X) with X = [x (6); z (11)] on the GRID ------------------
class Bench:
    def __init__(self, problem: loops.Problem):
        self.p = problem
        self.plant = pr.ThreeMassChain(problem.m, problem.k, problem.kp)
        self.ctrl = problem.pi_robust_controller()
        self.dist = [pr.Constant(problem.d_const), pr.Sine(problem.d2_amp, problem.d2_omega),
                     pr.Sine(problem.d3_amp, problem.d3_omega)]
        self.numpy_model = loops.NumpyModel(problem)
        self._numba = None
        self._control = None

    # pi_robust through its Python API
    def pi_robust(self, dt=DT, t_final=T_FINAL, record_every=None):
        rec = round(GRID / dt) if record_every is None else record_every
        return pr.simulate(self.plant, self.ctrl, t_final=t_final, dt=dt, disturbance=self.dist,
                           record_every=rec)

    @staticmethod
    def joint(res):
        return res.t, np.vstack([res.x, res.z])

    def numpy_rk4(self, dt=DT, t_final=T_FINAL):
        steps = round(t_final / dt)
        return loops.numpy_rk4(self.numpy_model, np.zeros(loops.N_JOINT), dt, steps, round(GRID / dt))

    def numba_compile(self):
        self._numba = loops.make_numba_rk4()
        self._numba(self.p.params(), np.zeros(loops.N_JOINT), DT, 1, 1)  # triggers the compilation

    def numba_rk4(self, dt=DT, t_final=T_FINAL, record_every=None):
        rec = round(GRID / dt) if record_every is None else record_every
        return self._numba(self.p.params(), np.zeros(loops.N_JOINT), dt, round(t_final / dt), rec)

    def solve_ivp(self, method="RK45", tol=None, t_final=T_FINAL):
        from scipy.integrate import solve_ivp

        kw = {} if tol is None else {"rtol": tol[0], "atol": tol[1]}
        t_eval = np.linspace(0.0, t_final, round(t_final / GRID) + 1)
        sol = solve_ivp(self.numpy_model.rhs, (0.0, t_final), np.zeros(loops.N_JOINT), method=method,
                        t_eval=t_eval, **kw)
        if not sol.success:
            raise RuntimeError(f"solve_ivp({method}, {tol}) failed: {sol.message}")
        return sol.t, sol.y

    def control(self, method=None, tol=None, t_final=T_FINAL):
        import control as ct

        if self._control is None:
            self._control = loops.make_control_system(self.p)
        kw = {}
        if method is not None:
            kw["solve_ivp_method"] = method
        if tol is not None:
            kw["solve_ivp_kwargs"] = {"rtol": tol[0], "atol": tol[1]}
        timepts = np.linspace(0.0, t_final, round(t_final / GRID) + 1)
        resp = ct.input_output_response(self._control, timepts, 0.0, np.zeros(loops.N_JOINT),
                                        return_states=True, **kw)
        return resp.time, resp.states


# ---- checks ------------------------------------------------------------------------------------------
def metrics(t, X, reference):
    m = t >= METRIC_T0 - 1e-9
    if not np.any(m):
        return None
    return [float(np.max(np.abs(X[0, m] - reference[0]))), float(np.max(np.abs(X[2, m] - reference[1])))]


def same_answer(t, X, ref):
    """(ok, details) of a run against the reference answer (pi_robust at dt = 1e-4)."""
    M = metrics(t, X, ref["reference"])
    dm = [abs(a - b) for a, b in zip(M, ref["metrics"])]
    metric_ok = all(d <= max(REL_TOL * abs(b), ABS_TOL) for d, b in zip(dm, ref["metrics"]))
    dfinal = float(np.max(np.abs(X[:6, -1] - ref["final"][:6])))
    ok = bool(metric_ok and dfinal <= FINAL_TOL and np.all(np.isfinite(X)))
    rel = [d / b for d, b in zip(dm, ref["metrics"])]
    return ok, {"metrics": M, "metric_rel_diff": rel, "final_plant_abs_diff": dfinal}


def equal_dt_diff(X, X_ref):
    if X.shape != X_ref.shape:
        return math.inf
    scale = np.maximum(1.0, np.max(np.abs(X_ref), axis=1))[:, None]
    return float(np.max(np.abs(X - X_ref) / scale))


def require(ok, message):
    if not ok:
        raise Disagreement(message)


# ---- the machine --------------------------------------------------------------------------------------
def machine_info():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info = {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "pi_robust": pr.__version__,
        "numpy": np.__version__,
    }
    for mod in ("scipy", "numba", "control"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = None
    try:
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        info["git"] = (head + (" + uncommitted changes" if dirty else "")) or None
    except (OSError, subprocess.SubprocessError):
        info["git"] = None
    info["OPENBLAS_CORETYPE"] = os.environ.get("OPENBLAS_CORETYPE")
    try:
        info["load_average_at_start"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        info["load_average_at_start"] = None
    return info


# ---- the raw C++ loop ---------------------------------------------------------------------------------
def cmeel_prefixes():
    return [str(Path(p) / "cmeel.prefix") for p in sys.path if p and (Path(p) / "cmeel.prefix").is_dir()]


def build_cpp(native: bool, log):
    """Configure and build bench/cpp into build/bench-cpp; return the executable or (None, why)."""
    cmake = shutil.which("cmake")
    if cmake is None:
        return None, "cmake not found"
    build = REPO / "build" / ("bench-cpp-native" if native else "bench-cpp")
    cfg = [cmake, "-S", str(HERE / "cpp"), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
           f"-DPI_ROBUST_BENCH_NATIVE={'ON' if native else 'OFF'}"]
    prefixes = cmeel_prefixes()
    if prefixes:
        cfg.append("-DCMAKE_PREFIX_PATH=" + ";".join(prefixes))
    for cmd in (cfg, [cmake, "--build", str(build), "--target", "bench_loop", "-j", str(os.cpu_count() or 1)]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            tail = (r.stdout + r.stderr).strip().splitlines()[-3:]
            return None, f"'{' '.join(cmd[:2])} ...' failed: " + " | ".join(tail)
    exe = build / "bench_loop"
    return (exe, None) if exe.exists() else (None, f"{exe} was not produced")


def write_design(b: Bench, path: Path):
    """The design for the raw C++ benchmark, in the library's own hand-off format
    (IoLinearizingController.export_design, read there by design_io.hpp)."""
    b.ctrl.export_design(path, DT)


def best_of_cpp(rounds):
    """Per quantity the best of several bench_loop runs (each one round of the interleaving)."""
    best = dict(rounds[-1])
    for key, field in (("simulate", "seconds"), ("simulate_into", "seconds"), ("specialized_kernel", "seconds"),
                       ("step", "ns_per_call"),
                       ("law", "ns_per_call"),
                       ("observer_derivative", "ns_per_call"), ("plant_dynamics", "ns_per_call"),
                       ("two_sine_signals", "ns_per_call")):
        vals = [r[key][field] for r in rounds if r.get(key, {}).get(field) is not None]
        if vals:
            best[key] = {**rounds[-1][key], field: min(vals)}
    for key in ("simulate", "simulate_into", "specialized_kernel"):
        if best.get(key, {}).get("seconds") is not None:
            best[key]["ns_per_step"] = 1e9 * best[key]["seconds"] / best["steps"]
    best["rounds"] = len(rounds)
    return best


def run_cpp(exe, design, args):
    r = subprocess.run([str(exe), "--design", str(design), *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"bench_loop failed: {r.stderr.strip()}")
    return json.loads(r.stdout)


# ---- formatting ----------------------------------------------------------------------------------------
def fnum(x, digits=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if x == 0:
        return "0"
    mag = math.floor(math.log10(abs(x)))
    if mag >= digits + 2 or mag < -3:
        return f"{x:.{digits - 1}e}"
    return f"{x:,.{max(0, digits - 1 - mag)}f}"


def fratio(x):
    return "n/a" if x is None else (f"{x:.2f}x" if x < 10 else f"{x:,.0f}x")


def render(title, header, rows, notes, markdown):
    out = []
    if markdown:
        cell = lambda c: str(c).replace("|", "\\|")  # noqa: E731
        out += [f"**{title}**", "", "| " + " | ".join(map(cell, header)) + " |",
                "|" + "|".join("---" for _ in header) + "|"]
        out += ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
        out += [""] + [f"- {n}" for n in notes]
    else:
        widths = [max(len(str(c)) for c in col) for col in zip(header, *rows)]
        line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths))  # noqa: E731
        out += [title, "-" * len(title), line(header), line(["-" * w for w in widths])]
        out += [line(r) for r in rows]
        out += [f"  * {n}" for n in notes]
    return "\n".join(out) + "\n"


# ---- the run ---------------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (< 60 s): fewer repeats and settings")
    ap.add_argument("--markdown", action="store_true", help="print the tables in Markdown too")
    ap.add_argument("--no-cpp", action="store_true", help="skip the raw C++ benchmark")
    ap.add_argument("--native", action="store_true", help="build the C++ benchmark with -march=native")
    ap.add_argument("--output", type=Path, default=HERE / "results" / "latest.json")
    ap.add_argument("--from-json", type=Path, metavar="PATH",
                    help="only print the tables of an earlier run's JSON (e.g. bench/results/latest.json)")
    args = ap.parse_args(argv)
    if args.from_json:
        data = json.loads(args.from_json.read_text())
        if data.get("status") != "ok":
            print(f"{args.from_json}: that run did not finish: {data.get('error')}", file=sys.stderr)
            return 1
        print(tables(data, args.markdown))
        return 0

    quick = args.quick
    timer = Timer(min_time=0.05 if quick else 0.2, repeat=3 if quick else 5, budget=2.0 if quick else 8.0)
    t_start = time.perf_counter()
    say = lambda *a: print(*a, file=sys.stderr, flush=True)  # noqa: E731  progress on stderr
    data = {"machine": machine_info(), "mode": "quick" if quick else "full",
            "settings": {"t_final": T_FINAL, "dt": DT, "grid": GRID, "metric_t0": METRIC_T0,
                         "rel_tol": REL_TOL, "abs_tol": ABS_TOL, "final_tol": FINAL_TOL,
                         "equal_dt_tol": EQUAL_DT_TOL}}
    notes = {"a": [], "b": [], "c": []}

    p = loops.Problem()
    b = Bench(p)
    # the benchmark's controller is the package's paper controller, number for number
    paper = pr.paper_controller("pi")
    require(all(np.array_equal(x, y) for x, y in zip(paper.observer_gains, b.ctrl.observer_gains))
            and all(np.array_equal(x, y) for x, y in zip(paper.feedback_gains, b.ctrl.feedback_gains))
            and np.array_equal(paper.reference, b.ctrl.reference),
            "the benchmark's gains differ from pi_robust.paper_controller()")
    data["design"] = b.ctrl.describe()

    try:
        # ---- reference: pi_robust at dt = 1e-4 ---------------------------------------------------
        say("pi_robust reference ...")
        res = b.pi_robust()
        t_ref, X_ref = b.joint(res)
        ex = pr.paper_example("pi", dt=DT, record_every=round(GRID / DT))
        require(np.array_equal(ex.x, res.x) and np.array_equal(ex.z, res.z),
                "pi_robust.paper_example differs from pi_robust.simulate with the same design")
        ref = {"reference": p.reference, "metrics": metrics(t_ref, X_ref, p.reference), "final": X_ref[:, -1]}
        fine_t, fine_X = b.joint(b.pi_robust(dt=DT / 4))
        conv = same_answer(fine_t, fine_X, ref)[1]
        require(max(conv["metric_rel_diff"]) < 1e-6, f"pi_robust at dt = 1e-4 is not converged: {conv}")
        data["reference"] = {"metrics": ref["metrics"], "final_state": X_ref[:, -1].tolist(),
                             "vs_dt_2.5e-5": conv}

        # ---- (a) same step size ------------------------------------------------------------------
        steps = round(T_FINAL / DT)
        say("(a) numba (compiling) ...")
        try:
            t0 = time.perf_counter()
            b.numba_compile()
            compile_s = time.perf_counter() - t0
        except ImportError as exc:
            compile_s = None
            notes["a"].append(f"numba skipped: {exc}")
        cpp_exe, cpp_why, design_file = None, None, None
        if args.no_cpp:
            cpp_why = "--no-cpp"
        else:
            say("(a) building the C++ benchmark ...")
            cpp_exe, cpp_why = build_cpp(args.native, say)
        cpp_rounds, extra = [], []
        if cpp_exe is not None:
            design_file = cpp_exe.parent / "design.txt"
            write_design(b, design_file)
            cargs = ["--min-time", str(timer.min_time), "--repeat", "1", "--record-every", str(round(GRID / DT))]
            extra = [lambda: cpp_rounds.append(run_cpp(cpp_exe, design_file, cargs))]
        else:
            notes["a"].append(f"raw C++ benchmark skipped: {cpp_why}")
        say("(a) pi_robust and numba, interleaved ...")
        fns = {"pi_robust": lambda: b.pi_robust(),
               "overhead": lambda: b.pi_robust(t_final=DT, record_every=1),
               "paper_example": lambda: pr.paper_example("pi", dt=DT, record_every=round(GRID / DT))}
        if compile_s is not None:
            fns["numba"] = lambda: b.numba_rk4()
        tm = timer.many(fns, extra)
        s_pr, i_pr, _ = tm["pi_robust"]
        s_ov, i_ov, _ = tm["overhead"]
        s_ex, i_ex, _ = tm["paper_example"]
        a = {"pi_robust": {"ns_per_step": 1e9 * s_pr / steps, **i_pr},
             "pi_robust_overhead_1_step": {"seconds": s_ov, **i_ov},
             "paper_example": {"seconds": s_ex, **i_ex}, "numba": None}
        if compile_s is not None:
            s_nb, i_nb, (t_nb, X_nb) = tm["numba"]
            d = equal_dt_diff(X_nb, X_ref)
            require(d <= EQUAL_DT_TOL, f"numba RK4 disagrees with pi_robust at dt = {DT}: max scaled |dX| = {d:.3e}")
            a["numba"] = {"ns_per_step": 1e9 * s_nb / steps, "compile_s": compile_s, "max_scaled_diff": d, **i_nb}

        say("(a) NumPy RK4 (slow) ...")
        t_np_final = 0.25 if quick else T_FINAL
        np_steps = round(t_np_final / DT)
        s_np, i_np, (t_np, X_np) = timer(lambda: b.numpy_rk4(t_final=t_np_final))
        X_ref_np = X_ref if t_np_final == T_FINAL else b.joint(b.pi_robust(t_final=t_np_final))[1]
        d = equal_dt_diff(X_np, X_ref_np)
        require(d <= EQUAL_DT_TOL, f"NumPy RK4 disagrees with pi_robust at dt = {DT}: max scaled |dX| = {d:.3e}")
        a["numpy"] = {"ns_per_step": 1e9 * s_np / np_steps, "t_final": t_np_final, "max_scaled_diff": d, **i_np}
        if quick:
            notes["a"].append(f"--quick: NumPy RK4 timed and checked over {t_np_final} s only")

        a["cpp"] = None
        if cpp_rounds:
            cpp = best_of_cpp(cpp_rounds)
            X_cpp_final = np.asarray(cpp["final_state"])
            d = float(np.max(np.abs(X_cpp_final - X_ref[:, -1]) / np.maximum(1.0, np.max(np.abs(X_ref), axis=1))))
            require(d <= EQUAL_DT_TOL, f"the raw C++ loop disagrees with pi_robust's Python API: {d:.3e}")
            cpp["max_scaled_final_diff"] = d
            a["cpp"] = cpp
        data["same_step_size"] = a

        # ---- (b) same answer -------------------------------------------------------------------
        say("(b) fixed-step: coarsest dt with the same answer ...")
        b_rows = {}
        ladder = []
        dt_star = None
        for dt in DT_LADDER:
            tt, XX = b.joint(b.pi_robust(dt=dt))
            ok, det = same_answer(tt, XX, ref)
            ladder.append({"dt": dt, "ok": ok, **det})
            if ok:
                dt_star, X_star = dt, XX
                break
        require(dt_star is not None, f"no dt in {DT_LADDER} gives pi_robust the reference answer: {ladder}")
        data["dt_ladder"] = ladder
        steps_star = round(T_FINAL / dt_star)
        fns = {"pi_robust": lambda: b.pi_robust(dt=dt_star)}
        if a.get("numba"):
            fns["numba"] = lambda: b.numba_rk4(dt=dt_star)
        cpp_rounds, extra = [], []
        if a.get("cpp"):
            cargs = ["--min-time", str(timer.min_time), "--repeat", "1", "--only-simulate", "--dt", repr(dt_star),
                     "--record-every", str(round(GRID / dt_star))]
            extra = [lambda: cpp_rounds.append(run_cpp(cpp_exe, design_file, cargs))]
        tm = timer.many(fns, extra)
        s, info, r = tm["pi_robust"]
        b_rows["pi_robust"] = {"setting": f"RK4 dt = {dt_star:g}", "seconds": s, **same_answer(*b.joint(r), ref)[1], **info}
        if cpp_rounds:
            cpp_b = best_of_cpp(cpp_rounds)
            d = float(np.max(np.abs(np.asarray(cpp_b["final_state"]) - X_star[:, -1])
                             / np.maximum(1.0, np.max(np.abs(X_star), axis=1))))
            require(d <= EQUAL_DT_TOL, f"the raw C++ loop disagrees with pi_robust at dt = {dt_star}: {d:.3e}")
            for key, field in (("cpp", "simulate"), ("cpp_into", "simulate_into")):
                b_rows[key] = {"setting": f"RK4 dt = {dt_star:g}", "seconds": cpp_b[field]["seconds"],
                               "metrics": cpp_b["metrics"], "rounds": len(cpp_rounds), "final_plant_abs_diff":
                                   float(np.max(np.abs(np.asarray(cpp_b["final_state"][:6]) - ref["final"][:6])))}
        if a.get("numba"):
            s, info, (tt, XX) = tm["numba"]
            d = equal_dt_diff(XX, X_star)
            require(d <= EQUAL_DT_TOL, f"numba RK4 disagrees with pi_robust at dt = {dt_star}: {d:.3e}")
            b_rows["numba"] = {"setting": f"RK4 dt = {dt_star:g}", "seconds": s, **same_answer(tt, XX, ref)[1], **info}
        say(f"(b) NumPy RK4 at dt = {dt_star:g} ...")
        s, info, (tt, XX) = timer(lambda: b.numpy_rk4(dt=dt_star))
        d = equal_dt_diff(XX, X_star)
        require(d <= EQUAL_DT_TOL, f"NumPy RK4 disagrees with pi_robust at dt = {dt_star}: {d:.3e}")
        b_rows["numpy"] = {"setting": f"RK4 dt = {dt_star:g}", "seconds": s, **same_answer(tt, XX, ref)[1], **info}

        def adaptive(kind, fn, methods, default_label):
            """The default settings, then per method the loosest tolerance of TOL_LADDER that gives
            the same answer; returns the rows (default, fastest passing)."""
            tried = []

            def attempt(method, tol, label):
                say(f"(b) {kind} {label} ...")
                # probe a tenth of the run to estimate the cost; very slow settings run shorter
                t0 = time.perf_counter()
                fn(method, tol, T_FINAL / 10)
                est = 10 * (time.perf_counter() - t0)
                if est > LONG_RUN:
                    t_short = max(GRID, round(T_FINAL * LONG_RUN / 2 / est / GRID) * GRID)
                    s, info, (tt, XX) = timer(lambda: fn(method, tol, t_short))
                    X_s = b.joint(b.pi_robust(t_final=t_short))[1]
                    dfin = float(np.max(np.abs(XX[:6, -1] - X_s[:6, -1])))
                    row = {"kind": kind, "setting": label, "method": method, "tol": tol,
                           "seconds": s * T_FINAL / t_short, "extrapolated_from_t_final": t_short,
                           "final_plant_abs_diff": dfin, "ok": None, "metrics": None, **info}
                else:
                    s, info, (tt, XX) = timer(lambda: fn(method, tol, T_FINAL))
                    ok, det = same_answer(tt, XX, ref)
                    row = {"kind": kind, "setting": label, "method": method, "tol": tol, "seconds": s, "ok": ok,
                           **det, **info}
                tried.append(row)
                return row

            default = attempt(None, None, default_label)
            passing = [default] if default["ok"] else []
            for method in methods:
                for tol in TOL_LADDER:
                    if method == "RK45" and tol == TOL_LADDER[0]:
                        row = default  # scipy's defaults are RK45 at rtol=1e-3, atol=1e-6
                    else:
                        row = attempt(method, tol, f"{method} rtol={tol[0]:g} atol={tol[1]:g}")
                    if row["ok"]:
                        passing.append(row)
                        break
                    if row["ok"] is None or row["seconds"] > 20:
                        break  # tighter will only be slower
            if not passing:  # settings too slow to run in full count, flagged as unchecked
                passing = [r for r in tried if r["ok"] is None]
            require(passing, f"no setting of {kind} gives the reference answer: "
                             + "; ".join(f"{r['setting']}: {r.get('metric_rel_diff')}, "
                                         f"{r.get('final_plant_abs_diff')}" for r in tried))
            return default, min(passing, key=lambda r: r["seconds"]), tried

        ivp_methods = ("RK45", "Radau") if quick else ("RK45", "DOP853", "LSODA", "Radau", "BDF")
        ivp_default, ivp_best, ivp_tried = adaptive(
            "solve_ivp", lambda m, tol, tf: b.solve_ivp(m or "RK45", tol, tf), ivp_methods,
            "RK45 (defaults: rtol=1e-3, atol=1e-6)")
        b_rows["solve_ivp_default"], b_rows["solve_ivp_best"] = ivp_default, ivp_best
        ct_default = ct_best = None
        try:
            import control  # noqa: F401

            ct_methods = ("RK45", "Radau") if quick else ("RK45", "LSODA", "Radau")
            ct_default, ct_best, ct_tried = adaptive(
                "python-control", lambda m, tol, tf: b.control(m, tol, tf), ct_methods,
                "RK45 (defaults: rtol=1e-3, atol=1e-6)")
            b_rows["control_default"], b_rows["control_best"] = ct_default, ct_best
        except ImportError as exc:
            ct_tried = []
            notes["b"].append(f"python-control skipped: {exc}")
        data["same_answer"] = b_rows
        data["adaptive_tried"] = ivp_tried + ct_tried

        # ---- (c) scaling -------------------------------------------------------------------------
        say("(c) scaling ...")
        c_t = []
        for tf in (0.5, 1.0, 2.0, 4.0):
            fns = {"pi_robust": lambda: b.pi_robust(t_final=tf)}
            if a.get("numba"):
                fns["numba"] = lambda: b.numba_rk4(t_final=tf)
            tm = timer.many(fns)
            c_t.append({"t_final": tf, "pi_robust_s": tm["pi_robust"][0],
                        "numba_s": tm["numba"][0] if "numba" in tm else None})
        c_n = []
        for n in ((1, 10) if quick else (1, 10, 100)):
            tm = timer.many({"simulate": lambda: [b.pi_robust() for _ in range(n)],
                             "paper_example": lambda: [pr.paper_example("pi", dt=DT, record_every=round(GRID / DT))
                                                       for _ in range(n)]})
            s1, s2 = tm["simulate"][0], tm["paper_example"][0]
            c_n.append({"runs": n, "simulate_s": s1, "paper_example_s": s2})
        # (c3) the batch API: the same scenarios on 1 and on 2 C++ threads, interleaved, at the
        # default lane width (bench/batch.py times the widths against each other)
        say("(c3) batch on 1 and 2 threads ...")
        rng = np.random.default_rng(4)
        n_batch = 8 if quick else 32
        scenarios = [pr.Scenario(pr.ThreeMassChain(m=0.5 * f), b.ctrl, disturbance=b.dist)
                     for f in rng.uniform(0.9, 1.1, n_batch)]
        batch = {f"threads={k}": (lambda k=k: pr.simulate_batch(scenarios, t_final=T_FINAL, dt=DT, threads=k,
                                                                progress=False)) for k in (1, 2)}
        tm = timer.many(batch, number=1, repeat=5 if quick else 15)
        one, two = tm["threads=1"], tm["threads=2"]
        for name in one[2].table:
            c1, c2 = np.asarray(one[2].table[name]), np.asarray(two[2].table[name])
            same = np.array_equal(c1, c2, equal_nan=True) if c1.dtype.kind == "f" else c1.tolist() == c2.tolist()
            require(same, f"simulate_batch: column {name!r} differs between 1 and 2 threads")
        data["scaling"] = {"t_final": c_t, "runs": c_n,
                           "batch": {"runs": n_batch, "one_thread_s": one[0], "two_threads_s": two[0],
                                     "lanes": int(pr.batch.default_lane_width()),
                                     "cpu_count": os.cpu_count(), "timing": {"1": one[1], "2": two[1]}}}
    except Disagreement as exc:
        data["status"] = "disagreement"
        data["error"] = str(exc)
        _write(args.output, data)
        print(f"\nABORTED: an implementation disagrees with pi_robust, so no timing is reported.\n  {exc}\n"
              f"(details in {args.output})", file=sys.stderr)
        return 1

    data["status"] = "ok"
    data["wall_time_s"] = time.perf_counter() - t_start
    try:
        data["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        data["machine"]["load_average_at_end"] = None

    data["notes"] = notes
    data["table_markdown"] = tables(data, True)
    _write(args.output, data)
    print(tables(data, False))
    if args.markdown:
        print("\n===== Markdown =====\n")
        print(tables(data, True))
    print(f"(results written to {args.output})", file=sys.stderr)
    return 0


# ---- the tables (module level) --------------------------------------------------------------------------------
def tables(data, md):
    """The report tables (plain text, or Markdown with md=True) from the collected data alone."""
    a, b_rows = data["same_step_size"], data["same_answer"]
    notes = data.get("notes") or {"a": [], "b": [], "c": []}
    ref, conv = data["reference"], data["reference"]["vs_dt_2.5e-5"]
    steps = round(T_FINAL / DT)
    m = data["machine"]
    nl = "\n- " if md else "\n"
    out = [("- " if md else "") + f"pi_robust benchmark, {m['date']} ({data['mode']} run, {data['wall_time_s']:.0f} s)"
           + nl + f"machine: {m['platform']}; CPU: {m['cpu']} ({m['logical_cpus']} logical CPUs); Python {m['python']}"
           + nl + f"versions: pi_robust {m['pi_robust']} (checkout {m['git']}), numpy {m['numpy']}, scipy {m['scipy']}, "
           f"numba {m['numba']}, control {m['control']}"
           + (f"; C++: {a['cpp']['compiler']}, {a['cpp']['flags']}" if a.get("cpp") else "")
           + nl + f"load average (1, 5, 15 min) at start {m['load_average_at_start']}, at end "
           f"{m['load_average_at_end']}" + ("  <- the machine was busy: timings are noisy"
                                           if busy(m) else "") + "\n"]
    base = a["pi_robust"]["ns_per_step"]
    rows = [["pi_robust (Python API: pr.simulate)", fnum(base), "1.00x", "reference"]]
    if a.get("cpp"):
        c = a["cpp"]
        rows.append(["pi_robust raw C++ simulate (no Python)", fnum(c["simulate"]["ns_per_step"]),
                     fratio(c["simulate"]["ns_per_step"] / base), f"final state {c['max_scaled_final_diff']:.0e}"])
        if c.get("simulate_into"):
            rows.append(["pi_robust raw C++ simulate_into (log reused)", fnum(c["simulate_into"]["ns_per_step"]),
                         fratio(c["simulate_into"]["ns_per_step"] / base), "equal to simulate's log"])
    if a.get("cpp"):
        c = a["cpp"]
        rows.append(["raw C++ IoLinearizingController::step() alone (sampled: 1 sample)",
                     fnum(c["step"]["ns_per_call"]) + " per call", fratio(c["step"]["ns_per_call"] / base),
                     "replays a sampled run exactly"])
    if a.get("numba"):
        rows.append(["numba @njit RK4", fnum(a["numba"]["ns_per_step"]), fratio(a["numba"]["ns_per_step"] / base),
                     f"max diff {a['numba']['max_scaled_diff']:.0e}"])
    if (a.get("cpp") or {}).get("specialized_kernel"):
        k = a["cpp"]["specialized_kernel"]
        rows.append(["hand-specialized C++ kernel (numba's kernel in C++)", fnum(k["ns_per_step"]),
                     fratio(k["ns_per_step"] / base), f"final state {k['final_state_diff']:.0e}"])
    rows.append(["NumPy RK4", fnum(a["numpy"]["ns_per_step"]), fratio(a["numpy"]["ns_per_step"] / base),
                 f"max diff {a['numpy']['max_scaled_diff']:.0e}"])
    na = [f"dt = {DT:g} s, {T_FINAL:g} s simulated ({steps} RK4 steps, states logged every {GRID:g} s); "
          "ns per RK4 step = best whole-call time / steps; x = times slower than pi_robust (< 1: faster)",
          f"check: max over logged states of |X - X_pi_robust| / max(1, max|X_pi_robust|) (must be <= {EQUAL_DT_TOL:g})",
          f"pi_robust per-call Python overhead (1-step call): {fnum(1e6 * a['pi_robust_overhead_1_step']['seconds'])} us"
          f" = {100 * a['pi_robust_overhead_1_step']['seconds'] / (base * steps * 1e-9):.1f} % of a 2 s run; "
          f"pr.paper_example (builds the controller too): {fnum(1e3 * a['paper_example']['seconds'])} ms per call"]
    if a.get("numba"):
        na.append(f"numba compile time (first call, excluded above): {a['numba']['compile_s']:.2f} s")
    if (a.get("cpp") or {}).get("specialized_kernel"):
        na.append("hand-specialized C++ kernel: bench/loops.py's numba kernel written in plain C++ "
                  "(bench/cpp/bench_loop.cpp: f shared by plant and law, Gamma's two divisions written out, no "
                  "guards, sines at every stage as numba computes them): the floor of a hand-written loop, not "
                  "a general method")
    if a.get("cpp"):
        c = a["cpp"]
        na.append(f"raw C++ pieces: IoLinearizingController::step() (sampled, one sample: law + exact ZOH "
                  f"observer update) {fnum(c['step']['ns_per_call'])} ns; law() {fnum(c['law']['ns_per_call'])} ns; "
                  f"observer_derivative() {fnum(c['observer_derivative']['ns_per_call'])} ns; plant dynamics "
                  f"{fnum(c['plant_dynamics']['ns_per_call'])} ns; the two sine disturbances "
                  f"{fnum(c['two_sine_signals']['ns_per_call'])} ns")
    out.append(render("(a) Same step size: ns per RK4 step", ["implementation", "ns / step", "x slower than pi_robust", "check"],
                      rows, notes["a"] + na, md))

    ref_s = b_rows["pi_robust"]["seconds"]
    labels = {"pi_robust": "pi_robust (Python API)", "cpp": "pi_robust raw C++",
              "cpp_into": "pi_robust raw C++, log reused (simulate_into)", "numba": "numba @njit RK4",
              "numpy": "NumPy RK4", "solve_ivp_default": "solve_ivp, default settings",
              "solve_ivp_best": "solve_ivp, fastest setting found", "control_default": "python-control, default settings",
              "control_best": "python-control, fastest setting found"}
    rows = []
    for key, r in b_rows.items():
        ok = r.get("ok", True)
        mets = r.get("metrics")
        extra = ""
        if r.get("extrapolated_from_t_final"):
            extra = f" (EXTRAPOLATED from a {r['extrapolated_from_t_final']:g} s run)"
        rows.append([labels[key], r["setting"].replace(" (defaults: rtol=1e-3, atol=1e-6)", " rtol=1e-3 atol=1e-6"),
                     fnum(1e3 * r["seconds"]) + extra, fratio(r["seconds"] / ref_s),
                     "n/a" if mets is None else f"{mets[0]:.5e}", "n/a" if mets is None else f"{mets[1]:.5e}",
                     f"{r['final_plant_abs_diff']:.0e}",
                     "yes" if ok else ("unchecked" if ok is None else "NO")])
    nb = [f"reference answer (pi_robust, dt = {DT:g}): max|x1 - 0.25| = {ref['metrics'][0]:.5e}, "
          f"max|x3 - 0.3| = {ref['metrics'][1]:.5e} over t >= {METRIC_T0:g} s on a {GRID:g} s grid; "
          f"same with dt = {DT / 4:g}: rel. diff {max(conv['metric_rel_diff']):.0e}",
          f"same answer = both metrics within {100 * REL_TOL:g} % or {ABS_TOL:g} and the final plant state within "
          f"{FINAL_TOL:g} (abs); fixed-step: coarsest dt of {list(DT_LADDER)} that passes (dt must divide the "
          f"{GRID:g} s grid, so coarser steps were not tried); adaptive: per method the loosest "
          f"(rtol, atol) of (1e-3, 1e-6) ... (1e-8, 1e-11) that passes, the fastest method shown",
          "wall time per run = best whole call (python-control: input_output_response only, the system is built "
          "once); x = times slower than pi_robust at its same-answer dt"]
    out.append(render("(b) Same answer: wall time to reach the reference tracking metrics",
                      ["implementation", "setting", "ms / run", "x slower than pi_robust", "max|x1-0.25|", "max|x3-0.3|",
                       "|dx(T)|", "same answer"], rows, notes["b"] + nb, md))
    rows = []
    for r in data["adaptive_tried"]:
        rel = r.get("metric_rel_diff")
        rows.append([r["kind"], r["setting"].replace(" (defaults: rtol=1e-3, atol=1e-6)", " rtol=1e-3 atol=1e-6"),
                     fnum(1e3 * r["seconds"]) + (" (extrapolated)" if r.get("extrapolated_from_t_final") else ""),
                     "n/a" if rel is None else f"{max(rel):.0e}", f"{r['final_plant_abs_diff']:.0e}",
                     "yes" if r["ok"] else ("unchecked" if r["ok"] is None else "no")])
    out.append(render("(b2) Every adaptive setting tried for (b)",
                      ["solver", "setting", "ms / run", "max rel. metric diff", "|dx(T)|", "same answer"], rows,
                      ["per method, tolerances are tightened from (1e-3, 1e-6) until the answer is the same; "
                       "a method whose run exceeds 20 s is not tightened further"], md))

    rows = []
    for r in data["scaling"]["t_final"]:
        st = round(r["t_final"] / DT)
        rows.append([f"{r['t_final']:g}", fnum(1e3 * r["pi_robust_s"]), fnum(1e9 * r["pi_robust_s"] / st),
                     fnum(1e3 * r["numba_s"]) if r["numba_s"] else "n/a",
                     fnum(1e9 * r["numba_s"] / st) if r["numba_s"] else "n/a",
                     fratio(r["numba_s"] / r["pi_robust_s"]) if r["numba_s"] else "n/a"])
    out.append(render("(c1) Cost vs simulated time (dt = 1e-4)",
                      ["t_final [s]", "pi_robust ms", "pi_robust ns/step", "numba ms", "numba ns/step",
                       "numba x slower than pi_robust"], rows, [], md))
    rows = [[str(r["runs"]), fnum(1e3 * r["simulate_s"]), fnum(1e3 * r["simulate_s"] / r["runs"]),
             fnum(1e3 * r["paper_example_s"]), fnum(1e3 * r["paper_example_s"] / r["runs"])]
            for r in data["scaling"]["runs"]]
    out.append(render("(c2) Cost vs number of sequential runs (2 s each, dt = 1e-4, Python API)",
                      ["runs", "pr.simulate total ms", "per run ms", "pr.paper_example total ms", "per run ms"],
                      rows, ["pr.simulate reuses one controller object; pr.paper_example builds plant and "
                             "controller on every call"], md))
    bt = data["scaling"].get("batch")
    if bt:
        steps = bt["runs"] * round(T_FINAL / DT)
        rows = [[str(k), str(bt["runs"]), fnum(1e3 * s), fnum(1e9 * s / steps), fratio(bt["one_thread_s"] / s)]
                for k, s in ((1, bt["one_thread_s"]), (2, bt["two_threads_s"]))]
        out.append(render("(c3) pr.simulate_batch: the same runs on 1 and 2 C++ threads",
                          ["threads", "runs", "total ms", "ns per RK4 step", "speed-up"], rows,
                          [f"paper scenario with m perturbed by up to 10 %, 2 s each, dt = 1e-4, metrics only, "
                           f"default lanes (W = {bt.get('lanes', '?')}: runs stepped together in SIMD lanes; "
                           f"bench/batch.py compares the widths); "
                           f"the tables of both thread counts are checked bit-identical; machine: "
                           f"{bt['cpu_count']} logical CPUs"], md))
    return "\n".join(out)


def busy(machine):
    """More than half a core in use by others when the run started or ended."""
    loads = [machine.get("load_average_at_start"), machine.get("load_average_at_end")]
    return any(l is not None and l[0] > 0.5 + 1.0 * (i == 1) for i, l in enumerate(loads))


def _write(path: Path, data):
    path.parent.mkdir(parents=True, exist_ok=True)

    def default(o):
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(type(o).__name__)

    path.write_text(json.dumps(data, indent=1, default=default))


if __name__ == "__main__":
    sys.exit(main())
