"""The sampled controller as dependency-free C99 for a microcontroller: one ``.h`` and one ``.c``
that mirror the C++ ``IoLinearizingController::step`` of a design at one sample time, in double
or single precision, with no heap, no recursion, fixed-size arrays and no library beyond the
``<math.h>`` functions the model uses (``isfinite`` always).

:meth:`pi_robust.IoLinearizingController.export_c` is the entry point. The model part comes from
the model itself: the built-in :class:`pi_robust.ThreeMassChain` is ported from its hand-written
C++ (``models/three_mass_chain.hpp``), a generated model is printed from the same sympy
expressions as its C++ header (:func:`pi_robust.codegen.model_items`) by sympy's C99 printer:
mechanical and general ones, with a closed-form or a Newton reconstruction and with integrated
zero dynamics (an RK4 step per sample, as in C++).

The exported API (``P`` the prefix, ``T`` ``P_real``, double or float)::

    void P_init(P_state* s);                   /* the controller as constructed (z = 0) */
    void P_reset(P_state* s, const T y[]);     /* observers at rest at the measurements */
    unsigned P_step(P_state* s, const T y[], T u[]);   /* one sample: u_k, status bits */

``P_step`` returns the C++ ``ControlStatus`` bits (``P_MEASUREMENT_MISSING`` 1,
``P_SATURATED`` 2, ``P_SINGULAR_DECOUPLING`` 4, ``P_NON_FINITE_INPUT`` 8,
``P_RECONSTRUCTION_FAILED`` 32; the fault monitor's 64 is not exported). The reference state
``s->reference`` (per output y_ref, y_ref', ..., y_ref^(r_i)) starts at the design's constant
reference and may be written before every step (the C++ ``set_reference_state``).

For a plant compiled from a dynamic extension (a quadrotor, a unicycle), the export adds the
plant's side, :class:`pi_robust.SampledStep` in C: the extension's integrators run there, so the
firmware gives the plant's measurements and gets the plant's inputs::

    void P_plant_init(P_plant_state* s);              /* P_init, integrators at the operating point */
    void P_plant_reset(P_plant_state* s, const T y[]);   /* P_reset with them, integrators likewise */
    unsigned P_plant_step(P_plant_state* s, const T y[], T u[]);   /* the plant's u_k, status bits */

(``s->controller`` is the extended system's ``P_state``, ``s->xi`` the integrators.)

The design file C++'s ``pi_robust::load_controller`` reads is written here too
(:func:`export_design`, behind :meth:`pi_robust.IoLinearizingController.export_design`). Both
exports warn (RuntimeWarning) at a sample time where the sampled loop is unstable on the design's
model (:func:`pi_robust.analysis.sampled_loop_stability`), and write the files all the same; a
design that analysis does not cover (Luenberger observers in the current form, zero dynamics the
controller integrates, a loop with no regular equilibrium and extra velocity observers) is
written without the check.
"""

from __future__ import annotations

import hashlib
import os
import re
import warnings
from pathlib import Path
from typing import List, Sequence, Tuple

import numpy as np
import sympy as sp
from sympy.codegen.ast import float32, real as sympy_real
from sympy.printing.c import C99CodePrinter

from . import codegen, monitoring
from ._validation import integer, path_like, real, write_atomic
from .analysis import sampled_loop_stability

__all__ = ["PRECISIONS", "FLOAT32_TOLERANCE", "export_c", "export_design", "float32_observer_error"]

#: The precisions of the exported arithmetic.
PRECISIONS = ("double", "float")

#: The float32 error of an observer's estimates, relative to the amplitude of what they estimate
#: (:func:`float32_observer_error`), above which ``export_c(precision="float")`` warns: 1e-2.
FLOAT32_TOLERANCE = 1e-2

_STATUS = (("MEASUREMENT_MISSING", 1), ("SATURATED", 2), ("SINGULAR_DECOUPLING", 4), ("NON_FINITE_INPUT", 8),
           ("RECONSTRUCTION_FAILED", 32))

#: The C99 keywords, which a prefix must not be.
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split())
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class _C99Printer(codegen.PowerAsProducts, C99CodePrinter):
    """sympy's C99 printer with the powers of the C++ printer (pi_robust.codegen): the same
    expressions printed the same way, in double or float (``sqrtf``, ``1.0F``)."""

    def __init__(self, single: bool) -> None:
        super().__init__({"type_aliases": {sympy_real: float32}} if single else {})
        self._one = "1.0F" if single else "1.0"
        self._sqrt = "sqrtf" if single else "sqrt"


#: The functions of C99's <math.h> (besides the classification macros), in double and float.
_MATH_FUNCTIONS = tuple(f + suffix for f in (
    "acos", "asin", "atan", "atan2", "cos", "sin", "tan", "acosh", "asinh", "atanh", "cosh", "sinh", "tanh", "exp",
    "exp2", "expm1", "frexp", "ilogb", "ldexp", "log", "log10", "log1p", "log2", "logb", "modf", "scalbn", "cbrt",
    "fabs", "hypot", "pow", "sqrt", "erf", "erfc", "lgamma", "tgamma", "ceil", "floor", "nearbyint", "rint",
    "lrint", "round", "lround", "trunc", "fmod", "remainder", "copysign", "nan", "nextafter", "fdim", "fmax",
    "fmin", "fma") for suffix in ("", "f"))
_CALL = re.compile(r"\b([A-Za-z_][A-Za-z0-9_]*)\(")
_INDEXED = re.compile(r"^(\w+)\((\d+)(?:, (\d+))?\)$")


def _c_name(name: str) -> str:
    """A name of codegen's C++ (``x(0)``, ``gamma(0, 1)``) as C (``x[0]``, ``gamma[0][1]``)."""
    m = _INDEXED.match(name)
    if m is None:
        return name
    return f"{m.group(1)}[{m.group(2)}]" + (f"[{m.group(3)}]" if m.group(3) is not None else "")


class _Lit:
    """Floating literals of the exported precision: exact reprs of doubles, or of the float a
    double rounds to with the F suffix."""

    def __init__(self, single: bool) -> None:
        self.single = single

    def __call__(self, value) -> str:
        v = float(value)
        if not np.isfinite(v):
            raise ValueError(f"a non-finite constant ({v}) cannot be exported")
        if self.single:
            with np.errstate(over="ignore"):
                f = np.float32(v)
            if not np.isfinite(f):
                raise ValueError(f"the constant {v!r} of the design exceeds float's range (3.4e38): "
                                 "export it with precision='double'")
            return repr(float(f)) + "F"
        return repr(v)

    def array(self, values, per_line: int = 4, indent: str = "    ") -> str:
        vals = [self(v) for v in np.asarray(values, dtype=float).ravel()]
        rows = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
        return (",\n" + indent).join(rows)


def _check_name(prefix) -> str:
    if not isinstance(prefix, str):
        raise TypeError(f"prefix must be a str (a C identifier), got {prefix!r} of type {type(prefix).__name__}")
    if not _IDENTIFIER.match(prefix) or prefix in _C_KEYWORDS:
        raise ValueError(f"prefix must be a C identifier (letters, digits, '_', not starting with a digit, not a C "
                         f"keyword), got {prefix!r}")
    if prefix.startswith("__") or (prefix.startswith("_") and len(prefix) > 1 and prefix[1].isupper()):
        raise ValueError(f"prefix must not start with '__' or '_' and a capital (reserved in C), got {prefix!r}")
    return prefix


