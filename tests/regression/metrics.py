"""End-to-end metrics of the synthetic-corpus regression suite (shared by the test and the script)."""
from __future__ import annotations

import numpy as np

from bayeshead.analysis.statistics import mean_range, motion_coefficient, velocity_stats
from bayeshead.data.corpus import Corpus
from bayeshead.demo import load_demo_corpus
from bayeshead.evaluation.evaluate import evaluate
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

SPLIT_SEED = 0


ROUNDING = 2.0**-24
"""Relative size of the perturbation of :func:`fitted_model`: half a float32 ulp."""


def fitted_model(perturbation: int | None = None):
    """The default model fitted on the shipped corpus's training split, and the corpus.

    ``perturbation``: a seed; the training prosody is multiplied by ``1 + ROUNDING * N(0, 1)``
    before the fit, a rounding-sized change (pomegranate fits in float32, where about half of
    the values then move by one ulp) that stands in for another machine's arithmetic (another
    CPU's kernels sum in another order). The spread of a metric over such fits is how far the
    fit's rounding alone moves it.
    """
    corpus = load_demo_corpus()[0]
    train, _ = corpus.split(test_fraction=0.25, rng=SPLIT_SEED)
    if perturbation is not None:
        g = np.random.default_rng(perturbation)
        train = Corpus([u.replace(prosody=u.prosody * (1 + ROUNDING * g.standard_normal(u.prosody.shape))) for u in train])
    return HeadMotionSynthesizer(rng=SPLIT_SEED).fit(train), corpus


def metrics(model, corpus, seed: int) -> dict[str, float]:
    """Flat dict of named metrics for one evaluation seed (noise and baselines)."""
    ev = evaluate(model, corpus, rng=seed, protocol=False)  # the Table II keys only: the protocol has its own tests
    out = {}
    for e, r in ev.emotions.items():
        out[f"{e}.cca_synth_mean"] = float(np.mean(r.cca_synth))
        out[f"{e}.cca_baseline_mean"] = float(np.mean(r.cca_baseline))
        for key in ("motion_coefficient", "range"):
            for d, name in enumerate(("pitch", "yaw", "roll")):
                out[f"{e}.synth_{key}.{name}"] = float(r.stats_synth[key][d])
        out[f"{e}.synth_velocity_mean"] = float(r.stats_synth["velocity_mean"])
    out["kldr.mean_offdiagonal"] = float(ev.kldr.sum() / (ev.kldr.size - ev.kldr.shape[0] * ev.kldr.shape[1]))
    return out


__all__ = ["fitted_model", "metrics", "SPLIT_SEED", "ROUNDING", "mean_range", "motion_coefficient", "velocity_stats"]
