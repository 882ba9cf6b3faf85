"""A closed loop assembled for the C++ core: the one place :func:`pi_robust.simulate` and
:func:`pi_robust.batch.simulate_batch` both build their runs.

:class:`Loop` is one run described and checked, apart from the time grid: the true plant, the
controller design, the disturbance signals, the initial state, the sample time, the computation
delay, the measurement noise and dropouts, the faults and the online monitor's settings
(:class:`pi_robust.monitoring.MonitorSettings`). :func:`lower` turns it, for a given ``t_final``
and ``dt``, into what the C++ loops take (:class:`CoreRun`). :func:`run_info` writes the
metadata of a finished run, so a run recorded by ``simulate`` and by ``simulate_batch`` carries
the same ``info``. The time checks, the start-state check and the plant conversion live here too.
"""

from __future__ import annotations

from typing import Any, List, NamedTuple, Optional, Tuple

import numpy as np

from . import faults as _faults
from . import monitoring
from ._validation import integer, iterable, multiple_of, real, vector
from .controller import IoLinearizingController, require_controller, sampled_integrators
from .result import SimulationResult
from .signals import as_signals

__all__ = ["Loop", "CoreRun", "lower", "run_info", "STATUS_BITS", "MAX_LOG_BYTES"]

#: The controller's status flags (C++ ControlStatus), as counted in ``info["status_counts"]``.
STATUS_BITS = {"measurement_missing": 1, "saturated": 2, "singular_decoupling": 4, "non_finite_input": 8,
               "not_discretized": 16, "reconstruction_failed": 32, "fault_alarm": 64}

#: Largest log simulate() allocates; a longer run needs a larger record_every.
MAX_LOG_BYTES = 2 * 1024**3


def signal_specs(signals):
    """Signals as plain data for the C++ closed-loop bindings: (constant, sines, tables, steps)."""
    return [sig._spec() for sig in signals]


