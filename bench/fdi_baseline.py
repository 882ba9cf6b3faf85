"""A measurement for issue 25, item 1, before a design: change detection against a baseline learned
in the run itself, offline, in numpy. The library's monitor has both since (fdi.Detector(...,
baseline="run"), adapting by default, memory=None for the frozen fit; fault_monitor.hpp), and
reproduces these tables; this script stays as the independent computation of the same statistics.

    python bench/fdi_baseline.py [--frequencies 10] [--degree 0] [--calibration 200] [--faulty 20]
                                 [--fault-free 200] [--seed 3] [--memory TAU [--warm-up S]]

The issue's scenario: the paper's loop sampled at 10 kHz under the paper's disturbances d = (5,
10 sin 5t, 20 sin 10t), plants with m and k drawn uniformly within +-5 %, faults at t = 1.2 s. Per
run and residual channel (the detector's: d^ and the innovations), a baseline is fitted by least
squares over the learning window [0.923 s (the design's settling time), 1.199 s] -- a polynomial
of --degree in t and, per --frequencies omega [rad/s], a sin(omega t) + b cos(omega t) -- and
frozen; the residual's departure from it, divided by the fit's own residual spread over the
window, is the statistic (a threshold on its magnitude). Thresholds per channel from --calibration
fault-free runs for a 1 % false-alarm rate (each run's peak over [1.199, 1.5] s divided by the
channel's median peak, the conformal quantile, as fdi.Detector.calibrate does). Then --faulty new
plants per fault and --fault-free new fault-free runs. Prints, per fault, the runs detected within
the issue's delay (200 ms for the mass change, 100 ms for the biases) and the median delay, and
the false alarms.

What it measured on 2026-12-24 (00:05 UTC; the defaults: 200 calibration runs, 20 faulty runs per
fault, 200 new fault-free runs, seed 3):

| baseline (--frequencies, --degree 0) | mass 0.5 -> 0.6 kg, 200 ms | 2 N bias, 100 ms | 0.3 N bias, 100 ms | false alarms |
| --- | --- | --- | --- | --- |
| a level alone ('') | 0 / 20 | 20 / 20 (0.5 ms) | 18 / 20 (1.2 ms) | 3 / 200 |
| level and 10 rad/s ('10') | 20 / 20 (median 1.9 ms) | 20 / 20 (0.5 ms) | 20 / 20 (1.4 ms) | 1 / 200 |
| level, 5 and 10 rad/s ('5,10') | 13 / 20 (4.8 ms) | 20 / 20 (2.2 ms) | 13 / 20 (5.3 ms) | 0 / 200 |

--memory TAU: a baseline that keeps adapting instead of the frozen fit: the same terms fitted by exponentially weighted least squares with memory TAU [s]
(weights e^(-age / TAU)), the statistic the a-priori residual (the sample against the fit of the
samples before it) over its own exponentially weighted root mean square, watched from the settling
time + --warm-up (default 0.1 s). Measured on 2026-12-24 (01:10 UTC, 10 rad/s, the defaults
otherwise): TAU = 0.1 s and 0.3 s both found the mass change in 19 of 20 runs within 200 ms and
the 0.3 N bias in 20 of 20, watching from 1.023 s, so without a learning window that must reach
the fault (the frozen fit needs one: with 0.25 s, 8 of 20). With nothing declared (--frequencies
'' --memory 0.01): the mass change 20 of 20 within 200 ms (median 4.6 ms), the 2 N bias 19 of 20
within 100 ms, the 0.3 N bias 20 of 20, 0 false alarms in 200.

The mass change's signature in d^2 is 0.1 kg times the acceleration x2'', which the controller
makes follow the unmatched d3 = 20 sin 10t (x2 moves about 0.09 m at 10 rad/s): a 10 rad/s
component whose amplitude steps at the fault, collinear over a run with a stiffness error of
about 5 % -- inside the plants' spread, so invisible against other runs and to a notch at 10 rad/s
(the library's item-2 stage removes the fault's own part there), but a jump against the run's own
fitted component. A 5 rad/s term fitted over the 0.28 s window (a quarter of its period) is
ill-conditioned, and its extrapolation error raises the thresholds.
"""

import argparse
import math

import numpy as np

import pi_robust as pr
from pi_robust import faults as F
from pi_robust import fdi

D = [pr.Constant(5.0), pr.Sine(10.0, 5.0), pr.Sine(20.0, 10.0)]
TS, ONSET, T_FINAL = 1e-4, 1.2, 1.5
FAULTS = {"mass 0.5 -> 0.6 kg": (F.ParameterChange("m", 0.6, ONSET), 0.2),
          "2 N bias on u1": (F.ActuatorBias("u1", 2.0, ONSET), 0.1),
          "0.3 N bias on u1": (F.ActuatorBias("u1", 0.3, ONSET), 0.1)}


