"""The online fault monitor's configuration as a plain value.

:class:`MonitorSettings` is what the C++ monitor (``fault_monitor.hpp``) runs inside a sampled
controller's step: the detector kind, the per-channel normalization and thresholds, the CUSUM
drift, the GLR window, the sample the monitor starts at and the notch stage that removes declared
disturbance frequencies. :class:`pi_robust.fdi.Detector`
produces it (:meth:`~pi_robust.fdi.Detector.monitor_settings`); the loop assembly
(:mod:`pi_robust.loop`) and the design file (:meth:`~pi_robust.IoLinearizingController.export_design`)
consume it. It sits low in the package so that what runs a loop never needs the module that
calibrates a detector.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Tuple

import numpy as np

__all__ = ["MonitorSettings", "DETECTORS", "resolve"]

#: The detectors and their C++ DetectorKind.
DETECTORS = {"threshold": 0, "cusum": 1, "glr": 2}


#: The relative tolerance within which a loop's sample time is the one a monitor was calibrated
#: for: float32 rounding (a relative 6e-8 at most) of the same period passes, a different period
#: does not. The one tolerance of :func:`resolve` and of pi_robust.fdi.Detector's sample-time check.
SAMPLE_TIME_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class MonitorSettings:
    """A calibrated monitor for one controller design at one sample time.

    Attributes
    ----------
    kind : {"threshold", "cusum", "glr"}
    mean, scale, threshold : numpy.ndarray
        Per residual channel (read-only): e = (r - mean) / scale is tested against threshold.
    drift : float
        CUSUM's drift, in units of the channel's spread.
    window : int
        GLR's window in samples.
    start_sample : int
        The first sample the monitor watches (the start-up transient is not a fault).
    sample_time : float
        The controller's sample time the statistics were calibrated for [s].
    observer : str
        The observer kind of the design it belongs to ("pi" or "luenberger").
    channel_names : tuple of str
        The residual channels, in order.
    model : object
        The compiled model module of the design (compared by identity), not part of the value's
        meaning beyond "this design's model".
    notch_frequencies : numpy.ndarray
        The notch stage (read-only): per residual channel (row) the declared disturbance
        frequencies [rad/s], 0 where a channel has fewer than the others; shape (channels, 0):
        none. The monitor runs them at radians per sample ``notch_frequencies * sample_time``.
    notch_quality : float
        The notch sections' Q.
    baseline_samples : int
        > 0: the baseline learned in the run over this many samples from start_sample, the
        declared frequencies its sinusoids instead of a notch stage (``fault_monitor.hpp``); 0:
        off (mean and scale normalize, the notch stage removes the frequencies).
    baseline_memory : float
        With the baseline: > 0 its memory in samples (it keeps adapting, and baseline_samples is
        its warm-up); 0: fitted over baseline_samples and frozen.
    design : dict, optional
        The parts of the design the statistics depend on (:func:`design_fingerprint`); a
        controller that differs in any is refused. None: not checked.
    """

    kind: str
    mean: np.ndarray
    scale: np.ndarray
    threshold: np.ndarray
    drift: float
    window: int
    start_sample: int
    sample_time: float
    observer: str
    channel_names: Tuple[str, ...]
    model: Any = field(repr=False, default=None)
    notch_frequencies: Any = None
    notch_quality: float = 1.0
    baseline_samples: int = 0
    baseline_memory: float = 0.0
    design: Any = field(repr=False, default=None)

    def __post_init__(self) -> None:
        if self.kind not in DETECTORS:
            raise ValueError(f"kind must be one of {sorted(DETECTORS)}, got {self.kind!r}")
        for name in ("mean", "scale", "threshold"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (len(self.channel_names),):
                raise ValueError(f"{name} must have one entry per residual channel ({len(self.channel_names)}), "
                                 f"got shape {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n = len(self.channel_names)
        notch = np.zeros((n, 0)) if self.notch_frequencies is None else np.array(self.notch_frequencies, dtype=float)
        if notch.ndim != 2 or notch.shape[0] != n:
            raise ValueError(f"notch_frequencies must have one row per residual channel ({n}), got shape {notch.shape}")
        notch.setflags(write=False)
        object.__setattr__(self, "notch_frequencies", notch)

    @property
    def has_notch(self) -> bool:
        """Whether some channel has a notch section (a declared disturbance frequency, without
        the baseline learned in the run)."""
        return not self.has_baseline and bool(np.any(self.notch_frequencies != 0))

    @property
    def has_baseline(self) -> bool:
        """Whether the monitor learns a baseline in the run (baseline_samples > 0)."""
        return self.baseline_samples > 0

    def notch_theta(self) -> np.ndarray:
        """The notch stage's frequencies in radians per sample (what the C++ monitor runs)."""
        return np.ascontiguousarray(self.notch_frequencies * self.sample_time)

    def as_dict(self) -> dict:
        """kind, mean, scale, threshold, drift, window, start_sample, notch_frequencies,
        notch_quality, baseline_samples, baseline_memory (copies)."""
        return {"kind": self.kind, "mean": self.mean.copy(), "scale": self.scale.copy(),
                "threshold": self.threshold.copy(), "drift": self.drift, "window": self.window,
                "start_sample": self.start_sample, "notch_frequencies": self.notch_frequencies.copy(),
                "notch_quality": self.notch_quality, "baseline_samples": self.baseline_samples,
                "baseline_memory": self.baseline_memory}

    def install(self, core) -> None:
        """Set this monitor on a controller core (``set_monitor``; resets the core's monitor)."""
        core.set_monitor(DETECTORS[self.kind], self.mean, self.scale, self.threshold, self.drift, self.window,
                         self.start_sample, self.notch_theta(), self.notch_quality, self.baseline_samples,
                         self.baseline_memory)


