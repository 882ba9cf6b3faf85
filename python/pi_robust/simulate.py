"""The closed loop: plant (RK4 at dt) + controller (continuous, or sampled with ZOH), run in C++."""

from __future__ import annotations

import functools
from typing import Optional

import numpy as np

from . import faults as _faults
from ._validation import integer, multiple_of, real, vector
from .controller import IoLinearizingController
from .result import SimulationResult
from .signals import as_signals

__all__ = ["simulate", "simulate_open_loop", "SimulationDiverged"]


#: The controller's status flags (C++ ControlStatus), as counted in ``info["status_counts"]``.
_STATUS_BITS = {"measurement_missing": 1, "saturated": 2, "singular_decoupling": 4, "non_finite_input": 8,
                "not_discretized": 16, "reconstruction_failed": 32, "fault_alarm": 64}


class SimulationDiverged(RuntimeError):
    """A simulation stopped because its state became non-finite or left the allowed bound.

    Attributes
    ----------
    time : float
        Simulated time [s] at which the divergence was detected.
    result : SimulationResult
        Everything recorded before that instant (nothing is lost).
    """

    def __init__(self, message: str, time: float, result: Optional[SimulationResult]) -> None:
        super().__init__(message)
        self.time = time
        self.result = result


def _signal_specs(signals):
    """Signals as plain data for the C++ closed-loop bindings: (constant, sines, tables, steps)."""
    return [sig._spec() for sig in signals]


#: Largest log simulate() allocates; a longer run needs a larger record_every.
MAX_LOG_BYTES = 2 * 1024**3


def _check_times(t_final, dt, sample_time, record_every, rows=64, round_to_step=False, hint=""):
    dt = real(dt, "dt", positive=True)
    t_final = real(t_final, "t_final", positive=True)
    steps = multiple_of(t_final, dt, "t_final", "dt", rounding=bool(round_to_step), hint=hint)
    if round_to_step:
        t_final = steps * dt
    record_every = integer(record_every, "record_every", minimum=1)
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
    return t_final, dt, steps, sample_time, sample_every, record_every


def _delay_steps(input_delay, dt, sample_time, sample_every, name="input_delay") -> int:
    """The computation delay in RK4 steps: 0 <= input_delay <= sample_time, a multiple of dt,
    sampled mode only."""
    if input_delay is None:
        return 0
    tau = real(input_delay, name, nonnegative=True)
    if tau == 0.0:
        return 0
    if sample_time is None:
        raise ValueError(f"{name}={tau!r} needs the sampled mode (a sample_time): the continuous-time "
                         "controller has no computation delay")
    if tau > sample_time * (1 + 1e-9):
        raise ValueError(f"{name} must be between 0 and one sample (sample_time = {sample_time!r}), got {tau!r}")
    n = multiple_of(tau, dt, name, "dt")
    return min(n, sample_every)


