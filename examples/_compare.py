"""Shared by the example scripts: run the PI design and the classical one on a compiled plant
under the same disturbances and print the numbers side by side."""

import argparse
from pathlib import Path

import pi_robust as pr


def main(run, doc: str) -> None:
    """The command line the example scripts share: --out DIR for the figure, --sample-time TS for
    the sampled loop."""
    parser = argparse.ArgumentParser(description=" ".join(doc.split("\n\n")[0].split()))
    parser.add_argument("--out", type=Path, default=None, help="write the figure there")
    parser.add_argument("--sample-time", type=float, default=None, help="sampled loop (default continuous)")
    ns = parser.parse_args()
    run(ns.out, ns.sample_time)


def compare(plant, poles, bandwidth, reference, disturbance, *, t_final=3.0, settling_time=1.5, dt=1e-4):
    rows = {}
    for observer in ("pi", "luenberger"):
        ctrl = pr.IoLinearizingController(plant, poles, observer=observer, observer_bandwidth=bandwidth,
                                          reference=reference)
        res = pr.simulate(plant, ctrl, t_final=t_final, dt=dt, disturbance=disturbance, record_every=10)
        rows[observer] = res.metrics(settling_time=settling_time)
    names = plant.output_names
    print(f"{plant.system.name}: max |y - y_ref| after {settling_time} s")
    print(f"  {'output':10s} {'PI-observer':>14s} {'classical':>14s}")
    for i, name in enumerate(names):
        pi_e = rows["pi"]["max_abs_tracking_error"][i]
        cl_e = rows["luenberger"]["max_abs_tracking_error"][i]
        print(f"  {name:10s} {pi_e:14.3e} {cl_e:14.3e}")
    print(f"  disturbance estimate RMS error (PI): {[round(v, 4) for v in rows['pi']['rms_disturbance_estimation_error']]}")
    return rows


def compare_general(plant, *, poles, bandwidth, disturbance, offset=None, reference=None, true=None, t_final, dt,
                    settling_time, shaper=None, sample_time=None, observer_form="zoh", x0=None, out=None, name=None,
                    record_every=10, units=""):
    """The proposed design against the classical one (Fig. 3 of the paper) on a compiled plant of
    the general class: references `offset` away from the operating point's outputs (or the
    `reference` given: values or signals), the true plant with the parameters `true`, the same
    unknown inputs for both. Prints the table, writes ``<out>/<name>.png`` if `out` is given,
    returns the results and metrics per observer."""
    import numpy as np

    true_plant = plant.with_parameters(**(true or {}))
    if reference is None:
        y0 = plant.output(plant.default_state)
        reference = tuple(np.asarray(y0) + np.asarray(offset, dtype=float))
    results, metrics = {}, {}
    for observer in ("pi", "luenberger"):
        ctrl = pr.IoLinearizingController(plant, poles, observer=observer, observer_bandwidth=bandwidth,
                                          reference=reference, reference_shaper=shaper, observer_form=observer_form)
        res = pr.simulate(true_plant, ctrl, t_final=t_final, dt=dt, disturbance=disturbance, x0=x0,
                          sample_time=sample_time, record_every=record_every)
        results[observer], metrics[observer] = res, res.metrics(settling_time=settling_time)
    mode = "continuous time" if sample_time is None else f"sampled at {sample_time:g} s"
    if observer_form != "zoh":
        mode += f", {observer_form} form"
    print(f"{name or plant.system.name} ({mode}): max |y - y_ref| after {settling_time} s")
    print(f"  {'output':10s} {'PI-observer':>14s} {'classical':>14s}")
    for i, label in enumerate(plant.output_names):
        print(f"  {label:10s} {metrics['pi']['max_abs_tracking_error'][i]:14.3e} "
              f"{metrics['luenberger']['max_abs_tracking_error'][i]:14.3e}")
    if out is not None:
        _figure(results, plant, settling_time, out, name or plant.system.name, units)
    return {"results": results, "metrics": metrics, "reference": reference}


def _figure(results, plant, settling_time, out, name, units):
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ny = plant.n_outputs
    fig, axes = plt.subplots(2, ny, figsize=(5.5 * ny, 6.0), squeeze=False, sharex=True)
    styles = {"pi": ("C0", "PI-observers + disturbance rejection"), "luenberger": ("C3", "classical (Luenberger)")}
    for i, label in enumerate(plant.output_names):
        top, bottom = axes[0, i], axes[1, i]
        for observer, res in results.items():
            color, text = styles[observer]
            top.plot(res.t, res.output[i], color=color, label=text)
            bottom.semilogy(res.t, np.maximum(np.abs(res.output[i] - res.reference[i]), 1e-12), color=color)
        top.plot(results["pi"].t, results["pi"].reference[i], "k--", lw=1, label="reference")
        top.set_ylabel(f"{label} [{units}]" if units else label)
        bottom.set_ylabel(f"|{label} - ref| [{units}]" if units else f"|{label} - ref|")
        bottom.axvline(settling_time, color="0.6", lw=0.8, label=f"settling time {settling_time:g} s (errors judged after)")
        bottom.set_xlabel("t [s]")
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle(f"{name}: tracking under unknown inputs and model error", fontsize=10)
    fig.tight_layout()
    path = Path(out) / f"{name.lower()}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
