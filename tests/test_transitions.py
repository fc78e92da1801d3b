"""Dirichlet transition posteriors, posterior predictive checks, Bayes factor (bayeshead.bayes)."""
import io
import math

import numpy as np
import pytest
from scipy import stats

from bayeshead import BayesheadError, FileFormatError, InputError
from bayeshead.bayes.ppc import (
    STATISTICS,
    codebook_label_sequences,
    decoded_label_sequences,
    posterior_predictive_check,
    sequence_statistics,
    simulate_label_sequences,
)
from bayeshead.bayes.transitions import (
    TransitionPosterior,
    log_bayes_factor_by_row,
    shared_vs_separate_log_bayes_factor,
)
from bayeshead.models.bigram import BigramModel

Z = 5.0
"""Monte Carlo bound in standard errors: P(|N(0,1)| > 5) = 5.7e-7 per comparison, so
even a few hundred comparisons in one test have a family-wise false-alarm rate < 1e-3."""


# ------------------------------------------------------------- helpers
def random_transmat(rng, k, *, concentration=2.0, support=None):
    """A zero-diagonal row-stochastic (K, K) matrix (rows outside ``support`` are zero)."""
    support = np.ones(k, dtype=bool) if support is None else support
    allowed = support[:, None] & support[None, :] & ~np.eye(k, dtype=bool)
    theta = np.zeros((k, k))
    for i in np.flatnonzero(support):
        theta[i, allowed[i]] = rng.dirichlet(np.full(allowed[i].sum(), concentration))
    return theta


def simulate(rng, theta, initial, lengths):
    """Plain-loop simulator of segment sequences (independent of the vectorised one)."""
    k = theta.shape[0]
    out = []
    for n in lengths:
        seq = []
        for j in range(n):
            p = initial if j == 0 else theta[seq[-1]]
            seq.append(int(rng.choice(k, p=p)))
        out.append(np.array(seq, dtype=np.int64))
    return out


def sequential_log_evidence(sequences, *, beta, allowed, support):
    """Polya-urn product of one-step predictive probabilities, in data order."""
    k = allowed.shape[0]
    counts = np.zeros((k, k))
    first = np.zeros(k)
    total = 0.0
    for seq in sequences:
        if len(seq) == 0:
            continue
        a0 = beta * support.sum() + first.sum()
        total += math.log((beta + first[seq[0]]) / a0)
        first[seq[0]] += 1
        for a, b in zip(seq[:-1], seq[1:]):
            a0 = beta * allowed[a].sum() + counts[a].sum()
            total += math.log((beta + counts[a, b]) / a0)
            counts[a, b] += 1
    return total


@pytest.fixture
def small_posterior():
    # K = 5; neutral's support leaves out cluster 4, anger uses all five
    seqs = {
        "neutral": [[0, 1, 2, 1, 0, 3], [1, 0, 1, 0], [3, 2, 0, 1, 2, 3, 0], [2], [0, 2, 0, 1]],
        "anger": [[4, 0, 4, 1, 4], [0, 1, 2, 3, 4, 3, 2]],
    }
    support = {"neutral": np.array([True, True, True, True, False]), "anger": np.ones(5, dtype=bool)}
    return TransitionPosterior(0.5).fit(seqs, n_clusters=5, support=support), seqs, support


# ---------------------------------------------------- posterior itself
def test_concentrations_by_hand_and_zero_pattern(small_posterior):
    post, seqs, _ = small_posterior
    assert post.emotions_ == ("neutral", "anger")
    counts = BigramModel().fit(seqs, n_clusters=5).counts_
    np.testing.assert_array_equal(post.counts_, counts)
    i = 0  # neutral: allowed = off-diagonal within clusters 0..3
    expected = np.where(~np.eye(5, dtype=bool), 0.5 + counts[i], 0.0)
    expected[4, :] = 0.0
    expected[:, 4] = 0.0
    np.testing.assert_array_equal(post.concentration_[i], expected)
    np.testing.assert_array_equal(post.initial_concentration_[i], [2.5, 1.5, 1.5, 1.5, 0.0])
    mean = post.mean("neutral")
    np.testing.assert_allclose(mean[:4].sum(axis=1), 1.0, rtol=1e-14)
    np.testing.assert_array_equal(mean[4], 0.0)
    np.testing.assert_allclose(post.initial_mean("neu"), np.array([2.5, 1.5, 1.5, 1.5, 0]) / 7, rtol=1e-14)


