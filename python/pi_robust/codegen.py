"""From sympy to the fast loop: generate a fixed-size C++ model header from an analysed
:class:`~pi_robust.symbolic.ControlAffineSystem`, build it into a small library against the
package's installed headers, and load it as a model the controller and ``simulate`` accept.

The generated header (``<name>.hpp``) has the same interface as the built-in
``pi_robust::ThreeMassChain`` and depends only on Eigen and the pi_robust headers: a C++ user can
drop it into their own controller (``IoLinearizingController<pi_robust::generated::Name>``).
Builds are cached by a hash of everything that goes into them (code, compiler, flags, Python ABI)
under ``$PI_ROBUST_CACHE_DIR`` or ``~/.cache/pi_robust``; the second build of the same model
costs nothing. A model's library comes in parts (:data:`PARTS`): what `simulate` needs, built
by :func:`compile_system`, the rest of its controller's (``step()``, the fault monitor, the open
loop), built the first time it is needed, and per observer kind the batch, built when
`simulate_batch` first runs that kind. The parts are plain C++ (the model, the controllers and the loops behind
the interface of ``pi_robust_bindings/erased.hpp``), without pybind11: the Python glue of every
model is compiled once, in ``_core``. The first part is two translation units compiled at once
where there are two cores (:func:`build_jobs`).
"""

from __future__ import annotations

import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
import warnings
from pathlib import Path
from collections.abc import Mapping
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import sympy as sp
from sympy.printing.cxx import CXX17CodePrinter

from . import _core
from ._cache import cache_dir
from ._validation import boolean, integer, path_like, real, vector
from .symbolic import identically_zero

__all__ = ["CompilationError", "CompiledModel", "build_jobs", "builtin_batch", "compile_system", "generate_header",
           "include_dirs", "model_items"]

_LOADED: Dict[str, object] = {}
_FACADES: Dict[str, "_ModelModule"] = {}


class CompilationError(RuntimeError):
    """The generated model could not be built (no compiler, or the compiler failed)."""


class PowerAsProducts:
    """Printer mixin writing small integer powers as products (a pow call is slow for them),
    reciprocals as divisions and square roots as `_sqrt`: the C++ printer here and the C99
    printer of :mod:`pi_robust.export_c` print the same expressions the same way. `_one` is the
    literal 1 of the printed type."""

    _one = "1.0"
    _sqrt = "std::sqrt"

    def _print_Pow(self, expr):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= abs(int(exp)) <= 5:
            prod = "*".join([f"({self._print(base)})"] * abs(int(exp)))
            return f"({prod})" if exp > 0 else f"({self._one}/({prod}))"
        if exp == -1:
            return f"({self._one}/({self._print(base)}))"
        if exp == sp.Rational(1, 2):
            return f"{self._sqrt}({self._print(base)})"
        return super()._print_Pow(expr)


class _Printer(PowerAsProducts, CXX17CodePrinter):
    """C++17 printer writing small integer powers as products (std::pow is slow for them)."""


#: The math functions pi_robust::math provides for double and for Lanes<W> (lanes.hpp): generated
#: code calls them as ``math::f`` so that one source serves the scalar and the lane types.
_LANE_FUNCTIONS = ("abs", "sqrt", "cbrt", "sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh",
                   "asinh", "acosh", "atanh", "exp", "expm1", "log", "log1p", "log2", "log10", "floor", "ceil",
                   "erf", "pow", "atan2", "hypot", "fmod")
_STD_CALL = re.compile(r"\bstd::(\w+)\(")


def _generic(code: str) -> str:
    """Printed C++ with the math calls of _LANE_FUNCTIONS through pi_robust::math."""
    return _STD_CALL.sub(lambda m: f"math::{m.group(1)}(" if m.group(1) in _LANE_FUNCTIONS else m.group(0), code)


def lane_capable(code: str) -> bool:
    """Whether generated model code runs on Lanes<W> too: only arithmetic and the functions of
    _LANE_FUNCTIONS (no conditional expression from a Piecewise, no other std:: call)."""
    return "?" not in code and _STD_CALL.search(code) is None


def _cse_block(assignments: Sequence[Tuple[str, sp.Expr]], indent: str = "    ", *, printer=None,
               scalar: str = "S", finish=_generic) -> str:
    """Statements computing every (target, expression) with common subexpressions shared
    (sympy's cse): by default C++ in the model's scalar type S (double or Lanes<W>); `printer`
    (a sympy code printer), `scalar` (the temporaries' type) and `finish` (applied to every
    printed expression) let :mod:`pi_robust.export_c` print the same block as C99."""
    targets = [t for t, _ in assignments]
    exprs = [e for _, e in assignments]
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t_"), optimizations="basic")
    printer = _Printer() if printer is None else printer
    lines = [f"{indent}const {scalar} {sym} = {finish(printer.doprint(val))};" for sym, val in replacements]
    lines += [f"{indent}{t} = {finish(printer.doprint(e))};" for t, e in zip(targets, reduced)]
    return "\n".join(lines)


class _Hoister:
    """Replaces maximal parameter-only subexpressions by constants c_[i], computed once per model
    instance (in the constructor) instead of once per evaluation: divisions by a mass, products
    of parameters. Keeps the parameters runtime values (no rebuild for other values)."""

    def __init__(self, params):
        self.params = set(params)
        self.table: Dict[sp.Expr, sp.Symbol] = {}

    def _const(self, expr):
        if expr not in self.table:
            self.table[expr] = sp.Symbol(f"c_[{len(self.table)}]")
        return self.table[expr]

    def _param_only(self, expr) -> bool:
        return bool(expr.free_symbols) and expr.free_symbols <= self.params

    def __call__(self, expr):
        expr = sp.sympify(expr)
        if expr.is_Atom:
            return expr
        if self._param_only(expr):
            return self._const(expr)
        if isinstance(expr, (sp.Add, sp.Mul)):
            is_fixed = [self._param_only(a) or a.is_Number for a in expr.args]
            fixed = [a for a, f in zip(expr.args, is_fixed) if f]
            if any(self._param_only(a) for a in fixed) and (len(fixed) > 1 or not fixed[0].is_Symbol):
                rest = [self(a) for a, f in zip(expr.args, is_fixed) if not f]
                return expr.func(self._const(expr.func(*fixed)), *rest)
        return expr.func(*[self(a) for a in expr.args])


STRUCTURES = ("auto", "mechanical", "general")
RECONSTRUCTIONS = ("auto", "closed form", "newton")


def model_config(system, *, measured_states=None, reconstruction: str = "auto", structure: str = "auto") -> dict:
    """What a compiled model of `system` is: its structure ("mechanical": all displacements
    measured, extra velocity observers, eq. 19-22; "general": any system of eq. 1, the state
    reconstructed from the output chains, measured states and integrated zero-dynamics
    coordinates), and for the general structure its :class:`~pi_robust.symbolic.Reconstruction`.

    Raises ValueError for an unknown option, a mechanical structure asked of a system that is
    not mechanical, measured states with the mechanical structure (it measures every
    displacement already), or what :meth:`ControlAffineSystem.reconstruction` refuses.
    """
    if structure not in STRUCTURES:
        raise ValueError(f"structure must be one of {STRUCTURES}, got {structure!r}")
    if reconstruction not in RECONSTRUCTIONS:
        raise ValueError(f"reconstruction must be one of {RECONSTRUCTIONS}, got {reconstruction!r}")
    measured = system._state_indices(measured_states, "measured_states")
    mech = system.mechanical_structure
    if structure == "mechanical" or (structure == "auto" and mech is not None and not measured):
        if structure == "mechanical" and mech is None:
            system._require_mechanical()
        if measured:
            raise ValueError("measured_states: the mechanical structure measures every displacement already; "
                             "use structure='general' to choose the measured states yourself")
        return {"structure": "mechanical", "mechanical": mech, "measured": (), "reconstruction": None}
    rec = system.reconstruction(measured, method=reconstruction)
    return {"structure": "general", "mechanical": None, "measured": rec.measured, "reconstruction": rec}


def generate_header(system, *, measured_states=None, reconstruction: str = "auto", structure: str = "auto",
                    config: Optional[dict] = None) -> str:
    """The C++ model header of `system` (see the module docstring and :func:`model_config`).

    Parameters
    ----------
    system : ControlAffineSystem
    measured_states, reconstruction, structure
        As for :meth:`ControlAffineSystem.compile`.

    Returns
    -------
    str
        A self-contained header defining ``pi_robust::generated::<system.name>``.

    Raises
    ------
    ValueError
        Gamma singular at the operating point, or what :func:`model_config` refuses.
    """
    if config is None:
        config = model_config(system, measured_states=measured_states, reconstruction=reconstruction,
                              structure=structure)
    system.check_operating_point()
    if config["structure"] == "general":
        return _general_header(system, config["reconstruction"])
    return _mechanical_header(system, config["mechanical"])


_INCLUDES = """#include <Eigen/Core>
#include <Eigen/QR>

#include <array>
#include <cmath>
#include <stdexcept>
#include <string>"""


def _parameter_code(system, name: str, body: str, n_const: int, lanes: bool) -> str:
    """The parameters of a generated model: the defaults, the constructor that checks them and
    computes the parameter-only constants (`body`), the accessor and, for a lane-capable model,
    `Rebind`, `gather` and `lane` (pi_robust/model.hpp, "Scalar type")."""
    defaults = ", ".join(repr(float(system.params[p])) for p in system.params)
    lane_code = f"""
  /// The same model for another scalar type (lanes.hpp): W parameter sets side by side.
  template <class T>
  using Rebind = {name}Tpl<T>;

  /// (S = Lanes<W>) the model whose lane l holds the parameters of models[l].
  static {name}Tpl gather(const {name}Tpl<double>* const* models) {{
    {name}Tpl g{{Uninitialized{{}}}};
    for (int l = 0; l < lane_width_v<S>; ++l) {{
      const {name}Tpl<double>& a = *models[l];
      for (std::size_t i = 0; i < g.p_.size(); ++i) set_lane(g.p_[i], l, a.p_[i]);
      for (std::size_t i = 0; i < g.c_.size(); ++i) set_lane(g.c_[i], l, a.c_[i]);
      g.lanes_.models[static_cast<std::size_t>(l)] = a;
    }}
    return g;
  }}
  /// (S = Lanes<W>) lane l's model (for what runs lane by lane: reconstruction, least squares).
  const {name}Tpl<double>& lane(int l) const noexcept {{ return lanes_.models[static_cast<std::size_t>(l)]; }}
""" if lanes else ""
    return f"""  static Parameters default_parameters() {{ return Parameters{{{{{defaults}}}}}; }}

  /// Throws std::invalid_argument for a non-finite parameter.
  explicit {name}Tpl(const Parameters& p = default_parameters()) {{
    if constexpr (NP > 0) {{
      for (std::size_t i = 0; i < p.size(); ++i) {{
        if (!std::isfinite(p[i]))
          throw std::invalid_argument(std::string("parameter '") + parameter_names[i] + "' must be finite, got " +
                                      std::to_string(p[i]));
        p_[i] = p[i];
      }}
    }}
{body}
  }}

  const std::array<S, NP>& parameters() const noexcept {{ return p_; }}
{lane_code}
 private:
  template <class>
  friend class {name}Tpl;
  struct Uninitialized {{}};
  explicit {name}Tpl(Uninitialized) noexcept {{}}
  std::array<S, NP> p_{{}};
  std::array<S, {max(n_const, 1)}> c_{{}};  // parameter-only subexpressions
  typename pi_robust::detail::LaneModels<{name}Tpl<double>, S>::type lanes_{{}};  // (lanes) each lane's own model

 public:
"""


