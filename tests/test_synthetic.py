"""The synthetic corpus generator: statistics, determinism, shapes, audio, markers.

Statistics are computed here with plain numpy (not with bayeshead.analysis)
so the generator and the analysis check each other.

Tolerances. Sentences are the independent units; every statistic is a mean
of per-sentence values or a ratio of per-sentence sums, so its standard
error follows from the spread over sentences (delta method: a ratio
R = sum a_u / sum b_u has influence values psi_u = (a_u - R b_u) / mean(b)
and SE(R) = sd(psi) / sqrt(n); a square root s = sqrt(R) has
SE(s) = SE(R) / (2 s)). Differences between emotions are paired by sentence
(all emotions render the same sentences), so SE(R_a - R_b) uses
psi_a - psi_b. Against GENERATOR_TARGETS (long-run values from
TARGET_SENTENCES sentences) the target's own error is
SE * sqrt(n / TARGET_SENTENCES). With n = 500 sentences per emotion the
statistics are close to normal, and |z| < 4 has a false-alarm rate of 6e-5
per check (about 0.3 % over the ~50 checks of this file). Ordering checks
assert a one-sided z > 2.33 (1 % level); their power comes from the sizes
of the true gaps, written beside each check.
"""
from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.io import wavfile
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead.data.corpus import Corpus, load_corpus, save_corpus
from bayeshead.data.emotions import EMOTIONS
from bayeshead.features.derivatives import n_prosody_frames, prosody_features
from bayeshead.geometry.rotations import euler_to_rotation
from bayeshead.synthetic import (
    DESIGN_TARGETS,
    FACE_TEMPLATE,
    GENERATOR_TARGETS,
    MARKER_NAMES,
    NOSE_INDEX,
    PAPER_NEUTRAL,
    TARGET_SENTENCES,
    frame_rms_db,
    generate_corpus,
    generate_sentence,
    render_markers,
    synthesize_waveform,
    write_corpus_wavs,
)

N_STAT = 500  # sentences per emotion for the statistical checks (~3 s to generate)
Z_TARGET = 4.0
Z_ORDER = 2.33


# ----------------------------------------------------------------------------
# Plain-numpy statistics with standard errors
# ----------------------------------------------------------------------------
def first_canonical_correlation(x: np.ndarray, y: np.ndarray) -> float:
    """Largest canonical correlation of x (n, p) and y (n, q): QR of each, SVD of Qx'Qy."""
    qx, _ = np.linalg.qr(x - x.mean(axis=0))
    qy, _ = np.linalg.qr(y - y.mean(axis=0))
    return float(np.linalg.svd(qx.T @ qy, compute_uv=False)[0])


def sentence_table(corpus: Corpus, emotion: str) -> dict:
    """Per-sentence sums and values of one emotion, ordered by sentence id."""
    utts = sorted(corpus.select(emotion=emotion), key=lambda u: u.sentence)
    vel = [np.linalg.norm(np.diff(u.motion, axis=0), axis=1) * 120.0 for u in utts]
    return {
        "sentence": [u.sentence for u in utts],
        "cca": np.array([first_canonical_correlation(u.motion[::2], u.prosody) for u in utts]),
        "cca_mismatched": mismatched_cca([u.motion for u in utts], [u.prosody for u in utts]),
        "ss": np.array([((u.motion - u.motion.mean(axis=0)) ** 2).sum(axis=0) for u in utts]),
        "T": np.array([u.motion.shape[0] for u in utts], dtype=float),
        "range": np.array([np.ptp(u.motion, axis=0) for u in utts]),
        "vsum": np.array([v.sum() for v in vel]),
        "v2sum": np.array([(v**2).sum() for v in vel]),
        "V": np.array([v.size for v in vel], dtype=float),
        "duration": np.array([u.duration for u in utts]),
    }


def mismatched_cca(motions, prosodies) -> np.ndarray:
    """CCA of each sentence's head motion with the NEXT sentence's prosody (cyclic), cut to the shorter."""
    out = []
    for j, m in enumerate(motions):
        x, y = m[::2], prosodies[(j + 1) % len(prosodies)]
        k = min(len(x), len(y))
        out.append(first_canonical_correlation(x[:k], y[:k]))
    return np.array(out)