def _check_dirichlet_moments(draws, alpha):
    """Sample mean and variance of Dirichlet draws vs the analytic Beta marginals."""
    n = draws.shape[0]
    a0 = alpha.sum(axis=-1, keepdims=True)
    pos = alpha > 0
    a_i, rest = alpha[pos], np.broadcast_to(a0, alpha.shape)[pos] - alpha[pos]
    mu = a_i / (a_i + rest)
    var = a_i * rest / ((a_i + rest) ** 2 * (a_i + rest + 1))
    # excess kurtosis of the Beta marginal from scipy (an independent formula)
    kurt = stats.beta(a_i, rest).stats(moments="k")
    x = draws[:, pos]
    # SE of a sample mean: sigma / sqrt(n); of a sample variance: sqrt((mu4 - sigma^4) / n)
    # with mu4 = (kurt + 3) sigma^4 (large-n delta method)
    se_mean = np.sqrt(var / n)
    se_var = np.sqrt((kurt + 2.0) * var**2 / n)
    assert np.all(np.abs(x.mean(axis=0) - mu) < Z * se_mean)
    assert np.all(np.abs(x.var(axis=0, ddof=1) - var) < Z * se_var)


def test_draws_match_dirichlet_moments(small_posterior, rng):
    post, _, _ = small_posterior
    n = 40_000
    for e in post.emotions_:
        i = post.emotions_.index(e)
        # the concentrations mix shapes 0.5 (the Gamma(a + 1) U^(1/a) branch) and >= 1
        assert np.any((post.concentration_[i] > 0) & (post.concentration_[i] < 1))
        _check_dirichlet_moments(post.sample(e, n, rng=rng), post.concentration_[i])
        _check_dirichlet_moments(post.sample_initial(e, n, rng=rng), post.initial_concentration_[i])


def test_draws_are_row_stochastic_with_exact_zeros(rng):
    # a tiny prior makes every Gamma draw of a count-free row underflow-prone
    seqs = {"sadness": [[0, 1, 0, 2], [2, 1]], "happiness": [[3, 0, 1]]}
    support = {"sadness": np.array([True, True, True, False, True]), "happiness": np.array([True, True, False, True, False])}
    post = TransitionPosterior(0.01).fit(seqs, n_clusters=5, support=support)
    for e in post.emotions_:
        mask = support[e]
        draws = post.sample(e, 2000, rng=rng)
        assert draws.shape == (2000, 5, 5) and np.all(np.isfinite(draws))
        np.testing.assert_array_equal(np.diagonal(draws, axis1=1, axis2=2), 0.0)
        np.testing.assert_array_equal(draws[:, :, ~mask], 0.0)
        np.testing.assert_array_equal(draws[:, ~mask, :], 0.0)
        np.testing.assert_allclose(draws[:, mask].sum(axis=-1), 1.0, rtol=1e-12)
        init = post.sample_initial(e, 2000, rng=rng)
        np.testing.assert_array_equal(init[:, ~mask], 0.0)
        np.testing.assert_allclose(init.sum(axis=-1), 1.0, rtol=1e-12)


