"""Disturbance and reference signals.

A signal is a real function of time described in a form that the C++ core
can evaluate without calling back into Python: a constant, sines and
piecewise-linear tables, added together.  Every signal reduces, through
:meth:`Signal._components`, to

.. math::

    s(t) = c + \\sum_k a_k \\sin(\\omega_k t + \\varphi_k) + \\sum_j T_j(t)

where each :math:`T_j` interpolates linearly between its samples and holds
its first and last value outside them (like :func:`numpy.interp`).

Signals combine with ``+``, ``-`` and scaling by real numbers::

    >>> from pi_robust.signals import Constant, Sine
    >>> d = 0.5 + Sine(0.1, omega=2.0) - Constant(0.2)
    >>> d
    Sum([Constant(0.5), Sine(amplitude=0.1, omega=2.0, phase=0.0), Constant(-0.2)])
    >>> round(d(0.0), 12)
    0.3

Only sums of signals and products with a real scalar are supported: the
product of two signals is not of the form above and raises ``TypeError``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from . import _core
from ._validation import integer, is_real_scalar, real, vector

__all__ = [
    "Step",
    "Signal",
    "Constant",
    "Sine",
    "Table",
    "Sum",
    "as_signal",
    "as_signals",
]


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
_is_real_scalar = is_real_scalar


def _real(value: Any, what: str) -> float:
    """``value`` as a finite float, or TypeError/ValueError naming ``what`` (see ``_validation.real``)."""
    return real(value, what)


def _real_array(value: Any, what: str) -> np.ndarray:
    """``value`` as a read-only 1-D finite float64 copy, or TypeError/ValueError naming ``what``."""
    return vector(value, what, readonly=True)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _array_repr(arr: np.ndarray) -> str:
    return np.array2string(arr, separator=", ", threshold=8, edgeitems=3)


def _as_time(t: Any) -> np.ndarray:
    if isinstance(t, float):  # the common case: one time (a Python float or np.float64)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        return np.asarray(t)
    if isinstance(t, (bool, np.bool_)):
        raise TypeError(f"t must be real numbers, got {t!r}")
    arr = np.asarray(t)
    if arr.dtype.kind not in "iuf":
        raise TypeError(
            f"t must be a real number or an array of real numbers, got "
            f"dtype {arr.dtype} ({_short(t)})"
        )
    if arr.dtype.kind == "f":  # integers are finite
        finite = np.isfinite(arr)
        if not finite.all():
            if arr.ndim == 0:
                raise ValueError(f"t must be finite, got {float(arr)!r}")
            i = int(np.flatnonzero(~finite.ravel())[0])
            raise ValueError(f"t must be finite, got {float(arr.ravel()[i])!r} at (flat) index {i}")
    return arr.astype(np.float64, copy=False)


# --------------------------------------------------------------------------
# base class
# --------------------------------------------------------------------------
class Signal:
    """Base class of all signals: a real function of time.

    Subclasses implement ``_evaluate`` (array in, array of the same shape
    out), ``_scaled`` (a signal of the same kind multiplied by a real
    number) and ``_components``.

    Notes
    -----
    ``__array_ufunc__ = None`` makes numpy scalars and arrays defer to the
    signal's own operators, so ``np.float64(2.0) * signal`` is a signal.
    Signals compare by identity; they are immutable.
    """

    __slots__ = ("_spec_cache", "_repr_cache")
    __array_ufunc__ = None

    # -- evaluation ---------------------------------------------------------
    def __call__(self, t: Any) -> float | np.ndarray:
        """Evaluate the signal.

        Parameters
        ----------
        t : float or array_like
            Time(s) in seconds.

        Returns
        -------
        float or numpy.ndarray
            A Python float for a scalar ``t``, otherwise a float64 array of
            the same shape as ``t``. A value beyond the double range (terms near
            1.8e308 that add up past it) is +-inf, as in IEEE arithmetic, without a
            RuntimeWarning; a simulation driven by it stops as diverged.

        Raises
        ------
        TypeError
            If ``t`` is not real (a bool, a string, complex).
        ValueError
            If ``t`` (or an entry of it) is NaN or infinite.
        """
        tt = _as_time(t)
        with np.errstate(over="ignore"):
            values = np.asarray(self._evaluate(tt), dtype=np.float64)
        if tt.ndim == 0:
            return float(values)
        return np.broadcast_to(values, tt.shape).copy()

    def _evaluate(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def _scaled(self, factor: float) -> Signal:  # pragma: no cover
        raise NotImplementedError

    def _components(
        self,
    ) -> tuple[float, list[tuple[float, float, float]], list[tuple[np.ndarray, np.ndarray]]]:
        """Reduce the signal to the form the C++ core evaluates.

        Returns
        -------
        constant : float
            Sum of all constant terms.
        sines : list of (float, float, float)
            Every sine as ``(amplitude, omega, phase)``.
        tables : list of (numpy.ndarray, numpy.ndarray)
            Every table as read-only float64 arrays ``(t, values)``.
        """
        raise NotImplementedError  # pragma: no cover

    def _steps(self) -> list[tuple[float, float, float, int]]:
        """Every (shaped) step as ``(time, height, omega, order)``; none for most signals."""
        return []

    def _repr(self) -> str:
        """repr(self), computed once (signals are immutable): result metadata records it per run."""
        try:
            return self._repr_cache
        except AttributeError:
            self._repr_cache = text = repr(self)
            return text

    def _spec(self) -> tuple:
        """The signal as plain data for the C++ bindings, ``(constant, sines, tables, steps)``.

        Computed once and kept (signals are immutable), so repeated simulations of the same
        signals do not convert them again.
        """
        try:
            return self._spec_cache
        except AttributeError:
            pass
        c, sines, tables = self._components()
        spec = (float(c), [tuple(map(float, s)) for s in sines],
                [(np.asarray(t, float), np.asarray(v, float)) for t, v in tables],
                [(float(t), float(h), float(w), int(n)) for t, h, w, n in self._steps()])
        self._spec_cache = spec
        return spec

    def _to_core(self):
        """The signal as a C++ signal (``pi_robust._core.Signal``: its value and exact
        derivatives at any time, as the loops evaluate it)."""
        c, sines, tables, steps = self._spec()
        return _core.Signal(c, sines, [_core.Table(t, v) for t, v in tables], steps)

    # -- arithmetic ---------------------------------------------------------
    def __add__(self, other: Any) -> Sum:
        if isinstance(other, Signal):
            return Sum([self, other])
        if _is_real_scalar(other):
            return Sum([self, Constant(_real(other, "Signal + number: number"))])
        return NotImplemented

    def __radd__(self, other: Any) -> Sum:
        if isinstance(other, Signal):  # pragma: no cover - handled by __add__
            return Sum([other, self])
        if _is_real_scalar(other):
            return Sum([Constant(_real(other, "number + Signal: number")), self])
        return NotImplemented

    def __neg__(self) -> Signal:
        return self._scaled(-1.0)

    def __pos__(self) -> Signal:
        return self

    def __sub__(self, other: Any) -> Sum:
        if isinstance(other, Signal):
            return Sum([self, -other])
        if _is_real_scalar(other):
            return Sum([self, Constant(-_real(other, "Signal - number: number"))])
        return NotImplemented

    def __rsub__(self, other: Any) -> Sum:
        if _is_real_scalar(other):
            return Sum([Constant(_real(other, "number - Signal: number")), -self])
        return NotImplemented

    def __mul__(self, other: Any) -> Signal:
        if _is_real_scalar(other):
            return self._scaled(_real(other, "Signal * factor: factor"))
        if isinstance(other, Signal):
            raise TypeError(f"Signal * factor: a Signal can be multiplied by a real number only (signals "
                            f"combine with +, - and scaling), got {type(self).__name__} * {type(other).__name__}")
        return NotImplemented

    def __rmul__(self, other: Any) -> Signal:
        if _is_real_scalar(other):
            return self._scaled(_real(other, "factor * Signal: factor"))
        return NotImplemented

    def __truediv__(self, other: Any) -> Signal:
        if isinstance(other, Signal):
            raise TypeError(f"Signal / divisor: a Signal can be divided by a real number only, got "
                            f"{type(self).__name__} / {type(other).__name__}")
        if _is_real_scalar(other):
            divisor = _real(other, "Signal / divisor: divisor")
            if divisor == 0.0:
                raise ZeroDivisionError("Signal / divisor: divisor must be non-zero, got 0.0")
            return self._scaled(1.0 / divisor)
        return NotImplemented


# --------------------------------------------------------------------------
# concrete signals
# --------------------------------------------------------------------------
class Constant(Signal):
    """A constant signal ``s(t) = value``.

    Parameters
    ----------
    value : float
        Finite real value.
    """

    __slots__ = ("_value",)

    def __init__(self, value: float = 0.0) -> None:
        self._value = _real(value, "Constant: value")

    @property
    def value(self) -> float:
        """float: The constant value."""
        return self._value

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.full(t.shape, self._value)

    def _scaled(self, factor: float) -> Constant:
        return Constant(self._value * factor)

    def _components(self):
        return self._value, [], []

    def __repr__(self) -> str:
        return f"Constant({self._value!r})"


class Sine(Signal):
    """A sinusoid ``s(t) = amplitude * sin(omega * t + phase)``.

    Parameters
    ----------
    amplitude : float
        Finite real amplitude (may be negative).
    omega : float
        Angular frequency in rad/s, ``|omega| <= 1e15``.
    phase : float, optional
        Phase in rad, ``|phase| <= 1e15``, default 0.

    Raises
    ------
    ValueError
        For a non-finite value, or omega or phase beyond 1e15 in magnitude (where
        ``omega * t + phase`` would lose every digit of the phase, or overflow).
    """

    __slots__ = ("_amplitude", "_omega", "_phase")

    #: Largest absolute value of omega and of phase a Sine accepts.
    MAX_ARGUMENT = 1e15

    def __init__(self, amplitude: float, omega: float, phase: float = 0.0) -> None:
        self._amplitude = _real(amplitude, "Sine: amplitude")
        self._omega = _real(omega, "Sine: omega")
        self._phase = _real(phase, "Sine: phase")
        for name, value in (("omega", self._omega), ("phase", self._phase)):
            if abs(value) > self.MAX_ARGUMENT:
                raise ValueError(f"Sine: {name} must satisfy |{name}| <= {self.MAX_ARGUMENT:g}, got {value!r}")

    @property
    def amplitude(self) -> float:
        """float: Amplitude."""
        return self._amplitude

    @property
    def omega(self) -> float:
        """float: Angular frequency in rad/s."""
        return self._omega

    @property
    def phase(self) -> float:
        """float: Phase in rad."""
        return self._phase

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return self._amplitude * np.sin(self._omega * t + self._phase)

    def _scaled(self, factor: float) -> Sine:
        return Sine(self._amplitude * factor, self._omega, self._phase)

    def _components(self):
        return 0.0, [(self._amplitude, self._omega, self._phase)], []

    def __repr__(self) -> str:
        return (
            f"Sine(amplitude={self._amplitude!r}, omega={self._omega!r}, "
            f"phase={self._phase!r})"
        )


class Table(Signal):
    """A piecewise-linear signal through samples ``(t[i], values[i])``.

    Between samples the signal interpolates linearly; before ``t[0]`` it is
    ``values[0]`` and after ``t[-1]`` it is ``values[-1]`` (exactly
    :func:`numpy.interp`).  A single sample is a constant.

    Parameters
    ----------
    t : array_like
        1-D, finite, strictly increasing sample times, at least one.
    values : array_like
        1-D finite values, same length as ``t``.

    Notes
    -----
    The arrays are stored as read-only float64 copies, exposed as
    :attr:`t` and :attr:`values`.
    """

    __slots__ = ("_t", "_values")

    def __init__(self, t: Any, values: Any) -> None:
        tt = _real_array(t, "Table: t")
        vv = _real_array(values, "Table: values")
        if tt.size == 0:
            raise ValueError("Table: t must have at least 1 sample, got 0")
        if vv.shape != tt.shape:
            raise ValueError(
                f"Table: values must have the same length as t ({tt.size}), "
                f"got {vv.size}"
            )
        increasing = tt[1:] > tt[:-1]  # a comparison: np.diff could overflow for huge times
        if not increasing.all():
            i = int(np.flatnonzero(~increasing)[0])
            raise ValueError(
                "Table: t must be strictly increasing, got "
                f"t[{i}]={float(tt[i])!r} followed by t[{i + 1}]={float(tt[i + 1])!r}"
            )
        self._t = tt
        self._values = vv

    @property
    def t(self) -> np.ndarray:
        """numpy.ndarray: Sample times (read-only)."""
        return self._t

    @property
    def values(self) -> np.ndarray:
        """numpy.ndarray: Sample values (read-only)."""
        return self._values

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.interp(t, self._t, self._values)

    def _scaled(self, factor: float) -> Table:
        return Table(self._t, self._values * factor)

    def _components(self):
        return 0.0, [], [(self._t, self._values)]

    def __repr__(self) -> str:
        return f"Table(t={_array_repr(self._t)}, values={_array_repr(self._values)})"


class Sum(Signal):
    """The sum of several signals.

    Parameters
    ----------
    terms : iterable of Signal or float
        The terms; real numbers become :class:`Constant` and nested
        :class:`Sum` objects are flattened, so :attr:`terms` never holds a
        ``Sum``.  An empty sum is the zero signal.
    """

    __slots__ = ("_terms",)

    def __init__(self, terms: Iterable[Signal | float] = ()) -> None:
        if isinstance(terms, (Signal, str, bytes, Mapping)) or not isinstance(terms, Iterable):
            raise TypeError(
                "Sum: terms must be an iterable of Signal or real numbers, got "
                f"{type(terms).__name__}"
            )
        flat: list[Signal] = []
        for i, term in enumerate(terms):
            if isinstance(term, Sum):
                flat.extend(term._terms)
            elif isinstance(term, Signal):
                flat.append(term)
            elif _is_real_scalar(term):
                flat.append(Constant(_real(term, f"Sum: terms[{i}]")))
            else:
                raise TypeError(
                    f"Sum: terms[{i}] must be a Signal or a finite real number, "
                    f"got {_short(term)} of type {type(term).__name__}"
                )
        self._terms = tuple(flat)

    @property
    def terms(self) -> tuple[Signal, ...]:
        """tuple of Signal: The (flattened) terms."""
        return self._terms

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        total = np.zeros(t.shape)
        for term in self._terms:
            total = total + term._evaluate(t)
        return total

    def _scaled(self, factor: float) -> Sum:
        return Sum([term._scaled(factor) for term in self._terms])

    def _components(self):
        constant = 0.0
        sines: list[tuple[float, float, float]] = []
        tables: list[tuple[np.ndarray, np.ndarray]] = []
        for term in self._terms:
            c, s, tab = term._components()
            constant += c
            sines.extend(s)
            tables.extend(tab)
        return constant, sines, tables

    def _steps(self):
        return [st for term in self._terms for st in term._steps()]

    def __repr__(self) -> str:
        return "Sum([" + ", ".join(repr(term) for term in self._terms) + "])"


class Step(Signal):
    """A step of `height` at `time`, optionally shaped into a smooth set-point transition.

    Parameters
    ----------
    height : float
    time : float, default 0.0
        The step happens at ``t = time`` (the value is `height` from then on). Any finite time:
        a raw step at ``time <= 0`` is `height` throughout a run (which starts at t = 0); a shaped
        step at ``time < 0`` is a transition already under way at t = 0.
    omega : float, optional
        With `omega` the step is passed through the set-point shaper omega^n / (s + omega)^n:
        ``height * [1 - exp(-tau) sum_{j<n} tau^j / j!]``, tau = omega (t - time), which with its
        first n - 1 derivatives is continuous. Give `order` too.
    order : int, optional
        n, 1 <= n <= 12; for a reference of an output of relative degree r use n = r + 1 so the
        fed-forward y_ref^(r) is continuous too.

    Notes
    -----
    A raw step has zero derivatives (the impulses are dropped); as a reference it therefore just
    jumps the set-point, kicking the high-gain observers through the law. See
    :class:`pi_robust.IoLinearizingController`'s `reference_shaper`, which builds shaped steps.
    """

    __slots__ = ("_height", "_time", "_omega", "_order")

    def __init__(self, height: float, time: float = 0.0, *, omega: float | None = None,
                 order: int | None = None) -> None:
        self._height = _real(height, "Step: height")
        self._time = _real(time, "Step: time")
        if (omega is None) != (order is None):
            raise ValueError("Step: give both omega and order for a shaped step, or neither")
        if omega is None:
            self._omega, self._order = 0.0, 0
        else:
            self._omega = _real(omega, "Step: omega")
            if self._omega <= 0:
                raise ValueError(f"Step: omega must be > 0, got {self._omega!r}")
            self._order = integer(order, "Step: order", minimum=1, maximum=12)

    height = property(lambda self: self._height, doc="Height of the step.")
    time = property(lambda self: self._time, doc="When the step happens [s].")
    omega = property(lambda self: self._omega, doc="Shaper bandwidth [rad/s] (0 for a raw step).")
    order = property(lambda self: self._order, doc="Shaper order n (0 for a raw step).")

    def _evaluate(self, t: np.ndarray) -> np.ndarray:
        after = t >= self._time
        if self._order == 0:
            return np.where(after, self._height, 0.0)
        tau = np.where(after, self._omega * (t - self._time), 0.0)
        term = np.ones_like(tau)
        total = np.ones_like(tau)
        for j in range(1, self._order):
            term = term * tau / j
            total = total + term
        return np.where(after, self._height * (1.0 - np.exp(-tau) * total), 0.0)

    def _scaled(self, factor: float) -> "Step":
        if self._order == 0:
            return Step(self._height * factor, self._time)
        return Step(self._height * factor, self._time, omega=self._omega, order=self._order)

    def _components(self):
        return 0.0, [], []

    def _steps(self):
        return [(self._time, self._height, self._omega, self._order)]

    def __repr__(self) -> str:
        shaped = f", omega={self._omega!r}, order={self._order!r}" if self._order else ""
        return f"Step({self._height!r}, {self._time!r}{shaped})"


# --------------------------------------------------------------------------
# conversion helpers
# --------------------------------------------------------------------------
def as_signal(obj: Any, name: str) -> Signal:
    """Convert ``obj`` to a :class:`Signal`.

    Parameters
    ----------
    obj : Signal or float
        A signal (returned as is) or a finite real number (made a
        :class:`Constant`).
    name : str
        Name of the argument, used in error messages.

    Returns
    -------
    Signal

    Raises
    ------
    TypeError
        If ``obj`` is neither a Signal nor a real number (``bool`` is
        rejected).
    ValueError
        If ``obj`` is a non-finite number.
    """
    if not isinstance(name, str):
        raise TypeError(f"as_signal: name must be a str (the argument's name), got {_short(name)} "
                        f"of type {type(name).__name__}")
    if isinstance(obj, Signal):
        return obj
    if _is_real_scalar(obj):
        return Constant(_real(obj, name))
    raise TypeError(
        f"{name} must be a Signal or a finite real number, got "
        f"{_short(obj)} of type {type(obj).__name__}"
    )


def as_signals(obj: Any, count: int, name: str) -> list[Signal]:
    """Convert ``obj`` to a list of exactly ``count`` signals.

    Parameters
    ----------
    obj : sequence of (Signal or float), or None
        ``None`` means ``count`` zero signals; otherwise a sequence (list,
        tuple, 1-D array, ...) of exactly ``count`` items, each converted
        with :func:`as_signal` under the name ``f"{name}[{i}]"``.
    count : int
        Required number of signals (non-negative).
    name : str
        Name of the argument, used in error messages.

    Returns
    -------
    list of Signal

    Raises
    ------
    TypeError
        If ``obj`` is not a sequence (a single Signal, a number, a string
        or a mapping is rejected), or an item cannot be converted.
    ValueError
        If the length differs from ``count``.
    """
    if not isinstance(name, str):
        raise TypeError(f"as_signals: name must be a str (the argument's name), got {_short(name)} "
                        f"of type {type(name).__name__}")
    if (type(obj) is list or type(obj) is tuple) and type(count) is int and len(obj) == count >= 0 \
            and all(isinstance(item, Signal) for item in obj):
        return list(obj)  # the common case: already signals
    if isinstance(count, (bool, np.bool_)) or not isinstance(count, numbers.Integral) or count < 0:
        raise ValueError(f"as_signals: count must be a non-negative integer, got {count!r}")
    count = int(count)
    if obj is None:
        return [_ZERO] * count
    if (
        isinstance(obj, (Signal, str, bytes, Mapping))
        or not isinstance(obj, Iterable)
        or (isinstance(obj, np.ndarray) and obj.ndim != 1)
    ):
        raise TypeError(
            f"{name} must be None or a sequence of {count} signals or numbers, "
            f"got {_short(obj)} of type {type(obj).__name__}"
        )
    items = list(obj)
    if len(items) != count:
        raise ValueError(
            f"{name} must have exactly {count} items, got {len(items)}"
        )
    return [as_signal(item, f"{name}[{i}]") for i, item in enumerate(items)]


#: The zero signal of ``as_signals(None, n, ...)``: one immutable object shared by every run, so
#: its conversion for the C++ core (``Signal._spec``) is made once.
_ZERO = Constant(0.0)