# ---- the model parts --------------------------------------------------------------------------


class _ModelC:
    """What the law needs of a model, as C: the file-scope constants, the reconstruction and the
    linearization (alpha, Gamma and, with extra observers, the accelerations a + G u)."""

    nx: int
    nu: int
    ny: int
    nm: int
    ne: int
    nq: int
    relative_degree: Tuple[int, ...]
    output_coordinate: Tuple[int, ...]
    extra_coordinate: Tuple[int, ...]
    nq = 0
    nzd = 0  # zero-dynamics coordinates the controller integrates
    operating_point = None  # the warm start of the reconstruction (None: zeros)
    nominal_zero = ()  # their nominal values (the observers' initial estimate)
    statics: str = ""
    functions: str = ""  # helper functions the reconstruction calls (Newton's method)
    reconstruct_body: str = ""
    linearization_body: str = ""
    zero_rate_body: str = ""
    nsf = 0  # factors of det Gamma that can vanish, watched by the law (model.hpp)
    singular_body: str = ""


def _three_mass_chain(plant, lit: _Lit) -> _ModelC:
    """The built-in paper model, ported from models/three_mass_chain.hpp (the same operations in
    the same order)."""
    mc = _ModelC()
    mc.nx, mc.nu, mc.ny, mc.nm, mc.ne, mc.nq = 6, 2, 2, 3, 1, 3
    mc.relative_degree, mc.output_coordinate, mc.extra_coordinate = (2, 4), (0, 2), (1,)
    m, k, kp = plant.m, plant.k, plant.kp
    mc.statics = (f"static const T inv_m_ = {lit(1.0 / m)};  /* 1 / m */\n"
                  f"static const T k_m_ = {lit(k / m)};  /* k / m */\n"
                  f"static const T kp_m_ = {lit(kp / m)};  /* kp / m */\n")
    two, three, six = lit(2.0), lit(3.0), lit(6.0)
    mc.reconstruct_body = _mechanical_reconstruct(mc)
    mc.linearization_body = f"""    /* nominal_drift */
    const T x1 = x[0], x2 = x[1], x3 = x[2];
    const T d21 = x2 - x1, d32 = x3 - x2;
    const T c21 = d21 * d21 * d21, c32 = d32 * d32 * d32;
    a[0] = k_m_ * (-{two} * x1 + x2) + kp_m_ * (c21 - x1 * x1 * x1);
    a[1] = k_m_ * (x1 - {two} * x2 + x3) + kp_m_ * (c32 - c21);
    a[2] = -(k_m_ * d32 + kp_m_ * c32);
    /* linearization_from_drift */
    {{
      const T d23 = x[1] - x[2], w23 = x[4] - x[5];
      const T c = k_m_ + {three} * kp_m_ * d23 * d23;
      alpha[0] = a[0];
      alpha[1] = {six} * kp_m_ * d23 * w23 * w23 + c * (a[1] - a[2]);
      gamma[0][0] = inv_m_;
      gamma[0][1] = {lit(0.0)};
      gamma[1][0] = {lit(0.0)};
      gamma[1][1] = c * inv_m_;
    }}
    G[0][0] = inv_m_;
    G[0][1] = {lit(0.0)};
    G[1][0] = {lit(0.0)};
    G[1][1] = inv_m_;
    G[2][0] = {lit(0.0)};
    G[2][1] = {lit(0.0)};"""
    return mc


def _mechanical_reconstruct(mc: _ModelC) -> str:
    """mechanical_reconstruct (model.hpp): the measured displacements, and each observer's first
    derivative estimate as the velocity of its coordinate."""
    lines = [f"    x_hat[{q}] = y[{q}];" for q in range(mc.nq)]
    offsets = np.concatenate([[0], np.cumsum(_chain_orders(mc))[:-1]]).astype(int)
    coords = list(mc.output_coordinate) + list(mc.extra_coordinate)
    lines += [f"    x_hat[{mc.nq + c}] = chains[{offsets[k] + 1}];" for k, c in enumerate(coords)]
    return "\n".join(lines + ["    (void)zeta;", "    return 1;"])


def _chain_orders(mc: _ModelC) -> List[int]:
    return list(mc.relative_degree) + [2] * mc.ne


def _print_block(items: Sequence[Tuple[str, sp.Expr]], printer: _C99Printer, scalar: str = "T",
                 indent: str = "    ") -> str:
    """codegen's statements (its cse) of `items`, names and printer C99."""
    renamed = []
    for target, expr in items:
        expr = sp.sympify(expr)
        sub = {s: sp.Symbol(_c_name(s.name)) for s in expr.free_symbols if _INDEXED.match(s.name)}
        renamed.append((_c_name(target), expr.xreplace(sub)))
    return codegen._cse_block(renamed, indent, printer=printer, scalar=scalar, finish=lambda code: code)


