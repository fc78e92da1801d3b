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


@pytest.mark.slow
def test_demo_writes_the_report_and_everything_it_lists(tmp_path, capsys):
    out = run_demo(tmp_path / "demo", seed=0)
    err = capsys.readouterr().err
    assert "SHORT chains" in err and str(out) in err
    report = (out / "report.md").read_text()
    for section in ("Corpus statistics", "Model", "Calibration posterior", "Evaluation", "Synthesized takes",
                    "Posterior predictive checks"):
        assert f"## {section}" in report
    for link in re.findall(r"\]\(([^)]+)\)", report):  # every picture the report shows exists
        assert (out / link).is_file() and (out / link).stat().st_size > 0, link
    model = HeadMotionSynthesizer.load(out / "model")
    cal = load_calibration(out / "model" / "calibration.nc", model_id=model.model_id_)
    assert set(cal.emotions) == set(model.emotions_)
    js = json.loads((out / "calibration.json").read_text())
    assert set(js["emotions"]) == set(model.emotions_) and js["n_steps"] == 500
    takes = sorted((out / "takes").iterdir())
    assert len(takes) == len(model.emotions_)
    for folder in takes:
        for i in range(5):
            times, angles = read_plain_csv(folder / f"take_{i}.csv")
            assert angles.shape[1] == 3 and np.all(np.isfinite(angles))
        assert (folder / "take_0.bvh").is_file() and (folder / "takes.png").is_file()
