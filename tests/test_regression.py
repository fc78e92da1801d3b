"""Synthetic-corpus regression suite: end-to-end metrics against tests/regression/reference.json.

Tolerance per metric: the mean over two fresh evaluation seeds minus the
reference mean (over n_ref seeds) has two parts. The evaluation's Monte
Carlo part has standard deviation sd * sqrt(1/2 + 1/n_ref), with sd the
measured seed-to-seed spread. The fit's rounding part: the fit is
deterministic on one machine, but the reference was made on another, whose
CPU kernels (torch's in pomegranate, OpenBLAS's) round differently, and
pomegranate's float32 EM carries such differences through its iterations.
Each machine's fit is one draw of that rounding, so the difference has
sd sqrt(2) * rounding_sd, with rounding_sd the measured spread over fits
whose training prosody was perturbed by half a float32 ulp. The difference
must lie within 4.5 of the combined sd. With ~40 metrics, 4.5 sd keeps the
suite's false-alarm rate near 1e-4 (Bonferroni, Gaussian), while a change
that shifts a metric by more than about 3.5 sd fails.

The rounding part matters for the KLDR, which has no seed-to-seed variation:
its rounding_sd is about 2e-5 relative, where the method's changes move it
by percents. (A fixed floor of 1e-6 relative, used before, failed on an AMD
EPYC against a reference made on a Xeon: 8.6e-6 relative apart, 0.4 rounding
sd.) The tolerance never falls below ``FLOOR`` (1e-6) relative. Regenerate
the reference with ``tests/regression/make_reference.py`` after a deliberate
change.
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
        sd = np.sqrt(r["sd"] ** 2 * (1 / 2 + 1 / n_ref) + 2 * r["rounding_sd"] ** 2)
        tol = max(4.5 * sd, FLOOR * abs(r["mean"]), 1e-12)
        if not abs(value - r["mean"]) <= tol:
            failures.append(f"{name}: {value:.5g} vs reference {r['mean']:.5g} (tolerance {tol:.3g})")
    assert not failures, "\n".join(failures)