def _generated(plant, lit: _Lit, printer: _C99Printer) -> _ModelC:
    """A model compiled from a ControlAffineSystem: the expressions of its C++ header
    (codegen.model_items) printed as C99."""
    system, config = plant.system, plant._config
    mc = _ModelC()
    mc.nx, mc.nu, mc.ny = plant.n_states, plant.n_inputs, plant.n_outputs
    mc.nm = plant.n_measurements
    mc.relative_degree = tuple(plant.relative_degree)
    mc.output_coordinate = tuple(plant.output_coordinates)
    mc.extra_coordinate = tuple(plant.extra_coordinates)
    mc.ne = len(mc.extra_coordinate)
    what = f"model {system.name!r}"
    if config["structure"] == "general":
        rec = config["reconstruction"]
        mc.nzd = len(rec.zero_coordinates)
    else:
        mc.nq = config["mechanical"]["n_positions"]
    items = codegen.model_items(system, config)

    # parameters and the hoisted parameter-only constants, evaluated once here (in exact
    # arithmetic, then rounded: the C++ model computes them in double in its constructor)
    params = [plant.parameters[str(p)] for p in system.params]
    values = {sp.Symbol(f"p_[{i}]"): sp.Rational(v) for i, v in enumerate(params)}
    consts = []
    for name, expr in items["constants"]:
        val = sp.sympify(expr).xreplace(values)
        try:
            num = float(sp.N(val, 40))
        except TypeError:
            raise ValueError(f"export_c: the constant {expr} of {what} has no real value") from None
        if not np.isfinite(num):
            raise ValueError(f"export_c: the constant {expr} of {what} is not finite at the parameters {params}")
        consts.append(num)

    def printed(key, **kw):
        try:
            return "    (void)x;\n" * (key in ("lin", "joint", "zrate")) + _print_block(items[key], printer, **kw)
        except sp.printing.codeprinter.PrintMethodNotImplementedError:
            raise ValueError(f"export_c: {what} uses a function C99 lacks ({', '.join(_unsupported(items[key], printer))}); "
                             "only the functions of C99's <math.h> can be exported") from None

    if config["structure"] == "general":
        mc.operating_point = tuple(float(v) for v in system.operating_point)
        known = [f"    s[{k}] = y[{mc.ny + j}];" for j, k in enumerate(rec.measured)]
        known += [f"    s[{k}] = zeta[{j}];" for j, k in enumerate(rec.zero_coordinates)]
        op = "\n".join(f"      s[{i}] = {lit(v)};" for i, v in enumerate(mc.operating_point))
        head = ["    T s[NX];",
                "    int i;",
                "    int finite = 1;",
                "    for (i = 0; i < NX; ++i) { s[i] = x_hat[i]; finite = finite && isfinite(s[i]); }",
                "    if (!finite) {",
                op,
                "    }",
                *known]
        tail = ["    for (i = 0; i < NX; ++i) x_hat[i] = s[i];",
                "    (void)chains;",
                "    (void)y;",
                "    (void)zeta;",
                "    return 1;"]
        if rec.solution is not None:  # the closed form
            body = [printed("solution"), "    for (i = 0; i < NX; ++i) if (!isfinite(s[i])) return 0;"]
        else:  # Newton's method (the generated header's newton()), from x_hat, then from the operating point
            mc.functions = _newton_code(rec, printed("newton", indent="      "), lit)
            body = ["    if (!newton(chains, s)) {  /* once more from the operating point, the known entries kept */",
                    op.replace("      s[", "      s["), *["  " + line for line in known],
                    "      if (!newton(chains, s)) return 0;",
                    "    }"]
        mc.reconstruct_body = "\n".join(head + body + tail)
        mc.linearization_body = printed("lin")
        if mc.nzd:
            mc.nominal_zero = tuple(float(system.operating_point[k]) for k in rec.zero_coordinates)
            mc.zero_rate_body = printed("zrate")
    else:
        mc.reconstruct_body = _mechanical_reconstruct(mc)
        # with extra observers the joint evaluation (alpha, Gamma, a, G), else alpha and Gamma
        # alone: the two linearization() overloads the C++ law chooses between
        mc.linearization_body = printed("joint" if mc.ne else "lin")
    mc.nsf = len(items["singular"])
    if mc.nsf:
        mc.singular_body = "    (void)x;\n" + printed("singular")
    # the parameters and constants the printed code uses (an unused static const is a warning)
    code = mc.functions + mc.reconstruct_body + mc.linearization_body + mc.zero_rate_body + mc.singular_body
    statics = []
    if params and "p_[" in code:
        statics.append(f"static const T p_[{len(params)}] = {{{', '.join(lit(v) for v in params)}}};  "
                       f"/* {', '.join(str(p) for p in system.params)} */")
    if consts and "c_[" in code:
        statics.append(f"static const T c_[{len(consts)}] = {{\n    {lit.array(consts)}}};  "
                       "/* parameter-only subexpressions */")
    mc.statics = "\n".join(statics) + "\n"
    return mc


#: Newton's convergence test in the exported precision: the generated C++ header's 1e-12 (step
#: against 1 + |s|) in double; in float 1e-5, above float32's rounding of the states (6e-8
#: relative), which a 1e-12 test would never pass.
NEWTON_TOLERANCE = {"double": 1e-12, "float": 1e-5}


def _newton_code(rec, residuals: str, lit: _Lit) -> str:
    """The generated header's newton(): at most codegen.NEWTON_ITERATIONS iterations on the chain
    equations in the unknown states, a pivoted solve of J dx = r, False on a singular or
    non-finite Jacobian or without convergence."""
    n = len(rec.unknowns)
    fabs = "fabsf" if lit.single else "fabs"
    update = "\n".join(f"      s[{k}] -= r[{q}];" for q, k in enumerate(rec.unknowns))
    scale = " + ".join(f"{fabs}(s[{k}])" for k in rec.unknowns)
    step = " + ".join(f"{fabs}(r[{q}])" for q in range(n))
    tol = lit(NEWTON_TOLERANCE["float" if lit.single else "double"])
    return f"""#define NUK {n}
/* Solves J d = r in place (r becomes d); the pivot ratio (detail::solve_partial_pivot). */
static T solve_newton(T gamma[NUK][NUK], T b[NUK]) {{
{_solve_code(n, lit, fabs, "NUK")}
}}

/* Newton's method on the chain equations for the unknown states, from s: at most
 * {codegen.NEWTON_ITERATIONS} iterations, 0 on a singular or non-finite Jacobian or without convergence. */
static int newton(const T chains[NC], T s[NX]) {{
  int it, i, j;
  (void)chains;
  for (it = 0; it < {codegen.NEWTON_ITERATIONS}; ++it) {{
    T r[NUK], J[NUK][NUK];
    int finite = 1;
{residuals}
    for (i = 0; i < NUK; ++i) {{
      finite = finite && isfinite(r[i]);
      for (j = 0; j < NUK; ++j) finite = finite && isfinite(J[i][j]);
    }}
    if (!finite) return 0;
    if (!(solve_newton(J, r) >= {lit(1e-14)})) return 0;
{update}
    if ({step} <= {tol} * ({lit(1.0)} + {scale})) {{
      for (i = 0; i < NX; ++i) if (!isfinite(s[i])) return 0;
      return 1;
    }}
  }}
  return 0;
}}
"""


def _unsupported(items, printer) -> List[str]:
    """The functions of `items` that `printer` cannot print."""
    bad = set()
    for _, expr in items:
        for f in sp.sympify(expr).atoms(sp.Function, sp.core.function.AppliedUndef):
            try:
                printer.doprint(f)
            except sp.printing.codeprinter.PrintMethodNotImplementedError:
                bad.add(f.func.__name__)
    return sorted(bad)


def _model_c(plant, lit: _Lit, printer: _C99Printer) -> _ModelC:
    from .models import ThreeMassChain

    if isinstance(plant, ThreeMassChain):
        return _three_mass_chain(plant, lit)
    if isinstance(plant, codegen.CompiledModel):
        return _generated(plant, lit, printer)
    raise TypeError(f"export_c: the controller's plant must be pi_robust.ThreeMassChain or a compiled model "
                    f"(ControlAffineSystem(...).compile()), got {type(plant).__name__}")


# ---- the float32 figure -----------------------------------------------------------------------