def test_log_marginal_likelihood_matches_sequential_and_scipy(small_posterior):
    post, seqs, support = small_posterior
    beta = 0.5
    for e in post.emotions_:
        mask = support[e]
        allowed = mask[:, None] & mask[None, :] & ~np.eye(5, dtype=bool)
        ref = sequential_log_evidence([np.asarray(s) for s in seqs[e]], beta=beta, allowed=allowed, support=mask)
        assert post.log_marginal_likelihood(e) == pytest.approx(ref, rel=1e-12, abs=1e-12)
        # scipy's Dirichlet-multinomial includes the multinomial coefficient; remove it
        i = post.emotions_.index(e)
        total = 0.0
        for k in range(5):
            if allowed[k].sum() < 2:  # a one-category row has probability 1 (and scipy needs >= 1 entry)
                continue
            c = post.counts_[i, k, allowed[k]]
            n = int(c.sum())
            coef = math.lgamma(n + 1) - sum(math.lgamma(x + 1) for x in c)
            total += stats.dirichlet_multinomial.logpmf(c, np.full(c.size, beta), n) - coef
        assert post.log_marginal_likelihood(e, initial=False) == pytest.approx(total, rel=1e-12, abs=1e-12)
    both = post.log_marginal_likelihood("neutral") + post.log_marginal_likelihood("anger")
    assert post.log_marginal_likelihood() == pytest.approx(both, rel=1e-14)


