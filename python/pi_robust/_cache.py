"""Where pi_robust keeps what it computed once: the compiled models (:mod:`pi_robust.codegen`) and
the symbolic simplifications that a compile of the same system asks for again.

The simplifications are kept because they were the largest part of a cached compile: the
decoupling matrix's ``sympy.simplify``, which the generated code is written from and which must be
produced again to find the cached build. The quadrotor's ``compile()`` with its libraries in the
cache took 2.2 s, 1.0 s with the simplifications kept (bench/README.md).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import sympy as sp

from ._validation import write_atomic


def cache_dir(path=None) -> Path:
    """Where builds are cached: `path`, else $PI_ROBUST_CACHE_DIR, else ~/.cache/pi_robust."""
    if path is not None:
        return Path(path)
    env = os.environ.get("PI_ROBUST_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "pi_robust"


def simplified(expr) -> sp.Expr:
    """``sympy.simplify(expr)``, computed once per expression and sympy version and kept in
    :func:`cache_dir`'s ``simplify`` folder (a file per expression, named by the hash of the
    version and ``srepr(expr)``, holding ``srepr`` of the result, written atomically). A kept
    result is used only if it reads back as an expression that prints exactly as stored and has
    the value of `expr` at a random point (where both can be evaluated there); an entry that does
    not, or cannot be read, is computed again, and a cache that cannot be written only costs the
    time. Expressions with ``Dummy`` symbols (which do not read back as themselves) are
    simplified each time."""
    expr = sp.sympify(expr)
    if expr.atoms(sp.Dummy):
        return sp.simplify(expr)
    text = sp.srepr(expr)
    key = hashlib.sha256(f"sympy {sp.__version__}\n{text}".encode()).hexdigest()[:32]
    path = cache_dir() / "simplify" / f"{key}.txt"
    try:
        stored = path.read_text(encoding="utf-8")
        out = sp.sympify(stored)
        if sp.srepr(out) == stored and _agree(expr, out):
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


def _agree(expr, out) -> bool:
    """Whether `out` has the value of `expr` at a seeded random point of their symbols (20 digits,
    to 1e-9 relative), or either cannot be evaluated there (no evidence against it)."""
    symbols = sorted(expr.free_symbols | out.free_symbols, key=str)
    point = {s: sp.Rational(300 + (7919 * (k + 1)) % 1400, 1000) for k, s in enumerate(symbols)}
    try:
        a, b = complex(expr.evalf(20, subs=point)), complex(out.evalf(20, subs=point))
    except (TypeError, ValueError, ZeroDivisionError):
        return True
    if not (abs(a) < float("inf") and abs(b) < float("inf")) or a != a or b != b:
        return True
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