def float32_observer_error(controller, sample_time: float, *, samples_per_period: int = 200,
                           periods: int = 5) -> List[dict]:
    """What float32 does to each observer's discrete update at `sample_time`, measured: every
    observer of the bank (its Phi, g_v, g_y and, in the current form, its correction M) is run in
    float32 and in double on the same chain signal, y = sin(omega t) with its r-th derivative as
    the input w (omega = 2 pi / (samples_per_period Ts)), from rest at y, for `periods` periods;
    ``error`` is the largest float32 deviation of an estimate (y^, y^', ..., d^) divided by the
    amplitude omega^j of the derivative it estimates. The figure ``export_c(precision="float")``
    compares with :data:`FLOAT32_TOLERANCE`.

    Returns one dict per observer (output chains, then extra velocity observers): ``observer``
    (index), ``name``, ``form``, ``error``, and the largest magnitudes ``max_phi``, ``max_gy``
    and ``max_correction`` (None in the ZOH form) of its update.
    """
    from .controller import require_controller

    require_controller(controller)
    ts = real(sample_time, "sample_time", positive=True)
    samples_per_period = integer(samples_per_period, "samples_per_period", minimum=4)
    periods = integer(periods, "periods", minimum=1)
    phi, gv, gy = controller.discretization(ts)
    corr = controller.correction(ts)
    core = controller._core_type
    plant = controller.plant
    names = list(plant.output_names) + [f"velocity {plant.state_names[plant.n_states // 2 + c]}"
                                        for c in plant.extra_coordinates]
    omega = 2.0 * np.pi / (samples_per_period * ts)
    n_steps = samples_per_period * periods
    out = []
    for k, (off, dim, order) in enumerate(zip(core.observer_offsets, core.observer_dims, core.observer_orders)):
        sl = slice(off, off + dim)
        blocks = {np.float64: None, np.float32: None}
        for dtype in blocks:
            ph, v_g, y_g = (np.asarray(a, dtype=dtype) for a in (phi[sl, sl], gv[sl], gy[sl]))
            m = None if corr is None else np.asarray(corr[sl], dtype=dtype)
            z = np.zeros(dim, dtype=dtype)  # at rest at y(0) = 0
            hist = np.empty((n_steps, dim))
            for n in range(n_steps):
                t = n * ts
                y = dtype(np.sin(omega * t))
                w = dtype(omega**order * np.sin(omega * t + order * np.pi / 2))
                if m is not None:
                    z = z + m * (y - z[0])
                hist[n] = z
                z = ph @ z + v_g * w + y_g * y
            blocks[dtype] = hist
        scale = omega ** np.minimum(np.arange(dim), order)
        err = float(np.max(np.abs(blocks[np.float32] - blocks[np.float64]).max(axis=0) / scale))
        out.append({"observer": k, "name": names[k] if k < len(names) else str(k), "form": controller.observer_form,
                    "error": err, "max_phi": float(np.abs(phi[sl, sl]).max()), "max_gy": float(np.abs(gy[sl]).max()),
                    "max_correction": None if corr is None else float(np.abs(corr[sl]).max())})
    return out


# ---- the export -------------------------------------------------------------------------------


def export_c(controller, directory, sample_time, *, precision: str = "double", prefix: str = "pi_ctrl"):
    """Write `controller`'s sampled step at `sample_time` as C99: ``<prefix>.h`` and
    ``<prefix>.c`` in `directory` (see the module docstring). Returns the two paths.

    Raises
    ------
    TypeError, ValueError
        A bad `sample_time` (not a finite number > 0), `precision` (not "double" or "float"),
        `prefix` (not a C identifier), a `directory` that is not a writable directory, a model
        whose expressions use a function C99 lacks.

    Warns
    -----
    RuntimeWarning
        In float, an observer that loses more than FLOAT32_TOLERANCE to float32 rounding; a design
        whose reference is a signal (a reference_shaper, a Step or Sine command), which the
        exported step, like the C++ step, does not generate: the firmware writes ``s->reference``;
        a sample time at which the sampled loop is unstable on the design's model
        (:func:`pi_robust.analysis.sampled_loop_stability`; the files are written all the same).
    """
    from .controller import require_controller

    require_controller(controller)
    ts = real(sample_time, "sample_time", positive=True)
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
    prefix = _check_name(prefix)
    directory = Path(path_like(directory, "directory"))
    if not directory.is_dir():
        raise ValueError(f"directory must be an existing directory, got {str(directory)!r}"
                         + (" (a file)" if directory.exists() else " (it does not exist)"))
    if not os.access(directory, os.W_OK | os.X_OK):
        raise ValueError(f"directory {str(directory)!r} is not writable")

    single = precision == "float"
    lit = _Lit(single)
    printer = _C99Printer(single)
    model = _model_c(controller.plant, lit, printer)
    _warn_reference_signals(controller)
    if single:
        _warn_float32(controller, ts)
    _warn_unstable(controller, ts, "export_c")
    header, source = _render(controller, ts, model, lit, prefix, single)
    h_path, c_path = directory / f"{prefix}.h", directory / f"{prefix}.c"
    write_atomic(h_path, lambda fh: fh.write(header), binary=False)
    write_atomic(c_path, lambda fh: fh.write(source), binary=False)
    return h_path, c_path


def export_design(controller, path, sample_time, *, monitor=None):
    """Write `controller`'s design at `sample_time` as the text file that C++'s
    ``pi_robust::load_controller`` reads (:meth:`pi_robust.IoLinearizingController.export_design`
    says what it holds and raises), atomically. Returns the path. Warns (RuntimeWarning) at a
    sample time where the sampled loop is unstable on the design's model, as :func:`export_c`."""
    from .controller import SampledStep, design_checksum_line, design_line, monitor_lines, require_controller

    require_controller(controller)
    ts = real(sample_time, "sample_time", positive=True)
    phi, gv, gy = controller.discretization(ts)
    plant = controller.plant
    line = design_line
    settings = None if monitor is None else monitoring.resolve(monitor, controller, ts)
    extension = []
    if controller._extension_layout("export_design")[0]:
        extension = SampledStep(controller, ts).design_lines()
    version = 6 if settings is not None and settings.has_baseline else 5 if extension else \
        4 if settings is not None and settings.has_notch else 3
    lines = [f"pi_robust-design {version}", f"model {_model_name(plant)}", f"observer {controller.observer}",
             f"sample_time {ts!r}", line("parameters", list(plant.parameters.values())),
             line("observer_gains", np.concatenate(controller.observer_gains)),
             line("feedback_gains", np.concatenate(controller.feedback_gains)), line("reference", controller.reference),
             f"observer_form {controller.observer_form}",
             line("phi", phi), line("gv", gv), line("gy", gy), line("min_rcond", [controller.min_rcond])]
    if controller.observer_form == "current":
        lines.append(line("correction", controller.correction(ts)))
    limits = controller.input_limits
    if limits is not None:
        lines += [line("u_min", limits[:, 0]), line("u_max", limits[:, 1])]
    if settings is not None:
        lines += monitor_lines(settings)
    lines += extension
    lines.insert(1, design_checksum_line(lines[1:]))
    _warn_unstable(controller, ts, "export_design")
    return write_atomic(path, lambda fh: fh.write("\n".join(lines) + "\n"), binary=False)


def _model_name(plant) -> str:
    """The model's name, as a design file's `model` line and the C++ model's `model_name` give it:
    the sympy model's for a compiled one, the class's for the built-in."""
    return getattr(getattr(plant, "system", None), "name", type(plant).__name__)


def _warn_unstable(controller, ts: float, where: str) -> None:
    """An export at a sample time where the sampled loop is unstable on the design's model is
    written, and said: the controller it holds would not hold the plant. A design the analysis
    does not cover (sampled_loop_stability raises: Luenberger observers in the current form,
    zero dynamics the controller integrates, no regular equilibrium beside extra velocity
    observers) is written without the check, as controller.report would not give one either."""
    try:
        lin, linear_part = sampled_loop_stability(controller, ts)
    except ValueError:
        return
    if lin.stable:
        return
    what = ("the design's linear part (the loop has no equilibrium to linearize about)" if linear_part
            else "the sampled loop on the design's model, linearized at its equilibrium,")
    warnings.warn(
        f"{where}: at sample_time = {ts!r} s {what} is unstable (spectral radius {lin.spectral_radius:.6g} > 1): "
        f"the exported controller would not hold the plant. Written all the same; "
        f"controller.report(sample_time=...) states the largest stable sample time",
        RuntimeWarning, stacklevel=3)