def _indent(code: str, by: str = "  ") -> str:
    return "\n".join(by + line if line else line for line in code.split("\n"))


def model_items(system, config: dict) -> dict:
    """The expressions of a generated model, before printing: per block of the header a list of
    (target, sympy expression) in the header's names (states ``x(i)``, parameters ``p_[i]``,
    parameter-only constants ``c_[i]``, chain estimates ``chains(i)``, ...), and ``constants``,
    the (``c_[i]`` symbol, expression in ``p_[i]``) of the hoisted constants. One source of the
    expressions for the C++ header (:func:`generate_header`) and the C export
    (:mod:`pi_robust.export_c`), which print them with their own printers. `config`: from
    :func:`model_config`."""
    if config["structure"] == "general":
        return _general_items(system, config["reconstruction"])
    return _mechanical_items(system, config["mechanical"])


def _solve_kind(matrix: sp.Matrix) -> Tuple[str, List[int], List[int]]:
    """How generated code solves ``matrix x = b`` for the disturbance estimate (least squares, the
    minimum-norm solution where it is underdetermined), as (kind, rows, cols): the rows and the
    columns that are not identically zero (a zero column's x is 0 in the minimum-norm solution, a
    zero row's equation adds only a constant to the residual, so the solve is the reduced
    matrix's), and the kind of that solve: "zero" (no such row: x = 0), "least_squares" where the
    reduced matrix has at least as many rows as columns and full column rank at generic points,
    "min_norm" where it has fewer rows and full row rank (pi_robust/least_squares.hpp: a few
    loops), else "decomposition" (Eigen's complete orthogonal decomposition of the whole matrix,
    about 7 s of compile time). The rank is checked numerically at two random points (seeded) of
    the states and parameters."""
    n_rows, n_cols = matrix.shape
    nonzero = [[not identically_zero(matrix[i, k]) for k in range(n_cols)] for i in range(n_rows)]
    rows = [i for i in range(n_rows) if any(nonzero[i])]
    cols = [k for k in range(n_cols) if any(nonzero[i][k] for i in range(n_rows))]
    if not rows:
        return "zero", rows, cols
    reduced = matrix.extract(rows, cols)
    symbols = sorted(reduced.free_symbols, key=str)
    rng = np.random.default_rng(26)
    for _ in range(2):
        values = {sym: float(v) for sym, v in zip(symbols, rng.uniform(0.3, 1.7, len(symbols)))}
        try:
            numeric = np.array(reduced.xreplace(values).evalf(), dtype=float)
        except (TypeError, ValueError):
            return "decomposition", rows, cols
        if not np.all(np.isfinite(numeric)) or np.linalg.matrix_rank(numeric) < min(len(rows), len(cols)):
            return "decomposition", rows, cols
    return ("least_squares" if len(rows) >= len(cols) else "min_norm"), rows, cols


def _mechanical_items(system, mech) -> dict:
    nq = mech["n_positions"]
    nu, ny, nd = system.n_inputs, system.n_outputs, system.n_disturbances
    ne = len(mech["extra_coordinates"])
    params = list(system.params)
    x_sym = {s: sp.Symbol(f"x({i})") for i, s in enumerate(system.states)}
    p_sym = {p: sp.Symbol(f"p_[{i}]") for i, p in enumerate(params)}
    sub = {**x_sym, **p_sym}

    hoist = _Hoister(params)

    def raw(expr):  # before parameter substitution: the generated code keeps parameters symbolic
        return hoist(sp.sympify(expr)).xreplace(sub)

    f_raw = system.f
    g_raw = system.g
    gamma_raw = system._analysis[1]
    alpha_raw = system._analysis[2]
    # M(x) of the disturbance reconstruction, with parameters kept symbolic
    qd = sp.Matrix(system.states[nq:])
    m_rows = []
    for i, r in enumerate(system.relative_degree):
        top = system._analysis[3][i][r - 1]
        m_rows.append(list(sp.Matrix([top]).jacobian(qd)))
    for j in mech["extra_coordinates"]:
        m_rows.append([1 if c == j else 0 for c in range(nq)])
    E_a = system.E[nq:, :]

    items = {"drift": [(f"a({i})", raw(f_raw[nq + i])) for i in range(nq)]}
    # the accelerations with u (and d) as symbols: the products with G and E_a are multiplied
    # out symbolically, so structural zeros cost nothing (no dense G u, E_a d at run time)
    u_sym = [sp.Symbol(f"u({j})") for j in range(nu)]
    d_sym = [sp.Symbol(f"d({k})") for k in range(nd)]
    accel_u = [f_raw[nq + i] + sum(g_raw[nq + i, j] * u_sym[j] for j in range(nu)) for i in range(nq)]
    items["accel"] = [(f"a({i})", raw(accel_u[i])) for i in range(nq)]
    items["dyn"] = [(f"rate({nq + i})", raw(accel_u[i] + sum(E_a[i, k] * d_sym[k] for k in range(nd))))
                    for i in range(nq)]
    items["gmat"] = [(f"G({i}, {j})", raw(g_raw[nq + i, j])) for i in range(nq) for j in range(nu)]
    items["lin"] = ([(f"alpha({i})", raw(alpha_raw[i])) for i in range(ny)]
                    + [(f"gamma({i}, {j})", raw(gamma_raw[i, j])) for i in range(ny) for j in range(nu)])
    items["joint"] = (items["lin"] + [(f"a({i})", raw(f_raw[nq + i])) for i in range(nq)]
                      + [(f"G({i}, {j})", raw(g_raw[nq + i, j])) for i in range(nq) for j in range(nu)])
    items["dmap"] = [(f"M({i}, {j})", raw(m_rows[i][j])) for i in range(ny + ne) for j in range(nq)]
    items["emat"] = [(f"Ea_({i}, {j})", raw(E_a[i, j])) for i in range(nq) for j in range(nd)]
    items["dmap_solve"] = _solve_kind(sp.Matrix(m_rows))
    items["emat_solve"] = _solve_kind(sp.Matrix(E_a))
    items["singular"] = [(f"s({k})", raw(e)) for k, e in enumerate(system.singular_factors)]
    items["constants"] = [(str(sym), sp.sympify(expr).xreplace(sub)) for expr, sym in hoist.table.items()]
    return items


def _singular_code(system, items) -> Tuple[str, str]:
    """The NSF constant and the `singular_factors` method of a generated model (none where
    det Gamma has no factor that can vanish): ControlAffineSystem.singular_factors, watched by
    the controller's law (model.hpp)."""
    block = items["singular"]
    constant = (f"  static constexpr int NSF = {len(block)};  // factors of det Gamma that can vanish "
                f"(singular_factors)")
    if not block:
        return constant, ""
    names = ", ".join(str(e) for e in system.singular_factors)
    return constant, f"""
  /// The factors of det Gamma(x) that can vanish, {names}: the controller's law flags a
  /// sign change of any of them between evaluations (kSingularDecoupling; pi_robust/model.hpp).
  void singular_factors(const State& x, Eigen::Matrix<S, NSF, 1>& s) const noexcept {{
    (void)x;
{_cse_block(block)}
  }}
"""


