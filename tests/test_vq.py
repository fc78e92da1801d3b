"""LBG codebook (bayeshead.models.vq) and segmentation by cluster (bayeshead.models.segments)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.cluster import KMeans
from sklearn.metrics import adjusted_rand_score

from bayeshead import BayesheadError, InputError
from bayeshead.features.derivatives import n_prosody_frames
from bayeshead.models import (
    LBGQuantizer,
    Segments,
    cut_segments,
    group_label_sequences,
    group_segments,
    labels_to_prosody_rate,
    segment_labels,
)


def _blobs(rng, k, n_per, spread, scale=1.0):
    centres = rng.uniform(-spread, spread, size=(k, 3))
    X = np.concatenate([c + scale * rng.normal(size=(n_per, 3)) for c in centres])
    return X, np.repeat(np.arange(k), n_per)


# ---------------------------------------------------------------- LBG


def test_recovers_well_separated_blobs(rng):
    # 8 unit-variance blobs at the corners of a cube of side 40: a frame is
    # nearer another blob's centre only beyond 20 sd along some axis
    # (probability < 1e-80 per frame), so the partition must be exact.
    corners = 40.0 * np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    X = np.concatenate([c + rng.normal(size=(150, 3)) for c in corners])
    truth = np.repeat(np.arange(8), 150)
    for splitting in ("greedy", "binary"):
        q = LBGQuantizer(8, splitting=splitting).fit(X)
        assert adjusted_rand_score(truth, q.predict(X)) == 1.0
        # each codeword is the mean of 150 unit-variance frames: sd 1/sqrt(150)
        # per angle; 5 sd covers it with probability > 1 - 1e-5 per coordinate
        err = np.abs(q.means_[:, None, :] - corners[None]).max(-1).min(1)
        assert np.all(err < 5 / np.sqrt(150))


@pytest.mark.parametrize("k", [16, 12, 5])
def test_distortion_comparable_to_kmeans(rng, k):
    X, _ = _blobs(rng, k, 250, spread=12.0, scale=1.5)
    lbg = LBGQuantizer(k).fit(X)
    km = KMeans(k, n_init=10, random_state=0).fit(X)
    # "comparable": within 3 % of the best of 10 k-means++ restarts
    assert lbg.distortion_ <= 1.03 * km.inertia_ / X.shape[0]


def test_learned_attributes_are_consistent(rng):
    X, _ = _blobs(rng, 6, 200, spread=10.0)
    q = LBGQuantizer(6, reg_covar=1e-3).fit(X)
    labels = q.predict(X)
    assert q.means_.shape == (6, 3) and q.covariances_.shape == (6, 3, 3)
    np.testing.assert_array_equal(q.counts_, np.bincount(labels, minlength=6))
    d2 = ((X - q.means_[labels]) ** 2).sum(1)
    assert q.distortion_ == pytest.approx(d2.mean(), rel=1e-12)
    # every frame's codeword is its nearest one
    all_d2 = ((X[:, None, :] - q.means_[None]) ** 2).sum(-1)
    np.testing.assert_allclose(d2, all_d2.min(1), rtol=1e-12)
    for j in range(6):
        ref = np.cov(X[labels == j].T, bias=True) + 1e-3 * np.eye(3)
        np.testing.assert_allclose(q.covariances_[j], ref, rtol=1e-10, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(q.covariances_) > 0)


def test_small_cluster_gets_pooled_covariance(rng):
    big = rng.normal(size=(500, 3))
    far = np.array([[100.0, 0, 0], [101.0, 0, 0]])  # a 2-frame cluster: no full covariance
    X = np.concatenate([big, far])
    q = LBGQuantizer(2, reg_covar=0.5).fit(X)
    small = int(np.argmin(q.counts_))
    assert q.counts_[small] == 2
    labels = q.predict(X)
    centred = X - q.means_[labels]
    pooled = centred.T @ centred / X.shape[0]
    np.testing.assert_allclose(q.covariances_[small], pooled + 0.5 * np.eye(3), rtol=1e-10)


def test_empty_cells_are_reseeded_deterministically():
    # three distinct poses, two heavily duplicated: splitting must create
    # empty cells on the way to exactly these three codewords
    a, b, c = [0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 0.0, 50.0]
    X = np.array([a] * 100 + [b] * 100 + [c])
    for splitting in ("greedy", "binary"):
        q = LBGQuantizer(3, splitting=splitting).fit(X)
        assert q.distortion_ == 0.0
        assert sorted(map(tuple, q.means_)) == sorted(map(tuple, [a, b, c]))
        assert sorted(q.counts_.tolist()) == [1, 100, 100]


def test_deterministic(rng):
    X, _ = _blobs(rng, 5, 300, spread=6.0, scale=2.0)
    a, b = LBGQuantizer(7, rng=1).fit(X), LBGQuantizer(7, rng=2).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)


def test_bad_inputs(rng):
    X = rng.normal(size=(50, 3))
    with pytest.raises(InputError, match="n_clusters"):
        LBGQuantizer(0).fit(X)
    with pytest.raises(InputError, match="distinct"):
        LBGQuantizer(4).fit(np.repeat(X[:3], 10, axis=0))
    bad = X.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        LBGQuantizer(2).fit(bad)
    with pytest.raises(InputError, match="splitting"):
        LBGQuantizer(2, splitting="ternary").fit(X)
    with pytest.raises(BayesheadError, match="not fitted"):
        LBGQuantizer(2).predict(X)
    with pytest.raises(InputError, match="columns"):
        LBGQuantizer(2).fit(X).predict(X[:, :2])


# ---------------------------------------------------------------- segmentation


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=0, max_size=80))
def test_segments_round_trip(labels):
    segs = segment_labels(labels)
    np.testing.assert_array_equal(segs.frame_labels(), np.asarray(labels, dtype=np.int64))
    assert segs.n_frames == len(labels) == segs.lengths.sum()
    assert np.all(segs.lengths >= 1)
    assert np.all(segs.labels[1:] != segs.labels[:-1])
    np.testing.assert_array_equal(segs.starts, np.concatenate([[0], np.cumsum(segs.lengths)[:-1]])[: len(segs)])


def test_labels_to_prosody_rate_takes_frame_2i():
    for t in (1, 2, 7, 8):
        lab = np.arange(t) % 3
        out = labels_to_prosody_rate(lab)
        assert out.shape == (n_prosody_frames(t),)
        np.testing.assert_array_equal(out, lab[2 * np.arange(out.shape[0])])


def test_cut_segments_reassembles_prosody(rng):
    labels = np.array([3, 3, 1, 1, 1, 0, 3, 3, 3, 3])
    prosody = rng.normal(size=(10, 6))
    segs = segment_labels(labels)
    pieces = cut_segments(prosody, segs)
    assert [p.shape[0] for p in pieces] == [2, 3, 1, 4]
    np.testing.assert_array_equal(np.concatenate(pieces), prosody)
    with pytest.raises(InputError, match="frames"):
        cut_segments(prosody[:9], segs)


def test_grouping_by_emotion_and_cluster(rng):
    segs = [segment_labels([0, 0, 1]), segment_labels([1, 1, 1, 0])]
    pros = [rng.normal(size=(3, 6)), rng.normal(size=(4, 6))]
    groups = group_segments(pros, segs, ["happy", "neutral"])
    assert sorted(groups) == [("happiness", 0), ("happiness", 1), ("neutral", 0), ("neutral", 1)]
    np.testing.assert_array_equal(groups[("neutral", 1)][0], pros[1][:3])
    seqs = group_label_sequences(segs, ["hap", "happiness"])
    assert [s.tolist() for s in seqs["happiness"]] == [[0, 1], [1, 0]]


def test_segments_validation():
    with pytest.raises(InputError, match="different labels"):
        Segments([0, 2], [2, 2], [1, 1])
    with pytest.raises(InputError, match="contiguous"):
        Segments([0, 3], [2, 2], [1, 2])
    with pytest.raises(InputError, match="non-negative"):
        segment_labels([0, -1])
