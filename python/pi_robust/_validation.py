"""The one place where the public API checks its arguments and writes files atomically.

Every check names the argument and says what would be valid.  The rules, the same for every
module (``design``, ``signals``, ``result``, ``simulate``, ``controller``, ...):

- a *real number* is a Python or numpy integer or float, a :class:`fractions.Fraction`, a
  :class:`decimal.Decimal` or a 0-d real array; ``bool`` is not one (``TypeError``), nor is a
  string or a complex number (``TypeError``);
- an array where a number is expected (``[1.0]``, ``np.array([1.0])``) is a ``ValueError``
  (a wrong shape, as in numpy), whatever its length;
- an array of real numbers may hold any of the numbers above (an object array of Decimals is
  converted); strings, bools and complex entries are a ``TypeError``, a ragged nesting a
  ``ValueError``;
- a non-finite value is a ``ValueError``.

:func:`write_atomic` writes a file through a temporary file in the same directory that is
renamed over the destination, so a crash never leaves a half-written file behind.
"""

from __future__ import annotations

import decimal
import math
import numbers
import operator
import os
import secrets
from pathlib import Path
from typing import Any, Callable, Optional, Union

import numpy as np

__all__ = [
    "is_real_scalar",
    "real",
    "integer",
    "boolean",
    "real_array",
    "vector",
    "multiple_of",
    "iterable",
    "path_like",
    "write_atomic",
]


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_real_scalar(value: Any) -> bool:
    """True for a real number as defined above (bool excluded), False otherwise."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (numbers.Real, decimal.Decimal)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf"


def real(value: Any, name: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (optionally > 0 or >= 0).

    Raises
    ------
    TypeError
        For a bool, string, complex number or other non-number.
    ValueError
        For an array (of any length, ``[1.0]`` included), a non-finite value, or one that breaks
        the sign requirement.
    """
    if type(value) is float or type(value) is int:  # the common case, without the ABC checks
        x = float(value)
    elif is_real_scalar(value):
        x = float(value)
    elif isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, (str, bytes)):
        arr = real_array(value, name)  # TypeError for non-numbers inside
        raise ValueError(f"{name} must be a real number (a scalar), got an array of shape {arr.shape}")
    else:
        req = " > 0" if positive else " >= 0" if nonnegative else ""
        raise TypeError(f"{name} must be a finite real number{req}, got {_short(value)} "
                        f"of type {type(value).__name__}")
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    if positive and not x > 0.0:
        raise ValueError(f"{name} must be > 0, got {x!r}")
    if nonnegative and not x >= 0.0:
        raise ValueError(f"{name} must be >= 0, got {x!r}")
    return x


def integer(value: Any, name: str, *, minimum: int, maximum: Optional[int] = None) -> int:
    """``value`` as an int in [minimum, maximum] (bool rejected, numpy integers accepted)."""
    bounds = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
    if type(value) is int:  # the common case
        n = value
    elif isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be an integer {bounds}, got the bool {value!r}")
    else:
        try:
            n = operator.index(value)
        except TypeError:
            raise TypeError(f"{name} must be an integer {bounds}, got {_short(value)} "
                            f"of type {type(value).__name__}") from None
    if n < minimum or (maximum is not None and n > maximum):
        raise ValueError(f"{name} must be an integer {bounds}, got {n}")
    return n