def simulate(
    plant,
    controller: IoLinearizingController,
    *,
    t_final: float,
    dt: float,
    sample_time: Optional[float] = None,
    disturbance=None,
    x0=None,
    record_every: int = 1,
    max_abs_state: float = 1e6,
    measurement_noise=None,
    noise_seed: int = 0,
    dropouts=None,
    round_to_step: bool = False,
    input_delay: Optional[float] = None,
    faults=None,
    monitor=None,
) -> SimulationResult:
    """Simulate the closed loop of `plant` and `controller` in C++ (the GIL is released).

    Parameters
    ----------
    plant : model
        The true system, of the same model type as ``controller.plant``; its parameters may differ
        from the controller's nominal ones (model error).
    controller : IoLinearizingController
        The design to run.
    t_final : float
        Simulated time [s], a positive integer multiple of `dt` (see `round_to_step`).
    dt : float
        RK4 step [s].
    sample_time : float, optional
        Without it the controller runs in continuous time (the paper's setting: observers
        integrated jointly with the plant, the law evaluated at every RK4 stage). With it the loop
        is sampled-data: every `sample_time` (an integer multiple of `dt`) the measurements are
        read, u is computed and held (ZOH), and the observers advance by their exact
        discretization.
    disturbance : sequence of Signal or float, optional
        One signal per disturbance channel (:mod:`pi_robust.signals`), e.g.
        ``[Constant(5), Sine(10, 5), Sine(20, 10)]``; default no disturbance.
    x0 : array_like, optional
        Initial plant state (default the model's `default_state`: zeros for the mechanical
        models, the operating point of a general one). The observers start at rest at the
        initial measurements; integrated zero-dynamics coordinates at their nominal values.
    record_every : int, default 1
        Log every this many RK4 steps.
    max_abs_state : float, default 1e6
        A plant state entry above this in magnitude counts as divergence.
    measurement_noise : float or array_like, optional
        Standard deviation of white Gaussian noise added to each measured displacement at every
        sample (sampled mode only); reproducible through `noise_seed`.
    noise_seed : int, default 0
    dropouts : sequence of (start, end, channel), optional
        Sensor dropouts (sampled mode only): measurement `channel` is missing (NaN) at the samples
        with start <= t < end. The controller replaces a missing sample by its observer's
        prediction (see ``IoLinearizingController``) and flags it; ``result.y`` shows the NaN it
        received, ``result.info["status_counts"]`` how many logged samples were affected.
    round_to_step : bool, default False
        A `t_final` that is not a multiple of `dt` is an error naming the two nearest multiples;
        with True the nearest multiple is run instead (``result.info["t_final"]`` is the one run).
    input_delay : float, optional
        Computation delay [s] (sampled mode only): u_k, computed from y_k read at t_k, reaches
        the plant at t_k + input_delay; the previous input is held until then, as on real
        hardware. A multiple of `dt` with 0 <= input_delay <= sample_time (one sample: u_k acts
        over [t_k+1, t_k+2)). ``result.u`` is the input as computed at each sample (not yet the
        one acting). Default 0.
    faults : sequence of pi_robust.faults faults, optional
        Faults of the true loop (:mod:`pi_robust.faults`): actuator bias or loss of
        effectiveness, sensor bias or drift, parameter changes, each from its onset time (within
        [0, t_final]) on. The controller does not know them. ``result.info["faults"]`` lists them.
    monitor : pi_robust.fdi.Detector, optional
        A calibrated fault detector to run online, inside the controller's step (sampled mode
        only): ``result.info["monitor"]`` holds its first alarm (time, residual channel) and the
        number of samples in alarm; ``result.info["status_counts"]["fault_alarm"]`` counts the
        logged samples in alarm.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationDiverged
        If the state becomes non-finite or exceeds `max_abs_state`; the exception carries the
        time and the partial result.
    ValueError, TypeError
        For invalid arguments (named in the message).

    Examples
    --------
    >>> import pi_robust as pr
    >>> plant = pr.ThreeMassChain()
    >>> ctrl = pr.IoLinearizingController(plant, [(-10, -10), (-50,) * 4], reference=(0.25, 0.3))
    >>> res = pr.simulate(plant, ctrl, t_final=0.5, dt=1e-4, disturbance=[pr.Constant(5), 0, 0])
    >>> res.x.shape
    (6, 5001)
    """
    if not isinstance(controller, IoLinearizingController):
        raise TypeError(f"controller must be a pi_robust.IoLinearizingController, got {type(controller).__name__}")
    plant = _loop_plant(plant, controller, "plant")
    if not isinstance(round_to_step, bool):
        raise TypeError(f"round_to_step must be True or False, got {round_to_step!r}")
    t_final, dt, steps, sample_time, sample_every, record_every = _check_times(
        t_final, dt, sample_time, record_every, round_to_step=round_to_step,
        hint=", or pass round_to_step=True to take the nearest")
    max_abs_state = real(max_abs_state, "max_abs_state", positive=True)
    signals = as_signals(disturbance, plant.n_disturbances, "disturbance")
    x0 = _default_state(plant) if x0 is None else vector(x0, "x0", plant.n_states)
    noise = _noise(measurement_noise, plant.n_measurements)
    seed = integer(noise_seed, "noise_seed", minimum=0)
    drops = _dropouts(dropouts, plant.n_measurements)
    if (noise or drops) and sample_time is None:
        raise ValueError("measurement_noise and dropouts need the sampled mode: give sample_time")
    delay_steps = _delay_steps(input_delay, dt, sample_time, sample_every)
    fault_list = _faults.check(faults, plant)
    fault_specs, plant_changes = _faults.lower(fault_list, plant, t_final)

    core = controller._core_for(sample_time)
    _check_start(plant, controller, core, x0)
    if monitor is not None:
        core = _monitored_core(monitor, controller, core, sample_time)
    references = controller._loop_references(x0)
    log = plant._core_module.simulate(
        plant._core, core, _signal_specs(signals), x0, None, t_final, dt, sample_every, record_every, max_abs_state,
        _signal_specs(references or []), noise, seed, drops, delay_steps, fault_specs, plant_changes,
    )
    alarm = None if monitor is None else _alarm(log)
    # the metadata is built when first read: everything it needs is immutable or a fresh copy
    info = functools.partial(_run_info, plant, controller, tuple(signals), references, log["status_counts"], dt=dt,
                             sample_time=sample_time, t_final=t_final, record_every=record_every, x0=x0.tolist(),
                             noise=noise, dropouts=drops, input_delay=delay_steps * dt,
                             faults=tuple(_faults.describe(f, plant) for f in fault_list), monitor=alarm)
    result = _result(log, info)
    if log["diverged"]:
        raise SimulationDiverged(log["message"], log["failure_time"], result)
    return result