def ratio(a: np.ndarray, b: np.ndarray):
    """Ratio estimator sum(a)/sum(b) over sentences and its influence values."""
    r = a.sum(axis=0) / b.sum()
    psi = (a - np.multiply.outer(b, r) if np.ndim(r) else a - r * b) / b.mean()
    return r, psi


def statistics(tab: dict) -> dict:
    """Each statistic as (estimate, influence values (n, ...)); SE = sd(psi)/sqrt(n)."""
    n = tab["T"].size
    var, psi_var = ratio(tab["ss"], tab["T"])
    mc = np.sqrt(var)
    m1, psi1 = ratio(tab["vsum"], tab["V"])
    m2, psi2 = ratio(tab["v2sum"], tab["V"])
    vsd = np.sqrt(m2 - m1**2)
    return {
        "cca_mean": (tab["cca"].mean(), tab["cca"] - tab["cca"].mean()),
        "cca_mismatched_mean": (tab["cca_mismatched"].mean(), tab["cca_mismatched"] - tab["cca_mismatched"].mean()),
        "variance": (var, psi_var),
        "motion_coefficient": (mc, psi_var / (2.0 * mc)),
        "range": (tab["range"].mean(axis=0), tab["range"] - tab["range"].mean(axis=0)),
        "velocity_mean": (m1, psi1),
        "velocity_sd": (vsd, (psi2 - 2.0 * m1 * psi1) / (2.0 * vsd)),
        "duration_mean": (tab["duration"].mean(), tab["duration"] - tab["duration"].mean()),
        "n": n,
    }


def se(psi: np.ndarray) -> np.ndarray:
    return psi.std(axis=0, ddof=1) / np.sqrt(psi.shape[0])


@pytest.fixture(scope="module")
def stat_corpus():
    return generate_corpus(n_sentences=N_STAT, rng=np.random.default_rng(20070302))


@pytest.fixture(scope="module")
def stats(stat_corpus):
    tables = {e: sentence_table(stat_corpus, e) for e in EMOTIONS}
    for tab in tables.values():  # pairing by sentence relies on this
        assert tab["sentence"] == tables["neutral"]["sentence"]
    return {e: statistics(t) for e, t in tables.items()}, tables


# ----------------------------------------------------------------------------
# Statistics against the ground truth
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("emotion", EMOTIONS)
@pytest.mark.parametrize(
    "name",
    ["cca_mean", "cca_mismatched_mean", "motion_coefficient", "range", "velocity_mean", "velocity_sd", "duration_mean"],
)
def test_statistics_match_generator_targets(stats, emotion, name):
    st_, _ = stats
    est, psi = st_[emotion][name]
    target = GENERATOR_TARGETS[emotion]
    want = target.duration_s[1] if name == "duration_mean" else getattr(target, name)
    s = se(psi)
    s_total = s * np.sqrt(1.0 + st_[emotion]["n"] / TARGET_SENTENCES)
    z = (np.asarray(est) - np.asarray(want)) / s_total
    assert np.all(np.abs(z) < Z_TARGET), f"{emotion} {name}: measured {est}, target {want}, z = {z}"


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_durations_mostly_inside_the_stated_interval(stats, emotion):
    _, tables = stats
    low, _, high = GENERATOR_TARGETS[emotion].duration_s
    d = tables[emotion]["duration"]
    outside = np.mean((d < low) | (d > high))
    # 5 % lie outside [p2.5, p97.5] in the long run; binomial SE at n sentences.
    assert outside < 0.05 + Z_TARGET * np.sqrt(0.05 * 0.95 / d.size)
    assert 1.5 < d.min() and d.max() < 5.5


def paired_z(stats, a: str, b: str, name: str) -> np.ndarray:
    """z of statistic(a) - statistic(b), paired by sentence."""
    st_, _ = stats
    est_a, psi_a = st_[a][name]
    est_b, psi_b = st_[b][name]
    return (np.asarray(est_a) - np.asarray(est_b)) / se(psi_a - psi_b)


