"""Symbolic analysis of input-output linearizable systems (sections 2-4 of the paper), by sympy.

Describe a system x' = f(x) + g(x) u + E d, y = h(x) (eq. 1) with sympy expressions and numeric
parameter values; :class:`ControlAffineSystem` derives what the method needs: relative degrees,
decoupling matrix Gamma(x) (eq. 4), alpha(x) = [L_f^{r_i} h_i] (eq. 3), the transformed
disturbance (eq. 5), the zero dynamics when r < n, where Gamma is (nearly) singular, and which
disturbance components the observers can reconstruct (section 4.2). Systems of the mechanical
class (eq. 19-22) compile to the same C++ loop as the built-in model (:meth:`compile`).

Examples
--------
A mass on a cubic spring, force input, position measured and controlled:

>>> import sympy as sp
>>> from pi_robust.symbolic import mechanical_system
>>> q, w, u = sp.symbols("q w u")
>>> m, k = sp.symbols("m k")
>>> sys = mechanical_system([q], [w], accelerations=[(-k * q**3 + u) / m], inputs=[u],
...                         outputs=[q], params={m: 2.0, k: 5.0})
>>> sys.relative_degree
(2,)
>>> sys.decoupling_matrix
Matrix([[0.5]])
"""

from __future__ import annotations

import dataclasses
import hashlib
import numbers
from functools import cached_property
from typing import Dict, Mapping, Optional, Sequence, Tuple

import numpy as np
import sympy as sp

from ._cache import cache_dir
from ._validation import _short, integer, is_real_scalar, real, real_array, vector, write_atomic

__all__ = [
    "ControlAffineSystem",
    "DynamicExtension",
    "InputReach",
    "Reconstruction",
    "RegularityReport",
    "ZeroDynamics",
    "mechanical_system",
]

_ZERO_TOL = 1e-10  # |value| / scale under which a numerically evaluated Lie derivative counts as 0


def _value_at_random_point(expr, digits: int = 30, symbols=None) -> complex:
    """`expr` at a seeded random point of `symbols` (default its free symbols; each a rational in
    [0.3, 1.7), the same point for the same symbols), evaluated to `digits` digits; NaN where it
    cannot be evaluated there."""
    expr = sp.sympify(expr)
    symbols = sorted(expr.free_symbols if symbols is None else symbols, key=str)
    rng = np.random.default_rng(285)
    point = {sym: sp.Rational(int(v), 1000) for sym, v in zip(symbols, rng.integers(300, 1700, len(symbols)))}
    try:
        return complex(expr.evalf(digits, subs=point))
    except (TypeError, ValueError, ZeroDivisionError):
        return complex("nan")


def identically_zero(expr) -> bool:
    """Whether `expr` is identically zero (in the states and parameters): sympy's simplify decides,
    unless the expression is off zero at a random point (:func:`_value_at_random_point`), which
    shows it is not without simplify (the quadrotor's 4 x 5 disturbance matrix took 20 simplify
    calls, about 2 s; its 13 zero entries are 0 as written, its 7 others off zero at the point)."""
    expr = sp.sympify(expr)
    if expr == 0:
        return True
    value = _value_at_random_point(expr)
    if np.isfinite(value) and abs(value) > 1e-12:
        return False
    return sp.simplify(expr) == 0


def simplified(expr) -> sp.Expr:
    """``sympy.simplify(expr)``, computed once per expression and sympy version and kept in the
    model cache's ``simplify`` folder (:func:`pi_robust._cache.cache_dir`; a file per expression,
    named by the hash of the version and ``srepr(expr)``, holding ``srepr`` of the result, written
    atomically): a compile of a system whose libraries are cached produces its header again to
    find them, and the decoupling matrix's simplification was the largest part of that (the
    quadrotor's cached compile 2.2 s, 1.0 s with it kept: bench/README.md). A kept result is used
    only if it reads back as an expression that prints exactly as stored and has the value of
    `expr` at a random point (both evaluated there); an entry that does not, or cannot be read,
    is computed again (so is every entry of an expression that cannot be evaluated at the point),
    and a cache that cannot be written only costs the time. Expressions with ``Dummy`` symbols
    (which do not read back as themselves) are simplified each time."""
    expr = sp.sympify(expr)
    if expr.atoms(sp.Dummy):
        return sp.simplify(expr)
    text = sp.srepr(expr)
    key = hashlib.sha256(f"sympy {sp.__version__}\n{text}".encode()).hexdigest()[:32]
    path = cache_dir() / "simplify" / f"{key}.txt"
    try:
        stored = path.read_text(encoding="utf-8")
        out = sp.sympify(stored)
        if sp.srepr(out) == stored and _same_value(expr, out):
            return out
    except (OSError, UnicodeDecodeError, ValueError, TypeError, SyntaxError, AttributeError, NameError,
            sp.SympifyError):
        pass
    out = sp.simplify(expr)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda fh: fh.write(sp.srepr(out)), binary=False)
    except OSError:
        pass
    return out


def _same_value(expr, out) -> bool:
    """Whether `out` has the value of `expr` at a random point of the symbols of both (20 digits,
    to 1e-9 relative). Where either cannot be evaluated there, no: a kept simplification is then
    computed again (it only costs the time), never taken on no evidence (a kept ``zoo`` for
    ``1/x`` was taken so before)."""
    symbols = expr.free_symbols | out.free_symbols
    a, b = (_value_at_random_point(e, 20, symbols) for e in (expr, out))
    return bool(np.isfinite(a) and np.isfinite(b) and abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b)))


def _bounded_away_from_zero(expr: sp.Expr, states) -> bool:
    """Whether `expr` provably never vanishes for real states: sympy says it is positive or
    negative with the states real (1 + x2**2), or, with every sin and cos replaced by the interval
    [-1, 1], it becomes a number or an interval that excludes 0 (2 + cos(x2): [1, 3])."""
    real = expr.xreplace({s: sp.Dummy(s.name, real=True) for s in states})
    if real.is_positive or real.is_negative:
        return True
    try:
        bounds = expr.replace(lambda e: isinstance(e, (sp.sin, sp.cos)), lambda e: sp.AccumBounds(-1, 1))
        if bounds.free_symbols:
            return False
        if isinstance(bounds, sp.AccumBounds):
            return bool(bounds.min > 0 or bounds.max < 0)
        return bool(bounds.is_nonzero)
    except (TypeError, ValueError, NotImplementedError):
        return False


def _symbol_list(items, name) -> Tuple[sp.Symbol, ...]:
    if isinstance(items, (str, bytes)) or not isinstance(items, (Sequence, sp.MatrixBase)):
        raise TypeError(f"{name} must be a sequence of sympy Symbols, got {items!r}")
    out = tuple(items)
    if not out:
        raise ValueError(f"{name} must not be empty")
    for s in out:
        if not isinstance(s, sp.Symbol):
            raise TypeError(f"{name} must hold sympy Symbols, got {s!r} of type {type(s).__name__}")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} must hold distinct symbols, got {list(out)}")
    return out


_NON_FINITE = (sp.nan, sp.zoo, sp.oo, -sp.oo)


def _bad_entry(value, name):
    """(label, entry) of the first entry of the nested sequence `value` that sympy cannot take,
    or None: for the message of :func:`_matrix`."""
    rows = value.tolist() if isinstance(value, np.ndarray) else value
    if not isinstance(rows, (list, tuple)):
        return None
    for i, row in enumerate(rows):
        for j, item in (enumerate(row) if isinstance(row, (list, tuple)) else [(None, row)]):
            try:
                sp.sympify(item, strict=True)
            except (sp.SympifyError, TypeError, ValueError, SyntaxError):
                if not isinstance(item, str):  # (a string is parsed by sp.Matrix: its failure is its own)
                    return (f"{name}[{i}]" if j is None else f"{name}[{i}, {j}]"), item
    return None


def _check_entries(mat, name, vector_like: bool) -> None:
    """Every entry of `mat` a sympy expression (TypeError otherwise: None, a Boolean, ...) and
    free of nan, zoo and infinities (ValueError), named ``name[i]`` (a vector) or ``name[i, j]``."""
    cols = mat.shape[1]
    for k, entry in enumerate(mat):
        label = f"{name}[{k}]" if vector_like else f"{name}[{k // cols}, {k % cols}]"
        if not isinstance(entry, sp.Expr):
            raise TypeError(f"{label} must be a sympy expression or a number, got {_short(entry)} "
                            f"of type {type(entry).__name__}")
        if entry.has(*_NON_FINITE):
            raise ValueError(f"{label} must be a finite expression, got {entry}")


def _matrix(value, shape, name, what: str = "", vector_like: Optional[bool] = None) -> sp.Matrix:
    """`value` as a sympy Matrix of `shape` (a row for a column vector is transposed; ``shape[1]``
    None: any number of columns, the caller checks them), its entries checked by
    :func:`_check_entries` (named ``name[i]`` if `vector_like`, default ``shape[1] == 1``, else
    ``name[i, j]``). `what` is added to a wrong shape's message."""
    vector_like = shape[1] == 1 if vector_like is None else vector_like
    kind = "a vector" if vector_like else "a matrix"
    if value is None or isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, sp.MatrixBase, np.ndarray)):
        raise TypeError(f"{name} must be {kind} of sympy expressions{what}, got {_short(value)}")
    # before sp.Matrix: it keeps None and other non-expressions only through a path sympy has
    # deprecated since 1.9 (a SymPyDeprecationWarning, an error in the tests)
    bad = None if isinstance(value, sp.MatrixBase) else _bad_entry(value, name)
    if bad is not None:
        raise TypeError(f"{bad[0]} must be a sympy expression or a number, got {_short(bad[1])} "
                        f"of type {type(bad[1]).__name__}")
    try:
        mat = sp.Matrix(value)
    except (TypeError, ValueError, sp.SympifyError) as exc:
        raise TypeError(f"{name} must be {kind} of sympy expressions{what} ({exc})") from None
    if shape[1] == 1 and mat.shape == (1, shape[0]):
        mat = mat.T
    if shape[1] is not None and mat.shape != shape:
        raise ValueError(f"{name} must have shape {shape}{what}, got {mat.shape}")
    _check_entries(mat, name, vector_like)
    return mat


