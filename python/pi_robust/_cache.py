"""Where pi_robust keeps what it computed once: ``$PI_ROBUST_CACHE_DIR`` or ``~/.cache/pi_robust``,
which holds the compiled models (:mod:`pi_robust.codegen`) and, in ``simplify/``, the symbolic
simplifications a compile of the same system asks for again (:func:`pi_robust.symbolic.simplified`).
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir(path=None) -> Path:
    """Where builds are cached: `path`, else $PI_ROBUST_CACHE_DIR, else ~/.cache/pi_robust."""
    if path is not None:
        return Path(path)
    env = os.environ.get("PI_ROBUST_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "pi_robust"