@pytest.mark.parametrize("emotion", ["sadness", "happiness", "anger"])
@pytest.mark.parametrize("name", ["variance", "range", "velocity_mean"])
def test_emotional_activity_above_neutral(stats, emotion, name):
    # True gaps are at least 30 % (sadness pitch motion coefficient 4.4 vs 3.3),
    # more than 10 SE at n = 500: the power of z > 2.33 is essentially 1.
    z = paired_z(stats, emotion, "neutral", name)
    assert np.all(z > Z_ORDER), f"{emotion} vs neutral {name}: z = {z}"


@pytest.mark.parametrize("other", ["happiness", "anger"])
@pytest.mark.parametrize("name", ["variance", "range", "velocity_mean"])
def test_sadness_below_happiness_and_anger(stats, other, name):
    # Smallest true gap: roll motion coefficient 1.1 vs 1.45 (variance 1.21 vs
    # 2.10), about 8 SE at n = 500, so z > 2.33 fails with probability < 1e-6.
    z = paired_z(stats, other, "sadness", name)
    assert np.all(z > Z_ORDER), f"{other} vs sadness {name}: z = {z}"


def test_generator_targets_close_to_the_design():
    # The calibration is part of the generator: its long-run values must stay
    # near what it was calibrated to (mc within 3 %, CCA within 0.03 and its
    # matched - mismatched gap at least the design's, velocity ratio within
    # 5 %, the published neutral ranges within 8 %).
    vel0 = GENERATOR_TARGETS["neutral"].velocity_mean
    for e in EMOTIONS:
        got, want = GENERATOR_TARGETS[e], DESIGN_TARGETS[e]
        assert abs(got.cca_mean - want.cca_mean) < 0.03, e
        assert got.cca_mean - got.cca_mismatched_mean >= want.cca_gap, e
        np.testing.assert_allclose(got.motion_coefficient, want.motion_coefficient, rtol=0.03, err_msg=e)
        assert got.velocity_mean / vel0 == pytest.approx(want.velocity_ratio, rel=0.05), e
    np.testing.assert_allclose(GENERATOR_TARGETS["neutral"].range, PAPER_NEUTRAL.range, rtol=0.08)


# ----------------------------------------------------------------------------
# The head-prosody coupling is real, not small-sample CCA bias
# ----------------------------------------------------------------------------
GAP_FLOOR = 0.10  # a real coupling: the true gaps are 0.17-0.20 (GENERATOR_TARGETS)


def paired_gap(tab: dict) -> tuple[float, float]:
    """Mean over sentences of matched - mismatched CCA and its SE (paired by sentence)."""
    d = tab["cca"] - tab["cca_mismatched"]
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size))


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_head_motion_follows_its_own_prosody(stats, emotion):
    # Matched CCA (own prosody) against mismatched (the next sentence's
    # prosody, same emotion, same length): the chance level of a 3 x 6 CCA on
    # ~180 smooth frames is high, so only the difference shows the coupling.
    # d_u = matched_u - mismatched_u is paired by sentence; neighbouring d_u
    # share one sentence's prosody, a weak dependence the Z_TARGET = 4 margin
    # absorbs. The lower 4-SE bound must clear GAP_FLOOR (SE ~0.006 at n = 500,
    # so a true gap of 0.17 passes with certainty and one below 0.10 fails).
    _, tables = stats
    gap, s = paired_gap(tables[emotion])
    assert gap - Z_TARGET * s > GAP_FLOOR, f"{emotion}: gap {gap:.3f} +- {s:.3f}"


