"""Synthetic-corpus regression suite: end-to-end metrics against tests/regression/reference.json.

Tolerance per metric: the mean over two fresh evaluation seeds minus the
reference mean (over n_ref seeds) has standard deviation
sd * sqrt(1/2 + 1/n_ref), with sd the measured seed-to-seed spread; it must
lie within 4.5 of those. With ~40 metrics, 4.5 sd keeps the suite's
false-alarm rate near 1e-4 (Bonferroni, Gaussian), while a change that
shifts a metric by more than about 3.5 seed-to-seed sd fails.

The tolerance never falls below ``FLOOR`` (1e-6) relative. The KLDR has no
seed-to-seed variation (the fit is deterministic): its "sd" is rounding
noise (~1e-15), and the reference was made on another machine, whose CPU,
BLAS kernel and thread count change the last bits of the float64 sums.
The HMM parameters pass through pomegranate's float32, so one such bit can
move a parameter by one float32 ulp (6e-8 relative); 1e-6 is about 16 of
those, far below any change of the method (the KLDR moves by percents).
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

FLOOR = 1e-6  # relative; see the module docstring


@pytest.mark.reproducibility
def test_metrics_match_reference():
    ref = json.loads((HERE / "reference.json").read_text())
    model, corpus = fitted_model()
    runs = [metrics(model, corpus, s) for s in (7, 8)]  # not among the reference seeds (1000+)
    assert set(runs[0]) == set(ref["metrics"]), "metric names changed: regenerate the reference"
    failures = []
    n_ref = ref["n_seeds"]
    for name, r in ref["metrics"].items():
        value = float(np.mean([run[name] for run in runs]))
        tol = max(4.5 * r["sd"] * np.sqrt(1 / 2 + 1 / n_ref), FLOOR * abs(r["mean"]), 1e-12)
        if not abs(value - r["mean"]) <= tol:
            failures.append(f"{name}: {value:.5g} vs reference {r['mean']:.5g} (tolerance {tol:.3g})")
    assert not failures, "\n".join(failures)
