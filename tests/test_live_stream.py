"""The live stream (bayeshead.live): block-size invariance, agreement with the offline pieces, bad input."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE
from bayeshead.features.audio import load_audio
from bayeshead.features.derivatives import prosody_features
from bayeshead.features.prosody import rms_energy_db
from bayeshead.live import HeadMotionStream, Poses
from bayeshead.live._decoder import FixedLagDecoder
from bayeshead.live._trajectory import LiveTrajectory
from bayeshead.models.composite import upsample_path
from bayeshead.synthesis.trajectory import synthesize_pose_trajectory


@pytest.fixture(scope="module")
def small_models():
    """Small regression and paper models (4 clusters, 40 training sentences): fitted in a few seconds."""
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    corpus = load_demo_corpus()[0]
    train, _ = corpus.split(test_fraction=0.25, rng=0)
    sub = train.select(ids=[u.utterance_id for u in list(train)[:40]])
    kw = dict(n_clusters=4, max_iter=10, min_cluster_frames=20, rng=0)
    return {"regression": HeadMotionSynthesizer(**kw).fit(sub), "paper": HeadMotionSynthesizer(method="paper", **kw).fit(sub)}


@pytest.fixture(scope="module")
def clip(crema_d):
    return load_audio(crema_d / "speech" / "1002_DFA_NEU_XX.wav")


def _emotion(model):
    return model.emotions_[0]


def _run(model, x, sizes=None, **kw):
    s = HeadMotionStream(model, _emotion(model), sample_rate=16000, **kw)
    parts, i, k = [], 0, 0
    while i < x.size:
        n = x.size if sizes is None else int(sizes[k % len(sizes)])
        parts.append(s.push(x[i : i + n]))
        i, k = i + n, k + 1
    parts.append(s.flush())
    return s, Poses.concatenate(parts)


@pytest.mark.parametrize("mode", ["map", "posterior"])
@pytest.mark.parametrize("method", ["regression", "paper"])
def test_block_size_invariance(small_models, clip, mode, method):
    model = small_models[method]
    x = clip.samples[:16000]
    _, whole = _run(model, x, mode=mode, rng=7, alpha=0.5)
    sizes = np.random.default_rng(3).integers(0, 700, size=200)
    sizes[::7] = 1
    sizes[::11] = 0
    _, cut = _run(model, x, sizes=sizes, mode=mode, rng=7, alpha=0.5)
    assert len(whole) == int(round(1.0 * MOTION_RATE))
    assert np.array_equal(whole.times, cut.times)
    assert np.array_equal(whole.angles, cut.angles)
    assert np.array_equal(whole.clusters, cut.clusters)
    _, other = _run(model, x, mode=mode, rng=8, alpha=0.5)  # the seed matters: the test can fail
    assert not np.array_equal(whole.angles, other.angles)


@pytest.mark.parametrize("mode", ["map", "posterior"])
def test_engines_agree_to_rounding(small_models, clip, mode):
    """The numpy engine (the default) and the offline numba kernels give the same poses up to rounding."""
    from bayeshead.models.composite import HAVE_NUMBA

    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    model = small_models["regression"]
    x = clip.samples[:16000]
    _, a = _run(model, x, mode=mode, rng=7, alpha=0.5, engine="numpy")
    _, b = _run(model, x, mode=mode, rng=7, alpha=0.5, engine="numba")
    assert np.array_equal(a.frames, b.frames)
    np.testing.assert_allclose(a.angles, b.angles, rtol=0, atol=1e-9)


def test_default_engine_never_imports_numba(small_models, clip, tmp_path):
    """A process that loads a model and streams with the default engine does not load numba and LLVM
    (about 100 MB of resident memory, the 200 MB target of the stream)."""
    import subprocess
    import sys

    model_dir = tmp_path / "model"
    small_models["regression"].save(model_dir)
    code = (
        "import sys, numpy as np\n"
        "from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer\n"
        "from bayeshead.live import HeadMotionStream\n"
        f"m = HeadMotionSynthesizer.load({str(model_dir)!r})\n"
        "s = HeadMotionStream(m, m.emotions_[0], sample_rate=16000, alpha=0.5, rng=0)\n"
        "x = np.sin(np.arange(16000) * 2 * np.pi * 150 / 16000) * 0.3\n"
        "n = sum(s.push(x[i : i + 160]).frames.size for i in range(0, x.size, 160)) + s.flush().frames.size\n"
        "print(n, 'numba' in sys.modules, 'llvmlite' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    n, numba_loaded, llvm_loaded = out.stdout.split()
    assert int(n) == 120 and numba_loaded == "False" and llvm_loaded == "False", out.stdout


def test_normalisation_starts_from_the_emotions_statistics(small_models):
    """The running z-scores start at the stream's emotion's training statistics (F0 and energy levels
    differ by emotion); a model without them starts at the speakers' pooled statistics."""
    import copy

    from bayeshead.live._prosody import PRIOR_FRAMES, pooled_stats

    model = small_models["regression"]
    for e in model.emotions_:
        s = HeadMotionStream(model, e)
        np.testing.assert_array_equal(s.prosody.mean, model.emotion_stats_[e].mean)
        np.testing.assert_allclose(s.prosody.m2 / PRIOR_FRAMES, model.emotion_stats_[e].std ** 2, rtol=1e-12)
    old = copy.copy(model)
    old.emotion_stats_ = {}
    s = HeadMotionStream(old, model.emotions_[0])
    np.testing.assert_array_equal(s.prosody.mean, pooled_stats(model).mean)
    means = np.stack([model.emotion_stats_[e].mean for e in model.emotions_])
    assert np.ptp(means[:, 0]) > 1.0  # the emotions' F0 levels do differ in the shipped corpus (Hz)


