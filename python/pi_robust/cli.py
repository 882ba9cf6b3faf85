"""Command line: ``pi-robust paper --out DIR`` reproduces section 5 of the paper."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Optional, Sequence

__all__ = ["main"]


def _write_atomic(path: Path, writer) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        writer(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def run_paper(out: Path, *, sample_time: Optional[float] = None, observer_bandwidth: Optional[float] = None,
              t_final: Optional[float] = None, save_results: bool = True) -> dict:
    """Run both controllers of Fig. 3, write fig3_tracking.png, fig4_disturbances.png,
    fig_velocities.png, metrics.json (and the raw results as .npz) into `out`; return the metrics."""
    from .examples import PAPER, paper_example
    from .plotting import plot_disturbances, plot_estimation, plot_tracking

    out.mkdir(parents=True, exist_ok=True)
    overrides = {}
    if sample_time is not None:
        overrides["sample_time"] = sample_time
    if observer_bandwidth is not None:
        overrides["observer_bandwidth"] = observer_bandwidth
    if t_final is not None:
        overrides["t_final"] = t_final
    runs = {
        "PI-observer (proposed)": paper_example("pi", **overrides),
        "Luenberger (classical)": paper_example("luenberger", **overrides),
    }
    pi_run = runs["PI-observer (proposed)"]
    settling = min(1.0, 0.5 * pi_run.t[-1])
    metrics = {
        "scenario": {k: (list(v) if isinstance(v, tuple) else v) for k, v in {**PAPER, **overrides}.items()},
        "settling_time": settling,
        "runs": {},
    }
    for label, res in runs.items():
        m = res.metrics(settling_time=settling)
        metrics["runs"][label] = m
    plant = pi_run.info["plant"]
    m = plant["m"]
    ctrl = runs["Luenberger (classical)"].info["controller"]
    l1, l2 = ctrl["observer_gains"][0]
    metrics["analytic_checks"] = {
        "classical_x1_steady_error_predicted": 5.0 / m * (1 + 20 * l1 / l2) / 100,
        "classical_x1_steady_error_simulated": runs["Luenberger (classical)"].metrics(settling_time=settling)[
            "final_tracking_error"][0],
        "d3_estimate_amplitude_factor_predicted": 1 + 10.0**2 / (m * (plant["k"] / m**2)),
    }
    figures = {
        "fig3_tracking.png": plot_tracking(runs),
        "fig4_disturbances.png": plot_disturbances(pi_run),
        "fig_velocities.png": plot_estimation(pi_run),
    }
    for name, fig in figures.items():
        _write_atomic(out / name, lambda p, fig=fig: fig.savefig(p, dpi=120, format="png"))
    _write_atomic(out / "metrics.json", lambda p: Path(p).write_text(json.dumps(metrics, indent=2) + "\n"))
    if save_results:
        runs["PI-observer (proposed)"].save(out / "result_pi.npz")
        runs["Luenberger (classical)"].save(out / "result_luenberger.npz")
    return metrics


def _summary(metrics: dict) -> str:
    lines = [f"tracking error after t = {metrics['settling_time']:g} s (x1, x3):"]
    for label, m in metrics["runs"].items():
        mx = ", ".join(f"{v:.3g}" for v in m["max_abs_tracking_error"])
        lines.append(f"  {label:26s} max |e| = ({mx}) m")
    a = metrics["analytic_checks"]
    lines.append(
        f"classical steady x1 error: simulated {a['classical_x1_steady_error_simulated']:.6f} m, "
        f"predicted (d1/m)(1 + 20 l1/l2)/100 = {a['classical_x1_steady_error_predicted']:.6f} m"
    )
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="pi-robust", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    paper = sub.add_parser("paper", help="reproduce section 5 of the paper: Fig. 3, Fig. 4 and metrics")
    paper.add_argument("--out", type=Path, required=True, help="directory for figures, metrics.json and results")
    paper.add_argument("--sample-time", type=float, default=None,
                       help="run the sampled-data loop with this sample time [s] (default: continuous time)")
    paper.add_argument("--observer-bandwidth", type=float, default=None, help="observer bandwidth [rad/s]")
    paper.add_argument("--t-final", type=float, default=None, help="simulated time [s]")
    args = parser.parse_args(argv)

    from .simulate import SimulationDiverged

    try:
        metrics = run_paper(args.out, sample_time=args.sample_time, observer_bandwidth=args.observer_bandwidth,
                            t_final=args.t_final)
    except (ValueError, TypeError, SimulationDiverged) as exc:
        print(f"pi-robust: error: {exc}", file=sys.stderr)
        return 2
    print(_summary(metrics))
    print(f"wrote {args.out}/fig3_tracking.png, fig4_disturbances.png, fig_velocities.png, metrics.json")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
