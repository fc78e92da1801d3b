"""The user notebooks: their .ipynb twins match the reviewed .py sources, and they run.

The notebooks are kept as jupytext percent scripts ``notebooks/NN_name.py``
(the reviewed source) paired with ``notebooks/NN_name.ipynb`` without outputs
(what users open). A notebook that does not run is a bug (STYLE.md 9), so
each one is executed here with nbclient in a kernel of the interpreter that
runs the tests, in the notebooks folder (relative paths as a user has them),
with matplotlib's inline backend (Agg underneath).
"""
from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
NAMES = ("01_corpus_analysis", "02_posterior_uncertainty", "03_sampling_takes", "04_video_corpus")
SLOW = {"02_posterior_uncertainty"}
"""Notebooks needing more than ~20 s of CPU (02: model fit, emcee, 1000 takes): marked slow."""
CORPUS_LINE = 'CORPUS = Path("../data_synthetic/corpus.nc")'
"""The one line a user changes to analyse their own corpus (notebook 01 promises it)."""

CELL_TIMEOUT = 300
"""Seconds any one cell may take (nbclient's per-cell timeout)."""
NOTEBOOK_TIMEOUT = 300
"""Seconds a whole notebook may take. They need about 6, 32 and 16 s of CPU (01, 02, 03;
measured with `/usr/bin/time jupyter execute`); the limit only catches a runaway notebook,
not a slow or busy machine."""

KERNEL_NAME = "bayeshead-notebook-test"


def _cells(nb) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source) for c in nb.cells]


def test_every_notebook_is_tested():
    """A new notebook in notebooks/ must be added to NAMES (and so be executed here)."""
    found = {p.stem for p in NOTEBOOKS.glob("*.py")} | {p.stem for p in NOTEBOOKS.glob("*.ipynb")}
    assert found == set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_ipynb_in_sync_with_py_and_without_outputs(name):
    py = jupytext.read(NOTEBOOKS / f"{name}.py")
    ipynb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    nbformat.validate(ipynb)
    assert _cells(ipynb) == _cells(py), (
        f"notebooks/{name}.ipynb differs from notebooks/{name}.py; regenerate it with "
        f"`jupytext --sync notebooks/{name}.py` (or `jupytext --to ipynb notebooks/{name}.py`)"
    )
    assert py.metadata.get("jupytext", {}).get("formats") == "ipynb,py:percent"
    code = [c for c in ipynb.cells if c.cell_type == "code"]
    assert code, "a notebook without code"
    stored = [i for i, c in enumerate(code) if c.outputs or c.execution_count is not None]
    assert not stored, f"notebooks/{name}.ipynb stores outputs in code cells {stored}; clear them"


@pytest.fixture
def kernel_manager(tmp_path, monkeypatch):
    """An ipykernel of this interpreter (not whatever 'python3' resolves to on PATH)."""
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager

    spec_dir = tmp_path / "kernels" / KERNEL_NAME
    spec_dir.mkdir(parents=True)
    spec = {
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "bayeshead notebook test",
        "language": "python",
    }
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    # Inline backend (Agg) whatever the caller's MPLBACKEND; no user IPython profile or startup files.
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    ksm = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")], ensure_native_kernel=False)
    return AsyncKernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=ksm)


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if ".ipynb_checkpoints" not in p.parts}


def _stderr(nb) -> str:
    return "".join(
        o.get("text", "")
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.get("output_type") == "stream" and o.get("name") == "stderr"
    )


def _execute(nb, name: str, kernel_manager) -> float:
    """Run ``nb`` in the notebooks folder; fail on the first failing cell. Returns seconds."""
    client = nbclient.NotebookClient(
        nb,
        km=kernel_manager,
        timeout=CELL_TIMEOUT,
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    t0 = time.perf_counter()
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as exc:
        pytest.fail(f"notebooks/{name}: a cell failed\n{exc}", pytrace=False)
    seconds = time.perf_counter() - t0
    print(f"notebooks/{name}: executed in {seconds:.1f} s")
    return seconds


def _images(nb) -> int:
    return sum("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)


def _bayeshead_runtime_warnings(nb) -> list[str]:
    # the package must not emit numpy RuntimeWarnings (pyproject makes them errors in tests)
    return re.findall(r"bayeshead[/\\]\S+: RuntimeWarning: .*", _stderr(nb))


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in NAMES])
def test_notebook_executes(name, kernel_manager):
    nb = jupytext.read(NOTEBOOKS / f"{name}.py")
    before = _listing(NOTEBOOKS)
    seconds = _execute(nb, name, kernel_manager)
    assert seconds < NOTEBOOK_TIMEOUT, f"notebooks/{name} took {seconds:.0f} s (limit {NOTEBOOK_TIMEOUT} s)"
    assert _listing(NOTEBOOKS) == before, f"notebooks/{name} wrote into notebooks/ (use a temporary folder)"
    assert _images(nb) > 0, f"notebooks/{name} displayed no figure"
    leaked = _bayeshead_runtime_warnings(nb)
    assert not leaked, f"notebooks/{name}: RuntimeWarnings from bayeshead: {leaked}"


def test_corpus_notebook_runs_on_another_corpus(tmp_path, kernel_manager):
    """Notebook 01 on a different corpus by changing its one path line: two emotions, some
    utterances without prosody (CCA undefined there), so the degenerate branches run."""
    from bayeshead import Corpus, save_corpus
    from bayeshead.synthetic import generate_corpus

    small = generate_corpus(n_sentences=6, emotions=("neutral", "anger"), rng=11, name="mine")
    utts = [u.replace(prosody=None) if i in (1, 4) else u for i, u in enumerate(small)]
    path = save_corpus(Corpus(utts, name="mine"), tmp_path / "mine.nc")

    nb = jupytext.read(NOTEBOOKS / "01_corpus_analysis.py")
    hits = [c for c in nb.cells if c.cell_type == "code" and CORPUS_LINE in c.source]
    assert len(hits) == 1, f"notebook 01 must set the corpus in one line: {CORPUS_LINE!r}"
    hits[0].source = hits[0].source.replace(CORPUS_LINE, f"CORPUS = Path({str(path)!r})")
    _execute(nb, "01_corpus_analysis (another corpus)", kernel_manager)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "corpus mine: 12 utterances" in text  # it really analysed the other corpus
    assert "no prosody" in text  # and reported the undefined CCA in its notes
    assert not _bayeshead_runtime_warnings(nb)