def _name_tuple(value, name) -> Tuple[str, ...]:
    """`value`, a sequence of str (not a str itself), as a tuple (TypeError otherwise)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be a sequence of str, got the str {value!r}")
    try:
        out = tuple(value)
    except TypeError:
        raise TypeError(f"{name} must be a sequence of str, got {_short(value)}") from None
    for k, item in enumerate(out):
        if not isinstance(item, str):
            raise TypeError(f"{name}[{k}] must be a str, got {_short(item)} of type {type(item).__name__}")
    return out


@dataclasses.dataclass(frozen=True)
class RegularityReport:
    """Where the decoupling matrix Gamma(x) is singular or ill-conditioned in a sampled box.

    Attributes
    ----------
    samples : int
        Number of sampled states.
    condition_numbers : ndarray (samples,)
        2-norm condition number of Gamma at each sample (inf where singular).
    points : ndarray (samples, n)
        The sampled states.
    singular : ndarray (k, n)
        Samples where Gamma is singular to working precision.
    ill_conditioned : ndarray (j, n)
        Samples whose condition number exceeds the limit or whose smallest singular value is
        below `min_singular_value` (singular ones included).
    condition_limit : float
    smallest_singular_values : ndarray (samples,)
        sigma_min(Gamma) per sample: for a single output the condition number is always 1, so
        this is what tells a vanishing Gamma.
    """

    samples: int
    condition_numbers: np.ndarray
    points: np.ndarray
    singular: np.ndarray
    ill_conditioned: np.ndarray
    condition_limit: float
    smallest_singular_values: np.ndarray

    @property
    def regular(self) -> bool:
        """True when no sample was singular or ill-conditioned."""
        return self.ill_conditioned.shape[0] == 0

    @property
    def worst(self) -> Tuple[float, np.ndarray]:
        """(largest condition number, the state where it occurs)."""
        i = int(np.argmax(self.condition_numbers))
        return float(self.condition_numbers[i]), self.points[i]

    def __str__(self) -> str:
        cond, x = self.worst
        verdict = "regular" if self.regular else (
            f"{self.singular.shape[0]} singular and {self.ill_conditioned.shape[0]} ill-conditioned samples")
        return (f"Gamma over {self.samples} samples: {verdict}; worst condition number {cond:.3g} "
                f"at x = {np.round(x, 6).tolist()} (limit {self.condition_limit:g})")


@dataclasses.dataclass(frozen=True)
class ZeroDynamics:
    """The local (linearized) zero dynamics at an equilibrium.

    Attributes
    ----------
    dimension : int
        n - r.
    matrix : ndarray (n - r, n - r)
        The zero dynamics linearized at the equilibrium, in an orthonormal basis of the tangent
        space of Z* = {x : y_i^(k) = 0, k < r_i}.
    eigenvalues : ndarray
    verdict : str
        "stable" (all eigenvalues in the open left half plane: the method applies locally),
        "unstable" (some in the right half plane: the method does not apply) or "critical"
        (some on the imaginary axis: the linearization does not decide), or "none" (r = n).
    """

    dimension: int
    matrix: np.ndarray
    eigenvalues: np.ndarray
    verdict: str


@dataclasses.dataclass(frozen=True)
class Reconstruction:
    """How the controller recovers the state from what it estimates and measures (section 3):
    x^ = Phi^-1(output chains, measured states, zero-dynamics coordinates).

    The observers estimate each output chain chi_i = (y_i, y_i', ..., y_i^(r_i - 1)); the
    measured states are read; the remaining n - r directions, if any, are states of the
    system (the zero-dynamics coordinates) that the controller integrates with the nominal
    dynamics. The other states (`unknowns`) are solved from as many chain equations
    ``L_f^j h_i(x) = chi_i,j`` (`equations`, lowest derivatives first), in closed form where
    sympy finds it (`solution`), else by Newton's method in the generated C++ code.

    Attributes
    ----------
    measured : tuple of int
        Indices of the measured states.
    zero_coordinates : tuple of int
        Indices of the states integrated as zero-dynamics coordinates (empty when r + measured
        states determine x).
    unknowns : tuple of int
        Indices of the states solved from the chain equations.
    equations : tuple of (int, int)
        (output i, derivative j) of each chain equation used, one per unknown.
    solution : tuple of (int, sympy.Expr) or None
        The closed form, in solving order: state index and its expression in the chain symbols
        ``chi_i_j``, the known states and the states solved before it; None where Newton's
        method is used.
    error_dynamics : ndarray
        Eigenvalues of the linearized estimation-error dynamics of the integrated coordinates at
        the operating point (empty without zero-dynamics coordinates).
    zero_dynamics : ZeroDynamics or None
        The zero dynamics at the operating point when coordinates are integrated.
    """

    measured: Tuple[int, ...]
    zero_coordinates: Tuple[int, ...]
    unknowns: Tuple[int, ...]
    equations: Tuple[Tuple[int, int], ...]
    solution: Optional[Tuple[Tuple[int, sp.Expr], ...]]
    error_dynamics: np.ndarray
    zero_dynamics: Optional["ZeroDynamics"]

    @property
    def method(self) -> str:
        """"closed form" or "newton"."""
        return "newton" if self.solution is None else "closed form"


@dataclasses.dataclass(frozen=True)
class InputReach:
    """Which input reaches which output at which derivative, and whether the vector relative
    degree is defined (:meth:`ControlAffineSystem.input_reach`).

    Attributes
    ----------
    orders : ndarray (m, l) of int
        orders[i, j]: the lowest k with L_{g_j} L_f^{k-1} h_i not identically zero (u_j appears
        in y_i^(k)), searched up to `searched[i]`; 0 where u_j does not appear that early.
    searched : tuple of int
        Per output, the highest derivative searched (its relative degree + 2, at most n).
    generic_rank : int
        The rank of the decoupling matrix Gamma(x) at random states: below m, Gamma is singular
        at every state (the vector relative degree is not defined, no operating point helps).
    blocking : tuple of int
        The inputs that reach several outputs first along one direction (the rows of Gamma in
        which u_j appears have a lower rank than their number): the inputs a dynamic extension
        delays, computed from Gamma. Empty when Gamma is generically regular.
    output_names, input_names : tuple of str
    """

    orders: np.ndarray
    searched: Tuple[int, ...]
    generic_rank: int
    blocking: Tuple[int, ...]
    output_names: Tuple[str, ...]
    input_names: Tuple[str, ...]

    @property
    def defined(self) -> bool:
        """True when Gamma has full rank at generic states."""
        return self.generic_rank == len(self.output_names)

    def __str__(self) -> str:
        lines = []
        for i, out in enumerate(self.output_names):
            parts = [f"{self.input_names[j]} at derivative {k}" for j, k in enumerate(self.orders[i]) if k]
            missing = [self.input_names[j] for j, k in enumerate(self.orders[i]) if not k]
            text = f"  {out}: " + (", ".join(parts) if parts else "no input")
            if missing:
                text += f" (not up to derivative {self.searched[i]}: {', '.join(missing)})"
            lines.append(text)
        return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class DynamicExtension:
    """How :meth:`ControlAffineSystem.dynamic_extension` extended a system.

    Attributes
    ----------
    system : ControlAffineSystem
        The extended system: the plant's states, then one integrator state per delay; its inputs
        are the plant's, each delayed one replaced by its highest derivative.
    integrators : tuple of (str, int)
        Per delayed plant input, its name and how many integrators precede it (the quadrotor's
        thrust: ("T", 2)).
    input_states : tuple of int
        Per plant input, the index in the extended state of the plant input's value (-1: the
        input is the extended system's input itself).
    """

    system: "ControlAffineSystem"
    integrators: Tuple[Tuple[str, int], ...]
    input_states: Tuple[int, ...]

    def plant_input(self, x, v) -> np.ndarray:
        """The plant's input u for the extended state `x` and the extended input `v`."""
        x, v = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
        return np.array([x[k] if k >= 0 else v[j] for j, k in enumerate(self.input_states)])


def chain_symbol(i: int, j: int) -> sp.Symbol:
    """The symbol of the estimate of y_i^(j) in a closed-form reconstruction."""
    return sp.Symbol(f"chi_{i}_{j}")


class ControlAffineSystem:
    """x' = f(x) + g(x) u + E d, y = h(x) (eq. 1), analysed symbolically.

    Parameters
    ----------
    states : sequence of sympy.Symbol
        The state x (n symbols).
    inputs : sequence of sympy.Symbol
        Names of the inputs u (l symbols; they must not appear in f, g, h).
    f : sequence of expressions (n,)
        Drift vector field.
    g : matrix of expressions (n, l)
        Input vector fields (columns).
    h : sequence of expressions (m,)
        Controlled outputs.
    E : matrix (n, s), optional
        Constant matrix through which the unknown inputs d enter (may contain parameters).
        Default: the identity in the velocity rows of a mechanical system, otherwise identity.
    params : mapping Symbol or str -> float, optional
        Numeric values of every parameter symbol in f, g, h, E, and of no other symbol (a name
        that appears in none of them is refused: a misspelt parameter).
    name : str, optional
        A C++-identifier-like name for generated code (default "Model").
    disturbance_names : sequence of str, optional
        Names of the unknown inputs d (default d1, d2, ...).
    operating_point : mapping state -> float, or array_like (n,), optional
        Where the system is meant to run (states missing from a mapping are 0): the default of
        :meth:`check_operating_point` and :meth:`zero_dynamics`, the point at which the state
        reconstruction is chosen and its closed-form branch picked, the warm start of a Newton
        reconstruction and the default initial state of a simulation. Default the origin (the
        equilibrium eq. 1 assumes); a magnetic levitation, a tank or a motor needs its own.

    Raises
    ------
    TypeError
        For an entry of f, g, h or E that is not a sympy expression or number (named: ``f[0]``),
        an E that is not a matrix, params that are not a mapping or a parameter value that is
        not a real number, disturbance_names that are not a sequence of str.
    ValueError
        For malformed input: wrong shapes, a nan or infinite entry of f, g, h or E, unknown free
        symbols, parameters without a finite value or that appear in no equation, not as many
        outputs as inputs (the method needs l = m). The relative degree is not computed here:
        an output whose relative degree is not defined raises from :attr:`relative_degree` (and
        everything that needs it); a Gamma singular at every state (a vector relative degree
        that is not defined, the cure :meth:`dynamic_extension`) or at the operating point
        raises from :meth:`check_operating_point`, :meth:`reconstruction` and :meth:`compile`.
    """

    def __init__(self, states, inputs, f, g, h, *, E=None, params=None, name: str = "Model",
                 disturbance_names: Optional[Sequence[str]] = None, operating_point=None) -> None:
        self.states = _symbol_list(states, "states")
        self.inputs = _symbol_list(inputs, "inputs")
        n, l = len(self.states), len(self.inputs)
        self.f = _matrix(f, (n, 1), "f", f" (one entry per state: len(states) = {n})")
        self.g = _matrix(g, (n, l), "g", f" ({n} states x {l} inputs)", vector_like=False)
        if h is None or isinstance(h, (str, bytes)) or not isinstance(h, (Sequence, sp.MatrixBase, np.ndarray)):
            raise TypeError(f"h must be a sequence of output expressions, got {_short(h)}")
        h_list = list(h)
        if not h_list:
            raise ValueError("h must hold at least one output")
        self.h = _matrix(h_list, (len(h_list), 1), "h")
        m = self.h.shape[0]
        if m > l:
            raise ValueError(
                f"h has {m} outputs but there are only {l} inputs: the method needs as many inputs as "
                "controlled outputs (l = m), otherwise the decoupling matrix cannot be inverted"
            )
        if m < l:
            raise ValueError(
                f"h has {m} outputs for {l} inputs: the method needs l = m (add outputs or drop inputs)"
            )
        if E is None:
            E = sp.eye(n)
        self.E = _matrix(E, (n, None), "E", f" ({n} rows, one per state; a column per unknown input)")
        if self.E.shape[0] != n:
            raise ValueError(f"E must have {n} rows (one per state), got shape {self.E.shape}")
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"name must be a valid identifier, got {name!r}")
        self.name = name

        values: Dict[sp.Symbol, float] = {}
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise TypeError(f"params must be a mapping {{Symbol or name: value}}, got {_short(params)}")
        for key, value in params.items():
            sym = sp.Symbol(key) if isinstance(key, str) else key
            if not isinstance(sym, sp.Symbol):
                raise TypeError(f"params keys must be sympy Symbols or names, got {key!r}")
            try:  # (TypeError for a non-number, from real)
                values[sym] = real(value, f"params[{sym}]")
            except ValueError:
                raise ValueError(f"params[{sym}] must be a finite real number, got {value!r}") from None
        self.params = values
        allowed = set(self.states) | set(values)
        for label, expr in (("f", self.f), ("g", self.g), ("h", self.h), ("E", self.E)):
            free = expr.free_symbols - allowed
            if set(self.inputs) & expr.free_symbols:
                raise ValueError(f"{label} must not contain the input symbols {sorted(map(str, self.inputs))}: "
                                 "u enters only through g (control-affine form)")
            if free:
                raise ValueError(
                    f"{label} contains symbols {sorted(map(str, free))} that are neither states nor params "
                    "(give their numeric values in params)"
                )
        if self.E.free_symbols - set(values):
            raise ValueError("E must be constant: it may contain parameters but not states")
        used = self.f.free_symbols | self.g.free_symbols | self.h.free_symbols | self.E.free_symbols
        unused = [str(s) for s in values if s not in used]
        if unused:
            known = sorted(str(s) for s in used - set(self.states))
            raise ValueError(
                f"params: {', '.join(map(repr, unused))} appear{'s' if len(unused) == 1 else ''} in none of the "
                "model's equations (f, g, h, E), "
                + (f"whose parameters are {known}" if known else "which have no parameters") + " (a misspelt name?)")
        self.disturbance_names = _name_tuple(disturbance_names, "disturbance_names") \
            if disturbance_names is not None else tuple(f"d{j + 1}" for j in range(self.E.shape[1]))
        if len(self.disturbance_names) != self.E.shape[1]:
            raise ValueError(f"disturbance_names must have {self.E.shape[1]} entries")
        self.operating_point = self._state_vector(operating_point, "operating_point")
        #: a dynamic extension's integrator states (set by dynamic_extension): state -> (plant
        #: input, derivative order, the input's index), and their default operating-point values
        self._extension_states: Dict[sp.Symbol, Tuple[str, int, int]] = {}
        self._extension_defaults: Dict[sp.Symbol, float] = {}

    def _state_vector(self, value, name) -> np.ndarray:
        """A state given as a mapping state -> value (others 0) or an array of n values."""
        n = self.n_states
        out = np.zeros(n)
        if value is None:
            return out
        if isinstance(value, Mapping):
            for key, v in value.items():
                sym = sp.Symbol(key) if isinstance(key, str) else key
                if sym not in self.states:
                    raise ValueError(f"{name}: {key!r} is not a state of this system; states are "
                                     f"{[str(x) for x in self.states]}")
                out[self.states.index(sym)] = real(v, f"{name}[{key}]")
            return out
        try:
            arr = np.array(real_array(value, name), dtype=float)
        except (TypeError, ValueError):
            raise TypeError(f"{name} must be a mapping state -> value or {n} real numbers, "
                            f"got {_short(value)}") from None
        if arr.shape != (n,):
            raise ValueError(f"{name} must have {n} entries (one per state), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr.tolist()}")
        return arr

    # ---- sizes ------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """n."""
        return len(self.states)

    @property
    def n_inputs(self) -> int:
        """l."""
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        """m."""
        return self.h.shape[0]

    @property
    def n_disturbances(self) -> int:
        """s, the columns of E."""
        return self.E.shape[1]

    @property
    def extension_integrators(self) -> Tuple[Tuple[int, int, int], ...]:
        """The integrator states a dynamic extension added (empty for any other system), in
        state order: per state (its index in the state, the index j of the input whose chain it
        is, k: the state is plant input j's k-th derivative). The chain of input j ends in the
        extended system's input j; an input with no integrator is the plant's own."""
        return tuple((i, self._extension_states[s][2], self._extension_states[s][1])
                     for i, s in enumerate(self.states) if s in self._extension_states)

    def __repr__(self) -> str:
        return (f"ControlAffineSystem(name={self.name!r}, n={self.n_states}, inputs={list(map(str, self.inputs))}, "
                f"outputs={[str(e) for e in self.h]})")

    # ---- Lie derivatives --------------------------------------------------------------------
    def lie_derivative(self, phi, field) -> sp.Expr:
        """L_field phi = (d phi / d x) field (kept per system: the analysis, input_reach and the
        code generation ask for the same ones)."""
        if not isinstance(phi, sp.Expr):
            if not is_real_scalar(phi):
                raise TypeError(f"phi must be a sympy expression (a scalar function of the states), got {_short(phi)} "
                                f"of type {type(phi).__name__}")
            phi = sp.sympify(phi)
        n = self.n_states
        if not (isinstance(field, sp.MatrixBase) and field.shape == (n, 1)):
            field = _matrix(field, (n, 1), "field", f" (a vector field: one entry per state, n_states = {n})")
        memo = self.__dict__.setdefault("_lie_memo", {})
        key = (phi, tuple(field))
        out = memo.get(key)
        if out is None:
            x = sp.Matrix(self.states)
            out = memo[key] = (sp.Matrix([phi]).jacobian(x) * field)[0, 0]
        return out

    @cached_property
    def _numeric_points(self) -> np.ndarray:
        rng = np.random.default_rng(12345)
        return rng.uniform(-0.8, 0.8, size=(6, self.n_states))

    def _is_zero(self, expr) -> bool:
        """Exact zero by sympy, else decided numerically at random states (robust to simplify)."""
        expr = sp.sympify(expr).subs(self.params)
        if expr == 0:
            return True
        fn = sp.lambdify([self.states], expr, "numpy")
        vals = np.array([complex(fn(p)) for p in self._numeric_points])
        return bool(np.all(np.abs(vals) <= _ZERO_TOL))

    @cached_property
    def _analysis(self):
        """(relative degrees, Gamma simplified, alpha, the output chains), parameters symbolic."""
        degrees, rows, alphas, chains = self._structure
        return degrees, sp.Matrix([[simplified(e) for e in row] for row in rows]), alphas, chains

    @cached_property
    def _structure(self):
        """_analysis with Gamma's rows as differentiated (not simplified): all that the relative
        degree and the numeric rank tests need (input_reach, dynamic_extension's steps)."""
        n = self.n_states
        degrees, rows, alphas, chains = [], [], [], []
        for i in range(self.n_outputs):
            phi = self.h[i]
            chain = [phi]
            for r in range(1, n + 1):
                row = [self.lie_derivative(phi, self.g[:, j]) for j in range(self.n_inputs)]
                if not all(self._is_zero(e) for e in row):
                    degrees.append(r)
                    rows.append(row)
                    alphas.append(self.lie_derivative(phi, self.f))
                    chains.append(chain)
                    break
                phi = self.lie_derivative(phi, self.f)
                chain.append(phi)
            else:
                raise ValueError(
                    f"output {i} (h = {self.h[i]}): the inputs never appear in its derivatives up to order "
                    f"n = {n}, so its relative degree is not defined and the output cannot be linearized"
                )
        return tuple(degrees), rows, sp.Matrix(alphas), chains

    @property
    def relative_degree(self) -> Tuple[int, ...]:
        """r_i: the smallest order of y_i's derivative in which an input appears."""
        return self._structure[0]

    @property
    def total_relative_degree(self) -> int:
        """r = r_1 + ... + r_m."""
        return sum(self.relative_degree)

    @property
    def zero_dynamics_dimension(self) -> int:
        """n - r: the dimension of the internal dynamics (eq. 8)."""
        return self.n_states - self.total_relative_degree

    @property
    def decoupling_matrix(self) -> sp.Matrix:
        """Gamma(x) = [L_{g_j} L_f^{r_i - 1} h_i] (eq. 4), parameters substituted."""
        return self._analysis[1].subs(self.params)

    @cached_property
    def singular_factors(self) -> Tuple[sp.Expr, ...]:
        """The factors of det Gamma(x) that can vanish (parameters symbolic): the surfaces where
        the linearizing law is undefined. det Gamma is written as a product (sympy's factor,
        numerator and denominator), and each factor that depends on the state and is not bounded
        away from zero (sin and cos taken as [-1, 1]) is kept, in the order of the product. The
        quadrotor extended: det Gamma = c T**2 cos(phi) / cos(theta), factors (T, cos(phi),
        cos(theta)) -- zero thrust, roll at 90 degrees, pitch at 90 degrees. The controller
        flags a sign change of any of them between evaluations as kSingularDecoupling: the
        discrete evaluations can step over such a surface (T**2 keeps its sign through T = 0,
        and Gamma is regular again beyond it), so a small pivot alone would not see it. Empty
        where det Gamma is a constant (the damped two-mass chain) or bounded away from zero. A
        factor positive only for positive parameters stays (the three-mass chain's
        k + 3 kp (x2 - x3)**2: the parameters are not known to be positive); it never changes
        sign, so it never flags."""
        gamma = self._analysis[1]
        det = gamma[0, 0] if gamma.shape == (1, 1) else gamma.det(method="berkowitz")
        try:  # (not simplify: 0.05 s instead of 0.7 s for the quadrotor, whose factors it gives)
            det = sp.factor(det)
        except (sp.PolynomialError, NotImplementedError):  # not a rational function of its generators
            pass
        states = set(self.states)
        first = dict(zip(self.states, self._numeric_points[0]))
        out = []
        for term in sp.Mul.make_args(det):
            base, _ = term.as_base_exp()
            if not base.free_symbols & states or _bounded_away_from_zero(base, states):
                continue
            if any(self._is_zero(base - o) or self._is_zero(base + o) for o in out):  # a surface watched already
                continue
            if self._is_zero(base - base.subs(self.params).subs(first)):  # a constant (sin**2 + cos**2)
                continue
            out.append(base)
        return tuple(out)

    @property
    def alpha(self) -> sp.Matrix:
        """[L_f^{r_i} h_i] (eq. 3), parameters substituted."""
        return self._analysis[2].subs(self.params)

    def output_chain(self, i: int) -> Tuple[sp.Expr, ...]:
        """(h_i, L_f h_i, ..., L_f^{r_i - 1} h_i): the transformed states of output i (eq. 6);
        `i` an integer in [0, n_outputs)."""
        i = integer(i, "i", minimum=0, maximum=self.n_outputs - 1)
        return tuple(e.subs(self.params) for e in self._analysis[3][i])

    @cached_property
    def transformed_disturbance(self) -> sp.Matrix:
        """The lumped unknown input of each output chain (eq. 5), y_i^(r_i) = v_i + d~_i.

        Computed exactly by differentiating y_i r_i times along f + E d(t) with d_j(t) unknown
        functions of time, and subtracting L_f^{r_i} h_i: all terms of d and its derivatives that
        reach y_i^(r_i), including those eq. 25 of the paper leaves out. Returned in terms of the
        states and the functions d_j(t) (named like ``disturbance_names``).
        """
        t = sp.Symbol("t")
        d = sp.Matrix([sp.Function(name)(t) for name in self.disturbance_names])
        field = self.f + self.E * d
        x = sp.Matrix(self.states)
        out = []
        for i, r in enumerate(self.relative_degree):
            phi = self.h[i]
            for _ in range(r):
                phi = (sp.Matrix([phi]).jacobian(x) * field)[0, 0] + sp.diff(phi, t)
            out.append(sp.simplify(sp.expand(phi - self._analysis[2][i]).subs(self.params)))
        return sp.Matrix(out)

    # ---- numeric evaluation ----------------------------------------------------------------
    def lambdify(self, expr):
        """A numpy function of the state vector for an expression of this system (a sympy
        expression or Matrix, or a string sympy parses as one)."""
        what = "a sympy expression or Matrix in the states"
        if expr is None or isinstance(expr, (bool, np.bool_)):
            raise TypeError(f"expr must be {what}, got {expr!r}")
        try:
            parsed = sp.sympify(expr)
        except (sp.SympifyError, TypeError, ValueError, SyntaxError):
            raise TypeError(f"expr must be {what}, got {_short(expr)} of type {type(expr).__name__}") from None
        if not isinstance(parsed, (sp.Basic, sp.MatrixBase)):
            raise TypeError(f"expr must be {what}, got {_short(expr)} of type {type(expr).__name__}")
        return sp.lambdify([self.states], parsed.subs(self.params), "numpy")

    def check_operating_point(self, x0=None) -> np.ndarray:
        """Gamma at the operating point `x0`, checked for singularity.

        Parameters
        ----------
        x0 : array_like (n,), optional
            n finite real numbers; default the system's `operating_point` (the origin unless given).

        Returns
        -------
        ndarray (m, l)

        Raises
        ------
        TypeError
            If `x0` is not an array of real numbers.
        ValueError
            If `x0` does not have n finite entries; if f, g or h (before the relative degree is
            computed), Gamma or alpha is not finite there (the entry named: ``f[1] = -1/x1`` at
            x1 = 0); if Gamma is singular there (the linearizing law is undefined); or if the
            relative degree of an output is not defined (from :attr:`relative_degree`).
        """
        x0 = self.operating_point if x0 is None else vector(x0, "x0", self.n_states)
        for label, mat in (("f", self.f), ("g", self.g), ("h", self.h)):
            self._require_finite(label, mat, x0, label != "g")
        with np.errstate(all="ignore"):
                gamma = np.array(self.lambdify(self.decoupling_matrix)(x0), dtype=float).reshape(self.n_outputs, -1)
        if not np.all(np.isfinite(gamma)):
            raise ValueError(f"the decoupling matrix Gamma is not finite at the operating point x0 = {x0.tolist()} "
                             f"(Gamma = {gamma.tolist()}): choose an operating point inside the model's domain")
        s = np.linalg.svd(gamma, compute_uv=False)
        if s[-1] <= 1e-12 * max(s[0], 1e-300):
            reach = self.input_reach()
            if not reach.defined:
                names = ", ".join(reach.input_names[j] for j in reach.blocking)
                raise ValueError(
                    f"the decoupling matrix Gamma is singular at every state, not only at the operating point "
                    f"(rank {reach.generic_rank} of {self.n_outputs} at random states): the vector relative degree "
                    f"is not defined and no operating point can help. Where each input first appears:\n{reach}\n"
                    f"{names} reach{'es' if len(reach.blocking) == 1 else ''} several outputs along one direction "
                    f"before the other inputs do: a dynamic extension is needed (integrators in front of {names}); "
                    f"system.dynamic_extension() builds it")
            raise ValueError(
                f"the decoupling matrix Gamma is singular at the operating point x0 = {x0.tolist()} "
                f"(states {[str(v) for v in self.states]}; singular values {s.tolist()}): the linearizing law "
                f"u = Gamma^-1 (v - alpha) is undefined there" + self._singularity_hint(x0)
            )
        self._require_finite("alpha", self.alpha, x0, True)
        return gamma

    def _require_finite(self, label, mat, x0, vector_like: bool) -> None:
        """ValueError naming the first entry of `mat` (parameters symbolic or substituted) that is
        not finite at the operating point `x0`, with its value there (sympy's, e.g. ``zoo``)."""
        point = {sym: sp.Float(float(v)) for sym, v in zip(self.states, x0)}
        try:
            values = self._numeric(mat, x0).reshape(mat.shape)
        except (NameError, TypeError, ValueError):  # a function numpy lacks (besselj): sympy evaluates it

            def real_value(entry) -> float:  # nan unless a finite real number
                v = sp.N(sp.sympify(entry).subs(self.params).xreplace(point))
                return float(v) if v.is_real and v.is_finite else np.nan

            values = np.array([[real_value(mat[i, j]) for j in range(mat.shape[1])] for i in range(mat.shape[0])])
        bad = np.argwhere(~np.isfinite(values))
        if not bad.size:
            return
        i, j = (int(k) for k in bad[0])
        entry = sp.sympify(mat[i, j]).subs(self.params)
        try:
            value = entry.xreplace(point)
        except (TypeError, ValueError, ZeroDivisionError):  # pragma: no cover - sympy evaluates or keeps it
            value = values[i, j]
        at = ", ".join(f"{sym} = {x0[k]:g}" for k, sym in enumerate(self.states) if sym in entry.free_symbols)
        name = f"{label}[{i}]" if vector_like else f"{label}[{i}, {j}]"
        raise ValueError(f"{name} = {entry} is not finite at the operating point x0 = {x0.tolist()}"
                         f"{f' ({at})' if at else ''}: it is {value} there; choose an operating point inside "
                         "the model's domain")

    def _singularity_hint(self, x0) -> str:
        """Where Gamma is singular (det Gamma, when small enough to show), which states leave the
        singularity when moved alone, and, for a dynamic extension's integrators among them, how
        to give an operating point away from it (in motion, for a vehicle's delayed speed)."""
        parts = []
        if self.n_outputs <= 3:
            det = sp.factor(sp.simplify(self.decoupling_matrix.det()))
            det = det.xreplace({c: sp.Integer(int(c)) for c in det.atoms(sp.Float) if float(c).is_integer()})
            if len(str(det)) <= 120:
                parts.append(f"det Gamma = {det}, which vanishes there")
        fn = self.lambdify(self.decoupling_matrix)
        movers = []
        for k in range(self.n_states):
            x = np.array(x0, dtype=float)
            x[k] += 1.0 if x[k] == 0 else 0.5 * abs(x[k])
            with np.errstate(all="ignore"):
                g = np.array(fn(x), dtype=float).reshape(self.n_outputs, -1)
            if np.all(np.isfinite(g)):
                sv = np.linalg.svd(g, compute_uv=False)
                if sv[-1] > 1e-6 * max(sv[0], 1e-300):
                    movers.append(self.states[k])
        if movers:
            parts.append("Gamma becomes regular when " + " or ".join(str(v) for v in movers) + " alone moves away "
                         "from its value here (" + ", ".join(f"{v} = {x0[self.states.index(v)]:g}" for v in movers)
                         + ")")
        for v in movers:
            if v not in self._extension_states:
                continue
            plant_input, order, _ = self._extension_states[v]
            value = x0[self.states.index(v)]
            what = f"the plant's input {plant_input}" if order == 0 else \
                f"derivative {order} of the plant's input {plant_input}"
            text = f"{v} is an integrator of the dynamic extension ({what})"
            if value == self._extension_defaults.get(v):
                text += (f"; by default it starts where it holds the plant's operating point in equilibrium, "
                         f"{v} = {value:g}, and that is where the extension is singular: this system needs an "
                         f"operating point with {v} away from {value:g} (in motion, if {plant_input} is a speed)")
            else:
                text += f": choose an operating point with {v} away from {value:g}"
            parts.append(text + f"; give it with dynamic_extension(operating_point={{{str(v)!r}: ...}})")
        return ("; " + "; ".join(parts)) if parts else ""

    def _gamma_samples(self) -> np.ndarray:
        """Gamma at the random states of the numeric zero tests (k, m, l); non-finite ones dropped
        (from its rows as differentiated: the same numbers without the simplification)."""
        fn = self.lambdify(sp.Matrix(self._structure[1]))
        out = []
        with np.errstate(all="ignore"):
            for p in self._numeric_points:
                g = np.array(fn(p), dtype=float).reshape(self.n_outputs, self.n_inputs)
                if np.all(np.isfinite(g)):
                    out.append(g)
        return np.array(out)

    def _generic_rank(self, samples=None) -> int:
        """Gamma's rank at generic states (the largest at the random states of _gamma_samples)."""
        samples = self._gamma_samples() if samples is None else samples
        return max((self._rank(g) for g in samples), default=0)

    def input_reach(self) -> InputReach:
        """Which input appears in which output's derivative first, the generic rank of Gamma and
        the inputs that block it (see :class:`InputReach`).

        Examples
        --------
        The unicycle, x' = v cos(th), y' = v sin(th), th' = w with outputs (x, y): v reaches both
        outputs at the first derivative along one direction, w not before the second.

        >>> import sympy as sp
        >>> x, y, th, v, w = sp.symbols("x y th v w")
        >>> uni = ControlAffineSystem([x, y, th], [v, w], [0, 0, 0],
        ...                           [[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]], [x, y])
        >>> reach = uni.input_reach()
        >>> reach.generic_rank, [reach.input_names[j] for j in reach.blocking]
        (1, ['v'])
        """
        n, m, l = self.n_states, self.n_outputs, self.n_inputs
        degrees = self.relative_degree
        orders = np.zeros((m, l), dtype=int)
        searched = []
        for i in range(m):
            top = min(n, degrees[i] + 2)
            searched.append(top)
            phi = self.h[i]
            for k in range(1, top + 1):
                for j in range(l):
                    if orders[i, j] == 0 and not self._is_zero(self.lie_derivative(phi, self.g[:, j])):
                        orders[i, j] = k
                if np.all(orders[i] > 0):
                    break
                phi = self.lie_derivative(phi, self.f)
        samples = self._gamma_samples()
        rank = self._generic_rank(samples)
        blocking = []
        if rank < m and samples.size:
            g = samples[0]
            scale = max(np.abs(g).max(), 1e-300)
            for j in range(l):
                rows = np.flatnonzero(np.abs(g[:, j]) > 1e-9 * scale)
                if rows.size > 1 and self._rank(g[rows]) < rows.size:
                    blocking.append(j)
        return InputReach(orders, tuple(searched), int(rank), tuple(blocking),
                          tuple(str(e) for e in self.h), tuple(str(u) for u in self.inputs))

    def dynamic_extension(self, *, max_steps: Optional[int] = None, operating_point=None) -> DynamicExtension:
        """The system with integrators in front of the inputs that reach the outputs too early,
        until the vector relative degree is defined (a dynamic extension, Isidori, *Nonlinear
        Control Systems*, sec. 5.4).

        Each step delays every input that :meth:`input_reach` finds blocking: the input becomes a
        state and its derivative the new input (named ``<u>_d1``, ``<u>_d2``, ...). The extended
        system's operating point holds the plant's, with each delayed input at the value that
        keeps the operating point in equilibrium (least squares of f + g u = 0 there: the hover
        thrust) and its derivatives at zero. It is a :class:`ControlAffineSystem` like any other:
        analyse it, compile it and control it; in a simulation of the extended system its
        integrator states are part of the plant (give them as ``measured_states`` when compiling:
        the controller knows them exactly).

        The extension may create a singularity of its own where the default operating point
        sits: the unicycle's speed v, delayed once, gives Gamma = [[cos th, -v sin th],
        [sin th, v cos th]] with det Gamma = v, singular at rest, where the default puts the
        integrator. Such a system needs an operating point in motion: give it as
        `operating_point` (checked here, instead of assigning ``ext.system.operating_point``
        by hand, unchecked); :meth:`check_operating_point` (and :meth:`compile`) say so when
        the default lands on the singularity.

        Parameters
        ----------
        max_steps : int, optional
            At most this many steps, an integer >= 1 (default n).
        operating_point : mapping name -> float, optional
            Values for the extended system's operating point, by state name: the plant's states
            (the others keep the plant's `operating_point`) and/or the integrators (the delayed
            inputs, named like them, and their derivatives ``<u>_d1``, ...; the others keep
            their default: the input that holds the plant's point, as given here, in
            equilibrium, and zero derivatives). For the unicycle moving along x at 1 m/s:
            ``{"v": 1.0}``. Gamma must be regular there.

        Returns
        -------
        DynamicExtension

        Raises
        ------
        ValueError
            If the relative degree is defined already (nothing to extend), or if no step finds an
            input to delay, or if `max_steps` steps do not define it: no extension of this kind
            helps. If `operating_point` names neither a plant state nor an integrator, gives a
            value that is not a finite real number, or a point where the extended Gamma is
            singular or not finite. If `max_steps` is below 1.
        TypeError
            If `operating_point` is not a mapping, or `max_steps` not an integer.

        Examples
        --------
        >>> import sympy as sp
        >>> x, y, th, v, w = sp.symbols("x y th v w")
        >>> uni = ControlAffineSystem([x, y, th], [v, w], [0, 0, 0],
        ...                           [[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]], [x, y])
        >>> ext = uni.dynamic_extension(operating_point={"v": 1.0})
        >>> [str(s) for s in ext.system.states], ext.system.operating_point.tolist()
        (['x', 'y', 'th', 'v'], [0.0, 0.0, 0.0, 1.0])
        """
        limit = self.n_states if max_steps is None else integer(max_steps, "max_steps", minimum=1)
        if self._generic_rank() == self.n_outputs:  # input_reach().defined, without its table
            raise ValueError(f"{self.name}: the vector relative degree {self.relative_degree} is defined already: "
                             "no dynamic extension is needed")
        if operating_point is not None and not isinstance(operating_point, Mapping):
            raise TypeError("operating_point must be a mapping from state names (the plant's or the "
                            f"integrators') to values, got {operating_point!r}")
        system, counts = self, {}
        # per plant input: the symbols of its chain (value, first derivative, ...); last = current input
        chains = [[u] for u in self.inputs]
        for _ in range(limit):
            if system._generic_rank() == system.n_outputs:  # defined: the table is not needed
                break
            reach = system.input_reach()
            if not reach.blocking:
                raise ValueError(f"{self.name}: Gamma stays singular at every state (rank {reach.generic_rank} of "
                                 f"{self.n_outputs}) and no input blocks it alone: a dynamic extension of this kind "
                                 "does not define the relative degree")
            system = system._delayed(reach.blocking, chains, counts)
        else:
            raise ValueError(f"{self.name}: {limit} steps of dynamic extension did not define the vector relative "
                             f"degree (Gamma's rank at random states: {system._generic_rank()} of "
                             f"{self.n_outputs})")
        given = self._extension_point(operating_point, system, chains)
        x0 = np.array(self.operating_point, dtype=float)
        for k, sym in enumerate(self.states):
            x0[k] = given.get(sym, x0[k])
        with np.errstate(all="ignore"):
            f0 = np.array(self.lambdify(self.f)(x0), dtype=float).ravel()
            g0 = np.array(self.lambdify(self.g)(x0), dtype=float).reshape(self.n_states, self.n_inputs)
        u0 = np.linalg.lstsq(g0, -f0, rcond=None)[0] if np.all(np.isfinite(g0)) and np.all(np.isfinite(f0)) \
            else np.zeros(self.n_inputs)
        point = list(x0)
        for j, chain in enumerate(chains):
            for k, state in enumerate(chain[:-1]):
                system._extension_states[state] = (str(self.inputs[j]), k, j)
                system._extension_defaults[state] = float(u0[j]) if k == 0 else 0.0
                point.append(given.get(state, system._extension_defaults[state]))
        system.operating_point = system._state_vector(np.array(point), "operating_point")
        system.name = f"{self.name}Extended"
        if operating_point is not None:
            try:
                system.check_operating_point()
            except ValueError as exc:
                raise ValueError(f"operating_point={dict(operating_point)!r}: {exc}") from None
        index = {s: k for k, s in enumerate(system.states)}
        input_states = tuple(index[chain[0]] if len(chain) > 1 else -1 for chain in chains)
        integrators = tuple((str(self.inputs[j]), len(chain) - 1) for j, chain in enumerate(chains) if len(chain) > 1)
        return DynamicExtension(system, integrators, input_states)

    def _extension_point(self, operating_point, system, chains) -> Dict[sp.Symbol, float]:
        """The `operating_point` of :meth:`dynamic_extension`, checked: state symbol -> value."""
        given: Dict[sp.Symbol, float] = {}
        if operating_point is None:
            return given
        integrators = [s for chain in chains for s in chain[:-1]]
        for key, value in operating_point.items():
            sym = sp.Symbol(key) if isinstance(key, str) else key
            if not isinstance(sym, sp.Symbol) or sym not in system.states:
                if sym in self.inputs:
                    raise ValueError(f"operating_point: {key!r} is an input the extension does not delay (it stays "
                                     "an input, not a state): it has no operating-point value")
                raise ValueError(f"operating_point: {key!r} is neither a state of {self.name} "
                                 f"({[str(x) for x in self.states]}) nor an integrator of its extension "
                                 f"({[str(x) for x in integrators]})")
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(float(value)):
                raise ValueError(f"operating_point[{key!r}] must be a finite real number, got {value!r}")
            given[sym] = float(value)
        return given

    def _delayed(self, blocking, chains, counts) -> "ControlAffineSystem":
        """One step of dynamic extension: each input in `blocking` becomes a state, its derivative
        the new input (`chains`: per plant input its symbols so far, updated)."""
        n = self.n_states
        states, f, g_cols, inputs = list(self.states), sp.Matrix(self.f), [], []
        new_rows = []
        for j, u in enumerate(self.inputs):
            if j in blocking:
                chain = next(c for c in chains if c[-1] == u)
                counts[chain[0]] = counts.get(chain[0], 0) + 1
                nu = sp.Symbol(f"{chain[0]}_d{counts[chain[0]]}")
                chain.append(nu)
                states.append(u)
                f = f + self.g[:, j] * u
                new_rows.append(len(inputs))
                inputs.append(nu)
                g_cols.append(None)
            else:
                inputs.append(u)
                g_cols.append(self.g[:, j])
        k = len(states) - n
        f = f.col_join(sp.zeros(k, 1))
        g = sp.zeros(n + k, len(inputs))
        extra = 0
        for j, col in enumerate(g_cols):
            if col is None:
                g[n + extra, j] = 1
                extra += 1
            else:
                g[:n, j] = col
        E = self.E.col_join(sp.zeros(k, self.E.shape[1]))
        return ControlAffineSystem(states, inputs, f, g, list(self.h), E=E, params=self.params, name=self.name,
                                   disturbance_names=self.disturbance_names)

    def check_regularity(self, box, *, samples: int = 2000, seed: int = 0,
                         condition_limit: float = 1e8, min_singular_value: float = 0.0) -> RegularityReport:
        """Sample the box and report where Gamma(x) is singular or ill-conditioned.

        Parameters
        ----------
        box : mapping state -> (low, high), or array_like (n, 2)
            The region; states missing from a mapping are held at 0.
            Each (low, high) a pair of finite real numbers with low <= high (low = high holds
            that state at one value).
        samples : int
            Number of uniformly random samples (plus the box's center), >= 1.
        seed : int
            Seed (>= 0) of the random samples.
        condition_limit : float
            Condition numbers above this (a finite real number > 0) count as ill-conditioned.
        min_singular_value : float
            Smallest singular values below this (a finite real number >= 0) count as
            ill-conditioned too (default 0: off).

        Raises
        ------
        TypeError, ValueError
            For an argument that is not as described (named in the message).
        """
        n = self.n_states
        bounds = np.zeros((n, 2))
        pair_text = "a (low, high) pair of finite real numbers"
        if isinstance(box, Mapping):
            for key, rng_ in box.items():
                sym = sp.Symbol(key) if isinstance(key, str) else key
                if sym not in self.states:
                    raise ValueError(f"box: {key!r} is not a state of this system")
                label = f"box[{key!r}]"
                if isinstance(rng_, (str, bytes)) or rng_ is None:
                    raise TypeError(f"{label} must be {pair_text}, got {_short(rng_)}")
                if is_real_scalar(rng_):
                    raise ValueError(f"{label} must be {pair_text}, got the single number {_short(rng_)}")
                pair = np.array(real_array(rng_, label), dtype=float)
                if pair.shape != (2,):
                    raise ValueError(f"{label} must be {pair_text}, got shape {pair.shape}")
                bounds[self.states.index(sym)] = pair
        else:
            if isinstance(box, (str, bytes)) or box is None:
                raise TypeError(f"box must be a mapping state -> (low, high) or {n} (low, high) pairs of real numbers, "
                                f"got {_short(box)}")
            bounds = np.array(real_array(box, "box"), dtype=float)
            if bounds.shape != (n, 2):
                raise ValueError(f"box must be a mapping state -> (low, high) or {n} (low, high) pairs (an array of "
                                 f"shape ({n}, 2), one row per state), got shape {bounds.shape}")
        for k, (low, high) in enumerate(bounds):
            if not (np.isfinite(low) and np.isfinite(high)) or low > high:
                raise ValueError(f"box bounds must be finite with low <= high, got ({float(low)!r}, {float(high)!r}) "
                                 f"for the state {self.states[k]}")
        samples = integer(samples, "samples", minimum=1)
        seed = integer(seed, "seed", minimum=0)
        condition_limit = real(condition_limit, "condition_limit", positive=True)
        min_singular_value = real(min_singular_value, "min_singular_value", nonnegative=True)
        rng = np.random.default_rng(seed)
        pts = np.vstack([bounds.mean(axis=1), rng.uniform(bounds[:, 0], bounds[:, 1], size=(samples, n))])
        fn = self.lambdify(self.decoupling_matrix)
        conds = np.empty(pts.shape[0])
        smin = np.empty(pts.shape[0])
        singular = np.zeros(pts.shape[0], dtype=bool)
        for i, p in enumerate(pts):
            gamma = np.array(fn(p), dtype=float).reshape(self.n_outputs, -1)
            s = np.linalg.svd(gamma, compute_uv=False)
            singular[i] = s[-1] <= 1e-14 * max(s[0], 1e-300)
            conds[i] = np.inf if singular[i] else s[0] / s[-1]
            smin[i] = s[-1]
        ill = (conds > condition_limit) | (smin < min_singular_value)
        return RegularityReport(pts.shape[0], conds, pts, pts[singular], pts[ill], float(condition_limit), smin)

    def zero_dynamics(self, equilibrium=None) -> ZeroDynamics:
        """The zero dynamics linearized at an equilibrium (default the `operating_point`).

        With u*(x) = -Gamma^-1 alpha the input that keeps all outputs at zero, the zero dynamics
        are x' = f + g u* restricted to Z* = {x : L_f^k h_i = 0, k < r_i}; linearized, that is
        A* = d(f + g u*)/dx restricted to the null space of the Jacobian of the output chains.
        """
        x0 = self.operating_point if equilibrium is None else self._state_vector(equilibrium, "equilibrium")
        dim = self.zero_dynamics_dimension
        if dim == 0:
            return ZeroDynamics(0, np.zeros((0, 0)), np.zeros(0, dtype=complex), "none")
        x = sp.Matrix(self.states)
        subs = {s: float(v) for s, v in zip(self.states, x0)}
        closed = self.f + self.g * (-(self._analysis[1].inv() * self._analysis[2]))
        closed = closed.subs(self.params)
        A = np.array(closed.jacobian(x).subs(subs).evalf(), dtype=float)
        chains = sp.Matrix([e for i in range(self.n_outputs) for e in self.output_chain(i)])
        T = np.array(chains.jacobian(x).subs(subs).evalf(), dtype=float)
        _, s, vt = np.linalg.svd(T)
        N = vt[len(s[s > 1e-10 * s[0]]):].T  # orthonormal basis of the null space
        if N.shape[1] != dim:
            raise ValueError("the output chains' Jacobian does not have full rank r at the equilibrium")
        A_zd = N.T @ A @ N
        eig = np.linalg.eigvals(A_zd)
        tol = 1e-9 * max(1.0, np.abs(eig).max())
        if np.any(eig.real > tol):
            verdict = "unstable"
        elif np.any(eig.real >= -tol):
            verdict = "critical"
        else:
            verdict = "stable"
        return ZeroDynamics(dim, A_zd, eig, verdict)

    # ---- the state reconstruction of the general class ---------------------------------------
    def _state_indices(self, names, what) -> Tuple[int, ...]:
        if names is None:
            return ()
        if isinstance(names, (str, bytes)):
            raise TypeError(f"{what} must be a sequence of state names, got the str {names!r} "
                            f"(one state: [{names!r}])")
        if isinstance(names, sp.Symbol):
            names = [names]
        try:
            names = list(names)
        except TypeError:
            raise TypeError(f"{what} must be a sequence of state names (or symbols), got {_short(names)} "
                            f"of type {type(names).__name__}") from None
        out = []
        for item in names:
            if not isinstance(item, (str, sp.Symbol, numbers.Integral)) or isinstance(item, (bool, np.bool_)):
                raise TypeError(f"{what} must hold state names (or symbols), got {_short(item)} "
                                f"of type {type(item).__name__}")
            if isinstance(item, numbers.Integral) and 0 <= item < self.n_states:
                item = self.states[int(item)]
            sym = sp.Symbol(item) if isinstance(item, str) else item
            if not isinstance(sym, sp.Symbol) or sym not in self.states:
                raise ValueError(f"{what}: {item!r} is not a state of this system; states are "
                                 f"{[str(x) for x in self.states]}")
            k = self.states.index(sym)
            if k in out:
                raise ValueError(f"{what}: {item!r} is given twice")
            out.append(k)
        return tuple(out)

    def _numeric(self, expr, x) -> np.ndarray:
        fn = sp.lambdify([self.states], sp.Matrix(expr).subs(self.params), "numpy")
        with np.errstate(all="ignore"):
            return np.array(fn(np.asarray(x, dtype=float)), dtype=float)

    @staticmethod
    def _rank(a) -> int:
        if a.size == 0:
            return 0
        s = np.linalg.svd(a, compute_uv=False)
        return int(np.sum(s > 1e-9 * max(s[0], 1e-300)))

    def reconstruction(self, measured_states=None, *, method: str = "auto") -> Reconstruction:
        """How x^ is recovered from the chain estimates, the measured states and the
        zero-dynamics coordinates (see :class:`Reconstruction`), chosen at `operating_point`.

        Parameters
        ----------
        measured_states : sequence of state symbols or names, optional
            States the sensors give besides the outputs (a coil current, a tank level); a list
            even for one (``["i"]``: a bare str is a TypeError). None: none.
        method : {"auto", "closed form", "newton"}
            "auto" tries the closed form (sympy, equation by equation) and falls back to Newton's
            method; "newton" skips the closed form; "closed form" raises if there is none.

        Raises
        ------
        TypeError
            `measured_states` not a sequence of state names.
        ValueError
            An unknown or repeated measured state; chain equations that do not determine the
            state (singular Jacobian at the operating point); integrated zero dynamics that are
            not stable (verdict and eigenvalues in the message), or whose estimation error would
            not decay; no closed form where one was demanded.
        """
        if method not in ("auto", "closed form", "newton"):
            raise ValueError(f"method must be 'auto', 'closed form' or 'newton', got {method!r}")
        n = self.n_states
        measured = self._state_indices(measured_states, "measured_states")
        self.check_operating_point()  # Gamma regular there: the chains' differentials are independent
        x0 = self.operating_point
        x = sp.Matrix(self.states)
        chain_list = [(i, j, e) for i in range(self.n_outputs) for j, e in enumerate(self.output_chain(i))]
        # lowest derivatives first: they are the best estimated
        chain_list.sort(key=lambda item: (item[1], item[0]))
        J = self._numeric(sp.Matrix([e for _, _, e in chain_list]).jacobian(x), x0).reshape(len(chain_list), n)
        if not np.all(np.isfinite(J)):
            raise ValueError(f"the output chains' Jacobian is not finite at the operating point "
                             f"{x0.tolist()}: choose an operating point inside the model's domain")
        rows = [J] + [np.eye(n)[[k]] for k in measured]
        known = np.vstack(rows)
        rank = self._rank(known)
        # zero-dynamics coordinates: states not fixed by the chains and the measurements,
        # unactuated ones first (their estimation error then follows the zero dynamics)
        g_zero = [all(self._is_zero(self.g[k, j]) for j in range(self.n_inputs)) for k in range(n)]
        order = sorted((k for k in range(n) if k not in measured), key=lambda k: (not g_zero[k], k))
        zero = []
        for k in order:
            if rank == n:
                break
            trial = np.vstack([known, np.eye(n)[[k]]])
            if self._rank(trial) > rank:
                known, rank = trial, rank + 1
                zero.append(k)
        if rank < n:
            raise ValueError("the output chains, measured states and zero-dynamics coordinates do not determine the "
                             f"state at the operating point {x0.tolist()}")
        zero = tuple(sorted(zero))
        unknowns = tuple(k for k in range(n) if k not in measured and k not in zero)
        equations, sub = [], np.zeros((0, len(unknowns)))
        for row_index, (i, j, _) in enumerate(chain_list):
            if len(equations) == len(unknowns):
                break
            row = J[[row_index]][:, list(unknowns)]
            trial = np.vstack([sub, row])
            if self._rank(trial) > sub.shape[0]:
                sub = trial
                equations.append((i, j))
        if len(equations) < len(unknowns):
            raise ValueError("the chain equations do not determine the unmeasured states at the operating point "
                             f"{x0.tolist()} (their Jacobian is singular there)")
        equations = tuple(equations)

        zd, err = None, np.zeros(0, dtype=complex)
        if zero:
            zd = self.zero_dynamics()
            if zd.verdict != "stable":
                raise ValueError(
                    f"the zero dynamics are {zd.verdict} at the operating point (eigenvalues "
                    f"{np.round(zd.eigenvalues, 6).tolist()}): the controller would integrate the unmeasured "
                    f"states {[str(self.states[k]) for k in zero]} open loop, which only converges for stable zero "
                    "dynamics; measure them (measured_states=...) or choose another output")
            err = self._error_dynamics(zero, unknowns, equations)
            if np.any(err.real >= 0):
                raise ValueError(
                    f"the estimates of the integrated states {[str(self.states[k]) for k in zero]} would not converge: "
                    f"their error dynamics have eigenvalues {np.round(err, 6).tolist()} at the operating point; "
                    "measure one of them (measured_states=...)")
        solution = None
        if method != "newton":
            solution = self._closed_form(unknowns, equations)
            if solution is None and method == "closed form":
                raise ValueError("sympy found no closed-form inverse of the chain map: use method='newton'")
        return Reconstruction(measured, zero, unknowns, equations, solution, err, zd)

    def _chain_expr(self, i, j):
        return self.output_chain(i)[j]

    def _error_dynamics(self, zero, unknowns, equations) -> np.ndarray:
        """Eigenvalues of d/dzeta [f + g u]_S at fixed chains, measured states and input."""
        x = sp.Matrix(self.states)
        x0 = self.operating_point
        gamma = self._numeric(self.decoupling_matrix, x0).reshape(self.n_outputs, -1)
        alpha = self._numeric(self.alpha, x0).ravel()
        u0 = -np.linalg.solve(gamma, alpha)
        field = self.f + self.g * sp.Matrix(u0)
        F = self._numeric(field.jacobian(x), x0).reshape(self.n_states, self.n_states)
        chi = sp.Matrix([self._chain_expr(i, j) for i, j in equations])
        C = self._numeric(chi.jacobian(x), x0).reshape(len(equations), self.n_states)
        S, U = list(zero), list(unknowns)
        dU = -np.linalg.solve(C[:, U], C[:, S]) if U else np.zeros((0, len(S)))
        A = F[np.ix_(S, S)] + (F[np.ix_(S, U)] @ dU if U else 0.0)
        return np.linalg.eigvals(np.atleast_2d(A))

    def _closed_form(self, unknowns, equations):
        """Solve the chain equations one unknown at a time (sympy); None if it gets stuck. The
        parameters stay symbols (the generated code keeps them run-time values); the branch is
        the one that reproduces the operating point."""
        x0 = self.operating_point
        values = {s: float(v) for s, v in zip(self.states, x0)}
        values.update(self.params)
        chi_vals = {}
        eqs = []
        for i, j in equations:
            expr = self._analysis[3][i][j]
            c = chain_symbol(i, j)
            chi_vals[c] = float(sp.sympify(expr).subs(values).evalf())
            eqs.append(sp.expand(expr - c) if expr.is_polynomial(*self.states) else expr - c)
        todo = [self.states[k] for k in unknowns]
        solved: list = []
        remaining = list(eqs)
        while todo:
            progress = False
            for eq in list(remaining):
                unk = [v for v in todo if v in eq.free_symbols]
                if len(unk) != 1:
                    continue
                var = unk[0]
                if sp.count_ops(eq) > 400:
                    return None
                try:
                    candidates = sp.solve(eq, var, dict=False)
                except (NotImplementedError, ValueError, TypeError):
                    return None
                best, best_err = None, np.inf
                known = {**values, **chi_vals}
                for cand in candidates:
                    try:
                        val = complex(cand.subs(known).evalf())
                    except (TypeError, ValueError):
                        continue
                    err = abs(val - values[var])
                    if not np.isfinite(err):
                        continue
                    if abs(val.imag) < 1e-9 * max(1.0, abs(val)) and err < best_err:
                        best, best_err = cand, err
                if best is None or best_err > 1e-6 * max(1.0, abs(values[var])):
                    return None
                solved.append((self.states.index(var), best))
                todo.remove(var)
                remaining.remove(eq)
                progress = True
                break
            if not progress:
                return None
        return tuple((k, self._angle_from_two_chains(self.states[k], expr, values)) for k, expr in solved)

    def _angle_from_two_chains(self, var, expr, values):
        """An angle solved as asin or acos of one chain (th = asin(y' / v): defined only on half
        the circle) is taken instead from two chains A cos(th), A sin(th) with A free of th, by
        atan2, on the whole circle but where A = 0 (the unicycle's x' = v cos th, y' = v sin th).
        The branch reproduces the operating point; `expr` is kept when no such pair exists."""
        if not expr.atoms(sp.asin, sp.acos):
            return expr
        cos_of, sin_of = {}, {}
        for i in range(self.n_outputs):
            for j, chain in enumerate(self._analysis[3][i]):
                if var not in chain.free_symbols:
                    continue
                for store, fn in ((cos_of, sp.cos), (sin_of, sp.sin)):
                    amplitude = sp.simplify(chain / fn(var))
                    if var not in amplitude.free_symbols:
                        store[(i, j)] = amplitude
        for c_key, a in cos_of.items():
            for s_key, b in sin_of.items():
                if sp.simplify(a - b) != 0:
                    continue
                amp = float(sp.sympify(a).subs(values).evalf())
                if not np.isfinite(amp) or amp == 0:
                    continue
                sign = 1 if amp > 0 else -1
                angle = sp.atan2(sign * chain_symbol(*s_key), sign * chain_symbol(*c_key))
                chains = {chain_symbol(*key): self._analysis[3][key[0]][key[1]].subs(values) for key in (c_key, s_key)}
                at = float(angle.subs(chains).evalf())
                turns = round((values[var] - at) / (2 * np.pi))
                return angle + 2 * sp.pi * turns if turns else angle
        return expr

    # ---- the mechanical class (eq. 19-22) and disturbance reconstruction (section 4.2) -------
    @cached_property
    def mechanical_structure(self) -> Optional[dict]:
        """If the system is of the mechanical class of eq. 19-22 — states (q, q'), f = (q', a),
        g = (0, G), E = (0, E_a), each output a displacement — the coordinates of outputs and
        extra velocity observers; None otherwise."""
        n = self.n_states
        if n % 2:
            return None
        nq = n // 2
        q, qd = self.states[:nq], self.states[nq:]
        if any(sp.simplify(self.f[i] - qd[i]) != 0 for i in range(nq)):
            return None
        if any(self.g[i, j] != 0 for i in range(nq) for j in range(self.n_inputs)):
            return None
        if any(self.E[i, j] != 0 for i in range(nq) for j in range(self.n_disturbances)):
            return None
        coords = []
        for e in self.h:
            if e not in q:
                return None
            coords.append(q.index(e))
        if len(set(coords)) != len(coords):
            return None
        extra = tuple(j for j in range(nq) if j not in coords)
        return {"n_positions": nq, "output_coordinates": tuple(coords), "extra_coordinates": extra}

    def _require_mechanical(self) -> dict:
        mech = self.mechanical_structure
        if mech is None:
            raise ValueError(
                "this system is not of the mechanical class of eq. 19-22 (states (q, q'), f = (q', a), "
                "g and E zero in the q rows, every output a distinct displacement q_j): the C++ "
                "controller reconstructs the state from measured displacements and observer velocities, "
                "which needs that structure"
            )
        return mech

    @cached_property
    def disturbance_map(self) -> sp.Matrix:
        """M(x) with eta ~= M(x) E d: how each observer's lumped input sees the disturbances
        (section 4.2), the part of eq. 5 without derivatives of d, which is what the paper's
        reconstruction (eq. 25) keeps: row i is d(L_f^{r_i - 1} h_i)/dx for output chain i.

        For the mechanical class the columns are the velocities and the rows continue with the
        extra velocity observers (each sees (E_a d)_j itself): eta ~= M(x) (E_a d). Otherwise the
        columns are all states: eta ~= M(x) E d.
        """
        mech = self.mechanical_structure
        if mech is None:
            x = sp.Matrix(self.states)
            rows = [list(sp.Matrix([self.output_chain(i)[r - 1]]).jacobian(x))
                    for i, r in enumerate(self.relative_degree)]
            return sp.Matrix(rows).applyfunc(sp.simplify)
        nq = mech["n_positions"]
        qd = sp.Matrix(self.states[nq:])
        rows = []
        for i, r in enumerate(self.relative_degree):
            top = self.output_chain(i)[r - 1]
            rows.append(list(sp.Matrix([top]).jacobian(qd)))
        for j in mech["extra_coordinates"]:
            rows.append([1 if c == j else 0 for c in range(nq)])
        return sp.Matrix(rows).applyfunc(sp.simplify)

    def disturbance_identifiability(self, x=None) -> dict:
        """Which disturbance components the observers determine, at state x (default the
        operating point).

        Returns a dict with ``identifiable`` (tuple of bool per d component), ``rank`` and
        ``unidentifiable_directions`` (an orthonormal basis of the d-directions no observer sees).
        """
        mech = self.mechanical_structure
        x = self.operating_point if x is None else self._state_vector(x, "x")
        if mech is None:
            M = np.array(self.lambdify(self.disturbance_map)(x), dtype=float).reshape(-1, self.n_states)
            E = np.array(self.E.subs(self.params).evalf(), dtype=float)
        else:
            nq = mech["n_positions"]
            M = np.array(self.lambdify(self.disturbance_map)(x), dtype=float).reshape(-1, nq)
            E = np.array(self.E[nq:, :].subs(self.params).evalf(), dtype=float)
        ME = M @ E
        _, s, vt = np.linalg.svd(ME)
        rank = int(np.sum(s > 1e-10 * max(s.max() if s.size else 0.0, 1e-300)))
        null = vt[rank:]
        identifiable = tuple(bool(np.all(np.abs(null[:, j]) < 1e-10)) for j in range(self.n_disturbances))
        return {"identifiable": identifiable, "rank": rank, "unidentifiable_directions": null}

    def compile(self, *, measured_states=None, reconstruction: str = "auto", structure: str = "auto",
                cache_dir=None, verbose: bool = False, quiet: bool = False, jobs=None):
        """Generate the C++ model, build it against the installed headers and load it.

        Returns a :class:`pi_robust.codegen.CompiledModel` that
        :class:`pi_robust.IoLinearizingController` and :func:`pi_robust.simulate` accept exactly
        like the built-in :class:`pi_robust.ThreeMassChain`. The build is cached by a hash of the
        generated code, so the second call costs nothing; the first prints one line saying that
        it compiles (`quiet` silences it, `verbose` shows the compiler command).

        Parameters
        ----------
        measured_states : sequence of states, optional
            States the sensors give besides the outputs (a coil current, a tank level): used
            directly in the reconstruction and the law. A list even for one (a bare str is a
            TypeError); None: none.
        reconstruction : {"auto", "closed form", "newton"}
            How x^ = Phi^-1(...) is computed in C++ (see :meth:`reconstruction`).
        structure : {"auto", "mechanical", "general"}
            The mechanical class (eq. 19-22: displacements measured, extra velocity observers,
            eq. 30) where the system has it and no measured states are given; otherwise the
            general class of eq. 1.
        jobs : int, optional
            Compilers the build runs at once (default: 2 on a machine with two cores or more).

        cache_dir : str or os.PathLike, optional
            Where builds are kept (default :func:`pi_robust._cache.cache_dir`).
        verbose, quiet : bool

        See :mod:`pi_robust.codegen` (:func:`~pi_robust.codegen.compile_system`).
        """
        from .codegen import compile_system

        return compile_system(self, measured_states=measured_states, reconstruction=reconstruction,
                              structure=structure, cache_dir=cache_dir, verbose=verbose, quiet=quiet, jobs=jobs)


