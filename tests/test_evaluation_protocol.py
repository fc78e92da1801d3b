"""The evaluation protocol (DESIGN.md §9): metrics on inputs with known answers, baselines, the runner, JSON, CLI."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest
import scipy.stats

from bayeshead import InputError
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE
from bayeshead.evaluation import metrics as M
from bayeshead.evaluation.baselines import (
    RidgeReference,
    StillHead,
    partner_indices,
    stack_window,
)
from bayeshead.evaluation.protocol import (
    APPLIES,
    METRICS,
    POOLED_METRICS,
    SENTENCE_METRICS,
    SYSTEMS,
    SentenceOutputs,
    batched_frechet,
    pooled_scores,
    score_sentence,
    summarize_sentences,
    weighted_wasserstein,
)


def _random_cov(rng, d=3):
    a = rng.normal(size=(d, d))
    return a @ a.T + 0.1 * np.eye(d)


def _psd_sqrt(s):
    w, v = np.linalg.eigh(s)
    return (v * np.sqrt(np.clip(w, 0, None))) @ v.T


# ----------------------------------------------------------------------------
# correlation
# ----------------------------------------------------------------------------
def test_identical_signals_correlate_fully(rng):
    x = np.cumsum(rng.normal(size=(400, 3)), axis=0)
    assert M.canonical_correlation(x, x) == pytest.approx(1.0, abs=1e-12)
    assert M.canonical_correlation(x, 2 * x[:, ::-1] + 5) == pytest.approx(1.0, abs=1e-12)  # any invertible linear map
    np.testing.assert_allclose(M.pearson_per_angle(x, x), 1.0, atol=1e-12)
    np.testing.assert_allclose(M.pearson_per_angle(x, -x), -1.0, atol=1e-12)
    # truncation to the shorter signal
    assert M.canonical_correlation(x, x[:250]) == pytest.approx(1.0, abs=1e-12)
    assert M.mean_pearson(x[:300], x) == pytest.approx(1.0, abs=1e-12)


def test_pearson_matches_scipy_and_leaves_constant_angles_out(rng):
    a, b = rng.normal(size=(200, 3)), rng.normal(size=(180, 3))
    b[:, 1] += 0.7 * a[:180, 1]
    got = M.pearson_per_angle(a, b)
    ref = [scipy.stats.pearsonr(a[:180, d], b[:, d])[0] for d in range(3)]
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    b[:, 2] = 4.0  # a still roll: undefined, left out of the mean
    r = M.pearson_per_angle(a, b)
    assert np.isnan(r[2]) and M.mean_pearson(a, b) == pytest.approx(np.mean(r[:2]))
    assert np.isnan(M.mean_pearson(a, np.full((180, 3), 2.0)))  # a still head: no angle defined


# ----------------------------------------------------------------------------
# Frechet distance
# ----------------------------------------------------------------------------
def test_frechet_of_identical_and_shifted_samples(rng):
    x = rng.normal(size=(500, 3)) @ np.array([[2.0, 0.3, 0], [0, 1, 0.2], [0, 0, 0.5]])
    assert M.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-9)
    shift = np.array([1.5, -2.0, 0.5])
    assert M.frechet_distance(x + shift, x) == pytest.approx(np.sum(shift**2), rel=1e-9)


def test_gaussian_frechet_against_independent_formulas(rng):
    # 1-D closed form: (m1 - m2)^2 + (s1 - s2)^2
    assert M.gaussian_frechet_distance([1.0], [[4.0]], [3.0], [[9.0]]) == pytest.approx(4.0 + 1.0)
    # diagonal (commuting) covariances: |m1 - m2|^2 + sum (sd1 - sd2)^2
    v1, v2 = np.array([1.0, 4.0, 0.25]), np.array([9.0, 1.0, 0.25])
    m1, m2 = rng.normal(size=3), rng.normal(size=3)
    want = np.sum((m1 - m2) ** 2) + np.sum((np.sqrt(v1) - np.sqrt(v2)) ** 2)
    assert M.gaussian_frechet_distance(m1, np.diag(v1), m2, np.diag(v2)) == pytest.approx(want, rel=1e-10)
    # general case: tr(S1 + S2 - 2 (S1^1/2 S2 S1^1/2)^1/2) with symmetric eigen-decompositions only
    for _ in range(5):
        s1, s2 = _random_cov(rng), _random_cov(rng)
        r1 = _psd_sqrt(s1)
        want = np.sum((m1 - m2) ** 2) + np.trace(s1 + s2 - 2 * _psd_sqrt(r1 @ s2 @ r1))
        assert M.gaussian_frechet_distance(m1, s1, m2, s2) == pytest.approx(want, rel=1e-9)
        np.testing.assert_allclose(batched_frechet(m1[None], s1[None], m2[None], s2[None]), [want], rtol=1e-9)
    # a still head: zero covariance, |m1 - m2|^2 + tr(S2), no warning
    s2 = _random_cov(rng)
    assert M.gaussian_frechet_distance(m1, np.zeros((3, 3)), m2, s2) == pytest.approx(np.sum((m1 - m2) ** 2) + np.trace(s2))


def test_frechet_of_two_gaussian_samples_is_the_squared_shift(rng):
    n, d, shift = 4000, 3, np.array([0.6, 0.0, -0.8])
    x, y = rng.normal(size=(n, d)), rng.normal(size=(n, d)) + shift
    fd = M.frechet_distance(x, y)
    # |mean difference|^2 has expectation |shift|^2 + 2d/n and sd ~ 2 |shift| sqrt(2/n); the covariance
    # term is O(d^2 / n) (both sample covariances within ~sqrt(2/n) of I)
    tol = 5 * 2 * np.linalg.norm(shift) * np.sqrt(2 / n) + 2 * d / n + 10 * d * d / n
    assert abs(fd - np.sum(shift**2)) < tol


# ----------------------------------------------------------------------------
# Beat Align Score
# ----------------------------------------------------------------------------
def test_beat_align_score_known_values():
    motion = np.arange(1, 10) * 0.5
    assert M.beat_align_score(motion[2:6], motion) == pytest.approx(1.0)
    assert M.beat_align_score(motion + 0.25, motion, sigma=0.05) < np.exp(-12)  # 5 sigma away
    assert M.beat_align_score([1.1], [1.0, 3.0], sigma=0.1) == pytest.approx(np.exp(-0.5))
    assert M.beat_align_score([0.3, 2.0], [1.0, 3.0], sigma=0.5) == pytest.approx(
        np.mean([np.exp(-0.49 / 0.5), np.exp(-1 / 0.5)])
    )
    assert M.beat_align_score([1.0], []) == 0.0  # no motion beat (a still head)
    assert np.isnan(M.beat_align_score([], [1.0]))


def _nodding(t_frames, period=0.5):
    t = np.arange(t_frames) / MOTION_RATE
    return np.stack([5 * np.sin(2 * np.pi * t / period), 0 * t, 0 * t], axis=1)


def test_motion_beats_are_the_turning_points():
    m = _nodding(600, period=0.5)  # speed |cos| is 0 at the extremes of the sine: t = 0.125 + 0.25 k
    beats = M.motion_beats(m)
    want = 0.125 + 0.25 * np.arange(beats.size)
    np.testing.assert_allclose(beats, want, atol=1.0 / MOTION_RATE)
    assert M.motion_beats(np.full((300, 3), 2.0)).size == 0  # a still head has none


def test_speech_beats_find_energy_onsets_and_bas_of_aligned_motion_is_high():
    t = np.arange(300) / PROSODY_RATE
    onsets = np.array([0.5, 1.0, 1.625, 2.25, 3.0, 4.125])
    energy = np.full(t.size, -52.0)
    for o in onsets:
        energy[(t >= o) & (t < o + 0.2)] = -25.0
    found = M.speech_beats(energy)
    assert found.size == onsets.size
    np.testing.assert_allclose(found, onsets, atol=1.0 / PROSODY_RATE)
    m = _nodding(600, period=0.5)  # turning points at 0.125 + 0.25 k
    on_beats = 0.125 + 0.25 * np.array([2, 4, 7, 9, 12, 16])
    far = on_beats + 0.125  # half-way between turning points
    mb = M.motion_beats(m)
    # frame quantisation only: d <= 1/120 s
    assert M.beat_align_score(on_beats, mb) > np.exp(-((1 / MOTION_RATE) ** 2) / (2 * 0.1**2)) - 1e-12
    assert M.beat_align_score(far, mb) < np.exp(-((0.125 - 1 / MOTION_RATE) ** 2) / (2 * 0.1**2)) + 1e-12


def test_onset_detector_finds_the_syllable_nuclei_of_the_synthetic_corpus():
    """The documented onset detector against the generator's ground truth (nucleus onsets, 50 ms)."""
    from bayeshead.synthetic import generate_corpus

    truth = generate_corpus(n_sentences=6, rng=11, return_truth=True).renditions
    hits = n_found = n_true = 0
    for r in truth.values():
        found, ref = M.speech_beats(r.prosody[:, 1]), r.nuclei_s[:, 0]
        used = set()
        for f in found:
            j = int(np.argmin(np.abs(ref - f)))
            if abs(ref[j] - f) <= 0.05 and j not in used:
                used.add(j)
                hits += 1
        n_found += found.size
        n_true += ref.size
    assert hits / n_found > 0.8 and hits / n_true > 0.8, (hits, n_found, n_true)


