"""What float32 costs the PI-observers, against what a position sensor's resolution costs them in
double (the float32 export, docs/user_guide/cpp.rst): the observer bank of the paper's PI
controller, sampled (ZOH form), run in numpy along the measurements and law outputs of one
recorded closed-loop run (the C++ double step's), in float32 and in double, each row's sum in a
plain loop in the order `export_c` writes it (g_v w + g_y y first, then Phi's row; a zero entry
adds nothing and is skipped). Reported per output chain: the largest deviation of
an estimate from the double bank's over the run, relative to the largest magnitude that estimate
takes.

Four forms of the same update are compared in float32 (the same numbers in exact arithmetic):
  direct            z+ = Phi z + g_v w + g_y y                       (what export_c writes)
  innovation        z+ = A z + g_v w + g_y (y - z_1)                 (A = Phi + g_y e_1^T)
  delta             z+ = z + ((Phi - I) z + g_v w + g_y y)
  delta-innovation  z+ = z + ((A - I) z + g_v w + g_y (y - z_1))
and, in double, the direct form fed the positions rounded to a sensor's resolution (`--bits`
over `--span` metres), as a sensor of that resolution would deliver them.

Run: python bench/float32_observer.py [--t-final T] [--sample-time TS] [--bandwidth W]
                                      [--bits 16 20 24] [--span M] [--window S]
"""

import argparse
import json

import numpy as np

import pi_robust as pr
from pi_robust.examples import PAPER

FORMS = ("direct", "innovation", "delta", "delta-innovation")


def recorded(t_final: float, sample_time: float, bandwidth: float):
    """The paper's PI controller at `bandwidth` sampled every `sample_time` on the built-in plant
    under the paper's disturbances: (controller, measurements per sample, law outputs w per
    sample)."""
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, PAPER["feedback_poles"], observer="pi", observer_bandwidth=bandwidth,
                                      reference=PAPER["reference"])
    samples = int(round(t_final / sample_time))
    res = pr.simulate(plant, ctrl, t_final=samples * sample_time, dt=sample_time, sample_time=sample_time,
                      disturbance=[pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)])
    ys = np.array([plant.measure(x) for x in res.x.T[:samples]])
    core = ctrl.to_core(sample_time)
    core.reset(ys[0])
    ws = []
    for y in ys:
        core.step(y)
        ws.append(core.last_evaluation()["w"])
    return ctrl, ys, np.array(ws)


#: The paper's bank: chains of 3, 5 and 3 states (x1's, x3's and the extra one of x2, eq. 30,
#: each with its lumped input), fed the built-in model's measurements (x1, x2, x3) in this order.
CHAIN_SIZES = (3, 5, 3)
MEASUREMENT_OF_CHAIN = (0, 2, 1)


class Bank:
    """The paper's observer bank's sampled update in one of FORMS, for one scalar type."""

    def __init__(self, ctrl, sample_time: float):
        if ctrl.observer != "pi":
            raise ValueError(f"the bank is the paper's PI-observers, this controller's observers are {ctrl.observer!r}")
        if tuple(o + 1 for o in ctrl.observer_orders) != CHAIN_SIZES:
            raise ValueError(f"the paper's bank has chains of {CHAIN_SIZES} states, this controller's are "
                             f"{tuple(o + 1 for o in ctrl.observer_orders)}")
        self.phi, self.gv, self.gy = ctrl.discretization(sample_time)
        self.chains, self.first, self.chain = [], [], []
        for k, size in enumerate(CHAIN_SIZES):
            start = sum(CHAIN_SIZES[:k])
            self.chains.append(list(range(start, start + size)))
            self.first += [start] * size
            self.chain += [k] * size
        self.first, self.chain = np.array(self.first), np.array(self.chain)

    def run(self, ys, ws, dtype, form: str):
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        n = self.phi.shape[0]
        a = self.phi.copy()
        for i in range(n):
            a[i, self.first[i]] += self.gy[i]
        m = {"direct": self.phi, "innovation": a, "delta": self.phi - np.eye(n), "delta-innovation": a - np.eye(n)}[form]
        m = m.astype(dtype)
        rows = [[(j, m[i, j]) for j in range(n) if m[i, j] != 0] for i in range(n)]
        gv, gy = self.gv.astype(dtype), self.gy.astype(dtype)
        y_of = np.array([MEASUREMENT_OF_CHAIN[c] for c in self.chain])  # each state's chain's measurement
        w_of = self.chain  # each state's chain's law output
        z = np.zeros(n, dtype)
        z[self.first] = ys[0][y_of[self.first]].astype(dtype)
        out = np.empty((len(ys), n))
        innovation, delta = "innovation" in form, form.startswith("delta")
        for k in range(len(ys)):
            y = ys[k][y_of].astype(dtype)
            w = ws[k][w_of].astype(dtype)
            new = np.empty(n, dtype)
            for i in range(n):
                # export_c's order: acc = g_v w + g_y y, then acc += M[i][j] z[j] for j = 0, 1, ...
                s = dtype(dtype(gv[i] * w[i]) + dtype(gy[i] * (dtype(y[i] - z[self.first[i]]) if innovation else y[i])))
                for j, mij in rows[i]:
                    s = dtype(s + mij * z[j])
                new[i] = dtype(z[i] + s) if delta else s
            z = new
            out[k] = z
        return out