def test_coupling_check_fails_without_coupling():
    # The same statistic on head motion that ignores the prosody (only
    # gestures and drift drive it): the gap must be indistinguishable from 0,
    # so the check above can fail. 150 sentences: |z| < 4 fails with p < 1e-4.
    import dataclasses

    from bayeshead.synthetic import EMOTION_PARAMETERS, draw_skeleton, render

    z3 = (0.0, 0.0, 0.0)
    deaf = dataclasses.replace(EMOTION_PARAMETERS["neutral"], accent_gain=z3, energy_gain=z3, phrase_gain=z3, gesture_rate_hz=1.5)
    root = np.random.default_rng(31)
    rs = []
    for i, child in enumerate(root.spawn(150)):
        a, b = child.spawn(2)
        rs.append(render(draw_skeleton(f"s{i:03d}", rng=a), "neutral", parameters=deaf, rng=b))
    tab = {
        "cca": np.array([first_canonical_correlation(r.motion[::2], r.prosody) for r in rs]),
        "cca_mismatched": mismatched_cca([r.motion for r in rs], [r.prosody for r in rs]),
    }
    gap, s = paired_gap(tab)
    assert abs(gap) < Z_TARGET * s, f"gap {gap:.3f} +- {s:.3f}"
    assert gap - Z_TARGET * s < GAP_FLOOR


def test_head_motion_discriminates_emotions(stat_corpus):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.model_selection import StratifiedKFold, cross_val_predict

    # Sentence-level features as in the paper: mean, std, range, max, min per angle.
    feats = np.array([np.concatenate([m.mean(0), m.std(0), np.ptp(m, 0), m.max(0), m.min(0)]) for m in (u.motion for u in stat_corpus)])
    labels = np.array([u.emotion for u in stat_corpus])
    # 10-fold instead of the paper's leave-one-out: the same estimate at 1/100 of the fits.
    cv = StratifiedKFold(n_splits=10, shuffle=True, random_state=0)
    pred = cross_val_predict(LinearDiscriminantAnalysis(), feats, labels, cv=cv)
    # Chance is 25 %; binomial SE of an accuracy near 0.25 is sqrt(0.25 * 0.75 / n).
    assert np.mean(pred == labels) > 0.25 + Z_TARGET * np.sqrt(0.25 * 0.75 / labels.size)
    for e in EMOTIONS:
        k = np.sum(labels == e)
        assert np.mean(pred[labels == e] == e) > 0.25 + 3.0 * np.sqrt(0.25 * 0.75 / k), e


def test_qr_cca_agrees_with_sklearn(stat_corpus):
    from sklearn.cross_decomposition import CCA

    for u in list(stat_corpus)[:3]:
        x, y = u.motion[::2], u.prosody
        xs, ys = CCA(n_components=1, max_iter=5000, tol=1e-12).fit(x, y).transform(x, y)
        ref = abs(np.corrcoef(xs[:, 0], ys[:, 0])[0, 1])
        assert first_canonical_correlation(x, y) == pytest.approx(ref, abs=1e-4)


# ----------------------------------------------------------------------------
# Structure, determinism, validation
# ----------------------------------------------------------------------------
def test_shapes_ids_and_prosody_frames():
    sc = generate_corpus(n_sentences=3, rng=1, return_truth=True)
    c = sc.corpus
    assert len(c) == 3 * len(EMOTIONS)
    assert c.counts() == {e: 3 for e in EMOTIONS}
    assert c.sentences == ["s000", "s001", "s002"] and c.speakers == ["spk00"]
    for u in c:
        assert re.fullmatch(r"s\d{3}_(neutral|sadness|happiness|anger)", u.utterance_id)
        assert u.utterance_id == f"{u.sentence}_{u.emotion}"
        t = u.motion.shape[0]
        assert u.motion.shape == (t, 3) and u.prosody.shape == (n_prosody_frames(t), 6)
        assert u.markers is None and u.audio is None
        r = sc.renditions[u.utterance_id]
        np.testing.assert_array_equal(r.motion, u.motion)
        np.testing.assert_array_equal(prosody_features(r.f0_interpolated, r.energy_db), u.prosody)