def mechanical_system(q, qdot, accelerations, inputs, outputs, *, input_matrix=None, disturbance_matrix=None,
                      params=None, name: str = "Model", disturbance_names=None) -> ControlAffineSystem:
    """Build a system of the mechanical class q'' = a(q, q') + G(q, q') u + E_a d (eq. 19-22).

    Parameters
    ----------
    q, qdot : sequence of sympy.Symbol
        Displacements (all measured) and their velocities.
    accelerations : sequence of expressions
        q'' as expressions in q, qdot, the input symbols and params; must be affine in the inputs
        (G is read off by differentiation unless `input_matrix` is given).
    inputs : sequence of sympy.Symbol
    outputs : sequence of sympy.Symbol
        The controlled displacements (a subset of q), one per input.
    input_matrix : matrix (len(q), len(inputs)), optional
        G explicitly; then `accelerations` must not contain the inputs.
    disturbance_matrix : matrix (len(q), s), optional
        E_a; default the identity (a disturbance in every acceleration channel, eq. 19).
    params : mapping, optional
        Numeric parameter values.

    Returns
    -------
    ControlAffineSystem
        With states (q, qdot), f = (qdot, a), g = (0, G), E = (0, E_a), h = outputs.
    """
    q = _symbol_list(q, "q")
    qdot = _symbol_list(qdot, "qdot")
    if len(q) != len(qdot):
        raise ValueError(f"q and qdot must have the same length, got {len(q)} and {len(qdot)}")
    inputs_t = _symbol_list(inputs, "inputs")
    acc = _matrix(list(accelerations), (len(q), 1), "accelerations")
    if input_matrix is None:
        G = acc.jacobian(sp.Matrix(inputs_t))
        if G.free_symbols & set(inputs_t):
            raise ValueError("accelerations must be affine in the inputs (G may not depend on u)")
        a0 = acc.subs({u: 0 for u in inputs_t})
    else:
        G = _matrix(input_matrix, (len(q), len(inputs_t)), "input_matrix", vector_like=False)
        a0 = acc
    outs = _symbol_list(outputs, "outputs")
    for o in outs:
        if o not in q:
            raise ValueError(f"outputs must be displacements from q, got {o}")
    nq = len(q)
    Ea = sp.eye(nq) if disturbance_matrix is None else _matrix(disturbance_matrix, (nq, None), "disturbance_matrix",
                                                                 f" (len(q) = {nq} rows, one per displacement)")
    if Ea.shape[0] != nq:
        raise ValueError(f"disturbance_matrix must have {nq} rows, got shape {Ea.shape}")
    f = sp.Matrix([*qdot, *a0])
    g = sp.Matrix.vstack(sp.zeros(nq, len(inputs_t)), G)
    E = sp.Matrix.vstack(sp.zeros(nq, Ea.shape[1]), Ea)
    return ControlAffineSystem([*q, *qdot], inputs_t, f, g, list(outs), E=E, params=params, name=name,
                               disturbance_names=disturbance_names)