def _mechanical_header(system, mech) -> str:
    nq = mech["n_positions"]
    name = system.name
    nx, nu, ny, nd = system.n_states, system.n_inputs, system.n_outputs, system.n_disturbances
    ne = len(mech["extra_coordinates"])
    params = list(system.params)
    items = _mechanical_items(system, mech)
    drift, accel, dyn, gmat, lin, joint, dmap, emat, consts = (
        _cse_block(items[key]) for key in ("drift", "accel", "dyn", "gmat", "lin", "joint", "dmap", "emat",
                                           "constants"))
    n_const = len(items["constants"])
    nsf, singular = _singular_code(system, items)
    lanes = lane_capable("\n".join([drift, accel, dyn, gmat, lin, joint, singular]))
    # least squares by a few loops where the matrices have full column rank (as they generically
    # do), Eigen's rank-revealing decompositions otherwise
    def whole_least_squares(solve, n_rows, n_cols):  # least squares on the matrix as it is
        kind, rows, cols = solve
        return kind == "least_squares" and (len(rows), len(cols)) == (n_rows, n_cols)

    m_solve = ("least_squares<NY + NE, NQ>(M, eta)" if whole_least_squares(items["dmap_solve"], ny + ne, nq) else
               "M.colPivHouseholderQr().solve(eta)")
    ea_pinv = ("    for (int j = 0; j < NQ; ++j)\n"
               "      Ea_pinv_.col(j) = least_squares<NQ, ND>(Ea_, Eigen::Matrix<double, NQ, 1>::Unit(j));"
               if whole_least_squares(items["emat_solve"], nq, system.n_disturbances) else
               "    Ea_pinv_ = Ea_.completeOrthogonalDecomposition().pseudoInverse();")

    def arr(values):
        return ", ".join(str(v) for v in values)

    pnames = ", ".join(f'"{p}"' for p in params)
    lane_note = ("lane-capable: the batch steps several runs of it at once (pi_robust/lanes.hpp)" if lanes else
                 "not lane-capable (its expressions need more than arithmetic and pi_robust::math)")
    # dynamics(): the rows in a local State and dx written once: the three-mass chain's sampled
    # loop (NQ = 3) took 0.73-0.81x the time of rows written into dx one by one, the two-link
    # arm's 1.06-1.07x, the same results (bench/README.md, 2026-12-25)
    return f"""#pragma once
// Generated by pi_robust.codegen from the sympy model "{name}"; do not edit.
// Interface: as pi_robust::ThreeMassChain (see models/three_mass_chain.hpp), for the mechanical
// class q'' = a(q, q') + G(q, q') u + E_a d with all displacements measured (eq. 19-22).
// A template on the scalar type S; {name} = {name}Tpl<double>; {lane_note}.
// Use: pi_robust::IoLinearizingController<pi_robust::generated::{name}> ctrl(model, L, K, ref);

{_INCLUDES}
#include <pi_robust/least_squares.hpp>
#include <pi_robust/model.hpp>

namespace pi_robust {{
namespace generated {{

template <class S>
class {name}Tpl {{
 public:
  using Scalar = S;
  static constexpr const char* model_name = "{name}";  // a design file's 'model' line (design_io.hpp)
  static constexpr int NQ = {nq};
  static constexpr int NX = {nx};
  static constexpr int NU = {nu};
  static constexpr int NY = {ny};
  static constexpr int ND = {nd};
  static constexpr int NE = {ne};
  static constexpr int NM = NQ;  // the sensors: the displacements
  static constexpr int NZD = 0;
  static constexpr int NP = {len(params)};
  static constexpr int NC = {sum(system.relative_degree) + 2 * ne};
{nsf}
  static constexpr std::array<int, NY> relative_degree{{{{{arr(system.relative_degree)}}}}};
  static constexpr std::array<int, NY> output_coordinate{{{{{arr(mech["output_coordinates"])}}}}};
  static constexpr std::array<int, NE> extra_coordinate{{{{{arr(mech["extra_coordinates"])}}}}};
  static constexpr std::array<const char*, NP> parameter_names{{{{{pnames}}}}};

  using State = Eigen::Matrix<S, NX, 1>;
  using Position = Eigen::Matrix<S, NQ, 1>;
  using Input = Eigen::Matrix<S, NU, 1>;
  using Output = Eigen::Matrix<S, NY, 1>;
  using Decoupling = Eigen::Matrix<S, NY, NU>;
  using Disturbance = Eigen::Matrix<S, ND, 1>;
  using Estimates = Eigen::Matrix<S, NY + NE, 1>;
  using Measurement = Position;
  using ZeroState = Eigen::Matrix<S, 0, 1>;
  using Chains = Eigen::Matrix<S, NC, 1>;
  using Parameters = std::array<double, NP>;

{_parameter_code(system, name, consts + chr(10) + emat + chr(10) + ea_pinv, n_const, lanes)}
  /// The sensors: the displacements.
  void measure(const State& x, Measurement& y) const noexcept {{ y = x.template head<NQ>(); }}

  /// The controlled outputs (displacements).
  void output(const State& x, Output& y) const noexcept {{
    for (int i = 0; i < NY; ++i) y(i) = x(output_coordinate[static_cast<std::size_t>(i)]);
  }}

  /// x^: the measured displacements and the observers' velocity estimates (eq. 19-22).
  MaskOf<S> reconstruct(const Measurement& y, const Chains& chains, const ZeroState&, State& x_hat) const noexcept {{
    return mechanical_reconstruct<{name}Tpl>(y, chains, x_hat);
  }}

  /// a(q, q'): the nominal accelerations with u = d = 0.
  void nominal_drift(const State& x, Position& a) const noexcept {{
    (void)x;
{drift}
  }}

  /// G(q, q'): how the inputs enter the accelerations.
  void input_matrix(const State& x, Eigen::Matrix<S, NQ, NU>& G) const noexcept {{
    (void)x;
{gmat}
  }}

  /// a(q, q') + G(q, q') u.
  void nominal_acceleration(const State& x, const Input& u, Position& a) const noexcept {{
    (void)x;
    (void)u;
{accel}
  }}

  /// x' = [q'; a + G u + E_a d]: the true plant.
  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {{
    (void)u;
    (void)d;
    State rate;
    rate.template head<NQ>() = x.template tail<NQ>();
{dyn}
    dx = rate;
  }}

  /// y_i^(r_i) = alpha_i + Gamma_i u (eq. 3, 4).
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {{
    (void)x;
{lin}
  }}
{singular}
  /// The same, with the drift a(q, q') and input matrix G(q, q') of the accelerations, all from
  /// one block of shared subexpressions (the controller's law needs all four at one point).
  void linearization(const State& x, Output& alpha, Decoupling& gamma, Position& a,
                     Eigen::Matrix<S, NQ, NU>& G) const noexcept {{
    (void)x;
{joint}
  }}

  /// d from the observers' lumped inputs: eta = M(x) E_a d (section 4.2), least squares.
  void disturbance_estimate(const State& x, const Estimates& eta, Disturbance& d) const noexcept {{
    if constexpr (is_lanes_v<S>) {{
      disturbance_estimate_lanewise(*this, x, eta, d);
    }} else {{
      (void)x;
      Eigen::Matrix<double, NY + NE, NQ> M;
{_indent(dmap)}
      const Position w = {m_solve};
      d.noalias() = Ea_pinv_ * w;
    }}
  }}

 private:
  Eigen::Matrix<double, NQ, ND> Ea_;
  Eigen::Matrix<double, ND, NQ> Ea_pinv_;
}};

/// The model with double scalars: what the controller, `simulate` and Python use.
using {name} = {name}Tpl<double>;

}}  // namespace generated
}}  // namespace pi_robust
"""


NEWTON_ITERATIONS = 12  #: the fixed iteration cap of a generated Newton reconstruction


def _general_items(system, rec) -> dict:
    from .symbolic import chain_symbol

    n, nu, ny, nd = system.n_states, system.n_inputs, system.n_outputs, system.n_disturbances
    measured, zero, unknowns = rec.measured, rec.zero_coordinates, rec.unknowns
    params = list(system.params)
    p_sym = {p: sp.Symbol(f"p_[{i}]") for i, p in enumerate(params)}
    hoist = _Hoister(params)

    def coded(expr, states_as="x"):
        sub = {s: sp.Symbol(f"{states_as}({i})") for i, s in enumerate(system.states)}
        return hoist(sp.sympify(expr)).xreplace({**sub, **p_sym})

    offsets = np.concatenate([[0], np.cumsum(system.relative_degree)[:-1]]).astype(int)
    chain_code = {chain_symbol(i, j): sp.Symbol(f"chains({offsets[i] + j})")
                  for i, r in enumerate(system.relative_degree) for j in range(r)}
    f_raw, g_raw, E = system.f, system.g, system.E
    gamma_raw, alpha_raw = system._analysis[1], system._analysis[2]
    chains_raw = system._analysis[3]
    u_sym = [sp.Symbol(f"u({j})") for j in range(nu)]
    d_sym = [sp.Symbol(f"d({k})") for k in range(nd)]
    field_u = [f_raw[i] + sum(g_raw[i, j] * u_sym[j] for j in range(nu)) for i in range(n)]

    items = {"dyn": [(f"dx({i})", coded(field_u[i] + sum(E[i, k] * d_sym[k] for k in range(nd))))
                     for i in range(n)]}
    items["lin"] = ([(f"alpha({i})", coded(alpha_raw[i])) for i in range(ny)]
                    + [(f"gamma({i}, {j})", coded(gamma_raw[i, j])) for i in range(ny) for j in range(nu)])
    items["meas"] = ([(f"y({i})", coded(system.h[i])) for i in range(ny)]
                     + [(f"y({ny + j})", coded(system.states[k])) for j, k in enumerate(measured)])
    items["outp"] = [(f"y({i})", coded(system.h[i])) for i in range(ny)]
    items["zrate"] = [(f"dzeta({j})", coded(field_u[k])) for j, k in enumerate(zero)]
    x = sp.Matrix(system.states)
    m_rows = sp.Matrix([list(sp.Matrix([chains_raw[i][r - 1]]).jacobian(x)) for i, r in enumerate(system.relative_degree)])
    ME = m_rows * E
    items["dmap"] = [(f"ME({i}, {k})", coded(ME[i, k])) for i in range(ny) for k in range(nd)]
    items["dmap_solve"] = _solve_kind(ME)  # (the quadrotor's M E: 4 x 5 with three zero columns)
    items["singular"] = [(f"s({k})", coded(e)) for k, e in enumerate(system.singular_factors)]
    if rec.solution is not None:
        # the closed-form x^ = Phi^-1: s(k) for every unknown state, in terms of the chains and
        # the known entries of s (measured states, zero-dynamics coordinates)
        full: Dict[sp.Symbol, sp.Expr] = {}
        solution = []
        for k, expr in rec.solution:
            e = sp.sympify(expr).xreplace(full)
            full[system.states[k]] = e
            solution.append((f"s({k})", coded(e.xreplace(chain_code), "s")))
        items["solution"] = solution
    else:
        # Newton's residuals r and Jacobian J of the chain equations in the unknown states
        newton = []
        for e_idx, (i, j) in enumerate(rec.equations):
            chi = chains_raw[i][j]
            newton.append((f"r({e_idx})", coded(chi - chain_symbol(i, j), "s").xreplace(chain_code)))
            for q, k in enumerate(unknowns):
                newton.append((f"J({e_idx}, {q})", coded(sp.diff(chi, system.states[k]), "s")))
        items["newton"] = newton
    items["constants"] = [(str(sym), sp.sympify(expr).xreplace(p_sym)) for expr, sym in hoist.table.items()]
    return items