def main(frequencies=(10.0,), degree=0, calibration=200, faulty=20, fault_free=200, seed=3, alpha=0.01,
         memory=None, warm_up=0.1) -> dict:
    rng = np.random.default_rng(seed)
    ctrl = pr.paper_controller()
    det = fdi.Detector(ctrl, "threshold")  # its residual channels and settling time only
    learn = (det.settling_time, ONSET - 1e-3)

    def plants(n):
        return [pr.ThreeMassChain(m=0.5 * rng.uniform(0.95, 1.05), k=217.0 * rng.uniform(0.95, 1.05))
                for _ in range(n)]

    def run(plant, faults=()):
        return pr.simulate(plant, ctrl, t_final=T_FINAL, dt=TS, sample_time=TS, disturbance=D, faults=list(faults))

    def adaptive(res):
        from scipy.signal import lfilter

        lam = math.exp(-TS / memory)
        t, r = det.residuals(res)
        keep = t >= det.settling_time - 1e-12
        t, r = t[keep], r[:, keep]
        X = np.column_stack([(t - learn[0]) ** p for p in range(degree + 1)]
                            + [f(w * t) for w in frequencies for f in (np.sin, np.cos)])
        n, p = X.shape
        G = lfilter([1.0], [1.0, -lam], np.einsum("ni,nj->nij", X, X).reshape(n, -1), axis=0).reshape(n, p, p)
        z = np.zeros_like(r)
        for c in range(r.shape[0]):
            b = lfilter([1.0], [1.0, -lam], X * r[c][:, None], axis=0)
            coef = np.linalg.solve(G[:-1] + 1e-12 * np.eye(p), b[:-1][..., None])[..., 0]  # samples before
            e = np.concatenate([[0.0], r[c, 1:] - np.einsum("ni,ni->n", X[1:], coef)])
            ms = lfilter([1.0 - lam], [1.0, -lam], e ** 2)
            z[c, 1:] = np.abs(e[1:]) / np.sqrt(np.maximum(ms[:-1], 1e-300))
        watched = t >= det.settling_time + warm_up
        return t[watched], z[:, watched]

    def statistic(res):
        if memory is not None:
            return adaptive(res)
        t, r = det.residuals(res)
        basis = [(t - learn[0]) ** p for p in range(degree + 1)]
        basis += [f(w * t) for w in frequencies for f in (np.sin, np.cos)]
        X = np.column_stack(basis)
        window = (t >= learn[0]) & (t < learn[1])
        coef, *_ = np.linalg.lstsq(X[window], r[:, window].T, rcond=None)
        e = r - (X @ coef).T
        spread = e[:, window].std(axis=1)
        watched = t >= learn[1]
        return t[watched], np.abs(e[:, watched]) / np.where(spread > 0, spread, 1.0)[:, None]

    peaks = np.array([statistic(run(p))[1].max(axis=1) for p in plants(calibration)])
    median = np.median(peaks, axis=0)
    scores = np.sort((peaks / median).max(axis=1))
    rank = math.ceil((1 - alpha) * (calibration + 1))
    if rank > calibration:
        raise SystemExit(f"--calibration must be at least {math.ceil((1 - alpha) / alpha)} for {alpha:g}")
    threshold = scores[rank - 1] * median

    def first_alarm(res):
        t, z = statistic(res)
        over = (z > threshold[:, None]).any(axis=0)
        return float(t[np.argmax(over)]) if over.any() else None

    out = {"frequencies": list(frequencies), "degree": degree, "memory": memory}
    for name, (fault, within) in FAULTS.items():
        delays = []
        for p in plants(faulty):
            at = first_alarm(run(p, [fault]))
            if at is not None and at >= ONSET:
                delays.append(at - ONSET)
        found = sum(d <= within + 1e-12 for d in delays)
        median_delay = 1e3 * float(np.median(delays)) if delays else float("nan")
        out[name] = {"found": found, "runs": faulty, "within_s": within, "median_delay_ms": median_delay}
        print(f"{name:18s} found within {within * 1e3:.0f} ms in {found} of {faulty} (median delay "
              f"{median_delay:.1f} ms)")
    alarms = sum(first_alarm(run(p)) is not None for p in plants(fault_free))
    out["false_alarms"] = alarms
    print(f"false alarms: {alarms} of {fault_free} new fault-free runs ({alpha:.0%} asked)")
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--frequencies", default="10", help="comma-separated rad/s in the baseline ('' for none)")
    parser.add_argument("--degree", type=int, default=0, help="degree of the baseline's polynomial in t (>= 0)")
    parser.add_argument("--calibration", type=int, default=200)
    parser.add_argument("--faulty", type=int, default=20)
    parser.add_argument("--fault-free", type=int, default=200)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--memory", type=float, default=None, help="an adapting baseline's memory [s]")
    parser.add_argument("--warm-up", type=float, default=0.1, help="with --memory: watched from settling + this [s]")
    a = parser.parse_args()
    if a.degree < 0 or a.calibration < 1 or a.faulty < 1 or a.fault_free < 0:
        parser.error("--degree must be >= 0 and the run counts positive")
    if (a.memory is not None and not a.memory > 0) or not a.warm_up >= 0:
        parser.error("--memory must be > 0 and --warm-up >= 0")
    main(tuple(float(v) for v in a.frequencies.split(",") if v.strip()), a.degree, a.calibration, a.faulty,
         a.fault_free, a.seed, memory=a.memory, warm_up=a.warm_up)