# ----------------------------------------------------------------------------
# distributions, diversity, segments
# ----------------------------------------------------------------------------
def test_wasserstein_and_sd_ratio(rng):
    v = rng.normal(size=(300, 3))
    w = rng.normal(size=(200, 3)) * 2
    want = scipy.stats.wasserstein_distance(np.linalg.norm(v, axis=1), np.linalg.norm(w, axis=1))
    assert M.magnitude_wasserstein(v, w) == pytest.approx(want, rel=1e-12)
    assert M.magnitude_wasserstein(v, v) == pytest.approx(0.0, abs=1e-12)
    assert M.sd_ratio(2 * v, v) == pytest.approx(2.0, rel=1e-12)
    assert np.isnan(M.sd_ratio(v, np.ones((10, 3))))


def test_weighted_wasserstein_equals_scipy_with_weights(rng):
    u = [rng.normal(size=rng.integers(3, 40)) for _ in range(7)]
    v = [rng.normal(1.0, 2.0, size=rng.integers(3, 40)) for _ in range(7)]
    weights = rng.integers(0, 4, size=(30, 7)).astype(float)
    weights[0] = 0
    got = weighted_wasserstein(u, v, weights)
    assert np.isnan(got[0])
    for b in range(1, 30):
        ref = scipy.stats.wasserstein_distance(
            np.concatenate(u), np.concatenate(v), np.repeat(weights[b], [g.size for g in u]),
            np.repeat(weights[b], [g.size for g in v]),
        ) if weights[b].sum() > 0 else np.nan
        assert got[b] == pytest.approx(ref, rel=1e-10, abs=1e-12) or (np.isnan(ref) and np.isnan(got[b]))


