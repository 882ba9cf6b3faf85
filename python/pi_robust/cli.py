"""Command line: pi-robust paper --out DIR reproduces section 5 of the paper (Fig. 3, Fig. 4 and
the metrics) into DIR."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Optional, Sequence

from ._validation import multiple_of, path_like, real, write_atomic

__all__ = ["main", "run_paper"]


def run_paper(out, *, sample_time: Optional[float] = None, observer_bandwidth: Optional[float] = None,
              t_final: Optional[float] = None, save_results: bool = True, round_to_step: bool = False) -> dict:
    """Run both controllers of Fig. 3 and write the paper's figures and metrics into `out`.

    Parameters
    ----------
    out : str or os.PathLike
        Output directory, created if needed (with its parents). When a run fails, nothing is left
        behind: a directory created here is removed again.
    sample_time : float, optional
        Run the sampled-data loop with this sample time [s]; default the continuous-time loop.
    observer_bandwidth : float, optional
        Radius of every observer's poles [rad/s]; default ``PAPER["observer_bandwidth"]`` (500).
    t_final : float, optional
        Simulated time [s]; default ``PAPER["t_final"]`` (2). Must be a multiple of the step
        ``PAPER["dt"]`` (1e-4 s) unless `round_to_step`.
    save_results : bool, default True
        Also write both runs as ``result_pi.npz`` and ``result_luenberger.npz``.
    round_to_step : bool, default False
        Take the nearest multiple of the step for a `t_final` that is not one; the metrics then
        record the value asked for under ``"t_final_requested"``.

    Returns
    -------
    dict
        The content of ``metrics.json``.

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it.
    pi_robust.SimulationDiverged
        If a run diverges (e.g. a sample time too long for the observers).
    """
    from .examples import PAPER, paper_example
    from .plotting import plot_disturbances, plot_estimation, plot_tracking

    out = Path(path_like(out, "out"))
    round_to_step = bool(round_to_step)
    requested = None
    if t_final is not None:
        t_final = real(t_final, "t_final", positive=True)
        try:
            multiple_of(t_final, PAPER["dt"], "t_final", "dt",
                        hint=", or round_to_step=True to take the nearest")
        except ValueError:
            if not round_to_step:
                raise
            steps = multiple_of(t_final, PAPER["dt"], "t_final", "dt", rounding=True)
            requested, t_final = t_final, steps * PAPER["dt"]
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
    if requested is not None:
        metrics["t_final_requested"] = requested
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
        "fig3_tracking.png": plot_tracking(runs, title="Fig. 3: tracking, PI-observers (proposed) vs Luenberger "
                                                        "(classical)"),
        "fig4_disturbances.png": plot_disturbances(pi_run, transient=_STARTUP, notes={2: _d3_note(
            metrics["analytic_checks"]["d3_estimate_amplitude_factor_predicted"])}),
        "fig_velocities.png": plot_estimation(pi_run),
    }
    created = [p for p in [out, *out.parents] if not p.exists()]  # made here, removed on failure
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in figures.items():
            write_atomic(out / name, lambda p, fig=fig: fig.savefig(p, dpi=120, format="png"), use_path=True)
        write_atomic(out / "metrics.json", lambda fh: fh.write(json.dumps(metrics, indent=2) + "\n"), binary=False)
        if save_results:
            runs["PI-observer (proposed)"].save(out / "result_pi.npz")
            runs["Luenberger (classical)"].save(out / "result_luenberger.npz")
    except BaseException:
        if created:
            shutil.rmtree(created[-1], ignore_errors=True)
        raise
    return metrics


#: Start-up of the observers [s], shaded in Fig. 4 and left out of its y scale.
_STARTUP = 0.1


def _d3_note(factor: float) -> str:
    return (f"d3 estimate = {factor:.3g} x d3 by construction: eq. 25 drops the d3''/m term of eta2,\n"
            f"so a sin(wt) is reconstructed as a(1 + w^2/(m Gamma22)) sin(wt); the controller is unaffected")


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


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The default of every option that has one shown after its help (not for flags, required
    options or help that already says its default); descriptions kept as written."""

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" not in text and action.default not in (None, False, argparse.SUPPRESS)
                and not action.required and action.option_strings):
            text += " (default: %(default)s)"
        return text


