"""Per-emotion per-cluster left-to-right GMM-HMMs (bayeshead.models.cluster_hmm)."""
import io

import numpy as np
import pomegranate
import pytest
import torch
from pomegranate.distributions import Normal
from pomegranate.gmm import GeneralMixtureModel
from pomegranate.hmm import DenseHMM
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from bayeshead import BayesheadError, FileFormatError, InputError
from bayeshead.models import ClusterHMMSet
from bayeshead.models import _baum_welch as bw

hmmlearn_hmm = pytest.importorskip("hmmlearn.hmm")

D = 3
# A known 2-state left-to-right model, 2 components per state. States differ
# by 8 sd along x, components by 6 sd along y: frames are attributed to the
# right (state, component) except with probability ~1e-3, so the estimates
# behave like complete-data maximum likelihood (tolerances below use that).
TRUE_MEANS = np.array(
    [[[-4.0, -3.0, 0.0], [-4.0, 3.0, 1.0]], [[4.0, -3.0, 0.5], [4.0, 3.0, -1.0]]]
)
TRUE_WEIGHTS = np.array([[0.3, 0.7], [0.6, 0.4]])
TRUE_SELF_LOOPS = np.array([0.8, 0.75])  # exit from the last state: 0.25


def _true_covs():
    base = np.array([[1.0, 0.3, 0.1], [0.3, 0.8, -0.2], [0.1, -0.2, 0.6]])
    scale = np.array([[1.0, 0.7], [0.5, 1.2]])
    return scale[:, :, None, None] * base


def _simulate(rng, n_segments):
    """Segments from the true model, with the true (state, component) of every frame."""
    covs = _true_covs()
    chol = np.linalg.cholesky(covs)
    segments, truth = [], []
    for _ in range(n_segments):
        # durations are geometric: P(stay) = self-loop
        dur = rng.geometric(1.0 - TRUE_SELF_LOOPS)
        states = np.repeat([0, 1], dur)
        comps = np.array([rng.choice(2, p=TRUE_WEIGHTS[s]) for s in states])
        noise = np.einsum("nij,nj->ni", chol[states, comps], rng.normal(size=(states.size, D)))
        segments.append(TRUE_MEANS[states, comps] + noise)
        truth.append((states, comps))
    return segments, truth


@pytest.fixture(scope="module")
def simulated():
    rng = np.random.default_rng(20070302)
    return _simulate(rng, 400)


@pytest.fixture(scope="module")
def fitted(simulated):
    segments, _ = simulated
    model = ClusterHMMSet(reg_covar=1e-6, min_segments=1, min_frames=1)
    return model.fit({("neutral", 0): segments}, n_clusters=1)


def _params(model, e=0, k=0):
    return bw._HMMParams(
        model.log_start_[e, k], model.log_transmat_[e, k], model.log_exit_[e, k],
        model.weights_[e, k], model.means_[e, k], model.covariances_[e, k],
    )


class _GivenStartGMMHMM(hmmlearn_hmm.GMMHMM):
    """GMMHMM that starts from the parameters it is given.

    hmmlearn 0.3's GMMHMM._init runs k-means even with ``init_params=""``
    (and ignores the result); skip that.
    """

    def _init(self, X, lengths=None):
        self._check_and_set_n_features(X)
        self._init_covar_priors()
        self._fix_priors_shape()


def _hmmlearn_with_exit(p, *, far=1e3, **kwargs):
    """hmmlearn GMMHMM equal to a left-to-right model with exit, by an absorbing state.

    State S is entered on exit and emits the appended dummy frame ``far * 1``;
    its density at the real frames, and the real states' density at the dummy
    frame, are exp(-O(far^2)) = 0 in float64. So
    ``score(X + [dummy]) = log P(X, exit) + log N(dummy; dummy, I)``.
    """
    s, m, d = p.means.shape
    h = _GivenStartGMMHMM(n_components=s + 1, n_mix=m, covariance_type="full", init_params="", **kwargs)
    trans = np.zeros((s + 1, s + 1))
    trans[:s, :s] = np.exp(p.log_trans)
    trans[:s, s] = np.exp(p.log_exit)
    trans[s, s] = 1.0
    h.startprob_ = np.append(np.exp(p.log_start), 0.0)
    h.transmat_ = trans
    h.weights_ = np.vstack([p.weights, np.full(m, 1.0 / m)])
    h.means_ = np.concatenate([p.means, np.full((1, m, d), far)])
    h.covars_ = np.concatenate([p.covs, np.broadcast_to(np.eye(d), (1, m, d, d))])
    offset = -0.5 * d * np.log(2 * np.pi)
    return h, np.full((1, d), far), offset