def test_diversity_is_the_takes_diversity(rng):
    from bayeshead.bayes.sampler import Takes

    angles = rng.normal(size=(4, 150, 3))
    takes = Takes(angles, np.zeros((4, 75), dtype=int), np.ones(4), np.ones((4, 3)), "anger", "posterior", 1.0, {})
    assert M.mean_pairwise_distance(angles) == pytest.approx(takes.diversity(), rel=1e-10)
    assert M.rms_distance(angles[0], angles[0] + 2.0) == pytest.approx(2.0)
    assert np.isnan(M.mean_pairwise_distance(angles[:1]))


def test_segments_of_a_known_path():
    labels = [0, 0, 1, 1, 1, 2, 2, 0]
    assert M.count_segments(labels) == 4 and M.count_segments([]) == 0 and M.count_segments([5]) == 1
    assert M.segments_per_second(labels, rate=60) == pytest.approx(4 / (8 / 60))
    assert M.segments_per_second(np.repeat([3, 1, 3], 60), rate=60) == pytest.approx(1.0)


def test_kinematics_units():
    m = np.outer(np.arange(5.0), [1.0, 0, 0])  # 1 degree per frame
    np.testing.assert_allclose(M.angular_velocity(m), [[120.0, 0, 0]] * 4)
    np.testing.assert_allclose(M.angular_speed(m), 120.0)
    np.testing.assert_allclose(M.angular_acceleration(m**2 / 2), [[120.0**2, 0, 0]] * 3)


