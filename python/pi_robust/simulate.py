"""The closed loop: plant (RK4 at dt) + controller (continuous, or sampled with ZOH), run in C++."""

from __future__ import annotations

import functools
from typing import Optional

import numpy as np

from . import loop as _loop
from ._validation import real, vector
from .controller import IoLinearizingController, require_model
from .result import SimulationResult
from .signals import as_signals

__all__ = ["simulate", "simulate_open_loop", "SimulationDiverged"]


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
    monitor : pi_robust.fdi.Detector or pi_robust.monitoring.MonitorSettings, optional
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
    if not isinstance(round_to_step, bool):
        raise TypeError(f"round_to_step must be True or False, got {round_to_step!r}")
    t_final, dt, _, sample_time, _, record_every = _loop.check_times(
        t_final, dt, sample_time, record_every, round_to_step=round_to_step,
        hint=", or pass round_to_step=True to take the nearest")
    max_abs_state = real(max_abs_state, "max_abs_state", positive=True)
    loop = _loop.Loop(plant, controller, disturbance=disturbance, x0=x0, sample_time=sample_time,
                      input_delay=input_delay, measurement_noise=measurement_noise, noise_seed=noise_seed,
                      dropouts=dropouts, faults=faults, monitor=monitor)
    run = _loop.lower(loop, t_final, dt)
    _loop.check_start(loop, run.core)
    log = loop.plant._core_module.simulate(
        run.plant, run.core, run.disturbance, run.x0, run.z0, t_final, dt, run.sample_every, record_every,
        max_abs_state, run.reference_specs, run.noise, run.noise_seed, run.dropouts, run.delay_steps, run.fault_specs,
        run.plant_changes, run.integrators,
    )
    # the metadata is built when first read: everything it needs is immutable or a fresh copy
    info = functools.partial(_loop.run_info, loop, run, log, dt=dt, t_final=t_final, record_every=record_every)
    result = _loop.result(log, info)
    if log["diverged"]:
        raise SimulationDiverged(_name_singular_factors(log["message"], loop.plant, result), log["failure_time"],
                                 result)
    return result


def _name_singular_factors(message: str, plant, result) -> str:
    """A stop at a singular Gamma, for a generated model that watches factors of det Gamma: the
    message names them and their values at the first and the last recorded x^."""
    values = getattr(plant, "singular_factor_values", None)
    if values is None or "det Gamma" not in message or result.x_hat.shape[1] == 0:
        return message
    factors = plant.system.singular_factors
    if not factors:
        return message
    first, last = values(result.x_hat[:, 0]), values(result.x_hat[:, -1])
    named = ", ".join(f"{f} = {a:.4g} -> {b:.4g}" for f, a, b in zip(factors, first, last))
    return (f"{message}. This model's factors of det Gamma that can vanish, from t = {result.t[0]:.6g} s to the "
            f"last record t = {result.t[-1]:.6g} s: {named}")


def simulate_open_loop(plant, *, t_final: float, dt: float, input=None, disturbance=None, x0=None,
                       record_every: int = 1, max_abs_state: float = 1e6):
    """Integrate the plant alone under given input signals with the same C++ RK4.

    Returns ``(t, x)`` with ``x`` shaped (states, times). Raises :class:`SimulationDiverged` (with
    ``result=None``) if the state leaves `max_abs_state`.
    """
    require_model(plant)
    t_final, dt, _, _, _, record_every = _loop.check_times(t_final, dt, None, record_every)
    max_abs_state = real(max_abs_state, "max_abs_state", positive=True)
    inputs = as_signals(input, plant.n_inputs, "input")
    signals = as_signals(disturbance, plant.n_disturbances, "disturbance")
    x0 = _loop.default_state(plant) if x0 is None else vector(x0, "x0", plant.n_states)
    log = plant._core_module.simulate_open_loop(
        plant._core, _loop.signal_specs(inputs), _loop.signal_specs(signals), x0, t_final, dt, record_every,
        max_abs_state)
    if log["diverged"]:
        raise SimulationDiverged(log["message"], log["failure_time"], None)
    return log["t"], log["x"]