def test_stored_f0_is_praat_style_interpolation_of_the_truth():
    r = generate_sentence(4, "happiness", rng=11)
    v = r.voiced
    assert v.any() and not v.all()
    np.testing.assert_array_equal(r.f0_interpolated[v], r.f0_hz[v])
    first, last = np.flatnonzero(v)[[0, -1]]
    assert np.all(r.f0_interpolated[:first] == r.f0_hz[first])
    assert np.all(r.f0_interpolated[last:] == r.f0_hz[last])
    gap = np.flatnonzero(~v[first:last]) + first  # interior unvoiced frames: linear between neighbours
    tf = np.arange(v.size)
    np.testing.assert_allclose(r.f0_interpolated[gap], np.interp(tf[gap], tf[v], r.f0_hz[v]))
    assert 75.0 < r.f0_hz.min() and r.f0_hz.max() < 600.0  # inside Praat's default pitch range
    # Voicing follows the nuclei: frame j (time j / 60) is voiced iff inside one.
    t = tf / 60.0
    inside = np.any((t[:, None] >= r.nuclei_s[:, 0]) & (t[:, None] < r.nuclei_s[:, 1]), axis=1)
    np.testing.assert_array_equal(inside, v)


@pytest.mark.reproducibility
def test_same_seed_same_corpus_different_seed_different():
    a = generate_corpus(n_sentences=2, rng=5, with_markers=True, marker_noise_mm=0.3)
    b = generate_corpus(n_sentences=2, rng=5, with_markers=True, marker_noise_mm=0.3)
    c = generate_corpus(n_sentences=2, rng=6, with_markers=True, marker_noise_mm=0.3)
    assert a == b
    assert all(not np.array_equal(x.motion, y.motion) for x, y in zip(a, c))


def test_head_rng_draws_another_head_motion_for_the_same_speech():
    """render(head_rng=): the speech is drawn from rng alone and is identical; the head motion is
    another draw (reproducible from head_rng); without head_rng the render is the plain one."""
    from bayeshead.synthetic import draw_skeleton, render

    sk = draw_skeleton("s001", rng=3)
    plain = render(sk, "anger", rng=7)
    again = render(sk, "anger", rng=7, head_rng=None)
    a = render(sk, "anger", rng=7, head_rng=1)
    b = render(sk, "anger", rng=7, head_rng=1)
    c = render(sk, "anger", rng=7, head_rng=2)
    np.testing.assert_array_equal(again.motion, plain.motion)
    for r in (a, c):
        for field in ("f0_hz", "voiced", "f0_interpolated", "energy_db", "syllables_s", "nuclei_s", "phrases_s"):
            np.testing.assert_array_equal(getattr(r, field), getattr(plain, field))
        assert r.motion.shape == plain.motion.shape
    np.testing.assert_array_equal(a.motion, b.motion)
    assert not np.array_equal(a.motion, plain.motion) and not np.array_equal(a.motion, c.motion)


def test_generator_advances_a_passed_generator(rng):
    a = generate_corpus(n_sentences=1, rng=rng)
    b = generate_corpus(n_sentences=1, rng=rng)
    assert not np.array_equal(a[0].motion, b[0].motion)


def test_sentences_do_not_depend_on_corpus_size_emotions_or_markers():
    small = generate_corpus(n_sentences=2, rng=9)
    big = generate_corpus(n_sentences=4, rng=9, with_markers=True)
    few = generate_corpus(n_sentences=3, emotions=["ang", "neutral"], rng=9)
    for u in small:
        assert np.array_equal(u.motion, big[u.utterance_id].motion)
        assert np.array_equal(u.prosody, big[u.utterance_id].prosody)
    assert [u.emotion for u in few][:2] == ["anger", "neutral"]
    for u in few:
        assert np.array_equal(u.motion, big[u.utterance_id].motion)
    r = generate_sentence(3, "anger", rng=9)
    assert np.array_equal(r.motion, big["s003_anger"].motion)


def test_several_speakers():
    one = generate_corpus(n_sentences=2, rng=4)
    two = generate_corpus(n_sentences=2, n_speakers=2, rng=4)
    assert two.speakers == ["spk00", "spk01"] and len(two) == 2 * len(one)
    ref = two.select(speaker="spk00")
    assert [u.utterance_id for u in ref] == [f"spk00_{u.utterance_id}" for u in one]
    assert all(np.array_equal(a.motion, b.motion) for a, b in zip(one, ref))
    other = two.select(speaker="spk01")
    assert all(not np.array_equal(a.motion, b.motion) for a, b in zip(ref, other))
    r = generate_sentence(1, "sadness", speaker=1, rng=4)
    assert np.array_equal(r.motion, two["spk01_s001_sadness"].motion)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_sentences": 0},
        {"n_sentences": 2.5},
        {"n_speakers": 0},
        {"emotions": ["bogus"]},
        {"emotions": ["anger", "angry"]},
        {"emotions": []},
        {"marker_noise_mm": -1.0},
    ],
)
def test_bad_arguments_are_input_errors(kwargs):
    with pytest.raises(InputError):
        generate_corpus(**{"n_sentences": 1, **kwargs}, rng=0)