# ----------------------------------------------------------------------------
# baselines
# ----------------------------------------------------------------------------
def _smooth(x):
    """AR(1) filtering along time: prosody-like smooth contours."""
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -0.6], x, axis=0)


def _ridge_data(rng, *, n_utt=8, t60=240, n_lags=2, noise=0.0):
    f = 6
    w = rng.normal(size=(3, (2 * n_lags + 1) * f))
    b = np.array([2.0, -1.0, 0.5])
    pros, mots = [], []
    for _ in range(n_utt):
        p = _smooth(rng.normal(size=(t60, f)))
        y60 = stack_window(p, n_lags) @ w.T + b + noise * rng.normal(size=(t60, 3))
        pros.append(p)
        mots.append(np.repeat(y60, 2, axis=0))  # two identical 120 Hz frames: their mean is y60
    return pros, mots, w, b


def test_stack_window_layout():
    p = np.arange(12.0).reshape(4, 3)
    x = stack_window(p, 1)
    assert x.shape == (4, 9)
    np.testing.assert_array_equal(x[1], np.concatenate([p[0], p[1], p[2]]))
    np.testing.assert_array_equal(x[0], np.concatenate([p[0], p[0], p[1]]))  # the edge repeats


def test_ridge_recovers_a_known_linear_map(rng):
    pros, mots, w, b = _ridge_data(rng)
    r = RidgeReference(window=2 / 60, alphas=[1e-9]).fit(pros, mots)
    assert r.n_lags_ == 2 and r.coef_.shape == w.shape
    np.testing.assert_allclose(r.coef_, w, atol=1e-6)
    np.testing.assert_allclose(r.intercept_, b, atol=1e-6)
    np.testing.assert_allclose(r.predict_prosody_rate(pros[0]), mots[0][::2], atol=1e-6)
    assert r.predict(pros[0], n_frames=mots[0].shape[0] - 1).shape == (mots[0].shape[0] - 1, 3)


def test_ridge_predictions_sit_between_their_two_head_frames(rng):
    """Prosody frame i stands for head frames 2i and 2i+1: a ramp at 60 Hz is the ramp at 120 Hz, shifted half a frame."""
    t60 = np.arange(50.0)
    pros = [np.column_stack([t60, rng.normal(size=(50, 5))])]  # the target ignores the other features
    mots = [np.repeat(np.column_stack([t60, -t60, 0 * t60]), 2, axis=0)]
    r = RidgeReference(window=0.0, alphas=[1e-9]).fit(pros, mots)
    out = r.predict(pros[0])
    frames = np.arange(100.0)
    want = np.clip((frames - 0.5) / 2, 0, 49)  # held beyond the first and last centres
    np.testing.assert_allclose(out[:, 0], want, atol=1e-6)
    np.testing.assert_allclose(out[:, 1], -want, atol=1e-6)


def test_ridge_with_noise_recovers_the_map_within_its_standard_error(rng):
    sigma = 0.5
    pros, mots, w, _ = _ridge_data(rng, n_utt=10, t60=400, noise=sigma)
    r = RidgeReference(window=2 / 60, alphas=[1e-6]).fit(pros, mots)
    x = np.concatenate([stack_window(p, 2) for p in pros])
    xc = x - x.mean(axis=0)
    se = sigma * np.sqrt(np.diag(np.linalg.inv(xc.T @ xc)))  # OLS standard errors of each weight
    z = (r.coef_ - w) / se[None, :]
    assert np.max(np.abs(z)) < 5.0  # 90 weights, 5 sd: a false alarm is ~5e-5


