"""The demo end to end (what ``make demo`` runs): every stage's files exist and are what the report says."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from bayeshead.bayes.calibration import load_calibration
from bayeshead.data.motion_io import read_plain_csv
from bayeshead.demo import run_demo
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer


def check_markdown_renders(text: str) -> None:
    """Every pipe table of ``text`` renders as an HTML table with all its rows, every image as <img>.

    Rendered with markdown-it-py (CommonMark with GitHub's table extension),
    the way GitHub and most viewers show the report.
    """
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(text)
    tables = [t for t in tokens if t.type == "table_open"]
    separators = [ln for ln in text.splitlines() if re.fullmatch(r"\|(\s*:?-+:?\s*\|)+", ln.strip())]
    assert len(tables) == len(separators), f"{len(separators)} table separators but {len(tables)} tables render"
    for t in tables:  # a table's source lines, from its header through its last row, are all pipe rows
        first, last = t.map
        block = text.splitlines()[first:last]
        assert all(ln.lstrip().startswith("|") for ln in block), block
    rows_in_source = sum(1 for ln in text.splitlines() if ln.lstrip().startswith("|")) - len(separators)
    rows_rendered = sum(1 for t in tokens if t.type == "tr_open")
    assert rows_rendered == rows_in_source, f"{rows_in_source} table rows in the source, {rows_rendered} render"
    html = md.render(text)
    assert html.count("<img ") == len(re.findall(r"!\[[^\]]*\]\([^)]+\)", text))


def test_markdown_check_catches_a_broken_table():
    good = "| a | b |\n|---|---|\n| 1 | 2 |\n"
    check_markdown_renders(good)
    with pytest.raises(AssertionError):
        check_markdown_renders("| a | b |\n|---|---|\n![x](x.png)\n| 1 | 2 |\n")


@pytest.mark.slow
def test_demo_writes_the_report_and_everything_it_lists(tmp_path, capsys):
    out = run_demo(tmp_path / "demo", seed=0)
    err = capsys.readouterr().err
    assert "calibrate alpha" in err and str(out) in err
    report = (out / "report.md").read_text()
    check_markdown_renders(report)
    assert err.count("warning") <= 1, err  # the chains' diagnostics: one line, not one per parameter
    assert ("Diagnostics pass" in report) != ("convergence checks fail" in report)
    for section in ("Corpus statistics", "Model", "Calibration posterior", "Evaluation", "Synthesized takes",
                    "Posterior predictive checks"):
        assert f"## {section}" in report
    for link in re.findall(r"\]\(([^)]+)\)", report):  # every picture the report shows exists
        assert (out / link).is_file() and (out / link).stat().st_size > 0, link
    model = HeadMotionSynthesizer.load(out / "model")
    cal = load_calibration(out / "model" / "calibration.nc", model_id=model.model_id_)
    assert set(cal.emotions) == set(model.emotions_)
    js = json.loads((out / "calibration.json").read_text())
    assert set(js["emotions"]) == set(model.emotions_) and js["n_steps"] == 2000
    takes = sorted((out / "takes").iterdir())
    assert len(takes) == len(model.emotions_)
    for folder in takes:
        for i in range(5):
            times, angles = read_plain_csv(folder / f"take_{i}.csv")
            assert angles.shape[1] == 3 and np.all(np.isfinite(angles))
        assert (folder / "take_0.bvh").is_file() and (folder / "takes.png").is_file()
