"""Two figures of the stability analysis (pi_robust.analysis) for the paper's design, each with the
nonlinear simulation's points over the analysis' prediction:

- ``tracking_vs_sample_time.png``: max tracking error after 1 s of the paper's scenario against the
  controller's sample time, for each observer form ("zoh": the continuous observer discretized
  exactly; "current": the discrete-time current form, corrected with y_k before u_k is computed,
  its poles mapped by z = exp(s Ts)) at 300 and 500 rad/s, the continuous-time loop as reference,
  and the largest stable sample time the analysis predicts for each;
- ``stable_region.png``: the stable region in (true mass m, observer bandwidth) from
  ``stability_interval``, with simulated runs marked stable or diverged.

Run: python examples/analysis_figures.py OUT_DIR [--quick]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import pi_robust as pr  # noqa: E402
from pi_robust import analysis  # noqa: E402
from pi_robust.examples import paper_disturbance  # noqa: E402

#: a run counts as tracking when its max error after 1 s stays below this [m]
TRACKING_LIMIT = 0.05


def _run(plant, ctrl, *, sample_time=None, t_final=2.0):
    """Max tracking error after t_final / 2 of the paper's scenario, or inf when it diverges."""
    if sample_time is None:
        dt = 1e-4
    else:
        dt = sample_time / max(1, int(np.ceil(sample_time / 1e-5)))  # at most 10 us, a whole fraction of Ts
    steps = int(round(t_final / dt))
    try:
        res = pr.simulate(plant, ctrl, t_final=steps * dt, dt=dt, sample_time=sample_time,
                          disturbance=paper_disturbance(), record_every=max(1, steps // 2000))
    except pr.SimulationDiverged:
        return np.inf
    err = float(np.abs(res.tracking_error[:, res.t >= 0.5 * t_final]).max())
    return err if np.isfinite(err) else np.inf


def tracking_vs_sample_time(out: Path, *, bandwidths=(300.0, 500.0), forms=("zoh", "current"), n_sample_times=16,
                            t_final=2.0):
    """Figure 1; returns {(form, bandwidth): dict(sample_times, errors, continuous, ts_max)}."""
    data = {}
    plant = pr.ThreeMassChain()
    fig, ax = plt.subplots(figsize=(8, 5))
    colors = iter(("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"))
    for form in forms:
        for bw in bandwidths:
            color = next(colors)
            ctrl = pr.paper_controller(observer_bandwidth=bw, observer_form=form)
            ts_max = analysis.max_stable_sample_time(None, ctrl)
            grid = np.geomspace(0.1 * ts_max, 1.3 * ts_max, n_sample_times)
            grid = np.round(grid / 1e-6) * 1e-6  # whole microseconds
            errors = np.array([_run(plant, ctrl, sample_time=ts, t_final=t_final) for ts in grid])
            cont = _run(plant, ctrl, t_final=t_final)
            ok = np.isfinite(errors) & (errors < TRACKING_LIMIT)
            marker = "o-" if form == "zoh" else "s-"
            ax.loglog(grid[ok] * 1e3, errors[ok], marker, color=color, label=f"{form}, {bw:g} rad/s (simulated)")
            ax.loglog(grid[~ok] * 1e3, np.full((~ok).sum(), TRACKING_LIMIT), "x", color=color, ms=9,
                      label=f"{form}, {bw:g} rad/s: diverged / not tracking")
            if form == forms[0]:  # the continuous loop does not depend on the form
                ax.axhline(cont, color="gray", ls="--", lw=1)
                ax.annotate(f"continuous time, {bw:g} rad/s", (ax.get_xlim()[0], cont), fontsize=7, color="gray")
            ax.axvline(ts_max * 1e3, color=color, ls=":", lw=1.5,
                       label=f"analysis ({form}, {bw:g}): Ts_max = {ts_max * 1e3:.3g} ms")
            data[(form, bw)] = dict(sample_times=grid, errors=errors, continuous=cont, ts_max=ts_max)
    ax.set_xlabel("sample time Ts [ms]")
    ax.set_ylabel(f"max |tracking error| after {0.5 * t_final:g} s [m]")
    ax.set_title("Paper's design: tracking error vs sample time (x at the top: no tracking)")
    ax.legend(fontsize=6, loc="upper left", ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = out / "tracking_vs_sample_time.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path, data


def stable_region(out: Path, *, bandwidths=None, n_bandwidths=8, n_masses=12, t_final=2.0):
    """Figure 2; returns (path, dict(bandwidths, low, high, points))."""
    bandwidths = np.geomspace(150.0, 1500.0, n_bandwidths) if bandwidths is None else np.asarray(bandwidths, float)
    lows, highs = [], []
    for bw in bandwidths:
        iv = analysis.stability_interval(pr.paper_controller(observer_bandwidth=float(bw)), "m", rtol=1e-3)
        lows.append(iv.low)
        highs.append(iv.high)
    lows, highs = np.array(lows), np.array(highs)
    masses = np.linspace(0.9 * lows.min(), 1.1 * highs.max(), n_masses)
    points = []  # (m, bandwidth, tracking)
    for bw in bandwidths:
        ctrl = pr.paper_controller(observer_bandwidth=float(bw))
        for m in masses:
            err = _run(pr.ThreeMassChain(m=float(m)), ctrl, t_final=t_final)
            points.append((float(m), float(bw), bool(err < TRACKING_LIMIT)))
    fig, ax = plt.subplots(figsize=(7, 5.2))
    ax.fill_betweenx(bandwidths, lows, highs, color="tab:green", alpha=0.2, label="stable (analysis)")
    ax.plot(lows, bandwidths, "g-", lw=1.5)
    ax.plot(highs, bandwidths, "g-", lw=1.5)
    pts = np.array([(m, b) for m, b, _ in points])
    good = np.array([t for *_, t in points])
    ax.plot(pts[good, 0], pts[good, 1], "o", color="tab:blue", ms=5,
            label=f"simulation: max error after {0.5 * t_final:g} s < {TRACKING_LIMIT:g} m")
    ax.plot(pts[~good, 0], pts[~good, 1], "x", color="tab:red", ms=7, label="simulation: diverges or larger error")
    ax.axvline(0.5, color="k", ls=":", lw=1, label="nominal m = 0.5")
    ax.set_yscale("log")
    ax.set_xlabel("true mass m [kg] (controller's model: 0.5)")
    ax.set_ylabel("observer bandwidth [rad/s]")
    ax.set_title("Paper's design, continuous time: stable region in (m, bandwidth)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.tight_layout()
    path = out / "stable_region.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path, dict(bandwidths=bandwidths, low=lows, high=highs, points=points)


def main(out, *, n_sample_times=16, n_bandwidths=8, n_masses=12, t_final=2.0):
    """Write both figures into `out` (created); return {name: (path, data)}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "tracking_vs_sample_time": tracking_vs_sample_time(out, n_sample_times=n_sample_times, t_final=t_final),
        "stable_region": stable_region(out, n_bandwidths=n_bandwidths, n_masses=n_masses, t_final=t_final),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("out", type=Path, help="output directory")
    parser.add_argument("--quick", action="store_true", help="small grids (a few seconds)")
    args = parser.parse_args()
    kw = dict(n_sample_times=4, n_bandwidths=3, n_masses=4) if args.quick else {}
    for name, (path, _) in main(args.out, **kw).items():
        print(f"wrote {path}")
    sys.exit(0)
