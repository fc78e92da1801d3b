"""Calibration of (alpha, gains) by Bayesian synthetic likelihood: simulator, likelihood, emcee, files.

Fast tests use a toy codebook (4 clusters) and a small model (2 emotions x
8 sentences); the statistical validations (parameter recovery, the shipped
corpus) are marked slow. The simulation-based calibration is in
tests/test_calibration_sbc_*.py (tests/_sbc.py), one file per variant, so
that the two five-minute runs can go to different workers.
"""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy import special, stats

from bayeshead._errors import FileFormatError, InputError
from bayeshead.analysis.statistics import mean_range, motion_coefficient, velocity_stats
from bayeshead.bayes.calibration import (
    Calibration,
    CalibrationWarning,
    LogPosterior,
    Prior,
    calibrate,
    load_calibration,
    load_calibration_draws,
    sample_posterior,
    synthetic_log_likelihood,
    to_theta,
    to_u,
)
from bayeshead.bayes.simulator import (
    MIN_REPLICATES,
    PARAMETERS,
    STATISTICS,
    build_simulator,
    corpus_statistics,
    emotion_sentences,
    single_thread_blas,
    surrogate_error,
)
from bayeshead.demo import load_demo_corpus
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
from bayeshead.synthesis.trajectory import apply_amplitude, synthesize_trajectory

from _sbc import observed_from_model, small_model

N_STATS = len(STATISTICS)


# ---------------------------------------------------------------------------
# helpers and fixtures


def toy_codebook():
    """Four clusters with correlated, unequal covariances (degrees, degrees^2)."""
    means = np.array([[-6.0, 1.0, -1.0], [0.0, 0.0, 0.0], [5.0, -2.0, 1.0], [10.0, 2.0, 2.0]])
    sd = np.array([[2.0, 1.5, 1.0], [1.0, 1.0, 1.2], [1.5, 1.0, 1.0], [2.5, 1.2, 1.5]])
    mix = np.array([[1.0, 0.3, 0.0], [0.0, 1.0, 0.2], [0.1, 0.0, 1.0]])
    return means, np.stack([mix @ np.diag(s**2) @ mix.T for s in sd])


def toy_paths(rng, n: int = 4, lengths=(180, 320)):
    """Piecewise-constant cluster paths at 120 Hz, segments of 20-70 frames."""
    paths = []
    for _ in range(n):
        n_frames = int(rng.integers(*lengths))
        path, k = [], int(rng.integers(4))
        while len(path) < n_frames:
            path += [k] * int(rng.integers(20, 70))
            k = (k + int(rng.integers(1, 4))) % 4
        paths.append(np.asarray(path[:n_frames]))
    return paths


def prior_thetas(rng, n: int, *, alpha=(0.0, 3.0)):
    return np.column_stack([rng.uniform(*alpha, n), np.exp(rng.normal(0.0, 0.5, (n, 3)))])


@pytest.fixture(scope="module")
def toy():
    means, cov = toy_codebook()
    paths = toy_paths(np.random.default_rng(11))
    return paths, means, cov


@pytest.fixture(scope="module")
def toy_sim(toy):
    paths, means, cov = toy
    return build_simulator(paths, means, cov, n_replicates=MIN_REPLICATES, rng=5)


@pytest.fixture(scope="module")
def demo_corpus():
    return load_demo_corpus()[0]


@pytest.fixture(scope="module")
def small():
    """A small model (2 emotions x 8 sentences, K = 8) and its corpus; every sentence is training data."""
    return small_model()


@pytest.fixture(scope="module")
def small_paper(small):
    """The paper's method on the same sentences."""
    corpus = small[1]
    return HeadMotionSynthesizer(n_clusters=8, method="paper", rng=0).fit(corpus), corpus


@pytest.fixture
def keep_global_state():
    """Tests that set numpy's global state put it back."""
    state = np.random.get_state()
    yield
    np.random.set_state(state)


# ---------------------------------------------------------------------------
# simulator


