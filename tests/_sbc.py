"""Simulation-based calibration of the calibration (Talts et al. 2018), shared by two test files.

The plain and the discrepancy variants take about five minutes each; in
files of their own, ``pytest -n 2 --dist loadfile`` (``make test``) can run
them on different workers.
"""
from __future__ import annotations

import numpy as np
from scipy import stats

from bayeshead.bayes.calibration import Prior, sample_posterior, to_theta
from bayeshead.bayes.simulator import STATISTICS, build_simulator, emotion_sentences
from bayeshead.demo import load_demo_corpus
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

N_STATS = len(STATISTICS)


def small_model():
    """The small model of tests/test_calibration.py (2 emotions x 8 sentences, K = 8), and its corpus."""
    demo = load_demo_corpus()[0]
    corpus = demo.select(sentence=demo.sentences[:8], emotion=["neutral", "anger"])
    return HeadMotionSynthesizer(n_clusters=8, rng=0).fit(corpus), corpus


def observed_from_model(sim_paths, means, cov, theta, rng, **base):
    """The statistics of one synthesis at theta with fresh noise (not the simulator's draws)."""
    fresh = build_simulator(sim_paths, means, cov, n_replicates=1, rng=rng, surrogate=False, **base)
    return fresh.simulate(theta[None], exact=True)[0, 0]


def check_simulation_based_calibration(small, discrepancy):
    """Talts et al. (2018): theta drawn from the prior, data from the model with fresh noise (times
    exp(delta eps) with the discrepancy), posterior by emcee; the rank of each true parameter among
    L = 19 posterior draws (picked at random from the thinned chain) is uniform on 0..19. Chi-square
    on 5 bins of 4 ranks over 60 trials (12 expected per bin), p > 0.001 for every parameter."""
    model, corpus = small
    sents = emotion_sentences(model, corpus, "neutral")
    paths, base = sents.paths[:6], {"poses": sents.poses[:6], "step": sents.step}
    prior = Prior(discrepancy_scale=discrepancy)
    n_trials, n_draws = 60, 19
    ranks = np.zeros((n_trials, prior.ndim), dtype=int)
    for t in range(n_trials):
        gen = np.random.default_rng([1802, t])  # trials independent of how many draws the others used
        truth = to_theta(prior.sample(1, rng=gen))[0]
        obs = observed_from_model(paths, model.means_, model.covariances_, truth[:4], gen, **base)
        if discrepancy is not None:
            obs = obs * np.exp(truth[4] * gen.standard_normal(N_STATS))
        sim = build_simulator(paths, model.means_, model.covariances_, n_replicates=20, rng=gen, **base)
        post = sample_posterior(sim, obs, prior=prior, n_walkers=16, n_steps=500, thin=5, rng=gen)
        flat = post.samples.reshape(-1, prior.ndim)
        pick = flat[gen.choice(flat.shape[0], size=n_draws, replace=False)]
        ranks[t] = np.sum(pick < truth, axis=0)
    for j, name in enumerate(prior.names):
        counts = np.bincount(ranks[:, j] // 4, minlength=5)
        p = stats.chisquare(counts).pvalue
        print(f"SBC {name}: rank counts {counts.tolist()}, chi-square p = {p:.3g}")
        assert p > 1e-3, f"{name}: rank counts {counts.tolist()}, chi-square p = {p:.2g}"
