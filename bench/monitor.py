"""The fault monitor's cost (issue 13): IoLinearizingController::step with and without the
monitor, in C++ (bench/cpp/bench_monitor.cpp), for each detector.

    python bench/monitor.py [--quick] [--native]

Calibrates one detector of each kind on fault-free runs of the paper's loop sampled at 10 kHz,
writes a design file per detector (and one without a monitor) with export_design, builds
bench_monitor with CMake into build/bench-cpp (as bench/run.py does) and runs it: step() over the
same recorded measurement sequence for every design, interleaved in rounds, the best round kept.
Prints ns per step and the ratio to the unmonitored step; the JSON goes to
bench/results/monitor.json.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import fdi

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
from run import cmeel_prefixes, machine_info  # noqa: E402

TS = 1e-4
D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
DETECTORS = {"threshold": {}, "cusum": {"drift": 3.0}, "glr (W = 32)": {"window": 32}, "glr (W = 128)": {"window": 128}}


def build(native: bool) -> Path:
    cmake = shutil.which("cmake")
    if cmake is None:
        raise SystemExit("bench/monitor.py: cmake not found")
    out = REPO / "build" / ("bench-cpp-native" if native else "bench-cpp")
    cfg = [cmake, "-S", str(HERE / "cpp"), "-B", str(out), "-DCMAKE_BUILD_TYPE=Release",
           f"-DPI_ROBUST_BENCH_NATIVE={'ON' if native else 'OFF'}"]
    if cmeel_prefixes():
        cfg.append("-DCMAKE_PREFIX_PATH=" + ";".join(cmeel_prefixes()))
    for cmd in (cfg, [cmake, "--build", str(out), "--target", "bench_monitor", "-j", str(os.cpu_count() or 1)]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise SystemExit("bench/monitor.py: " + " ".join(cmd[:3]) + " failed:\n" + (r.stdout + r.stderr)[-2000:])
    return out / "bench_monitor"


def main(argv=None):
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--quick", action="store_true", help="fewer calibration runs and rounds")
    parser.add_argument("--native", action="store_true", help="build with -march=native")
    ns = parser.parse_args(argv)
    ctrl = pr.paper_controller()
    rng = np.random.default_rng(0)
    n = 20 if ns.quick else 100
    runs = [pr.simulate(pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05)), ctrl,
                        t_final=1.5, dt=TS, sample_time=TS, disturbance=D) for _ in range(n)]
    folder = REPO / "build" / "bench-monitor"
    folder.mkdir(parents=True, exist_ok=True)
    files = [ctrl.export_design(folder / "none.txt", TS)]
    for label, options in DETECTORS.items():
        kind = label.split()[0]
        det = fdi.Detector(ctrl, kind, **options).calibrate(runs, false_alarm_rate=0.05)
        files.append(ctrl.export_design(folder / f"{kind}_{options.get('window', '')}.txt", TS, monitor=det))
    exe = build(ns.native)
    t0 = time.perf_counter()
    # design files named relative to the checkout (the results name no path of this machine)
    r = subprocess.run([str(exe), *(str(Path(f).relative_to(REPO)) for f in files), "--samples", "20000", "--rounds",
                        "3" if ns.quick else "9"], capture_output=True, text=True, cwd=REPO)
    if r.returncode != 0:
        raise SystemExit(f"bench_monitor failed: {r.stderr}")
    data = json.loads(r.stdout)
    base = data["runs"][0]["ns_per_step"]
    labels = ["no monitor", *DETECTORS]
    print(f"IoLinearizingController::step of the paper's controller, 10 kHz design, {data['samples']} samples, "
          f"best of {data['rounds']} interleaved rounds ({'-march=native' if ns.native else '-O3'})")
    print(f"  {'monitor':16s} {'ns/step':>9s} {'ratio':>7s} {'extra ns':>9s}")
    for label, row in zip(labels, data["runs"]):
        print(f"  {label:16s} {row['ns_per_step']:9.1f} {row['ns_per_step'] / base:7.2f} "
              f"{row['ns_per_step'] - base:9.1f}")
    out = {"machine": machine_info(), "labels": labels, **data, "wall_s": time.perf_counter() - t0,
           "load_average": os.getloadavg()}
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "monitor.json").write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
