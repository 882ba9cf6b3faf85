"""Argument checks shared by the public API: each names the argument and what would be valid."""

from __future__ import annotations

import math
import numbers
import operator
from typing import Any, Optional

import numpy as np


def real(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (optionally > 0 or >= 0), else TypeError/ValueError naming it."""
    if type(value) is float or type(value) is int:  # the common case, without the ABC checks
        x = float(value)
    elif isinstance(value, (bool, np.bool_)) or not (
        isinstance(value, numbers.Real) or (isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf")
    ):
        raise TypeError(f"{name} must be a real number, got {value!r} of type {type(value).__name__}")
    else:
        x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    if positive and not x > 0.0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    if nonnegative and not x >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {x!r}")
    return x


def integer(value: Any, name: str, *, minimum: int) -> int:
    """``value`` as an int >= minimum (bool rejected, numpy integers accepted)."""
    if type(value) is int:  # the common case
        n = value
    elif isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be an integer >= {minimum}, got the bool {value!r}")
    else:
        try:
            n = operator.index(value)
        except TypeError:
            raise TypeError(f"{name} must be an integer >= {minimum}, got {value!r} of type {type(value).__name__}") from None
    if n < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {n}")
    return n


def vector(value: Any, name: str, size: Optional[int] = None) -> np.ndarray:
    """``value`` as a finite 1-D float array (of ``size`` entries if given)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be an array of real numbers, got the string {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of real numbers ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    arr = np.array(arr, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def multiple_of(value: float, step: float, value_name: str, step_name: str) -> int:
    """The integer n with value = n * step, or ValueError when value is not such a multiple."""
    ratio = value / step
    if not math.isfinite(ratio) or ratio > 1e12:
        raise ValueError(f"{value_name} / {step_name} = {ratio:g} is too large (at most 1e12 steps)")
    n = int(round(ratio))
    if n < 1 or abs(n * step - value) > 1e-9 * max(abs(value), step):
        raise ValueError(
            f"{value_name} = {value!r} must be a positive integer multiple of {step_name} = {step!r} "
            f"(the nearest multiple is {max(n, 1) * step!r})"
        )
    return n
