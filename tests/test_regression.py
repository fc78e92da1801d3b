"""Synthetic-corpus regression suite: end-to-end metrics against tests/regression/reference.json.

Tolerance per metric: the mean over two fresh evaluation seeds minus the
reference mean (over n_ref seeds) has standard deviation
sd * sqrt(1/2 + 1/n_ref), with sd the measured seed-to-seed spread; it must
lie within 4.5 of those. A metric with no seed-to-seed variation (the KLDR:
the fit is deterministic) must match to 1e-6 relative. With ~40 metrics, 4.5
sd keeps the suite's false-alarm rate near 1e-4 (Bonferroni, Gaussian), while
a change that shifts a metric by more than about 3.5 seed-to-seed sd fails.
Regenerate the reference with ``tests/regression/make_reference.py`` after a
deliberate change.
"""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "regression"
sys.path.insert(0, str(HERE))
from metrics import fitted_model, metrics  # noqa: E402


def test_metrics_match_reference():
    ref = json.loads((HERE / "reference.json").read_text())
    model, corpus = fitted_model()
    runs = [metrics(model, corpus, s) for s in (7, 8)]  # not among the reference seeds (1000+)
    assert set(runs[0]) == set(ref["metrics"]), "metric names changed: regenerate the reference"
    failures = []
    n_ref = ref["n_seeds"]
    for name, r in ref["metrics"].items():
        value = float(np.mean([run[name] for run in runs]))
        if r["sd"] == 0:
            ok = value == pytest.approx(r["mean"], rel=1e-6, abs=1e-12)
            tol = 1e-6 * abs(r["mean"])
        else:
            tol = 4.5 * r["sd"] * np.sqrt(1 / 2 + 1 / n_ref)
            ok = abs(value - r["mean"]) <= tol
        if not ok:
            failures.append(f"{name}: {value:.5g} vs reference {r['mean']:.5g} (tolerance {tol:.3g})")
    assert not failures, "\n".join(failures)