def _general_header(system, rec) -> str:
    """The header of a system of eq. 1 outside the mechanical class (see the module docstring)."""
    name = system.name
    n, nu, ny, nd = system.n_states, system.n_inputs, system.n_outputs, system.n_disturbances
    measured, zero, unknowns = rec.measured, rec.zero_coordinates, rec.unknowns
    nm = ny + len(measured)
    nzd = len(zero)
    nc = sum(system.relative_degree)
    nuk = len(unknowns)
    params = list(system.params)
    model = _general_items(system, rec)
    dyn, lin, meas, outp, zrate, dmap = (_cse_block(model[key])
                                         for key in ("dyn", "lin", "meas", "outp", "zrate", "dmap"))
    known = [f"    s({k}) = y({ny + j});" for j, k in enumerate(measured)]
    known += [f"    s({k}) = zeta({j});" for j, k in enumerate(zero)]
    op = system.operating_point

    if rec.solution is not None:
        items = model["solution"]
        solve_body = (_cse_block(items) + "\n    if (!s.allFinite()) return false;\n    x_hat = s;\n    return true;")
        newton_fn = ""
        method = "closed form (sympy)"
    else:
        items = model["newton"]
        update = "\n".join(f"      s({k}) -= r({q});" for q, k in enumerate(unknowns))
        scale = " + ".join(f"std::abs(s({k}))" for k in unknowns)
        step = " + ".join(f"std::abs(r({q}))" for q in range(nuk))
        newton_fn = f"""
  /// Newton's method on the chain equations for the unknown states, from s; at most
  /// kNewtonIterations iterations, no heap. False on a singular or non-finite Jacobian or
  /// without convergence.
  bool newton(const Chains& chains, State& s) const noexcept {{  // (S = double)
    (void)chains;
    for (int it = 0; it < kNewtonIterations; ++it) {{
      Eigen::Matrix<double, {nuk}, 1> r;
      Eigen::Matrix<double, {nuk}, {nuk}> J;
{_cse_block(items, indent="      ")}
      if (!(r.allFinite() && J.allFinite())) return false;
      if (!(pi_robust::detail::solve_partial_pivot<{nuk}>(J, r) >= 1e-14)) return false;
{update}
      if ({step} <= 1e-12 * (1.0 + {scale})) return s.allFinite();
    }}
    return false;
  }}
"""
        solve_body = """State start = s;
    if (!newton(chains, s)) {  // once more from the operating point, the known entries kept
      operating_point(s);
""" + "\n".join("  " + line for line in known) + """
      if (!newton(chains, s)) return false;
    }
    (void)start;
    x_hat = s;
    return true;"""
        method = f"Newton's method (at most {NEWTON_ITERATIONS} iterations)"
    consts = _cse_block(model["constants"])
    n_const = len(model["constants"])
    nsf, singular = _singular_code(system, model)
    lanes = lane_capable("\n".join([dyn, lin, meas, outp, zrate, singular]))
    kind, rows, cols = model["dmap_solve"]
    fn = "least_squares" if kind == "least_squares" else "min_norm_solve"
    me_solve = "      d = " + {"zero": "Eigen::Matrix<double, ND, 1>::Zero()",
                               "decomposition": "ME.completeOrthogonalDecomposition().solve(eta)"}.get(
        kind, f"{fn}<NY, ND>(ME, eta)") + ";"
    if kind in ("least_squares", "min_norm") and (len(rows), len(cols)) != (ny, nd):
        nr, nk = len(rows), len(cols)
        lines = [f"      // M E without its zero rows {[i for i in range(ny) if i not in rows]} and columns "
                 f"{[k for k in range(nd) if k not in cols]} (those disturbances 0: the minimum-norm solution)",
                 f"      Eigen::Matrix<double, {nr}, {nk}> A;",
                 f"      Eigen::Matrix<double, {nr}, 1> e;"]
        lines += [f"      A({a}, {b}) = ME({i}, {k});" for a, i in enumerate(rows) for b, k in enumerate(cols)]
        lines += [f"      e({a}) = eta({i});" for a, i in enumerate(rows)]
        lines += [f"      const Eigen::Matrix<double, {nk}, 1> solved = {fn}<{nr}, {nk}>(A, e);",
                  "      d.setZero();"]
        lines += [f"      d({k}) = solved({b});" for b, k in enumerate(cols)]
        me_solve = "\n".join(lines)
    lane_note = ("lane-capable: the batch steps several runs of it at once (pi_robust/lanes.hpp), the "
                 "reconstruction and the least squares lane by lane" if lanes else
                 "not lane-capable (its expressions need more than arithmetic and pi_robust::math)")

    def arr(values):
        return ", ".join(str(v) for v in values)

    pnames = ", ".join(f'"{p}"' for p in params)
    zero_init = "\n".join(f"    zeta({j}) = {float(op[k])!r};" for j, k in enumerate(zero))
    op_init = "\n".join(f"    x({i}) = {float(v)!r};" for i, v in enumerate(op))
    known_code = "\n".join(known)
    state_list = ", ".join(str(sv) for sv in system.states)
    return f"""#pragma once
// Generated by pi_robust.codegen from the sympy model "{name}"; do not edit.
// A model of eq. 1, x' = f(x) + g(x) u + E d, y = h(x), states ({state_list}), for the concept of
// pi_robust/model.hpp. Sensors: the outputs, then the measured states {[str(system.states[k]) for k in measured]}.
// Reconstruction x^ = Phi^-1(chains, measured states, zero-dynamics coordinates): {method};
// zero-dynamics coordinates integrated by the controller: {[str(system.states[k]) for k in zero]}.
// A template on the scalar type S; {name} = {name}Tpl<double>; {lane_note}.
// Use: pi_robust::IoLinearizingController<pi_robust::generated::{name}> ctrl(model, L, K, ref);

{_INCLUDES}
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/least_squares.hpp>
#include <pi_robust/model.hpp>

namespace pi_robust {{
namespace generated {{

template <class S>
class {name}Tpl {{
 public:
  using Scalar = S;
  static constexpr const char* model_name = "{name}";  // a design file's 'model' line (design_io.hpp)
  static constexpr int NX = {n};
  static constexpr int NU = {nu};
  static constexpr int NY = {ny};
  static constexpr int ND = {nd};
  static constexpr int NE = 0;
  static constexpr int NM = {nm};
  static constexpr int NZD = {nzd};
  static constexpr int NP = {len(params)};
  static constexpr int NC = {nc};
{nsf}
  static constexpr int kNewtonIterations = {NEWTON_ITERATIONS};
  static constexpr std::array<int, NY> relative_degree{{{{{arr(system.relative_degree)}}}}};
  static constexpr std::array<int, NY> output_coordinate{{{{{arr(range(ny))}}}}};
  static constexpr std::array<int, {len(measured)}> measured_state{{{{{arr(measured)}}}}};
  static constexpr std::array<int, NZD> zero_coordinate{{{{{arr(zero)}}}}};
  static constexpr std::array<const char*, NP> parameter_names{{{{{pnames}}}}};

  using State = Eigen::Matrix<S, NX, 1>;
  using Input = Eigen::Matrix<S, NU, 1>;
  using Output = Eigen::Matrix<S, NY, 1>;
  using Decoupling = Eigen::Matrix<S, NY, NU>;
  using Disturbance = Eigen::Matrix<S, ND, 1>;
  using Estimates = Eigen::Matrix<S, NY, 1>;
  using Measurement = Eigen::Matrix<S, NM, 1>;
  using ZeroState = Eigen::Matrix<S, NZD, 1>;
  using Chains = Eigen::Matrix<S, NC, 1>;
  using Parameters = std::array<double, NP>;

{_parameter_code(system, name, consts, n_const, lanes)}
  /// The operating point the model was compiled for (the warm start of the reconstruction).
  void operating_point(State& x) const noexcept {{
{op_init}
  }}

  /// The sensors: y = h(x), then the measured states.
  void measure(const State& x, Measurement& y) const noexcept {{
    (void)x;
{meas}
  }}

  /// The controlled outputs h(x).
  void output(const State& x, Output& y) const noexcept {{
    (void)x;
{outp}
  }}

  /// x' = f(x) + g(x) u + E d: the true plant.
  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {{
    (void)x;
    (void)u;
    (void)d;
{dyn}
  }}

  /// y_i^(r_i) = alpha_i + Gamma_i u (eq. 3, 4).
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {{
    (void)x;
{lin}
  }}
{singular}
  /// x^ = Phi^-1(chains, measured states, zeta); x_hat holds the warm start on entry.
  MaskOf<S> reconstruct(const Measurement& y, const Chains& chains, const ZeroState& zeta,
                        State& x_hat) const noexcept {{
    if constexpr (is_lanes_v<S>) {{
      return reconstruct_lanewise(*this, y, chains, zeta, x_hat);
    }} else {{
      (void)y;
      (void)chains;
      (void)zeta;
      State s = x_hat;
      if (!s.allFinite()) operating_point(s);
{_indent(known_code)}
      {_indent(solve_body).lstrip()}
    }}
  }}

  /// The nominal dynamics of the integrated zero-dynamics coordinates, [f(x) + g(x) u]_S.
  void zero_dynamics_rate(const State& x, const Input& u, ZeroState& dzeta) const noexcept {{
    (void)x;
    (void)u;
    (void)dzeta;
{zrate}
  }}

  /// Their values at the operating point (the controller's initial estimate).
  void nominal_zero_state(ZeroState& zeta) const noexcept {{
    (void)zeta;
{zero_init}
  }}

  /// d from the chains' lumped inputs: eta = M(x) E d (section 4.2), minimum-norm least squares.
  void disturbance_estimate(const State& x, const Estimates& eta, Disturbance& d) const noexcept {{
    if constexpr (is_lanes_v<S>) {{
      disturbance_estimate_lanewise(*this, x, eta, d);
    }} else {{
      (void)x;
      Eigen::Matrix<double, NY, ND> ME;
{_indent(dmap)}
{me_solve}
    }}
  }}
{newton_fn}}};

/// The model with double scalars: what the controller, `simulate` and Python use.
using {name} = {name}Tpl<double>;

}}  // namespace generated
}}  // namespace pi_robust
"""


#: The parts of a generated model's libraries, each its own shared library built when first
#: needed: "loops" (the model, its PI-observer controller and both closed loops: all a
#: `simulate` without a fault monitor needs), "loops_deferred" (the rest of the PI-observer
#: controller's, which "loops" loads the first time it needs it, or when a controller to step is
#: made, ``to_core(sample_time=...)``: ``step()``, the fault monitor, the open loop and design
#: files; cpp/bindings/erased.hpp's Deferred), "loops_luenberger" (the
#: Luenberger controller, whole, when a classical design of the model is first made), and per
#: observer kind "batch_pi" and "batch_luenberger" (`simulate_batch` of that kind with its lane
#: loops).
PARTS = ("loops", "loops_deferred", "loops_luenberger", "batch_pi", "batch_luenberger")

#: The C++ observer kind of each loops part: the model with the PI-observer controller (what
#: `compile` builds) and its deferred operations, and the Luenberger controller (built when first
#: asked for).
_LOOPS_OBSERVERS = {"loops": "PiObservers", "loops_deferred": "PiObservers", "loops_luenberger": "LuenbergerObservers"}

#: The parts that come as two translation units when two compilers run (_Build.jobs >= 2).
_TWO_UNIT_PARTS = ("loops", "loops_deferred", "loops_luenberger")

#: The loops part of each observer kind.
_KIND_PARTS = {"pi": "loops", "luenberger": "loops_luenberger"}

#: The C++ observer kind of each batch part.
_BATCH_OBSERVERS = {"batch_pi": "PiObservers", "batch_luenberger": "LuenbergerObservers"}


def _unique_types(header: str, tag: str) -> str:
    """The header with its model in an inline namespace named by the build: the C++ types of two
    builds (the same system with other sensors, another version) differ, so each build's parts
    can share their types through pybind11's global registry without a clash; C++ code still
    names it pi_robust::generated::<Name>."""
    opening = "namespace pi_robust {\nnamespace generated {\n"
    closing = "}  // namespace generated\n"
    if header.count(opening) != 1 or header.count(closing) != 1:
        return header  # not a model header of generate_header's (the compiler will say what is wrong)
    return (header.replace(opening, opening + f"inline namespace {tag} {{\n")
            .replace(closing, f"}}  // namespace {tag}\n" + closing))


def _batch_source(what: str, model_code: str, model: str, observers: str, note: str, extern: str = "") -> str:
    """The C++ source of a batch library: batch.hpp's batch of the C++ model type `model` (declared
    by `model_code`: a generated header, or the built-in model's #include) with the observer kind
    `observers`, exporting ``pi_robust_batch_library``; `extern` declares what another unit of
    the library instantiates."""
    export = 'extern "C" __attribute__((visibility("default")))'
    return f"""// Generated by pi_robust.codegen: the batch library of the {observers} of {what}
// {note}.
#include "erased_batch.hpp"

{model_code}
{extern}

namespace {{
using Model = {model};
std::vector<pi_robust::erased::BatchSummary> run(const std::string& kind,
                                                 const std::vector<pi_robust::erased::BatchRunSpec>& runs,
                                                 const pi_robust::BatchOptions& options) {{
  if (kind != pi_robust::{observers}::name)
    throw std::invalid_argument("this batch library runs the '" + std::string(pi_robust::{observers}::name) +
                                "' observer kind, got '" + kind + "'");
  return pi_robust::erased::run_batch<Model, pi_robust::{observers}>(runs, options);
}}
}}  // namespace

{export} const pi_robust::erased::BatchLibrary* pi_robust_batch_library() {{
  static const pi_robust::erased::BatchLibrary library{{pi_robust::erased::kAbiVersion, &run}};
  return &library;
}}
"""