def boolean(flag: Any, name: str) -> bool:
    """``flag`` as a bool; anything but True/False (numpy's included) is a TypeError."""
    if not isinstance(flag, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {_short(flag)}")
    return bool(flag)


def real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a float ndarray of any shape (a new array only when a conversion is needed).

    Raises
    ------
    TypeError
        For a string, or entries that are not real numbers (bools, complex, strings, None).
    ValueError
        For a ragged nesting.
    """
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a real number or array of real numbers, got the string {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a rectangular array of real numbers, got {_short(value)} ({exc})") from None
    kind = arr.dtype.kind
    if kind in "iuf":
        if isinstance(value, (list, tuple)):  # numpy takes a bool among numbers as 0 or 1
            where = _bool_entry(value)
            if where is not None:
                raise TypeError(f"{name} must hold real numbers, not bools, got the bool {where[1]!r} at index "
                                f"{where[0]}")
        return arr.astype(float, copy=False)
    if kind == "c":
        raise TypeError(f"{name} must be an array of real numbers (not complex), got {_short(value)}")
    if kind == "b":
        raise TypeError(f"{name} must be a 1-D array of real numbers, not bools, got {_short(value)}"
                        if arr.ndim == 1 else f"{name} must contain real numbers, not bools, got {_short(value)}")
    if kind == "O" and not any(item is None or isinstance(item, (bool, np.bool_, str, bytes, complex, np.complexfloating))
                               for item in arr.flat):
        try:  # Decimal, Fraction, sympy numbers, ...: anything float() takes
            return arr.astype(float)
        except (TypeError, ValueError):
            pass
    what = "a 1-D array of real numbers" if arr.ndim == 1 else "real numbers"
    raise TypeError(f"{name} must be {what}, got {_short(value)} of dtype {arr.dtype}")


_SUSPECT = frozenset({bool, np.bool_, list, tuple, np.ndarray})  # entry types _bool_entry must look into


def _bool_entry(value: Any, prefix: tuple = ()) -> Optional[tuple]:
    """(index, entry) of the first bool in a nested list/tuple (or bool array inside it), else None."""
    if _SUSPECT.isdisjoint(map(type, value)):  # one C-level pass; the loop below only runs when needed
        return None
    for i, item in enumerate(value):
        index = prefix + (i,)
        if isinstance(item, (bool, np.bool_)) or (isinstance(item, np.ndarray) and item.dtype.kind == "b"):
            return (index[0] if len(index) == 1 else index), item
        if isinstance(item, (list, tuple)):
            found = _bool_entry(item, index)
            if found is not None:
                return found
    return None


def vector(value: Any, name: str, size: Optional[int] = None, *, readonly: bool = False) -> np.ndarray:
    """``value`` as a finite 1-D float array (a copy; of ``size`` entries if given)."""
    arr = np.array(real_array(value, name), dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got an array of shape {arr.shape}")
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}")
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be finite, got {float(arr[i])!r} at index {i}")
    if readonly:
        arr.setflags(write=False)
    return arr


def multiple_of(value: float, step: float, value_name: str, step_name: str, *, rounding: bool = False,
                hint: str = "") -> int:
    """The integer n with value = n * step.

    Parameters
    ----------
    value, step : float
        Both > 0 (checked by the caller).
    value_name, step_name : str
        The arguments' names, for the message.
    rounding : bool, default False
        False: a value that is not an integer multiple of the step (to 1e-9 relative) is a
        ValueError that names the two nearest multiples.  True: the nearest multiple (at least
        one step) is taken instead.
    hint : str, optional
        Appended to the error message (e.g. the option that rounds).

    Returns
    -------
    int
        n >= 1.
    """
    ratio = value / step
    if not math.isfinite(ratio) or ratio > 1e12:
        raise ValueError(f"{value_name} / {step_name} = {ratio:g} is too large (at most 1e12 steps)")
    n = max(int(round(ratio)), 1)
    if rounding:
        return n
    if abs(n * step - value) > 1e-9 * max(abs(value), step):
        below, above = max(math.floor(ratio), 1), max(math.ceil(ratio), 1)
        nearest = sorted({below, above})
        choices = " or ".join(f"{value_name}={k * step:.12g} ({k} steps)" for k in nearest)
        raise ValueError(
            f"{value_name} = {value!r} must be a positive integer multiple of {step_name} = {step!r}; "
            f"use {choices}{hint}"
        )
    return n


def iterable(value: Any, name: str, what: str) -> Any:
    """``value`` if it is an iterable other than a str (a list, tuple, array, generator, ...);
    else TypeError naming it: "`name` must be a sequence of `what`"."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise TypeError(f"{name} must be a sequence of {what}, got {value!r}")
    return value


def path_like(value: Any, name: str, what: str = "") -> Union[str, os.PathLike]:
    """``value`` if it is a str or os.PathLike; else TypeError naming it (`what` is added to
    the message, e.g. " (a directory)")."""
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike){what}, got {_short(value)} "
                        f"of type {type(value).__name__}")
    return value


def write_atomic(path: Union[str, os.PathLike], writer: Callable[[Any], None], *, binary: bool = True,
                 use_path: bool = False) -> Path:
    """Write ``path`` through a temporary file in its directory, renamed over it when complete.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; an existing file is replaced, the directory must exist.
    writer : callable
        Called once with an open file object (``use_path=False``) or with the temporary file's
        path as a str (``use_path=True``, for writers that open the file themselves, such as
        ``Figure.savefig(path, format=...)``; pass the format explicitly, the temporary name ends
        in ``.tmp``).
    binary : bool, default True
        Open the file in binary (``"wb"``) or text mode (``"w"``, UTF-8) for ``writer``.
    use_path : bool, default False
        See ``writer``.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    TypeError
        If `path` is not a str or os.PathLike.
    FileNotFoundError
        If the directory of `path` does not exist (``NotADirectoryError`` if it is a file,
        ``IsADirectoryError`` if `path` itself is a directory); the message names `path`.
    OSError
        If the file cannot be created (e.g. ``PermissionError``), naming `path`, or from `writer`.

    Notes
    -----
    The file gets the mode a plain ``open()`` would give it (0o666 minus the umask) and is
    flushed to disk before the rename; if anything fails, the temporary file is removed and
    ``path`` is untouched.
    """
    name = "path"
    dest = Path(os.fspath(path_like(path, name)))
    directory = dest.parent
    if not directory.is_dir():
        if directory.exists():
            raise NotADirectoryError(f"{name} {str(path)!r}: {str(directory)!r} is not a directory")
        raise FileNotFoundError(f"{name} {str(path)!r}: the directory {str(directory)!r} does not exist "
                                "(create it first)")
    if dest.is_dir():
        raise IsADirectoryError(f"{name} {str(path)!r} is a directory; give a file name")
    while True:
        tmp = directory / f".{dest.name}.{secrets.token_hex(6)}.tmp"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask decides the mode
        except FileExistsError:  # pragma: no cover - astronomically rare
            continue
        except OSError as exc:  # e.g. no write permission: name the destination, not the temporary file
            raise type(exc)(exc.errno, f"{name} {str(path)!r}: cannot create a file in {str(directory)!r}: "
                                       f"{exc.strerror}") from None
        break
    try:
        if use_path:
            os.close(fd)
            writer(str(tmp))
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        else:
            with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as fh:
                writer(fh)
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, dest)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return dest
