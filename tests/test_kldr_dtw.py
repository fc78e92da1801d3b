"""KL distance rate bound (Do 2003) and DTW re-timing."""
import numpy as np
import pytest
from scipy.stats import multivariate_normal

from bayeshead.evaluation.dtw import dtw_align, warp_motion
from bayeshead.evaluation.kldr import GaussianHMM, gaussian_kl, gmm_kl_bound, kldr, kldr_matrix


def _hmm(rng, d=3, shift=0.0, stay=0.8):
    s, m = 2, 2
    trans = np.array([[stay, 1 - stay], [0.0, stay]])
    with np.errstate(divide="ignore"):
        log_t = np.log(trans)
        log_exit = np.log(np.array([0.0, 1 - stay]))
        log_start = np.log(np.array([1.0, 0.0]))
    means = rng.normal(size=(s, m, d)) * 2
    covs = np.stack([[np.eye(d) * (1 + 0.2 * i + 0.1 * j) for j in range(m)] for i in range(s)])
    return GaussianHMM(log_start, log_t, log_exit, np.full((s, m), 0.5), means + shift, covs)


def test_gaussian_kl_against_monte_carlo(rng):
    mu0, mu1 = np.array([0.0, 1.0]), np.array([0.5, -0.5])
    c0, c1 = np.array([[1.0, 0.3], [0.3, 2.0]]), np.array([[1.5, -0.2], [-0.2, 0.7]])
    n = 200_000
    x = rng.multivariate_normal(mu0, c0, size=n)
    llr = multivariate_normal(mu0, c0).logpdf(x) - multivariate_normal(mu1, c1).logpdf(x)
    # Monte Carlo estimate with 5 standard errors of tolerance
    assert gaussian_kl(mu0, c0, mu1, c1) == pytest.approx(llr.mean(), abs=5 * llr.std() / np.sqrt(n))


def test_gmm_bound_is_an_upper_bound(rng):
    w0, w1 = np.array([0.3, 0.7]), np.array([0.6, 0.4])
    mu0, mu1 = rng.normal(size=(2, 2)), rng.normal(size=(2, 2))
    cov = np.stack([np.eye(2)] * 2)
    n = 200_000
    comp = rng.choice(2, size=n, p=w0)
    x = mu0[comp] + rng.normal(size=(n, 2))

    def logpdf(w, mu):
        return np.logaddexp(*[np.log(w[k]) + multivariate_normal(mu[k], np.eye(2)).logpdf(x) for k in range(2)])

    llr = logpdf(w0, mu0) - logpdf(w1, mu1)
    # the bound must not fall below the Monte Carlo KL (5 standard errors of slack)
    assert gmm_kl_bound(w0, mu0, cov, w1, mu1, cov) >= llr.mean() - 5 * llr.std() / np.sqrt(n)


def test_kldr_zero_for_identical_and_ordered_by_perturbation(rng):
    a = _hmm(rng)
    assert kldr(a, a, n_steps=10) == 0.0
    small = GaussianHMM(**{**a.__dict__, "means": a.means + 0.1})
    large = GaussianHMM(**{**a.__dict__, "means": a.means + 0.5})
    d_small, d_large = kldr(a, small, n_steps=10), kldr(a, large, n_steps=10)
    assert 0 < d_small < d_large
    # equal mean shifts of unit-ish covariances: KL grows as shift^2
    assert d_large / d_small == pytest.approx(25.0, rel=0.35)
    labels, mat = kldr_matrix({"neutral": a, "anger": large}, n_steps=10)
    assert labels == ["neutral", "anger"] and mat[0, 0] == 0 and mat[0, 1] > 0


def test_kldr_bound_exceeds_monte_carlo_rate(rng):
    """The bound must lie above a Monte Carlo estimate of the true divergence rate."""
    a, b = _hmm(rng, stay=0.7), _hmm(rng, stay=0.6)
    t_len, n = 8, 4000

    def sample(h, r):
        x = np.empty((n, t_len, 3))
        state = np.zeros(n, int)
        for t in range(t_len):
            comp = (r.random(n) < h.weights[state, 1]).astype(int)
            mu = h.means[state, comp]
            x[:, t] = mu + r.normal(size=(n, 3)) * np.sqrt(np.stack([h.covariances[s, c, 0, 0] for s, c in zip(state, comp)]))[:, None]
            move = r.random(n) < np.exp(h.log_transmat[0, 1])
            state = np.where((state == 0) & move, 1, state)
        return x

    def loglik(h, x):
        # forward algorithm without the exit (sequences observed to length T inside the model)
        logb = np.stack([
            np.logaddexp(*[np.log(h.weights[s, m]) + multivariate_normal(h.means[s, m], h.covariances[s, m]).logpdf(x.reshape(-1, 3)).reshape(n, t_len) for m in range(2)])
            for s in range(2)
        ], axis=-1)
        alpha = h.log_start + logb[:, 0]
        for t in range(1, t_len):
            alpha = np.logaddexp.reduce(alpha[:, :, None] + h.log_transmat[None], axis=1) + logb[:, t]
        return np.logaddexp.reduce(alpha, axis=1)

    x = sample(a, rng)
    llr = (loglik(a, x) - loglik(b, x)) / t_len
    mc_upper = llr.mean() - 4 * llr.std() / np.sqrt(n)
    assert kldr(a, b, n_steps=t_len) >= mc_upper


def test_dtw_recovers_a_known_time_warp(rng):
    ta = 150
    t = np.linspace(0, 1, ta)
    feats_a = np.column_stack([np.sin(6 * t), np.cos(4 * t), t])
    warp = t ** 1.5  # b runs ahead then slows down
    tb = 120
    u = np.linspace(0, 1, tb)
    inv = u ** (1 / 1.5)
    feats_b = np.column_stack([np.sin(6 * inv), np.cos(4 * inv), inv])
    al = dtw_align(feats_a, feats_b, normalize=False)
    assert al.index_a[0] == 0 and al.index_b[-1] == tb - 1
    expected = warp * (tb - 1)
    # path quantisation: within a couple of frames
    assert np.max(np.abs(al.warp - expected)) < 3.0
    motion_b = np.column_stack([u * 10, u * 0, u * 0]).repeat(2, axis=0)[: 2 * tb]
    warped = warp_motion(motion_b, al, n_frames=2 * ta)
    assert warped.shape == (2 * ta, 3)
    assert np.all(np.diff(warped[:, 0]) >= -1e-9)  # monotone warp of a monotone signal


def test_dtw_bad_input():
    from bayeshead import InputError

    with pytest.raises(InputError, match="at least 2 frames"):
        dtw_align(np.zeros((1, 2)), np.zeros((5, 2)))