def _module_source(system, header: str, module_name: str, part: str = "loops", tag: str = "build",
                   unit: str = "whole") -> str:
    """The C++ source of one part of a model's libraries: plain C++ (no pybind11, no Python
    headers) behind the interface of pi_robust_bindings/erased.hpp, whose Python glue is compiled
    once in ``_core``. A loops part ("loops": the model and the PI-observer controller, the rest
    left to "loops_deferred"; "loops_luenberger": the Luenberger controller, whole) exports
    ``pi_robust_model_library`` and comes as two translation units of one library (`unit`
    "first": the model and the controller's methods; "second": the controller's closed loops,
    continuous and sampled), which two compilers build at once (_Build.jobs >= 2), or one
    ("whole"); "loops_deferred" exports ``pi_robust_deferred_library``, in two units too ("first":
    the export, step() and the open loop; "second": the fault monitor's setting, view and
    residuals and the design files). A batch part
    exports ``pi_robust_batch_library`` for its observer kind. `module_name` is kept for the
    cache key's probe (the source names no module)."""
    name = system.name
    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    if unit not in ("whole", "first", "second") or (unit != "whole" and part not in _TWO_UNIT_PARTS):
        raise ValueError(f"unit must be 'whole', or 'first'/'second' for {' or '.join(_TWO_UNIT_PARTS)}, "
                         f"got {unit!r}")
    body = _unique_types(header, tag)
    export = 'extern "C" __attribute__((visibility("default")))'
    if part in _BATCH_OBSERVERS:
        return _batch_source(f'model "{name}"', body, f"pi_robust::generated::{name}", _BATCH_OBSERVERS[part],
                             "(loaded after its loops library, whose models and controllers it takes)")
    observers = _LOOPS_OBSERVERS[part]
    model = f"pi_robust::generated::{name}"
    if part == "loops_deferred":
        if unit == "second":
            return f"""// Generated by pi_robust.codegen: the deferred operations of model "{name}"'s {observers} controller,
// its second translation unit: the fault monitor's setting, view and residuals, the design files.
#include "erased.hpp"

{body}

PI_ROBUST_ERASED_DEFERRED_UNIT({model}, pi_robust::{observers})
"""
        extern = (f"\nPI_ROBUST_ERASED_EXTERN_DEFERRED({model}, pi_robust::{observers})\n"
                  if unit == "first" else "")
        return f"""// Generated by pi_robust.codegen: the deferred operations of model "{name}"'s {observers} controller
// (cpp/bindings/erased.hpp's Deferred), which its loops library loads when it first needs them.
#include "erased.hpp"

{body}
{extern}
{export} const pi_robust::erased::DeferredLibrary* pi_robust_deferred_library() {{
  using C = pi_robust::IoLinearizingController<{model}, pi_robust::{observers}>;
  static const auto controller = pi_robust::erased::DeferredTable<{model}, pi_robust::{observers}>::here();
  static const auto model = pi_robust::erased::ModelDeferredTable<{model}>::here();
  static const pi_robust::erased::DeferredLibrary library{{pi_robust::erased::kAbiVersion,
                                                          pi_robust::erased::key_of<C>(), &controller, &model}};
  return &library;
}}
"""
    staged = part == "loops"  # the PI-observer controller's first library; the Luenberger one holds everything
    if unit == "second":
        return f"""// Generated by pi_robust.codegen: the {observers} library of model "{name}", its second translation
// unit: the closed loops (continuous and sampled).
#include "erased.hpp"

{body}

PI_ROBUST_ERASED_LOOPS_UNIT({model}, pi_robust::{observers})
"""
    extern = (f"\nPI_ROBUST_ERASED_EXTERN_LOOPS({model}, pi_robust::{observers})\n"
              if unit == "first" else "")
    if staged:
        where = f"PI_ROBUST_ERASED_DEFERRED_LOADED({model}, pi_robust::{observers})"
        provider = ", &pi_robust::erased::set_deferred_provider"
    else:
        where = (f"PI_ROBUST_ERASED_DEFERRED_HERE({model}, pi_robust::{observers})\n"
                 f"PI_ROBUST_ERASED_DEFERRED_MODEL_HERE({model})")
        provider = ""
    return f"""// Generated by pi_robust.codegen: the {observers} library of model "{name}"{
        " (step(), the fault monitor, the open loop and design files: its second library)"
        if staged else ""}.
#include "erased.hpp"

{body}
{extern}
{where}

namespace {{
using Model = {model};
std::unique_ptr<pi_robust::erased::AnyModel> make_model(const std::vector<double>& p) {{
  if (p.size() != static_cast<std::size_t>(Model::NP))
    throw std::invalid_argument("parameters must have " + std::to_string(Model::NP) + " entries, got " +
                                std::to_string(p.size()));
  Model::Parameters values{{}};
  for (int i = 0; i < Model::NP; ++i) values[static_cast<std::size_t>(i)] = p[static_cast<std::size_t>(i)];
  return std::make_unique<pi_robust::erased::ModelImpl<Model>>(Model(values));
}}
}}  // namespace

{export} const pi_robust::erased::Library* pi_robust_model_library() {{
  static const pi_robust::erased::Library library =
      pi_robust::erased::LibraryOf<Model, pi_robust::{observers}>::make("{name}", Model::NP, &make_model{provider});
  return &library;
}}
"""


def eigen_include() -> Path:
    """Eigen's header directory: the cmeel-eigen wheel (a dependency of pi_robust), else the system's."""
    for p in sys.path:
        cand = Path(p) / "cmeel.prefix" / "include" / "eigen3"
        if (cand / "Eigen" / "Core").exists():
            return cand
    for cand in (Path("/usr/include/eigen3"), Path("/usr/local/include/eigen3")):
        if (cand / "Eigen" / "Core").exists():
            return cand
    raise CompilationError("Eigen headers not found: pip install cmeel-eigen (a dependency of pi_robust)")


def _own_headers() -> Tuple[Path, Path]:
    """pi_robust's header directory and its binding templates: installed with the package, or
    the source tree's for an editable install (which runs the Python files from there)."""
    here = Path(__file__).resolve().parent
    own = here / "include"
    if (own / "pi_robust" / "io_linearizing_controller.hpp").exists():
        return own, own / "pi_robust_bindings"
    source = here.parent.parent / "cpp"
    if (source / "include" / "pi_robust" / "io_linearizing_controller.hpp").exists():
        return source / "include", source / "bindings"
    raise CompilationError(f"pi_robust's C++ headers are missing from {own}: reinstall the package")


_INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]', re.MULTILINE)


def _header_closure(own: Path, bindings: Path, source: str) -> List[Tuple[str, Path]]:
    """The package's own headers `source` includes, directly or through each other, as
    (name relative to its folder, path): the pi_robust headers and the binding templates, found
    by following their #include lines (Eigen's, pybind11's and the standard library's are not
    followed). What a part's cache key depends on, so that a change of a header a part does not
    include (the lane loops, for the loops part) does not rebuild it."""
    roots = (("pi_robust", own / "pi_robust"), ("bindings", bindings))
    seen: Dict[Path, str] = {}
    todo = [(source, None)]
    while todo:
        text, here = todo.pop()
        for name in _INCLUDE.findall(text):
            candidates = []
            if here is not None:
                candidates.append(here.parent / name)
            candidates += [own / name, bindings / name]
            for cand in candidates:
                if cand.is_file() and any(cand.resolve().is_relative_to(r.resolve()) for _, r in roots):
                    cand = cand.resolve()
                    if cand not in seen:
                        tag, root = next((t, r) for t, r in roots if cand.is_relative_to(r.resolve()))
                        seen[cand] = f"{tag}/{cand.relative_to(root.resolve()).as_posix()}"
                        todo.append((cand.read_text(), cand))
                    break
    return sorted(((name, path) for path, name in seen.items()), key=lambda item: item[0])


def _header_digest(own: Path, bindings: Path, source: str) -> str:
    """The digest of the package's headers `source` builds against (_header_closure), by their
    names relative to their folder: the same for an installed package (bindings inside
    ``include``) and an editable one (the source tree's ``cpp/include`` and ``cpp/bindings``),
    so both reuse one cache."""
    h = hashlib.sha256()
    for name, path in _header_closure(own, bindings, source):
        h.update(f"{name}\0".encode())
        h.update(path.read_bytes())
    return h.hexdigest()


#: Where a pip install puts the precompiled erased.hpp and its manifest (CMakeLists.txt).
_PRECOMPILED = Path(__file__).resolve().parent / "include" / "pi_robust_pch"


def _precompiled(flags: List[str], folder: Path = _PRECOMPILED) -> List[str]:
    """The include flag that shows g++ the installed precompiled erased.hpp, for a part whose
    source starts with ``#include "erased.hpp"`` compiled with `flags`; [] unless it was built
    with these flags (CMakeLists.txt precompiles it with the loops parts' defaults) and from the
    headers and the Eigen found now (eigen_include()). g++ checks the flags, the macros and its
    own version itself, but not the headers: a precompiled header of other headers (or of the
    Eigen pip built the package with, where another is installed now) would build the model
    against them. The object code is the same with and without it (compared byte for byte on
    2026-12-25)."""
    manifest = folder / "manifest.txt"
    if not (folder / "erased.hpp.gch").is_file() or not manifest.is_file():
        return []
    try:
        text = manifest.read_text()
    except (OSError, UnicodeDecodeError):  # unreadable: the build goes on without it
        return []
    built_with, eigen, hashes = None, None, {}
    for line in text.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "flags":
            built_with = rest
        elif kind == "eigen":
            eigen = rest
        elif kind == "header":
            name, _, digest = rest.rpartition(" ")
            hashes[name] = digest
    if built_with != " ".join(f for f in flags if f != "-shared"):
        return []
    macros = eigen_include() / "Eigen" / "src" / "Core" / "util" / "Macros.h"
    if not macros.is_file() or eigen != hashlib.sha256(macros.read_bytes()).hexdigest():
        return []
    for name, path in _header_closure(*_own_headers(), '#include "erased.hpp"'):
        if hashes.get(name) != hashlib.sha256(path.read_bytes()).hexdigest():
            return []
    return [f"-I{folder}"]


def include_dirs() -> List[Path]:
    """Header directories a generated model builds against: pi_robust's own (installed with the
    package), its binding templates, pybind11's, Eigen's (cmeel-eigen wheel or the system) and
    Python's."""
    dirs = list(_own_headers())
    try:
        import pybind11
    except ImportError:
        raise CompilationError("pybind11 is needed to build a generated model: pip install pybind11") from None
    dirs.append(Path(pybind11.get_include()))
    eigen = eigen_include()
    dirs.append(eigen)
    dirs.append(Path(sysconfig.get_paths()["include"]))
    return dirs


def _compiler() -> List[str]:
    candidates = []
    if os.environ.get("CXX"):
        candidates.append(shlex.split(os.environ["CXX"]))
    cfg = sysconfig.get_config_var("CXX")
    if cfg:
        candidates.append(shlex.split(cfg))
    candidates += [["c++"], ["g++"], ["clang++"]]
    for cmd in candidates:
        if cmd and shutil.which(cmd[0]):
            return cmd
    raise CompilationError(
        "no C++ compiler found (looked for $CXX, Python's configured CXX, c++, g++, clang++): "
        "install a C++17 compiler to compile symbolic models"
    )


_FLAGS = ["-O3", "-std=c++17", "-shared", "-fPIC", "-fvisibility=hidden", "-ffp-contract=off", "-DNDEBUG",
          "-DPI_ROBUST_VERSION=\"gen\""]

#: The loops part's optimization instead of _FLAGS' -O3 (the batch parts keep it: their lane
#: loops are what their speed is). Measured on a 3-state model, 2026-12-22: the generated loop at
#: -O2 took 0.93-0.94x the paper loop's time per RK4 step, at -O3 0.95-1.01x (two runs each, best
#: of 7 in one process), and the build 34.5 s instead of 38.0 s. Again on 2026-12-25, five models:
#: -O3 faster in the continuous loop for the three-mass chain only (five of seven runs), in the
#: sampled one for it and the trigonometric chain, up to 1.39x slower for the other three; the
#: build 7 % longer (bench/README.md).
_LOOPS_OPTIMIZATION = "-O2"