def test_round_trip_through_npz(small_posterior, rng):
    post, _, _ = small_posterior
    buf = io.BytesIO()
    np.savez(buf, **post.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        back = TransitionPosterior.from_arrays(dict(f))
    assert back.emotions_ == post.emotions_
    np.testing.assert_array_equal(back.concentration_, post.concentration_)
    np.testing.assert_array_equal(back.initial_concentration_, post.initial_concentration_)
    np.testing.assert_array_equal(back.sample("anger", 3, rng=7), post.sample("anger", 3, rng=7))
    bad = post.to_arrays()
    bad["support"] = bad["support"].astype(np.int64)
    with pytest.raises(FileFormatError, match="inconsistent"):
        TransitionPosterior.from_arrays(bad)
    bad = post.to_arrays()
    bad["support"][0, 0] = False  # neutral has counts from cluster 0
    with pytest.raises(FileFormatError, match="outside the support"):
        TransitionPosterior.from_arrays(bad)
    with pytest.raises(FileFormatError, match="missing 'counts'"):
        TransitionPosterior.from_arrays({k: v for k, v in post.to_arrays().items() if k != "counts"})


def test_bad_input_and_unfitted_use():
    with pytest.raises(BayesheadError, match="not fitted"):
        TransitionPosterior().mean("neutral")
    with pytest.raises(InputError, match="prior_concentration"):
        TransitionPosterior(0).fit({"neutral": [[0, 1]]}, n_clusters=2)
    with pytest.raises(InputError, match=r"transitions 0 -> 2 .*outside the support"):
        TransitionPosterior().fit({"neutral": [[0, 2]]}, n_clusters=3, support={"neutral": np.array([True, True, False])})
    with pytest.raises(InputError, match="no mask for emotion 'anger'"):
        TransitionPosterior().fit({"anger": [[0, 1]]}, n_clusters=2, support={"neutral": np.ones(2, bool)})
    with pytest.raises(InputError, match="consecutive labels repeat"):
        TransitionPosterior().fit({"anger": [[0, 0, 1]]}, n_clusters=2)
    post = TransitionPosterior().fit({"anger": [[0, 1]]}, n_clusters=2)
    with pytest.raises(InputError, match="not in the posterior"):
        post.sample("neutral", 2)
    with pytest.raises(InputError, match="n: expected"):
        post.sample("anger", -1)


# ---------------------------------------------------------- Bayes factor
def test_bayes_factor_equals_difference_of_evidences(small_posterior):
    post, seqs, support = small_posterior
    counts = post.counts_
    rows = log_bayes_factor_by_row(counts, prior_concentration=0.5)
    total = shared_vs_separate_log_bayes_factor(counts, prior_concentration=0.5)
    assert rows.shape == (5,) and rows.sum() == pytest.approx(total, rel=1e-14)
    pooled = {"neutral": [s for e in seqs for s in seqs[e]]}
    separate = TransitionPosterior(0.5).fit(seqs, n_clusters=5).log_marginal_likelihood(initial=False)
    shared = TransitionPosterior(0.5).fit(pooled, n_clusters=5).log_marginal_likelihood(initial=False)
    assert total == pytest.approx(separate - shared, rel=1e-12)
    # with supports: each emotion on its own, the shared model on the union
    mask = np.stack([support[e] for e in post.emotions_])
    with_support = shared_vs_separate_log_bayes_factor(counts, prior_concentration=0.5, support=mask)
    union = {"neutral": mask.any(axis=0)}
    shared_u = TransitionPosterior(0.5).fit(pooled, n_clusters=5, support=union).log_marginal_likelihood(initial=False)
    assert with_support == pytest.approx(post.log_marginal_likelihood(initial=False) - shared_u, rel=1e-12)
    # one emotion: the two models are the same model
    assert shared_vs_separate_log_bayes_factor(counts[:1], prior_concentration=0.5) == 0.0
    with pytest.raises(InputError, match="outside its support"):
        shared_vs_separate_log_bayes_factor(counts, support=np.zeros((2, 5), dtype=bool))
    with pytest.raises(InputError, match="diagonal"):
        shared_vs_separate_log_bayes_factor(np.ones((2, 3, 3), dtype=int))


def _emotion_counts(rng, thetas, n_sentences, n_segments):
    k = thetas[0].shape[0]
    init = np.full(k, 1.0 / k)
    seqs = {e: simulate(rng, th, init, [n_segments] * n_sentences) for e, th in zip(("neutral", "sadness", "anger"), thetas)}
    return BigramModel().fit(seqs, n_clusters=k).counts_


def test_bayes_factor_sign(rng):
    # K = 4, E = 3, 40 sentences x 25 segments: ~960 transitions per emotion, ~240 per row.
    # Shared truth: 2 log(max likelihood ratio) ~ chi2 with (E-1) K (K-2) = 16 dof, i.e.
    # 8 +- 3 nats, while the Occam factor of the separate models is about
    # (1/2)[E K (K-2) log 240 - K (K-2) log 720] ~ 40 nats (Laplace approximation), so
    # log BF ~ -30 with a spread of a few nats: negative for every data set, near certainly.
    # Different truths (each row puts 0.85 on a different successor per emotion): the
    # separate models gain about n * I(emotion; next | row) ~ 2900 * 0.6 nats >> 40.
    k = 4
    shared = random_transmat(rng, k, concentration=3.0)
    for _ in range(5):
        counts = _emotion_counts(rng, [shared] * 3, 40, 25)
        assert shared_vs_separate_log_bayes_factor(counts, prior_concentration=0.5) < 0
    different = []
    for e in range(3):
        th = np.full((k, k), 0.15 / (k - 2))
        np.fill_diagonal(th, 0.0)
        for i in range(k):
            th[i, (i + 1 + e) % k] = 0.85
        different.append(th)
    for _ in range(5):
        counts = _emotion_counts(rng, different, 40, 25)
        assert shared_vs_separate_log_bayes_factor(counts, prior_concentration=0.5) > 0


# ----------------------------------------------------------- simulation
def test_simulated_sequences_follow_each_draw(rng):
    # two deterministic cycles, opposite directions, one per draw
    fwd = np.roll(np.eye(4), 1, axis=1)
    theta = np.stack([fwd, fwd.T])
    init = np.zeros((2, 4))
    init[:, 0] = 1.0
    out = simulate_label_sequences(theta, init, [6, 0, 3], rng=rng)
    assert out.shape == (2, 3, 6)
    np.testing.assert_array_equal(out[0, 0], [0, 1, 2, 3, 0, 1])
    np.testing.assert_array_equal(out[1, 0], [0, 3, 2, 1, 0, 3])
    np.testing.assert_array_equal(out[:, 1], -1)
    np.testing.assert_array_equal(out[:, 2, 3:], -1)


def test_simulated_transition_frequencies(rng):
    k, d = 5, 40
    theta = random_transmat(rng, k, concentration=1.0)
    theta[0] = 0.0
    theta[0, [2, 3]] = [0.3, 0.7]  # zero entries must never be drawn
    pi = np.array([0.1, 0.2, 0.3, 0.4, 0.0])
    lengths = rng.integers(0, 30, size=50)
    out = simulate_label_sequences(np.repeat(theta[None], d, 0), np.repeat(pi[None], d, 0), lengths, rng=rng)
    valid = out >= 0
    np.testing.assert_array_equal(valid.sum(axis=-1), np.broadcast_to(lengths, (d, lengths.size)))
    prev, nxt = out[..., :-1], out[..., 1:]
    pair = nxt >= 0
    counts = np.zeros((k, k))
    np.add.at(counts, (prev[pair], nxt[pair]), 1)
    n = counts.sum(axis=1, keepdims=True)
    assert np.all(counts[theta == 0] == 0)
    # binomial SE of a frequency: sqrt(theta (1 - theta) / n_k)
    se = np.sqrt(theta * (1 - theta) / n)
    assert np.all(np.abs(counts / n - theta) <= Z * se)
    firsts = out[:, lengths > 0, 0].ravel()
    freq = np.bincount(firsts, minlength=k) / firsts.size
    assert np.all(np.abs(freq - pi) <= Z * np.sqrt(pi * (1 - pi) / firsts.size))


def test_statistics_by_hand():
    seqs = [np.array([0, 1, 0, 2]), np.array([1, 2]), np.array([3])]
    theta = np.where(np.eye(4, dtype=bool), 0.0, 1.0 / 3)
    got = sequence_statistics(seqs, n_clusters=4, transmat=theta)
    assert got["n_distinct"] == pytest.approx((3 + 2 + 1) / 3)
    assert got["entropy"] == pytest.approx(math.log(4))  # four transitions, once each
    assert got["return_rate"] == pytest.approx(1 / 2)  # 0 -> 1 -> 0 of two triples
    # rows 0 and 1: n = 2, expected 2/3 per successor, counts (1, 1, 0): 2 (1/3)^2/(2/3) + (2/3) = 1 each
    assert got["chi2"] == pytest.approx(2.0)
    assert set(sequence_statistics(seqs, n_clusters=4)) == set(STATISTICS) - {"chi2"}


# -------------------------------------------------------------------- PPC
def calibration_posterior(rng):
    k = 6
    truth = {e: random_transmat(rng, k, concentration=2.0) for e in ("neutral", "anger")}
    init = np.array([0.4, 0.25, 0.15, 0.1, 0.05, 0.05])
    # a large training set keeps the posterior tight relative to the checked data sets,
    # so the realised-discrepancy p-values are close to uniform too (see below)
    train = {e: simulate(rng, th, init, [20] * 300) for e, th in truth.items()}
    return TransitionPosterior(0.5).fit(train, n_clusters=k)


def calibration_p_values(post, rng, *, n_sets=40, n_draws=200):
    """p-values of ``n_sets`` data sets drawn from the posterior predictive itself.

    Returns ``{(emotion, statistic): (reported, randomised)}`` arrays: the reported
    ``P(T_rep >= T)`` and the same with ties broken at random, ``(#{T_rep > T} + V) / D``
    with ``V`` uniform on ``0..#{T_rep == T}``.
    """
    out = {(e, s): ([], []) for e in post.emotions_ for s in STATISTICS}
    for _ in range(n_sets):
        observed = {}
        for e in post.emotions_:
            theta0 = post.sample(e, 1, rng=rng)[0]
            pi0 = post.sample_initial(e, 1, rng=rng)[0]
            observed[e] = simulate(rng, theta0, pi0, rng.integers(3, 9, size=30))
        res = posterior_predictive_check(post, observed, n_draws=n_draws, rng=rng)
        pp, od = res.idata.posterior_predictive, res.idata.observed_data
        for j, e in enumerate(res.emotions):
            for s in STATISTICS:
                if s == "chi2":
                    rep, obs = pp["chi2_excess"].values[0, :, j], 0.0
                else:
                    rep, obs = pp[s].values[0, :, j], od[s].values[j]
                above, ties = np.sum(rep > obs), np.sum(rep == obs)
                out[e, s][0].append(res.p_values[e][s])
                out[e, s][1].append((above + rng.integers(0, ties + 1)) / n_draws)
    return out


def test_p_values_are_uniform_for_data_from_the_posterior_predictive(rng):
    # Data drawn from the posterior predictive itself, checked against the same posterior:
    # for a statistic T(y) the observed and the replicated data sets are i.i.d., so with
    # ties broken at random the p-value is uniform (on a grid of 1/200). The reported
    # p-value counts ties as ">=", which leans towards 1 by about P(tie) (<~ 0.1 here),
    # well inside the KS critical distance 0.31 for n = 40 at level 0.001. For chi2 the
    # observed data come from theta_0 but are scored against theta_d; with 300 x 19
    # training transitions against 30 x ~4.5 checked ones the extra discrepancy is
    # ~ 2 (135 / 5700) (K - 2) K ~ 1.1 on a chi2 with ~24 dof (sd ~ 7): negligible.
    post = calibration_posterior(rng)
    for key, (reported, randomised) in calibration_p_values(post, rng).items():
        assert stats.kstest(randomised, "uniform").pvalue > 0.001, (key, np.round(randomised, 3))
        assert stats.kstest(reported, "uniform").pvalue > 0.001, (key, np.round(reported, 3))
        assert np.all(np.array(reported) >= np.array(randomised))


def test_replicated_discrepancy_is_scored_against_its_own_draw(rng):
    # T(y_rep, theta) with y_rep simulated from theta is a Pearson statistic of the counts
    # leaving each row: the exits from row k are i.i.d. theta_k (strong Markov property),
    # so E T = sum over visited rows of (allowed entries - 1) = K (K - 2), up to the O(1/n_k)
    # effect of conditioning on the row totals (n_k ~ 500 here). Scoring against another
    # draw's matrix would add ~ n_k * chi2-distance per row, i.e. hundreds.
    # beta = 5 keeps every entry away from 0, so the statistic has a light tail and the
    # sample standard deviation gives an honest standard error.
    k = 6
    post = TransitionPosterior(5.0).fit({"anger": [[0, 1, 2, 3, 4, 5]]}, n_clusters=k)
    n = 2000
    res = posterior_predictive_check(post, {"anger": [np.tile([0, 1], 75)] * 20}, n_draws=n, rng=rng)
    t = res.idata.posterior_predictive["chi2"].values.ravel()
    assert abs(t.mean() - k * (k - 2)) < Z * t.std(ddof=1) / np.sqrt(n)


def test_misspecified_returns_give_an_extreme_p_value(rng):
    # posterior from near-deterministic cycles k -> k+1: an immediate return k -> l -> k
    # needs a backward step, probability ~ 2 * 0.9 * 0.025 ~ 0.05 per triple
    k = 6
    cyc = np.full((k, k), 0.1 / (k - 2))
    np.fill_diagonal(cyc, 0.0)
    for i in range(k):
        cyc[i, (i + 1) % k] = 0.9
    train = {"happiness": simulate(rng, cyc, np.full(k, 1 / k), [15] * 100)}
    post = TransitionPosterior().fit(train, n_clusters=k)
    # observed: alternations, every triple a return (rate 1); a replicate reaches rate 1 only
    # if all ~200 triples return, probability ~ 0.05^200: no draw does
    observed = {"happiness": [np.array([a, b] * 4) for a, b in [(0, 1), (2, 3), (4, 5), (1, 2)] * 8]}
    res = posterior_predictive_check(post, observed, n_draws=500, rng=rng)
    assert res.idata.observed_data["return_rate"].sel(emotion="happiness").item() == 1.0
    assert res.p_values["happiness"]["return_rate"] == 0.0


def test_result_structure_determinism_and_plots(small_posterior):
    import arviz as az
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    post, seqs, _ = small_posterior
    a = posterior_predictive_check(post, seqs, n_draws=300, rng=11)
    b = posterior_predictive_check(post, seqs, n_draws=300, rng=11)
    c = posterior_predictive_check(post, seqs, n_draws=300, rng=12)
    assert a.p_values == b.p_values
    for name in STATISTICS:
        np.testing.assert_array_equal(a.idata.posterior_predictive[name].values, b.idata.posterior_predictive[name].values)
    assert not np.array_equal(a.idata.posterior_predictive["chi2"].values, c.idata.posterior_predictive["chi2"].values)
    pp = a.idata.posterior_predictive
    assert pp["entropy"].dims == ("chain", "draw", "emotion") and pp.sizes["draw"] == 300 and pp.sizes["chain"] == 1
    assert list(pp["emotion"].values) == ["neutral", "anger"]
    # the chi2 p-value is the paired comparison of replicated and realised discrepancies
    excess = pp["chi2_excess"].values
    np.testing.assert_allclose(excess, pp["chi2"].values - a.idata.posterior["chi2"].values, rtol=1e-12)
    for j, e in enumerate(a.emotions):
        assert a.p_values[e]["chi2"] == pytest.approx(np.mean(excess[0, :, j] >= 0))
        obs = a.idata.observed_data["n_distinct"].values[j]
        assert a.p_values[e]["n_distinct"] == pytest.approx(np.mean(pp["n_distinct"].values[0, :, j] >= obs))
    table = a.table()
    assert "neutral" in table and "return_rate" in table and len(table.splitlines()) == 4
    # an emotion's result does not depend on which other emotions are checked
    alone = posterior_predictive_check(post, {"anger": seqs["anger"]}, n_draws=300, rng=11)
    assert alone.p_values["anger"] == a.p_values["anger"]
    az.plot_bpv(a.idata, kind="p_value")
    az.plot_bpv(a.idata, kind="t_stat", t_stat="mean", flatten=[])
    plt.close("all")


def test_ppc_rejects_impossible_observations(small_posterior):
    post, _, _ = small_posterior
    with pytest.raises(InputError, match=r"transition 3 -> 4 has probability 0"):
        posterior_predictive_check(post, {"neutral": [[0, 3, 4]]}, n_draws=10)
    with pytest.raises(InputError, match="starts in cluster 4"):
        posterior_predictive_check(post, {"neutral": [[4]]}, n_draws=10)
    with pytest.raises(InputError, match="not in the posterior"):
        posterior_predictive_check(post, {"sadness": [[0, 1]]}, n_draws=10)
    with pytest.raises(InputError, match="n_draws"):
        posterior_predictive_check(post, {"anger": [[0, 1]]}, n_draws=0)
    with pytest.raises(InputError, match="no sentences"):
        posterior_predictive_check(post, {"anger": []}, n_draws=10)


# ------------------------------------------------------- with the model
@pytest.fixture(scope="module")
def small_model():
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    corpus = load_demo_corpus()[0]
    train, test = corpus.split(test_fraction=0.25, rng=0)
    sentences = sorted(set(train.sentences))[:8]
    model = HeadMotionSynthesizer(n_clusters=6, max_iter=10, rng=0).fit(train.select(sentence=sentences))
    return model, train.select(sentence=sentences), test


def test_from_model_and_label_sequences(small_model):
    model, train, test = small_model
    post = TransitionPosterior.from_model(model)
    np.testing.assert_array_equal(post.counts_, model.bigram_.counts_)
    for i, e in enumerate(post.emotions_):
        np.testing.assert_array_equal(post.support_[i], model.support(e))
    # the codebook labels of the training utterances are exactly what the bigram counted
    recount = BigramModel().fit(codebook_label_sequences(model, train), n_clusters=6)
    np.testing.assert_array_equal(recount.counts_, model.bigram_.counts_)
    np.testing.assert_array_equal(recount.initial_counts_, model.bigram_.initial_counts_)
    decoded = decoded_label_sequences(model, test)
    assert {e: len(v) for e, v in decoded.items()} == test.counts()
    res = posterior_predictive_check(post, decoded, n_draws=200, rng=0)  # decoder output stays in the support
    assert set(res.p_values) == set(test.counts())
    with pytest.raises(BayesheadError, match="not fitted"):
        TransitionPosterior.from_model(type(model)())
