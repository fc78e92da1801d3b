"""Colored noise, the synthesis chain and the amplitude gain (paper eq. 6, DESIGN.md 5.6-5.9, 6b)."""
import dataclasses

import numpy as np
import pytest

from bayeshead import InputError
from bayeshead.geometry import euler_to_rotation
from bayeshead.synthesis import (
    Trajectory,
    apply_amplitude,
    colored_noise,
    key_frames,
    smooth_euler,
    synthesize_trajectory,
)


@pytest.fixture
def codebook(rng):
    """K = 5 clusters: means in degrees and random SPD covariances in degrees^2."""
    k = 5
    means = rng.normal(scale=[6.0, 2.0, 2.0], size=(k, 3))
    a = rng.normal(size=(k, 3, 3)) * np.array([3.0, 1.0, 1.0])[:, None]
    cov = a @ np.swapaxes(a, 1, 2) + 0.2 * np.eye(3)
    return means, cov


def _path(rng, n_frames, k, batch=()):
    """Piecewise-constant cluster labels (segments of 5-40 frames)."""
    lengths = rng.integers(5, 40, size=batch + (n_frames // 5 + 1,))
    labels = rng.integers(0, k, size=lengths.shape)
    out = np.empty(batch + (n_frames,), dtype=np.int64)
    for idx in np.ndindex(batch):
        out[idx] = np.repeat(labels[idx], lengths[idx])[:n_frames]
    return out


def test_noise_covariance_matches_sigma(rng, codebook):
    # Per cluster, n frames of alpha W with alpha = 1. For Gaussian data the sample
    # covariance entry S_ij has standard error sqrt((S_ii S_jj + S_ij^2) / n) (and the
    # mean has sqrt(S_ii / n)); 4 standard errors per entry (two-sided 6.3e-5 each) keep
    # the chance of a false alarm over 5 clusters x (6 + 3) checked entries below 3e-3.
    _, cov = codebook
    n = 20000
    path = np.repeat(np.arange(cov.shape[0]), n)
    w = colored_noise(path, cov, alpha=1.0, rng=rng)
    for k in range(cov.shape[0]):
        x = w[path == k]
        se_cov = np.sqrt((np.outer(np.diag(cov[k]), np.diag(cov[k])) + cov[k] ** 2) / n)
        assert np.all(np.abs(np.cov(x.T, bias=True) - cov[k]) < 4 * se_cov)
        assert np.all(np.abs(x.mean(axis=0)) < 4 * np.sqrt(np.diag(cov[k]) / n))


def test_noise_scales_with_alpha_exactly(rng, codebook):
    _, cov = codebook
    path = _path(rng, 300, cov.shape[0], batch=(3,))
    e = rng.standard_normal(path.shape + (3,))
    one = colored_noise(path, cov, alpha=1.0, standard_normal=e)
    np.testing.assert_array_equal(colored_noise(path, cov, alpha=2.5, standard_normal=e), 2.5 * one)
    np.testing.assert_array_equal(colored_noise(path, cov, alpha=0.0, standard_normal=e), np.zeros_like(one))
    # the colouring is the Cholesky factor of each frame's cluster
    chol = np.linalg.cholesky(cov)
    np.testing.assert_allclose(one, np.einsum("...ij,...j->...i", chol[path], e), atol=1e-12)


def test_noise_stream_is_one_draw_per_frame(codebook):
    _, cov = codebook
    path = np.zeros((2, 50), dtype=int)
    a = colored_noise(path, cov, alpha=1.0, rng=7)
    b = colored_noise(path, cov, alpha=1.0, standard_normal=np.random.default_rng(7).standard_normal((2, 50, 3)))
    np.testing.assert_array_equal(a, b)


def test_determinism_by_seed(rng, codebook):
    means, cov = codebook
    path = _path(rng, 240, cov.shape[0], batch=(2,))
    a = synthesize_trajectory(path, means, cov, alpha=1.0, rng=11).angles
    b = synthesize_trajectory(path, means, cov, alpha=1.0, rng=np.random.default_rng(11)).angles
    c = synthesize_trajectory(path, means, cov, alpha=1.0, rng=12).angles
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_common_random_numbers_equal_the_rng_stream(rng, codebook):
    means, cov = codebook
    path = _path(rng, 361, cov.shape[0], batch=(4,))
    e = np.random.default_rng(5).standard_normal(path.shape + (3,))
    for alpha in (0.0, 0.3, 1.7):
        a = synthesize_trajectory(path, means, cov, alpha=alpha, rng=5)
        b = synthesize_trajectory(path, means, cov, alpha=alpha, standard_normal=e)
        np.testing.assert_array_equal(a.angles, b.angles)


@pytest.mark.reproducibility
def test_key_rows_only_path_is_bit_identical(rng, codebook):
    means, cov = codebook
    path = _path(rng, 250, cov.shape[0], batch=(3,))
    e = rng.standard_normal(path.shape + (3,))
    full = synthesize_trajectory(path, means, cov, alpha=0.8, standard_normal=e, return_intermediate=True)
    fast = synthesize_trajectory(path, means, cov, alpha=0.8, standard_normal=e)
    np.testing.assert_array_equal(full.angles, fast.angles)
    assert fast.mean_path is None and fast.noisy is None
    np.testing.assert_array_equal(full.mean_path, means[path])
    np.testing.assert_array_equal(full.noisy, means[path] + colored_noise(path, cov, alpha=0.8, standard_normal=e))
    np.testing.assert_array_equal(full.key_frames, key_frames(250))


def test_trajectory_passes_through_the_noisy_key_points(rng, codebook):
    means, cov = codebook
    path = _path(rng, 200, cov.shape[0])
    tr = synthesize_trajectory(path, means, cov, alpha=1.0, rng=rng, return_intermediate=True)
    kf = tr.key_frames
    r = euler_to_rotation(tr.angles[kf]).inv() * euler_to_rotation(tr.noisy[kf])
    assert np.max(r.magnitude()) < 1e-12
    np.testing.assert_allclose(tr.angles[kf], tr.noisy[kf], atol=1e-9)  # |yaw| far from 90 here


def test_alpha_zero_smooths_the_path_of_means(rng, codebook):
    means, cov = codebook
    path = _path(rng, 300, cov.shape[0], batch=(2,))
    tr = synthesize_trajectory(path, means, cov, alpha=0.0, rng=rng)
    np.testing.assert_allclose(tr.angles, smooth_euler(means[path]), atol=1e-12)
    # a single cluster and no noise is a constant trajectory
    const = synthesize_trajectory(np.full(90, 2), means, cov, alpha=0.0)
    np.testing.assert_allclose(const.angles, np.broadcast_to(means[2], (90, 3)), atol=1e-9)


def test_batch_equals_loop(rng, codebook):
    means, cov = codebook
    path = _path(rng, 150, cov.shape[0], batch=(2, 3))
    e = rng.standard_normal(path.shape + (3,))
    tr = synthesize_trajectory(path, means, cov, alpha=1.2, standard_normal=e)
    assert tr.angles.shape == (2, 3, 150, 3)
    for idx in np.ndindex(2, 3):
        one = synthesize_trajectory(path[idx], means, cov, alpha=1.2, standard_normal=e[idx])
        np.testing.assert_array_equal(tr.angles[idx], one.angles)


@pytest.mark.parametrize("n_frames", [1, 2, 7, 21])
def test_short_paths(rng, codebook, n_frames):
    means, cov = codebook
    tr = synthesize_trajectory(np.zeros(n_frames, dtype=int), means, cov, alpha=1.0, rng=rng, step=20)
    assert tr.angles.shape == (n_frames, 3)
    assert np.all(np.isfinite(tr.angles))


def test_smoothing_removes_frame_to_frame_noise(rng, codebook):
    # With noise drawn per frame, Z jitters from frame to frame; X only sees the key
    # frames, so its per-frame velocity is far below Z's (the paper's Fig. 3).
    means, cov = codebook
    path = np.zeros(600, dtype=int)
    tr = synthesize_trajectory(path, means, cov, alpha=1.0, rng=rng, return_intermediate=True)
    rz, rx = euler_to_rotation(tr.noisy), euler_to_rotation(tr.angles)
    vz = (rz[:-1].inv() * rz[1:]).magnitude().mean()
    vx = (rx[:-1].inv() * rx[1:]).magnitude().mean()
    assert vx < vz / 5


def test_trajectory_is_frozen(codebook):
    means, cov = codebook
    tr = synthesize_trajectory(np.zeros(30, dtype=int), means, cov, alpha=0.5, rng=0)
    assert isinstance(tr, Trajectory)
    with pytest.raises(dataclasses.FrozenInstanceError):
        tr.angles = None


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=-0.1), "alpha"),
        (dict(alpha=float("nan")), "alpha"),
        (dict(alpha=True), "alpha"),
        (dict(alpha=np.ones(2)), "alpha"),
        (dict(alpha=1.0, path=np.array([0, 5])), "cluster_path"),
        (dict(alpha=1.0, path=np.array([0.0, 1.0])), "cluster_path"),
        (dict(alpha=1.0, path=np.array([], dtype=int)), "cluster_path"),
        (dict(alpha=1.0, cov=np.ones((5, 3, 3))), "positive definite"),
        (dict(alpha=1.0, cov=np.triu(np.ones((5, 3, 3))) + 3 * np.eye(3)), "symmetric"),
        (dict(alpha=1.0, cov=np.ones((5, 2, 2))), "covariances"),
        (dict(alpha=1.0, standard_normal=np.zeros((4, 3))), "standard_normal"),
        (dict(alpha=1.0, standard_normal=np.zeros((3, 3)), rng=1), "not both"),
    ],
)
def test_bad_input(codebook, kwargs, match):
    means, cov = codebook
    path = kwargs.pop("path", np.array([0, 1, 2]))
    cov = kwargs.pop("cov", cov)
    with pytest.raises(InputError, match=match):
        colored_noise(path, cov, **kwargs)
    with pytest.raises(InputError, match=match):
        synthesize_trajectory(path, means, cov, **kwargs)


