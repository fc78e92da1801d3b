"""Sphinx configuration of the bayeshead documentation.

Build it with ``make docs`` (HTML in ``build/docs/html``), which runs::

    sphinx-build -W --keep-going -c docs -b html . build/docs/html

The source directory is the **repository root** and this folder only holds
the configuration (``-c docs``): the notebooks live in ``notebooks/`` and
must run there (they read ``../data_synthetic/corpus.nc``, exactly as a
user runs them), and Sphinx can only read documents inside its source
directory. ``include_patterns`` below limits the documents to ``docs/``,
``notebooks/*.ipynb`` and ``README.md``, so each page has a single source
and nothing is copied or generated into the repository.

Notebooks are executed by myst-nb at build time (``nb_execution_mode``),
in ``notebooks/`` as working directory, in a kernel of the interpreter that
runs Sphinx; they write their own files into a temporary folder. The
execution cache (``.jupyter_cache``) and myst-nb's output folder
(``jupyter_execute``) go beside the HTML output, in the build tree.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent

import bayeshead  # noqa: E402  (installed in the virtualenv: make setup)

# -- project -------------------------------------------------------------------
project = "bayeshead"
author = "bayeshead developers"
copyright = "bayeshead developers, BSD-3-Clause"
release = bayeshead.__version__
version = ".".join(release.split(".")[:2])

# -- sources -------------------------------------------------------------------
root_doc = "docs/index"
include_patterns = ["README.md", "docs/**", "notebooks/*.ipynb"]
# Top-level folders other than docs/ and notebooks/ are pruned from the walk
# (.venv, build, .git, demo output, ...): include_patterns alone filters
# files but still walks every folder.
exclude_patterns = sorted(
    p.name for p in REPO.iterdir() if p.is_dir() and p.name not in ("docs", "notebooks")
) + ["docs/_build", "docs/_extra", "**/.ipynb_checkpoints", "notebooks/README.md"]

extensions = [
    "myst_nb",  # Markdown (MyST) pages and executed notebooks; includes myst_parser
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
]

# -- MyST ----------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# -- notebooks (myst-nb) -----------------------------------------------------------
# "cache": a notebook runs again only when its cells change; the cache sits in
# the build tree (<outdir>/../.jupyter_cache), so `rm -rf build/docs` runs them
# all again. A fresh output folder (tests/test_docs.py) always executes them.
nb_execution_mode = "cache"
nb_execution_timeout = 600  # seconds per cell; the slowest notebook needs ~40 s in all
nb_execution_raise_on_error = True  # a failing cell fails the build
nb_execution_show_tb = True
nb_execution_in_temp = False  # run in notebooks/, where ../data_synthetic/corpus.nc is
nb_merge_streams = True
nb_kernel_rgx_aliases = {".*": "python3"}

# -- autodoc + numpydoc ------------------------------------------------------------
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # types are written in the numpydoc sections
autodoc_preserve_defaults = True
numpydoc_show_class_members = False  # no autosummary tables of members (their stubs are not generated)
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False
nitpicky = False

# -- HTML ----------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"bayeshead {release}"
html_theme_options = {
    "navigation_depth": 3,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_show_sourcelink = False
html_extra_path = ["_extra"]  # index.html at the output root, redirecting to docs/index.html
html_static_path: list[str] = []


def _kernel_for_this_interpreter(app) -> None:
    """Run the notebooks in a kernel of the interpreter that runs Sphinx.

    A ``python3`` kernel spec of the user's (``~/.local/share/jupyter``) would
    otherwise win over the virtualenv's; the spec written here, first on
    ``JUPYTER_PATH``, always points at ``sys.executable``. matplotlib draws
    inline (Agg), and no IPython profile or startup file of the user runs.
    BLAS and OpenMP run on one thread unless the caller set them: the
    notebooks' matrices are small, and on a busy machine extra threads made
    them about twice as slow.
    """
    base = Path(app.outdir).parent / "jupyter_kernel"
    spec_dir = base / "kernels" / "python3"
    spec_dir.mkdir(parents=True, exist_ok=True)
    threads = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (bayeshead docs)",
        "language": "python",
        "env": {name: "1" for name in threads if name not in os.environ},
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    os.environ["JUPYTER_PATH"] = os.pathsep.join([str(base), os.environ.get("JUPYTER_PATH", "")]).rstrip(os.pathsep)
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    os.environ["IPYTHONDIR"] = str(base / "ipython")


def setup(app):
    app.connect("builder-inited", _kernel_for_this_interpreter)