def test_corpus_file_round_trip_with_markers(tmp_path):
    c = generate_corpus(n_sentences=1, rng=2, with_markers=True, marker_noise_mm=0.1)
    save_corpus(c, tmp_path / "c.nc")
    assert load_corpus(tmp_path / "c.nc") == c


def test_shipped_size_generates_quickly():
    import time

    t0 = time.perf_counter()
    generate_corpus(n_sentences=40, rng=2007)
    # The brief asks for "a few seconds at most" on a shared 2-core machine;
    # it takes about 0.3 s when the machine is idle.
    assert time.perf_counter() - t0 < 5.0


# ----------------------------------------------------------------------------
# Audio
# ----------------------------------------------------------------------------
def test_wav_round_trip_and_energy_is_the_waveform_rms(tmp_path):
    sc = generate_corpus(n_sentences=1, rng=3, return_truth=True)
    out = write_corpus_wavs(sc, tmp_path / "wav", rng=0)
    assert isinstance(out, Corpus) and len(out) == len(sc.corpus)
    for u in out:
        assert u.audio is not None and u.audio.endswith(f"{u.utterance_id}.wav")
        rate, pcm = wavfile.read(u.audio)
        assert rate == 16000 and pcm.dtype == np.int16 and pcm.ndim == 1
        assert pcm.size == round(u.duration * 16000)
        rms = frame_rms_db(pcm / 32767.0, sample_rate=rate, n_frames=u.prosody.shape[0])
        err = np.abs(rms - u.prosody[:, 1])
        # The synthesiser corrects its gain until the 25 ms RMS matches the
        # stored energy; what is left is the smoothing of the gain between
        # frames and 16-bit rounding (< 0.01 dB at the -52 dB floor).
        assert np.median(err) < 0.2 and err.max() < 1.5, (np.median(err), err.max())
        assert np.array_equal(u.motion, sc.corpus[u.utterance_id].motion)
    with pytest.raises(InputError):
        write_corpus_wavs(sc, tmp_path / "wav", rng=0)
    again = write_corpus_wavs(sc.corpus, tmp_path / "wav", force=True, rng=0)  # plain corpus: voicing estimated
    assert [u.audio for u in again] == [u.audio for u in out]


def test_praat_tracks_the_true_f0():
    parselmouth = pytest.importorskip("parselmouth")
    r = generate_sentence(2, "happiness", rng=8)
    y = synthesize_waveform(r.f0_hz, r.energy_db, r.voiced, duration=r.duration, rng=0)
    pitch = parselmouth.Sound(y, sampling_frequency=16000).to_pitch(time_step=1 / 60, pitch_floor=75, pitch_ceiling=600)
    f = pitch.selected_array["frequency"]
    j = np.round(pitch.xs() * 60).astype(int)
    ok = (f > 0) & (j < r.f0_hz.size)
    ok[ok] = r.voiced[j[ok]]
    rel = np.abs(f[ok] / r.f0_hz[j[ok]] - 1.0)
    assert ok.sum() > 0.5 * r.voiced.sum()
    assert np.median(rel) < 0.02


def test_synthesize_waveform_validates_inputs():
    f0 = np.full(10, 200.0)
    with pytest.raises(InputError):
        synthesize_waveform(f0, np.zeros(9), np.ones(10, bool))
    with pytest.raises(InputError):
        synthesize_waveform(-f0, np.full(10, -30.0), np.ones(10, bool))
    with pytest.raises(InputError):
        synthesize_waveform(f0, np.full(10, -30.0), np.ones(10, bool), sample_rate=4000)