def _warn_reference_signals(controller) -> None:
    """A design whose reference is a signal (a reference_shaper, a Step or Sine command) exports
    the step alone, as the C++ ``step`` is: the signal is the loop's, not the controller's."""
    if controller.reference_signals() is None:
        return
    what = (f"reference_shaper={controller.reference_shaper:g} rad/s" if controller.reference_shaper is not None
            else "a reference signal")
    warnings.warn(
        f"export_c: the design's reference is {what}, which the exported step does not generate (as the C++ "
        f"step does not: the loop feeds it); the step tracks s->reference, which starts at the constant "
        f"{tuple(float(r) for r in controller.reference)}: write the reference state (per output y_ref and its "
        f"derivatives up to r_i) before each step, as set_reference_state does in C++",
        RuntimeWarning, stacklevel=3)


def _warn_float32(controller, ts: float) -> None:
    for entry in float32_observer_error(controller, ts):
        if entry["error"] > FLOAT32_TOLERANCE:
            warnings.warn(
                f"export_c(precision='float'): observer {entry['observer']} ({entry['name']}, {entry['form']} form) "
                f"loses {entry['error']:.3g} of its estimates' scale to float32 rounding (float32_observer_error; "
                f"largest |Phi| {entry['max_phi']:.3g}, |g_y| {entry['max_gy']:.3g}; tolerance "
                f"{FLOAT32_TOLERANCE:g}): use observer_form='current' or precision='double'",
                RuntimeWarning, stacklevel=3)


