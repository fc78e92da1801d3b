"""The prosody-to-pose regression per emotion and cluster (bayeshead.models.pose_regression).

Oracle: scikit-learn's Ridge for every ridge fit (the pooled map and each
cluster's correction on the residual), and the formula
E[y | x, k] = x A^T + b_k + x D_k^T written out.
"""
from __future__ import annotations

import io

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from bayeshead import FileFormatError, InputError
from bayeshead.models.pose_regression import (
    PoseRegression,
    stack_window,
    upsample_poses,
)

K, F = 4, 6
MAPS = np.random.default_rng(0).normal(0.0, 0.5, size=(K, 3, 3 * F))
"""The true per-cluster maps of a window of 3 frames to the pose."""


def make_data(rng, n_sentences=6, emotions=("neutral", "anger"), small_cluster=3):
    """Sentences whose pose is a cluster-dependent linear map of the window plus noise.

    Cluster ``small_cluster`` is given a handful of frames only (below ``min_frames``).
    """
    prosody, poses, labels, emos = [], [], [], []
    for e in emotions:
        for _ in range(n_sentences):
            t = int(rng.integers(150, 250))
            z = rng.standard_normal((t, F))
            lab = np.repeat(rng.integers(0, K - 1, size=t // 25 + 1), 25)[:t]
            lab[rng.integers(t)] = small_cluster
            x = stack_window(z, 1)
            y = np.einsum("td,tqd->tq", x, MAPS[lab]) + 3.0 * lab[:, None] + 0.1 * rng.standard_normal((t, 3))
            prosody.append(z), poses.append(y), labels.append(lab), emos.append(e)
    return prosody, poses, labels, emos


@pytest.fixture(scope="module")
def data():
    return make_data(np.random.default_rng(3))


@pytest.fixture(scope="module")
def fitted(data):
    return PoseRegression(half_width=2, lam_global=10.0, lam_cluster=50.0, min_frames=30).fit(*data, n_clusters=K)


def test_stack_window_is_the_padded_window():
    z = np.arange(12.0).reshape(4, 3)
    x = stack_window(z, 1)
    assert x.shape == (4, 9)
    np.testing.assert_array_equal(x[0], np.r_[z[0], z[0], z[1]])  # edge-padded
    np.testing.assert_array_equal(x[2], np.r_[z[1], z[2], z[3]])
    np.testing.assert_array_equal(x[3], np.r_[z[2], z[3], z[3]])
    np.testing.assert_array_equal(stack_window(z, 0), z)
    with pytest.raises(InputError, match="half_width"):
        stack_window(z, -1)


def test_every_ridge_is_scikit_learns(data, fitted):
    prosody, poses, labels, emos = data
    for j, e in enumerate(fitted.emotions_):
        idx = [i for i, x in enumerate(emos) if x == e]
        X = np.concatenate([stack_window(prosody[i], 2) for i in idx])
        Y = np.concatenate([poses[i] for i in idx])
        L = np.concatenate([labels[i] for i in idx])
        ref = Ridge(alpha=10.0).fit(X, Y)
        np.testing.assert_allclose(fitted.coef_[j], ref.coef_, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(fitted.intercept_[j], ref.intercept_, rtol=1e-8, atol=1e-10)
        residual = Y - X @ fitted.coef_[j].T
        for k in range(K):
            assert fitted.n_frames_[j, k] == np.sum(L == k)
            if fitted.pooled_[j, k]:
                continue
            rk = Ridge(alpha=50.0).fit(X[L == k], residual[L == k])
            np.testing.assert_allclose(fitted.cluster_coef_[j, k], rk.coef_, rtol=1e-8, atol=1e-10)
            np.testing.assert_allclose(fitted.cluster_intercept_[j, k], rk.intercept_, rtol=1e-8, atol=1e-10)


def test_lookahead_maps_are_scikit_learns_on_the_cut_window(data, fitted):
    """Row L of lookahead_coef_ is Ridge on the columns of frames t - w .. t + L (zero after them);
    lookahead_map gives it for L < w and the full map from L = w on."""
    prosody, poses, _, emos = data
    w = fitted.half_width
    assert fitted.lookahead_coef_.shape == (len(fitted.emotions_), w, 3, fitted.n_window_features)
    for j, e in enumerate(fitted.emotions_):
        idx = [i for i, x in enumerate(emos) if x == e]
        X = np.concatenate([stack_window(prosody[i], w) for i in idx])
        Y = np.concatenate([poses[i] for i in idx])
        for L in range(w):
            v = (w + L + 1) * F
            ref = Ridge(alpha=10.0).fit(X[:, :v], Y)
            coef, intercept = fitted.lookahead_map(e, L)
            np.testing.assert_allclose(coef[:, :v], ref.coef_, rtol=1e-8, atol=1e-10)
            assert not coef[:, v:].any()
            np.testing.assert_allclose(intercept, ref.intercept_, rtol=1e-8, atol=1e-10)
        for L in (w, w + 5):
            coef, intercept = fitted.lookahead_map(e, L)
            assert coef is fitted.coef_[j] or np.array_equal(coef, fitted.coef_[j])
            assert np.array_equal(intercept, fitted.intercept_[j])
    with pytest.raises(InputError, match="lookahead"):
        fitted.lookahead_map("neutral", -1)


def test_lookahead_maps_storage(fitted):
    """They survive to_arrays/from_arrays; arrays written before them load with none (the full map
    serves every lookahead); one without the other, a wrong shape or NaN is refused."""
    back = PoseRegression.from_arrays(fitted.to_arrays())
    assert back.lookahead_coef_.tobytes() == fitted.lookahead_coef_.tobytes()
    assert back.lookahead_intercept_.tobytes() == fitted.lookahead_intercept_.tobytes()
    older = {k: v for k, v in fitted.to_arrays().items() if not k.startswith("lookahead_")}
    old = PoseRegression.from_arrays(older)
    assert old.lookahead_coef_ is None and "lookahead_coef" not in old.to_arrays()
    assert np.array_equal(old.lookahead_map("anger", 0)[0], fitted.coef_[1])
    for edit, match in [
        (lambda a: a.pop("lookahead_intercept"), "come together"),
        (lambda a: a.update(lookahead_coef=a["lookahead_coef"][:, :1]), "lookahead_coef must have shape"),
        (lambda a: a.update(lookahead_intercept=np.full_like(a["lookahead_intercept"], np.nan)), "finite"),
    ]:
        arrays = fitted.to_arrays()
        edit(arrays)
        with pytest.raises(FileFormatError, match=match):
            PoseRegression.from_arrays(arrays)


def test_small_clusters_use_the_pooled_map(fitted):
    assert np.all(fitted.pooled_ == (fitted.n_frames_ < 30))
    assert fitted.pooled_[:, 3].all() and not fitted.pooled_[:, :3].any()
    for j in range(len(fitted.emotions_)):
        np.testing.assert_array_equal(fitted.cluster_coef_[j, 3], 0.0)
        np.testing.assert_array_equal(fitted.cluster_intercept_[j, 3], fitted.intercept_[j])


def test_predict_is_the_conditional_mean_formula(data, fitted):
    z = data[0][0]
    pred = fitted.predict(z, "neutral")
    assert pred.shape == (z.shape[0], K, 3)
    X = stack_window(z, 2)
    j = fitted.emotions_.index("neutral")
    for k in range(K):
        expected = X @ fitted.coef_[j].T + fitted.cluster_intercept_[j, k] + X @ fitted.cluster_coef_[j, k].T
        np.testing.assert_allclose(pred[:, k], expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError, match="no 'sadness' model"):
        fitted.predict(z, "sadness")
    with pytest.raises(InputError, match="prosody"):
        fitted.predict(z[:, :3], "neutral")


def test_it_learns_a_cluster_dependent_map(rng):
    """On data from per-cluster linear maps (window matching, noise sd 0.1), with small penalties, the
    prediction at the true cluster reproduces the pose far better than the pooled map alone."""
    prosody, poses, labels, emos = make_data(rng, n_sentences=8, emotions=("happiness",))
    reg = PoseRegression(half_width=1, lam_global=1e-3, lam_cluster=1e-3, min_frames=30).fit(
        prosody, poses, labels, emos, n_clusters=K
    )
    z, y, lab = make_data(np.random.default_rng(99), n_sentences=1, emotions=("happiness",))[:3]
    pred = reg.predict(z[0], "happiness")[np.arange(lab[0].size), lab[0]]
    pooled = stack_window(z[0], 1) @ reg.coef_[0].T + reg.intercept_[0]
    keep = ~reg.pooled_[0, lab[0]]
    err_k = np.sqrt(np.mean((pred - y[0])[keep] ** 2))
    err_pooled = np.sqrt(np.mean((pooled - y[0])[keep] ** 2))
    assert err_k < 0.2 and err_k < 0.1 * err_pooled, (err_k, err_pooled)


@pytest.mark.reproducibility
def test_arrays_round_trip_through_npz_without_pickle(data, fitted):
    arrays = fitted.to_arrays()
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        back = PoseRegression.from_arrays({k: f[k] for k in f.files})
    assert back.emotions_ == fitted.emotions_ and back.half_width == 2 and back.lam_cluster == 50.0
    z = data[0][3]
    assert back.predict(z, "anger").tobytes() == fitted.predict(z, "anger").tobytes()


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda a: a.pop("cluster_coef"), "missing 'cluster_coef'"),
        (lambda a: a.update(coef=a["coef"][:, :, :-1]), "coef must have shape"),
        (lambda a: a.update(lam_global=np.array(-1.0)), "lam_global"),
        (lambda a: a.update(emotion_codes=np.array([0, 9])), "emotion codes"),
        (lambda a: a.update(intercept=np.full_like(a["intercept"], np.nan)), "finite"),
        (lambda a: a.update(cluster_shrink=np.array(2.0)), "cluster_shrink"),
        (lambda a: a.update(cluster_shrink=np.array([0.5, 1.0])), "cluster_shrink must be a number or three"),
    ],
)
def test_bad_arrays_are_refused(fitted, edit, match):
    arrays = fitted.to_arrays()
    edit(arrays)
    with pytest.raises(FileFormatError, match=match):
        PoseRegression.from_arrays(arrays)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"half_width": -1}, "half_width: expected an integer >= 0, got -1"),
        ({"half_width": 1.5}, "half_width"),
        ({"lam_global": 0.0}, r"lam_global: expected a finite ridge penalty > 0, got 0\.0"),
        ({"lam_cluster": np.inf}, "lam_cluster"),
        ({"min_frames": 0}, "min_frames"),
        ({"cluster_shrink": 1.5}, r"cluster_shrink: expected a number in \[0, 1\] or three of them \(pitch, yaw, roll\), got 1\.5"),
        ({"cluster_shrink": -0.1}, "cluster_shrink"),
        ({"cluster_shrink": True}, "cluster_shrink"),
        ({"cluster_shrink": (0.5, 1.0)}, r"three of them \(pitch, yaw, roll\), got \(0\.5, 1\.0\)"),
        ({"cluster_shrink": (0.5, 1.0, 1.2)}, "cluster_shrink"),
        ({"cluster_shrink": "0.5"}, "cluster_shrink"),
    ],
)
def test_bad_settings(data, kwargs, match):
    with pytest.raises(InputError, match=match):
        PoseRegression(**kwargs).fit(*data, n_clusters=K)


