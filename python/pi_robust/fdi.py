"""Fault detection and isolation from the PI-observers' estimates (the paper's outlook, section 5).

The PI-observer estimates the lumped unknown input of every output chain; section 4.2 maps it
back to disturbances in original coordinates, d^. A fault -- an actuator losing effectiveness, a
cracked spring, a biased sensor -- enters the loop as an unknown input too, so it shows in d^ (and,
for sensors, in the observers' output innovations y_i - y^_i) as a departure from the spread of
fault-free operation. This module turns that into a monitor an engineer can calibrate and trust:

- **residuals**: the ND disturbance estimates d^ and the innovations of the NO observers, the
  channels the C++ monitor watches (``IoLinearizingController::residual``);
- **disturbances one knows about, removed**: told the frequencies of sinusoidal disturbances
  (``disturbance_frequencies``), the detector passes each residual through a notch stage, one
  second-order section per frequency with unit gain at DC (a step passes), before its
  statistic, offline and online alike (``fault_monitor.hpp`` states the sections);
- **detectors**: per channel on the normalized residual e = (r - mean) / scale, a fixed threshold
  on ``|e|``, a two-sided CUSUM with drift nu, or a GLR test for a mean change of unknown size and
  onset within a window of W samples (``fault_monitor.hpp`` states the formulas);
- **a baseline learned in the run** (``baseline="run"``): e is instead the departure from a level
  and the declared sinusoids fitted in the run itself -- by default adapting (each sample against
  the fit of the samples before it, over its own running spread), or over a learning window and
  frozen (``memory=None``) -- a change in the run, not a departure from other runs;
- **calibration** from fault-free runs for a stated false-alarm rate alpha (the probability that
  a fault-free run raises an alarm): each run's peak statistic per channel, normalized by the
  channel's median peak, gives one score per run, and the threshold is the
  ceil((1 - alpha)(n + 1))-th smallest of the n scores. For a new run exchangeable with the
  calibration runs (drawn from the same spread of parameters, disturbances and noise) this bounds
  the false-alarm probability by alpha whatever the residuals' distribution (the conformal
  prediction argument); it needs n >= (1 - alpha) / alpha runs;
- **online**: the calibrated detector runs inside the controller's C++ step (``simulate(...,
  monitor=detector)``, ``Scenario(..., monitor=detector)``, the exported design file), with the
  alarm in the step's status bits; offline, :meth:`Detector.evaluate` computes the same
  statistics from a recorded run by the same C++ arithmetic;
- **isolation**: the residual channel that departs first, and a signature test
  (:meth:`Detector.isolate`) that fits the departure of d^ by the signature each candidate fault
  leaves -- a parameter change Delta p leaves E^+ (df/dp) Delta p (a stiffness loss: a residual
  proportional to the spring's deflection), a loss of effectiveness on u_j one proportional to
  u_j, a bias on u_j a constant, a sensor bias on a measured state the model's sensitivity to
  that state -- and ranks the candidates by the fraction of the departure they explain.

Examples
--------
>>> import pi_robust as pr
>>> from pi_robust import fdi, faults
>>> plant, ctrl = pr.ThreeMassChain(), pr.paper_controller()
>>> runs = [pr.simulate(pr.ThreeMassChain(m=m), ctrl, t_final=1.5, dt=1e-4, sample_time=1e-4, record_every=1,
...                     disturbance=[pr.Constant(5), 0, 0])
...         for m in (0.49, 0.5, 0.51) * 7]                                  # doctest: +SKIP
>>> det = fdi.Detector(ctrl, "cusum").calibrate(runs, false_alarm_rate=0.1)   # doctest: +SKIP
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from collections.abc import Mapping
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._validation import boolean, integer, is_real_scalar, iterable, real
from .batch import BatchResult, Scenario, simulate_batch
from .controller import IoLinearizingController, monitor_lines, require_controller
from .faults import _with_parameters
from .monitoring import DETECTORS, SAMPLE_TIME_RTOL, MonitorSettings, design_differences, design_fingerprint
from .result import SimulationResult

__all__ = ["Detector", "FdiReport", "Alarm", "Isolation", "DETECTORS", "SETTLING_FRACTION", "design_settling_time",
           "NOTCH_QUALITY", "MIN_STEP_PASSAGE", "SENSOR_STEP_FRACTION", "SENSOR_STEP_WINDOW", "COLLINEARITY",
           "BASELINES", "LEARNING_TIME", "MEMORY"]

#: What is left of the slowest closed-loop mode's start-up transient when the monitor starts
#: watching by default (:func:`design_settling_time`).
SETTLING_FRACTION = 1e-3


def design_settling_time(controller, fraction: float = SETTLING_FRACTION) -> float:
    """When the start-up transient of `controller`'s closed loop has decayed to `fraction` [s]:
    per output chain, for each real part -a of its feedback poles with multiplicity m (the poles
    of the chain with that real part; a complex pair counts twice), the time t at which
    e^(-a t) sum_{j<m} (a t)^j / j! -- the slowest term of the chain's response, the regularized
    upper incomplete gamma function Q(m, a t) -- equals `fraction`; with a ``reference_shaper``
    omega also its order r_i + 1 pole at -omega; and the same for every observer's poles (their
    computed eigenvalues, so real parts within 1 % of each other count as one repeated pole, at
    the smallest of them). The largest of all. The paper's design (poles -10, -10 and -50 x 4,
    observers at 500 rad/s): Q(2, 10 t) = 1e-3 at t = 0.923 s.

    Raises TypeError for a controller that is not an IoLinearizingController, ValueError for a
    fraction outside (0, 1).
    """
    require_controller(controller)
    fraction = real(fraction, "fraction", positive=True)
    if not fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction!r}")
    from scipy.special import gammainccinv

    def slowest(rates) -> float:
        """Q(m, a t) = fraction for the groups of `rates` (decay rates) within 1 % of each other."""
        rates, t, i = sorted(rates), 0.0, 0
        while i < len(rates):
            j = i
            while j + 1 < len(rates) and rates[j + 1] <= rates[i] * 1.01:
                j += 1
            t = max(t, float(gammainccinv(j - i + 1, fraction)) / rates[i])
            i = j + 1
        return t

    worst = 0.0
    for poles, r in zip(controller.feedback_poles, controller.plant.relative_degree):
        rates = [-float(np.real(p)) for p in poles]
        if controller.reference_shaper is not None:
            rates += [float(controller.reference_shaper)] * (r + 1)
        worst = max(worst, slowest(rates))
    for poles in controller.observer_poles():
        worst = max(worst, slowest(-np.real(poles)))
    return worst

#: The notch sections' default quality Q (their -3 dB width is omega / Q).
NOTCH_QUALITY = 1.0

#: How residuals are compared (:class:`Detector`'s `baseline`): against the fault-free runs'
#: mean and spread, or against a baseline learned in each run.
BASELINES = ("population", "run")

#: The default learning window of ``baseline="run"`` [s], from the settling time: the warm-up
#: of the adapting baseline, the fitting window of the frozen one (``memory=None``).
LEARNING_TIME = {"adapting": 0.1, "frozen": 0.25}

#: The default memory of ``baseline="run"`` [s]: how long the adapting baseline remembers.
MEMORY = 0.01

#: A declaration that lets less than this fraction of a step through at some time after its
#: onset makes a channel blind (:class:`Detector` refuses it).
MIN_STEP_PASSAGE = 0.1

#: The step test of a sensor fault (:meth:`Detector.evaluate`): an innovation alarm is named a
#: sensor fault if at least this fraction of the innovation's largest departure around the alarm
#: happened in one sample (a measurement can jump; the plant's motion, which an actuator or a
#: parameter fault changes, cannot).
SENSOR_STEP_FRACTION = 0.5

#: The samples of the step test's window (see SENSOR_STEP_FRACTION): the largest one-sample
#: increment over the SENSOR_STEP_WINDOW samples before the alarm and as many after it, against
#: the largest departure there from the mean of the SENSOR_STEP_WINDOW samples before them.
SENSOR_STEP_WINDOW = 32

#: The squared cosine from which the signature test counts two candidates' signatures as
#: collinear in a run (:meth:`Detector.isolate`): it cannot tell them apart, whatever their R^2.
#: Measured on issue 25's scenario (a 2 N bias on u1 in 20 plants of the spread, 2026-12-24): the
#: mass change's and the bias's signatures have squared cosines 0.939-0.964 there, so 0.95 split
#: the pair and named the mass change as certain in 2 of 20 runs; at 0.9 they stay tied. The
#: signatures a 30 % loss on u2 is told apart from have at most 0.38.
COLLINEARITY = 0.9

#: The smallest threshold: a statistic that was 0 in every fault-free run alarms when positive.
_TINY = 1e-300


@dataclass(frozen=True)
class Alarm:
    """One alarm episode: residual channel `channel` above its threshold from `time` [s] on,
    for `duration` [s] (to the last sample in alarm)."""

    channel: str
    time: float
    duration: float


@dataclass(frozen=True)
class Isolation:
    """The signature test's ranking: candidate fault names with the fraction of the residual
    departure each explains (R^2, at most 1) and its fitted size, best first; `margin` is the
    R^2 lead the best needs over the second to be told apart from it."""

    candidates: Tuple[Tuple[str, float, float], ...]  # (name, r2, estimate)
    margin: float = 0.01
    #: candidates whose signature vanishes in d^ (they act outside the directions in which the
    #: disturbances enter, E), so the test cannot see them: e.g. a loss of effectiveness of an
    #: input that does not act where a disturbance does
    untestable: Tuple[str, ...] = ()
    #: per candidate (in the order of `candidates`), the squared cosine between its signature and
    #: the best one's over the run's window (1 for the best itself): how collinear they are
    overlaps: Tuple[float, ...] = ()
    #: the squared cosine from which two signatures count as collinear: the test cannot tell such
    #: candidates apart in this run, whatever their R^2 (noise and model error decide the order)
    collinearity: float = COLLINEARITY
    #: SensorBias candidates refuted by the step test: a bias of a sensor that an observer
    #: watches makes its innovation jump, and theirs did not around the alarm (not ranked)
    refuted: Tuple[str, ...] = ()

    @property
    def best(self) -> Optional[str]:
        return self.candidates[0][0] if self.candidates else None

    @property
    def tied(self) -> Tuple[str, ...]:
        """The candidates the test cannot tell apart from the best in this run (more than one:
        ambiguous): those within `margin` of its R^2, and those whose signature is collinear with
        its signature (squared cosine >= `collinearity`), e.g. a bias and a loss of effectiveness
        of one input while that input is nearly constant."""
        if not self.candidates:
            return ()
        top = self.candidates[0][1]
        overlaps = self.overlaps if len(self.overlaps) == len(self.candidates) else (0.0,) * len(self.candidates)
        return tuple(c[0] for c, o in zip(self.candidates, overlaps)
                     if c[1] >= top - self.margin or o >= self.collinearity)

    @property
    def ambiguous(self) -> bool:
        return len(self.tied) > 1


@dataclass(frozen=True)
class FdiReport:
    """What :meth:`Detector.evaluate` found in one run.

    Attributes
    ----------
    detected : bool
        Whether some watched residual channel crossed its threshold.
    detection_time : float or None
        The first such sample [s].
    delay : float or None
        detection_time - fault_time, when `fault_time` was given and the alarm came after it.
    channel : int or None
        The disturbance channel (index into ``plant.disturbance_names``) the fault is isolated
        to: the d^ channel with the largest statistic / threshold at the first alarm; None if
        the first alarm was an innovation (then `sensor` names the measured signal) or none.
    sensor : int or None
        The measured signal (index into ``plant.measurement_names``) whose innovation raised the
        first alarm, or None.
    residual : str or None
        The residual channel of the first alarm (``detector.channel_names``).
    alarms : tuple of Alarm
        Every alarm episode, per channel, in time order.
    isolation : Isolation or None
        The signature test (with ``evaluate(..., isolate=True)``).
    fault : str or None
        The isolated fault (with ``isolate=True``): ``SensorFault(<measured signal>)`` if an
        innovation raised the first alarm and passes the step test (`sensor_step` >=
        SENSOR_STEP_FRACTION: the measurement jumped, which no actuator or parameter fault makes
        it do); else the best candidate of the signature test if it explains at least `min_r2`
        (default 0.5) of the departure of d^ and no other comes tied with it (within the margin,
        or collinear: ``isolation.ambiguous``); else None (detected, not isolated: see
        ``isolation.tied``).
    sensor_step : float or None
        With ``isolate=True`` and an innovation's first alarm: the step test's value, the largest
        one-sample increment of that innovation over the SENSOR_STEP_WINDOW samples before the
        alarm and as many after it, divided by its largest departure there from the mean of the
        window before (1.00 measured for sensor biases on the paper's loop, which jump; at most
        0.04 for actuator biases, a 30 % loss on u2 and a mass change, whose innovations grow
        over many samples, with either baseline).
    """

    detected: bool
    detection_time: Optional[float]
    delay: Optional[float]
    channel: Optional[int]
    sensor: Optional[int]
    residual: Optional[str]
    alarms: Tuple[Alarm, ...]
    isolation: Optional[Isolation] = None
    fault: Optional[str] = None
    sensor_step: Optional[float] = None


class Detector:
    """A residual-based fault detector for one controller design (see the module docstring).

    Parameters
    ----------
    controller : IoLinearizingController
        The design whose runs are monitored (its model and observer kind).
    kind : {"cusum", "glr", "threshold"}, default "cusum"
    drift : float, default 0.5
        CUSUM's drift nu, in units of the channel's fault-free spread (>= 0): changes smaller
        than about 2 nu are not accumulated.
    window : int, default 32
        GLR's window W in samples, 1 .. ``pi_robust._core.MAX_GLR_WINDOW`` (128).
    settling_time : float, optional
        The monitor watches from this time on [s] (the loop's start-up transient is not a fault);
        calibration uses the same window. Default: :func:`design_settling_time` of `controller`,
        when its slowest closed-loop mode has decayed to SETTLING_FRACTION (the paper's design:
        0.923 s). Watching earlier puts the transient into the calibration: measured on the
        paper's loop (plants +-5 % in m and k, 200 calibration runs, 1 % false alarms), a 2 N bias
        on u1 was found within 100 ms in 2 of 20 runs from 0.5 s, in 20 of 20 from 0.923 s. A step
        of a reference signal at t > 0 starts the window over: from the first sample that sees it
        the monitor watches again only after `settling_time`, its detectors and baselines afresh
        (``result.info["reference_changes"]``; online and offline alike).
    channels : sequence of str or int, optional
        The residual channels to watch (names from :attr:`channel_names`, or indices); default
        all. The others are computed but never alarm.
    disturbance_frequencies : sequence of float, or mapping, optional
        The disturbances one knows about: sinusoids of these angular frequencies [rad/s], whose
        part is removed from the residuals before their statistic by a notch stage -- per
        frequency omega one second-order section, the matched z-transform of (s^2 + omega^2) /
        (s^2 + (omega / Q) s + omega^2) at unit gain at DC, so a step passes in the end
        (``fault_monitor.hpp``) -- started with the detector at `settling_time`, in its steady
        state for the first watched sample (the loop's start-up transient, orders of magnitude
        above the residuals' steady spread, never enters the notches' memory), by the same C++
        arithmetic offline (:meth:`evaluate`, :meth:`calibrate`) and online. A sequence applies to
        every residual channel; a mapping ``{channel: frequencies}`` (names from
        :attr:`channel_names`, or indices) to the channels it names. At most
        ``pi_robust._core.MAX_NOTCHES`` (8) per channel, each finite, > 0, declared once, and
        below the Nyquist rate pi / T of the residual sampling (checked where T is known: at
        :meth:`calibrate`, :meth:`evaluate`, :meth:`monitor_settings`). Default: none (the
        residuals unfiltered, as without the argument).
    baseline : {"population", "run"}, default "population"
        What a residual is compared with. "population": the fault-free runs' mean and spread (the
        calibration's), the declared frequencies removed by the notch stage. "run": a baseline
        learned in each run itself (``fault_monitor.hpp``): from `settling_time`, for
        `learning_time`, each channel fits a level and, per declared disturbance frequency, a
        sinusoid by least squares, then freezes it; the statistic's input is the departure from
        it over the fit's own residual spread, and the channel is not watched while it learns (a
        fault during the learning becomes part of the baseline). With a `memory` the baseline
        keeps adapting instead (exponentially weighted least squares, weights e^(-age / memory)),
        the statistic's input the a-priori residual -- each sample against the fit of the ones
        before it -- over its own running spread, and `learning_time` is the warm-up. Calibration
        is the same, so the false-alarm bound holds for this statistic. Measured on issue 25's
        scenario (docs/user_guide/faults.rst): with nothing declared and the defaults it finds
        the mass change 0.5 -> 0.6 kg that the population comparison cannot.
    learning_time : float, optional
        With ``baseline="run"``: the warm-up [s] (> 0) from `settling_time` of the adapting
        baseline (default LEARNING_TIME["adapting"], 0.1 s), or the fitting window of the frozen
        one (default 0.25 s).
    memory : float or None, default MEMORY (0.01)
        With ``baseline="run"``: the adapting baseline's memory [s] (> 0); None: fitted over
        `learning_time` and frozen.
    notch_quality : float, default NOTCH_QUALITY (1.0)
        The sections' Q (> 0): a notch's -3 dB width is omega / Q and its poles decay as
        e^(-omega t / (2 Q)). A narrower notch (larger Q) takes a step through with less dip but
        remembers the loop's start-up transient longer. A declaration whose cascade lets less than
        MIN_STEP_PASSAGE (10 %) of a step through at some time after its onset (on the
        continuous-time sections) is refused: it would make the channel blind to a step fault
        for that while.

    Raises
    ------
    TypeError, ValueError
        For an argument of the wrong type or out of range (the message names it).
    """

    def __init__(self, controller, kind: str = "cusum", *, drift: float = 0.5, window: int = 32,
                 settling_time: Optional[float] = None, channels=None, disturbance_frequencies=None,
                 notch_quality: float = NOTCH_QUALITY, baseline: str = "population",
                 learning_time: Optional[float] = None, memory: Optional[float] = MEMORY) -> None:
        require_controller(controller)
        if kind not in DETECTORS:
            raise ValueError(f"kind must be one of {sorted(DETECTORS)}, got {kind!r}")
        self._controller = controller
        self._design = design_fingerprint(controller.describe())  # what its statistics depend on
        self._kind = kind
        self._drift = real(drift, "drift", nonnegative=True)
        self._window = integer(window, "window", minimum=1)
        if self._window > _core.MAX_GLR_WINDOW:
            raise ValueError(f"window must be in [1, {_core.MAX_GLR_WINDOW}], got {self._window}")
        self._settling = design_settling_time(controller) if settling_time is None else \
            real(settling_time, "settling_time", nonnegative=True)
        core_type = controller._core_type
        plant = controller.plant
        self._offsets = list(core_type.observer_offsets)
        self._coords = list(core_type.observer_coordinates)
        self._nd = plant.n_disturbances
        self._names = tuple([f"d_hat:{n}" for n in plant.disturbance_names]
                            + [f"innovation:{plant.measurement_names[c]}" for c in self._coords])
        n = len(self._names)
        if channels is None:
            watched = np.ones(n, dtype=bool)
        else:
            watched = np.zeros(n, dtype=bool)
            if isinstance(channels, (str, int)):
                raise TypeError("channels must be a sequence of channel names or indices, e.g. ['d_hat:d2']")
            for c in channels:
                watched[self._channel_index(c, "channels")] = True
            if not watched.any():
                raise ValueError("channels must name at least one residual channel")
        self._watched = watched
        if baseline not in BASELINES:
            raise ValueError(f"baseline must be one of {list(BASELINES)}, got {baseline!r}")
        self._baseline = baseline
        self._memory = None if memory is None else real(memory, "memory", positive=True)
        if learning_time is None:
            learning_time = LEARNING_TIME["frozen" if self._memory is None else "adapting"]
        self._learning_time = real(learning_time, "learning_time", positive=True)
        self._notch_quality = real(notch_quality, "notch_quality", positive=True)
        self._notch = self._declared_frequencies(disturbance_frequencies)
        self._mean = np.zeros(n)
        self._scale = np.ones(n)
        # the raw residuals' fault-free mean and spread (before any notch stage): the signature test's
        # weights (calibrate sets them)
        self._isolation_mean, self._isolation_scale = np.zeros(n), np.ones(n)
        self._threshold = np.full(n, np.inf)
        self._period: Optional[float] = None   # the residual sample period of the calibration runs
        self._sampled: Optional[bool] = None  # calibrated on sampled (True) or continuous (False) runs
        self._calibration: Optional[dict] = None

    def _channel_index(self, c, where: str) -> int:
        if isinstance(c, str):
            if c not in self._names:
                raise ValueError(f"{where}: no residual channel {c!r}; valid: {list(self._names)}")
            return self._names.index(c)
        i = integer(c, f"{where} entry", minimum=0)
        if i >= len(self._names):
            raise ValueError(f"{where}: index must be in [0, {len(self._names)}), got {i}")
        return i

    def _declared_frequencies(self, declared) -> np.ndarray:
        """The notch stage's frequencies [rad/s] per channel (rows, 0-padded; (n, 0): none), from
        the `disturbance_frequencies` argument, checked (see the class docstring)."""
        n, where = len(self._names), "disturbance_frequencies"
        per_channel: List[List[float]] = [[] for _ in range(n)]
        if declared is None:
            return np.zeros((n, 0))
        if isinstance(declared, (str, bytes)) or is_real_scalar(declared):
            raise TypeError(f"{where} must be a sequence of frequencies [rad/s] (e.g. [5.0, 10.0]) or a mapping "
                            f"{{channel: frequencies}}, got {declared!r}")
        if isinstance(declared, Mapping):
            items = [(self._channel_index(c, where), f) for c, f in declared.items()]
        else:
            items = [(i, declared) for i in range(n)]
        for i, freqs in items:
            label = f"{where}[{self._names[i]!r}]" if isinstance(declared, Mapping) else where
            if isinstance(freqs, (str, bytes)) or is_real_scalar(freqs):
                raise TypeError(f"{label} must be a sequence of frequencies [rad/s], got {freqs!r}")
            values = [real(f, f"{label} entry", positive=True) for f in freqs]
            if len(set(values)) != len(values):
                raise ValueError(f"{label}: a frequency is declared twice in {values} (one notch per frequency)")
            if len(values) > _core.MAX_NOTCHES:
                raise ValueError(f"{label}: at most {_core.MAX_NOTCHES} frequencies per residual channel, got "
                                 f"{len(values)}")
            per_channel[i] = values
        width = max(len(v) for v in per_channel)
        out = np.zeros((n, width))
        for i, v in enumerate(per_channel):
            out[i, :len(v)] = v
        blind: Dict[Tuple[float, ...], List[str]] = {}
        for i, v in enumerate(per_channel):
            if v:
                blind.setdefault(tuple(v), []).append(self._names[i])
        for freqs, names in (blind.items() if self._baseline == "population" else ()):  # notches only
            low, when = _step_passage(freqs, self._notch_quality)
            if low < MIN_STEP_PASSAGE:
                raise ValueError(
                    f"{where}: the notches at {list(freqs)} rad/s with notch_quality={self._notch_quality!r} make "
                    f"channel{'s' if len(names) > 1 else ''} {', '.join(names)} blind to a step fault: a step passes "
                    f"at {low:.3g} of its size {when:.3g} s after its onset (at least {MIN_STEP_PASSAGE} is needed); "
                    f"declare fewer or farther apart frequencies, or a larger notch_quality (narrower notches)")
        return out

    def _notch_theta(self, period: float, where: str) -> np.ndarray:
        """The notch stage in radians per sample at residual sample period `period`; ValueError
        for a declared frequency at or above the Nyquist rate pi / period."""
        if self._notch.size:
            nyquist = math.pi / period
            top = float(self._notch.max())
            if top >= nyquist:
                raise ValueError(
                    f"disturbance_frequencies: {top!r} rad/s is at or above the Nyquist rate pi / T = {nyquist:.6g} "
                    f"rad/s of the residuals sampled every T = {period!r} s ({where}); declare frequencies below it")
        return np.ascontiguousarray(self._notch * period)

    # ---- description --------------------------------------------------------------------

    @property
    def kind(self) -> str:
        return self._kind

    @property
    def controller(self) -> IoLinearizingController:
        return self._controller

    @property
    def channel_names(self) -> Tuple[str, ...]:
        """The residual channels: ``d_hat:<disturbance>`` per disturbance channel, then
        ``innovation:<measured signal>`` per observer."""
        return self._names

    @property
    def calibrated(self) -> bool:
        return self._calibration is not None

    @property
    def mean(self) -> np.ndarray:
        return self._mean.copy()

    @property
    def scale(self) -> np.ndarray:
        return self._scale.copy()

    @property
    def thresholds(self) -> np.ndarray:
        """Per channel, on the statistic (inf: not watched)."""
        return self._threshold.copy()

    @property
    def calibration(self) -> Optional[dict]:
        """What calibration used and found: runs, false_alarm_rate, the score quantile, the
        sample period, per-run scores."""
        return None if self._calibration is None else copy.deepcopy(self._calibration)

    def __repr__(self) -> str:
        state = "calibrated" if self.calibrated else "not calibrated"
        base = ", baseline learned in the run" if self._baseline == "run" else ""
        return f"Detector({self._kind!r}, {len(self._names)} channels{base}, {state})"

    @property
    def disturbance_frequencies(self) -> Dict[str, Tuple[float, ...]]:
        """The declared disturbance frequencies [rad/s] per residual channel (channels with
        none are left out; empty: no notch stage)."""
        return {self._names[i]: tuple(float(f) for f in row if f != 0) for i, row in enumerate(self._notch)
                if np.any(row != 0)}

    @property
    def notch_quality(self) -> float:
        return self._notch_quality

    def notch_sections(self, sample_time: float) -> Dict[str, List[Tuple[np.ndarray, np.ndarray]]]:
        """The notch stage's sections at residual sample period `sample_time` per channel that
        has one: a list of ``(b, a)`` coefficient arrays, H(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 +
        a1 z^-1 + a2 z^-2), as ``scipy.signal.lfilter`` takes them, in the order the cascade runs
        them (computed by the C++ monitor's own function). Empty with ``baseline="run"`` (the
        declared frequencies are the baseline's, not notched).

        Before calibration any `sample_time` > 0 is taken (to design the stage); once calibrated,
        only the residual sample period of the calibration runs (ValueError otherwise, as
        :meth:`monitor_settings` raises; a float32 of it is taken as that period)."""
        if self.calibrated:
            ts = self._calibrated_sample_time(sample_time, online=False)
        else:
            ts = real(sample_time, "sample_time", positive=True)
        theta = self._notch_theta(ts, "notch_sections")
        out = {}
        if self._baseline == "run":
            return out
        for i, row in enumerate(theta):
            secs = [tuple(np.array(c) for c in _core.notch_section(float(th), self._notch_quality)) for th in row if th != 0]
            if secs:
                out[self._names[i]] = secs
        return out

    @property
    def settling_time(self) -> float:
        """The time from which the monitor watches [s]."""
        return self._settling

    def _start_sample(self, period: float) -> int:
        return int(math.ceil(self._settling / period - 1e-9))

    def _baseline_samples(self, period: float) -> int:
        """The learning window in samples of `period` (0: the population normalization)."""
        return max(1, int(round(self._learning_time / period))) if self._baseline == "run" else 0

    def _baseline_memory(self, period: float) -> float:
        """The adapting baseline's memory in samples of `period` (0: frozen, or no baseline)."""
        return self._memory / period if self._baseline == "run" and self._memory is not None else 0.0

    @property
    def memory(self) -> Optional[float]:
        """With ``baseline="run"``: the adapting baseline's memory [s]; None: frozen."""
        return self._memory

    @property
    def baseline(self) -> str:
        """"population" (each residual normalized by the fault-free runs' mean and spread) or
        "run" (a baseline learned in each run itself, see the class docstring)."""
        return self._baseline

    @property
    def learning_time(self) -> float:
        """With ``baseline="run"``: how long the baseline learns, from the settling time [s]."""
        return self._learning_time

    # ---- residuals ----------------------------------------------------------------------

    def _check_result(self, result, where: str = "result") -> None:
        _require_result(result, where)
        plant = self._controller.plant
        info = result.info
        same = (info.get("plant", {}).get("type") == type(plant).__name__
                and list(info.get("state_names", [])) == list(plant.state_names)
                and list(info.get("measurement_names", [])) == list(plant.measurement_names)
                and list(info.get("disturbance_names", [])) == list(plant.disturbance_names))
        if not same:
            raise ValueError(
                f"{where} is a run of another model ({info.get('plant', {}).get('type')!r}, states "
                f"{info.get('state_names')}, measured {info.get('measurement_names')}) than this detector's "
                f"({type(plant).__name__}, states {list(plant.state_names)}, measured "
                f"{list(plant.measurement_names)})")
        if info.get("observer") != self._controller.observer:
            raise ValueError(f"{where} was run with the {info.get('observer')!r} observer, this detector watches "
                             f"the {self._controller.observer!r} design")
        if result.z.shape[0] != self._controller._core_type.NZ:
            raise ValueError(f"{where} has {result.z.shape[0]} observer states, this detector's design "
                             f"{self._controller._core_type.NZ}: a run of another design")
        ran = info.get("controller")
        if isinstance(ran, Mapping):  # (a result saved before the design was recorded: not checked)
            differ = design_differences(design_fingerprint(ran), self._design)
            if differ:
                raise ValueError(f"{where} is a run of another design of this model: its {', '.join(differ)} differ "
                                 "from this detector's controller (calibrate a detector for that design)")

    @staticmethod
    def _sampling(result) -> Tuple[float, bool, slice]:
        """The residual sample period of a run, whether it is sampled, and the rows that are
        samples."""
        _require_result(result, "result")
        info = result.info
        dt, every, ts = info["dt"], info["record_every"], info.get("sample_time")
        if ts is None:
            return dt * every, False, slice(None)
        n_sample = int(round(ts / dt))
        if n_sample % every:
            raise ValueError(
                f"result: recorded every {every} steps, which does not divide the sample time ({n_sample} steps "
                f"of dt): simulate with a record_every that divides it (e.g. 1) to evaluate a sampled run")
        return ts, True, slice(None, None, n_sample // every)

    def residuals(self, result, *, filtered: bool = False) -> Tuple[np.ndarray, np.ndarray]:
        """The residual channels of a recorded run, at its samples (every record of a
        continuous-time run): ``(t, R)`` with R shaped (channels, samples). An innovation whose
        measurement is missing (NaN) is NaN. With ``filtered=True`` after the notch stage of the
        declared disturbance frequencies (at the run's own sample period, from the settling time
        on; the samples before it as they are), as the monitor's statistics see them."""
        filtered = boolean(filtered, "filtered")
        period = self._sampling(result)[0] if filtered else None
        t, r, restarts = self._residuals(result)
        return t, (self._filtered(r, period, "residuals", restarts) if filtered else r)

    def _residuals(self, result) -> Tuple[np.ndarray, np.ndarray, List[int]]:
        """(t, R, restarts): the residuals of :meth:`residuals` and the samples at which the run's
        reference changed (the loop's ``info["reference_changes"]``), where the monitor's settling
        window started over."""
        self._check_result(result)
        period, _, rows = self._sampling(result)
        t = np.asarray(result.t)[rows]
        y, z = np.asarray(result.y)[:, rows], np.asarray(result.z)[:, rows]
        innov = np.array([y[c] - z[o] for c, o in zip(self._coords, self._offsets)])
        r = np.vstack([np.asarray(result.d_hat)[:, rows], innov])
        changes = np.asarray(result.info.get("reference_changes") or [], dtype=float)
        # the loop's instants themselves: the first sample at or after each is the one that saw it
        restarts = sorted({int(k) for k in np.searchsorted(t, changes, side="left") if 0 < k < t.size})
        return t, r, restarts

    def _watched_samples(self, samples: int, period: float, restarts: Sequence[int]) -> np.ndarray:
        """Which of `samples` samples the monitor watches: from the settling time on, and after
        each restart (a reference change) again only from the settling time after it (the C++
        monitor's own rule, _core.monitor_watched)."""
        return _core.monitor_watched(samples, self._start_sample(period), list(restarts))

    def _step_test(self, row: np.ndarray, k: int, restarts: Sequence[int], period: float) -> float:
        """The step test (SENSOR_STEP_FRACTION) of one residual row, sampled every `period`, at
        sample `k`, its windows beginning where that stretch of watching began."""
        unwatched = np.flatnonzero(~self._watched_samples(row.size, period, restarts)[:k + 1])
        return _step_fraction(row, k, int(unwatched[-1]) + 1 if unwatched.size else 0)

    def _filtered(self, r: np.ndarray, period: float, where: str, restarts: Sequence[int] = ()) -> np.ndarray:
        """Residuals (channels x samples) after the notch stage, from the settling time on (and
        again from the settling time after each restart), by the monitor's own arithmetic (r
        itself when nothing is declared)."""
        if not self._notch.size or self._baseline == "run":
            return r
        return _core.monitor_filter(np.ascontiguousarray(r), self._notch_theta(period, where), self._notch_quality,
                                    self._start_sample(period), list(restarts))

    def statistics(self, result) -> Tuple[np.ndarray, np.ndarray]:
        """The detector statistics of a recorded run, ``(t, S)`` (channels x samples), zero
        before the settling time: exactly what the online monitor computes from the same
        samples."""
        self._require_calibrated()
        self._check_sampling(result)
        t, r, restarts = self._residuals(result)
        return t, self._statistics(r, self._period, restarts=restarts)

    def _statistics(self, r: np.ndarray, period: float, mean=None, scale=None,
                    restarts: Sequence[int] = ()) -> np.ndarray:
        return _core.monitor_statistics(np.ascontiguousarray(r), self._mean if mean is None else mean,
                                        self._scale if scale is None else scale, DETECTORS[self._kind],
                                        self._drift, self._window, self._start_sample(period),
                                        self._notch_theta(period, "the statistics"), self._notch_quality,
                                        self._baseline_samples(period), self._baseline_memory(period),
                                        list(restarts))

    def _require_calibrated(self) -> None:
        if not self.calibrated:
            raise ValueError("this detector is not calibrated: call detector.calibrate(fault_free_runs, "
                             "false_alarm_rate=...) first")

    def _check_sampling(self, result, where: str = "result") -> None:
        period, sampled, _ = self._sampling(result)
        if sampled != self._sampled or not math.isclose(period, self._period, rel_tol=1e-9):
            what = lambda s, p: f"{'runs sampled' if s else 'continuous-time runs recorded'} every {p!r} s"
            raise ValueError(f"{where}: the detector was calibrated on {what(self._sampled, self._period)}, this run "
                             f"is one of {what(sampled, period)}: the statistics depend on the sample period")

    # ---- calibration ----------------------------------------------------------------------

    def calibrate(self, fault_free_runs, false_alarm_rate: float = 0.01, *, t_final: Optional[float] = None,
                  dt: Optional[float] = None, threads: Optional[int] = None) -> "Detector":
        """Set mean, scale and thresholds from fault-free runs for a false-alarm rate.

        Parameters
        ----------
        fault_free_runs : sequence of SimulationResult, a BatchResult, or sequence of Scenario
            Recorded runs (all of this detector's model and observer, all sampled alike), the
            results of a :func:`~pi_robust.batch.simulate_batch` run with ``record_every``, or
            sampled scenarios, which are run here on C++ threads (two passes: the residual
            moments, then the statistics' peaks, computed online by the monitor itself; no
            trajectory is kept) with `t_final` and `dt`.
        false_alarm_rate : float, default 0.01
            alpha in (0, 1): the probability that a fault-free run like these raises an alarm.
            Needs at least ceil((1 - alpha) / alpha) runs.

        Returns
        -------
        Detector
            self, calibrated.

        Raises
        ------
        ValueError
            A rate outside (0, 1); too few runs for it; a run of another model or observer, or
            sampled otherwise than the others; a run with no sample after the settling time; a
            scenario without a sample time.
        """
        alpha = real(false_alarm_rate, "false_alarm_rate")
        if not 0.0 < alpha < 1.0:
            raise ValueError(f"false_alarm_rate must be in (0, 1), got {alpha!r}")
        if isinstance(fault_free_runs, BatchResult):
            runs = list(fault_free_runs.results)
            if any(r is None for r in runs):
                raise ValueError("fault_free_runs: the batch holds no trajectories (or a diverged run): run "
                                 "simulate_batch with record_every=1, or pass the scenarios themselves")
        elif isinstance(fault_free_runs, (SimulationResult, Scenario)):
            raise TypeError("fault_free_runs must be a sequence of runs (one run cannot support a rate)")
        else:
            try:
                runs = list(fault_free_runs)
            except TypeError:
                raise TypeError("fault_free_runs must be a sequence of SimulationResult or Scenario, or a "
                                f"BatchResult, got {type(fault_free_runs).__name__}") from None
        if not runs:
            raise ValueError("fault_free_runs is empty")
        needed = math.ceil((1.0 - alpha) / alpha - 1e-12)
        if len(runs) < needed:
            raise ValueError(f"fault_free_runs: {len(runs)} runs cannot support false_alarm_rate={alpha!r}: it "
                             f"needs at least {needed} runs (ceil((1 - alpha) / alpha))")
        if all(isinstance(r, Scenario) for r in runs):
            peaks, period, mean, scale, raw_mean, raw = self._peaks_from_scenarios(runs, t_final, dt, threads)
            sampled = True
        elif any(isinstance(r, Scenario) for r in runs):
            raise TypeError("fault_free_runs mixes Scenario and SimulationResult entries")
        else:
            peaks, period, sampled, mean, scale, raw_mean, raw = self._peaks_from_results(runs)
        watched = self._watched & (scale > 0) & np.isfinite(scale)
        if not watched.any():
            raise ValueError("fault_free_runs: no watched residual channel varies in these runs (all spreads are "
                             "zero): nothing to calibrate on")
        # each channel's peaks in units of their median (the largest, if most runs peak at 0; a
        # channel whose statistic stays 0 in every run alarms on any positive value)
        median = np.median(peaks, axis=0)
        top = np.max(peaks, axis=0)
        norm = np.where(median > 0, median, np.where(top > 0, top, _TINY))
        scores = np.max(peaks[:, watched] / norm[watched], axis=1)
        n = len(scores)
        k = math.ceil((1.0 - alpha) * (n + 1) - 1e-9)
        q = float(np.sort(scores)[k - 1])
        self._mean = mean
        self._scale = np.where(watched, scale, 1.0)
        self._isolation_mean = np.where(np.isfinite(raw_mean), raw_mean, 0.0)
        self._isolation_scale = np.where((raw > 0) & np.isfinite(raw), raw, 1.0)
        self._threshold = np.where(watched, np.maximum(q * norm, _TINY), np.inf)
        self._period, self._sampled = float(period), bool(sampled)
        self._calibration = {"runs": n, "false_alarm_rate": alpha, "order_statistic": k, "score_threshold": q,
                             "sample_period": float(period), "sampled": bool(sampled),
                             "scores": scores.tolist(), "peak_norm": norm.tolist()}
        return self

    def _peaks_from_results(self, runs):
        period = sampled = None
        residuals, seen = [], []
        for i, r in enumerate(runs):
            where = f"fault_free_runs[{i}]"
            self._check_result(r, where)
            p, s, _ = self._sampling(r)
            if period is None:
                period, sampled = p, s
            elif s != sampled or not math.isclose(p, period, rel_tol=1e-9):
                raise ValueError(f"{where} is sampled every {p!r} s ({'sampled' if s else 'continuous'}), the first "
                                 f"run every {period!r} s: calibrate on runs sampled alike")
            t, res, restarts = self._residuals(r)
            watched = self._watched_samples(res.shape[1], period, restarts)
            if not watched.any():
                raise ValueError(f"{where} has no sample after settling_time = {self._settling!r} s (after its "
                                 "start and after each reference change)")
            residuals.append((res, restarts, watched))
            # the moments are those of what the statistic sees: the watched residuals after the notch stage
            seen.append(self._filtered(res, period, "calibrate", restarts)[:, watched])
        pooled = np.hstack(seen)
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(pooled, axis=1)
            scale = np.nanstd(pooled, axis=1)
            unfiltered = np.hstack([res[:, watched] for res, _, watched in residuals])
            raw_mean, raw = np.nanmean(unfiltered, axis=1), np.nanstd(unfiltered, axis=1)
        mean = np.where(np.isfinite(mean), mean, 0.0)
        safe = np.where((scale > 0) & np.isfinite(scale), scale, 1.0)
        peaks = np.array([self._statistics(res, period, mean, safe, restarts)[:, watched].max(axis=1)
                          for res, restarts, watched in residuals])
        return peaks, period, sampled, mean, np.where(np.isfinite(scale), scale, 0.0), raw_mean, raw

    def _peaks_from_scenarios(self, scenarios, t_final, dt, threads):
        if t_final is None or dt is None:
            raise ValueError("calibrating from scenarios needs t_final and dt (the runs are simulated here)")
        ts = {s.sample_time for s in scenarios}
        if None in ts:
            raise ValueError("fault_free_runs: a scenario without a sample_time: the online monitor runs in the "
                             "sampled controller's step (calibrate continuous-time runs from their results)")
        if len(ts) != 1:
            raise ValueError(f"fault_free_runs: the scenarios have different sample times {sorted(ts)}: calibrate "
                             "on runs sampled alike")
        period = ts.pop()
        self._notch_theta(period, "calibrate")
        for i, s in enumerate(scenarios):
            if s.controller.plant.__class__ is not self._controller.plant.__class__ or \
                    s.controller.observer != self._controller.observer or \
                    getattr(s.plant, "_core_module", None) is not self._controller.plant._core_module:
                raise ValueError(f"fault_free_runs[{i}] is a scenario of another model or observer than this "
                                 "detector's")
            differ = design_differences(design_fingerprint(s.controller.describe()), self._design)
            if differ:
                raise ValueError(f"fault_free_runs[{i}] is a scenario of another design of this model: its "
                                 f"{', '.join(differ)} differ from this detector's controller")
        n = len(self._names)

        def run(mean, scale, notch=True):
            """The scenarios with a provisional monitor (no threshold): its final state per run."""
            probe = self._provisional({"mean": mean, "scale": scale, "threshold": np.full(n, np.inf)}, period,
                                      notch=notch)
            out = simulate_batch([_with_monitor(s, probe) for s in scenarios], t_final=t_final, dt=dt,
                                 threads=threads, settling_time=0.0, progress=False)  # (metrics unused)
            if np.any(out.table["diverged"]):
                bad = int(np.flatnonzero(out.table["diverged"])[0])
                raise ValueError(f"fault_free_runs[{bad}] diverged: {out.table['message'][bad]}")
            return out.info["monitor"]

        def moments(data):
            """The watched residuals' mean and spread over all runs, from the monitors' sums."""
            count = np.maximum(data["residual_count"].sum(axis=0), 1)
            mean = data["residual_sum"].sum(axis=0) / count
            return mean, np.sqrt(np.maximum(data["residual_sum_squares"].sum(axis=0) / count - mean**2, 0.0))

        # pass 1: the moments of what the statistic sees (after the notch stage, if any)
        data = run(np.zeros(n), np.ones(n))
        if np.any(data["residual_count"].sum(axis=0)[self._watched] == 0):
            raise ValueError(f"fault_free_runs have no sample after settling_time = {self._settling!r} s")
        mean, scale = moments(data)
        # the raw residuals' moments (the signature test's): pass 1's, unless a notch stage ran
        raw_mean, raw = moments(run(np.zeros(n), np.ones(n), notch=False)) \
            if self._notch.size and self._baseline == "population" else (mean, scale)
        # pass 2: the statistics' peaks with the fault-free normalization
        peaks = run(mean, np.where(scale > 0, scale, 1.0))["peak_statistic"]
        return peaks, period, mean, scale, raw_mean, raw

    def _provisional(self, settings: dict, period: float, notch: bool = True) -> "Detector":
        """A copy with the monitor `settings` during calibration (without the notch stage: the
        raw residuals)."""
        d = copy.copy(self)
        if not notch:
            d._notch = self._declared_frequencies(None)
        d._mean, d._scale, d._threshold = settings["mean"], settings["scale"], settings["threshold"]
        d._period, d._sampled, d._calibration = period, True, {"provisional": True}
        return d

    # ---- online ---------------------------------------------------------------------------

    def _calibrated_sample_time(self, sample_time, online: bool = True) -> float:
        """The calibration's residual sample period, if `sample_time` is it (to 1e-6 relative,
        monitoring.SAMPLE_TIME_RTOL: a float32 of it is the same period, as monitoring.resolve
        takes the settings handed out here); else ValueError. `online`: the calibration must also
        be on sampled runs (the online monitor runs in the sampled controller's step). The check
        of every Detector method that takes a sample time."""
        ts = real(sample_time, "sample_time", positive=True)
        if (online and not self._sampled) or not math.isclose(ts, self._period, rel_tol=SAMPLE_TIME_RTOL):
            raise ValueError(
                f"sample_time: the detector was calibrated on "
                f"{'sampled runs' if self._sampled else 'continuous-time runs'} with period {self._period!r} s; the "
                f"online monitor needs a calibration on runs sampled every {ts!r} s (the statistics depend on it)")
        return self._period

    def monitor_settings(self, sample_time: float) -> MonitorSettings:
        """The online monitor of a sampled controller at `sample_time`: what ``simulate(...,
        monitor=detector)``, a :class:`~pi_robust.batch.Scenario` and a design file carry.

        Raises ValueError if the detector is not calibrated, or was calibrated for another
        sample time (or on continuous-time runs). A sample time within 1e-6 (relative) of the
        calibration's (``np.float32(1e-4)`` for 1e-4) is that sample time: the settings carry the
        calibration's."""
        self._require_calibrated()
        ts = self._calibrated_sample_time(sample_time)
        plant = self._controller.plant
        self._notch_theta(ts, "monitor_settings")
        return MonitorSettings(self._kind, self._mean, self._scale, self._threshold, self._drift, self._window,
                               self._start_sample(ts), ts, self._controller.observer, self._names,
                               getattr(plant, "_core_module", None), self._notch, self._notch_quality,
                               self._baseline_samples(ts), self._baseline_memory(ts),
                               self._design)

    def settings(self, sample_time: float) -> dict:
        """The monitor settings for a sampled controller at `sample_time` as a dict: kind, mean,
        scale, threshold, drift, window, start_sample, notch_frequencies, notch_quality,
        baseline_samples, baseline_memory (see :meth:`monitor_settings`)."""
        return self.monitor_settings(sample_time).as_dict()

    # ---- evaluation -----------------------------------------------------------------------

    def evaluate(self, result, *, fault_time: Optional[float] = None, isolate: bool = False,
                 min_r2: float = 0.5, margin: float = 0.01, candidates: Optional[Sequence[str]] = None,
                 collinearity: float = COLLINEARITY) -> FdiReport:
        """Run the detectors over a recorded run (see :class:`FdiReport`).

        Parameters
        ----------
        result : SimulationResult
            A run of this detector's model and observer, sampled like the calibration runs.
        fault_time : float, optional
            The fault's onset, for the reported delay.
        isolate : bool, default False
            Also run the signature test (:meth:`isolate`) after the first alarm, and name the
            isolated fault (``report.fault``).
        min_r2 : float, default 0.5
            The fraction of the departure a signature must explain to be named the fault, in
            [0, 1].
        margin : float, default 0.01
            The R^2 lead the best signature needs over the next one, in [0, 1) (R^2 lies in
            [0, 1]: a margin of 1 would tie every candidate).
        candidates : sequence of str, optional
            The fault families the signature test considers (see :meth:`isolate`).
        collinearity : float, default COLLINEARITY (0.9)
            The squared cosine from which two signatures count as collinear in the run: such
            candidates are tied (ambiguous), whatever their R^2 (see :meth:`isolate`); in (0, 1]
            (0 would tie every candidate).

        Raises
        ------
        TypeError
            `result` is not one SimulationResult (a BatchResult: pass one of its ``results``);
            `isolate` is not a bool; an option of the wrong type.
        ValueError
            An uncalibrated detector, a run of another design or sampled otherwise than the
            calibration runs, an option out of its range, empty `candidates`.
        """
        self._require_calibrated()
        self._check_sampling(result)
        end = float(np.asarray(result.t)[-1])
        if fault_time is not None:
            fault_time = real(fault_time, "fault_time", nonnegative=True)
            if fault_time > end + 1e-12:
                raise ValueError(f"fault_time must lie within the run (it ends at {end!r} s), got {fault_time!r}")
        watched = self._settling + (self._learning_time if self._baseline == "run" else 0.0)
        if end < watched - 1e-12:
            raise ValueError(f"result: the run ends at {end!r} s, before the detector watches (from {watched!r} s: "
                             "its settling time" + (" and the baseline's learning" if self._baseline == "run" else "")
                             + "): simulate longer")
        isolate = boolean(isolate, "isolate")
        min_r2 = real(min_r2, "min_r2")
        if not 0.0 <= min_r2 <= 1.0:
            raise ValueError(f"min_r2 must be a fraction of the departure in [0, 1], got {min_r2!r}")
        margin, collinearity = _margin_and_collinearity(margin, collinearity)
        if candidates is not None:
            candidates = _names(candidates, "candidates", "fault family names (e.g. ['ActuatorBias'])")
        t, r, restarts = self._residuals(result)
        s = self._statistics(r, self._period, restarts=restarts)
        over = s > self._threshold[:, None]
        alarms: List[Alarm] = []
        for c in range(over.shape[0]):
            idx = np.flatnonzero(over[c])
            if idx.size == 0:
                continue
            breaks = np.flatnonzero(np.diff(idx) > 1)
            starts = np.concatenate([[idx[0]], idx[breaks + 1]])
            ends = np.concatenate([idx[breaks], [idx[-1]]])
            alarms += [Alarm(self._names[c], float(t[a]), float(t[b] - t[a])) for a, b in zip(starts, ends)]
        alarms.sort(key=lambda a: (a.time, a.channel))
        any_over = over.any(axis=0)
        if not any_over.any():
            return FdiReport(False, None, None, None, None, None, tuple(alarms))
        k = int(np.flatnonzero(any_over)[0])
        ratio = np.where(over[:, k], s[:, k] / self._threshold, -np.inf)
        c = int(np.argmax(ratio))
        detection = float(t[k])
        delay = None if fault_time is None or detection < fault_time else detection - fault_time
        channel = c if c < self._nd else None
        sensor = None if c < self._nd else self._coords[c - self._nd]
        iso, fault, step = None, None, None
        if isolate:
            if np.count_nonzero(np.asarray(result.t) >= detection - 1e-12) >= 2:
                iso = self.isolate(result, after=detection, margin=margin, candidates=candidates,
                                   collinearity=collinearity)
            else:  # an alarm at the run's last sample: nothing after it to fit a signature to
                iso = Isolation((), margin, (), (), collinearity)
            explained = bool(iso.candidates) and iso.candidates[0][1] >= min_r2
            if sensor is not None:
                step = self._step_test(r[c], k, restarts, self._period)
            if step is not None and step >= SENSOR_STEP_FRACTION:
                fault = f"SensorFault({self._controller.plant.measurement_names[sensor]})"
            elif explained and not iso.ambiguous:
                fault = iso.candidates[0][0]
        return FdiReport(True, detection, delay, channel, sensor, self._names[c], tuple(alarms), iso, fault, step)

    def isolate(self, result, *, after: float, window: float = 0.5, points: int = 400,
                parameters: Optional[Sequence[str]] = None, candidates: Optional[Sequence[str]] = None,
                margin: float = 0.01, collinearity: float = COLLINEARITY) -> Isolation:
        """The signature test: which candidate fault explains the departure of d^ after `after`.

        Over [after, after + window] (at most `points` samples), the departure Delta(t) = d^(t) -
        mean of the fault-free runs is fitted, channel by channel weighted by the fault-free
        spread -- both of the raw residuals, before any notch stage: the same test whether
        disturbance frequencies were declared or not -- by theta * s_h(t) for each candidate h,
        with s_h the change of the equivalent disturbance per unit fault at the estimated state
        x^(t) and input u(t):

        - ``ParameterChange(p)``: E^+ (f(x^, u; p + dp) - f(x^, u; p)) / dp (f the dynamics of the
          controller's nominal model, E = df/dd its disturbance input matrix);
        - ``ActuatorGain(u_j)``: E^+ (df/du_j) u_j (theta: factor - 1);
        - ``ActuatorBias(u_j)``: E^+ (df/du_j);
        - ``SensorBias(x_i)`` for a measured state x_i: E^+ (df/dx_i) (the model evaluated at a
          displaced state; theta: minus the bias).

        A sensor bias makes the innovation of that sensor jump, if an observer watches it: a
        ``SensorBias(x_i)`` candidate whose innovation fails the step test around `after` (the
        largest one-sample increment under SENSOR_STEP_FRACTION of the largest departure, see
        :attr:`FdiReport.sensor_step`) is refuted (``Isolation.refuted``) and not ranked.

        Candidates are ranked by ``R^2 = 1 - |Delta - theta s_h|^2 / |Delta|^2``. `candidates`
        restricts the families (e.g. ``["ParameterChange"]``: which parameter changed, the
        structural-health question), `parameters` the parameters. The test tells the best
        candidate apart from another only if it leads it by `margin` in R^2 *and* their
        signatures are not collinear over the window: squared cosine (in the same weighted inner
        product) below `collinearity`; otherwise both are in :attr:`Isolation.tied` and the
        result is ambiguous (a bias and a mass change that shift d^ alike in this run are never
        told apart by which fits 1 % better). `margin` lies in [0, 1), `collinearity` in (0, 1];
        `parameters` and `candidates`, if given, are non-empty sequences of names (not a str).
        """
        self._require_calibrated()
        self._check_result(result)
        after = real(after, "after", nonnegative=True)
        window = real(window, "window", positive=True)
        points = integer(points, "points", minimum=2)
        if parameters is not None:
            parameters = _names(parameters, "parameters", "parameter names (e.g. ['m', 'k'])")
        if candidates is not None:
            candidates = _names(candidates, "candidates", "fault family names (e.g. ['ActuatorBias'])")
        margin, collinearity = _margin_and_collinearity(margin, collinearity)
        t = np.asarray(result.t)
        if t[-1] < after - 1e-12:
            raise ValueError(f"result: the run ends at {float(t[-1])!r} s, before after = {after!r} s: give an after "
                             "within the run (e.g. the detection time)")
        sel = np.flatnonzero((t >= after - 1e-12) & (t <= after + window + 1e-12))
        if sel.size < 2:
            raise ValueError(f"after: no samples of the run in [{after!r}, {after + window!r}]")
        sel = sel[np.unique(np.linspace(0, sel.size - 1, min(points, sel.size)).round().astype(int))]
        # the signatures come from what the monitor knows: the controller's nominal model (the
        # true plant's parameters, recorded in the result, are not used)
        nominal = self._controller.plant
        params = nominal.parameters
        names = list(nominal.parameters) if parameters is None else list(parameters)
        families = ("ParameterChange", "ActuatorGain", "ActuatorBias", "SensorBias")
        chosen = families if candidates is None else tuple(candidates)
        for c in chosen:
            if c not in families:
                raise ValueError(f"candidates: unknown fault family {c!r}; valid: {list(families)}")
        for p in names:
            if p not in params:
                raise ValueError(f"parameters: the plant has no parameter {p!r}; valid: {sorted(params)}")
        nd = nominal.n_disturbances
        delta, sig = self._signatures(result, sel, names)
        refuted = []
        if "SensorBias" in chosen:
            ts, r, restarts = self._residuals(result)
            period = self._sampling(result)[0]
            k = int(np.searchsorted(ts, after - 1e-12))
            for i in _measured_states(nominal):
                if i in self._coords and k < ts.size:
                    c = self._nd + self._coords.index(i)
                    if self._step_test(r[c], k, restarts, period) < SENSOR_STEP_FRACTION:
                        refuted.append(f"SensorBias({nominal.state_names[i]})")
        total = float(np.sum(delta**2))
        ranking, untestable, weighted = [], [], {}
        for key, s in sig.items():
            if key.split("(")[0] not in chosen or key in refuted:
                continue
            s = s / self._isolation_scale[:nd, None]
            ss = float(np.sum(s * s))
            if not ss > 1e-24 * max(total, 1e-300):
                untestable.append(key)
                continue
            if total <= 0:
                continue
            theta = float(np.sum(s * delta) / ss)
            r2 = 1.0 - float(np.sum((delta - theta * s) ** 2)) / total
            ranking.append((key, r2, theta))
            weighted[key] = s / math.sqrt(ss)
        ranking.sort(key=lambda c: -c[1])
        overlaps = ()
        if ranking:
            top = weighted[ranking[0][0]]
            overlaps = tuple(float(np.sum(weighted[c[0]] * top)) ** 2 for c in ranking)
        return Isolation(tuple(ranking), margin, tuple(untestable), overlaps, collinearity, tuple(refuted))

    def _signatures(self, result, sel, names):
        """(Delta, signatures) at the records `sel` of a run: the departure of d^ from the
        fault-free mean over the fault-free spread, and per candidate its signature (see
        :meth:`isolate`; the parameter changes of `names`)."""
        nominal = plant = self._controller.plant
        params = nominal.parameters
        nu, nd = nominal.n_inputs, nominal.n_disturbances
        x_hat, u = np.asarray(result.x_hat)[:, sel], np.asarray(result.u)[:, sel]
        delta = (np.asarray(result.d_hat)[:, sel] - self._isolation_mean[:nd, None]) / \
            self._isolation_scale[:nd, None]
        measured_states = _measured_states(nominal)
        shifted = {p: _with_parameters(nominal, {**params, p: params[p] + _step(params[p])}) for p in names}
        inputs = range(nu)
        sig: Dict[str, np.ndarray] = {}
        for key in ([f"ParameterChange({p})" for p in names]
                    + [f"ActuatorGain({nominal.input_names[j]})" for j in inputs]
                    + [f"ActuatorBias({nominal.input_names[j]})" for j in inputs]
                    + [f"SensorBias({nominal.state_names[i]})" for i in measured_states]):
            sig[key] = np.zeros((nd, sel.size))
        zero_d = np.zeros(nd)
        for n in range(sel.size):
            x, uu = x_hat[:, n], u[:, n]
            f0 = plant.dynamics(x, uu, zero_d)
            e_mat = np.column_stack([plant.dynamics(x, uu, np.eye(nd)[i]) - f0 for i in range(nd)])
            pinv = np.linalg.pinv(e_mat)
            for p in names:
                dp = shifted[p].parameters[p] - params[p]
                sig[f"ParameterChange({p})"][:, n] = pinv @ (shifted[p].dynamics(x, uu, zero_d) - f0) / dp
            for j in inputs:
                du = np.zeros(nu)
                du[j] = 1.0
                g = pinv @ (plant.dynamics(x, uu + du, zero_d) - f0)
                sig[f"ActuatorGain({nominal.input_names[j]})"][:, n] = g * uu[j]
                sig[f"ActuatorBias({nominal.input_names[j]})"][:, n] = g
            for i in measured_states:
                h = 1e-6 * max(1.0, abs(x[i]))
                xs = x.copy()
                xs[i] += h
                sig[f"SensorBias({nominal.state_names[i]})"][:, n] = pinv @ (plant.dynamics(xs, uu, zero_d) - f0) / h
        return delta, sig

    # ---- persistence ------------------------------------------------------------------------

    def design_lines(self, sample_time: float) -> List[str]:
        """The design-file lines of the monitor (format version 3, with a notch stage 4; see
        design_io.hpp)."""
        return monitor_lines(self.monitor_settings(sample_time))


def _require_result(result, where: str) -> None:
    """TypeError unless `result` is one SimulationResult (naming `where`)."""
    if isinstance(result, BatchResult):
        raise TypeError(f"{where} must be one pi_robust.SimulationResult, got a BatchResult: pass one of its runs, "
                        f"batch.results[i] (simulate_batch with record_every keeps them)")
    if not isinstance(result, SimulationResult):
        raise TypeError(f"{where} must be a pi_robust.SimulationResult, got {type(result).__name__}")


def _names(value, name: str, what: str) -> Tuple:
    """`value` as a non-empty tuple: TypeError for a str or a non-sequence, ValueError if empty
    (the entries are checked by the caller)."""
    out = tuple(iterable(value, name, what))
    if not out:
        raise ValueError(f"{name} must not be empty (None: all), got {value!r}")
    return out


def _margin_and_collinearity(margin, collinearity) -> Tuple[float, float]:
    """The signature test's `margin` in [0, 1) and `collinearity` in (0, 1], checked."""
    margin = real(margin, "margin")
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin must be an R^2 lead in [0, 1), got {margin!r}")
    collinearity = real(collinearity, "collinearity")
    if not 0.0 < collinearity <= 1.0:
        raise ValueError(f"collinearity must be a squared cosine in (0, 1], got {collinearity!r}")
    return margin, collinearity


def _with_monitor(scenario, detector):
    import dataclasses

    return dataclasses.replace(scenario, monitor=detector)


def _step(value: float) -> float:
    return 1e-6 * max(abs(value), 1e-3)


def _measured_states(plant) -> List[int]:
    """The state indices the plant's sensors read directly (a measurement row that is a unit
    vector of the state)."""
    nx = plant.n_states
    base = plant.measure(np.zeros(nx))
    out = []
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = 1.0
        diff = plant.measure(e) - base
        hit = np.flatnonzero(np.abs(diff) > 0)
        if hit.size == 1 and abs(diff[hit[0]] - 1.0) < 1e-12:
            out.append(i)
    return out


def _step_fraction(r: np.ndarray, k: int, start: int) -> float:
    """The step test of one residual row `r` at the alarm sample `k` (see SENSOR_STEP_FRACTION):
    the largest |r_j - r_(j-1)| for j in (k - W, k + W] over the largest |r_j - mean(r over
    [k - 2W, k - W))| for j in [k - W, k + W], the windows cut at the first watched sample
    `start` and the end of the run; non-finite samples are left out; 0 when there is no
    departure or no sample to compare with. (Looking past the alarm: a detector that alarms
    within a sample or two of an actuator fault sees an innovation that has only just begun to
    grow, most of it in "one sample".)"""
    w = SENSOR_STEP_WINDOW
    lo = max(k - w, start)
    around = r[lo:k + w + 1]
    before = r[max(k - 2 * w, start):lo]
    before = before[np.isfinite(before)]
    inc = np.diff(around)
    inc = inc[np.isfinite(inc)]
    departure = np.abs(around - before.mean()) if before.size else np.zeros(0)
    departure = departure[np.isfinite(departure)]
    if inc.size == 0 or departure.size == 0 or not departure.max() > 0:
        return 0.0
    return float(np.abs(inc).max() / departure.max())


def _step_passage(frequencies, quality: float) -> Tuple[float, float]:
    """The least fraction of a unit step that the cascade of the continuous-time notches
    (s^2 + w^2) / (s^2 + (w / Q) s + w^2), w in `frequencies`, lets through after its onset, and
    when [s]: the minimum of the cascade's step response (until its slowest pole has decayed to
    1e-6)."""
    from scipy import signal

    num, den = np.array([1.0]), np.array([1.0])
    for w in frequencies:
        num, den = np.polymul(num, [1.0, 0.0, w * w]), np.polymul(den, [1.0, w / quality, w * w])
    slowest = min(float(-np.real(p)) for p in np.roots(den))
    t = np.linspace(0.0, 14.0 / slowest, 20001)
    _, y = signal.step((num, den), T=t)
    k = int(np.argmin(y))
    return float(y[k]), float(t[k])