def _noise(measurement_noise, nq: int, name: str = "measurement_noise") -> list:
    """The noise standard deviation per measured signal (a scalar is broadcast); [] for none."""
    if measurement_noise is None:
        return []
    noise = np.broadcast_to(np.asarray(measurement_noise, dtype=float), (nq,)) if np.ndim(measurement_noise) == 0 \
        else vector(measurement_noise, name, nq)
    if np.any(~np.isfinite(noise)) or np.any(noise < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {np.asarray(noise).tolist()}")
    return [float(v) for v in noise]


def _dropouts(dropouts, nq: int, name: str = "dropouts") -> list:
    """The dropouts as (start, end, channel) tuples, each checked."""
    drops = []
    for k, item in enumerate(dropouts or ()):
        try:
            start, end, channel = item
        except (TypeError, ValueError):
            raise ValueError(f"{name}[{k}] must be (start, end, channel), got {item!r}") from None
        start, end = real(start, f"{name}[{k}] start"), real(end, f"{name}[{k}] end")
        channel = integer(channel, f"{name}[{k}] channel", minimum=0)
        if channel >= nq or end <= start:
            raise ValueError(f"{name}[{k}] must have start < end and channel in [0, {nq}), got {item!r}")
        drops.append((start, end, channel))
    return drops


def _monitored_core(monitor, controller, core, sample_time):
    """A copy of the sampled core with the detector's monitor set (the cached core is shared)."""
    from .fdi import Detector

    if not isinstance(monitor, Detector):
        raise TypeError(f"monitor must be a calibrated pi_robust.fdi.Detector or None, got {type(monitor).__name__}")
    if sample_time is None:
        raise ValueError("monitor: the online fault monitor runs in the controller's step, i.e. in the sampled "
                         "mode: give sample_time (a continuous-time run is evaluated offline with "
                         "detector.evaluate(result))")
    core = core.copy()
    monitor._install(core, controller, sample_time)
    return core


def _alarm(log) -> dict:
    """What the online monitor saw, as result.info["monitor"] records it."""
    t = log["alarm_time"]
    return {"alarm_time": None if not np.isfinite(t) else float(t),
            "alarm_channel": None if log["alarm_channel"] < 0 else int(log["alarm_channel"]),
            "alarm_samples": int(log["alarm_samples"])}


def _loop_plant(plant, controller, what: str):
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


def _check_start(plant, controller, core, x0) -> None:
    """What can be known before the loop: the law at the initial state (the observers at rest
    at the first measurement) must reconstruct the state, and Gamma must be regular there."""
    y0 = plant.measure(x0)
    ev = core.law(y0, core.initial_observer_state(y0))
    if ev["status"] & _STATUS_BITS["reconstruction_failed"]:
        raise ValueError(
            f"x0: the state reconstruction fails at the initial state x0 = {np.round(x0, 9).tolist()} (measurements "
            f"{np.round(y0, 9).tolist()}, the observers at rest): start inside the region where the chain map "
            "can be inverted, e.g. at the model's operating point")
    if ev["status"] & (_STATUS_BITS["singular_decoupling"] | _STATUS_BITS["non_finite_input"]):
        gamma = np.atleast_2d(controller.plant.linearization(ev["x_hat"])[1])
        sv = np.linalg.svd(gamma, compute_uv=False) if np.all(np.isfinite(gamma)) else np.full(gamma.shape[0], np.nan)
        if not np.all(np.isfinite(sv)) or sv[-1] <= 1e-12 * max(sv[0], 1e-300):
            raise ValueError(
                f"x0: the decoupling matrix Gamma(x^) is singular at the initial state x0 = "
                f"{np.round(x0, 9).tolist()} (singular values {sv.tolist()}): the linearizing law is undefined "
                "there; start from another state")


def _default_state(plant) -> np.ndarray:
    """Where a run starts when no x0 is given: the model's default state (the origin for the
    mechanical models, the operating point for the general class)."""
    return np.array(getattr(plant, "default_state", np.zeros(plant.n_states)), dtype=float)


def _run_info(plant, controller, signals, references, counts, *, dt, sample_time, t_final, record_every, x0,
              noise=(), dropouts=(), input_delay=0.0, faults=(), monitor=None) -> dict:
    """SimulationResult.info of one run (simulate and simulate_batch write the same), made of
    JSON types only (lists, str, float, int, bool, None), as SimulationResult normalizes it.
    `counts`: the log's status_counts (per ControlStatus bit, lowest first); `x0` a list."""
    return {
        "observer": controller.observer,
        "state_names": list(plant.state_names),
        "input_names": list(plant.input_names),
        "measurement_names": list(plant.measurement_names),
        "output_names": list(plant.output_names),
        "disturbance_names": list(plant.disturbance_names),
        "dt": dt,
        "sample_time": sample_time,
        "t_final": t_final,
        "record_every": record_every,
        "plant": {"type": type(plant).__name__, **plant.parameters},
        "controller": controller.describe(),
        "disturbance": [s._repr() for s in signals],
        "x0": list(x0),
        "reference": None if references is None else [r._repr() for r in references],
        "measurement_noise": list(noise) or None,
        "dropouts": [list(d) for d in dropouts] or None,
        "input_delay": float(input_delay),
        "faults": list(faults) or None,
        "monitor": monitor,
        "status_counts": {name: counts[bit.bit_length() - 1] for name, bit in _STATUS_BITS.items()},
    }


def _result(log, info) -> Optional[SimulationResult]:
    if log["t"].size == 0:
        return None
    return SimulationResult._from_core(info, log)


def simulate_open_loop(plant, *, t_final: float, dt: float, input=None, disturbance=None, x0=None,
                       record_every: int = 1, max_abs_state: float = 1e6):
    """Integrate the plant alone under given input signals with the same C++ RK4.

    Returns ``(t, x)`` with ``x`` shaped (states, times). Raises :class:`SimulationDiverged` (with
    ``result=None``) if the state leaves `max_abs_state`.
    """
    t_final, dt, steps, _, _, record_every = _check_times(t_final, dt, None, record_every)
    max_abs_state = real(max_abs_state, "max_abs_state", positive=True)
    inputs = as_signals(input, plant.n_inputs, "input")
    signals = as_signals(disturbance, plant.n_disturbances, "disturbance")
    x0 = _default_state(plant) if x0 is None else vector(x0, "x0", plant.n_states)
    log = plant._core_module.simulate_open_loop(
        plant._core, _signal_specs(inputs), _signal_specs(signals), x0, t_final, dt, record_every, max_abs_state
    )
    if log["diverged"]:
        raise SimulationDiverged(log["message"], log["failure_time"], None)
    return log["t"], log["x"]
