"""Faults to inject into a simulated loop: actuators, sensors, plant parameters.

Each fault acts on the true plant and its sensors from its onset ``time`` on; the controller does
not know it. They are accepted by :func:`pi_robust.simulate` and by
:class:`pi_robust.batch.Scenario` (``faults=[...]``), and run inside the C++ loop, evaluated at
every RK4 stage and every sample (an onset is not rounded to the step grid).

- ``ActuatorBias(input, value, time)``: u_j + value reaches the plant;
- ``ActuatorGain(input, factor, time)``: factor * u_j reaches the plant (loss of effectiveness:
  factor < 1; 0.7 is a 30 % loss; 0 a dead actuator). Any finite factor is taken: a negative one
  reverses the input's sign (reversed wiring), as ``analysis``'s ``("input_gain", j)`` studies;
- ``SensorBias(output, value, time)``: the measured signal reads y_i + value;
- ``SensorDrift(output, rate, time)``: the measured signal reads y_i + rate (t - time);
- ``ParameterChange(name, value, time)``: the plant's parameter `name` jumps to `value` (a cracked
  spring, a lost mass); several accumulate in time order.

`input` is an input index or name (``plant.input_names``); `output` an index or name of a
measured signal (``plant.measurement_names``: the sensor vector the controller reads). Its type
(a non-empty str or an integer >= 0), the value's and the onset's (a finite real number, time >= 0)
are checked when the fault is built; the name or index itself against the plant by
:func:`pi_robust.simulate` and :class:`pi_robust.batch.Scenario`.

Examples
--------
>>> import pi_robust as pr
>>> plant = pr.ThreeMassChain()
>>> ctrl = pr.paper_controller()
>>> res = pr.simulate(plant, ctrl, t_final=2.0, dt=1e-4,
...                   faults=[pr.faults.ActuatorGain("u2", 0.7, time=1.0)])
>>> res.info["faults"][0]
'ActuatorGain(input=1, factor=0.7, time=1.0)'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Sequence, Tuple, Union

from ._validation import integer, real

__all__ = ["Fault", "ActuatorBias", "ActuatorGain", "SensorBias", "SensorDrift", "ParameterChange"]

Index = Union[int, str]

# the C++ FaultKind of each signal fault (faults.hpp)
_KIND = {"ActuatorBias": 0, "ActuatorGain": 1, "SensorBias": 2, "SensorDrift": 3}


class Fault:
    """Base class of the faults (see the module docstring)."""

    __slots__ = ()


def _index(value, names: Sequence[str], what: str, where: str) -> int:
    """An index into `names` from an int or a name; the error lists what is valid."""
    if isinstance(value, str):
        if value not in names:
            raise ValueError(f"{where}: no {what} named {value!r}; valid: {list(names)} or an index in "
                             f"[0, {len(names)})")
        return list(names).index(value)
    try:
        return integer(value, f"{where}: {what} index", minimum=0, maximum=len(names) - 1)
    except ValueError as exc:
        raise ValueError(f"{exc} (the {what}s: {list(names)})") from None


@dataclass(frozen=True)
class ActuatorBias(Fault):
    """u_j + value reaches the plant from `time` [s] on."""

    input: Index
    value: float
    time: float

    def __post_init__(self):
        _check_common(self, "value")


@dataclass(frozen=True)
class ActuatorGain(Fault):
    """factor * u_j reaches the plant from `time` [s] on (loss of effectiveness: factor < 1; any
    finite factor, a negative one a reversed sign)."""

    input: Index
    factor: float
    time: float

    def __post_init__(self):
        _check_common(self, "factor")


@dataclass(frozen=True)
class SensorBias(Fault):
    """The measured signal `output` reads y_i + value from `time` [s] on."""

    output: Index
    value: float
    time: float

    def __post_init__(self):
        _check_common(self, "value")


@dataclass(frozen=True)
class SensorDrift(Fault):
    """The measured signal `output` reads y_i + rate (t - time) from `time` [s] on."""

    output: Index
    rate: float
    time: float

    def __post_init__(self):
        _check_common(self, "rate")


@dataclass(frozen=True)
class ParameterChange(Fault):
    """The plant parameter `name` is `value` from `time` [s] on."""

    name: str
    value: float
    time: float

    def __post_init__(self):
        if not isinstance(self.name, str):
            raise TypeError(f"ParameterChange: name must be a parameter name (str), got {self.name!r}")
        if not self.name:
            raise ValueError("ParameterChange: name must be a parameter name (plant.parameters), got the empty str ''")
        _check_common(self, "value")


def _check_common(fault, value_field: str) -> None:
    cls = type(fault).__name__
    object.__setattr__(fault, value_field, real(getattr(fault, value_field), f"{cls}: {value_field}"))
    object.__setattr__(fault, "time", real(fault.time, f"{cls}: time", nonnegative=True))
    field = "input" if hasattr(fault, "input") else "output" if hasattr(fault, "output") else None
    if field is None:
        return
    target = getattr(fault, field)
    what = ("an input name (str, plant.input_names) or index" if field == "input" else
            "a measured signal's name (str, plant.measurement_names) or index")
    if isinstance(target, str):
        if not target:
            raise ValueError(f"{cls}: {field} must be {what}, got the empty str ''")
        return
    try:
        integer(target, f"{cls}: {field}", minimum=0)
    except TypeError:
        raise TypeError(f"{cls}: {field} must be {what} (an integer >= 0), got {target!r} "
                        f"of type {type(target).__name__}") from None


def describe(fault: Fault, plant) -> str:
    """The fault with its target resolved to an index (what result.info records)."""
    if isinstance(fault, ParameterChange):
        return f"ParameterChange(name={fault.name!r}, value={fault.value!r}, time={fault.time!r})"
    if isinstance(fault, (ActuatorBias, ActuatorGain)):
        target = f"input={_index(fault.input, plant.input_names, 'input', type(fault).__name__)}"
    else:
        target = f"output={_index(fault.output, plant.measurement_names, 'measured signal', type(fault).__name__)}"
    value_field = {"ActuatorBias": "value", "ActuatorGain": "factor", "SensorBias": "value",
                   "SensorDrift": "rate"}[type(fault).__name__]
    return f"{type(fault).__name__}({target}, {value_field}={getattr(fault, value_field)!r}, time={fault.time!r})"


def check(faults, plant, name: str = "faults") -> Tuple[Fault, ...]:
    """`faults` as a tuple of Fault, each target checked against `plant` (its inputs, its
    measured signals, its parameters, and a valid value for a parameter)."""
    if faults is None:
        return ()
    if isinstance(faults, Fault):
        raise TypeError(f"{name} must be a sequence of pi_robust.faults faults, got a single {type(faults).__name__}: "
                        f"pass [{type(faults).__name__}(...)]")
    try:
        items = tuple(faults)
    except TypeError:
        raise TypeError(f"{name} must be a sequence of pi_robust.faults faults, got {type(faults).__name__}") from None
    for k, f in enumerate(items):
        where = f"{name}[{k}]"
        if not isinstance(f, Fault):
            raise TypeError(f"{where} must be a pi_robust.faults fault (ActuatorBias, ActuatorGain, SensorBias, "
                            f"SensorDrift, ParameterChange), got {type(f).__name__}")
        if isinstance(f, (ActuatorBias, ActuatorGain)):
            _index(f.input, plant.input_names, "input", where)
        elif isinstance(f, (SensorBias, SensorDrift)):
            _index(f.output, plant.measurement_names, "measured signal", where)
        else:
            params = plant.parameters
            if f.name not in params:
                raise ValueError(f"{where}: the plant {type(plant).__name__} has no parameter {f.name!r}; "
                                 f"valid: {sorted(params)}")
            try:
                _with_parameters(plant, {**params, f.name: f.value})
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{where}: {f.name} = {f.value!r} is not a valid value: {exc}") from None
    return items


def _with_parameters(plant, params: dict):
    if hasattr(plant, "with_parameters"):
        return plant.with_parameters(**params)
    return type(plant)(**params)


def lower(faults: Sequence[Fault], plant, t_final: float, name: str = "faults") -> Tuple[List[tuple], List[tuple]]:
    """The checked faults as the C++ loop takes them: ``(kind, index, value, time)`` per signal
    fault and ``(time, plant core)`` per parameter change (accumulated, in time order). Raises
    ValueError for an onset outside the run [0, t_final]."""
    signal, changes = [], []
    for k, f in enumerate(faults):
        if f.time > t_final * (1 + 1e-12):
            raise ValueError(f"{name}[{k}]: time = {f.time!r} is outside the run [0, t_final = {t_final!r}]")
        if isinstance(f, ParameterChange):
            changes.append(f)
            continue
        kind = _KIND[type(f).__name__]
        if kind < 2:
            index = _index(f.input, plant.input_names, "input", f"{name}[{k}]")
            value = f.value if kind == 0 else f.factor
        else:
            index = _index(f.output, plant.measurement_names, "measured signal", f"{name}[{k}]")
            value = f.value if kind == 2 else f.rate
        signal.append((kind, index, float(value), float(f.time)))
    params = dict(plant.parameters)
    lowered = []
    for f in sorted(changes, key=lambda c: c.time):  # stable: equal times apply in list order
        params[f.name] = f.value
        lowered.append((float(f.time), _with_parameters(plant, params)._core))
    return signal, lowered