# ---------------------------------------------------------------- recovery


def test_recovers_known_parameters(fitted, simulated):
    _, truth = simulated
    states = np.concatenate([t[0] for t in truth])
    comps = np.concatenate([t[1] for t in truth])
    covs = _true_covs()
    assert fitted.converged_[0, 0] and fitted.fallback_[0, 0] == 0
    for s in range(2):
        frames_s = np.sum(states == s)
        # components come out in LBG order: match them to the truth along y
        order = np.argsort(fitted.means_[0, 0, s, :, 1])
        for m_true, m_fit in enumerate(order):
            n_c = np.sum((states == s) & (comps == m_true))
            # mean of n_c frames: sd sqrt(Sigma_dd / n_c); 5 sd per coordinate
            tol = 5 * np.sqrt(np.diag(covs[s, m_true]) / n_c)
            assert np.all(np.abs(fitted.means_[0, 0, s, m_fit] - TRUE_MEANS[s, m_true]) < tol)
            # proportion n_c / frames_s: sd sqrt(w (1 - w) / frames_s)
            w = TRUE_WEIGHTS[s, m_true]
            assert abs(fitted.weights_[0, 0, s, m_fit] - w) < 5 * np.sqrt(w * (1 - w) / frames_s)
            # sample variance of n_c frames: sd sigma^2 sqrt(2 / n_c)
            var_tol = 5 * np.diag(covs[s, m_true]) * np.sqrt(2 / n_c)
            got = np.diag(fitted.covariances_[0, 0, s, m_fit])
            assert np.all(np.abs(got - np.diag(covs[s, m_true])) < var_tol)
        # self-loop: (frames_s - n_seg) stays out of frames_s trials
        a = TRUE_SELF_LOOPS[s]
        got = np.exp(fitted.log_transmat_[0, 0, s, s])
        assert abs(got - a) < 5 * np.sqrt(a * (1 - a) / frames_s)
    np.testing.assert_allclose(np.exp(fitted.log_exit_[0, 0, 1]), 1 - np.exp(fitted.log_transmat_[0, 0, 1, 1]))


def test_left_to_right_structure(fitted):
    assert fitted.log_start_[0, 0, 0] == 0.0 and np.isneginf(fitted.log_start_[0, 0, 1])
    assert np.isneginf(fitted.log_transmat_[0, 0, 1, 0])
    assert np.isneginf(fitted.log_exit_[0, 0, 0]) and np.isfinite(fitted.log_exit_[0, 0, 1])
    total = np.exp(fitted.log_transmat_).sum(-1) + np.exp(fitted.log_exit_)
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(fitted.weights_.sum(-1), 1.0, rtol=0, atol=1e-14)


# ---------------------------------------------------------------- cross-checks with hmmlearn / scipy


def test_log_likelihood_matches_hmmlearn(fitted, simulated):
    segments, _ = simulated
    ours = fitted.segment_log_likelihood(segments[:60], emotion="neutral", cluster=0)
    h, dummy, offset = _hmmlearn_with_exit(_params(fitted))
    ref = np.array([h.score(np.vstack([x, dummy])) - offset for x in segments[:60]])
    np.testing.assert_allclose(ours, ref, rtol=1e-9)
    # and the stored training log-likelihood is the same forward algorithm
    total = fitted.segment_log_likelihood(segments, emotion="neutral", cluster=0).sum()
    assert fitted.log_likelihood_[0, 0] == pytest.approx(total, rel=1e-12)


