"""Fault detection and isolation from the PI-observers' estimates (the paper's outlook, section 5).

The paper's three-mass chain, sampled at 10 kHz under the paper's disturbances: a 30 % loss of
effectiveness on u2, a 20 % stiffness loss and a 1 mm bias of the x3 sensor, each at t = 1 s.
Three detectors (threshold, CUSUM, GLR) are calibrated on fault-free runs with m and k spread
+-5 % for a false-alarm rate of 1 %, then checked on as many new fault-free runs, and on faulty
runs of the same spread (detection delay, isolation). `--system dc_motor` does the same for the
field-controlled DC motor (a 20 % loss of effectiveness of the field voltage, a 2 rad/s bias of
the speed sensor, at t = 1.5 s, under a load-torque step at 0.5 s).

Run: python examples/fault_detection.py [--out DIR] [--runs N] [--faulty N] [--system paper|dc_motor]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

import pi_robust as pr
from pi_robust import faults as F
from pi_robust import fdi
from pi_robust.batch import Scenario, simulate_batch

DETECTORS = {"threshold": {}, "cusum": {"drift": 3.0}, "glr": {"window": 32}}


def paper_case():
    ctrl = pr.paper_controller()

    def plant(rng):
        return pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05))

    return dict(
        name="three_mass_chain", ctrl=ctrl, plant=plant, t_final=2.0, dt=1e-4, sample_time=1e-4, settling=0.5,
        disturbance=[pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)], fault_time=1.0,
        faults={"30 % loss of effectiveness on u2": (lambda p: F.ActuatorGain("u2", 0.7, 1.0), "ActuatorGain(u2)"),
                "20 % stiffness loss": (lambda p: F.ParameterChange("k", 0.8 * p.parameters["k"], 1.0),
                                        "ParameterChange(k)"),
                "1 mm bias of the x3 sensor": (lambda p: F.SensorBias("x3", 1e-3, 1.0), "SensorFault(x3)")})


def dc_motor_case():
    from pi_robust import systems

    model = systems.field_controlled_dc_motor().compile(measured_states=["i_a"])
    y0 = float(model.output(model.default_state)[0])
    ctrl = pr.IoLinearizingController(model, [(-20.0, -20.0)], observer_bandwidth=200.0, reference=(y0 + 5.0,),
                                      reference_shaper=5.0)

    def plant(rng):
        return model.with_parameters(J=0.02 * rng.uniform(0.95, 1.05), b=0.01 * rng.uniform(0.95, 1.05))

    return dict(
        name="dc_motor", ctrl=ctrl, plant=plant, t_final=3.0, dt=1e-4, sample_time=1e-4, settling=1.0,
        disturbance=[pr.Step(0.2, 0.5)], fault_time=1.5,
        faults={"20 % loss of effectiveness of the field voltage": (lambda p: F.ActuatorGain("u", 0.8, 1.5),
                                                                     "ActuatorGain(u)"),
                "2 rad/s bias of the speed sensor": (lambda p: F.SensorBias("w", 2.0, 1.5), "SensorFault(w)")})


def study(case, runs=200, faulty=20, seed=0, alpha=0.01):
    """Calibrate, check the false-alarm rate on new runs, detect and isolate the faults."""
    rng = np.random.default_rng(seed)
    ctrl, ts, dt, t_final = case["ctrl"], case["sample_time"], case["dt"], case["t_final"]
    common = dict(disturbance=case["disturbance"], sample_time=ts)
    calibration = [Scenario(case["plant"](rng), ctrl, **common) for _ in range(runs)]
    holdout = [case["plant"](rng) for _ in range(runs)]
    faulty_plants = [case["plant"](rng) for _ in range(faulty)]
    out = {"system": case["name"], "runs": runs, "faulty_runs_per_fault": faulty, "sample_time": ts,
           "false_alarm_rate": alpha, "detectors": {}}
    # the faulty runs, recorded once (evaluated offline by every detector: the same arithmetic as online)
    t0 = time.perf_counter()
    recorded = {label: [pr.simulate(p, ctrl, t_final=t_final, dt=dt, faults=[make(p)], **common)
                        for p in faulty_plants] for label, (make, _) in case["faults"].items()}
    out["faulty_simulation_s"] = time.perf_counter() - t0
    detectors = {}
    for kind, options in DETECTORS.items():
        t0 = time.perf_counter()
        det = fdi.Detector(ctrl, kind, settling_time=case["settling"], **options)
        det.calibrate(calibration, false_alarm_rate=alpha, t_final=t_final, dt=dt)
        cal_s = time.perf_counter() - t0
        # new fault-free runs with the calibrated monitor online, in the batch
        check = simulate_batch([Scenario(p, ctrl, monitor=det, **common) for p in holdout], t_final=t_final, dt=dt,
                               settling_time=case["settling"], progress=False)
        false_alarms = int(np.isfinite(check.table["alarm_time"]).sum())
        row = {"options": options, "calibration_s": cal_s, "thresholds": det.thresholds.tolist(),
               "false_alarms_new_runs": false_alarms, "false_alarm_fraction_new_runs": false_alarms / runs,
               "faults": {}}
        for label, (_, expected) in case["faults"].items():
            reports = [det.evaluate(r, fault_time=case["fault_time"], isolate=True) for r in recorded[label]]
            delays = [r.delay for r in reports if r.detected and r.delay is not None]
            early = sum(r.detected and r.delay is None for r in reports)
            # the structural-health question for a parameter fault: which parameter changed
            params = [det.evaluate(r, fault_time=case["fault_time"], isolate=True, candidates=["ParameterChange"])
                      for r in recorded[label]] if expected.startswith("ParameterChange") else []
            row["faults"][label] = {
                "expected": expected,
                "detected": sum(r.detected for r in reports),
                "alarm_before_fault": early,
                "mean_delay_ms": 1e3 * float(np.mean(delays)) if delays else None,
                "max_delay_ms": 1e3 * float(np.max(delays)) if delays else None,
                "isolated_correctly": sum(r.fault == expected for r in reports),
                "isolated_as": sorted({str(r.fault) for r in reports}),
                "ambiguous_between": sorted({" / ".join(sorted(r.isolation.tied)) for r in reports
                                             if r.fault is None and r.isolation and r.isolation.ambiguous}),
                "parameter_isolated_correctly": sum(r.fault == expected for r in params) if params else None,
                "first_channel": sorted({str(r.residual) for r in reports}),
            }
        out["detectors"][kind] = row
        detectors[kind] = det
    return out, detectors, recorded


def print_table(out):
    print(f"{out['system']}: {out['runs']} fault-free calibration runs, false-alarm rate {out['false_alarm_rate']}, "
          f"sampled at "
          f"{out['sample_time']:g} s; {out['faulty_runs_per_fault']} faulty runs per fault")
    for kind, row in out["detectors"].items():
        print(f"  {kind}: false alarms on {out['runs']} new fault-free runs: {row['false_alarms_new_runs']}")
        for label, f in row["faults"].items():
            delay = "-" if f["mean_delay_ms"] is None else f"{f['mean_delay_ms']:.1f} ms (max {f['max_delay_ms']:.1f})"
            n = out["faulty_runs_per_fault"]
            extra = "" if f["parameter_isolated_correctly"] is None else \
                f"; among parameters {f['parameter_isolated_correctly']}/{n}"
            tie = f" (ambiguous: {', '.join(f['ambiguous_between'])})" if f["ambiguous_between"] else ""
            print(f"    {label:48s} detected {f['detected']:3d}/{n}, delay {delay}, "
                  f"isolated {f['isolated_correctly']}/{n} as {f['expected']}{extra}{tie}")


def figure(detector, recorded, case, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(recorded)
    fig, axes = plt.subplots(len(labels), 1, figsize=(8.0, 2.6 * len(labels)), sharex=True, squeeze=False)
    for ax, label in zip(axes[:, 0], labels):
        res = recorded[label][0]
        t, s = detector.statistics(res)
        report = detector.evaluate(res, fault_time=case["fault_time"], isolate=True)
        ratio = s / detector.thresholds[:, None]
        for c, name in enumerate(detector.channel_names):
            if np.isfinite(detector.thresholds[c]):
                ax.semilogy(t, np.maximum(ratio[c], 1e-4), lw=0.9, label=name)
        ax.axhline(1.0, color="k", lw=0.8, ls="--", label="threshold")
        ax.axvline(case["fault_time"], color="0.5", lw=0.8, label="fault onset")
        if report.detected:
            ax.axvline(report.detection_time, color="C3", lw=1.2, label="alarm")
            what = report.fault or ("not isolated: " + " / ".join(report.isolation.tied))
            when = "before the fault" if report.delay is None else f"+{1e3 * report.delay:.1f} ms"
            ax.text(report.detection_time, 3.0, f"  alarm {when}: {what}", color="C3", fontsize=8)
        ax.set_ylim(1e-3, 1e2)
        ax.set_ylabel("statistic / threshold")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper left")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{case['name']}: {detector.kind} detector on the residuals of the PI-observers", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--out", type=Path, default=None, help="write fdi_<system>.png and fdi_<system>.json there")
    parser.add_argument("--runs", type=int, default=200, help="fault-free calibration runs (and as many new ones)")
    parser.add_argument("--faulty", type=int, default=20, help="faulty runs per fault")
    parser.add_argument("--system", choices=["paper", "dc_motor"], default="paper")
    parser.add_argument("--false-alarm-rate", type=float, default=0.01,
                        help="alpha of the calibration (needs at least (1 - alpha) / alpha runs)")
    ns = parser.parse_args(argv)
    case = paper_case() if ns.system == "paper" else dc_motor_case()
    out, detectors, recorded = study(case, runs=ns.runs, faulty=ns.faulty, alpha=ns.false_alarm_rate)
    print_table(out)
    if ns.out is not None:
        ns.out.mkdir(parents=True, exist_ok=True)
        (ns.out / f"fdi_{case['name']}.json").write_text(json.dumps(out, indent=1))
        path = figure(detectors["glr"], recorded, case, ns.out / f"fdi_{case['name']}.png")
        print(f"wrote {path} and {ns.out / ('fdi_' + case['name'] + '.json')}")
    return out


if __name__ == "__main__":
    main()