def test_bad_training_data(data):
    prosody, poses, labels, emos = data
    with pytest.raises(InputError, match="one entry per sentence"):
        PoseRegression().fit(prosody, poses[:-1], labels, emos, n_clusters=K)
    with pytest.raises(InputError, match="labels must be integers"):
        PoseRegression().fit(prosody, poses, [lab + K for lab in labels], emos, n_clusters=K)
    with pytest.raises(InputError, match="sentence 0"):
        PoseRegression().fit([p[:-1] for p in prosody], poses, labels, emos, n_clusters=K)


def test_upsample_poses_holds_each_frame():
    y = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(upsample_poses(y, 6), np.repeat(y, 2, axis=0))
    np.testing.assert_array_equal(upsample_poses(y, 5), np.repeat(y, 2, axis=0)[:5])
    np.testing.assert_array_equal(upsample_poses(y, 8)[6:], [y[2], y[2]])
    assert upsample_poses(np.stack([y, y]), 6).shape == (2, 6, 3)
    with pytest.raises(InputError, match="n_frames"):
        upsample_poses(y, 0)
    with pytest.raises(InputError, match="poses"):
        upsample_poses(y[:, :2], 4)


def test_block_wise_prediction_equals_the_whole(fitted, monkeypatch):
    """Long prosody is predicted PREDICT_BLOCK frames at a time: the same numbers as one block."""
    import bayeshead.models.pose_regression as pr

    z = np.random.default_rng(5).standard_normal((1000, F))
    weights = np.random.default_rng(6).dirichlet(np.ones(K), size=1000)
    whole = fitted.predict(z, "anger")
    whole_mean = fitted.predict_weighted(z, "anger", weights)
    np.testing.assert_array_equal(whole_mean, np.einsum("tk,tkj->tj", weights, whole))
    monkeypatch.setattr(pr, "PREDICT_BLOCK", 97)  # blocks that do not divide T; edges of blocks and sentence
    np.testing.assert_allclose(fitted.predict(z, "anger"), whole, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fitted.predict_weighted(z, "anger", weights), whole_mean, rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="weights: expected shape"):
        fitted.predict_weighted(z, "anger", weights[:-1])


