"""Tests of the composite-HMM decoder (bayeshead.models.composite).

Oracles: hmmlearn (Viterbi, score, posteriors) on the dense equivalent, brute
force enumeration of all paths on tiny cases, and the numpy dense recursions
of the module itself (numba vs numpy).
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy import stats

from bayeshead._errors import InputError
from bayeshead.models.composite import HAVE_NUMBA, CompositeHMM, upsample_path
from bayeshead.models.insertion import fit_insertion, segments_per_second

hb = pytest.importorskip("hmmlearn.base")

ENGINES = ["numpy"] + (["numba"] if HAVE_NUMBA else [])


# ---------------------------------------------------------------------------
# helpers


def _log(p):
    p = np.asarray(p, dtype=float)
    out = np.full(p.shape, -np.inf)
    np.log(p, out=out, where=p > 0)
    return out


def random_model(rng, K, S, *, grammar_scale=1.0, left_to_right=True, min_prob=0.0, insertion=0.0):
    """A random composite; left-to-right models exit only from their last state."""
    start = np.zeros((K, S))
    trans = np.zeros((K, S, S))
    exit_ = np.zeros((K, S))
    if left_to_right:
        start[:, 0] = 1.0
        stay = rng.uniform(0.5, 0.95, size=(K, S))
        for s in range(S):
            trans[:, s, s] = stay[:, s]
            if s + 1 < S:
                trans[:, s, s + 1] = 1 - stay[:, s]
            else:
                exit_[:, s] = 1 - stay[:, s]
    else:
        start = rng.dirichlet(np.ones(S), size=K)
        p = rng.dirichlet(np.ones(S + 1), size=(K, S))
        trans, exit_ = p[..., :S], p[..., S]
    bigram = np.zeros((K, K))
    for k in range(K):
        row = rng.dirichlet(np.ones(K - 1)) + min_prob
        bigram[k, np.arange(K) != k] = row / row.sum()
    init = rng.dirichlet(np.ones(K)) + min_prob
    return CompositeHMM(
        _log(init / init.sum()), _log(start), _log(trans), _log(exit_), _log(bigram),
        grammar_scale=grammar_scale, insertion=insertion,
    )


def random_emissions(rng, T, K, S, scale=3.0):
    return scale * rng.standard_normal((T, K, S))


class Precomputed(hb.BaseHMM):
    """hmmlearn HMM whose emission log-likelihoods are the data themselves."""

    def _compute_log_likelihood(self, X):
        return X

    def _init(self, X, lengths=None):  # pragma: no cover - never fitted
        pass


def hmmlearn_twin(model):
    log_start, log_trans = model.dense()
    h = Precomputed(n_components=model.n_states)
    h.startprob_ = np.exp(log_start)
    h.transmat_ = np.exp(log_trans)
    return h


def path_log_weight(model, em, path):
    """Log weight of one flat-state path, summed from the structured parameters.

    Written from the definition, not from the decoder's code: the grammar
    scale multiplies each bigram term and the insertion is added once per
    cluster change.
    """
    S = model.n_sub_states
    k, s = divmod(int(path[0]), S)
    w = model.log_initial[k] + model.log_start[k, s] + em[0, k, s]
    for t in range(1, len(path)):
        l, s2 = divmod(int(path[t]), S)
        if l == k:
            w += model.log_transmat[k, s, s2]
        elif model.log_bigram[k, l] == -np.inf:
            return -np.inf
        else:
            w += model.log_exit[k, s] + model.grammar_scale * model.log_bigram[k, l] + model.insertion + model.log_start[l, s2]
        w += em[t, l, s2]
        k, s = l, s2
    return w


def all_paths_log_weight(model, em):
    """(paths (N^T, T), log weights) of every flat path, from the dense matrix."""
    T = em.shape[0]
    N = model.n_states
    log_start, log_trans = model.dense()
    flat = em.reshape(T, -1)
    paths = np.array(list(itertools.product(range(N), repeat=T)))
    w = log_start[paths[:, 0]] + flat[0, paths[:, 0]]
    for t in range(1, T):
        w = w + log_trans[paths[:, t - 1], paths[:, t]] + flat[t, paths[:, t]]
    return paths, w


def simulate_path(model, T, rng):
    log_start, log_trans = model.dense()
    P0, P = np.exp(log_start), np.exp(log_trans)
    cum0, cum = np.cumsum(P0), np.cumsum(P, axis=1)
    u = rng.random(T)
    z = np.empty(T, dtype=np.int64)
    z[0] = min(np.searchsorted(cum0, u[0] * cum0[-1], side="right"), model.n_states - 1)
    for t in range(1, T):
        row = cum[z[t - 1]]
        z[t] = min(np.searchsorted(row, u[t] * row[-1], side="right"), model.n_states - 1)
    return z


def smallest_pvalue(counts, probs, n):
    """Smallest exact two-sided binomial p-value over cells (0 if an impossible cell was hit)."""
    pmin = 1.0
    for k, p in zip(np.ravel(counts), np.ravel(probs)):
        k = int(k)
        if p <= 0:
            if k > 0:
                return 0.0
            continue
        if p >= 1:
            if k < n:
                return 0.0
            continue
        pmin = min(pmin, stats.binomtest(k, n, min(p, 1.0)).pvalue)
    return pmin


# ---------------------------------------------------------------------------
# structure


def test_dense_rows_sum_to_one_and_match_path_weights(rng):
    m = random_model(rng, 5, 3, left_to_right=False)
    log_start, log_trans = m.dense()
    np.testing.assert_allclose(np.exp(log_start).sum(), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.exp(log_trans).sum(axis=1), 1.0, atol=1e-12)
    # Dense weights summed along random paths equal the structured definition.
    em = random_emissions(rng, 7, 5, 3)
    for _ in range(20):
        path = rng.integers(0, m.n_states, size=7)
        dense_w = log_start[path[0]] + em.reshape(7, -1)[0, path[0]] + sum(
            log_trans[path[t - 1], path[t]] + em.reshape(7, -1)[t, path[t]] for t in range(1, 7)
        )
        np.testing.assert_allclose(dense_w, path_log_weight(m, em, path), rtol=1e-12)


def test_grammar_scale_unnormalises_dense_rows(rng):
    m = random_model(rng, 4, 2, grammar_scale=2.0)
    _, log_trans = m.dense()
    sums = np.exp(log_trans).sum(axis=1)
    exit_states = np.exp(m.log_exit.ravel()) > 0
    assert np.all(sums[exit_states] < 1 - 1e-6)  # bigram ** 2 has less mass
    np.testing.assert_allclose(sums[~exit_states], 1.0, atol=1e-12)


def test_model_is_frozen_and_read_only(rng):
    m = random_model(rng, 3, 2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.grammar_scale = 2.0
    with pytest.raises(ValueError):
        m.log_bigram[0, 1] = 0.0
    r = m.viterbi(random_emissions(rng, 10, 3, 2))
    with pytest.raises(ValueError):
        r.states[0] = 1


# ---------------------------------------------------------------------------
# Viterbi


@pytest.mark.parametrize(
    "K, S, left_to_right, seed",
    [(16, 2, True, 1), (16, 2, True, 2), (4, 3, True, 3), (4, 3, False, 4), (7, 1, True, 5), (2, 2, False, 6)],
)
@pytest.mark.parametrize("engine", ENGINES)
def test_viterbi_matches_hmmlearn(K, S, left_to_right, seed, engine):
    rng = np.random.default_rng(seed)
    m = random_model(rng, K, S, left_to_right=left_to_right)
    em = random_emissions(rng, 300, K, S)
    r = m.viterbi(em, engine=engine)
    log_prob, path = hmmlearn_twin(m).decode(em.reshape(len(em), -1), algorithm="viterbi")
    np.testing.assert_array_equal(r.states, path)
    np.testing.assert_allclose(r.log_prob, log_prob, rtol=1e-8)
    np.testing.assert_array_equal(r.clusters, path // S)
    np.testing.assert_array_equal(r.sub_states, path % S)
    np.testing.assert_allclose(path_log_weight(m, em, r.states), r.log_prob, rtol=1e-10)


@pytest.mark.parametrize("g", [0.0, 0.5, 2.5])
@pytest.mark.parametrize("engine", ENGINES)
def test_viterbi_with_grammar_scale_matches_hmmlearn_kernel(g, engine, rng):
    # hmmlearn's public decode insists on normalised rows; its compiled kernel does not.
    _hmmc = pytest.importorskip("hmmlearn._hmmc")
    m = random_model(rng, 6, 2, grammar_scale=g)
    em = random_emissions(rng, 200, 6, 2)
    log_start, log_trans = m.dense()
    log_prob, path = _hmmc.viterbi(np.exp(log_start), np.exp(log_trans), em.reshape(200, -1))
    r = m.viterbi(em, engine=engine)
    np.testing.assert_array_equal(r.states, path)
    np.testing.assert_allclose(r.log_prob, log_prob, rtol=1e-8)


@pytest.mark.parametrize(
    "g, left_to_right, insertion",
    [(1.0, True, 0.0), (1.0, False, 0.0), (3.0, False, 0.0), (1.0, True, 1.5), (0.5, False, -2.0), (2.0, True, 4.0)],
)
@pytest.mark.parametrize("engine", ENGINES)
def test_against_brute_force_enumeration(g, left_to_right, insertion, engine, rng):
    K, S, T = 2, 2, 5
    if insertion:  # three clusters, so that the insertion meets a real choice of successor
        K, T = 3, 4
    m = random_model(rng, K, S, grammar_scale=g, left_to_right=left_to_right, insertion=insertion)
    em = random_emissions(rng, T, K, S, scale=1.0)
    paths, w = all_paths_log_weight(m, em)
    # the dense matrix carries exactly the weights of the definition, insertion included
    w_def = np.array([path_log_weight(m, em, p) for p in paths])
    np.testing.assert_array_equal(np.isfinite(w), np.isfinite(w_def))
    np.testing.assert_allclose(w[np.isfinite(w)], w_def[np.isfinite(w_def)], rtol=1e-12)
    best = int(np.argmax(w))
    r = m.viterbi(em, engine=engine)
    np.testing.assert_array_equal(r.states, paths[best])
    np.testing.assert_allclose(r.log_prob, w[best], rtol=1e-12)
    # forward-backward: the exact marginals of the distribution proportional to the weights
    post = m.forward_backward(em, engine=engine)
    finite = w > -np.inf
    log_z = np.log(np.sum(np.exp(w[finite] - w[best]))) + w[best]
    np.testing.assert_allclose(post.log_likelihood, log_z, rtol=1e-12)
    p = np.exp(w - log_z)
    marg = np.stack([np.bincount(paths[:, t], weights=p, minlength=K * S) for t in range(T)])
    np.testing.assert_allclose(post.state_posteriors.reshape(T, -1), marg, atol=1e-12)


def test_numba_and_numpy_paths_agree(rng):
    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    for K, S in [(16, 2), (5, 3), (3, 4)]:
        m = random_model(rng, K, S, left_to_right=bool(rng.integers(2)))
        em = random_emissions(rng, 500, K, S)
        a, b = m.viterbi(em, engine="numba"), m.viterbi(em, engine="numpy")
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_allclose(a.log_prob, b.log_prob, rtol=1e-12)


@pytest.mark.parametrize("insertion", [-3.0, 2.5])
def test_engines_agree_with_an_insertion_term(insertion, rng):
    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    for K, S in [(16, 2), (5, 3)]:
        m = random_model(rng, K, S, insertion=insertion, left_to_right=bool(rng.integers(2)))
        em = random_emissions(rng, 400, K, S)
        a, b = m.viterbi(em, engine="numba"), m.viterbi(em, engine="numpy")
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_allclose(a.log_prob, b.log_prob, rtol=1e-12)
        np.testing.assert_allclose(path_log_weight(m, em, a.states), a.log_prob, rtol=1e-10)
        fa, fb = m.forward_backward(em, engine="numba"), m.forward_backward(em, engine="numpy")
        np.testing.assert_allclose(fa.log_likelihood, fb.log_likelihood, rtol=1e-12)
        np.testing.assert_allclose(fa.state_posteriors, fb.state_posteriors, atol=1e-10)
        np.testing.assert_array_equal(m.sample(em, 20, rng=3, engine="numba"), m.sample(em, 20, rng=3, engine="numpy"))


def _n_changes(clusters):
    return int(np.count_nonzero(np.diff(np.asarray(clusters), axis=-1)))


@pytest.mark.parametrize("engine", ENGINES)
def test_insertion_moves_segment_counts_in_its_direction(engine, rng):
    """Viterbi: the number of cluster changes is non-decreasing in the insertion (a theorem: see
    bayeshead.models.insertion) and differs between the end points of the grid. The posterior
    expected number of changes grows strictly; so do the changes of sampled paths (paired over
    draws from the same uniforms: mean difference > 3 SE)."""
    K, S, T = 6, 2, 600
    base = random_model(rng, K, S)
    em = random_emissions(rng, T, K, S, scale=1.0)
    grid = [-6.0, -2.0, 0.0, 2.0, 6.0]
    models = [dataclasses.replace(base, insertion=p) for p in grid]
    counts = [_n_changes(m.viterbi(em, engine=engine).clusters) for m in models]
    expected = [_expected_changes(m, em) for m in models]
    assert all(a <= b for a, b in zip(counts, counts[1:])), counts
    assert counts[0] < counts[-1], counts
    assert all(a < b for a, b in zip(expected, expected[1:])), expected
    lo, hi = models[1], models[3]
    draws_lo, draws_hi = (m.sample(em, 200, rng=5, engine=engine) // S for m in (lo, hi))
    diffs = np.array([_n_changes(b) - _n_changes(a) for a, b in zip(draws_lo, draws_hi)])
    assert diffs.mean() > 3 * diffs.std(ddof=1) / np.sqrt(diffs.size)


def _expected_changes(m, em):
    """E[number of cluster changes | O] = sum_t (1 - P(c_t == c_{t+1})), from pairwise marginals.

    P(c_t = c_{t+1} = k) needs the joint of two frames; with the dense lattices it is
    sum over within-model moves of alpha_t(k, s) trans[k, s, s'] e_{t+1}(k, s') beta_{t+1}(k, s') / Z.
    """
    from bayeshead.models._composite_kernels import _backward_dense, _forward_dense, _logsumexp

    T, K, S = em.shape
    log_start, log_trans = m.dense()
    flat = em.reshape(T, -1)
    la = _forward_dense(log_start, log_trans, flat).reshape(T, K, S)
    lb = _backward_dense(log_trans, flat).reshape(T, K, S)
    log_z = _logsumexp(la[-1].ravel(), axis=0)
    stay = la[:-1, :, :, None] + m.log_transmat[None] + (em[1:] + lb[1:])[:, :, None, :]
    p_stay = np.exp(_logsumexp(stay.reshape(T - 1, -1), axis=1) - log_z)
    return float(np.sum(1.0 - p_stay))


@pytest.mark.parametrize("p", [np.nan, np.inf, -np.inf, True, "1", None])
def test_bad_insertion(p, rng):
    with pytest.raises(InputError, match="insertion: expected a finite log weight"):
        CompositeHMM(**_parts(rng), insertion=p)


def test_single_frame(rng):
    m = random_model(rng, 4, 2, left_to_right=False)
    em = random_emissions(rng, 1, 4, 2)
    joint = (m.log_initial[:, None] + m.log_start + em[0]).ravel()
    for engine in ENGINES:
        r = m.viterbi(em, engine=engine)
        assert r.states.tolist() == [int(np.argmax(joint))]
        np.testing.assert_allclose(r.log_prob, joint.max(), rtol=1e-12)
        post = m.forward_backward(em, engine=engine)
        p = np.exp(joint - joint.max())
        np.testing.assert_allclose(post.state_posteriors.reshape(1, -1), [p / p.sum()], atol=1e-12)
        assert m.sample(em, 3, rng=0, engine=engine).shape == (3, 1)


# ---------------------------------------------------------------------------
# forward-backward


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("K, S, left_to_right", [(16, 2, True), (4, 3, False)])
def test_forward_backward_matches_hmmlearn(K, S, left_to_right, engine, rng):
    m = random_model(rng, K, S, left_to_right=left_to_right)
    em = random_emissions(rng, 400, K, S)
    post = m.forward_backward(em, engine=engine)
    h = hmmlearn_twin(m)
    flat = em.reshape(len(em), -1)
    np.testing.assert_allclose(post.log_likelihood, h.score(flat), rtol=1e-10)
    np.testing.assert_allclose(post.state_posteriors.reshape(len(em), -1), h.predict_proba(flat), atol=1e-9)
    np.testing.assert_allclose(post.state_posteriors.sum(axis=(1, 2)), 1.0, atol=1e-12)
    np.testing.assert_allclose(post.cluster_posteriors, post.state_posteriors.sum(axis=2), atol=1e-15)


def test_long_sequence_does_not_underflow(rng):
    # 10 minutes at 60 Hz with emissions hundreds of nats apart: the scaled
    # probabilities exp(-1e5) would underflow; the log-space recursions must not.
    K, S, T = 16, 2, 36_000
    m = random_model(rng, K, S)
    em = -200.0 * rng.random((T, K, S)) ** 2
    engine = "numba" if HAVE_NUMBA else "numpy"
    post = m.forward_backward(em, engine=engine)
    h = hmmlearn_twin(m)
    assert np.isfinite(post.log_likelihood)
    np.testing.assert_allclose(post.log_likelihood, h.score(em.reshape(T, -1)), rtol=1e-10)
    np.testing.assert_allclose(post.state_posteriors.sum(axis=(1, 2)), 1.0, atol=1e-10)
    r = m.viterbi(em, engine=engine)
    _, path = h.decode(em.reshape(T, -1))
    np.testing.assert_array_equal(r.states, path)


# ---------------------------------------------------------------------------
# sampling (forward filtering, backward sampling)

# Family-wise false-alarm rate of the Monte Carlo checks below: the exact
# two-sided binomial test of every cell, Bonferroni-corrected over the cells.
FALSE_ALARM = 1e-3


def _ffbs_check(draws, paths, w, pair_frames):
    """Smallest binomial p-value of the single-frame and pairwise frequencies, and the cell count."""
    n, T = draws.shape
    N = int(paths.max()) + 1
    p = np.exp(w - np.max(w))
    p /= p.sum()
    pmins, cells = [], 0
    for t in range(T):
        probs = np.bincount(paths[:, t], weights=p, minlength=N)
        counts = np.bincount(draws[:, t], minlength=N)
        pmins.append(smallest_pvalue(counts, probs, n))
        cells += N
    for t in pair_frames:
        probs = np.bincount(paths[:, t] * N + paths[:, t + 1], weights=p, minlength=N * N)
        counts = np.bincount(draws[:, t] * N + draws[:, t + 1], minlength=N * N)
        pmins.append(smallest_pvalue(counts, probs, n))
        cells += N * N
    return min(pmins), cells


@pytest.mark.parametrize(
    "engine, g, left_to_right",
    [(e, 1.0, True) for e in ENGINES] + [(ENGINES[-1], 2.0, False)],
)
def test_ffbs_draws_match_posterior(engine, g, left_to_right, rng):
    K, S, T, n = 3, 2, 6, 20_000
    m = random_model(rng, K, S, grammar_scale=g, left_to_right=left_to_right)
    em = random_emissions(rng, T, K, S, scale=1.0)
    draws = m.sample(em, n, rng=rng, engine=engine)
    assert draws.shape == (n, T) and draws.dtype == np.int64
    paths, w = all_paths_log_weight(m, em)
    pmin, cells = _ffbs_check(draws, paths, w, pair_frames=[0, 2, 4])
    # Under a correct sampler P(pmin < FALSE_ALARM / cells) <= FALSE_ALARM.
    assert pmin >= FALSE_ALARM / cells
    # The same check rejects the posterior of a slightly different observation,
    # so it has power against errors of a few per cent in the marginals.
    _, w_wrong = all_paths_log_weight(m, em + 0.5 * rng.standard_normal(em.shape))
    assert _ffbs_check(draws, paths, w_wrong, pair_frames=[0, 2, 4])[0] < FALSE_ALARM / cells


@pytest.mark.reproducibility
def test_sample_reproducible_and_engines_agree(rng):
    m = random_model(rng, 5, 2)
    em = random_emissions(rng, 80, 5, 2, scale=1.0)
    a = m.sample(em, 10, rng=123)
    np.testing.assert_array_equal(a, m.sample(em, 10, rng=123))
    assert not np.array_equal(a, m.sample(em, 10, rng=124))
    if HAVE_NUMBA:
        # Same uniforms, same inverse-CDF arithmetic: only last-bit differences
        # between numpy's and numba's exp could separate the two engines.
        np.testing.assert_array_equal(
            m.sample(em, 50, rng=7, engine="numba"), m.sample(em, 50, rng=7, engine="numpy")
        )


def test_sampled_paths_are_possible(rng):
    m = random_model(rng, 6, 3)  # left-to-right: most moves are forbidden
    em = random_emissions(rng, 120, 6, 3)
    for path in m.sample(em, 20, rng=rng):
        assert np.isfinite(path_log_weight(m, em, path))


def test_temperature_tempers_the_emissions(rng):
    m = random_model(rng, 4, 2)
    em = random_emissions(rng, 50, 4, 2)
    for tau in (0.5, 3.0):
        np.testing.assert_array_equal(m.sample(em, 8, temperature=tau, rng=5), m.sample(em / tau, 8, rng=5))
    with pytest.raises(InputError, match="temperature"):
        m.sample(em, 2, temperature=0.0)
    with pytest.raises(InputError, match="n_samples"):
        m.sample(em, -1)
    assert m.sample(em, 0, rng=0).shape == (0, 50)


# ---------------------------------------------------------------------------
# recovery of a simulated cluster path


def _separated_problem(rng, K, S, T, spacing, min_prob):
    """Model, true path and 1-D Gaussian log-likelihoods with state means `spacing` sd apart."""
    m = random_model(rng, K, S, min_prob=min_prob)
    z = simulate_path(m, T, rng)
    means = spacing * rng.permutation(K * S).astype(float)
    noise = rng.standard_normal(T)
    x = means[z] + noise
    em = (-0.5 * (x[:, None] - means[None, :]) ** 2 - 0.5 * np.log(2 * np.pi)).reshape(T, K, S)
    return m, z, noise, em


def test_viterbi_recovers_path_when_emissions_dominate(rng):
    # Theorem used: let L = -log(smallest non-zero composite transition or
    # initial probability). If the decoded path V differs from the true path X
    # on a set D of frames, the prior can gain at most 2|D| L + L (each frame of
    # D changes at most two transitions, plus the start), while each frame of D
    # loses at least d (d/2 - |eps_t|) nats of emission (1-D unit-variance
    # Gaussians with means d apart; eps_t the noise). So if every frame has
    # d (d/2 - |eps_t|) > 3 L, Viterbi returns X exactly.
    K, S, T, d = 8, 2, 2000, 16.0
    m, z, noise, em = _separated_problem(rng, K, S, T, d, min_prob=0.05)
    log_start, log_trans = m.dense()
    L = -min(log_start[log_start > -np.inf].min(), log_trans[log_trans > -np.inf].min())
    margin = d * (d / 2 - np.abs(noise)) - 3 * L
    # With L about 6 the condition needs |eps_t| < about 6.9 sd, violated with
    # probability < 2000 * 1e-11: a failure here would mean the set-up changed.
    assert margin.min() > 0, "precondition of the recovery theorem"
    for engine in ENGINES:
        r = m.viterbi(em, engine=engine)
        np.testing.assert_array_equal(r.states, z)


def test_posterior_decoding_accuracy_with_moderate_separation(rng):
    # Means 3 sd apart: the frame-by-frame maximum-likelihood classifier errs
    # with probability at most 2 Phi(-1.5) = 0.134 per frame. The argmax of the
    # cluster posterior is the Bayes-optimal per-frame cluster classifier under
    # the true model, so its expected error is at most 0.134 too. Errors are
    # correlated within segments (mean length <= 1/(1 - 0.95) = 20 frames per
    # state); counting one effective trial per 20 frames, T = 6000 gives
    # n_eff = 300 and SE <= sqrt(0.134 * 0.866 / 300) = 0.020, so the bound
    # 0.8 is more than 3 SE below the worst expected accuracy 0.866.
    K, S, T, d = 6, 2, 6000, 3.0
    m, z, _, em = _separated_problem(rng, K, S, T, d, min_prob=0.0)
    post = m.forward_backward(em)
    acc = np.mean(np.argmax(post.cluster_posteriors, axis=1) == z // S)
    assert acc >= 0.8


# ---------------------------------------------------------------------------
# bad inputs


def _parts(rng, K=3, S=2):
    m = random_model(rng, K, S)
    return dict(
        log_initial=np.array(m.log_initial), log_start=np.array(m.log_start),
        log_transmat=np.array(m.log_transmat), log_exit=np.array(m.log_exit),
        log_bigram=np.array(m.log_bigram),
    )


@pytest.mark.parametrize(
    "field, change, match",
    [
        ("log_initial", lambda a: a[:2], "log_start"),
        ("log_initial", lambda a: a + 0.1, "log_initial.*sum to 1"),
        ("log_start", lambda a: a[:, :, None], "log_start: expected a 2-D"),
        ("log_transmat", lambda a: a[:, :1], r"log_transmat: expected shape \(3, 2, 2\)"),
        ("log_transmat", lambda a: np.where(np.isfinite(a), a - 0.01, a), r"log_transmat \+ log_exit: row"),
        ("log_exit", lambda a: np.full_like(a, np.nan), "log_exit: .*nan"),
        ("log_bigram", lambda a: np.where(np.eye(3, dtype=bool), np.log(0.5), a), "diagonal must be -inf"),
        ("log_bigram", lambda a: a - 0.5, "log_bigram: row"),
        ("log_bigram", lambda a: np.full((3, 3), np.inf), "log_bigram: .*inf"),
    ],
)
def test_bad_model_parameters(field, change, match, rng):
    parts = _parts(rng)
    parts[field] = change(parts[field])
    with pytest.raises(InputError, match=match):
        CompositeHMM(**parts)


@pytest.mark.parametrize("g", [-1.0, np.nan, np.inf, True, "1"])
def test_bad_grammar_scale(g, rng):
    with pytest.raises(InputError, match="grammar_scale"):
        CompositeHMM(**_parts(rng), grammar_scale=g)


def test_model_that_cannot_exit_may_have_empty_bigram_row():
    m = CompositeHMM([0.0], [[0.0]], [[[0.0]]], [[-np.inf]], [[-np.inf]])
    r = m.viterbi(np.zeros((4, 1, 1)))
    assert r.states.tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("engine", ENGINES)
def test_bad_emissions(engine, rng):
    m = random_model(rng, 3, 2)
    em = random_emissions(rng, 20, 3, 2)
    cases = [
        (em.reshape(20, 6), r"shape \(T, 3, 2\), got \(20, 6\)"),
        (em[:, :2], r"shape \(T, 3, 2\)"),
        (em[:0], "at least one frame"),
        (np.where(np.arange(20)[:, None, None] == 7, np.nan, em), "nan at frame 7"),
        (np.where(np.arange(20)[:, None, None] == 3, np.inf, em), "inf at frame 3"),
        (np.where(np.arange(20)[:, None, None] == 11, -np.inf, em), "frame 11 is impossible in every state"),
        ("abc", "numeric array"),
    ]
    for bad, match in cases:
        for call in (m.viterbi, m.forward_backward, lambda e, engine: m.sample(e, 2, rng=0, engine=engine)):
            with pytest.raises(InputError, match=match):
                call(bad, engine=engine)


@pytest.mark.parametrize("engine", ENGINES)
def test_unreachable_observation_is_an_error_not_nan(engine, rng):
    # Left-to-right models start in state 0; a first frame possible only in
    # states 1 can be produced by no path.
    m = random_model(rng, 3, 2)
    em = random_emissions(rng, 10, 3, 2)
    em[0, :, 0] = -np.inf
    for call in (m.viterbi, m.forward_backward, lambda e, engine: m.sample(e, 2, rng=0, engine=engine)):
        with pytest.raises(InputError, match="no composite path"):
            call(em, engine=engine)


def test_bad_engine(rng):
    m = random_model(rng, 3, 2)
    with pytest.raises(InputError, match="engine"):
        m.viterbi(np.zeros((3, 3, 2)), engine="cuda")


# ---------------------------------------------------------------------------
# the insertion fitted to a segment rate


def _mean_rate(m, ems, p):
    return np.mean([segments_per_second(dataclasses.replace(m, insertion=p).viterbi(em).clusters) for em in ems])


def test_fit_insertion_brackets_the_target_rate(rng):
    """The fitted insertion p sits where the (step) function rate(p) crosses the target:
    rate(p - d) < target <= rate(p + d) for d above the bisection's resolution (50 / 2^20)."""
    m = random_model(rng, 6, 2)
    ems = [random_emissions(rng, int(rng.integers(200, 400)), 6, 2, scale=1.0) for _ in range(5)]
    r0 = _mean_rate(m, ems, 0.0)
    for target in (1.6 * r0, 0.6 * r0):
        fit = fit_insertion(m, ems, target)
        assert (fit.insertion > 0) == (target > r0)
        assert _mean_rate(m, ems, fit.insertion - 1e-3) < target <= _mean_rate(m, ems, fit.insertion + 1e-3)
        assert fit.rate == _mean_rate(m, ems, fit.insertion) and fit.target_rate == target
    # beyond what the interval reaches: its nearer end
    assert fit_insertion(m, ems, 1e-3, bounds=(-1.0, 1.0)).insertion == -1.0
    assert fit_insertion(m, ems, 1e3, bounds=(-1.0, 1.0)).insertion == 1.0
    assert segments_per_second([1, 1, 2, 2, 2, 1], rate=6.0) == 3.0


@pytest.mark.parametrize(
    "kwargs, match",
    [({"target_rate": 0.0}, "target_rate"), ({"target_rate": np.nan}, "target_rate"), ({"bounds": (1.0, -1.0)}, "bounds"),
     ({"n_iter": 0}, "n_iter"), ({"log_emissions": []}, "log_emissions")],
)
def test_fit_insertion_bad_arguments(kwargs, match, rng):
    m = random_model(rng, 3, 2)
    args = {"log_emissions": [random_emissions(rng, 50, 3, 2)], "target_rate": 5.0, **kwargs}
    with pytest.raises(InputError, match=match):
        fit_insertion(m, args.pop("log_emissions"), args.pop("target_rate"), **args)


# ---------------------------------------------------------------------------
# upsample_path


def test_upsample_path():
    p = np.array([3, 1, 4])
    np.testing.assert_array_equal(upsample_path(p, 6), [3, 3, 1, 1, 4, 4])
    np.testing.assert_array_equal(upsample_path(p, 5), [3, 3, 1, 1, 4])
    np.testing.assert_array_equal(upsample_path(p, 9), [3, 3, 1, 1, 4, 4, 4, 4, 4])
    np.testing.assert_array_equal(upsample_path(p, 4, factor=3), [3, 3, 3, 1])
    assert upsample_path(p, 0).shape == (0,)
    assert upsample_path(p, 6).dtype == np.int64


@pytest.mark.parametrize(
    "path, n, match",
    [([0.5, 1.0], 4, "integer array"), ([[1, 2]], 4, "1-D"), ([], 3, "empty path"), ([1], -1, "n_frames"), ([1], 2.0, "n_frames")],
)
def test_upsample_path_bad_inputs(path, n, match):
    with pytest.raises(InputError, match=match):
        upsample_path(np.array(path), n)


@pytest.mark.parametrize("engine", ENGINES)
def test_posteriors_do_not_depend_on_the_normalisation_block(engine, rng, monkeypatch):
    """forward_backward normalises the frames in blocks (memory of long files): every block size gives
    the same numbers, bit for bit, including a last block shorter than the others."""
    import tracemalloc

    import bayeshead.models.composite as composite

    m = random_model(rng, 16, 2)
    em = random_emissions(rng, 1003, 16, 2)
    ref = m.forward_backward(em, engine=engine)
    for block in (1, 7, 1003, 5000):
        monkeypatch.setattr(composite, "POSTERIOR_BLOCK", block)
        post = m.forward_backward(em, engine=engine)
        np.testing.assert_array_equal(post.state_posteriors, ref.state_posteriors)
        np.testing.assert_array_equal(post.cluster_posteriors, ref.cluster_posteriors)
        assert post.log_likelihood == ref.log_likelihood
    # with small blocks the traced peak is alpha and beta (plus blocks): unblocked, the normalisation
    # adds (T, K, S) temporaries (measured 3.0 lattices with numpy, 3.5 with numba, against 2.0 and 2.5)
    em = random_emissions(rng, 6000, 16, 2)
    monkeypatch.setattr(composite, "POSTERIOR_BLOCK", 256)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        m.forward_backward(em, engine=engine)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    lattice = em.nbytes
    assert peak < 2.8 * lattice, f"peak {peak / lattice:.2f} lattices"
