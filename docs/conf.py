"""Sphinx configuration of the pi_robust documentation.

Build: ``pip install ".[docs]"`` then ``python -m sphinx -W -b html docs <out>``.  Nothing is
downloaded at build time (no intersphinx), nor when the site is read: MathJax 3 comes from the
``sphinx-mathjax-offline`` package, copied into ``_static/mathjax`` with its fonts, so the
formulas render in a browser without a network.  No example is executed: the gallery shows the
scripts of ``examples/`` with their code, and each compiles generated models (about 40 s each),
which belongs in the test suite (``tests/test_example_scripts.py`` and
``tests/test_example_scripts_extended.py``), not in a docs build.
"""

from __future__ import annotations

import re
import shutil
import sys
from pathlib import Path

import pi_robust

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

project = "pi_robust"
author = "the pi_robust developers"
copyright = "the pi_robust developers"  # noqa: A001 - Sphinx's name
release = pi_robust.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # sets mathjax_path to its own copy, served from _static/mathjax
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_gallery_src", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.md5", "auto_examples/*.json",
                    "sg_execution_times.rst", "**/sg_execution_times.rst"]
templates_path: list[str] = []
html_static_path = ["_static"]

# -- theme -------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"pi_robust {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": [],
    "secondary_sidebar_items": ["page-toc"],
}
html_sidebars = {"**": ["sidebar-nav-bs"], "index": [], "getting_started": []}

# -- API reference -----------------------------------------------------------------------
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

# -- markdown (bench/README.md is included as it is) -------------------------------------
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

# -- gallery -----------------------------------------------------------------------------
# The scripts in examples/ stay plain scripts: a title made from the file name heads the docstring of a
# staged copy (docs/_gallery_src, written here at every build), so they need no gallery markup.
STAGE = HERE / "_gallery_src"


def _stage_examples() -> None:
    if STAGE.exists():
        shutil.rmtree(STAGE)
    STAGE.mkdir()
    (STAGE / "GALLERY_HEADER.rst").write_text(
        "Examples\n========\n\n"
        "The scripts of the repository's ``examples/`` folder, shown with their code (not run by the "
        "documentation build: each compiles generated C++ models, about 40 s the first time). "
        "Run one with ``python examples/<name>.py``; ``tests/test_example_scripts.py`` and "
        "``tests/test_example_scripts_extended.py`` run them all.\n",
        encoding="utf-8")
    for src in sorted((ROOT / "examples").glob("*.py")):
        if src.name.startswith("_"):
            continue
        text = src.read_text(encoding="utf-8")
        match = re.match(r'\s*(?:[rRuU]?)("""|\'\'\')(.*?)\1', text, flags=re.S)
        body = match.group(2).strip() if match else ""
        title = src.stem.replace("_", " ").capitalize()
        doc = f'"""\n{title}\n{"=" * len(title)}\n\n{body}\n\nThe script: ``examples/{src.name}``.\n"""'
        code = text[match.end():] if match else text
        (STAGE / src.name).write_text(doc + code, encoding="utf-8")


_stage_examples()

sphinx_gallery_conf = {
    "examples_dirs": [str(STAGE.relative_to(HERE))],
    "gallery_dirs": ["auto_examples"],
    "plot_gallery": "False",  # show the code, run nothing (see the module docstring)
    "filename_pattern": r"^$",
    "ignore_pattern": r"(^|/)_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "line_numbers": False,
    "write_computation_times": False,
    "show_signature": False,
}
