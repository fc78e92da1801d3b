"""The documentation builds without a warning, and its API reference covers every public module.

``make docs`` runs ``sphinx-build -W --keep-going -c docs -b html . build/docs/html``
(the source directory is the repository root, see ``docs/conf.py``). The
build test does the same into a temporary folder, with warnings as errors,
and checks that nothing is written into the repository. It renders the
notebooks without executing them (``nb_execution_mode=off``): executing them
is what ``tests/test_notebooks.py`` does already, and doing it twice would
add about 4 minutes to ``make test``; ``make docs`` executes them.
"""
from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
SUBPACKAGES = ("data", "features", "analysis", "models", "synthesis", "bayes", "evaluation", "synthetic", "geometry", "video", "live")
"""Subpackages whose public modules the API reference must cover (docs/api/<name>.rst).
The command line (bayeshead.cli) and the demo are documented in the README page instead."""

BUILD_TIMEOUT = 900
"""Seconds the build may take (the limit only catches a hang). With the notebooks executed it
took about 4 minutes on 2 busy cores (measured: 235 s), mostly notebook 02's calibration."""


def _public_modules(sub: str) -> set[str]:
    return {
        f"bayeshead.{sub}.{p.stem}" for p in (REPO / "bayeshead" / sub).glob("*.py") if not p.stem.startswith("_")
    }


@pytest.mark.parametrize("sub", SUBPACKAGES)
def test_api_reference_lists_every_public_module(sub):
    page = DOCS / "api" / f"{sub}.rst"
    documented = set(re.findall(r"^\.\. automodule:: (\S+)$", page.read_text(), flags=re.M))
    missing = sorted(_public_modules(sub) - documented)
    assert not missing, f"docs/api/{sub}.rst does not document {missing}: add an automodule section for each"
    stale = sorted(documented - _public_modules(sub) - {f"bayeshead.{sub}"})
    assert not stale, f"docs/api/{sub}.rst documents modules that no longer exist: {stale}"


def test_every_subpackage_has_an_api_page():
    found = {p.name for p in (REPO / "bayeshead").iterdir() if (p / "__init__.py").is_file()}
    assert found - {"cli"} == set(SUBPACKAGES), "a new subpackage needs docs/api/<name>.rst and an entry in SUBPACKAGES"
    index = (DOCS / "api" / "index.md").read_text()
    assert all(re.search(rf"^{sub}$", index, flags=re.M) for sub in SUBPACKAGES), "docs/api/index.md toctree"


def test_docs_do_not_point_users_at_the_internal_design_file():
    texts = [REPO / "README.md", *DOCS.rglob("*.md")]
    offenders = [str(p.relative_to(REPO)) for p in texts if "DESIGN.md" in p.read_text()]
    assert not offenders, f"DESIGN.md is internal; link the docs pages instead: {offenders}"


def _listing(folder: Path) -> set[str]:
    skip = {".ipynb_checkpoints", "__pycache__"}
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if not skip & set(p.parts)}


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    """sphinx-build -W (warnings are errors) into a temporary folder, notebooks rendered without outputs."""
    out = tmp_path / "html"
    watched = {name: _listing(REPO / name) for name in ("docs", "notebooks")}
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-D", "nb_execution_mode=off",
           "-c", "docs", "-b", "html", ".", str(out)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=BUILD_TIMEOUT)
    seconds = time.perf_counter() - t0
    print(f"docs built in {seconds:.0f} s")
    assert proc.returncode == 0, f"sphinx-build failed ({proc.returncode}):\n{proc.stderr[-6000:]}"
    for name, before in watched.items():
        assert _listing(REPO / name) == before, f"the docs build wrote into {name}/"
    assert (out / "index.html").is_file() and (out / "docs" / "index.html").is_file()
    for nb in ("01_corpus_analysis", "02_posterior_uncertainty", "03_sampling_takes"):
        page = (out / "notebooks" / f"{nb}.html").read_text()
        assert "import" in page and "highlight" in page, f"notebooks/{nb}: its code cells are not on the page"
    api = (out / "docs" / "api" / "synthesis.html").read_text()
    assert 'id="bayeshead.synthesis.synthesizer.HeadMotionSynthesizer"' in api