def test_frames_are_consecutive_and_sample_counted(small_models, clip):
    s, p = _run(small_models["regression"], clip.samples, sizes=[160], rng=0)
    n = int(round(clip.duration * MOTION_RATE))
    assert np.array_equal(p.frames, np.arange(n)) and s.frames_out == n
    assert np.allclose(p.times, np.arange(n) / MOTION_RATE)


def test_prosody_matches_offline_where_exact(small_models, clip):
    """Energy is the offline window exactly; the derivatives are prosody_features of the stream's contours."""
    model = small_models["regression"]
    s = HeadMotionStream(model, _emotion(model), rng=0)
    s.prosody.log = []
    for i in range(0, clip.n_samples, 333):
        s.push(clip.samples[i : i + 333])
    s.flush()
    feats = np.concatenate(s.prosody.log)
    n = int(round(clip.duration * MOTION_RATE))
    assert feats.shape == (-(-n // 2), 6)
    energy = rms_energy_db(clip.samples, clip.sample_rate, np.arange(feats.shape[0]) / PROSODY_RATE)
    np.testing.assert_allclose(feats[:, 1], energy, rtol=0, atol=1e-9)
    np.testing.assert_allclose(feats, prosody_features(feats[:, 0], feats[:, 1]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("floor", [75.0, 40.0])
def test_f0_close_to_offline_in_voiced_speech(small_models, clip, floor):
    """Also with a floor whose analysis window needs more than PRAAT_WINDOW_S (the window grows)."""
    from bayeshead.features.prosody import extract_prosody
    from bayeshead.live._prosody import PRAAT_WINDOW_S, min_praat_window

    model = small_models["regression"]
    s = HeadMotionStream(model, _emotion(model), rng=0, pitch_floor=floor, pitch_ceiling=500)
    assert s.prosody.praat_n >= min_praat_window(floor) * 16000 and s.prosody.praat_n >= round(PRAAT_WINDOW_S * 16000)
    s.prosody.log = []
    s.push(clip.samples)
    s.flush()
    f0 = np.concatenate(s.prosody.log)[:, 0]
    off = extract_prosody(clip, pitch_floor=floor, pitch_ceiling=500, n_frames=f0.size)
    err = np.abs(f0 - off.f0)[off.voiced]
    # frame-grid offsets between the windows and the whole file: ~1 Hz typical (see _prosody.PRAAT_MARGIN_S)
    assert np.median(err) < 3.0


@pytest.mark.parametrize("mode", ["map"])
def test_decoder_with_full_lag_equals_offline(small_models, clip, mode):
    """With a lag covering the utterance, fixed-lag gamma and path are forward-backward's and Viterbi's."""
    from bayeshead.features.prosody import extract_prosody

    model = small_models["regression"]
    e = _emotion(model)
    z = model.normalize_prosody(extract_prosody(clip, sex="female").features)[:90]
    em = model.hmms_.emission_log_likelihood(z, e)
    dec = FixedLagDecoder(model, e, lag=z.shape[0], mode=mode, rng=np.random.default_rng(0), start=0)
    for row in em:
        dec.feed(row)
    w = model.pose_regression_.half_width
    zr = model._regression_input(z)  # the pose regression's frames: the prosody and its prominence features
    gam, path, poses = [], [], []
    while dec.ready(True):
        pose, c, g = dec.step(lambda t, hi: zr[np.clip(np.arange(t - w, t + w + 1), 0, hi)])
        gam.append(g), path.append(c), poses.append(pose)
    comp = model.composite(e)
    np.testing.assert_allclose(np.array(gam), comp.forward_backward(em).cluster_posteriors, atol=1e-9)
    assert np.array_equal(path, comp.viterbi(em).clusters)
    base = model._base(z, e, 2 * z.shape[0])
    np.testing.assert_allclose(np.array(poses), base.poses[::2], atol=1e-9)


def test_decoder_lag_matters(small_models, clip):
    from bayeshead.features.prosody import extract_prosody

    model = small_models["regression"]
    e = _emotion(model)
    z = model.normalize_prosody(extract_prosody(clip, sex="female").features)
    em = model.hmms_.emission_log_likelihood(z, e)
    zr = model._regression_input(z)
    out = {}
    for lag in (0, 200):
        dec = FixedLagDecoder(model, e, lag=lag, mode="map", rng=None, start=0)
        rows = []
        for j, row in enumerate(em):
            dec.feed(row)
            while dec.ready(j == len(em) - 1):
                rows.append(dec.step(lambda t, hi: zr[np.clip(np.arange(t - 15, t + 16), 0, hi)])[2])
        out[lag] = np.array(rows)
    assert np.abs(out[0] - out[200]).max() > 1e-3  # filtering is not smoothing


def test_short_lag_uses_the_cut_window_map(small_models, clip):
    """At a lag below the regression's half width the stream's pooled map is the one fitted on the window
    cut after t + lag: the stream equals, bit for bit, that of a copy whose full map is replaced by it, and
    differs from the stream of a copy stored without the cut maps (which feeds held frames to the full map)."""
    import copy

    model = small_models["regression"]
    reg = model.pose_regression_
    j = reg._index(_emotion(model))
    x = clip.samples[:16000]
    lag_s = 2 / PROSODY_RATE
    _, live = _run(model, x, lookahead=lag_s, rng=0, alpha=0.0)
    swapped, older = copy.deepcopy(model), copy.deepcopy(model)
    r = swapped.pose_regression_
    coef, intercept = reg.lookahead_map(_emotion(model), 2)
    r.cluster_intercept_[j] = reg.cluster_intercept_[j] + (intercept - reg.intercept_[j])
    r.coef_[j], r.intercept_[j] = coef, intercept
    r.lookahead_coef_ = r.lookahead_intercept_ = None
    older.pose_regression_.lookahead_coef_ = older.pose_regression_.lookahead_intercept_ = None
    _, same = _run(swapped, x, lookahead=lag_s, rng=0, alpha=0.0)
    _, held = _run(older, x, lookahead=lag_s, rng=0, alpha=0.0)
    assert np.array_equal(live.angles, same.angles)
    assert np.abs(live.angles - held.angles).max() > 1e-3


def test_trajectory_equals_offline_given_the_base_path(small_models):
    model = small_models["regression"]
    rng = np.random.default_rng(5)
    t60 = 77
    y60 = np.cumsum(rng.normal(size=(t60, 3)), axis=0)
    c60 = rng.integers(0, model.n_clusters, size=t60)
    for n120 in (2 * t60, 2 * t60 - 1):
        lt = LiveTrajectory(model.covariances_, model.key_step_, np.random.default_rng(11))
        frames, angles = [], []
        for t in range(t60):
            lt.add(y60[t], int(c60[t]), 0.5)
            f, a = lt.emit()
            frames.append(f), angles.append(a)
        f, a = lt.finish(n120)
        frames.append(f), angles.append(a)
        frames, angles = np.concatenate(frames), np.concatenate(angles)
        off = synthesize_pose_trajectory(
            np.repeat(y60, 2, axis=0)[:n120], upsample_path(c60, n120), model.covariances_, alpha=0.5,
            step=model.key_step_, rng=np.random.default_rng(11),
        )
        assert np.array_equal(frames, np.arange(n120))
        np.testing.assert_allclose(angles, off.angles, rtol=0, atol=1e-9)


def test_emotion_change_has_no_jump(small_models, clip):
    model = small_models["regression"]
    e0, e1 = model.emotions_[0], model.emotions_[-1]
    s = HeadMotionStream(model, e0, alpha=0.0, rng=0)
    half = clip.n_samples // 2
    p = [s.push(clip.samples[:half])]
    s.set_emotion(e1, transition=0.5)
    assert s.emotion == e1
    p += [s.push(clip.samples[half:]), s.flush()]
    a = Poses.concatenate(p).angles
    step = np.abs(np.diff(a, axis=0)).max()
    # the same audio with the other emotion from the start, and a hard switch, for scale
    _, ref = _run(model, clip.samples, alpha=0.0, rng=0)
    s2 = HeadMotionStream(model, e0, alpha=0.0, rng=0)
    q = [s2.push(clip.samples[:half])]
    s2.set_emotion(e1, transition=0.0)
    q += [s2.push(clip.samples[half:]), s2.flush()]
    hard = np.abs(np.diff(Poses.concatenate(q).angles, axis=0)).max()
    assert step <= max(1.5 * np.abs(np.diff(ref.angles, axis=0)).max(), 0.5 * hard) + 1e-9


def test_delay_bounds_when_poses_come_out(small_models, clip):
    model = small_models["regression"]
    s = HeadMotionStream(model, _emotion(model), rng=0, lookahead=0.1)
    lags = []
    for i in range(0, clip.n_samples, 40):
        p = s.push(clip.samples[i : i + 40])
        pos = min(i + 40, clip.n_samples) / clip.sample_rate
        lags.extend((pos - p.times).tolist())
    lags = np.array(lags)
    assert s.delay == pytest.approx(0.01 + 0.04 + 2 / 60 + 6 / 60 + 20 / 120)
    assert lags.max() <= s.delay + 1e-9
    assert lags.max() >= s.delay - 0.01 - 1 / 60  # the bound is reached (to one hop and one frame)


def test_default_delay_meets_target(small_models):
    s = HeadMotionStream(small_models["regression"], _emotion(small_models["regression"]))
    assert s.delay <= 0.25 and s.lookahead == 0.0


def test_gains_scale_about_a_centre(small_models, clip):
    model = small_models["regression"]
    _, a = _run(model, clip.samples, alpha=0.0, rng=0)
    _, b = _run(model, clip.samples, alpha=0.0, rng=0, gains=(2.0, 1.0, 1.0))
    np.testing.assert_allclose(a.angles[:, 1:], b.angles[:, 1:], rtol=0, atol=1e-12)  # gain 1: unchanged
    assert np.std(b.angles[:, 0]) > 1.5 * np.std(a.angles[:, 0])


def test_flush_semantics(small_models, clip):
    model = small_models["regression"]
    s = HeadMotionStream(model, _emotion(model), rng=0)
    assert len(s.push(np.zeros(0))) == 0
    s.push(clip.samples[:8000])
    s.flush()
    with pytest.raises(InputError, match="flush"):
        s.push(clip.samples[:10])
    s.reset()
    p = Poses.concatenate([s.push(clip.samples[:8000]), s.flush()])
    assert p.frames[0] == 0 and len(p) == 60
    assert len(HeadMotionStream(model, _emotion(model)).flush()) == 0


def test_int16_input(small_models, clip):
    model = small_models["regression"]
    x16 = np.round(clip.samples[:8000] * 32767).astype(np.int16)
    _, a = _run(model, x16, rng=0)
    _, b = _run(model, x16.astype(np.float64) / 32768.0, rng=0)
    assert np.array_equal(a.angles, b.angles)


def test_bad_inputs(small_models):
    model = small_models["regression"]
    e = _emotion(model)
    s = HeadMotionStream(model, e)
    for bad in (np.zeros((10, 2)), np.array(["a"]), np.array([0.1, np.nan]), np.array([np.inf]), np.zeros(3, dtype=np.int32)):
        with pytest.raises(InputError, match="samples"):
            s.push(bad)
    with pytest.warns(BayesheadWarning, match="clipped"):
        s.push(np.ones(10))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.push(np.ones(10))  # once only
    for kw, name in ((dict(sample_rate=0), "sample_rate"), (dict(sample_rate=16000.5), "sample_rate"),
                     (dict(lookahead=-0.1), "lookahead"), (dict(lookahead=5.0), "lookahead"),
                     (dict(mode="best"), "mode"), (dict(gains=(1, -1, 1)), "gains"), (dict(alpha=-1.0), "alpha"),
                     (dict(pitch_floor=300, pitch_ceiling=200), "pitch_ceiling"), (dict(sex="x"), "sex"),
                     (dict(engine="torch"), "engine"), (dict(praat_frames=3), "praat_frames"),
                     (dict(praat_frames=True), "praat_frames"), (dict(praat_frames=1.5), "praat_frames")):
        with pytest.raises(InputError, match=name):
            HeadMotionStream(model, e, **kw)
    with pytest.raises(InputError, match="emotion"):
        HeadMotionStream(model, "boredom")
    with pytest.raises(InputError, match="emotion"):
        s.set_emotion("boredom")
    with pytest.raises(InputError, match="transition"):
        s.set_emotion(e, transition=-1)


def test_clipping_and_overflow_are_told_apart(small_models):
    """The push's check is one dot product: a single full-scale sample is still clipping, huge finite samples
    (whose squares overflow) are clipped audio, not NaN, and a NaN after them is still refused."""
    model = small_models["regression"]
    for x in (np.r_[np.zeros(99), 1.0], np.r_[np.zeros(10), -1.0, np.zeros(10)], np.full(4, 1e200)):
        s = HeadMotionStream(model, _emotion(model))
        with pytest.warns(BayesheadWarning, match="clipped"):
            s.push(x)
    s = HeadMotionStream(model, _emotion(model))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.push(np.full(160, 0.999 / np.sqrt(160)))  # power just below 1: no sample at full scale
    with pytest.raises(InputError, match="NaN"):
        s.push(np.r_[np.full(4, 1e200), np.nan])


def test_batched_frames_equal_frame_by_frame(small_models, clip, monkeypatch):
    """At the default lookahead the frames of a Praat run are decoded and posed as a batch
    (FixedLagDecoder.step_many); frame by frame (step, the path of the other lookaheads) gives the same."""
    model = small_models["regression"]
    x = clip.samples[:24000]
    calls = []
    real = FixedLagDecoder.step_many
    monkeypatch.setattr(FixedLagDecoder, "step_many", lambda self, n, rows: calls.append(n) or real(self, n, rows))
    s, batched = _run(model, x, sizes=[160], rng=5, alpha=0.5)
    assert s.lag == 0 and sum(calls) > 0.8 * len(batched) / 2  # the batches did the work
    monkeypatch.setattr(FixedLagDecoder, "batch_ready", lambda self: 0)
    _, single = _run(model, x, sizes=[160], rng=5, alpha=0.5)
    assert np.array_equal(batched.frames, single.frames) and np.array_equal(batched.clusters, single.clusters)
    np.testing.assert_allclose(batched.angles, single.angles, rtol=0, atol=1e-12)


@pytest.mark.parametrize("lookahead", [0.0, 2 / PROSODY_RATE, 0.5])
def test_folded_window_map_equals_the_held_window(small_models, clip, monkeypatch, lookahead):
    """The regression's pose from one folded matrix on a slice of the rows equals the map on the window
    whose frames after t + L hold frame t + L (the general path of the first w frames and of the end)."""
    model = small_models["regression"]
    x = clip.samples[:24000]
    _, fast = _run(model, x, lookahead=lookahead, rng=2, alpha=0.0)
    real = FixedLagDecoder.step
    monkeypatch.setattr(FixedLagDecoder, "batch_ready", lambda self: 0)
    monkeypatch.setattr(FixedLagDecoder, "step", lambda self, z_window, z_rows=None: real(self, z_window, None))
    _, held = _run(model, x, lookahead=lookahead, rng=2, alpha=0.0)
    assert np.array_equal(fast.clusters, held.clusters)
    np.testing.assert_allclose(fast.angles, held.angles, rtol=0, atol=1e-9)
    assert np.abs(fast.angles).max() > 0.1  # the poses are not trivially zero


def test_skipped_steps_change_nothing(small_models, clip, monkeypatch):
    """A push skips the steps before the prosody's next Praat run (LiveProsody.next_work): they did nothing."""
    from bayeshead.live._prosody import LiveProsody

    model = small_models["regression"]
    x = clip.samples[:24000]
    ticks = []
    real = HeadMotionStream._tick
    monkeypatch.setattr(HeadMotionStream, "_tick", lambda self, *a, **k: ticks.append(1) or real(self, *a, **k))
    _, skipped = _run(model, x, sizes=[160, 37, 1000], rng=4, alpha=0.5)
    n_skipped = len(ticks)
    monkeypatch.setattr(LiveProsody, "next_work", lambda self: 0)
    ticks.clear()
    _, every = _run(model, x, sizes=[160, 37, 1000], rng=4, alpha=0.5)
    assert n_skipped < 0.5 * len(ticks)  # two of three 10 ms steps have no frame to make final
    for f in ("times", "angles", "clusters"):
        assert np.array_equal(getattr(skipped, f), getattr(every, f))


def test_decoder_emissions_equal_the_hmm_set(small_models):
    model = small_models["regression"]
    x = np.random.default_rng(0).normal(scale=3.0, size=(7, 6))
    for e in model.emotions_:
        dec = FixedLagDecoder(model, e, 0, "map", None, 0)
        assert dec.n_mix == 2  # the pairs' fast path: the same operations on the same rows, so the same bits
        assert np.array_equal(dec._emissions(x), model.hmms_.emission_log_likelihood(x, e).reshape(7, -1))
        dec.n_mix = 1  # any other count goes through the kernel itself: here, each component a state
        k, s, _ = model.hmms_.weights_.shape[1:]
        assert dec._emissions(x).shape == (7, 2 * k * s)


def test_prosody_in_python_floats_equals_numpy():
    """The stream's derivatives and running z-scores on a few frames, in Python floats, are numpy's bit for bit."""
    from bayeshead.features.normalize import CONSTANT_RTOL, ProsodyStats
    from bayeshead.live._prosody import LiveProsody, _features

    rng = np.random.default_rng(1)
    for n in range(1, 9):
        rows = np.column_stack([rng.uniform(80, 300, n), rng.uniform(-60, -10, n)])
        assert np.array_equal(np.array(_features(rows.tolist())).reshape(-1, 6), prosody_features(rows[:, 0], rows[:, 1]))
    prior = ProsodyStats(mean=rng.normal(size=6), std=rng.uniform(0.5, 2, 6), n_frames=10)
    lp = LiveProsody(16000, 75.0, 500.0, prior, 120.0)
    feats = rng.normal(size=(5, 6)) * 3
    feats[:, 3] = prior.mean[3]  # a constant column keeps the scale 1
    n, mean, m2 = lp.n, lp.mean.copy(), lp.m2.copy()
    ref = np.empty_like(feats)
    for j, x in enumerate(feats):  # the numpy recursion the floats replace
        n += 1.0
        d = x - mean
        mean = mean + d / n
        m2 = m2 + d * (x - mean)
        std = np.sqrt(m2 / n)
        ref[j] = (x - mean) / np.where(std < CONSTANT_RTOL * np.maximum(1.0, np.abs(mean)), 1.0, std)
    assert np.array_equal(lp._normalise(feats.tolist()), ref)
    assert np.array_equal(lp.mean, mean) and np.array_equal(lp.m2, m2)


def test_one_frame_per_praat_run(small_models, clip):
    """praat_frames=1 runs Praat for every 60 Hz frame, 40 ms before the window's edge: the same delay, the
    output as invariant to the blocks, and other poses than two frames per run (the option does something)."""
    from bayeshead.features.prosody import extract_prosody

    model = small_models["regression"]
    x = clip.samples[:16000]
    s, whole = _run(model, x, rng=7, alpha=0.5, praat_frames=1)
    assert s.delay == HeadMotionStream(model, _emotion(model)).delay and s.prosody.margin == pytest.approx(0.04)
    sizes = np.random.default_rng(5).integers(0, 700, size=200)
    _, cut = _run(model, x, sizes=sizes, rng=7, alpha=0.5, praat_frames=1)
    assert np.array_equal(whole.angles, cut.angles) and np.array_equal(whole.clusters, cut.clusters)
    _, two = _run(model, x, rng=7, alpha=0.5)
    assert not np.array_equal(whole.angles, two.angles)
    s = HeadMotionStream(model, _emotion(model), rng=0, praat_frames=1)
    s.prosody.log = []
    s.push(clip.samples)
    s.flush()
    f0 = np.concatenate(s.prosody.log)[:, 0]
    off = extract_prosody(clip, n_frames=f0.size, pitch_floor=75, pitch_ceiling=500)
    assert np.median(np.abs(f0 - off.f0)[off.voiced]) < 3.0


def test_scaled_forward_equals_the_log_recursion_and_survives_underflow(small_models):
    """The numpy engine's forward messages are probabilities (scaled recursion); they equal the log-sum-exp
    recursion to rounding, and a frame whose likely states are unreachable (every reachable state more than
    745 nats below them: exp underflows to 0) is redone in logs instead of turning into NaN."""
    from scipy.special import logsumexp

    model = small_models["regression"]
    dec = FixedLagDecoder(model, _emotion(model), 0, "map", None, 0)
    log_trans = np.log(dec.trans, where=dec.trans > 0, out=np.full(dec.trans.shape, -np.inf))
    rng = np.random.default_rng(3)
    em = rng.normal(scale=20.0, size=(6, dec.K * dec.S))
    la = dec.log_start_flat + em[0]
    prev = None
    for j, row in enumerate(em):
        if j:
            la = logsumexp(la[:, None] + log_trans, axis=0) + row
        la = la - logsumexp(la)
        prev = dec._forward(prev, row)
        np.testing.assert_allclose(prev, np.exp(la), rtol=1e-10, atol=1e-300)
    i, k = np.argwhere(dec.trans == 0)[0]  # state k cannot follow state i
    one_hot = np.zeros(dec.K * dec.S)
    one_hot[i] = 1.0
    row = np.full(dec.K * dec.S, -2000.0)
    row[k] = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = dec._forward(one_hot, row)
    assert np.all(np.isfinite(a)) and a.sum() == pytest.approx(1.0) and a[k] == 0.0
    ref = np.log(one_hot @ dec.trans, where=one_hot @ dec.trans > 0, out=np.full(row.shape, -np.inf)) + row
    np.testing.assert_allclose(a, np.exp(ref - logsumexp(ref)), rtol=1e-12)