#: What $PI_ROBUST_OPTIMIZATION may be (:func:`optimization`).
OPTIMIZATION_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os", "-Og")


def optimization(part: str = "loops") -> str:
    """The optimization flag a generated model's `part` is compiled with: $PI_ROBUST_OPTIMIZATION
    for every part where it is set (one of OPTIMIZATION_LEVELS), else -O2 for the loops parts and
    -O3 for the batch parts. The flag is part of the cache key. Measured on the damped two-mass
    system (4 states), 2026-12-23 (two compilers at once, no precompiled header): the loops part
    38.5 s at -O1 against 46.3 s at -O2, the PI batch part 35.4 s at -O1 against 44.9 s at -O3;
    the test session builds its models at -O1 (tests/conftest.py), as the same arithmetic (no
    fast math, no contraction) gives the same numbers at every level."""
    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    value = os.environ.get("PI_ROBUST_OPTIMIZATION", "").strip()
    if not value:
        return _LOOPS_OPTIMIZATION if part in _LOOPS_OBSERVERS else "-O3"
    if value not in OPTIMIZATION_LEVELS:
        raise ValueError(f"PI_ROBUST_OPTIMIZATION must be one of {', '.join(OPTIMIZATION_LEVELS)} (or unset), "
                         f"got {value!r}")
    return value


def _part_flags(part: str) -> List[str]:
    """The compiler flags of a model's `part` (its optimization: :func:`optimization`)."""
    return [optimization(part) if f == "-O3" else f for f in _FLAGS]


def _loops_flags() -> List[str]:
    """The compiler flags of a model's loops part."""
    return _part_flags("loops")


def _lane_flags() -> List[str]:
    """A generated model's batch part compiles the lane loops for one width, this CPU's default
    (the whole batch part, both observer kinds at one width, took 48-49 s here); its file name
    holds it, so a cache shared by machines with other vector units builds again."""
    return [f"-DPI_ROBUST_LANE_WIDTH={int(_core.default_lane_width())}"]


def compile_system(system, *, measured_states=None, reconstruction: str = "auto", structure: str = "auto",
                   cache_dir=None, verbose: bool = False, quiet: bool = False,
                   jobs: Optional[int] = None) -> "CompiledModel":
    """Generate, build (or reuse from the cache) and load the library of `system`: its "loops"
    part (the model, the PI-observer controller, the closed and the open loop); the Luenberger
    controller's part follows when a classical design of it is first made, a batch part when
    `simulate_batch` first needs it (:meth:`CompiledModel.prepare_batch`).

    Parameters
    ----------
    system : ControlAffineSystem
        Any square system of eq. 1 with well-defined relative degrees.
    measured_states : sequence of states, optional
        States the sensors give besides the outputs (general structure only).
    reconstruction : {"auto", "closed form", "newton"}
        How the generated code inverts the chain map (general structure).
    structure : {"auto", "mechanical", "general"}
        "auto": the mechanical class of eq. 19-22 (displacements measured, extra velocity
        observers) where the system has it and no measured states are given, else general.
    cache_dir : path, optional
        Where builds are kept (default :func:`cache_dir`).
    verbose : bool
        Print the compiler command.
    quiet : bool
        Do not report a build's progress (on stderr: a line when it starts, its elapsed time
        every 10 s, and when it is done).
    jobs : int, optional
        Compilers one build runs at once (>= 1; default :func:`build_jobs`): with 2 or more the
        loops part is two translation units compiled at the same time.

    Returns
    -------
    CompiledModel

    Raises
    ------
    ValueError
        Gamma singular at the operating point, a reconstruction that is not possible, unstable
        zero dynamics to integrate (see :func:`model_config`).
    CompilationError
        No C++ compiler, missing headers, a cache directory that cannot be written, or the
        generated code did not compile.
    """
    verbose, quiet = boolean(verbose, "verbose"), boolean(quiet, "quiet")
    if cache_dir is not None:
        path_like(cache_dir, "cache_dir", " (a directory)")
    config = model_config(system, measured_states=measured_states, reconstruction=reconstruction,
                          structure=structure)
    jobs = build_jobs() if jobs is None else integer(jobs, "jobs", minimum=1)
    header = generate_header(system, config=config)
    build = _Build(system, header, globals()["cache_dir"](cache_dir), verbose=verbose, quiet=quiet, jobs=jobs)
    module = build.module("loops")
    if build.name not in _FACADES:  # one per build, as the loaded module is
        _FACADES[build.name] = _ModelModule(build, module)
    return CompiledModel(system, _FACADES[build.name], build.header_path, config=config)


class _Build:
    """One generated model's build: its cache key, and its parts (PARTS), each compiled when
    first asked for, under a lock that a second process asking for the same part waits on."""

    def __init__(self, system, header: str, out_dir: Path, *, verbose: bool, quiet: bool,
                 jobs: Optional[int] = None) -> None:
        self.system, self.header, self.verbose, self.quiet = system, header, verbose, quiet
        self.jobs = build_jobs() if jobs is None else jobs
        self.cxx = _compiler()
        self.includes = include_dirs()
        probe = _module_source(system, header, "@MODULE@", "loops")
        self.key = _cache_key([probe], self.cxx, _loops_flags(), self.includes,
                              extra=[sysconfig.get_config_var("EXT_SUFFIX") or ""])
        self.name = f"_pirobust_{system.name.lower()}_{self.key}"
        self.out_dir = _writable(out_dir)
        self.header_path = out_dir / f"{self.name}.hpp"

    def _part(self, part: str) -> Tuple[str, List[str]]:
        """The file name stem and the extra compiler flags of one part."""
        if part == "loops":
            return self.name, []
        return f"{self.name}_{part}", ([] if part in _LOOPS_OBSERVERS else _lane_flags())

    def module(self, part: str):
        """The loaded library of `part` (_load), compiled first if the cache does not hold it."""
        module_name, extra = self._part(part)
        suffix = ".so"  # a plain shared library (no Python module): loaded with ctypes (_load)
        flags = [*_part_flags(part), *extra]
        # in the file name, what the part depends on beyond the loops part's key: its flags (a
        # cache shared by machines with other vector units, another optimization) and its own headers
        tag = ""
        if part != "loops":
            probe = _module_source(self.system, self.header, "@MODULE@", part)
            tag = "_" + hashlib.sha256("\n".join([" ".join(flags), _header_digest(*self.includes[:2], probe)])
                                       .encode()).hexdigest()[:8]
        target = self.out_dir / f"{module_name}{tag}{suffix}"
        _built(target, lambda: self._compile(part, module_name, flags, target))
        if not self.header_path.exists():
            _write_atomically(self.header_path, self.header)
        # the PI-observer library builds and loads its second part the first time it needs it
        return _load(target, part, deferred=(lambda: self.module("loops_deferred")) if part == "loops" else None)

    def _compile(self, part: str, module_name: str, flags: List[str], target: Path) -> None:
        units = ["first", "second"] if part in _TWO_UNIT_PARTS and self.jobs >= 2 else ["whole"]
        sources = [_module_source(self.system, self.header, module_name, part, tag=f"b{self.key}", unit=u)
                   for u in units]
        what = {"loops": "the model, its PI-observer controller and loops",
                "loops_deferred": "its step(), fault monitor, open loop and design files",
                "loops_luenberger": "its Luenberger controller and loops"}.get(part) or \
            f"the batch of its {'PI-observer' if part == 'batch_pi' else 'Luenberger'} controllers and its lane loops"
        if len(units) > 1:
            what += f" ({len(units)} compilers at once)"
        _compile_library(target, module_name, units, sources, flags, cxx=self.cxx, includes=self.includes,
                         what=f"model {self.system.name!r}: {what}",
                         failure=f"the generated model {self.system.name!r} ({what})", verbose=self.verbose,
                         quiet=self.quiet, precompiled=part in _LOOPS_OBSERVERS)


def _cache_key(sources: Sequence[str], cxx: List[str], flags: List[str], includes: List[Path], *,
               extra: Sequence[str] = ()) -> str:
    """A build's key in the model cache: its sources, the package headers the first includes
    (_header_digest), the compiler, the flags, the package's and Python's versions, and `extra`."""
    digest = "\n".join([*sources, _header_digest(*includes[:2], sources[0]), " ".join(cxx), " ".join(flags),
                        _core.__version__, sys.version, *extra])
    return hashlib.sha256(digest.encode()).hexdigest()[:20]


def _built(target: Path, compile_it) -> None:
    """Call `compile_it` (which writes `target`) unless the cache holds `target`, under the lock
    of `target` that a second process building it waits on."""
    if not target.exists():
        with _CacheLock(target.with_name(target.name + ".lock")):
            if not target.exists():  # another process may have built it while we waited
                compile_it()


def _compile_library(target: Path, stem: str, units: List[str], sources: List[str], flags: List[str], *,
                     cxx: List[str], includes: List[Path], what: str, failure: str, verbose: bool,
                     quiet: bool, jobs: Optional[int] = None, precompiled: bool = False) -> None:
    """Compile the translation units `sources` (named `stem`_`units`) into the shared library
    `target` of the model cache, in a temporary folder beside it and moved there whole (never a
    half-written entry); `jobs` units at a time (default: all at once), then linked. `what` names
    the build in its progress line, `failure` in the CompilationError of a compiler that fails
    (its source kept beside). `precompiled`: the sources start with ``#include "erased.hpp"``,
    which the installed precompiled header may serve (_precompiled); one that g++ cannot read
    fails the build, which then runs again without it, with a RuntimeWarning."""
    out_dir = target.parent
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        srcs = []
        for unit, source in zip(units, sources):
            srcs.append(Path(tmp) / f"{stem}_{unit}.cpp")
            srcs[-1].write_text(source)
        tmp_target = Path(tmp) / target.name
        # pi_robust's headers, its binding templates and Eigen: no pybind11, no Python headers
        include_flags = [f"-I{d}" for d in (includes[0], includes[1], eigen_include())]
        objects = [src.with_suffix(".o") for src in srcs]
        compile_flags = [f for f in flags if f != "-shared"]

        def compile_all(include_flags: List[str]) -> Optional[Tuple[int, str]]:
            if len(srcs) == 1:
                commands = [[*cxx, *flags, *include_flags, str(srcs[0]), "-o", str(tmp_target)]]
            else:
                commands = [[*cxx, *compile_flags, "-c", *include_flags, str(src), "-o", str(obj)]
                            for src, obj in zip(srcs, objects)]
            if verbose:
                for cmd in commands:
                    print(" ".join(shlex.quote(c) for c in cmd), file=sys.stderr)
            step = len(commands) if jobs is None else jobs
            for first in range(0, len(commands), step):
                failed = _run_all(commands[first:first + step], cxx[0])
                if failed is not None:
                    return first + failed[0], failed[1]
            if len(srcs) > 1:
                return _run_all([[*cxx, *flags, *[str(o) for o in objects], "-o", str(tmp_target)]], cxx[0])
            return None

        shown = _precompiled(flags) if precompiled else []
        with _Progress(f"compiling {what}", quiet=quiet, where=out_dir):
            failed = compile_all(shown + include_flags)
            # g++ stops at a precompiled header it cannot read (truncated, say) instead of
            # falling back to the header: its error line names the PCH
            said = None if failed is None or not shown else next(
                (ln.strip() for ln in failed[1].splitlines() if "PCH" in ln or ".gch" in ln), None)
            if said is not None:
                warnings.warn(f"pi_robust: the precompiled header in {shown[0][2:]} failed this build ({said}); "
                              f"built without it (reinstall pi_robust to mend it)", RuntimeWarning, stacklevel=2)
                failed = compile_all(include_flags)
        if failed is not None:
            index, stderr = failed
            source = sources[min(index, len(sources) - 1)]
            kept = out_dir / f"{stem}.failed.cpp"
            kept.write_text(source)
            lines = stderr.splitlines()
            errors = [ln for ln in lines if "error" in ln][:10]
            diag = "\n".join(errors or lines[:30])
            raise CompilationError(f"{failure} did not compile (source kept at {kept}); compiler said:\n{diag}")
        os.replace(tmp_target, target)