def relative_errors(estimates, reference, chains, rows=slice(None)) -> list:
    """Per chain, the largest deviation of an estimate from `reference` over the samples `rows`,
    relative to the largest magnitude the estimate takes over the whole run."""
    scale = np.maximum(np.abs(reference).max(axis=0), 1e-300)
    err = np.abs(estimates[rows] - reference[rows]).max(axis=0) / scale
    return [float(err[c].max()) for c in chains]


def measure(t_final: float = 2.0, sample_time: float = 1e-4, bandwidth: float = 500.0, bits=(16, 20, 24),
            span: float = 1.0, window=None) -> dict:
    ctrl, ys, ws = recorded(t_final, sample_time, bandwidth)
    bank = Bank(ctrl, sample_time)
    reference = bank.run(ys, ws, np.float64, "direct")
    result = {"t_final": len(ys) * sample_time, "sample_time": sample_time, "bandwidth": bandwidth,
              "chains": [len(c) for c in bank.chains], "float32": {}, "double_quantized": {}, "windows": []}
    for form in FORMS:
        estimates = bank.run(ys, ws, np.float32, form)
        result["float32"][form] = relative_errors(estimates, reference, bank.chains)
        if form == "direct" and window is not None:  # the exported form's error, window by window
            per = max(1, int(round(window / sample_time)))
            for start in range(0, len(ys), per):
                result["windows"].append({"from": start * sample_time, "to": min(start + per, len(ys)) * sample_time,
                                          "errors": relative_errors(estimates, reference, bank.chains,
                                                                    slice(start, start + per))})
    for b in bits:
        q = span / 2.0 ** b
        quantized = np.round(ys / q) * q
        result["double_quantized"][f"{b} bits over {span:g} m ({q:.1e} m)"] = relative_errors(
            bank.run(quantized, ws, np.float64, "direct"), reference, bank.chains)
    return result


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--t-final", type=float, default=2.0, help="the recorded run's length [s]")
    parser.add_argument("--sample-time", type=float, default=1e-4, help="the controller's sample time [s]")
    parser.add_argument("--bandwidth", type=float, default=500.0, help="the observers' bandwidth [rad/s]")
    parser.add_argument("--bits", type=int, nargs="+", default=[16, 20, 24], help="sensor resolutions to compare")
    parser.add_argument("--span", type=float, default=1.0, help="the sensor's range [m], over which --bits resolve")
    parser.add_argument("--window", type=float, default=None,
                        help="also the exported form's float32 error in windows of this many seconds")
    args = parser.parse_args(argv)
    for name in ("t_final", "sample_time", "bandwidth", "span"):
        if not getattr(args, name) > 0:  # also refuses nan
            parser.error(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if args.window is not None and not args.window >= args.sample_time:
        parser.error(f"--window must be at least --sample-time ({args.sample_time}), got {args.window}")
    if args.sample_time > args.t_final:
        parser.error(f"--sample-time ({args.sample_time}) must not exceed --t-final ({args.t_final})")
    if any(not 1 <= b <= 52 for b in args.bits):
        parser.error(f"--bits must be in 1..52, got {args.bits}")
    r = measure(args.t_final, args.sample_time, args.bandwidth, args.bits, args.span, args.window)
    print(f"largest estimate error per chain (states {r['chains']}), relative to the estimate's largest magnitude, "
          f"over {r['t_final']:g} s at Ts = {r['sample_time']:g} s, {r['bandwidth']:g} rad/s:")
    for form, errs in r["float32"].items():
        print(f"  float32, {form:18s} " + "  ".join(f"{e:.2e}" for e in errs))
    for label, errs in r["double_quantized"].items():
        print(f"  double, y of {label:28s} " + "  ".join(f"{e:.2e}" for e in errs))
    for w in r["windows"]:
        print(f"  float32, direct, {w['from']:g}-{w['to']:g} s " + "  ".join(f"{e:.2e}" for e in w["errors"]))
    print(json.dumps(r, indent=1))
    return r


if __name__ == "__main__":
    main()
