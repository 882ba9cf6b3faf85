"""Fault detection with the disturbance frequencies declared (issue 25, item 2).

    python bench/fdi_declared.py [--quick] [--quality Q] [--channels all|d_hat|innovation]
                                 [--kinds threshold,cusum,glr] [--output PATH] [--markdown]

The issue's scenario: the paper's loop sampled at 10 kHz under the paper's disturbances d = (5,
10 sin 5t, 20 sin 10t), plants with m and k drawn uniformly within +-5 %, each detector kind
calibrated on 200 fault-free runs for a 1 % false-alarm rate, with nothing declared and with the
frequencies (5, 10) rad/s declared (``fdi.Detector(ctrl, kind, disturbance_frequencies=...)``,
on the residual channels --channels names). Then, on new plants from the same spread, bias faults
on u1 at t = 1.2 s of several sizes, 40 runs per size: a run counts as detected when the online
monitor's first alarm falls in [1.2, 1.25] s (within 50 ms); and 200 new fault-free runs for the
false-alarm rate. Prints per detector the smallest bias detected within 50 ms in at least 95 % of
the runs and the false alarms; the JSON (every count) goes to bench/results/fdi_declared.json.
--quick: 100 calibration runs, 10 faulty runs per size, 100 new fault-free runs (under a minute).
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import faults as F
from pi_robust import fdi
from pi_robust.batch import Scenario, simulate_batch

HERE = Path(__file__).resolve().parent
TS = 1e-4
D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
FREQUENCIES = (5.0, 10.0)
FAULT_TIME = 1.2
WITHIN = 0.05
T_FINAL = 1.5
SIZES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0)
KIND_OPTIONS = {"threshold": {}, "cusum": {}, "glr": {}}


def spread(rng, n):
    return [pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05)) for _ in range(n)]


def declaration(det_channels, channels):
    if channels == "all":
        return list(FREQUENCIES)
    return {c: list(FREQUENCIES) for c in det_channels if c.startswith(channels)}


def measure(ctrl, kind, declared, quality, calib, healthy, faulty):
    kw = dict(KIND_OPTIONS[kind])
    if declared is not None:
        kw.update(disturbance_frequencies=declared, notch_quality=quality)
    det = fdi.Detector(ctrl, kind, **kw)
    det.calibrate([Scenario(p, ctrl, sample_time=TS, disturbance=D) for p in calib], false_alarm_rate=0.01,
                  t_final=T_FINAL, dt=TS)
    new = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det) for p in healthy],
                         t_final=T_FINAL, dt=TS, settling_time=1.0, progress=False)
    false_alarms = int(np.isfinite(new.table["alarm_time"]).sum())
    found, delays, channels = {}, {}, {}
    for size in SIZES:
        out = simulate_batch([Scenario(p, ctrl, sample_time=TS, disturbance=D, monitor=det,
                                       faults=[F.ActuatorBias("u1", size, FAULT_TIME)]) for p in faulty],
                             t_final=FAULT_TIME + WITHIN + 0.01, dt=TS, settling_time=1.0, progress=False)
        at = out.table["alarm_time"]
        hit = np.isfinite(at) & (at >= FAULT_TIME - 1e-12) & (at <= FAULT_TIME + WITHIN + 1e-12)
        found[size] = int(hit.sum())
        delays[size] = float(np.median(at[hit] - FAULT_TIME)) if hit.any() else None
        names = [out.table["alarm_channel"][i] for i in np.flatnonzero(hit)]
        channels[size] = {n: names.count(n) for n in sorted(set(names))}
    need = 0.95 * len(faulty)
    smallest = next((s for s in SIZES if found[s] >= need), None)
    return {"kind": kind, "declared": declared, "quality": quality if declared is not None else None,
            "false_alarms": false_alarms, "fault_free_runs": len(healthy), "faulty_runs": len(faulty),
            "found": found, "median_delay": delays, "alarm_channels": channels, "smallest": smallest,
            "thresholds": det.thresholds.tolist()}


def table(rows):
    lines = ["| detector | declared | smallest bias on u1 found within 50 ms in >= 95 % | found per size "
             f"({', '.join(f'{s:g}' for s in SIZES)} N) | false alarms |",
             "| --- | --- | --- | --- | --- |"]
    for r in rows:
        dec = "nothing" if r["declared"] is None else f"(5, 10) rad/s, Q = {r['quality']:g}"
        small = "none of these" if r["smallest"] is None else f"{r['smallest']:g} N"
        per = " / ".join(str(r["found"][s]) for s in SIZES) + f" of {r['faulty_runs']}"
        fa = f"{r['false_alarms']} of {r['fault_free_runs']} ({100.0 * r['false_alarms'] / r['fault_free_runs']:.1f} %)"
        lines.append(f"| {r['kind']} | {dec} | {small} | {per} | {fa} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[1].split()))
    parser.add_argument("--quick", action="store_true", help="100 calibration runs, 10 faulty per size, 100 new")
    parser.add_argument("--quality", type=float, default=fdi.NOTCH_QUALITY, help="the notches' Q")
    parser.add_argument("--channels", choices=("all", "d_hat", "innovation"), default="all",
                        help="the residual channels the frequencies are declared on")
    parser.add_argument("--kinds", default="threshold,cusum,glr")
    parser.add_argument("--output", type=Path, default=HERE / "results" / "fdi_declared.json")
    parser.add_argument("--markdown", action="store_true", help="(the table is Markdown in any case)")
    ns = parser.parse_args(argv)
    n_cal, n_faulty, n_new = (100, 10, 100) if ns.quick else (200, 40, 200)
    rng = np.random.default_rng(25)
    calib, faulty, healthy = spread(rng, n_cal), spread(rng, n_faulty), spread(rng, n_new)
    ctrl = pr.paper_controller()
    names = fdi.Detector(ctrl).channel_names
    start, rows = time.time(), []
    for kind in ns.kinds.split(","):
        for declared in (None, declaration(names, ns.channels)):
            rows.append(measure(ctrl, kind, declared, ns.quality, calib, healthy, faulty))
            print(f"{kind}, {'declared' if declared is not None else 'nothing declared'}: smallest "
                  f"{rows[-1]['smallest']}, found {rows[-1]['found']}, false alarms {rows[-1]['false_alarms']}, "
                  f"channels {rows[-1]['alarm_channels']} ({time.time() - start:.0f} s)", file=sys.stderr)
    print(table(rows))
    ns.output.parent.mkdir(parents=True, exist_ok=True)
    ns.output.write_text(json.dumps({"quick": ns.quick, "calibration_runs": n_cal, "channels": ns.channels,
                                     "sizes": SIZES, "rows": rows, "pi_robust": pr.__version__,
                                     "seconds": time.time() - start, "table": table(rows)}, indent=1,
                                    default=str))


if __name__ == "__main__":
    main()