def test_ridge_cross_validation_matches_sklearn(rng):
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import GroupKFold, cross_val_score

    pros, mots, _, _ = _ridge_data(rng, n_utt=9, noise=3.0)
    alphas = np.logspace(-2, 4, 7)
    groups = [f"s{i // 3}" for i in range(9)]
    r = RidgeReference(window=2 / 60, alphas=alphas, n_folds=3).fit(pros, mots, groups=groups)
    x = np.concatenate([stack_window(p, 2) for p in pros])
    y = np.concatenate([m[::2] for m in mots])
    g = np.repeat([i // 3 for i in range(9)], [p.shape[0] for p in pros])
    folds = list(GroupKFold(n_splits=3).split(x, y, groups=g))
    ref = [-cross_val_score(Ridge(alpha=a), x, y, cv=folds, scoring="neg_mean_squared_error").mean() for a in alphas]
    np.testing.assert_allclose(r.cv_mse_, ref, rtol=1e-8)
    assert r.alpha_ == alphas[int(np.argmin(ref))]


def test_still_head_and_partners(rng):
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(50, 3)) + 3
    still = StillHead().fit([a, b])
    np.testing.assert_allclose(still.mean_, np.concatenate([a, b]).mean(axis=0))
    assert still.predict(7).shape == (7, 3) and np.all(still.predict(7) == still.mean_)
    np.testing.assert_array_equal(partner_indices(["a", "a", "b", "a", "c"]), [1, 3, -1, 0, -1])


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: M.beat_align_score([1.0], [1.0], sigma=0), "sigma"),
        (lambda: M.motion_beats(np.zeros((10, 3)), smoothing=-1), "smoothing"),
        (lambda: M.speech_beats(np.zeros(10), threshold=np.nan), "threshold"),
        (lambda: M.segments_per_second([0, 1], rate=0), "rate"),
        (lambda: M.gaussian_frechet_distance([0, 0, 0], np.eye(2), [0, 0, 0], np.eye(3)), "cov1"),
        (lambda: M.frechet_distance(np.zeros((5, 3)), np.zeros((5, 2))), "y"),
        (lambda: M.canonical_correlation(np.full((5, 3), np.nan), np.zeros((5, 3))), "original"),
        (lambda: RidgeReference(window=-1).fit([np.zeros((4, 6))], [np.zeros((8, 3))]), "window"),
        (lambda: RidgeReference(alphas=[0.0]).fit([np.zeros((4, 6))], [np.zeros((8, 3))]), "alphas"),
        (lambda: RidgeReference(n_folds=1).fit([np.zeros((4, 6))], [np.zeros((8, 3))]), "n_folds"),
        (lambda: RidgeReference().fit([np.zeros((4, 6))], [np.zeros((8, 3))]), "groups"),
        (lambda: RidgeReference(alphas=[1.0]).fit([np.zeros((4, 6))], [np.zeros((20, 3))]), "motion[0]"),
        (lambda: StillHead.from_pose([1.0, 2.0]), "pose"),
        (lambda: pooled_scores([], n_bootstrap=-1), "n_bootstrap"),
    ],
)
def test_bad_parameters_name_themselves(call, name):
    with pytest.raises(InputError, match=rf"^{re.escape(name)}: "):
        call()