def test_means_must_match_covariances(codebook):
    means, cov = codebook
    with pytest.raises(InputError, match="means"):
        synthesize_trajectory([0, 1], means[:3], cov, alpha=1.0)
    with pytest.raises(InputError, match="means"):
        synthesize_trajectory([0, 1], np.full_like(means, np.nan), cov, alpha=1.0)


# --- amplitude --------------------------------------------------------------------


def test_amplitude_scales_about_the_sentence_mean(rng):
    x = rng.normal(size=(4, 100, 3)) * 3 + np.array([5.0, -2.0, 1.0])
    gains = np.array([0.5, 2.0, 1.0])
    y = apply_amplitude(x, gains)
    m = x.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(y.mean(axis=1, keepdims=True), m, atol=1e-12)
    np.testing.assert_allclose(y - m, gains * (x - m), atol=1e-12)
    np.testing.assert_allclose(y.std(axis=1), gains * x.std(axis=1), rtol=1e-12)
    np.testing.assert_allclose(apply_amplitude(x, 1.0), x, atol=1e-12)
    np.testing.assert_allclose(apply_amplitude(x, 0.0), np.broadcast_to(m, x.shape), atol=1e-12)


def test_amplitude_per_row_gains_and_center(rng):
    x = rng.normal(size=(3, 50, 3))
    gains = rng.uniform(0.5, 2.0, size=(3, 3))
    y = apply_amplitude(x, gains)
    for i in range(3):
        np.testing.assert_allclose(y[i], apply_amplitude(x[i], gains[i]), atol=1e-12)
    c = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(apply_amplitude(x, 2.0, center=c), c + 2.0 * (x - c), atol=1e-12)


@pytest.mark.parametrize(
    "gains, center, match",
    [(-1.0, None, "gains"), ([1.0, np.inf, 1.0], None, "gains"), ([1.0, 2.0], None, "gains"),
     (np.ones((7, 3)), None, "broadcast"), (1.0, [1.0, 2.0], "center")],
)
def test_amplitude_bad_input(rng, gains, center, match):
    with pytest.raises(InputError, match=match):
        apply_amplitude(rng.normal(size=(2, 10, 3)), gains, center=center)
