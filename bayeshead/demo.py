"""The demo: the main job on the shipped synthetic corpus, end to end.

``bayeshead demo -o DIR`` (and ``make demo``) writes everything into one
folder and prints where it went. Each stage that exists in this version of
bayeshead runs; the report lists them.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from bayeshead._errors import InputError
from bayeshead._io import atomic_dir

SHIPPED_CORPUS = Path(__file__).resolve().parents[1] / "data_synthetic" / "corpus.nc"
SHIPPED_SEED = 2007


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def load_demo_corpus(corpus_path=None):
    """The shipped synthetic corpus, or the same corpus regenerated if it is not on disk."""
    from bayeshead.data.corpus import load_corpus

    if corpus_path is not None:
        return load_corpus(corpus_path), str(corpus_path)
    if SHIPPED_CORPUS.is_file():
        return load_corpus(SHIPPED_CORPUS), str(SHIPPED_CORPUS)
    from bayeshead.synthetic import generate_corpus

    return generate_corpus(n_sentences=40, rng=SHIPPED_SEED), f"generated (seed {SHIPPED_SEED})"


def run_demo(output, *, corpus_path=None, seed: int = 0, force: bool = False) -> Path:
    """Run every stage on the demo corpus and write the results into ``output``.

    The folder is written atomically: on failure the previous folder is kept.
    """
    output = Path(output)
    if output.exists() and not output.is_dir():
        raise InputError(f"{output}: exists and is not a folder")
    if output.exists() and any(output.iterdir()) and not force:
        raise InputError(f"{output}: output folder exists and is not empty; use --force to overwrite")
    t0 = time.perf_counter()
    corpus, source = load_demo_corpus(corpus_path)
    _say(f"[demo] corpus: {source}")
    print(corpus.format_summary())
    sections = [f"# bayeshead demo\n\nCorpus: `{source}`\n\n```\n{corpus.format_summary()}\n```\n"]
    with atomic_dir(output, force=True) as tmp:
        (tmp / "corpus_summary.json").write_text(json.dumps(corpus.summary(), indent=2) + "\n")
        sections.append(_analysis_stage(corpus, tmp))
        elapsed = time.perf_counter() - t0
        sections.append(f"\nTotal wall time: {elapsed:.1f} s\n")
        (tmp / "report.md").write_text("\n".join(s for s in sections if s))
    _say(f"[demo] wrote {output}/ (report.md and the files it lists) in {time.perf_counter() - t0:.1f} s")
    return output


def _analysis_stage(corpus, folder: Path) -> str:
    from bayeshead.analysis import table_one
    from bayeshead.analysis.plots import plot_table_one

    _say("[demo] Table I statistics per emotion")
    table = table_one(corpus)
    text = table.format()
    print(text)
    (folder / "table1.json").write_text(json.dumps(table.to_json_dict(), indent=2, allow_nan=False) + "\n")
    plot_table_one(table, folder / "table1.png")
    return f"## Corpus statistics (paper Table I)\n\n```\n{text}\n```\n\n![Table I](table1.png)\n\nJSON: `table1.json`\n"