def test_exact_statistics_are_the_pipeline_and_the_analysis_module(toy, rng):
    """Cross-check: each (theta, replicate) synthesized independently (synthesize_trajectory with
    its own alpha argument, apply_amplitude), then the analysis module's Table I functions."""
    paths, means, cov = toy
    sim = build_simulator(paths, means, cov, n_replicates=3, rng=rng, surrogate=False)
    theta = np.array([[0.7, 1.3, 0.6, 1.0], [2.2, 0.8, 1.1, 1.6]])
    got = sim.simulate(theta, exact=True)
    assert got.shape == (2, 3, N_STATS)
    for i, (alpha, *gains) in enumerate(theta):
        for r in range(3):
            motions = [
                apply_amplitude(
                    synthesize_trajectory(p, means, cov, alpha=alpha, standard_normal=e[r]).angles, np.asarray(gains)
                )
                for p, e in zip(sim.paths, sim.standard_normals)
            ]
            vel = velocity_stats(motions)
            want = np.r_[motion_coefficient(motions), mean_range(motions), vel.mean, vel.std]
            np.testing.assert_allclose(got[i, r], want, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(corpus_statistics(motions), want, rtol=1e-12)


def test_surrogate_matches_the_exact_pipeline(toy_sim, rng):
    """Negligible means: at most a fifth of the Monte Carlo error of the replicate mean, sd / sqrt(R)
    (for alpha >= 0.1, where the posterior of a noisy corpus lies). Below alpha = 0.1 the replicate
    spread vanishes with alpha, so the bound there is relative to the statistic itself."""
    with single_thread_blas():
        err = surrogate_error(toy_sim, prior_thetas(rng, 16, alpha=(0.1, 3.0)))
    assert err.n_theta == 16
    assert np.all(err.max_relative_sd <= 0.2 / math.sqrt(toy_sim.n_replicates)), err.format()
    small_alpha = prior_thetas(rng, 6, alpha=(0.0, 0.1))
    exact = toy_sim.simulate(small_alpha, exact=True)
    approx = toy_sim.simulate(small_alpha)
    assert np.max(np.abs(approx - exact) / exact) < 1e-3


def test_surrogate_is_exact_in_the_gains_where_they_separate(toy_sim):
    """Motion coefficients and ranges scale by the gain of their angle, with no interpolation in it."""
    base = toy_sim.simulate([[1.2, 1.0, 1.0, 1.0]])
    scaled = toy_sim.simulate([[1.2, 2.0, 0.5, 3.0]])
    gains = np.array([2.0, 0.5, 3.0, 2.0, 0.5, 3.0])
    np.testing.assert_allclose(scaled[..., :6], base[..., :6] * gains, rtol=1e-12)


def test_replicate_subset_and_input_errors(toy_sim, rng):
    theta = prior_thetas(rng, 5, alpha=(0.2, 2.5))
    idx = rng.integers(toy_sim.n_replicates, size=5)
    full = toy_sim.simulate(theta)
    np.testing.assert_allclose(toy_sim.simulate(theta, replicates=idx), full[np.arange(5), idx], rtol=1e-12)
    exact = toy_sim.simulate(theta[:2], exact=True, replicates=idx[:2])
    np.testing.assert_allclose(exact, toy_sim.simulate(theta[:2], exact=True)[np.arange(2), idx[:2]], rtol=1e-12)
    with pytest.raises(InputError, match="outside the surrogate's domain"):
        toy_sim.simulate([[3.5, 1.0, 1.0, 1.0]])
    with pytest.raises(InputError, match=">= 0"):
        toy_sim.simulate([[1.0, -1.0, 1.0, 1.0]])
    with pytest.raises(InputError, match=r"\(n, 4\)"):
        toy_sim.simulate(np.ones((2, 3)))
    with pytest.raises(InputError, match="replicates"):
        toy_sim.simulate(theta, replicates=np.full(5, toy_sim.n_replicates))


# ---------------------------------------------------------------------------
# synthetic likelihood


def test_synthetic_likelihood_is_a_gaussian_density(rng):
    """Cross-check against scipy's multivariate normal at the sample mean and covariance."""
    x = rng.normal(size=(3, 15, 4)) * np.array([1.0, 2.0, 0.5, 3.0]) + 1.0
    obs = np.array([1.5, 0.0, 1.2, 3.0])
    for inflate, debias, c in ((False, False, 1.0), (True, False, 1.0 + 1.0 / 15), (True, True, (1.0 + 1.0 / 15) * 14 / 9)):
        got = synthetic_log_likelihood(
            x, obs, ridge=0.0, inflate=inflate, debias=debias, extra_variance=np.array([0.0, 0.1, 0.3])
        )
        for i, extra in enumerate((0.0, 0.1, 0.3)):
            cov = c * np.cov(x[i], rowvar=False) + extra * np.eye(4)
            want = stats.multivariate_normal(x[i].mean(axis=0), cov).logpdf(obs)
            assert got[i] == pytest.approx(want, rel=1e-10)


def _expected_plugin_loglik(resid, cov, n_rep, c):
    """E[log N(s | xbar, c S)] over R iid N(mu, Sigma) draws (Wishart moments):
    E log|S| = log|Sigma| + sum_{i=1}^{d} psi((R - i) / 2) + d log(2 / (R - 1)),
    E S^-1 = (R - 1) / (R - d - 2) Sigma^-1, and s - xbar ~ N(s - mu, Sigma / R) independent of S."""
    d = resid.size
    inv = np.linalg.inv(cov)
    e_logdet = np.linalg.slogdet(cov)[1] + special.digamma((n_rep - np.arange(1, d + 1)) / 2).sum() + d * math.log(2 / (n_rep - 1))
    e_quad = (n_rep - 1) / (n_rep - d - 2) * (resid @ inv @ resid + d / n_rep)
    return -0.5 * (d * math.log(2 * math.pi) + d * math.log(c) + e_logdet + e_quad / c)


@pytest.mark.parametrize("corrected", [False, True], ids=["plug-in", "corrected"])
def test_synthetic_likelihood_approaches_the_true_one_in_a_gaussian_model(corrected, rng):
    """A toy simulator whose statistics are exactly N(mu, Sigma). The mean of the BSL estimate over
    M independent replicate sets matches its analytic expectation within 4.5 Monte Carlo standard
    errors (sd / sqrt(M): a false alarm about 1e-5 per R), and that expectation tends to the true
    log-likelihood as R grows (bias O(d^2 / R)). Both the plain plug-in estimate and the default
    one (covariance times (1 + 1/R) (R - 1) / (R - d - 2))."""
    d = 5
    a = rng.normal(size=(d, d))
    cov = a @ a.T + d * np.eye(d)
    mu = rng.normal(size=d)
    obs = mu + np.linalg.cholesky(cov) @ rng.normal(size=d)
    true = stats.multivariate_normal(mu, cov).logpdf(obs)
    n_sets = 4000

    def scale(n_rep):
        return (1 + 1 / n_rep) * (n_rep - 1) / (n_rep - d - 2) if corrected else 1.0

    biases = []
    for n_rep in (10, 30, 100, 400):
        x = mu + rng.normal(size=(n_sets, n_rep, d)) @ np.linalg.cholesky(cov).T
        ll = synthetic_log_likelihood(x, obs, ridge=0.0, inflate=corrected, debias=corrected)
        want = _expected_plugin_loglik(obs - mu, cov, n_rep, scale(n_rep))
        assert abs(ll.mean() - want) < 4.5 * ll.std(ddof=1) / math.sqrt(n_sets)
        biases.append(abs(want - true))
    assert np.all(np.diff(biases) < 0)
    assert abs(_expected_plugin_loglik(obs - mu, cov, 10**6, scale(10**6)) - true) < 1e-3


def test_synthetic_likelihood_degenerate_cases_are_minus_infinity(rng):
    x = rng.normal(size=(4, 12, 3))
    x[1, 3, 0] = np.nan  # a non-finite statistic
    x[2] = x[2, :1]  # identical replicates: singular covariance
    ll = synthetic_log_likelihood(x, np.zeros(3))
    assert np.isfinite(ll[[0, 3]]).all()
    assert ll[1] == -np.inf and ll[2] == -np.inf
    # the discrepancy makes the identical-replicate case proper again
    assert np.isfinite(synthetic_log_likelihood(x[2], np.zeros(3), extra_variance=0.01))
    with pytest.raises(InputError, match="at least 6"):
        synthetic_log_likelihood(rng.normal(size=(4, 3)), np.zeros(3))


# ---------------------------------------------------------------------------
# prior and posterior


@pytest.mark.parametrize("kind", ["uniform", "halfnormal"])
def test_prior_draws_follow_its_density(kind, rng):
    """KS tests of each coordinate of prior draws against its distribution (p > 1e-3 each)."""
    prior = Prior(alpha=kind, alpha_scale=3.0 if kind == "uniform" else 1.0)
    u = prior.sample(4000, rng=rng)
    assert u.shape == (4000, 5) and np.all(np.isfinite(prior.log_prob(u)))
    if kind == "uniform":
        alpha_cdf = stats.uniform(0, 3).cdf
    else:  # half-normal truncated at 4 scales
        alpha_cdf = lambda x: stats.halfnorm.cdf(x) / stats.halfnorm.cdf(4.0)  # noqa: E731
    assert stats.kstest(u[:, 0] ** 2, alpha_cdf).pvalue > 1e-3
    for j in (1, 2, 3):
        assert stats.kstest(u[:, j], stats.norm(0, 0.5).cdf).pvalue > 1e-3
    assert stats.kstest(u[:, 4], stats.halfnorm(scale=0.2).cdf).pvalue > 1e-3
    # normalised: the density of sqrt(alpha) (the others held at 0, their log densities removed) integrates to one
    grid = np.linspace(0, math.sqrt(prior.upper), 20001)
    pts = np.zeros((grid.size, 5))
    pts[:, 0] = grid
    others = 3 * stats.norm(0, 0.5).logpdf(0) + stats.halfnorm(scale=0.2).logpdf(0)
    assert np.trapezoid(np.exp(prior.log_prob(pts) - others), grid) == pytest.approx(1.0, rel=1e-3)


@pytest.mark.parametrize("kind", ["uniform", "halfnormal"])
def test_prior_quantiles_match_its_draws(kind, rng):
    """Exact prior quantiles against the empirical ones of 20000 draws: the empirical q-quantile's
    standard error is sqrt(q (1 - q) / n) / f(x_q); 5 of them (with the density estimated from the draws)."""
    prior = Prior(alpha=kind, alpha_scale=3.0 if kind == "uniform" else 1.0)
    n, qs = 20000, np.array([0.05, 0.5, 0.95])
    theta = to_theta(prior.sample(n, rng=rng))
    exact = prior.quantile(qs)
    assert exact.shape == (3, prior.ndim)
    for j in range(prior.ndim):
        x = np.sort(theta[:, j])
        emp = np.quantile(x, qs)
        h = 0.02  # density at the quantile from the fraction of draws within +- h (in probability)
        dens = 2 * h / (np.quantile(x, np.minimum(qs + h, 1)) - np.quantile(x, np.maximum(qs - h, 0)))
        se = np.sqrt(qs * (1 - qs) / n) / dens
        assert np.all(np.abs(emp - exact[:, j]) < 5 * se), (prior.names[j], emp, exact[:, j])
    with pytest.raises(InputError, match="q: expected probabilities"):
        prior.quantile([1.5])


def test_prior_rejects_bad_settings_and_is_zero_outside_its_support():
    with pytest.raises(InputError, match="prior.alpha"):
        Prior(alpha="gamma")
    with pytest.raises(InputError, match="log_gain_sd"):
        Prior(log_gain_sd=0.0)
    prior = Prior(discrepancy_scale=None)
    assert prior.names == PARAMETERS
    lp = prior.log_prob([[-0.1, 0, 0, 0], [3.01, 0, 0, 0], [1.0, 40.0, 0, 0], [np.nan, 0, 0, 0], [1.0, 0, 0, 0]])
    assert np.all(lp[:4] == -np.inf) and np.isfinite(lp[4])
    np.testing.assert_allclose(to_theta(to_u([[1.0, 2.0, 0.5, 1.0]])), [[1.0, 2.0, 0.5, 1.0]])


def test_log_posterior_rejects_instead_of_failing(toy_sim):
    """-inf, never NaN or an exception: outside the support, NaN coordinates, alpha ~ 0 without a
    discrepancy (replicates identical up to rounding: a singular covariance)."""
    obs = toy_sim.simulate([[1.0, 1.0, 1.0, 1.0]])[0, 0]
    plain = LogPosterior(toy_sim, obs, Prior(discrepancy_scale=None))
    lp = plain(np.array([[1.0, 0, 0, 0], [1e-9, 0, 0, 0], [0.0, 0, 0, 0], [-1.0, 0, 0, 0], [np.nan, 0, 0, 0], [1.0, 1e3, 0, 0]]))
    assert np.isfinite(lp[0]) and np.all(lp[1:] == -np.inf)
    robust = LogPosterior(toy_sim, obs, Prior())
    assert np.isfinite(robust(np.array([[1e-9, 0, 0, 0, 0.1]]))).all()
    assert robust(np.array([[0.5, 0, 0, 0, -0.1]]))[0] == -np.inf
    with pytest.raises(InputError, match="positive"):
        LogPosterior(toy_sim, -obs, Prior())


def test_discrepancy_keeps_a_misspecified_fit_near_the_data(toy_sim):
    """Observed statistics no theta can produce (the ranges 30 % below what the motion coefficients
    imply). The discrepancy detects the misfit (its 5 % quantile is well above 0), and the fit it
    gives reproduces the statistics better (RMS relative error at the posterior median) than plain
    synthetic likelihood, which chases replicate variance instead (large alpha)."""
    obs = toy_sim.simulate([[1.0, 1.0, 1.0, 1.0]])[0].mean(axis=0)
    obs[3:6] *= 0.7
    rms = {}
    for name, prior in (("robust", Prior()), ("plain", Prior(discrepancy_scale=None))):
        post = sample_posterior(toy_sim, obs, prior=prior, n_walkers=12, n_steps=400, rng=3)
        flat = post.samples.reshape(-1, prior.ndim)
        fit = toy_sim.simulate(np.median(flat[:, :4], axis=0)[None])[0].mean(axis=0)
        rms[name] = np.sqrt(np.mean((fit / obs - 1) ** 2))
        if name == "robust":
            assert np.quantile(flat[:, 4], 0.05) > 0.05
    assert rms["robust"] < rms["plain"], rms


def test_sampling_is_seeded_by_our_rng_only(toy_sim, keep_global_state):
    """emcee's RandomState comes from our Generator: the same seed gives identical chains whatever
    numpy's global state is, another seed different ones, and the global state is left as it was."""
    obs = toy_sim.simulate([[0.8, 1.2, 0.9, 1.0]])[0, 0]
    runs = []
    for global_seed, seed in ((1, 3), (2, 3), (1, 4)):
        np.random.seed(global_seed)
        before = np.random.get_state()
        runs.append(sample_posterior(toy_sim, obs, n_walkers=12, n_steps=40, rng=seed))
        after = np.random.get_state()
        assert before[0] == after[0] and np.array_equal(before[1], after[1]) and before[2:] == after[2:]
    np.testing.assert_array_equal(runs[0].samples, runs[1].samples)
    np.testing.assert_array_equal(runs[0].predictive, runs[1].predictive)
    assert not np.array_equal(runs[0].samples, runs[2].samples)
    assert runs[0].samples.shape == (12, 30, 5) and runs[0].predictive.shape == (12, 30, N_STATS)
    assert np.all(np.isfinite(runs[0].log_prob)) and runs[0].accepted.any()


# ---------------------------------------------------------------------------
# the simulator simulates what the model synthesizes


@pytest.mark.parametrize("which", ["small", "small_paper"])
def test_simulator_replicates_are_the_models_syntheses(which, request):
    """A replicate with R = 1 draws its standard normals as synthesize() does from the same seed, so
    at gains 1 its statistics are those of model.synthesize(alpha, rng=seed), bit for bit up to the
    order of the pooled sums; with gains, those of apply_amplitude of it. This holds for either method:
    the base poses (the MMSE regression output, or the cluster means), the path's noise covariances
    and the model's key-point spacing all reach the simulator."""
    model, corpus = request.getfixturevalue(which)
    sents = emotion_sentences(model, corpus, "anger")
    assert sents.step == model.key_step_ == (10 if model.method == "regression" else 20)
    for i in (0, 3):
        u = corpus[sents.utterance_ids[i]]
        base = model.base_trajectory(u.prosody, "anger", speaker=u.speaker, n_frames=u.motion.shape[0])
        assert sents.poses[i].tobytes() == base.poses.tobytes() and sents.paths[i].tobytes() == base.clusters.tobytes()
        sim = build_simulator(
            sents.paths[i : i + 1], model.means_, model.covariances_, poses=sents.poses[i : i + 1], step=sents.step,
            n_replicates=1, rng=41, surrogate=False,
        )
        theta = np.array([[0.7, 1.0, 1.0, 1.0], [1.3, 1.2, 0.8, 1.1]])
        got = sim.simulate(theta, exact=True)[:, 0]
        for th, stats in zip(theta, got):
            syn = model.synthesize(u.prosody, "anger", speaker=u.speaker, n_frames=u.motion.shape[0], alpha=th[0], rng=41)
            np.testing.assert_allclose(stats, corpus_statistics([apply_amplitude(syn.angles, th[1:])]), rtol=1e-10)
    if model.method == "paper":  # the paper's base is the cluster means along the path: poses may be left out
        plain = build_simulator(sents.paths, model.means_, model.covariances_, n_replicates=2, rng=41, step=20)
        given = build_simulator(sents.paths, model.means_, model.covariances_, poses=sents.poses, n_replicates=2, rng=41)
        for exact in (True, False):
            assert plain.simulate(theta, exact=exact).tobytes() == given.simulate(theta, exact=exact).tobytes()


def test_simulator_pose_errors(toy):
    paths, means, cov = toy
    with pytest.raises(InputError, match="poses: expected one base pose path per sentence"):
        build_simulator(paths, means, cov, poses=[means[p] for p in paths[:-1]], surrogate=False)
    with pytest.raises(InputError, match=r"poses\[1\]: expected finite poses of shape"):
        build_simulator(paths, means, cov, poses=[means[p] for p in paths[:1]] + [means[paths[1]][:-1]] + [
            means[p] for p in paths[2:]], surrogate=False)
    with pytest.raises(InputError, match="means: expected cluster means"):
        build_simulator(paths, None, cov, surrogate=False)
    # with poses, the means are not needed
    sim = build_simulator(paths, None, cov, poses=[means[p] for p in paths], n_replicates=2, rng=1, surrogate=False)
    ref = build_simulator(paths, means, cov, n_replicates=2, rng=1, surrogate=False)
    theta = [[0.8, 1.0, 1.2, 0.9]]
    assert sim.simulate(theta, exact=True).tobytes() == ref.simulate(theta, exact=True).tobytes()


# ---------------------------------------------------------------------------
# calibrate(): the model-level API and the result


def test_calibrate_result_and_files(small, tmp_path):
    model, corpus = small
    with pytest.warns(CalibrationWarning, match="ESS"):
        cal = calibrate(model, corpus, emotions="neutral", n_walkers=12, n_steps=60, n_replicates=MIN_REPLICATES, rng=0)
    assert isinstance(cal, Calibration) and cal.emotions == ("neutral",)
    post = cal.idata.posterior
    assert set(cal.parameters) == set(PARAMETERS) | {"discrepancy"}
    assert post["alpha"].dims == ("chain", "draw", "emotion") and post.sizes["chain"] == 12
    assert post.sizes["draw"] == 60 - 15
    assert cal.idata.posterior_predictive["statistics"].shape == (12, 45, 1, N_STATS)
    sents = emotion_sentences(model, corpus, "neutral")
    np.testing.assert_allclose(cal.idata.observed_data["statistics"].sel(emotion="neutral"), sents.observed_statistics())
    assert {"lp", "accepted", "acceptance_fraction", "autocorr_time"} <= set(cal.idata.sample_stats.data_vars)
    import arviz as az

    table = az.summary(cal.idata, var_names=list(PARAMETERS))
    assert len(table) == 4
    summ = cal.summary()["neutral"]
    assert set(summ) == set(cal.parameters)
    for row in summ.values():
        assert row["q05"] <= row["mean"] <= row["q95"]
        assert {"r_hat", "ess_bulk", "ess_tail", "autocorr_time"} <= set(row)
    draws = cal.draws("neutral")
    assert draws.shape == (12 * 45, 4) and np.all(draws[:, 1:] > 0) and np.all((draws[:, 0] >= 0) & (draws[:, 0] <= 3))
    assert cal.warnings and cal.seconds > 0 and 0 < cal.seconds_per_likelihood < cal.seconds
    assert 0 < cal.acceptance_fraction("neutral") <= 1
    assert "neutral" in cal.format()
    with pytest.raises(InputError, match="no calibration"):
        cal.draws("anger")

    path = cal.to_netcdf(tmp_path / "calibration.nc", model_id="model-a")
    back = load_calibration(path, model_id="model-a")
    np.testing.assert_array_equal(back.draws("neutral"), draws)
    assert back.warnings == cal.warnings and back.emotions == cal.emotions
    np.testing.assert_array_equal(back.autocorr_time("neutral"), cal.autocorr_time("neutral"))
    assert "model_id" not in cal.idata.posterior.attrs  # writing did not change the result
    with pytest.raises(FileFormatError, match="belongs to another model"):
        load_calibration(path, model_id="model-b")
    other = tmp_path / "corpus.nc"
    from bayeshead.data.corpus import save_corpus

    save_corpus(corpus, other)
    with pytest.raises(FileFormatError, match="not a bayeshead calibration"):
        load_calibration(other)
    with pytest.raises(FileFormatError, match="no such"):
        load_calibration(tmp_path / "missing.nc")
    # the light reader (h5py only) gives the same draws and refuses the same files
    light = load_calibration_draws(path, model_id="model-a")
    assert light.emotions == cal.emotions
    assert light.draws("neutral").tobytes() == draws.tobytes()
    with pytest.raises(InputError, match="no calibration"):
        light.draws("anger")
    with pytest.raises(FileFormatError, match="belongs to another model"):
        load_calibration_draws(path, model_id="model-b")
    with pytest.raises(FileFormatError, match="not a bayeshead calibration"):
        load_calibration_draws(other)
    with pytest.raises(FileFormatError, match="no such"):
        load_calibration_draws(tmp_path / "missing.nc")
    junk = tmp_path / "junk.nc"
    junk.write_bytes(b"not HDF5 at all")
    for reader in (load_calibration, load_calibration_draws):
        with pytest.raises(FileFormatError, match="not a readable calibration file"):
            reader(junk)

    js = cal.to_json_dict()
    json.dumps(js, allow_nan=False)  # plain JSON types
    assert js["emotions"] == cal.summary() and js["n_walkers"] == 12 and js["n_steps"] == 60
    assert js["warnings"] == list(cal.warnings) and js["seconds_per_likelihood"] == cal.seconds_per_likelihood
    # the posterior predictive check, against the stored draws computed here independently
    check = js["predictive"]["neutral"]
    assert list(check) == list(STATISTICS)
    rep = cal.idata.posterior_predictive["statistics"].sel(emotion="neutral").values.reshape(-1, N_STATS)
    obs = sents.observed_statistics()
    for i, name in enumerate(STATISTICS):
        assert check[name]["observed"] == pytest.approx(obs[i], rel=1e-12)
        assert check[name]["ratio"] == pytest.approx(rep[:, i].mean() / obs[i], rel=1e-12)
        assert check[name]["p"] == pytest.approx(np.count_nonzero(rep[:, i] >= obs[i]) / rep.shape[0], abs=1e-12)
    assert "posterior predictive mean / corpus" in cal.format() and "velocity_std" in cal.format()
    from bayeshead.bayes.plots import plot_calibration

    fig = plot_calibration(cal, tmp_path / "calibration.png")
    assert (tmp_path / "calibration.png").stat().st_size > 0 and len(fig.axes) == len(cal.parameters)
    with pytest.raises(InputError, match="level"):
        plot_calibration(cal, level=1.5)


def test_calibrate_input_errors(small):
    model, corpus = small
    with pytest.raises(InputError, match=f"at least {MIN_REPLICATES}"):
        calibrate(model, corpus, emotions="neutral", n_replicates=MIN_REPLICATES - 1)
    one = corpus.select(ids=[u.utterance_id for u in corpus if u.emotion == "anger"][:1])
    with pytest.raises(InputError, match="needs at least 2"):
        calibrate(model, one, emotions="anger", n_steps=10, n_walkers=10)
    with pytest.raises(InputError, match="pool, n_jobs"):
        calibrate(model, corpus, emotions="neutral", pool=object(), n_jobs=2)
    with pytest.raises(InputError, match="n_walkers"):
        calibrate(model, corpus, emotions="neutral", n_walkers=4)
    with pytest.raises(InputError, match="happiness"):
        calibrate(model, corpus, emotions="happiness")


class _SerialPool:
    """The smallest pool: a map method."""

    def map(self, fn, items):
        return list(map(fn, items))


@pytest.mark.reproducibility
def test_an_emotions_result_does_not_depend_on_the_others_or_the_pool(small):
    model, corpus = small
    kw = dict(n_walkers=10, n_steps=30, n_replicates=MIN_REPLICATES, rng=7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        alone = calibrate(model, corpus, emotions=["anger"], **kw)
        both = calibrate(model, corpus, emotions=["anger", "neutral"], pool=_SerialPool(), **kw)
    assert both.emotions == ("neutral", "anger")
    np.testing.assert_array_equal(alone.draws("anger"), both.draws("anger"))


@pytest.mark.reproducibility
@pytest.mark.slow
def test_results_do_not_depend_on_n_jobs(small):
    model, corpus = small
    kw = dict(n_walkers=10, n_steps=30, n_replicates=MIN_REPLICATES, rng=7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        serial = calibrate(model, corpus, **kw)
        parallel = calibrate(model, corpus, n_jobs=2, **kw)
    for e in serial.emotions:
        np.testing.assert_array_equal(serial.draws(e), parallel.draws(e))


# ---------------------------------------------------------------------------
# statistical validation (slow)


def _binomial_region(n: int, p: float, level: float = 0.999) -> tuple[int, int]:
    """Central acceptance region of Binomial(n, p) with at most (1 - level) / 2 in each tail."""
    lo = int(stats.binom.ppf((1 - level) / 2, n, p))
    hi = int(stats.binom.isf((1 - level) / 2, n, p))
    return lo, hi


@pytest.mark.slow
def test_parameter_recovery_coverage(small):
    """Plain synthetic likelihood (no discrepancy), 6 decoded sentences, a known theta: over 20
    trials (fresh data and fresh common random numbers each), the 90 % central posterior interval
    of each parameter covers the truth a number of times inside the 99.9 % acceptance region of
    Binomial(20, 0.9)."""
    model, corpus = small
    sents = emotion_sentences(model, corpus, "neutral")
    paths, base = sents.paths[:6], {"poses": sents.poses[:6], "step": sents.step}
    truth = np.array([0.8, 1.3, 0.8, 1.1])
    prior = Prior(discrepancy_scale=None)
    n_trials, hits = 20, np.zeros(4, dtype=int)
    for t in range(n_trials):
        gen = np.random.default_rng([2024, t])
        obs = observed_from_model(paths, model.means_, model.covariances_, truth, gen, **base)
        sim = build_simulator(paths, model.means_, model.covariances_, n_replicates=20, rng=gen, **base)
        post = sample_posterior(sim, obs, prior=prior, n_walkers=16, n_steps=600, rng=gen)
        flat = post.samples.reshape(-1, 4)
        lo, hi = np.quantile(flat, [0.05, 0.95], axis=0)
        hits += (lo <= truth) & (truth <= hi)
    low, high = _binomial_region(n_trials, 0.9)
    print(f"90 % interval coverage per parameter {dict(zip(PARAMETERS, hits.tolist()))} of {n_trials}, accepted [{low}, {high}]")
    assert np.all((hits >= low) & (hits <= high)), f"coverage {hits} of {n_trials}, accepted [{low}, {high}]"


@pytest.mark.slow
def test_calibration_moves_the_statistics_toward_the_corpus(demo_corpus):
    """On the shipped corpus (default method), the statistics synthesized at the posterior mean (fresh
    common random numbers, not the calibration's) are compared with those at the uncalibrated
    default (alpha = 0.5, unit gains): in RMS relative error, and in RMS distance in units of each
    corpus statistic's standard error (bootstrap over the emotion's sentences, 400 resamples: the
    precision with which the corpus fixes the target). Averaged over the emotions both are closer
    to the corpus; per emotion the distance never grows by more than half a corpus SE: where theta
    cannot fit (happiness: ranges too wide and velocity std 35 % too low at every theta, pulling the
    gains in opposite directions) the posterior stays near the default, within the corpus's own
    precision of it.

    The distance in units of the replicate sd (the simulator's spread with the paths fixed, 0.4 to
    5 % of each statistic) is printed but not asserted: it is dominated by the velocity std, which
    the model misses by 20-40 % at every theta, so it barely moves."""
    train, _ = demo_corpus.split(test_fraction=0.25, rng=0)
    model = HeadMotionSynthesizer(rng=0).fit(train)
    cal = calibrate(model, demo_corpus, rng=0)
    gen = np.random.default_rng(99)
    rels, dists = [], []
    for e in cal.emotions:
        sents = emotion_sentences(model, demo_corpus, e)
        obs = sents.observed_statistics()
        motions = list(sents.motions)
        boot = [corpus_statistics([motions[i] for i in gen.integers(len(motions), size=len(motions))]) for _ in range(400)]
        se = np.std(boot, axis=0, ddof=1)
        sim = build_simulator(
            sents.paths, model.means_, model.covariances_, poses=sents.poses, step=sents.step, n_replicates=20, rng=gen
        )
        default, tuned = sim.simulate(np.array([[0.5, 1.0, 1.0, 1.0], cal.draws(e).mean(axis=0)]))
        sd = default.std(axis=0, ddof=1)

        def rms(x, scale):
            return float(np.sqrt(np.mean(((x.mean(axis=0) - obs) / scale) ** 2)))

        rel, dist_se, dist_sd = ([rms(x, scale) for x in (default, tuned)] for scale in (obs, se, sd))
        print(
            f"{e}: RMS relative error {rel[0]:.3f} -> {rel[1]:.3f}; corpus-SE distance {dist_se[0]:.2f} -> "
            f"{dist_se[1]:.2f}; replicate-sd distance {dist_sd[0]:.1f} -> {dist_sd[1]:.1f}"
        )
        assert dist_se[1] < dist_se[0] + 0.5, (e, dist_se)
        rels.append(rel)
        dists.append(dist_se)
    rels, dists = np.array(rels), np.array(dists)
    assert rels[:, 1].mean() < rels[:, 0].mean() and dists[:, 1].mean() < dists[:, 0].mean(), (rels, dists)


def test_exact_mode_runs_the_pipeline_in_every_likelihood(toy, rng):
    """exact=True needs no surrogate tables; its log posterior agrees with the surrogate's to within
    what the surrogate error allows: |d log L| <= sum_j |z_j| e_j + e_j^2 / 2 with e_j <= 0.1 the
    relative-to-sd error bound of the statistics and z_j <= 3 near the truth (loose by design)."""
    paths, means, cov = toy
    sim = build_simulator(paths[:2], means, cov, n_replicates=MIN_REPLICATES, rng=rng)
    bare = build_simulator(paths[:2], means, cov, n_replicates=MIN_REPLICATES, rng=3, surrogate=False)
    obs = bare.simulate([[1.0, 1.1, 0.9, 1.0]], exact=True)[0, 0]
    post = sample_posterior(bare, obs, prior=Prior(discrepancy_scale=None), n_walkers=8, n_steps=4, exact=True, rng=1)
    assert post.samples.shape == (8, 3, 4) and np.all(np.isfinite(post.log_prob))
    u = to_u([[1.0, 1.1, 0.9, 1.0], [1.05, 1.12, 0.88, 1.02]])
    prior = Prior(discrepancy_scale=None)
    exact, approx = LogPosterior(sim, obs, prior, exact=True)(u), LogPosterior(sim, obs, prior)(u)
    assert np.all(np.abs(exact - approx) <= N_STATS * (3 * 0.1 + 0.1**2 / 2))
    with pytest.raises(InputError, match="exact=True"):
        bare.simulate([[1.0, 1.0, 1.0, 1.0]], exact=False)
