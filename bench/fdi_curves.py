"""Issue 25, item 4: the fault monitor's figures of merit against fault size, measured.

    python bench/fdi_curves.py [--system paper|dc_motor|both] [--calibration 200] [--faulty 20]
                               [--fault-free 200] [--seed 5] [--out DIR]

For each system, detector kind (threshold, CUSUM, GLR) and baseline (the fault-free population's
mean and spread, or the baseline learned in the run, adapting: fdi.Detector's defaults otherwise,
nothing declared), the detector is calibrated for a 1 % false-alarm rate on --calibration
fault-free runs of plants drawn from the spread, then checked online (in the batch) on
--fault-free new fault-free runs, and offline -- the same arithmetic as online -- on --faulty new
plants per fault family and size:

- the detection probability within the delay the issue asks (100 ms for biases, 200 ms for the
  mass change) and the mean delay of those runs, against the fault size (the curves);
- the isolation: named correctly, named wrongly (stated as certain), reported ambiguous, or not
  named, at each size (``Detector.evaluate(..., isolate=True)``).

Systems: "paper", issue 25's scenario -- the paper's loop sampled at 10 kHz under the paper's
disturbances d = (5, 10 sin 5t, 20 sin 10t), m and k drawn within +-5 %, faults at 1.2 s, runs to
1.8 s (the isolation's window after the alarm): a bias on u1 and the mass m changed from 0.5 kg.
"dc_motor": the field-controlled DC motor of examples/fault_detection.py (load-torque step 0.2 at
0.5 s, J and b within +-5 %, faults at 2.6 s -- its design settles in 2.25 s -- runs to 3.2 s) with
sensor noise (std 0.05 rad/s on w, 0.05 A on i_a; without noise its settled loop is exact to
rounding and any fault, however small, stands out of a spread of nothing): a bias of the field
voltage u and of the speed sensor w. (The paper's scenario is noise-free, as in issue 25.)

--declared 5,10 tells every detector the paper's disturbance frequencies (the population baseline
notches them, the run baseline fits sinusoids at them); the tables also count the runs detected
within 50 ms. Writes (with --out) fdi_curves_<system>[_declared].json and .png, and prints the
tables.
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

KINDS = ("threshold", "cusum", "glr")
BASELINES = ("population", "run")


def paper_case():
    ctrl = pr.paper_controller()

    def plant(rng):
        return pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05))

    onset = 1.2
    return dict(
        name="paper", title="the paper's loop (10 kHz, m and k within +-5 %)", ctrl=ctrl, plant=plant,
        t_final=1.8, dt=1e-4, sample_time=1e-4, onset=onset,
        disturbance=[pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)],
        families={
            "bias on u1 [N]": dict(sizes=[0.01, 0.02, 0.05, 0.1, 0.3, 1.0, 2.0], within=0.1,
                                   make=lambda p, a: F.ActuatorBias("u1", a, onset), expected="ActuatorBias(u1)"),
            "mass m: 0.5 kg + [kg]": dict(sizes=[0.01, 0.02, 0.05, 0.1, 0.2], within=0.2,
                                          make=lambda p, a: F.ParameterChange("m", p.parameters["m"] + a, onset),
                                          expected="ParameterChange(m)"),
        })


def dc_motor_case():
    # the example's motor, design and plant spread (examples/fault_detection.py), its own faults here
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import fault_detection

    example = fault_detection.dc_motor_case()
    ctrl, plant = example["ctrl"], example["plant"]
    onset = 2.6  # after the design's settling time (2.25 s: the 5 rad/s shaper) and the run baseline's warm-up
    return dict(
        name="dc_motor", title="the field-controlled DC motor (10 kHz, J and b within +-5 %)", ctrl=ctrl,
        plant=plant, t_final=3.2, dt=1e-4, sample_time=1e-4, onset=onset, disturbance=[pr.Step(0.2, 0.5)],
        noise=[0.05, 0.05],  # sensor noise, std of w [rad/s] and i_a [A]: without it the settled loop is exact
        families={
            "bias of the field voltage u [V] (1.34 V at the operating point)": dict(
                sizes=[0.02, 0.05, 0.1, 0.2, 0.5, 1.0], within=0.1, make=lambda p, a: F.ActuatorBias("u", a, onset),
                expected="ActuatorBias(u)"),
            "bias of the speed sensor w [rad/s]": dict(sizes=[0.05, 0.1, 0.2, 0.5, 1.0, 2.0], within=0.1,
                                                       make=lambda p, a: F.SensorBias("w", a, onset),
                                                       expected="SensorFault(w)"),
        })


def measure(case, calibration=200, faulty=20, fault_free=200, seed=5, alpha=0.01, declared=None):
    rng = np.random.default_rng(seed)
    ctrl, ts, dt, t_final, onset = case["ctrl"], case["sample_time"], case["dt"], case["t_final"], case["onset"]
    common = dict(disturbance=case["disturbance"], sample_time=ts)
    if case.get("noise"):
        common["measurement_noise"] = case["noise"]
    # every run its own noise (seeds apart between the calibration, the new and the faulty runs)
    cal = [Scenario(case["plant"](rng), ctrl, noise_seed=i, **common) for i in range(calibration)]
    new = [case["plant"](rng) for _ in range(fault_free)]
    plants = [case["plant"](rng) for _ in range(faulty)]
    t0 = time.perf_counter()
    recorded = {fam: {a: [pr.simulate(p, ctrl, t_final=t_final, dt=dt, faults=[spec["make"](p, a)],
                                      noise_seed=10**6 + i, **common)
                          for i, p in enumerate(plants)] for a in spec["sizes"]}
                for fam, spec in case["families"].items()}
    out = {"system": case["name"], "title": case["title"], "calibration_runs": calibration, "faulty_runs": faulty,
           "fault_free_runs": fault_free, "false_alarm_rate": alpha, "onset": onset, "seed": seed,
           "sample_time": ts, "measurement_noise": case.get("noise"),
           "faulty_simulation_s": time.perf_counter() - t0, "declared_frequencies": declared, "detectors": {}}
    for baseline in BASELINES:
        for kind in KINDS:
            t0 = time.perf_counter()
            det = fdi.Detector(ctrl, kind, baseline=baseline, disturbance_frequencies=declared)
            det.calibrate(cal, false_alarm_rate=alpha, t_final=t_final, dt=dt)
            check = simulate_batch([Scenario(p, ctrl, monitor=det, noise_seed=2 * 10**6 + i, **common)
                                    for i, p in enumerate(new)], t_final=t_final, dt=dt,
                                   settling_time=det.settling_time, progress=False)
            row = {"false_alarms": int(np.isfinite(check.table["alarm_time"]).sum()), "families": {}}
            for fam, spec in case["families"].items():
                points = []
                for a in spec["sizes"]:
                    reports = [det.evaluate(r, fault_time=onset, isolate=True) for r in recorded[fam][a]]
                    found = [r for r in reports if r.detected and r.delay is not None and r.delay <= spec["within"]]
                    points.append({
                        "size": a,
                        "detected_within": len(found),
                        "detected_within_50ms": sum(r.delay <= 0.05 for r in found),
                        "alarm_before_onset": sum(r.detected and r.delay is None for r in reports),
                        "mean_delay_ms": 1e3 * float(np.mean([r.delay for r in found])) if found else None,
                        "isolated_correctly": sum(r.fault == spec["expected"] for r in found),
                        "isolated_wrongly": sum(r.fault is not None and r.fault != spec["expected"] for r in found),
                        "ambiguous": sum(r.fault is None and r.isolation is not None and r.isolation.ambiguous
                                         for r in found),
                        "wrong_names": sorted({r.fault for r in found if r.fault not in (None, spec["expected"])}),
                    })
                row["families"][fam] = {"within_s": spec["within"], "expected": spec["expected"], "points": points}
            row["seconds"] = time.perf_counter() - t0
            out["detectors"][f"{kind}, {baseline}"] = row
            print(f"  {case['name']}: {kind}, {baseline} baseline: {row['seconds']:.1f} s", flush=True)
    return out


def print_tables(out):
    n = out["faulty_runs"]
    told = out.get("declared_frequencies")
    print(f"\n{out['system']}: {out['title']}; {out['calibration_runs']} calibration runs for "
          f"{out['false_alarm_rate']:g}, faults at {out['onset']} s in {n} new plants per size; declared "
          f"frequencies: {told or 'none'}")
    for fam in next(iter(out["detectors"].values()))["families"]:
        row0 = next(iter(out["detectors"].values()))["families"][fam]
        sizes = [p["size"] for p in row0["points"]]
        print(f"\n{fam}, detected within {1e3 * row0['within_s']:.0f} ms of {n} (mean delay ms; within 50 ms) "
              f"[named correctly / wrongly / ambiguous]")
        print("| detector, baseline | false alarms / " + str(out["fault_free_runs"]) + " | "
              + " | ".join(f"{a:g}" for a in sizes) + " |")
        print("| --- " * (2 + len(sizes)) + "|")
        for name, row in out["detectors"].items():
            cells = []
            for p in row["families"][fam]["points"]:
                d = "-" if p["mean_delay_ms"] is None else f"{p['mean_delay_ms']:.1f}"
                cells.append(f"{p['detected_within']} ({d}; {p['detected_within_50ms']}) [{p['isolated_correctly']}/"
                             f"{p['isolated_wrongly']}/{p['ambiguous']}]")
            print(f"| {name} | {row['false_alarms']} | " + " | ".join(cells) + " |")


def figure(out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fams = list(next(iter(out["detectors"].values()))["families"])
    fig, axes = plt.subplots(2, len(fams), figsize=(5.2 * len(fams), 7.0), squeeze=False, sharex="col")
    floor = 0.5e3 * out.get("sample_time", 1e-4)  # an alarm at the onset sample drawn at half a sample
    n = out["faulty_runs"]
    for j, fam in enumerate(fams):
        for i, (name, row) in enumerate(out["detectors"].items()):
            pts = row["families"][fam]["points"]
            sizes = [p["size"] for p in pts]
            style = dict(color=f"C{i % 3}", ls="-" if name.endswith("run") else "--", marker="o", ms=3.5, lw=1.2,
                         label=f"{name} ({row['false_alarms']} false alarms in {out['fault_free_runs']})")
            axes[0, j].semilogx(sizes, [p["detected_within"] / n for p in pts], **style)
            axes[1, j].loglog(sizes, [np.nan if p["mean_delay_ms"] is None else max(p["mean_delay_ms"], floor)
                                      for p in pts], **style)
        within = next(iter(out["detectors"].values()))["families"][fam]["within_s"]
        axes[0, j].set_title(f"{fam}", fontsize=9)
        axes[0, j].set_ylabel(f"detected within {1e3 * within:.0f} ms")
        axes[0, j].axhline(0.95, color="0.5", lw=0.8, ls=":")
        axes[0, j].set_ylim(-0.03, 1.03)
        axes[1, j].set_ylabel("mean delay of those [ms]\n(half a sample: at the onset sample)", fontsize=8)
        axes[1, j].set_xlabel("fault size")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3, which="both")
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=7, frameon=False)
    told = out.get("declared_frequencies")
    fig.suptitle(f"{out['title']}: {out['calibration_runs']} calibration runs, false-alarm rate "
                 f"{out['false_alarm_rate']:g}, {n} faulty runs per size\n"
                 f"declared disturbance frequencies: {told or 'none'}; solid: the baseline learned in the run, "
                 "dashed: the fault-free population's", fontsize=8.5)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--system", choices=["paper", "dc_motor", "both"], default="both")
    parser.add_argument("--calibration", type=int, default=200)
    parser.add_argument("--faulty", type=int, default=20)
    parser.add_argument("--fault-free", type=int, default=200)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--declared", type=str, default="",
                        help="disturbance frequencies [rad/s] the detectors are told, comma-separated "
                             "(the paper's: 5,10)")
    ns = parser.parse_args(argv)
    for name in (["paper", "dc_motor"] if ns.system == "both" else [ns.system]):
        case = paper_case() if name == "paper" else dc_motor_case()
        declared = [float(w) for w in ns.declared.split(",") if w.strip()] or None
        out = measure(case, ns.calibration, ns.faulty, ns.fault_free, ns.seed, declared=declared)
        print_tables(out)
        if ns.out is not None:
            ns.out.mkdir(parents=True, exist_ok=True)
            stem = f"fdi_curves_{name}" + ("_declared" if declared else "")
            (ns.out / f"{stem}.json").write_text(json.dumps(out, indent=1))
            print("wrote", figure(out, ns.out / f"{stem}.png"))


if __name__ == "__main__":
    main()