def build_jobs() -> int:
    """How many compilers one model build runs at once: $PI_ROBUST_BUILD_JOBS, else 2 where the
    machine has two cores or more. With 2 the loops part is two translation units compiled at
    once (measured on a 3-state model, 2 cores: 30 s instead of 36 s, for 52 s of CPU instead of
    35 s; so a pool that builds several models at once sets 1)."""
    value = os.environ.get("PI_ROBUST_BUILD_JOBS")
    if value is None:
        return 2 if (os.cpu_count() or 1) >= 2 else 1
    try:
        jobs = int(value)
    except ValueError:
        jobs = 0
    if jobs < 1:
        raise ValueError(f"PI_ROBUST_BUILD_JOBS must be an integer >= 1 (compilers per model build), got {value!r}")
    return jobs


def _run_all(commands: List[List[str]], compiler: str) -> Optional[Tuple[int, str]]:
    """Run the commands at once; None when all succeeded, else (index, its stderr) of the first
    that failed (the others are stopped)."""
    procs: List[subprocess.Popen] = []
    done = set()
    try:
        for cmd in commands:
            try:
                procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            except OSError as exc:
                raise CompilationError(f"could not run the C++ compiler {compiler!r}: {exc}") from None
        while len(done) < len(procs):
            for i, proc in enumerate(procs):
                if i in done:
                    continue
                try:
                    _, err = proc.communicate(timeout=0.05)
                except subprocess.TimeoutExpired:
                    continue
                done.add(i)
                if proc.returncode != 0:
                    return i, err
        return None
    finally:
        for i, proc in enumerate(procs):
            if i not in done:  # stopped (another failed, or an interrupt): reaped, its pipe closed
                proc.kill()
                proc.communicate()


def _writable(out_dir: Path) -> Path:
    """`out_dir`, created if missing; CompilationError if it cannot be, or cannot be written."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CompilationError(f"cannot create the model cache {out_dir} ({exc.strerror}): set "
                               f"PI_ROBUST_CACHE_DIR or cache_dir= to a writable directory") from None
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise CompilationError(f"the model cache {out_dir} is not writable: set PI_ROBUST_CACHE_DIR or "
                               f"cache_dir= to a writable directory")
    return out_dir


_BUILTIN_BATCHES: Dict[tuple, object] = {}  # (part, cache folder, compiler, flags) -> the loaded library
_BUILTIN_LOCKS = {part: threading.Lock() for part in _BATCH_OBSERVERS}  # one per kind: both build at once


def _builtin_batch_sources(part: str) -> Tuple[str, str]:
    """The C++ sources of the built-in model's batch library of `part` ("batch_pi" or
    "batch_luenberger"), its two translation units: the first (the export, the runs alone, the
    8-wide lane loops) declares extern the 2- and 4-wide lane loops, which the second
    instantiates."""
    model, observers = "pi_robust::ThreeMassChain", _BATCH_OBSERVERS[part]
    include = "#include <pi_robust/models/three_mass_chain.hpp>"
    what = 'the built-in model "ThreeMassChain"'
    first = _batch_source(what, include, model, observers, "(built when a batch first needs it, loaded beside _core)",
                          f"PI_ROBUST_ERASED_EXTERN_NARROW_LANES({model}, pi_robust::{observers})")
    second = f"""// Generated by pi_robust.codegen: the batch library of the {observers} of {what},
// its second translation unit: the 2- and 4-wide lane loops.
#include "erased_batch.hpp"

{include}