# ----------------------------------------------------------------------------
# the runner on constructed outputs
# ----------------------------------------------------------------------------
def _outputs(rng, n=4, t=360, shift=(1.0, 2.0, 2.0)):
    outs = []
    for i in range(n):
        rec = np.cumsum(rng.normal(size=(t + 20 * i, 3)), axis=0) * 0.1
        energy = np.full((rec.shape[0] + 1) // 2, -50.0)
        energy[20::30] = -20.0
        draws = {
            "model": (rec + np.array(shift))[None],
            "takes": np.stack([rec + np.array(shift)] * 3),
            "still": np.zeros((1, rec.shape[0], 3)),
            "recorded": rec[None],
        }
        paths = {"model": [np.repeat([0, 1, 2], 60)], "recorded": [np.repeat([0, 1, 2, 3, 4, 5], 30)]}
        outs.append(SentenceOutputs(f"u{i}", "anger", rec, energy, draws, paths, {"takes": draws["takes"]}))
    return outs


def test_scores_of_a_shifted_copy(rng):
    outs = _outputs(rng)
    sc = score_sentence(outs[0])
    assert sc["cca"]["model"] == pytest.approx(1.0) and sc["pearson"]["model"] == pytest.approx(1.0)
    assert "still" not in sc["cca"] and "recorded" not in sc["cca"]  # undefined / trivial: left out
    assert sc["bas"]["model"] == pytest.approx(sc["bas"]["recorded"])  # a shift moves no beat
    assert sc["bas"]["still"] == 0.0
    assert sc["diversity"]["takes"] == pytest.approx(0.0)
    assert sc["segments_per_second"]["model"] == pytest.approx(3 / 3.0)
    assert sc["segments_per_second"]["recorded"] == pytest.approx(6 / 3.0)
    metrics, paired = pooled_scores(outs, n_bootstrap=50, rng=1)
    fd = metrics["fd"]["model"]
    assert fd.mean == pytest.approx(9.0, rel=1e-9) and fd.se == pytest.approx(0.0, abs=1e-7) and fd.n == 4
    assert metrics["fd_velocity"]["model"].mean == pytest.approx(0.0, abs=1e-8)
    assert metrics["velocity_sd_ratio"]["model"].mean == pytest.approx(1.0)
    assert metrics["velocity_wasserstein"]["takes"].mean == pytest.approx(0.0, abs=1e-9)
    assert metrics["velocity_sd_ratio"]["still"].mean == 0.0
    assert "recorded" not in metrics["fd"] and "recorded" in metrics["diversity_between_sentences"]
    d = [M.rms_distance(a.recorded, b.recorded) for i, a in enumerate(outs) for b in outs[i + 1:]]
    assert metrics["diversity_between_sentences"]["recorded"].mean == pytest.approx(np.mean(d))
    assert metrics["diversity_between_sentences"]["still"].mean == 0.0
    still_fd = M.frechet_distance(np.concatenate([np.zeros_like(o.recorded) for o in outs]), np.concatenate([o.recorded for o in outs]))
    assert metrics["fd"]["still"].mean == pytest.approx(still_fd)
    assert paired["fd"]["still"].mean == pytest.approx(9.0 - still_fd)
    assert paired["fd"]["still"].se > 0
    # the bootstrap rows agree with the plain metric functions on the full sample
    assert set(metrics) == set(POOLED_METRICS)


def test_paired_differences_are_per_sentence():
    per = {"cca": {"model": np.array([0.5, 0.6, 0.9, np.nan]), "ridge": np.array([0.4, 0.6, 0.5, 0.7])}}
    metrics, paired = summarize_sentences(per)
    d = np.array([0.1, 0.0, 0.4])
    assert paired["cca"]["ridge"].mean == pytest.approx(d.mean()) and paired["cca"]["ridge"].n == 3
    assert paired["cca"]["ridge"].se == pytest.approx(d.std(ddof=1) / np.sqrt(3))
    assert metrics["cca"]["model"].n == 3 and "model" not in paired["cca"]


def test_every_metric_has_its_systems():
    assert set(APPLIES) == set(METRICS) == set(SENTENCE_METRICS) | set(POOLED_METRICS)
    for m, systems in APPLIES.items():
        assert set(systems) <= set(SYSTEMS), m
    assert "still" not in APPLIES["cca"] and "still" in APPLIES["bas"] and "still" in APPLIES["fd"]
    assert "recorded" not in APPLIES["fd"] and "recorded" in APPLIES["segments_per_second"]


# ----------------------------------------------------------------------------
# end to end: evaluate(), its JSON, the CLI
# ----------------------------------------------------------------------------
REQUIRED_METRICS = ("cca", "pearson", "bas", "fd", "fd_velocity", "diversity", "segments_per_second", "velocity_sd_ratio")


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    corpus = generate_corpus(n_sentences=8, rng=5)
    train, _ = corpus.split(test_fraction=0.25, rng=0)
    model = HeadMotionSynthesizer(n_clusters=4, max_iter=10, rng=0).fit(train)
    return model, corpus


@pytest.fixture(scope="module")
def small_eval(small):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    return evaluate(model, corpus, rng=3, n_takes=3, n_bootstrap=30)


def test_evaluate_json_keeps_its_keys_and_adds_the_protocol(small, small_eval):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    d = json.loads(json.dumps(small_eval.to_json_dict(), allow_nan=False))
    assert {"schema", "emotions", "kldr", "alpha", "seed", "held_out", "protocol"} <= set(d)
    for e, row in d["emotions"].items():
        assert {"n_sentences", "cca_synth_mean", "cca_synth_std", "cca_baseline_mean", "cca_walk_mean",
                "motion_coefficient", "metrics", "paired"} <= set(row)
        for m in REQUIRED_METRICS:
            assert m in row["metrics"], (e, m)
            for s, est in row["metrics"][m].items():
                assert s in APPLIES[m] and set(est) == {"mean", "se", "n"}
        assert set(row["metrics"]["cca"]) == {"model", "takes", "mismatched_prosody", "random_walk", "other_recording", "ridge"}
        assert set(row["metrics"]["bas"]) == set(SYSTEMS)
        assert set(row["metrics"]["diversity"]) == {"model", "takes"}
        assert row["metrics"]["cca"]["model"]["mean"] == pytest.approx(row["cca_synth_mean"])
        assert row["metrics"]["cca"]["mismatched_prosody"]["mean"] == pytest.approx(row["cca_baseline_mean"])
        assert row["metrics"]["cca"]["random_walk"]["mean"] == pytest.approx(row["cca_walk_mean"])
        assert row["metrics"]["bas"]["still"]["mean"] == 0.0
        assert set(row["paired"]["cca"]) == set(row["metrics"]["cca"]) - {"model"}
    assert d["protocol"]["n_takes"] == 3 and d["protocol"]["n_bootstrap"] == 30
    assert set(d["protocol"]["ridge"]["alpha"]) == set(d["emotions"])
    # the protocol draws from its own streams: the other results do not depend on it
    plain = evaluate(model, corpus, rng=3, protocol=False)
    assert plain.protocol is None and "metrics" not in plain.to_json_dict()["emotions"]["anger"]
    for e in plain.emotions:
        np.testing.assert_array_equal(plain.emotions[e].cca_synth, small_eval.emotions[e].cca_synth)
        np.testing.assert_array_equal(plain.emotions[e].cca_walk, small_eval.emotions[e].cca_walk)
    assert "Paired differences model - system" in small_eval.format()


def test_evaluate_protocol_is_reproducible(small, small_eval):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    again = evaluate(model, corpus, rng=3, n_takes=3, n_bootstrap=30)
    assert json.dumps(again.to_json_dict(), allow_nan=False) == json.dumps(small_eval.to_json_dict(), allow_nan=False)


def test_protocol_without_training_data_or_partners(small):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    train = set(model.train_ids_)
    held = [u.utterance_id for u in corpus if u.utterance_id not in train]
    anger = [i for i in held if corpus[i].emotion == "anger"]
    only_held = corpus.select(ids=[i for i in held if i not in anger[1:]])  # one anger sentence, no training data
    ev = evaluate(model, only_held, rng=0, n_takes=2, n_bootstrap=0)
    d = json.loads(json.dumps(ev.to_json_dict(), allow_nan=False))
    for row in d["emotions"].values():
        assert "ridge" not in row["metrics"]["cca"] and "still" in row["metrics"]["fd"]
        assert row["metrics"]["fd"]["model"]["se"] is None  # no bootstrap
    anger_row = d["emotions"]["anger"]["metrics"]
    assert "other_recording" not in anger_row["cca"] and "mismatched_prosody" not in anger_row["cca"]
    assert anger_row["cca"]["model"]["se"] is None and anger_row["cca"]["model"]["n"] == 1
    notes = " ".join(d["protocol"]["notes"])
    assert "no ridge reference" in notes and "one held-out sentence" in notes and "codebook" in notes


def test_recorded_segments_are_the_codebook_segmentation(small):
    from bayeshead.evaluation.protocol import codebook_path

    model, corpus = small
    for u in list(corpus)[:6]:
        path = codebook_path(model, u.motion, u.prosody.shape[0])
        assert M.count_segments(path) == len(model.label_sequences([u])[u.emotion][0])


@pytest.mark.parametrize(
    ("kwargs", "name"), [({"n_takes": 0}, "n_takes"), ({"bas_sigma": -0.1}, "bas_sigma"), ({"n_bootstrap": 1.5}, "n_bootstrap")]
)
def test_evaluate_refuses_bad_protocol_options(small, kwargs, name):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    with pytest.raises(InputError, match=rf"^{name}: expected"):
        evaluate(model, corpus, **kwargs)


def test_plot_protocol(small_eval, tmp_path):
    from bayeshead.evaluation.plots import plot_protocol

    fig = plot_protocol(small_eval.protocol, tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 20_000
    assert len([ax for ax in fig.axes if ax.get_visible()]) == len(METRICS)
    with pytest.raises(InputError, match="^metrics: "):
        plot_protocol(small_eval.protocol, metrics=["nope"])


def test_cli_evaluate_protocol_options(small, tmp_path, capsys):
    from bayeshead import save_corpus
    from bayeshead.cli import main

    model, corpus = small
    model.save(tmp_path / "m")
    save_corpus(corpus, tmp_path / "c.nc")
    args = ["evaluate", str(tmp_path / "m"), str(tmp_path / "c.nc")]
    assert main([*args, "--json", str(tmp_path / "e.json"), "--takes", "2", "--bootstrap", "10",
                 "--plot-metrics", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "Evaluation protocol" in out and "ridge" in out
    d = json.loads((tmp_path / "e.json").read_text())
    assert d["protocol"]["n_takes"] == 2 and d["protocol"]["n_bootstrap"] == 10
    assert (tmp_path / "p.png").is_file()
    assert main([*args, "--no-protocol", "--json", str(tmp_path / "f.json")]) == 0
    assert "protocol" not in json.loads((tmp_path / "f.json").read_text())
    assert main([*args, "--no-protocol", "--plot-metrics", str(tmp_path / "q.png")]) == 1
    assert "--plot-metrics" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main([*args, "--takes", "0"])
    assert info.value.code == 2 and "--takes" in capsys.readouterr().err


def test_other_recording_scores_average_over_every_other_recording(rng):
    outs = _outputs(rng)
    o = outs[0]
    others = [x.recorded for x in outs[1:]]  # of other lengths than o's
    draws = dict(o.draws, other_recording=others[0][None, : o.recorded.shape[0]])
    with_all = SentenceOutputs(o.utterance_id, o.emotion, o.recorded, o.energy, draws, o.paths, o.diversity_draws,
                               {"other_recording": others})
    sc = score_sentence(with_all)
    assert sc["cca"]["other_recording"] == pytest.approx(np.mean([M.canonical_correlation(o.recorded, x) for x in others]))
    assert sc["cca"]["other_recording"] != pytest.approx(M.canonical_correlation(o.recorded, others[0]))
    # the pooled metrics keep the partner's recording (draws)
    metrics, _ = pooled_scores([with_all, *outs[1:]], n_bootstrap=0)
    assert "other_recording" in metrics["fd"]


class _FixedCalibration:
    """A stand-in for a Calibration: the same four posterior draws of theta for every emotion."""

    draws_ = np.array([[0.2, 0.5, 1.0, 2.5], [0.4, 0.5, 1.0, 1.5], [0.2, 0.5, 1.0, 2.5], [0.4, 0.5, 1.0, 1.5]])

    def draws(self, emotion):
        return self.draws_


def test_evaluate_with_a_calibration_uses_its_posterior_mean_theta(small):
    from bayeshead.evaluation.evaluate import evaluate

    model, corpus = small
    cal = evaluate(model, corpus, rng=3, protocol=False, calibration=_FixedCalibration())
    plain = evaluate(model, corpus, rng=3, protocol=False, alpha=0.3)  # the draws' mean alpha, unit gains
    gains = np.array([0.5, 1.0, 2.0])
    for e in plain.emotions:
        # gains about the sentence mean do not change a canonical correlation, and the noise streams are the same
        np.testing.assert_allclose(cal.emotions[e].cca_synth, plain.emotions[e].cca_synth, rtol=1e-9)
        np.testing.assert_allclose(cal.emotions[e].cca_walk, plain.emotions[e].cca_walk, rtol=1e-9)
        # a range scales with its gain exactly
        np.testing.assert_allclose(cal.emotions[e].stats_synth["range"], gains * plain.emotions[e].stats_synth["range"], rtol=1e-9)
    d = cal.to_json_dict()
    assert d["calibrated"] is True and not plain.to_json_dict()["calibrated"]
    assert d["theta"]["anger"] == {"alpha": pytest.approx(0.3), "gains": pytest.approx(list(gains))}
    with pytest.raises(InputError, match="^alpha: .*calibration"):
        evaluate(model, corpus, alpha=0.3, calibration=_FixedCalibration())