def _render(controller, ts: float, mc: _ModelC, lit: _Lit, prefix: str, single: bool) -> Tuple[str, str]:
    core = controller._core_type
    orders = list(core.observer_orders)
    offsets = list(core.observer_offsets)
    dims = list(core.observer_dims)
    coords = list(core.observer_coordinates)
    ref_off = list(core.reference_offsets)
    integral = bool(core.integral)
    assert orders == _chain_orders(mc), (orders, _chain_orders(mc))
    nb, nzd = core.NB, core.NZD
    nz = nb + nzd
    ny, nu, nx, nm, ne = mc.ny, mc.nu, mc.nx, mc.nm, mc.ne
    no = ny + ne
    nk = sum(mc.relative_degree)
    nr = nk + ny
    nc = sum(orders)
    phi, gv, gy = controller.discretization(ts)
    corr = controller.correction(ts)
    K = np.concatenate(controller.feedback_gains)
    ref = np.zeros(nr)
    for i in range(ny):
        ref[ref_off[i]] = controller.reference[i]
    limits = controller.input_limits
    P = prefix
    U = prefix.upper()
    real_type = "float" if single else "double"
    fabs = "fabsf" if single else "fabs"
    zero = lit(0.0)

    statics = [mc.statics]
    statics.append(f"static const T K_[{nk}] = {{{lit.array(K, 6)}}};  /* feedback gains, K_i stacked */")
    for k in range(no):
        o, n = offsets[k], dims[k]
        statics.append(f"static const T phi{k}_[{n}][{n}] = {{\n    "
                       + ",\n    ".join("{" + lit.array(phi[o + i, o:o + n], n) + "}" for i in range(n)) + "};")
        statics.append(f"static const T gv{k}_[{n}] = {{{lit.array(gv[o:o + n], n)}}};")
        if np.any(gy[o:o + n] != 0):
            statics.append(f"static const T gy{k}_[{n}] = {{{lit.array(gy[o:o + n], n)}}};")
        if corr is not None:
            statics.append(f"static const T m{k}_[{n}] = {{{lit.array(corr[o:o + n], n)}}};  /* correction */")
    statics.append(f"static const T min_rcond_ = {lit(controller.min_rcond)};")

    # chain estimates and the law
    chain_off = np.concatenate([[0], np.cumsum(orders)[:-1]]).astype(int)
    chains = []
    for k in range(no):
        chains.append(f"  chains[{chain_off[k]}] = y[{coords[k]}];")
        chains += [f"  chains[{chain_off[k] + j}] = z[{offsets[k] + j}];" for j in range(1, orders[k])]
    feedback = []
    koff = 0
    for i in range(ny):
        o, r, roff = offsets[i], orders[i], ref_off[i]
        feedback.append(f"  {{ /* output {i} */")
        feedback.append(f"    T acc = K_[{koff}] * (y[{coords[i]}] - ref[{roff}]);")
        feedback += [f"    acc += K_[{koff + j}] * (z[{o + j}] - ref[{roff + j}]);" for j in range(1, r)]
        if integral:
            feedback.append(f"    acc += z[{o + r}];")
        feedback.append(f"    v[{i}] = ref[{roff + r}] - acc;")
        feedback.append("  }")
        koff += r
    solve = _solve_code(ny, lit, fabs)
    clip = []
    if limits is not None:
        for j in range(nu):
            lo, hi = float(limits[j, 0]), float(limits[j, 1])
            if np.isfinite(lo):
                clip.append(f"  if (u[{j}] < {lit(lo)}) u[{j}] = {lit(lo)};")
            if np.isfinite(hi):
                clip.append(f"  if (u[{j}] > {lit(hi)}) u[{j}] = {lit(hi)};")
    if clip:
        clip = (["  for (j = 0; j < NU; ++j) unclipped[j] = u[j];"] + clip
                + ["  for (j = 0; j < NU; ++j) if (u[j] != unclipped[j]) status |= " + U + "_SATURATED;"])
    extra = []
    if ne:
        extra.append("  {")
        extra.append("    T acc[NQ];")
        for q in range(mc.nq):
            extra.append(f"    acc[{q}] = a[{q}] + (" + " + ".join(f"G[{q}][{j}] * u[{j}]" for j in range(nu)) + ");")
        extra += [f"    w[{ny + j}] = acc[{coords[ny + j]}];" for j in range(ne)]
        extra.append("  }")
    update = []
    for k in range(no):
        o, n = offsets[k], dims[k]
        gy_term = f" + gy{k}_[i] * y_used[{coords[k]}]" if np.any(gy[o:o + n] != 0) else ""
        update += [f"  for (i = 0; i < {n}; ++i) {{ /* observer {k} */",
                   f"    T acc = gv{k}_[i] * w[{k}]{gy_term};",
                   f"    for (j = 0; j < {n}; ++j) acc += phi{k}_[i][j] * z[{o} + j];",
                   f"    next[{o} + i] = acc;",
                   "  }"]
    correction = []
    if corr is not None:
        for k in range(no):
            o, n = offsets[k], dims[k]
            correction += [f"  {{ /* observer {k}: z_k|k = z_k|k-1 + M (y_k - z_0) */",
                           f"    const T e = y_used[{coords[k]}] - s->z[{o}];",
                           f"    for (i = 0; i < {n}; ++i) s->z[{o} + i] += m{k}_[i] * e;",
                           "  }"]
    reset_z = [f"  s->z[{offsets[k]}] = y[{coords[k]}];" for k in range(no)]
    reset_z += [f"  s->z[{nb + j}] = {lit(v)};  /* nominal zero-dynamics coordinate */"
                for j, v in enumerate(mc.nominal_zero)]
    zero_dynamics_fn, zero_update = "", []
    if nzd:
        h = lit(ts)
        half, sixth, two = lit(0.5), lit(6.0), lit(2.0)
        zero_dynamics_fn = f"""
/* The nominal rate [f(x) + g(x) u] of the zero-dynamics coordinates. */
static void zero_dynamics_rate(const T x[NX], const T u[NU], T dzeta[NZD]) {{
    (void)u;
{mc.zero_rate_body}
}}

/* One RK4 stage of the zero dynamics: x^ reconstructed from the chains of sample k and the
 * stage's zeta (where that fails, the evaluation's x^), then the rate at it. */
static void zero_dynamics_stage(const T y[NM], const T chains[NC], const T zeta[NZD], const T x_ev[NX],
                                T x[NX], const T u[NU], T dzeta[NZD]) {{
  int i;
  if (!reconstruct(y, chains, zeta, x)) for (i = 0; i < NX; ++i) x[i] = x_ev[i];
  zero_dynamics_rate(x, u, dzeta);
}}
"""
        zd_chains = []
        for k in range(no):
            zd_chains.append(f"    chains[{chain_off[k]}] = y_used[{coords[k]}];")
            zd_chains += [f"    chains[{chain_off[k] + j}] = s->z[{offsets[k] + j}];" for j in range(1, orders[k])]
        zero_update = [
            "  { /* the zero-dynamics coordinates: one RK4 step over Ts, u held, x^ at every stage */",
            "    T chains[NC], x[NX], zeta0[NZD], arg[NZD], k1[NZD], k2[NZD], k3[NZD], k4[NZD];",
            f"    const T h = {h};",
            *zd_chains,
            "    for (i = 0; i < NX; ++i) x[i] = s->x_hat[i];",
            "    for (j = 0; j < NZD; ++j) zeta0[j] = s->z[NB + j];",
            "    zero_dynamics_stage(y_used, chains, zeta0, s->x_hat, x, s->u, k1);",
            f"    for (j = 0; j < NZD; ++j) arg[j] = zeta0[j] + {half} * h * k1[j];",
            "    zero_dynamics_stage(y_used, chains, arg, s->x_hat, x, s->u, k2);",
            f"    for (j = 0; j < NZD; ++j) arg[j] = zeta0[j] + {half} * h * k2[j];",
            "    zero_dynamics_stage(y_used, chains, arg, s->x_hat, x, s->u, k3);",
            "    for (j = 0; j < NZD; ++j) arg[j] = zeta0[j] + h * k3[j];",
            "    zero_dynamics_stage(y_used, chains, arg, s->x_hat, x, s->u, k4);",
            f"    for (j = 0; j < NZD; ++j) next[NB + j] = zeta0[j] + (h / {sixth}) * (k1[j] + {two} * (k2[j] + k3[j]) + k4[j]);",
            "  }"]
    if mc.operating_point is not None:
        init_xhat = [f"  s->x_hat[{i}] = {lit(v)};" for i, v in enumerate(mc.operating_point)]
    else:
        init_xhat = [f"  for (i = 0; i < NX; ++i) s->x_hat[i] = {zero};"]
    reference_init = [f"  s->reference[{i}] = {lit(v)};" for i, v in enumerate(ref)]
    desc = (f"model {_model_name(controller.plant)}, {controller.observer} observers ({controller.observer_form} form), "
            f"sample time {ts!r} s, {real_type}")
    guard = f"{U}_H"
    math_note = "@MATH@"  # filled in from the source below
    side_field = (f"\n  {P}_real side[{mc.nsf}];          /* det Gamma's singular factors at the last input */"
                  if mc.nsf else "")
    header = f"""/* Generated by pi_robust.export_c: the sampled IO-linearizing controller,
 * {desc}.
 * C99, no heap, no recursion; mirrors pi_robust::IoLinearizingController::step (C++).
 * <math.h> functions it calls besides isfinite: {math_note}. Do not edit; export again. */
#ifndef {guard}
#define {guard}

#ifdef __cplusplus
extern "C" {{
#endif

typedef {real_type} {P}_real;

#define {U}_NM {nm}  /* measurements y[] ({", ".join(controller.plant.measurement_names)}) */
#define {U}_NU {nu}  /* inputs u[] ({", ".join(controller.plant.input_names)}) */
#define {U}_NX {nx}  /* reconstructed state x_hat[] */
#define {U}_NZ {nz}  /* observer states z[] */
#define {U}_NR {nr}  /* reference state: per output y_ref, y_ref', ..., y_ref^(r_i) */
#define {U}_NO {no}  /* observers (output chains, then extra velocity observers) */
#define {U}_SAMPLE_TIME {ts!r}  /* [s]: call {P}_step at this period */
#define {U}_EXPORT_ID @STAMP@  /* the export this header belongs to ({P}.c checks it) */

/* Status bits {P}_step returns (pi_robust::ControlStatus; 0 = nominal). */
""" + "\n".join(f"#define {U}_{name} {value}u" for name, value in _STATUS) + f"""

typedef struct {{
  {P}_real z[{U}_NZ];          /* observer states, stacked like the C++ bank */
  {P}_real x_hat[{U}_NX];      /* the last reconstructed state (the next warm start) */
  {P}_real u[{U}_NU];          /* the last input (held where the law cannot give one) */
  {P}_real w[{U}_NO];          /* the last observer inputs */
  {P}_real held_y[{U}_NM];     /* the last measurement used (a missing one is held) */
  {P}_real reference[{U}_NR];  /* the reference state; write it before a step to track */
  unsigned status;               /* the last status bits */
  long consecutive_missing;      /* samples in a row with a missing measurement, at most 2^31 - 1 */{side_field}
}} {P}_state;

/* The controller as constructed: z = 0, u = 0, the design's constant reference. */
void {P}_init({P}_state* s);
/* Observers at rest at the measurements y (y^ = y, derivatives and disturbances 0), u = 0. */
void {P}_reset({P}_state* s, const {P}_real y[{U}_NM]);
/* One sample: u (NU entries, to hold until the next sample) from y (NM entries; NaN/inf for
 * a missing sample); then the observers advance. Returns the status bits. */
unsigned {P}_step({P}_state* s, const {P}_real y[{U}_NM], {P}_real u[{U}_NU]);
@PLANT@
#ifdef __cplusplus
}}
#endif

#endif /* {guard} */
"""
    law_locals = ["  T v[NY], alpha[NY], gamma[NY][NU], chains[NC];"]
    nsf = mc.nsf
    singular_fn = side_init = crossed_test = side_keep = ""
    if nsf:
        law_locals.append("  T sf[NSF];")
        law_locals.append("  int crossed = 0;")
        singular_fn = f"""/* The factors of det Gamma that can vanish ({", ".join(str(e) for e in controller.plant.system.singular_factors)}) at x. */
static void singular_factors(const T x[NX], T s[NSF]) {{
{mc.singular_body}
}}

"""
        side_init = "\n  for (i = 0; i < NSF; ++i) s->side[i] = " + zero + ";"
        crossed_test = ("\n  /* a singular surface stepped over: a factor with another sign than at the last input */"
                        "\n  singular_factors(s->x_hat, sf);"
                        "\n  for (i = 0; i < NSF; ++i) crossed = crossed || sf[i] * s->side[i] < " + zero + ";")
        side_keep = "\n    else for (i = 0; i < NSF; ++i) s->side[i] = sf[i];"
    if ne:
        law_locals.append("  T a[NQ], G[NQ][NU];")
    source = f"""/* Generated by pi_robust.export_c: {desc}.
 * Mirrors pi_robust::IoLinearizingController<Model, {"PiObservers" if integral else "LuenbergerObservers"}>::step. */
#include "{P}.h"

#include <math.h>

#if {U}_EXPORT_ID != @STAMP@
#error "{P}.h and {P}.c come from different exports: export them again"
#endif

typedef {P}_real T;
#define NX {nx}
#define NU {nu}
#define NY {ny}
#define NM {nm}
#define NO {no}
#define NZ {nz}
#define NB {nb}  /* the observer bank: z[0 .. NB-1]; then the NZD zero-dynamics coordinates */
#define NZD {nzd}
#define NC {nc}
#define NR {nr}{f"{chr(10)}#define NSF {nsf}" if nsf else ""}
{f"#define NQ {mc.nq}" if ne else ""}

{chr(10).join(statics)}

{mc.functions}
/* x^ = Phi^-1(chains, measured states, zero-dynamics coordinates zeta); x_hat holds the warm
 * start. 0 where it cannot (x_hat then untouched). */
static int reconstruct(const T y[NM], const T chains[NC], const T* zeta, T x_hat[NX]) {{
{mc.reconstruct_body}
}}
{zero_dynamics_fn}
/* alpha, Gamma{" and the accelerations' drift a and input matrix G" if ne else ""} at x. */
static void linearization(const T x[NX], T alpha[NY], T gamma[NY][NU]{", T a[NQ], T G[NQ][NU]" if ne else ""}) {{
{mc.linearization_body}
}}

{singular_fn}/* Solves gamma u = b in place (b becomes u); returns the pivot ratio (detail::solve_partial_pivot). */
static T solve(T gamma[NY][NU], T b[NY]) {{
{solve}
}}

/* The law (IoLinearizingController::law) for y, z and the reference state. */
static unsigned law({P}_state* s, const T y[NM], const T z[NZ], const T ref[NR]) {{
{chr(10).join(law_locals)}
  T u[NU], x_hat[NX]{", unclipped[NU]" if clip else ""};
  T* w = s->w;
  unsigned status = 0u;
  int reconstructed, i, j;
{chr(10).join(chains)}
  for (i = 0; i < NX; ++i) x_hat[i] = s->x_hat[i];
  reconstructed = reconstruct(y, chains, z + NB, x_hat);
  if (reconstructed) for (i = 0; i < NX; ++i) s->x_hat[i] = x_hat[i];
{chr(10).join(feedback)}
  linearization(s->x_hat, alpha, gamma{", a, G" if ne else ""});
  for (i = 0; i < NU; ++i) u[i] = v[i] - alpha[i];{crossed_test}
  if (!reconstructed) {{
    status |= {U}_RECONSTRUCTION_FAILED;
    for (i = 0; i < NU; ++i) u[i] = s->u[i];
  }} else if ({"crossed || " if nsf else ""}!(solve(gamma, u) >= min_rcond_)) {{
    status |= {U}_SINGULAR_DECOUPLING;
    for (i = 0; i < NU; ++i) u[i] = s->u[i];
  }} else {{
    int finite = 1;
    for (i = 0; i < NU; ++i) finite = finite && isfinite(u[i]);
    if (!finite) {{
      status |= {U}_NON_FINITE_INPUT;
      for (i = 0; i < NU; ++i) u[i] = s->u[i];
    }}{side_keep}
  }}
{chr(10).join(clip)}
  if (status == 0u) {{
    for (i = 0; i < NY; ++i) w[i] = v[i];
  }} else {{ /* drive the observers with what really acts on the chains */
    for (i = 0; i < NY; ++i) {{
      T acc = {zero};
      for (j = 0; j < NU; ++j) acc += gamma[i][j] * u[j];
      w[i] = acc + alpha[i];
    }}
  }}
{chr(10).join(extra)}
  for (j = 0; j < NU; ++j) s->u[j] = u[j];
  return status;
}}

void {P}_init({P}_state* s) {{
  int i;
  for (i = 0; i < NZ; ++i) s->z[i] = {zero};
  for (i = 0; i < NU; ++i) s->u[i] = {zero};
  for (i = 0; i < NO; ++i) s->w[i] = {zero};
  for (i = 0; i < NM; ++i) s->held_y[i] = {zero};
{chr(10).join(init_xhat)}
{chr(10).join(reference_init)}{side_init}
  s->status = 0u;
  s->consecutive_missing = 0;
}}

void {P}_reset({P}_state* s, const T y[NM]) {{
  int i;
  for (i = 0; i < NZ; ++i) s->z[i] = {zero};
{chr(10).join(reset_z)}
  for (i = 0; i < NU; ++i) s->u[i] = {zero};
  for (i = 0; i < NO; ++i) s->w[i] = {zero};
  for (i = 0; i < NM; ++i) s->held_y[i] = y[i];
{chr(10).join(init_xhat)}{side_init}
  s->status = 0u;
  s->consecutive_missing = 0;
}}

unsigned {P}_step({P}_state* s, const T y[NM], T u[NU]) {{
  T y_used[NM], next[NZ];
  int missing = 0, i, j;
  unsigned status;
  for (j = 0; j < NM; ++j) y_used[j] = y[j];
""" + "\n".join(f"  if (!isfinite(y[{coords[k]}])) {{ y_used[{coords[k]}] = s->z[{offsets[k]}]; missing = 1; }}"
                for k in range(no)) + f"""
  for (j = 0; j < NM; ++j)
    if (!isfinite(y_used[j])) {{ y_used[j] = s->held_y[j]; missing = 1; }}
  for (j = 0; j < NM; ++j) s->held_y[j] = y_used[j];
{chr(10).join(correction)}
  status = law(s, y_used, s->z, s->reference);
  if (missing) status |= {U}_MEASUREMENT_MISSING;
  if (!missing) s->consecutive_missing = 0;
  else if (s->consecutive_missing < 2147483647L) ++s->consecutive_missing;  /* 2^31 - 1: the least LONG_MAX */
  {{
    const T* z = s->z;
    const T* w = s->w;
{_indent(chr(10).join(update), "  ")}
  }}
{chr(10).join(zero_update)}
  for (i = 0; i < NZ; ++i) s->z[i] = next[i];
  for (j = 0; j < NU; ++j) u[j] = s->u[j];
  s->status = status;
  return status;
}}
"""
    plant_header, plant_source = _plant_step_code(controller, ts, lit, P, U)
    header = header.replace("@PLANT@\n", plant_header + "\n")
    source += plant_source
    known = set(_MATH_FUNCTIONS)
    used = sorted({f for f in _CALL.findall(source) if f in known})
    header = header.replace("@MATH@", ", ".join(used) if used else "none")
    # the pair's stamp: each file is written atomically, the .c refuses a header of another export
    stamp = "0x" + hashlib.sha256((header + source).encode()).hexdigest()[:8].upper() + "UL"
    header = header.replace("@STAMP@", stamp)
    source = source.replace("@STAMP@", stamp)
    return header, source