def _parser() -> argparse.ArgumentParser:
    from . import __version__
    from .examples import PAPER

    parser = argparse.ArgumentParser(
        prog="pi-robust", formatter_class=_HelpFormatter,
        description="Robust control of input-output linearizable systems with high-gain PI-observers "
                    "(Liu & Soeffker).",
        epilog="Example: pi-robust paper --out paper-results")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    paper = sub.add_parser(
        "paper", formatter_class=_HelpFormatter,
        help="reproduce section 5 of the paper: Fig. 3, Fig. 4 and the metrics",
        description="Run the paper's example (section 5) with the proposed PI-observer design and the "
                    "classical Luenberger design, and write fig3_tracking.png, fig4_disturbances.png, "
                    "fig_velocities.png, metrics.json and both runs as .npz into the output directory.")
    paper.add_argument("--out", type=Path, required=True, metavar="DIR",
                       help="directory for figures, metrics.json and results (created if needed)")
    paper.add_argument("--sample-time", type=float, default=None, metavar="TS",
                       help="run the sampled-data loop with this sample time [s], a multiple of the "
                            f"RK4 step {PAPER['dt']:g} s (default: continuous time)")
    paper.add_argument("--observer-bandwidth", type=float, default=PAPER["observer_bandwidth"], metavar="W",
                       help="radius of every observer's poles [rad/s]")
    paper.add_argument("--t-final", type=float, default=PAPER["t_final"], metavar="T",
                       help=f"simulated time [s], a multiple of the RK4 step {PAPER['dt']:g} s")
    paper.add_argument("--round-to-step", action="store_true",
                       help="take the nearest multiple of the step for a --t-final that is not one "
                            "(the rounded value is printed)")
    sub.add_parser("analyze", add_help=False,
                   help="print the design report of the paper's design: poles, largest stable sample time, "
                        "robustness intervals (pi-robust analyze --help for its options)")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``pi-robust`` command; returns the exit status (0, or 2 on an error)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["analyze"]:
        from .analysis import main_analyze

        return main_analyze(argv[1:])
    parser = _parser()
    if not argv:  # no command: the help, not only "the following arguments are required"
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)

    from .examples import PAPER
    from .simulate import SimulationDiverged

    if not args.round_to_step and args.t_final > 0 and args.t_final < float("inf"):
        try:
            multiple_of(args.t_final, PAPER["dt"], "--t-final", "the RK4 step",
                        hint=", or add --round-to-step to take the nearest")
        except ValueError as exc:
            print(f"pi-robust: error: {str(exc).replace('--t-final=', '--t-final ')}", file=sys.stderr)
            return 2
    try:
        metrics = run_paper(args.out, sample_time=args.sample_time, observer_bandwidth=args.observer_bandwidth,
                            t_final=args.t_final, round_to_step=args.round_to_step)
    except (ValueError, TypeError, OSError, SimulationDiverged) as exc:
        print(f"pi-robust: error: {exc}", file=sys.stderr)
        return 2
    if "t_final_requested" in metrics:
        t = metrics["scenario"]["t_final"]
        print(f"pi-robust: note: --t-final {metrics['t_final_requested']:g} is not a multiple of the step "
              f"dt = {metrics['scenario']['dt']:g} s; rounded to the nearest step, t_final = {t:.12g} s",
              file=sys.stderr)
    print(_summary(metrics))
    print(f"wrote {args.out}/fig3_tracking.png, fig4_disturbances.png, fig_velocities.png, metrics.json")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