PI_ROBUST_ERASED_NARROW_LANES_UNIT({model}, pi_robust::{observers})
"""
    return first, second


def builtin_batch(observer: str = "pi", *, cache_dir=None, verbose: bool = False, quiet: bool = False,
                  jobs: Optional[int] = None):
    """The batch library of the built-in :class:`pi_robust.ThreeMassChain` for an observer kind
    ("pi" or "luenberger"), what :func:`pi_robust.simulate_batch` runs its batches of the
    built-in model with: its lane loops in all three widths (2, 4 and 8, each for its
    instruction set), compiled into the model cache the first time one is needed (here, at -O3:
    18-25 s with two compilers, 44-49 s with one; a second process waits for the first's build),
    then loaded once per process. `pip install` does not compile it: the two kinds' batches were
    40 % of the package's build.
    Call it early to have the build done while a script does other work.

    Parameters
    ----------
    observer : {"pi", "luenberger"}
        The controllers' observer kind.
    cache_dir : path, optional
        Where builds are kept (default :func:`cache_dir`).
    verbose : bool
        Print the compiler command.
    quiet : bool
        Do not report the build's progress (stderr).
    jobs : int, optional
        Compilers the build runs at once (>= 1; default :func:`build_jobs`) on its two
        translation units (the 2- and 4-wide lane loops in the second).

    Returns
    -------
    pi_robust._core.BatchLibrary

    Raises
    ------
    ValueError
        An unknown observer kind.
    CompilationError
        No C++ compiler, missing headers, a cache directory that cannot be written, or the
        source did not compile.
    """
    part = f"batch_{observer}" if isinstance(observer, str) else None
    if part not in _BATCH_OBSERVERS:
        raise ValueError(f"observer must be one of {[p.split('_', 1)[1] for p in _BATCH_OBSERVERS]}, "
                         f"got {observer!r}")
    jobs = build_jobs() if jobs is None else integer(jobs, "jobs", minimum=1)
    folder = globals()["cache_dir"](cache_dir)
    cxx, flags = _compiler(), _part_flags(part)
    key = (part, str(folder), tuple(cxx), tuple(flags))
    with _BUILTIN_LOCKS[part]:
        if key not in _BUILTIN_BATCHES:
            _writable(folder)
            includes = include_dirs()
            sources = _builtin_batch_sources(part)
            target = folder / f"_pirobust_threemasschain_{part}_{_cache_key(sources, cxx, flags, includes)}.so"
            kind = "PI-observer" if part == "batch_pi" else "Luenberger"
            what = f"the batch of its {kind} controllers and its lane loops (2, 4 and 8 wide)"
            what += " (2 compilers at once)" if jobs >= 2 else " (2 units, one after the other)"
            _built(target, lambda: _compile_library(
                target, target.stem, ["first", "second"], list(sources), flags, cxx=cxx, includes=includes,
                what=f"the built-in model 'ThreeMassChain': {what}",
                failure=f"the built-in model 'ThreeMassChain' ({what})", verbose=verbose, quiet=quiet,
                jobs=min(jobs, 2)))
            _BUILTIN_BATCHES[key] = _load(target, part)
        return _BUILTIN_BATCHES[key]


class _ModelModule:
    """A generated model's libraries as what Python reads of a model's C++ side (as ``_core`` is
    for the built-in model): ``Model(parameters)``, the controller types ``PIController`` and
    ``LuenbergerController`` (also as the mapping ``controller_types``), ``simulate`` and
    ``simulate_open_loop`` (``_core``'s, which take any model), and ``simulate_batch`` through
    the batch part of the controllers' observer kind. The PI-observer controller comes with the
    model (the loops part, what `compile` builds), its second part ("loops_deferred") when the
    loops part first needs it; the Luenberger controller's part and each kind's batch are built
    and loaded the first time they are asked for."""

    def __init__(self, build: _Build, library) -> None:
        self._build = build
        self._library = library
        self._lock = threading.Lock()
        self._batches: Dict[str, object] = {}
        self._controllers = {"pi": library.controller_type("pi")}
        self.__name__ = build.name
        self.Model = library.model
        self.simulate = _core.simulate
        self.simulate_open_loop = _core.simulate_open_loop
        self.controller_types = _ControllerTypes(self)

    def controller_type(self, observer: str):
        """The C++ controller type of an observer kind ("pi" or "luenberger"), its part compiled
        now if the cache does not hold it."""
        if observer not in _KIND_PARTS:
            raise ValueError(f"observer must be one of {list(_KIND_PARTS)}, got {observer!r}")
        with self._lock:
            if observer not in self._controllers:
                self._controllers[observer] = self._build.module(_KIND_PARTS[observer]).controller_type(observer)
            return self._controllers[observer]

    def prepare_deferred(self) -> None:
        """The PI-observer library's second part (``step()``, the fault monitor, the open loop,
        design files), compiled now if the cache does not hold it; the library loads it when it
        first needs it."""
        self._build.module("loops_deferred")

    PIController = property(lambda self: self.controller_type("pi"))
    LuenbergerController = property(lambda self: self.controller_type("luenberger"))

    def simulate_batch(self, plants, controllers, *args):
        """The C++ batch of `controllers` (one observer kind, as a chunk of simulate_batch holds)."""
        return _core.simulate_batch_with(self.batch_module(controllers[0].kind), plants, controllers, *args)

    def batch_module(self, observer: str = "pi"):
        """The batch library of an observer kind ("pi" or "luenberger"), compiled now if the
        cache does not hold it (looked up once: every later call returns the loaded library)."""
        part = f"batch_{observer}"
        if part not in _BATCH_OBSERVERS:
            raise ValueError(f"observer must be one of {[p.split('_', 1)[1] for p in _BATCH_OBSERVERS]}, "
                             f"got {observer!r}")
        with self._lock:
            if part not in self._batches:
                self._batches[part] = self._build.module(part)
            return self._batches[part]

    def __repr__(self) -> str:
        return f"<generated library {self.__name__!r}>"


class _ControllerTypes(Mapping):
    """A generated model's controller types by observer kind, each part built when first read."""

    def __init__(self, facade: _ModelModule) -> None:
        self._facade = facade

    def __getitem__(self, observer: str):
        if observer not in _KIND_PARTS:
            raise KeyError(observer)
        return self._facade.controller_type(observer)

    def __iter__(self):
        return iter(_KIND_PARTS)

    def __len__(self) -> int:
        return len(_KIND_PARTS)


class _CacheLock:
    """An exclusive lock on a file of the cache (fcntl where it exists): a second process that
    builds the same part waits for the first instead of compiling it too."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # no fcntl (Windows): each process builds on its own, atomically
            return self
        self._file = open(self.path, "a+")
        fcntl.flock(self._file.fileno(), fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc) -> None:
        if self._file is not None:
            import fcntl

            fcntl.flock(self._file.fileno(), fcntl.LOCK_UN)
            self._file.close()


class _Progress:
    """A build that says what it does: one line when it starts, then its elapsed time every
    `every` seconds while it runs, and when it is done (stderr; nothing if `quiet`)."""

    every = 10.0

    def __init__(self, what: str, *, quiet: bool, where: Path) -> None:
        self.what, self.quiet, self.where = what, quiet, where
        self._stop = None

    def __enter__(self):
        self._start = time.monotonic()
        if self.quiet:
            return self
        print(f"pi_robust: {self.what} (once: cached in {self.where}) ...", file=sys.stderr, flush=True)
        self._stop = threading.Event()

        def tick():
            while not self._stop.wait(self.every):
                print(f"pi_robust: {self.what}: {time.monotonic() - self._start:.0f} s so far", file=sys.stderr,
                      flush=True)

        self._thread = threading.Thread(target=tick, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, kind, *exc) -> None:
        if self._stop is not None:
            self._stop.set()
            self._thread.join()
            state = "done" if kind is None else "failed"
            print(f"pi_robust: {self.what}: {state} in {time.monotonic() - self._start:.1f} s", file=sys.stderr,
                  flush=True)


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _load(path: Path, part: str, deferred=None):
    """The library `path` of a part, loaded once per process (ctypes; never unloaded, as its
    models and controllers may live on): a loops part as a ``_core.ModelLibrary`` (with
    `deferred`, the callable that gives the address of its second part's entry), the deferred
    part as that address (an int), a batch part as a ``_core.BatchLibrary``."""
    key = str(path)
    if key not in _LOADED:
        import ctypes

        try:
            handle = ctypes.CDLL(key)
        except OSError as exc:
            raise CompilationError(f"the model library {path} does not load ({exc}): delete it to rebuild") from None
        if part == "loops_deferred":
            entry = "pi_robust_deferred_library"
        elif part in _LOOPS_OBSERVERS:
            entry = "pi_robust_model_library"
        else:
            entry = "pi_robust_batch_library"
        try:
            address = ctypes.cast(getattr(handle, entry), ctypes.c_void_p).value
        except AttributeError:
            raise CompilationError(f"the model library {path} has no {entry}: delete it to rebuild") from None
        try:
            if part == "loops_deferred":
                loaded = address
            elif part in _LOOPS_OBSERVERS:
                loaded = _core.ModelLibrary(address, handle, deferred)
            else:
                loaded = _core.BatchLibrary(address)
        except ValueError as exc:
            raise CompilationError(f"the model library {path}: {exc}") from None
        _LOADED[key] = (loaded, handle)
    return _LOADED[key][0]


def _observer_kinds(observers) -> Tuple[str, ...]:
    """`observers` ("pi", "luenberger" or a sequence of them) as a tuple of at least one kind."""
    kinds = (observers,) if isinstance(observers, str) else tuple(observers)
    if not kinds:
        raise ValueError("observers must name at least one observer kind ('pi', 'luenberger')")
    return kinds


class CompiledModel:
    """A compiled symbolic model: what :class:`pi_robust.IoLinearizingController` and
    :func:`pi_robust.simulate` take, exactly like :class:`pi_robust.ThreeMassChain`.

    Attributes
    ----------
    system : ControlAffineSystem
        The symbolic description it was generated from.
    header_path : pathlib.Path
        The generated C++ header (drop it into a C++ controller).
    parameters : dict
        The parameter values of this instance; :meth:`with_parameters` makes a plant with other
        values from the same build (model error, Monte-Carlo).
    structure : str
        "mechanical" (eq. 19-22) or "general" (eq. 1).
    reconstruction : Reconstruction or None
        How the general structure recovers x^ (None for the mechanical one).
    measured_states : tuple of str
        States measured besides the outputs (general structure).
    measurement_names : tuple of str
        The sensor vector the controller reads: the displacements (mechanical), or the outputs
        then the measured states (general).
    """

    def __init__(self, system, module, header_path: Path, parameters: Optional[dict] = None, *,
                 config: Optional[dict] = None) -> None:
        if config is None:
            config = model_config(system)
        self.system = system
        self.header_path = header_path
        self._config = config
        self._core_module = module
        self._core_controllers = module.controller_types  # each kind's part built when first read
        names = [str(p) for p in system.params]
        values = {str(p): v for p, v in system.params.items()}
        if parameters:
            for key, value in parameters.items():
                if key not in values:
                    raise ValueError(f"unknown parameter {key!r}; the model has {names}")
                values[key] = real(value, key)
        self._parameters = values
        self._core = module.Model([values[n] for n in names])
        self.state_names = tuple(str(s) for s in system.states)
        self.input_names = tuple(str(s) for s in system.inputs)
        self.output_names = tuple(str(e) for e in system.h)
        self.disturbance_names = tuple(system.disturbance_names)
        self.relative_degree = tuple(system.relative_degree)
        self.structure = config["structure"]
        self.reconstruction = config["reconstruction"]
        if self.structure == "mechanical":
            mech = config["mechanical"]
            nq = mech["n_positions"]
            self.measurement_names = self.state_names[:nq]
            self.output_coordinates = tuple(mech["output_coordinates"])
            self.extra_coordinates = tuple(mech["extra_coordinates"])
            self.measured_states = ()
            self.zero_coordinates = ()
        else:
            rec = self.reconstruction
            self.measured_states = tuple(self.state_names[k] for k in rec.measured)
            self.measurement_names = self.output_names + self.measured_states
            self.output_coordinates = tuple(range(system.n_outputs))
            self.extra_coordinates = ()
            self.zero_coordinates = tuple(self.state_names[k] for k in rec.zero_coordinates)
        self.n_states = system.n_states
        self.n_inputs = system.n_inputs
        self.n_outputs = system.n_outputs
        self.n_measurements = len(self.measurement_names)
        self.n_disturbances = system.n_disturbances
        self.operating_point = np.array(system.operating_point)
        self.operating_point.setflags(write=False)

    def prepare_batch(self, observers=("pi",)) -> "CompiledModel":
        """Build the batch parts of this model's libraries now for the observer kinds `observers`
        ("pi", "luenberger" or a sequence of them; ``simulate_batch`` builds a kind's part when
        it first batches that kind otherwise): each about as long as the first build, so a
        script that will batch can start it early, for example in a thread while it simulates
        single runs. Returns self."""
        for kind in _observer_kinds(observers):
            self._core_module.batch_module(kind)
        return self

    def prepare_controllers(self, observers=("pi", "luenberger")) -> "CompiledModel":
        """Build the loops parts of the controllers of the observer kinds `observers` ("pi",
        "luenberger" or a sequence of them) now: for "pi", the PI-observer library's second part
        (``step()``, the fault monitor, the open loop, design files; its first part comes with
        `compile`), built the first time one of them runs otherwise; for
        "luenberger", the Luenberger controller's library, built when a classical design of this
        model first makes its C++ controller otherwise. Returns self."""
        for kind in _observer_kinds(observers):
            self._core_module.controller_type(kind)
            if kind == "pi":
                self._core_module.prepare_deferred()
        return self

    @property
    def parameters(self) -> dict:
        """The parameter values of this instance, by name."""
        return dict(self._parameters)

    def with_parameters(self, **values) -> "CompiledModel":
        """The same compiled model with other parameter values (no rebuild)."""
        return CompiledModel(self.system, self._core_module, self.header_path, {**self._parameters, **values},
                             config=self._config)

    def with_measured_states(self, measured_states, *, reconstruction: str = "auto") -> "CompiledModel":
        """The same system and parameters with another set of measured states (another sensor
        vector and reconstruction: a build of its own, cached like any other)."""
        model = compile_system(self.system, measured_states=measured_states, reconstruction=reconstruction,
                               structure="general")
        return model.with_parameters(**self._parameters)

    @property
    def default_state(self) -> np.ndarray:
        """The initial state a simulation starts from by default: the operating point."""
        return np.array(self.operating_point)

    def __repr__(self) -> str:
        extra = "" if not self.measured_states else f", measured_states={list(self.measured_states)!r}"
        return f"CompiledModel({self.system.name!r}, parameters={self._parameters!r}{extra})"

    def to_nlsys(self, disturbance=None, *, name="plant"):
        """This plant as a ``control.NonlinearIOSystem`` (:func:`pi_robust.interop.plant_nlsys`)."""
        from .interop import plant_nlsys

        return plant_nlsys(self, disturbance, name=name)

    def measure(self, x) -> np.ndarray:
        """The sensor vector of state `x` (noise-free), by the generated code."""
        return self._core.measure(vector(x, "x", self.n_states))

    def singular_factor_values(self, x) -> np.ndarray:
        """The factors of det Gamma that can vanish (``system.singular_factors``: the surfaces
        the controller's law watches) at state `x`, with this instance's parameters; empty where
        there are none. A sign that differs from the start's means the state is beyond one."""
        x = vector(x, "x", self.n_states)
        factors = self.system.singular_factors
        if not factors:
            return np.zeros(0)
        subs = {p: self._parameters[str(p)] for p in self.system.params}
        fn = sp.lambdify([self.system.states], [sp.sympify(e).subs(subs) for e in factors], "numpy")
        return np.array(fn(x), dtype=float)

    def output(self, x) -> np.ndarray:
        """The controlled outputs h(x), by the generated code."""
        return self._core.output(vector(x, "x", self.n_states))

    def dynamics(self, x, u, d=None) -> np.ndarray:
        """x' = f(x) + g(x) u + E d evaluated by the generated C++ code.

        Parameters
        ----------
        x : array_like (n_states,)
        u : array_like (n_inputs,)
        d : array_like (n_disturbances,), optional
            Default zero.

        Returns
        -------
        ndarray (n_states,)
        """
        d = np.zeros(self.n_disturbances) if d is None else vector(d, "d", self.n_disturbances)
        return self._core.dynamics(vector(x, "x", self.n_states), vector(u, "u", self.n_inputs), d)

    def linearization(self, x):
        """(alpha(x), Gamma(x)) evaluated by the generated C++ code."""
        return self._core.linearization(vector(x, "x", self.n_states))

    def decoupling_matrix(self, x) -> np.ndarray:
        """Gamma(x) (eq. 4) at state `x`, by the generated code."""
        return self.linearization(x)[1]

    def nominal_acceleration(self, x, u) -> np.ndarray:
        """a(q, q') + G(q, q') u, the nominal accelerations (the extra observers' input;
        mechanical structure only)."""
        if self.structure != "mechanical":
            raise AttributeError("nominal_acceleration is defined for the mechanical structure only")
        return self._core.nominal_acceleration(vector(x, "x", self.n_states), vector(u, "u", self.n_inputs))

    def disturbance_estimate(self, x, eta) -> np.ndarray:
        """d from the observers' lumped inputs `eta` (chains, then extra observers) at state `x`:
        the least-squares solution of eta = M(x) E_a d (section 4.2)."""
        return self._core.disturbance_estimate(vector(x, "x", self.n_states),
                                               vector(eta, "eta", self.n_outputs + len(self.extra_coordinates)))
