"""Precompiled binding templates: a generated model's translation unit starts with one header,
``erased.hpp`` (the loops parts) or ``erased_batch.hpp`` (the batch parts), which g++ reads from
a precompiled file, when one made with the unit's flags from the same headers is shown to it,
instead of parsing it and Eigen again. `pip install` makes the loops parts' one for their
default flags (CMakeLists.txt runs this file as a script);
:func:`pi_robust.codegen.precompile_headers` makes one for other flags into the model cache. Each
comes with a manifest (its compiler, flags, Eigen and the SHA-256 of each package header it holds),
which codegen compares with what a build would use before it shows the file: g++ checks the flags,
the macros and its own version itself, but not the headers.

The standard library only: the package's build runs this before the package exists::

    python _precompile.py OUT_DIR HEADER OWN BINDINGS EIGEN_DIRS COMPILER... -- FLAG...

(EIGEN_DIRS separated by ``|``: the compile's include directories, the first that holds Eigen
names it in the manifest.)
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]', re.MULTILINE)


def header_closure(own: Path, bindings: Path, source: str) -> List[Tuple[str, Path]]:
    """The package's own headers `source` includes, directly or through each other, as
    (name relative to its folder, path): the pi_robust headers and the binding templates, found
    by following their #include lines (Eigen's, pybind11's and the standard library's are not
    followed). What a part's cache key depends on, so that a change of a header a part does not
    include (the lane loops, for the loops part) does not rebuild it, and what a precompiled
    header's manifest names."""
    roots = (("pi_robust", own / "pi_robust"), ("bindings", bindings))
    seen: Dict[Path, str] = {}
    todo = [(source, None)]
    while todo:
        text, here = todo.pop()
        for name in INCLUDE.findall(text):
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


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def eigen_macros(eigen_dirs: Sequence[Path]) -> Path:
    """Eigen's Macros.h (which holds its version) in the first of `eigen_dirs` that has it."""
    for d in eigen_dirs:
        macros = Path(d) / "Eigen" / "src" / "Core" / "util" / "Macros.h"
        if macros.is_file():
            return macros
    raise FileNotFoundError(f"no Eigen (Eigen/src/Core/util/Macros.h) in {[str(d) for d in eigen_dirs]}")


def manifest(compiler: str, flags: Sequence[str], header: str, own: Path, bindings: Path,
             eigen_dirs: Sequence[Path]) -> str:
    """The manifest of `header` precompiled by `compiler` with `flags` (without -shared) from the
    headers in `own` and `bindings` and the first Eigen of `eigen_dirs`."""
    lines = [f"# pi_robust: the precompiled {header} of the generated models' libraries, built with",
             f"compiler {compiler}", f"flags {' '.join(flags)}", f"eigen {_sha256(eigen_macros(eigen_dirs))}"]
    lines += [f"header {name} {_sha256(path)}"
              for name, path in header_closure(own, bindings, f'#include "{header}"')]
    return "\n".join(lines) + "\n"


def read_manifest(text: str) -> Tuple[str, str, Dict[str, str]]:
    """(the flags line, Eigen's SHA-256, {header name: SHA-256}) of a manifest's text."""
    flags, eigen, hashes = "", "", {}
    for line in text.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "flags":
            flags = rest
        elif kind == "eigen":
            eigen = rest
        elif kind == "header":
            name, _, digest = rest.rpartition(" ")
            hashes[name] = digest
    return flags, eigen, hashes


def precompile(cxx: Sequence[str], flags: Sequence[str], header: str, own: Path, bindings: Path,
               eigen_dirs: Sequence[Path], folder: Path) -> None:
    """Precompile bindings/`header` with `cxx` and `flags` into folder/`header`.gch and write its
    manifest beside it: the precompiled file first, then the manifest, each written aside and
    renamed, so that a manifest never describes a file it was not written for (a reader that
    finds the old manifest beside the new file refuses both: the old one names other headers or
    flags, or the file did not exist). Raises RuntimeError with the compiler's message."""
    folder.mkdir(parents=True, exist_ok=True)
    gch, tag = folder / f"{header}.gch", f".{os.getpid()}.tmp"
    flags = [f for f in flags if f != "-shared"]
    text = manifest(" ".join(cxx), flags, header, own, bindings, eigen_dirs)
    tmp = gch.with_name(gch.name + tag)
    cmd = [*cxx, *flags, f"-I{own}", f"-I{bindings}", *(f"-I{d}" for d in eigen_dirs),
           "-x", "c++-header", str(bindings / header), "-o", str(tmp)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            lines = done.stderr.splitlines()
            said = "\n".join([ln for ln in lines if "error" in ln][:10] or lines[:20])
            raise RuntimeError(f"precompiling {header} failed ({' '.join(cmd[:2])} ...):\n{said}")
        os.replace(tmp, gch)
    finally:
        tmp.unlink(missing_ok=True)
    listed = folder / "manifest.txt"
    (folder / ("manifest.txt" + tag)).write_text(text)
    os.replace(folder / ("manifest.txt" + tag), listed)


def main(argv: Sequence[str]) -> int:
    if "--" not in argv or argv.index("--") < 6:
        print(__doc__, file=sys.stderr)
        return 2
    split = argv.index("--")
    out, header, own, bindings, eigen = argv[:5]
    try:
        precompile(list(argv[5:split]), list(argv[split + 1:]), header, Path(own), Path(bindings),
                   [Path(d) for d in eigen.split("|") if d], Path(out))
    except (RuntimeError, FileNotFoundError) as exc:
        print(f"_precompile.py: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