#: The parts of a design (``IoLinearizingController.describe()``) a residual's statistics depend
#: on: a run or a controller that differs in any of them is another design for a fault detector.
#: (The reference, the shaper, input limits and min_rcond are not among them.)
DESIGN_KEYS = ("observer", "observer_form", "feedback_gains", "observer_gains", "nominal_model")


def design_fingerprint(description) -> Dict[str, Any]:
    """The entries of a design description (``controller.describe()``, or a result's
    ``info["controller"]``) named by DESIGN_KEYS, as JSON types (lists), so that a description
    read back from a saved result compares equal to the live one."""
    return {key: json.loads(json.dumps(description.get(key))) for key in DESIGN_KEYS}


def design_differences(a, b) -> List[str]:
    """The DESIGN_KEYS in which the fingerprints `a` and `b` differ."""
    return [key for key in DESIGN_KEYS if a.get(key) != b.get(key)]


def resolve(monitor, controller, sample_time, where: str = "") -> MonitorSettings:
    """The settings of `monitor` (a calibrated :class:`pi_robust.fdi.Detector`, or its
    :class:`MonitorSettings`) for `controller` sampled at `sample_time`.

    Raises TypeError for anything else or a `controller` that is not an
    IoLinearizingController, ValueError for the continuous-time mode, a detector that is not
    calibrated, made for another model or observer, or calibrated for another sample time.
    `where` prefixes the messages ("Scenario: ").
    """
    if not isinstance(monitor, MonitorSettings) and not callable(getattr(monitor, "monitor_settings", None)):
        raise TypeError(f"{where}monitor must be a calibrated pi_robust.fdi.Detector or None, got "
                        f"{type(monitor).__name__}")
    if not (hasattr(controller, "observer") and hasattr(controller, "plant") and hasattr(controller, "discretization")):
        # controller.require_controller's wording; this module is below controller (which imports it)
        raise TypeError(f"{where}controller must be a pi_robust.IoLinearizingController, got {type(controller).__name__}")
    if sample_time is None:
        raise ValueError(f"{where}monitor: the online fault monitor runs in the controller's step, i.e. in the sampled "
                         "mode: give sample_time (a continuous-time run is evaluated offline with "
                         "detector.evaluate(result))")
    if isinstance(monitor, MonitorSettings):
        settings = monitor
        if not math.isclose(sample_time, settings.sample_time, rel_tol=SAMPLE_TIME_RTOL):
            raise ValueError(f"{where}monitor: the settings are for sample_time {settings.sample_time!r} s, the loop "
                             f"samples every {sample_time!r} s (the statistics depend on it)")
    else:
        try:
            settings = monitor.monitor_settings(sample_time)
        except ValueError as exc:
            if getattr(monitor, "calibrated", True):
                raise
            raise ValueError(f"{where}monitor: {exc}") from None  # "monitor: this detector is not calibrated ..."
    if settings.model is not getattr(controller.plant, "_core_module", None):
        raise ValueError(f"{where}monitor: the detector was made for another model than this controller's "
                         f"({type(controller.plant).__name__})")
    if settings.observer != controller.observer:
        raise ValueError(f"{where}monitor: the detector was made for the {settings.observer!r} observer, this "
                         f"controller runs the {controller.observer!r} one")
    if settings.design is not None:
        differ = design_differences(settings.design, design_fingerprint(controller.describe()))
        if differ:
            raise ValueError(f"{where}monitor: the detector was calibrated for another design of this model: its "
                             f"{', '.join(differ)} differ from this controller's (calibrate a detector for it)")
    return settings
