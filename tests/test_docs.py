"""The documentation builds warning-free (``python -m sphinx -W -b html docs OUT``), its pages are
there, the site needs no network to be read (every script and stylesheet it loads, MathJax
included, is one of its own files), and the repository stands alone: nothing links outside it or
names a machine's paths; every relative link of the README leads to a file of the repository."""

import importlib
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The HTML site, built once for the tests of this file."""
    importlib.import_module("sphinx")
    for name in ("numpydoc", "sphinx_gallery", "pydata_sphinx_theme", "myst_parser", "sphinx-mathjax-offline"):
        importlib.import_module(name)
    out = tmp_path_factory.mktemp("docs") / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html", str(ROOT / "docs"), str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


def test_docs_build_warning_free(site):
    out = site
    for page in ("index", "getting_started", "method", "paper_notes", "api", "benchmarks",
                 "user_guide/interop", "user_guide/results", "auto_examples/index", "auto_examples/walkthrough"):
        assert (out / f"{page}.html").is_file(), page
    api = (out / "api.html").read_text(encoding="utf-8")
    for name in ("pi_robust.SimulationResult.to_pandas", "pi_robust.interop.plant_nlsys",
                 "pi_robust.design.pi_observer_gains", "pi_robust.simulate"):
        assert f'id="{name}"' in api, name
    assert "Latest results" in (out / "benchmarks.html").read_text(encoding="utf-8")


class _LoadedAssets(HTMLParser):
    """The URLs a page loads by itself: every <script src> and <link href>."""

    def __init__(self):
        super().__init__()
        self.urls = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "script" and attrs.get("src"):
            self.urls.append(attrs["src"])
        elif tag == "link" and attrs.get("href"):
            self.urls.append(attrs["href"])


def _loaded(page):
    parser = _LoadedAssets()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser.urls


def test_docs_site_loads_nothing_from_the_network(site):
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 10
    remote = {str(p.relative_to(site)): url for p in pages for url in _loaded(p)
              if urlsplit(url).scheme in {"http", "https"} or url.startswith("//")}
    assert not remote, f"pages load from the network: {remote}"
    # the formulas: MathJax is the site's own file, with the fonts it fetches at run time
    mathjax = [url for url in _loaded(site / "method.html") if "mathjax" in url.lower()]
    assert len(mathjax) == 1, mathjax
    script = (site / unquote(urlsplit(mathjax[0]).path)).resolve()
    assert script.is_file() and script.is_relative_to(site.resolve()), script
    assert script.stat().st_size > 100_000  # the whole tex-chtml bundle, not a loader stub
    fonts = list(script.parent.glob("output/chtml/fonts/woff-v2/*.woff"))
    assert fonts, f"no CHTML fonts beside {script}"
    assert r"\(y_i^{(r_i)} = v_i + \eta_i\)" in (site / "index.html").read_text(encoding="utf-8")


def test_readme_links_lead_into_the_repository():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert len(links) > 10, links
    for link in links:
        assert not urlsplit(link).scheme and not link.startswith("/"), link
        assert (ROOT / unquote(urlsplit(link).path)).exists(), f"README links to a missing {link}"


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
