"""Monte-Carlo robustness study: PI-observers vs the classical (Luenberger) design.

The true plant's m, k and kp are drawn uniformly within +-20 % of the paper's values (the
controllers keep the paper's nominal model), under the paper's disturbances d1 = 5,
d2 = 10 sin 5t, d3 = 20 sin 10t. Both designs run on the same plants (a paired comparison), all
runs in one call of :func:`pi_robust.batch.simulate_batch` on C++ threads. The script prints
percentiles of the maximum tracking error after the transient (t >= 1 s) and saves the error
distributions as a PNG.

Usage::

    python examples/robustness_study.py                 # 200 plants, robustness.png
    python examples/robustness_study.py --runs 1000 --out study.png
"""

from __future__ import annotations

import argparse

import numpy as np

import pi_robust as pr
from pi_robust.batch import Scenario, simulate_batch
from pi_robust.examples import paper_disturbance

DESIGNS = {"pi": "PI-observer", "luenberger": "classical (Luenberger)"}
PERCENTILES = (0, 5, 25, 50, 75, 95, 100)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    p.add_argument("--runs", type=int, default=200, help="number of sampled plants (each runs both designs); default 200")
    p.add_argument("--out", default="robustness.png", help="PNG file for the plot; default robustness.png")
    p.add_argument("--spread", type=float, default=0.2, help="relative half-width of the parameter ranges; default 0.2")
    p.add_argument("--seed", type=int, default=0, help="random seed; default 0")
    p.add_argument("--t-final", type=float, default=2.0, help="simulated time [s]; default 2")
    p.add_argument("--dt", type=float, default=1e-4, help="RK4 step [s]; default 1e-4")
    p.add_argument("--settling-time", type=float, default=1.0, help="start of the error window [s]; default 1")
    p.add_argument("--threads", type=int, default=None, help="C++ threads; default all cores")
    args = p.parse_args(argv)
    if args.runs < 1:
        p.error(f"--runs must be >= 1, got {args.runs}")
    if not 0 <= args.spread < 1:
        p.error(f"--spread must lie in [0, 1), got {args.spread}")
    return args


def sample_plants(runs, spread, seed):
    """`runs` true plants with m, k, kp uniform in [1 - spread, 1 + spread] x the paper's values."""
    rng = np.random.default_rng(seed)
    nominal = np.array([pr.PAPER["m"], pr.PAPER["k"], pr.PAPER["kp"]])
    factors = rng.uniform(1 - spread, 1 + spread, size=(runs, 3))
    return [pr.ThreeMassChain(*(nominal * f)) for f in factors]


def percentile_table(tab, outputs, settling_time):
    lines = []
    head = f"{'design':<24}{'output':<8}{'diverged':>9}" + "".join(f"{f'p{q}':>11}" for q in PERCENTILES)
    lines.append(f"max |tracking error| for t >= {settling_time:g} s, percentiles over the runs that did not diverge")
    lines.append(head)
    lines.append("-" * len(head))
    for obs, name in DESIGNS.items():
        rows = tab["observer"] == obs
        ok = rows & ~tab["diverged"]
        for o in outputs:
            values = tab[f"max_abs_tracking_error_{o}"][ok]
            cells = "".join(f"{v:>11.3e}" for v in np.percentile(values, PERCENTILES)) if values.size else ""
            lines.append(f"{name:<24}{o:<8}{int(rows.sum() - ok.sum()):>9d}{cells}")
    return "\n".join(lines)


def plot(tab, outputs, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(outputs), figsize=(5.5 * len(outputs), 4.2), squeeze=False)
    for ax, o in zip(axes[0], outputs):
        col = tab[f"max_abs_tracking_error_{o}"]
        finite = col[np.isfinite(col) & (col > 0)]
        bins = np.geomspace(finite.min() / 1.5, finite.max() * 1.5, 40) if finite.size else 10
        for obs, name in DESIGNS.items():
            rows = (tab["observer"] == obs) & ~tab["diverged"]
            n_div = int(((tab["observer"] == obs) & tab["diverged"]).sum())
            ax.hist(col[rows], bins=bins, alpha=0.6, label=f"{name} ({n_div} diverged)")
        ax.set_xscale("log")
        ax.set_xlabel(f"max |{o} - ref| for t >= settling time")
        ax.set_ylabel("runs")
        ax.legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    """Run the study with command-line arguments `argv`; returns the BatchResult."""
    args = parse_args(argv)
    plants = sample_plants(args.runs, args.spread, args.seed)
    designs = {obs: pr.paper_controller(obs) for obs in DESIGNS}
    disturbance = paper_disturbance()
    scenarios = [Scenario(plant, designs[obs], disturbance=disturbance, label=f"{obs}-{i}")
                 for obs in DESIGNS for i, plant in enumerate(plants)]
    batch = simulate_batch(scenarios, t_final=args.t_final, dt=args.dt, settling_time=args.settling_time,
                           threads=args.threads)
    tab = batch.table
    outputs = list(pr.ThreeMassChain.output_names)
    print(f"{args.runs} plants, m, k, kp within +-{100 * args.spread:g} % of the paper's values (seed {args.seed}), "
          f"{len(batch)} runs of {args.t_final:g} s at dt = {args.dt:g} s")
    print(percentile_table(tab, outputs, args.settling_time))
    for obs, name in DESIGNS.items():
        diverged = tab["diverged"] & (tab["observer"] == obs)
        if diverged.any():
            print(f"{name}: {int(diverged.sum())} runs diverged, their true m in [{tab['m'][diverged].min():.3f}, "
                  f"{tab['m'][diverged].max():.3f}] (nominal {pr.PAPER['m']}); e.g. {tab['message'][diverged][0]}")
    plot(tab, outputs, args.out,
         f"{args.runs} plants, m, k, kp uniform within +-{100 * args.spread:g} %, paper's disturbances")
    print(f"saved {args.out}")
    return batch


if __name__ == "__main__":
    main()