# ----------------------------------------------------------------------------
# Markers
# ----------------------------------------------------------------------------
def recovered_rotation_error_deg(motion: np.ndarray, markers: np.ndarray) -> np.ndarray:
    """Angle between the true rotation and the Kabsch fit of nose-centred markers."""
    ref = FACE_TEMPLATE - FACE_TEMPLATE[NOSE_INDEX]
    err = []
    for angles, m in zip(motion, markers):
        est, _ = Rotation.align_vectors(m - m[NOSE_INDEX], ref)
        err.append((est.inv() * euler_to_rotation(angles)).magnitude()[0])
    return np.degrees(np.array(err))


def test_template_layout():
    assert FACE_TEMPLATE.shape == (len(MARKER_NAMES), 3) and 20 <= len(MARKER_NAMES) <= 40
    assert MARKER_NAMES[NOSE_INDEX] == "nose_tip" and NOSE_INDEX == 0
    assert FACE_TEMPLATE[0, 2] == FACE_TEMPLATE[:, 2].max()  # the nose tip sticks out furthest


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-80, 80), st.floats(-80, 80), st.floats(-80, 80)
        ),
        min_size=1,
        max_size=5,
    ),
    st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50)),
)
def test_markers_rotate_rigidly_with_the_pose(angles, shift):
    motion = np.array(angles, dtype=float)
    markers = render_markers(motion, translation=np.array(shift))
    assert markers.shape == (motion.shape[0], FACE_TEMPLATE.shape[0], 3)
    assert np.all(recovered_rotation_error_deg(motion, markers) < 1e-9)


def test_corpus_markers_follow_the_head(rng):
    c = generate_corpus(n_sentences=1, emotions=["anger"], rng=rng, with_markers=True)
    u = c[0]
    assert u.markers.shape == (u.motion.shape[0], FACE_TEMPLATE.shape[0], 3)
    assert np.all(recovered_rotation_error_deg(u.motion, u.markers) < 1e-9)
    d = np.linalg.norm(u.markers - u.markers[:, :1], axis=2)  # distances to the nose stay fixed
    np.testing.assert_allclose(d, np.linalg.norm(FACE_TEMPLATE - FACE_TEMPLATE[0], axis=1)[None].repeat(len(d), 0), atol=1e-9)


def test_marker_noise_has_the_requested_sd(rng):
    motion = rng.uniform(-20, 20, (200, 3))
    clean = render_markers(motion)
    noisy = render_markers(motion, noise_mm=0.5, rng=rng)
    resid = (noisy - clean).ravel()
    # Sample sd of N iid normals has SE sigma / sqrt(2 N).
    assert abs(resid.std() - 0.5) < Z_TARGET * 0.5 / np.sqrt(2 * resid.size)
    assert abs(resid.mean()) < Z_TARGET * 0.5 / np.sqrt(resid.size)
    with pytest.raises(InputError):
        render_markers(motion, noise_mm=-0.1)
    with pytest.raises(InputError):
        render_markers(motion[:, :2])


def test_custom_parameters_are_validated_and_usable():
    import dataclasses

    from bayeshead.synthetic import EMOTION_PARAMETERS, draw_skeleton, render

    base = EMOTION_PARAMETERS["neutral"]
    for bad in ({"tempo": 0.0}, {"natural_hz": (1.0, -1.0, 1.0)}, {"gesture_rate_hz": -1.0}, {"drift_sd": (1.0, 1.0)}):
        with pytest.raises(InputError):
            dataclasses.replace(base, **bad)
    for bad in ({"nod_limit": -0.1}, {"return_time_s": 0.0}, {"nod_jitter": float("nan")}, {"activity_sd": 0.3}):
        with pytest.raises(InputError):
            dataclasses.replace(base, **bad)
    still = dataclasses.replace(
        base, gesture_rate_hz=0.0, activity_sd=(0.0, 0.0, 0.0), drift_sd=(0.0, 0.0, 0.0), posture_sd=(0.0, 0.0, 0.0), nod_limit=0.0
    )
    r = render(draw_skeleton("s000", rng=1), "neutral", parameters=still, rng=2)
    assert np.all(np.isfinite(r.motion)) and r.motion.std(axis=0).min() > 0  # prosody still drives the head
