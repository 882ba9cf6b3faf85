"""The documentation builds warning-free (``python -m sphinx -W -b html docs OUT``), its pages are
there, and the repository stands alone: nothing links outside it or names a machine's paths."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_docs_build_warning_free(tmp_path):
    pytest.importorskip("sphinx")
    for name in ("numpydoc", "sphinx_gallery", "pydata_sphinx_theme", "myst_parser"):
        pytest.importorskip(name)
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(ROOT / "docs"), str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    for page in ("index", "getting_started", "method", "paper_notes", "api", "benchmarks",
                 "user_guide/interop", "user_guide/results", "auto_examples/index", "auto_examples/walkthrough"):
        assert (out / f"{page}.html").is_file(), page
    api = (out / "api.html").read_text(encoding="utf-8")
    for name in ("pi_robust.SimulationResult.to_pandas", "pi_robust.interop.plant_nlsys",
                 "pi_robust.design.pi_observer_gains", "pi_robust.simulate"):
        assert f'id="{name}"' in api, name
    assert "Latest results" in (out / "benchmarks.html").read_text(encoding="utf-8")


STANDALONE_FILES = ["README.md", "bench/README.md", "pyproject.toml", *[
    str(p.relative_to(ROOT)) for p in sorted((ROOT / "docs").rglob("*"))
    if p.is_file() and p.suffix in {".rst", ".py", ".md", ".txt"}
    and not {"_build", "auto_examples", "_gallery_src"} & set(p.relative_to(ROOT / "docs").parts)
]]


@pytest.mark.parametrize("name", STANDALONE_FILES)
def test_no_link_outside_the_repository(name):
    text = (ROOT / name).read_text(encoding="utf-8")
    bad = re.findall(r"\.\./shared|(?<![\w.])/(?:work|home|tmp|Users)/[\w.-]+", text)
    assert not bad, f"{name} names {bad}"