def test_one_baum_welch_iteration_matches_hmmlearn(simulated):
    # Our E-step + pomegranate's M-step (float32) against hmmlearn's float64
    # EM from the same start. hmmlearn 0.3 centres the covariance update on
    # the previous means, which adds (mu_new - mu_old)(mu_new - mu_old)^T to
    # the maximum-likelihood covariance; that term is removed before comparing.
    segments = simulated[0][:150]
    init = bw._time_split_init(segments, n_states=2, n_mixtures=2, covariance_type="full", reg_covar=1e-10)
    h, dummy, _ = _hmmlearn_with_exit(init, n_iter=1, params="stmcw")
    X = np.vstack([np.vstack([x, dummy]) for x in segments])
    h.fit(X, [x.shape[0] + 1 for x in segments])
    with bw._torch_single_thread():
        (res,) = bw._baum_welch(
            [segments], [init], ["test"], covariance_type="full", max_iter=1, tol=0.0, reg_covar=1e-10
        )
    assert res.n_iter == 1
    ours = res.params
    np.testing.assert_allclose(ours.means, h.means_[:2], rtol=1e-4, atol=1e-5)
    shift = h.means_[:2] - init.means
    ml_covs = h.covars_[:2] - shift[..., :, None] * shift[..., None, :]
    np.testing.assert_allclose(ours.covs, ml_covs, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(ours.weights, h.weights_[:2], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.exp(ours.log_trans), h.transmat_[:2, :2], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.exp(ours.log_exit), h.transmat_[:2, 2], rtol=1e-4, atol=1e-6)
    # the log-likelihood of the start, from our E-step, is hmmlearn's
    offset = -0.5 * D * np.log(2 * np.pi)
    h0, dummy, _ = _hmmlearn_with_exit(init)
    ref = sum(h0.score(np.vstack([x, dummy])) - offset for x in segments)
    with bw._torch_single_thread():
        (res0,) = bw._baum_welch(
            [segments], [init], ["test"], covariance_type="full", max_iter=0, tol=0.0, reg_covar=1e-10
        )
    assert res0.log_likelihood == pytest.approx(ref, rel=1e-10)


def test_emission_log_likelihood_matches_scipy(fitted, rng):
    X = rng.normal(scale=4.0, size=(300, D))
    got = fitted.emission_log_likelihood(X, "neu")
    assert got.shape == (300, 1, 2) and got.dtype == np.float64
    for s in range(2):
        comps = [
            np.log(fitted.weights_[0, 0, s, m])
            + multivariate_normal(fitted.means_[0, 0, s, m], fitted.covariances_[0, 0, s, m]).logpdf(X)
            for m in range(2)
        ]
        np.testing.assert_allclose(got[:, 0, s], logsumexp(comps, axis=0), rtol=1e-10)


# ---------------------------------------------------------------- pitfall (a): the default initialisation


def _ragged_two_level(rng, n=40):
    out = []
    for _ in range(n):
        length = int(rng.integers(2, 30))
        first = max(1, int(length * rng.uniform(0.2, 0.8)))
        out.append(np.concatenate([rng.normal(-1, 1, (first, 6)), rng.normal(1, 1, (length - first, 6))]))
    return out


@pytest.mark.skipif(pomegranate.__version__ != "1.1.2", reason="documents a measured pomegranate 1.1.2 failure")
def test_default_pomegranate_init_fails_where_time_split_does_not(rng):
    segments = _ragged_two_level(rng)
    f32 = lambda a: np.array(a, dtype=np.float32)  # noqa: E731
    states = [GeneralMixtureModel([Normal(), Normal()], random_state=0) for _ in range(2)]
    naive = DenseHMM(
        states, edges=f32([[0.9, 0.1], [0.0, 0.9]]), starts=f32([1, 0]), ends=f32([0, 0.1]),
        max_iter=10, random_state=0,
    )
    with bw._torch_single_thread():
        try:
            naive.fit([torch.from_numpy(x.astype(np.float32)) for x in segments])
            failed = bool(torch.isnan(naive.edges).any())
        except RuntimeError:  # torch's LinAlgError: a non-PD covariance from the same bad start
            failed = True
    assert failed, "pomegranate's k-means start was expected to break this left-to-right fit"
    model = ClusterHMMSet(min_segments=1, min_frames=1).fit({("neutral", 0): segments}, n_clusters=1)
    arrays = model.to_arrays()
    for name in ("log_transmat", "log_exit", "weights", "means", "covariances", "log_likelihood"):
        assert not np.any(np.isnan(arrays[name])), name
    assert np.isfinite(model.log_likelihood_[0, 0])


# ---------------------------------------------------------------- batching, determinism, storage


def test_batched_fit_equals_separate_fits(simulated, rng):
    a = simulated[0][:120]
    b = [x + np.array([0.0, 0.0, 5.0]) for x in simulated[0][200:320]]
    kw = dict(min_segments=1, min_frames=1)
    joint = ClusterHMMSet(**kw).fit({("neutral", 0): a, ("neutral", 1): b}, n_clusters=2)
    only_a = ClusterHMMSet(**kw).fit({("neutral", 0): a}, n_clusters=1)
    only_b = ClusterHMMSet(**kw).fit({("neutral", 1): b}, n_clusters=2)
    for name in ("means_", "covariances_", "weights_", "log_transmat_", "log_exit_", "log_likelihood_", "n_iter_"):
        np.testing.assert_array_equal(getattr(joint, name)[0, 0], getattr(only_a, name)[0, 0])
        np.testing.assert_array_equal(getattr(joint, name)[0, 1], getattr(only_b, name)[0, 1])


def test_deterministic_and_round_trips_through_npz(simulated):
    data = {("neutral", 0): simulated[0][:100], ("anger", 0): simulated[0][100:130]}
    one = ClusterHMMSet(rng=1).fit(data, n_clusters=2)
    two = ClusterHMMSet(rng=2).fit(data, n_clusters=2)
    a1, a2 = one.to_arrays(), two.to_arrays()
    assert a1.keys() == a2.keys()
    for key in a1:
        np.testing.assert_array_equal(a1[key], a2[key])
    buf = io.BytesIO()
    np.savez(buf, **a1)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        back = ClusterHMMSet.from_arrays(dict(f))
    for key, value in back.to_arrays().items():
        assert value.dtype == a1[key].dtype
        np.testing.assert_array_equal(value, a1[key])
    X = np.vstack(simulated[0][:5])
    np.testing.assert_array_equal(back.emission_log_likelihood(X, "anger"), one.emission_log_likelihood(X, "anger"))
    broken = dict(a1)
    broken["weights"] = broken["weights"] * 2
    with pytest.raises(FileFormatError):
        ClusterHMMSet.from_arrays(broken)


# ---------------------------------------------------------------- sparse data and short segments


def test_fallbacks_and_short_segments(simulated, rng):
    segs = simulated[0]
    data = {
        ("neutral", 0): segs[:150],
        ("anger", 0): segs[150:152],  # 2 segments < min_segments: pooled model of cluster 0
        ("neutral", 1): [rng.normal(size=(1, D)) for _ in range(7)],  # all too short: no data anywhere
        ("anger", 2): segs[152:160] + [rng.normal(size=(1, D))],
    }
    model = ClusterHMMSet(min_segments=5, min_frames=20).fit(data, n_clusters=4)
    assert model.emotions_ == ("neutral", "anger")
    # neutral has no cluster-2 data but anger has enough: neutral uses the pooled model
    np.testing.assert_array_equal(model.fallback_, [[0, 2, 1, 2], [1, 2, 0, 2]])
    np.testing.assert_array_equal(model.n_short_segments_, [[0, 7, 0, 0], [0, 0, 1, 0]])
    np.testing.assert_array_equal(model.n_segments_, [[150, 0, 0, 0], [2, 0, 8, 0]])
    pooled_frames = sum(x.shape[0] for x in segs[:152])
    assert model.train_frames_[1, 0] == pooled_frames
    assert model.n_frames_[1, 0] == sum(x.shape[0] for x in segs[150:152])
    # the broad model: every state and component is the Gaussian of all usable frames
    usable = np.vstack(segs[:160])
    for e, k in [(0, 1), (0, 3), (1, 1), (1, 3)]:
        np.testing.assert_allclose(model.means_[e, k], np.broadcast_to(usable.mean(0), (2, 2, D)), rtol=1e-12)
        assert np.isnan(model.log_likelihood_[e, k])
    assert np.all(np.isfinite(model.log_likelihood_[model.fallback_ < 2]))


# ---------------------------------------------------------------- errors


def test_bad_inputs(simulated):
    segs = simulated[0][:20]
    bad = [x.copy() for x in segs]
    bad[3][1, 2] = np.nan
    with pytest.raises(InputError, match=r"\('neutral', 0\)\]\[3\].*NaN"):
        ClusterHMMSet().fit({("neutral", 0): bad}, n_clusters=1)
    with pytest.raises(InputError, match="n_states = 2 frames"):
        ClusterHMMSet().fit({("neutral", 0): [x[:1] for x in segs]}, n_clusters=1)
    with pytest.raises(InputError, match=r"\[0, 1\)"):
        ClusterHMMSet().fit({("neutral", 1): segs}, n_clusters=1)
    with pytest.raises(InputError, match="features"):
        ClusterHMMSet().fit({("neutral", 0): segs + [np.zeros((4, D + 1))]}, n_clusters=1)
    with pytest.raises(InputError, match="unknown emotion"):
        ClusterHMMSet().fit({("calm", 0): segs}, n_clusters=1)
    with pytest.raises(InputError, match="n_clusters"):
        ClusterHMMSet().fit({("neutral", 0): segs}, n_clusters=0)
    with pytest.raises(InputError, match="covariance_type"):
        ClusterHMMSet(covariance_type="tied").fit({("neutral", 0): segs}, n_clusters=1)
    with pytest.raises(BayesheadError, match="not fitted"):
        ClusterHMMSet().emission_log_likelihood(segs[0], "neutral")
    model = ClusterHMMSet(min_segments=1, min_frames=1).fit({("neutral", 0): segs}, n_clusters=1)
    with pytest.raises(InputError, match="not in the training data"):
        model.emission_log_likelihood(segs[0], "anger")
    with pytest.raises(InputError, match="shape"):
        model.emission_log_likelihood(segs[0][:, :2], "neutral")
    assert np.isneginf(model.segment_log_likelihood([segs[0][:1]], emotion="neutral", cluster=0)[0])


def test_collapsed_component_stops_em_with_a_warning(simulated):
    segments = simulated[0][:50]
    p = bw._time_split_init(segments, n_states=2, n_mixtures=2, covariance_type="full", reg_covar=1e-3)
    hmm = bw._to_pomegranate(p, "full")
    X = np.vstack(segments)
    gamma = np.zeros((X.shape[0], 2))
    gamma[:, 0] = 1.0  # state 1 gets no frames at all
    with bw._torch_single_thread():
        out = bw._pomegranate_m_step(
            hmm, torch.from_numpy(X.astype(np.float32)), gamma, np.eye(2), np.array([50.0, 0]), np.array([0, 50.0]),
            covariance_type="full", reg_covar=1e-3,
        )
    assert out is None


def test_failed_update_stops_em_at_last_good_parameters(simulated, monkeypatch):
    segments = simulated[0][:80]
    real = bw._pomegranate_m_step
    calls = []

    def third_update_fails(*args, **kwargs):
        calls.append(None)
        return None if len(calls) == 3 else real(*args, **kwargs)

    kw = dict(n_mixtures=1, tol=0.0, min_segments=1, min_frames=1)
    reference = ClusterHMMSet(max_iter=2, **kw).fit({("neutral", 0): segments}, n_clusters=1)
    monkeypatch.setattr(bw, "_pomegranate_m_step", third_update_fails)
    model = ClusterHMMSet(**kw)
    with pytest.warns(UserWarning, match=r"emotion='neutral', cluster=0\).*after 2 iterations") as record:
        model.fit({("neutral", 0): segments}, n_clusters=1)
    assert record[0].filename == __file__  # the warning points at the caller
    assert model.n_iter_[0, 0] == 2 and not model.converged_[0, 0]
    np.testing.assert_array_equal(model.means_, reference.means_)
    assert model.log_likelihood_[0, 0] == reference.log_likelihood_[0, 0]


def test_diagonal_covariances(simulated):
    model = ClusterHMMSet(covariance_type="diag", min_segments=1, min_frames=1)
    model.fit({("happy", 0): simulated[0][:150]}, n_clusters=1)
    cov = model.covariances_[0, 0]
    off = cov * (1 - np.eye(D))
    assert np.all(off == 0) and np.all(np.diagonal(cov, axis1=-2, axis2=-1) > 0)
    assert np.isfinite(model.log_likelihood_[0, 0])