def check_times(t_final, dt, sample_time, record_every, rows=64, round_to_step=False, hint=""):
    """The time grid checked: (t_final, dt, steps, sample_time, sample_every, record_every).
    `rows` sizes the log (0: none is kept) against MAX_LOG_BYTES."""
    dt = real(dt, "dt", positive=True)
    t_final = real(t_final, "t_final", positive=True)
    steps = multiple_of(t_final, dt, "t_final", "dt", rounding=bool(round_to_step), hint=hint)
    if round_to_step:
        t_final = steps * dt
    record_every = integer(record_every, "record_every", minimum=1)
    if record_every > steps:
        raise ValueError(f"record_every must be at most the run's number of steps ({steps}: the log would hold t = 0 "
                         f"only), got {record_every}")
    size = (steps // record_every + 1) * rows * 8
    if size > MAX_LOG_BYTES:
        raise ValueError(
            f"the log of {steps} steps recorded every {record_every} would need {size / 1024**3:.1f} GiB; "
            f"increase record_every to at least {-(-steps * rows * 8 // MAX_LOG_BYTES)}"
        )
    sample_every = 0
    if sample_time is not None:
        sample_time = real(sample_time, "sample_time", positive=True)
        sample_every = multiple_of(sample_time, dt, "sample_time", "dt")
        if sample_every > steps:
            raise ValueError(f"sample_time must be at most t_final = {t_final!r} (the controller would sample once, "
                             f"at t = 0), got {sample_time!r}")
    return t_final, dt, steps, sample_time, sample_every, record_every


def delay_steps(input_delay: float, dt: float, sample_every: int, name: str = "input_delay") -> int:
    """The computation delay in RK4 steps (a checked delay of at most one sample, a multiple of dt)."""
    if input_delay == 0.0:
        return 0
    return min(multiple_of(input_delay, dt, name, "dt"), sample_every)


def check_noise(measurement_noise, n: int, name: str = "measurement_noise") -> list:
    """The noise standard deviation per measured signal (a scalar is broadcast); [] for none."""
    if measurement_noise is None or (isinstance(measurement_noise, tuple) and not measurement_noise):
        return []
    if np.ndim(measurement_noise) == 0:  # a number, or anything real() refuses by name (a str too)
        return [real(measurement_noise, name, nonnegative=True)] * n
    noise = vector(measurement_noise, name, n)
    if np.any(noise < 0):
        raise ValueError(f"{name} must be >= 0, got {noise.tolist()}")
    return [float(v) for v in noise]


def check_dropouts(dropouts, n: int, name: str = "dropouts") -> list:
    """The dropouts as (start, end, channel) tuples, each checked."""
    if dropouts is None:
        return []
    drops = []
    for k, item in enumerate(iterable(dropouts, name, "(start, end, channel) tuples")):
        try:
            start, end, channel = item
        except (TypeError, ValueError):
            raise ValueError(f"{name}[{k}] must be (start, end, channel), got {item!r}") from None
        start, end = real(start, f"{name}[{k}] start", nonnegative=True), real(end, f"{name}[{k}] end")
        channel = integer(channel, f"{name}[{k}] channel", minimum=0)
        if channel >= n or end <= start:
            raise ValueError(f"{name}[{k}] must have start < end and channel in [0, {n}), got {item!r}")
        drops.append((start, end, channel))
    return drops


def loop_plant(plant, controller, what: str):
    """The true plant as the loop runs it: the controller's model type with the plant's
    parameters. A plant of the same system compiled with other measured states (another sensor
    vector) is converted, since the sensors belong to the loop; any other model is refused."""
    nominal = controller.plant
    if type(plant) is type(nominal) and getattr(plant, "_core_module", None) is nominal._core_module:
        return plant
    system = getattr(plant, "system", None)
    if system is not None and system is getattr(nominal, "system", None):
        return nominal.with_parameters(**plant.parameters)
    raise TypeError(
        f"{what} must be the same model as the controller's ({nominal!r}, parameters may differ), got {plant!r}"
        + (f" of type {type(plant).__name__}" if what.startswith("Scenario") else "")
    )


def default_state(plant) -> np.ndarray:
    """Where a run starts when no x0 is given: the model's default state (the origin for the
    mechanical models, the operating point for the general class)."""
    return np.array(getattr(plant, "default_state", np.zeros(plant.n_states)), dtype=float)


class Loop:
    """One closed-loop run described and checked (see the module docstring); the arguments of
    :func:`pi_robust.simulate` apart from the time grid. Immutable once made.

    `where` prefixes every error message (``"Scenario: "`` for :class:`pi_robust.batch.Scenario`).
    """

    plant: Any
    controller: IoLinearizingController
    disturbance: tuple
    x0: np.ndarray
    sample_time: Optional[float]
    input_delay: float
    measurement_noise: tuple
    noise_seed: int
    dropouts: tuple
    faults: tuple
    monitor: Any

    def __init__(self, plant, controller, *, disturbance=None, x0=None, sample_time=None, input_delay=None,
                 measurement_noise=None, noise_seed=0, dropouts=None, faults=None, monitor=None,
                 where: str = "") -> None:
        self._check(plant, controller, disturbance=disturbance, x0=x0, sample_time=sample_time,
                    input_delay=input_delay, measurement_noise=measurement_noise, noise_seed=noise_seed,
                    dropouts=dropouts, faults=faults, monitor=monitor, where=where)

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is immutable: make a new one (dataclasses.replace for a Scenario)")

    def _set(self, **fields) -> None:
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def _check(self, plant, controller, *, disturbance, x0, sample_time, input_delay, measurement_noise, noise_seed,
               dropouts, faults, monitor, where) -> None:
        require_controller(controller, f"{where}controller")
        plant = loop_plant(plant, controller, f"{where}plant")
        signals = tuple(as_signals(disturbance, plant.n_disturbances, f"{where}disturbance"))
        x0 = default_state(plant) if x0 is None else vector(x0, f"{where}x0", plant.n_states)
        x0.setflags(write=False)
        if sample_time is not None:
            sample_time = real(sample_time, f"{where}sample_time", positive=True)
        delay = 0.0 if input_delay is None else real(input_delay, f"{where}input_delay", nonnegative=True)
        if delay > 0 and sample_time is None:
            raise ValueError(f"{where}input_delay={delay!r} needs the sampled mode (a sample_time): the "
                             "continuous-time controller has no computation delay")
        if sample_time is not None and delay > sample_time * (1 + 1e-9):
            raise ValueError(f"{where}input_delay must be between 0 and one sample (sample_time = "
                             f"{sample_time!r}), got {delay!r}")
        noise = tuple(check_noise(measurement_noise, plant.n_measurements, f"{where}measurement_noise"))
        seed = integer(noise_seed, f"{where}noise_seed", minimum=0, maximum=2**64 - 1)
        drops = tuple(check_dropouts(dropouts, plant.n_measurements, f"{where}dropouts"))
        if (noise or drops) and sample_time is None:
            raise ValueError(f"{where}measurement_noise and dropouts need the sampled mode: give sample_time")
        fault_list = _faults.check(faults, plant, f"{where}faults")
        settings = None if monitor is None else monitoring.resolve(monitor, controller, sample_time, where)
        self._set(plant=plant, controller=controller, disturbance=signals, x0=x0, sample_time=sample_time,
                  input_delay=delay, measurement_noise=noise, noise_seed=seed, dropouts=drops, faults=fault_list,
                  monitor=monitor, _monitor_settings=settings)

    @property
    def monitor_settings(self) -> Optional[monitoring.MonitorSettings]:
        """The online monitor's settings (None without a monitor)."""
        return self._monitor_settings


class CoreRun(NamedTuple):
    """One loop as the C++ closed-loop bindings take it, for one time grid."""

    plant: Any                 # the plant's C++ model
    core: Any                  # the C++ controller (a copy with the monitor set, when there is one)
    disturbance: list          # signal specs
    references: Optional[list]  # the reference signals (objects, for the metadata)
    reference_specs: list
    x0: np.ndarray
    z0: np.ndarray             # the observers at rest at the initial measurements
    sample_every: int
    delay_steps: int
    fault_specs: List[tuple]
    plant_changes: List[tuple]
    noise: list
    noise_seed: int
    dropouts: list
    # sampled mode, a dynamic extension: (its integrators, their states in x, the plant input each
    # holds or -1), run in the controller (SimulationOptions::integrators); else None
    integrators: Optional[tuple]


def lower(loop: Loop, t_final: float, dt: float, where: str = "") -> CoreRun:
    """`loop` as the C++ loops take it on the grid (t_final, dt). Raises ValueError for a sample
    time or delay that is not a multiple of `dt`, or a fault whose onset lies outside the run
    (`where` prefixes the messages)."""
    sample_every = 0 if loop.sample_time is None else multiple_of(loop.sample_time, dt, f"{where}sample_time", "dt")
    delay = delay_steps(loop.input_delay, dt, sample_every, f"{where}input_delay")
    core = loop.controller._core_for(loop.sample_time)
    if loop.monitor_settings is not None:
        core = core.copy()  # the cached core is shared
        loop.monitor_settings.install(core)
    fault_specs, plant_changes = _faults.lower(loop.faults, loop.plant, t_final, f"{where}faults")
    x0 = np.asarray(loop.x0)
    references = loop.controller._loop_references(x0)
    return CoreRun(loop.plant._core, core, signal_specs(loop.disturbance), references,
                   signal_specs(references or []), x0, core.initial_observer_state(loop.plant.measure(x0)),
                   sample_every, delay, fault_specs, plant_changes, list(loop.measurement_noise), loop.noise_seed,
                   list(loop.dropouts), _integrators(loop, x0, where))


def _integrators(loop: Loop, x0: np.ndarray, where: str) -> Optional[tuple]:
    """A sampled loop's dynamic-extension integrators, run in the controller as SampledStep
    runs them, from x0's values of their states (CoreRun.integrators); None in continuous time,
    where they are states of the simulated plant (the same closed loop), and for other plants."""
    chains = getattr(getattr(loop.plant, "system", None), "extension_integrators", ())
    if loop.sample_time is None or not chains:
        return None
    states = [k for k, _, _ in chains]
    xi = sampled_integrators(loop.plant, loop.sample_time, x0[states], f"{where}simulate (sampled)")
    return xi, states, [j if order == 0 else -1 for _, j, order in chains]


def check_start(loop: Loop, core) -> None:
    """What can be known before the loop: the law at the initial state (the observers at rest
    at the first measurement) must reconstruct the state, Gamma must be regular there, and the
    plant's dynamics and the law's input finite."""
    x0 = np.asarray(loop.x0)
    y0 = loop.plant.measure(x0)
    ev = core.law(y0, core.initial_observer_state(y0))
    if ev["status"] & STATUS_BITS["reconstruction_failed"]:
        raise ValueError(
            f"x0: the state reconstruction fails at the initial state x0 = {np.round(x0, 9).tolist()} (measurements "
            f"{np.round(y0, 9).tolist()}, the observers at rest): start inside the region where the chain map "
            "can be inverted, e.g. at the model's operating point")
    if ev["status"] & (STATUS_BITS["singular_decoupling"] | STATUS_BITS["non_finite_input"]):
        gamma = np.atleast_2d(loop.controller.plant.linearization(ev["x_hat"])[1])
        sv = np.linalg.svd(gamma, compute_uv=False) if np.all(np.isfinite(gamma)) else np.full(gamma.shape[0], np.nan)
        if not np.all(np.isfinite(sv)) or sv[-1] <= 1e-12 * max(sv[0], 1e-300):
            raise ValueError(
                f"x0: the decoupling matrix Gamma(x^) is singular at the initial state x0 = "
                f"{np.round(x0, 9).tolist()} (singular values {sv.tolist()}): the linearizing law is undefined "
                "there; start from another state")
    xdot = loop.plant.dynamics(x0, np.zeros(loop.plant.n_inputs))
    if not np.all(np.isfinite(xdot)):
        bad = [name for name, v in zip(loop.plant.state_names, xdot) if not np.isfinite(v)]
        raise ValueError(
            f"x0: the plant's dynamics f(x0) + g(x0) u are not finite at the initial state x0 = "
            f"{np.round(x0, 9).tolist()} (the derivatives of {', '.join(map(str, bad))}): start from another state")
    if ev["status"] & STATUS_BITS["non_finite_input"]:
        raise ValueError(
            f"x0: the linearizing law's input is not finite at the initial state x0 = {np.round(x0, 9).tolist()} "
            "(alpha(x^) or Gamma(x^) not finite there): start from another state")


def alarm(log) -> dict:
    """What the online monitor saw, as result.info["monitor"] records it."""
    t = log["alarm_time"]
    return {"alarm_time": None if not np.isfinite(t) else float(t),
            "alarm_channel": None if log["alarm_channel"] < 0 else int(log["alarm_channel"]),
            "alarm_samples": int(log["alarm_samples"])}


def run_info(loop: Loop, run: CoreRun, log, *, dt, t_final, record_every) -> dict:
    """SimulationResult.info of one run of `loop` lowered to `run` (simulate and simulate_batch
    write the same), made of JSON types only (lists, str, float, int, bool, None), as
    SimulationResult normalizes it. `log`: the run's C++ log (its status counts, the monitor's
    alarm)."""
    plant, controller, references, counts = loop.plant, loop.controller, run.references, log["status_counts"]
    return {
        "observer": controller.observer,
        "state_names": list(plant.state_names),
        "input_names": list(plant.input_names),
        "measurement_names": list(plant.measurement_names),
        "output_names": list(plant.output_names),
        "disturbance_names": list(plant.disturbance_names),
        "dt": dt,
        "sample_time": loop.sample_time,
        "t_final": t_final,
        "record_every": record_every,
        "plant": {"type": type(plant).__name__, **plant.parameters},
        # a dynamic extension's integrators ([state, plant input, order]): SimulationResult.plant_inputs
        "extension_integrators": [list(c) for c in getattr(getattr(plant, "system", None), "extension_integrators",
                                                           ())] or None,
        "controller": controller.describe(),
        "disturbance": [s._repr() for s in loop.disturbance],
        "x0": np.asarray(loop.x0).tolist(),
        "reference": None if references is None else [r._repr() for r in references],
        "measurement_noise": list(loop.measurement_noise) or None,
        "dropouts": [list(d) for d in loop.dropouts] or None,
        "input_delay": float(run.delay_steps * dt),
        "faults": [_faults.describe(f, plant) for f in loop.faults] or None,
        "monitor": None if loop.monitor is None else alarm(log),
        # the instants a reference step was first seen (the monitor's settling window restarted)
        "reference_changes": [float(t) for t in log["reference_changes"]] or None,
        "status_counts": {name: counts[bit.bit_length() - 1] for name, bit in STATUS_BITS.items()},
    }


def result(log, info) -> Optional[SimulationResult]:
    """The recorded run (None when nothing was recorded)."""
    if log["t"].size == 0:
        return None
    return SimulationResult._from_core(info, log)