@pytest.mark.parametrize("s", [0.0, 0.3, 1.0])
def test_cluster_shrink_scales_the_corrections(data, fitted, s):
    """cluster_shrink s: b_k -> a + s (b_k - a) and D_k -> s D_k for the clusters with their own map (1: as
    fitted, bit for bit; 0: the pooled map alone); pooled clusters unchanged; survives to_arrays/from_arrays;
    arrays without the setting (written before it existed) load with 1."""
    shrunk = PoseRegression(half_width=2, lam_global=10.0, lam_cluster=50.0, min_frames=30, cluster_shrink=s).fit(
        *data, n_clusters=K
    )
    a = fitted.intercept_[:, None, :]
    np.testing.assert_allclose(shrunk.cluster_coef_, s * fitted.cluster_coef_, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(shrunk.cluster_intercept_ - a, s * (fitted.cluster_intercept_ - a), rtol=1e-12, atol=1e-12)
    assert np.array_equal(shrunk.pooled_, fitted.pooled_) and fitted.pooled_.any()
    if s == 1.0:
        assert shrunk.cluster_intercept_.tobytes() == fitted.cluster_intercept_.tobytes()
    if s == 0.0:
        z = data[0][0]
        per = shrunk.predict(z, "neutral")
        pooled = stack_window(z, 2) @ shrunk.coef_[0].T + shrunk.intercept_[0]
        np.testing.assert_allclose(per, np.broadcast_to(pooled[:, None], per.shape), rtol=1e-12, atol=1e-12)
    back = PoseRegression.from_arrays(shrunk.to_arrays())
    assert back.cluster_shrink == s
    older = {k: v for k, v in fitted.to_arrays().items() if k != "cluster_shrink"}
    assert PoseRegression.from_arrays(older).cluster_shrink == 1.0


def test_cluster_shrink_per_angle(data, fitted):
    """Three factors scale the pitch, yaw and roll rows apart: a row at 1 stays bit for bit as fitted, a row
    at 0 is the pooled map; the triple survives to_arrays/from_arrays (a number stays a number)."""
    shrunk = PoseRegression(half_width=2, lam_global=10.0, lam_cluster=50.0, min_frames=30,
                            cluster_shrink=(0.3, 1.0, 0.0)).fit(*data, n_clusters=K)
    a = fitted.intercept_[:, None, :]
    np.testing.assert_allclose(shrunk.cluster_coef_[:, :, 0], 0.3 * fitted.cluster_coef_[:, :, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(shrunk.cluster_intercept_[..., 0] - a[..., 0],
                               0.3 * (fitted.cluster_intercept_[..., 0] - a[..., 0]), rtol=1e-12, atol=1e-12)
    assert shrunk.cluster_coef_[:, :, 1].tobytes() == fitted.cluster_coef_[:, :, 1].tobytes()
    assert shrunk.cluster_intercept_[..., 1].tobytes() == fitted.cluster_intercept_[..., 1].tobytes()
    assert not shrunk.cluster_coef_[:, :, 2].any()
    np.testing.assert_allclose(shrunk.cluster_intercept_[..., 2], np.broadcast_to(a[..., 2], shrunk.cluster_intercept_[..., 2].shape),
                               rtol=1e-12, atol=1e-12)
    arrays = shrunk.to_arrays()
    assert arrays["cluster_shrink"].shape == (3,) and fitted.to_arrays()["cluster_shrink"].shape == ()
    back = PoseRegression.from_arrays(arrays)
    assert back.cluster_shrink == (0.3, 1.0, 0.0)
    assert back.predict(data[0][0], "neutral").tobytes() == shrunk.predict(data[0][0], "neutral").tobytes()


@pytest.mark.parametrize("c", [0, 1])
def test_cluster_window_fits_the_corrections_on_the_central_frames(data, c):
    """cluster_half_width c: each D_k is scikit-learn's Ridge of the pooled map's residual on the columns of
    the frames t - c .. t + c, zero in the others; the pooled map is the whole window's as before; prediction
    is the formula with those zeros; the setting survives to_arrays/from_arrays, arrays written before it
    load as the whole window, and a file with a correction outside its window is refused."""
    prosody, poses, labels, emos = data
    w = 2
    reg = PoseRegression(half_width=w, lam_global=10.0, lam_cluster=50.0, min_frames=30, cluster_half_width=c).fit(
        *data, n_clusters=K
    )
    cols = slice((w - c) * F, (w + c + 1) * F)
    assert reg.cluster_columns() == cols
    for j, e in enumerate(reg.emotions_):
        idx = [i for i, x in enumerate(emos) if x == e]
        X = np.concatenate([stack_window(prosody[i], w) for i in idx])
        Y = np.concatenate([poses[i] for i in idx])
        L = np.concatenate([labels[i] for i in idx])
        np.testing.assert_allclose(reg.coef_[j], Ridge(alpha=10.0).fit(X, Y).coef_, rtol=1e-8, atol=1e-10)
        residual = Y - X @ reg.coef_[j].T
        for k in range(K):
            if reg.pooled_[j, k]:
                continue
            rk = Ridge(alpha=50.0).fit(X[L == k][:, cols], residual[L == k])
            np.testing.assert_allclose(reg.cluster_coef_[j, k][:, cols], rk.coef_, rtol=1e-8, atol=1e-10)
            np.testing.assert_allclose(reg.cluster_intercept_[j, k], rk.intercept_, rtol=1e-8, atol=1e-10)
            assert not np.delete(reg.cluster_coef_[j, k], np.arange(X.shape[1])[cols], axis=1).any()
        z = prosody[idx[0]]
        x = stack_window(z, w)
        expected = (x @ reg.coef_[j].T)[:, None] + reg.cluster_intercept_[j][None] + np.einsum("td,kqd->tkq", x, reg.cluster_coef_[j])
        np.testing.assert_allclose(reg.predict(z, e), expected, rtol=1e-10, atol=1e-10)
    arrays = reg.to_arrays()
    assert PoseRegression.from_arrays(arrays).cluster_half_width == c
    with pytest.raises(FileFormatError, match="zero outside the cluster window"):
        PoseRegression.from_arrays({**arrays, "cluster_coef": arrays["cluster_coef"] + 1e-3})
    whole = {k: v for k, v in PoseRegression(half_width=w, lam_global=10.0, lam_cluster=50.0, min_frames=30).fit(
        *data, n_clusters=K).to_arrays().items() if k != "cluster_half_width"}
    assert PoseRegression.from_arrays(whole)._cluster_width() == w


@pytest.mark.parametrize("c", [-1, 3, 1.0, True])
def test_bad_cluster_window(data, c):
    with pytest.raises(InputError, match=r"cluster_half_width: expected None or an integer in \[0, half_width = 2\]"):
        PoseRegression(half_width=2, cluster_half_width=c).fit(*data, n_clusters=K)