def _plant_step_code(controller, ts: float, lit: _Lit, P: str, U: str) -> Tuple[str, str]:
    """The plant's side of a dynamic extension (SampledStep's integrators and measurement
    assembly, the same matrices and positions), as header and source text; empty for a plant
    with no extension integrators."""
    from .controller import SampledStep

    system = getattr(controller.plant, "system", None)
    if system is None or not system.extension_integrators:
        return "", ""
    step = SampledStep(controller, ts)
    rows, xi_rows = step._plant_rows, step._positions
    np_, nxi = rows.size, xi_rows.size
    plant = controller.plant
    xi_names = [plant.measurement_names[i] for i in xi_rows]

    def matrix(name, m):
        return (f"static const T {name}[{m.shape[0]}][{m.shape[1]}] = {{\n    "
                + ",\n    ".join("{" + lit.array(row, m.shape[1]) + "}" for row in m) + "};")

    header = f"""
/* The plant's side of the dynamic extension (pi_robust.SampledStep): the integrators
 * ({", ".join(xi_names)}) run here, so {P}_plant_step takes the plant's measurements and returns
 * the plant's inputs; a delayed input is its integrator's mean over the sample. */
#define {U}_NP {np_}  /* the plant's measurements ({", ".join(step.measurement_names)}) */
#define {U}_NXI {nxi}  /* the extension's integrators ({", ".join(xi_names)}) */
typedef struct {{
  {P}_state controller;        /* the extended system's controller */
  {P}_real xi[{U}_NXI];          /* the integrators */
}} {P}_plant_state;

/* {P}_init of the controller; the integrators at the operating point's values. */
void {P}_plant_init({P}_plant_state* s);
/* {P}_reset of the controller at the measurements y (NP entries) with the integrators at the
 * operating point's values. */
void {P}_plant_reset({P}_plant_state* s, const {P}_real y[{U}_NP]);
/* One sample: the plant's inputs u (NU entries: {", ".join(step.input_names)}) from its
 * measurements y (NP entries; NaN/inf for a missing sample); the integrators advance exactly
 * for the extended input held over the sample. Returns {P}_step's status bits. */
unsigned {P}_plant_step({P}_plant_state* s, const {P}_real y[{U}_NP], {P}_real u[{U}_NU]);
"""
    source = f"""
/* ---- the plant's side of the dynamic extension (pi_robust.SampledStep) ---- */
#define NP {np_}
#define NXI {nxi}
{matrix("xi_a_", step.A)}
{matrix("xi_b_", step.B)}
{matrix("xi_c_", step.C)}
{matrix("xi_d_", step.D)}
static const T xi0_[NXI] = {{{lit.array(step.integrator_state, nxi)}}};
static const int plant_row_[NP] = {{{", ".join(str(int(i)) for i in rows)}}};  /* y[i] -> measurement */
static const int xi_row_[NXI] = {{{", ".join(str(int(i)) for i in xi_rows)}}};  /* xi[i] -> measurement */

static void plant_measurement(const {P}_plant_state* s, const T y[NP], T ym[NM]) {{
  int i;
  for (i = 0; i < NP; ++i) ym[plant_row_[i]] = y[i];
  for (i = 0; i < NXI; ++i) ym[xi_row_[i]] = s->xi[i];
}}

void {P}_plant_init({P}_plant_state* s) {{
  int i;
  {P}_init(&s->controller);
  for (i = 0; i < NXI; ++i) s->xi[i] = xi0_[i];
}}

void {P}_plant_reset({P}_plant_state* s, const T y[NP]) {{
  T ym[NM];
  int i;
  for (i = 0; i < NXI; ++i) s->xi[i] = xi0_[i];
  plant_measurement(s, y, ym);
  {P}_reset(&s->controller, ym);
}}

unsigned {P}_plant_step({P}_plant_state* s, const T y[NP], T u[NU]) {{
  T ym[NM], v[NU], next[NXI];
  int i, j;
  unsigned status;
  plant_measurement(s, y, ym);
  status = {P}_step(&s->controller, ym, v);
  for (i = 0; i < NU; ++i) {{
    T acc = {lit(0.0)};
    for (j = 0; j < NXI; ++j) acc += xi_c_[i][j] * s->xi[j];
    for (j = 0; j < NU; ++j) acc += xi_d_[i][j] * v[j];
    u[i] = acc;
  }}
  for (i = 0; i < NXI; ++i) {{
    T acc = {lit(0.0)};
    for (j = 0; j < NXI; ++j) acc += xi_a_[i][j] * s->xi[j];
    for (j = 0; j < NU; ++j) acc += xi_b_[i][j] * v[j];
    next[i] = acc;
  }}
  for (i = 0; i < NXI; ++i) s->xi[i] = next[i];
  return status;
}}
"""
    return header, source


def _indent(code: str, by: str) -> str:
    return "\n".join(by + line if line else line for line in code.split("\n"))


def _solve_code(n: int, lit: _Lit, fabs: str, size: str = "NY") -> str:
    """detail::solve_partial_pivot<N> as C: N = 1 one division, N = 2 the adjugate, N > 2 Gaussian
    elimination with partial pivoting (the same operations)."""
    one, zero = lit(1.0), lit(0.0)
    huge = "HUGE_VALF" if lit.single else "HUGE_VAL"
    if n == 1:
        return f"""  const T p = {fabs}(gamma[0][0]);
  b[0] = b[0] * ({one} / gamma[0][0]);
  return p == {zero} ? {zero} : {one};"""
    if n == 2:
        return f"""  const T a00 = gamma[0][0], a01 = gamma[0][1], a10 = gamma[1][0], a11 = gamma[1][1];
  const T f00 = {fabs}(a00), f10 = {fabs}(a10);
  const T p0 = f00 < f10 ? f10 : f00;  /* std::max */
  const T det = a00 * a11 - a01 * a10;
  const T p1 = {fabs}(det) / p0;
  const T inv = {one} / det;
  const T b0 = b[0], b1 = b[1];
  b[0] = (a11 * b0 - a01 * b1) * inv;
  b[1] = (a00 * b1 - a10 * b0) * inv;
  if (p0 == {zero} || det == {zero}) return {zero};
  return (p1 < p0 ? p1 : p0) / (p0 < p1 ? p1 : p0);  /* std::min / std::max */"""
    return f"""  T a[{size}][{size} + 1], inv[{size}];
  int row[{size}], i, j, k;
  T lo = {huge}, hi = {zero};
  for (i = 0; i < {size}; ++i) {{
    row[i] = i;
    for (j = 0; j < {size}; ++j) a[i][j] = gamma[i][j];
    a[i][{size}] = b[i];
  }}
  for (k = 0; k < {size}; ++k) {{
    int p = k, t;
    T best = {fabs}(a[row[k]][k]);
    const T* pivot;
    for (i = k + 1; i < {size}; ++i) {{
      const T v = {fabs}(a[row[i]][k]);
      if (v > best) {{ best = v; p = i; }}
    }}
    t = row[k]; row[k] = row[p]; row[p] = t;
    if (best == {zero}) return {zero};
    lo = best < lo ? best : lo;  /* std::min */
    hi = hi < best ? best : hi;  /* std::max */
    pivot = a[row[k]];
    inv[k] = {one} / pivot[k];
    for (i = k + 1; i < {size}; ++i) {{
      T* r = a[row[i]];
      const T l = r[k] * inv[k];
      for (j = k + 1; j <= {size}; ++j) r[j] -= l * pivot[j];
    }}
  }}
  for (k = {size} - 1; k >= 0; --k) {{
    const T* r = a[row[k]];
    T acc = r[{size}];
    for (j = k + 1; j < {size}; ++j) acc -= r[j] * b[j];
    b[k] = acc * inv[k];
  }}
  return lo / hi;"""
