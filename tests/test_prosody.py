"""Prosody extraction (Praat F0 + RMS energy on the 60 Hz grid), WAV reading, normalisation.

Synthetic speech has a KNOWN F0: harmonics of a phase-continuous glide
through a one-formant resonator, with silent gaps, so F0 errors, the grid
alignment and the interpolation through gaps are measured against truth.
"""
from __future__ import annotations

import json
import warnings
import wave

import numpy as np
import pytest
from scipy.io import wavfile
from scipy.signal import lfilter

from bayeshead._errors import InputError
from bayeshead.data.corpus import PROSODY_FEATURES, PROSODY_RATE, Corpus, Utterance
from bayeshead.features.audio import Audio, load_audio
from bayeshead.features.derivatives import n_prosody_frames, prosody_features
from bayeshead.features.normalize import (
    ProsodyStats,
    denormalize,
    normalize,
    prosody_stats,
    speaker_stats,
)
from bayeshead.features.prosody import ENERGY_FLOOR_DB, extract_prosody, min_duration, rms_energy_db

F0_START, F0_END = 120.0, 220.0
VOICED = ((0.2, 1.0), (1.3, 2.2))  # seconds; silence before, between and after
DURATION = 2.5
GLIDE_SLOPE = (F0_END - F0_START) / (VOICED[1][1] - VOICED[0][0])  # 50 Hz/s
F0_BOUND = GLIDE_SLOPE / (8 * PROSODY_RATE)  # Hz, see test_f0_error_on_known_glide


def true_f0(t):
    """The F0 contour of :func:`synth_speech` (Hz), continuous through the gaps."""
    frac = np.clip((np.asarray(t) - VOICED[0][0]) / (VOICED[1][1] - VOICED[0][0]), 0.0, 1.0)
    return F0_START + (F0_END - F0_START) * frac


def synth_speech(sample_rate: int, duration: float = DURATION) -> np.ndarray:
    """Vowel-like signal with the F0 glide of :func:`true_f0`, peak 0.5."""
    n = int(round(duration * sample_rate))
    t = (np.arange(n) + 0.5) / sample_rate  # Praat's sample-centre convention
    phase = 2 * np.pi * np.cumsum(true_f0(t)) / sample_rate
    n_harm = min(40, int(0.45 * sample_rate / F0_END))  # band-limited: no aliasing
    x = sum(np.sin(k * phase) / k for k in range(1, n_harm + 1))
    r, theta = np.exp(-np.pi * 130 / sample_rate), 2 * np.pi * 700 / sample_rate  # F1 = 700 Hz, B = 130 Hz
    x = lfilter([1 - r], [1, -2 * r * np.cos(theta), r * r], x)
    env = np.zeros(n)
    for a, b in VOICED:  # 10 ms linear ramps, no clicks
        env = np.maximum(env, np.clip(np.minimum(t - a, b - t) / 0.01, 0.0, 1.0))
    x = x * env
    return 0.5 * x / np.abs(x).max()


def interior(times, margin=0.05):
    """Frames well inside the voiced stretches (away from onsets)."""
    return np.any([(times > a + margin) & (times < b - margin) for a, b in VOICED], axis=0)


def write_24bit(path, x, sample_rate):
    """24-bit PCM through the stdlib writer (independent of the reader under test)."""
    q = np.round(np.clip(x, -1, 1) * (2**23 - 1)).astype("<i4")
    frames = q.view(np.uint8).reshape(-1, 4)[:, :3]
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(3)
        w.setframerate(sample_rate)
        w.writeframes(frames.tobytes())
    return q


# ----------------------------------------------------------------------------
# F0 accuracy, gaps, grid
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("sex", [None, "female", "male"])
def test_f0_error_on_known_glide(sex):
    p = extract_prosody(Audio(synth_speech(16000), 16000), sex=sex)
    frames = interior(p.times) & p.voiced
    assert frames.sum() > 60  # nearly all interior frames are found voiced
    assert interior(p.times)[~p.voiced].sum() == 0
    err = np.abs(p.f0[frames] - true_f0(p.times[frames]))
    print(f"\nsex={sex}: median |F0 error| {np.median(err):.3f} Hz, max {err.max():.3f} Hz over {frames.sum()} frames")
    # A timing error of an eighth of a grid frame (2.1 ms) alone would cost slope / (8 * 60)
    # = 0.10 Hz on this 50 Hz/s glide; Praat's interpolated autocorrelation peak is finer than
    # that on clean periodic input, so the median must beat it (this also catches a grid
    # misalignment: a quarter-frame shift fails it, checked by mutation).
    assert np.median(err) < F0_BOUND
    # No octave jumps or halving anywhere in the interior (those are >= 60 Hz).
    assert err.max() < 1.0


def test_interpolation_through_gaps_and_held_ends():
    p = extract_prosody(Audio(synth_speech(16000), 16000), sex="male")
    t, f0 = p.times, p.f0
    assert np.all(f0 > 0) and np.all(np.isfinite(p.features))
    gap = (t > VOICED[0][1] + 0.03) & (t < VOICED[1][0] - 0.03)
    assert not p.voiced[gap].any()
    # Praat interpolates linearly, and the grid resampling is linear, so the gap is a straight line...
    line = np.polyval(np.polyfit(t[gap], f0[gap], 1), t[gap])
    assert np.max(np.abs(f0[gap] - line)) < 1e-6
    # ... between the voiced values either side, and since the truth is a straight line too,
    # it follows the true glide (error limited to that of the voiced frames at the gap edges).
    before = f0[p.voiced & (t < VOICED[0][1])][-1]
    after = f0[p.voiced & (t > VOICED[1][0])][0]
    assert np.all((f0[gap] >= before) & (f0[gap] <= after))
    gap_err = np.abs(f0[gap] - true_f0(t[gap]))
    print(f"\ngap: median |F0 error| {np.median(gap_err):.3f} Hz, max {gap_err.max():.3f} Hz")
    assert gap_err.max() < 1.5
    # Leading and trailing silence hold the nearest voiced value (Praat leaves them at 0).
    lead, trail = f0[t < VOICED[0][0] - 0.05], f0[t > VOICED[1][1] + 0.05]
    assert np.ptp(lead) == 0 and np.ptp(trail) == 0
    assert abs(lead[0] - F0_START) < 2 and abs(trail[0] - F0_END) < 2


@pytest.mark.parametrize("n_samples", [32000, 32001, 39999, 40000, 16000 * 7 // 3])
def test_grid_length_and_times(n_samples):
    x = np.resize(synth_speech(16000), n_samples)
    p = extract_prosody(Audio(x, 16000), sex="female")
    expected = int(np.ceil(n_samples * PROSODY_RATE / 16000 - 1e-12))  # exact ratio; guard float noise
    assert p.n_frames == expected == p.features.shape[0] == p.voiced.shape[0]
    np.testing.assert_array_equal(p.times, np.arange(expected) / PROSODY_RATE)
    assert p.features.shape[1] == len(PROSODY_FEATURES)
    assert p.features.dtype == np.float64 and p.voiced.dtype == bool


def test_n_frames_matches_motion_and_holds_past_the_end():
    x = synth_speech(16000)
    natural = extract_prosody(Audio(x, 16000), sex="male")
    longer = extract_prosody(Audio(x, 16000), sex="male", n_frames=n_prosody_frames(2 * natural.n_frames + 21))
    assert longer.n_frames == natural.n_frames + 11
    np.testing.assert_allclose(longer.features[: natural.n_frames, :2], natural.features[:, :2])
    tail = longer.features[natural.n_frames :, :2]
    assert np.all(tail == longer.features[natural.n_frames - 1, :2])
    shorter = extract_prosody(Audio(x, 16000), sex="male", n_frames=50)
    np.testing.assert_allclose(shorter.features[:, :2], natural.features[:50, :2])
    with pytest.raises(InputError, match="n_frames"):
        extract_prosody(Audio(x, 16000), sex="male", n_frames=0)
    with pytest.raises(InputError, match="n_frames"):
        extract_prosody(Audio(x, 16000), sex="male", n_frames="many")


def test_energy_step_lands_on_the_right_frames():
    # 200 Hz sine at 16 kHz: 80-sample period, so every full or half 25 ms window (400 / 200
    # samples) spans whole periods of sin^2 and its mean square is exactly A^2 / 2.
    sr, a1, a2 = 16000, 0.1, 0.5
    n = 2 * sr
    k = np.arange(n)
    x = np.where(k < sr, a1, a2) * np.sin(2 * np.pi * 200 * (k + 0.5) / sr)
    e = rms_energy_db(x, sr, np.arange(120) / PROSODY_RATE)
    db1, db2 = 20 * np.log10(a1 / np.sqrt(2)), 20 * np.log10(a2 / np.sqrt(2))
    # Frame 59 (t = 0.983 s) ends its window at 0.996 s, frame 61 starts at 1.004 s; frame 60 is
    # centred on the step and is half of each.
    np.testing.assert_allclose(e[:60], db1, atol=1e-6)
    np.testing.assert_allclose(e[61:], db2, atol=1e-6)
    np.testing.assert_allclose(e[60], 10 * np.log10((a1**2 + a2**2) / 4), atol=1e-6)
    # Same through the full extraction: the energy column is this, and frame 0 (window half
    # outside the signal) is not dimmed by zero padding.
    p = extract_prosody(Audio(x, sr), sex="male")
    np.testing.assert_allclose(p.energy, e, atol=1e-9)
    assert abs(p.energy[0] - db1) < 1e-6


def test_energy_matches_a_direct_loop(rng):
    sr = 22050  # 25 ms = 551.25 samples -> 551
    x = rng.normal(0, 0.05, sr) * np.linspace(0.1, 1, sr)
    x[5000:9000] = 0.0  # digital silence -> the floor
    times = np.arange(61) / PROSODY_RATE
    width = round(0.025 * sr)
    ref = []
    for t in times:
        s = int(np.rint(t * sr - width / 2))
        seg = x[max(s, 0) : max(min(s + width, sr), 0)]
        ref.append(max(np.sqrt(np.mean(seg**2)), 10 ** (ENERGY_FLOOR_DB / 20)))
    np.testing.assert_allclose(rms_energy_db(x, sr, times), 20 * np.log10(ref), atol=1e-9)
    assert rms_energy_db(x, sr, [0.3]).item() == ENERGY_FLOOR_DB


def test_derivatives_are_consistent_with_columns():
    p = extract_prosody(Audio(synth_speech(16000), 16000), sex="male")
    f = p.features
    np.testing.assert_allclose(f[:, 2], np.gradient(f[:, 0], 1 / PROSODY_RATE))
    np.testing.assert_allclose(f[:, 5], np.gradient(np.gradient(f[:, 1], 1 / PROSODY_RATE), 1 / PROSODY_RATE))
    with pytest.raises(ValueError):
        f[0, 0] = 1.0  # frozen


@pytest.mark.parametrize("n", [2, 3, 4, 9, 500])
def test_derivatives_are_numpy_gradient_bit_for_bit(n):
    # prosody_features differentiates without numpy.gradient (the live stream calls it every frame);
    # the arithmetic is numpy's, so the bits are too
    rng = np.random.default_rng(n)
    f0, energy = rng.normal(180.0, 40.0, n), rng.normal(60.0, 8.0, n)
    dt = 1.0 / PROSODY_RATE
    d0, de = np.gradient(f0, dt), np.gradient(energy, dt)
    ref = np.column_stack([f0, energy, d0, de, np.gradient(d0, dt), np.gradient(de, dt)])
    assert np.array_equal(prosody_features(f0, energy), ref)


# ----------------------------------------------------------------------------
# Formats and sample rates
# ----------------------------------------------------------------------------
def test_wav_formats_decode_exactly(tmp_path):
    sr = 16000
    x = synth_speech(sr, duration=0.5)
    i16 = np.round(x * 32767).astype(np.int16)
    u8 = np.round(x * 127 + 128).astype(np.uint8)
    i32 = np.round(x * (2**31 - 1)).astype(np.int32)
    wavfile.write(tmp_path / "i16.wav", sr, i16)
    wavfile.write(tmp_path / "u8.wav", sr, u8)
    wavfile.write(tmp_path / "i32.wav", sr, i32)
    wavfile.write(tmp_path / "f32.wav", sr, x.astype(np.float32))
    wavfile.write(tmp_path / "f64.wav", sr, x)
    wavfile.write(tmp_path / "stereo.wav", sr, np.column_stack([i16, (i16 // 2)]))
    q24 = write_24bit(tmp_path / "i24.wav", x, sr)
    np.testing.assert_array_equal(load_audio(tmp_path / "i16.wav").samples, i16 / 32768)
    np.testing.assert_array_equal(load_audio(tmp_path / "u8.wav").samples, (u8.astype(float) - 128) / 128)
    np.testing.assert_array_equal(load_audio(tmp_path / "i32.wav").samples, i32 / 2.0**31)
    np.testing.assert_array_equal(load_audio(tmp_path / "i24.wav").samples, q24 / 2.0**23)
    np.testing.assert_array_equal(load_audio(tmp_path / "f32.wav").samples, x.astype(np.float32))
    np.testing.assert_array_equal(load_audio(tmp_path / "f64.wav").samples, x)
    st = load_audio(tmp_path / "stereo.wav")
    assert st.n_channels_in == 2 and st.sample_rate == sr and st.samples.ndim == 1
    np.testing.assert_array_equal(st.samples, (i16 / 32768 + (i16 // 2) / 32768) / 2)
    # Cross-check against Praat's own reader.
    import parselmouth

    np.testing.assert_allclose(parselmouth.Sound(str(tmp_path / "i24.wav")).values[0], q24 / 2.0**23, atol=1e-7)


def test_formats_give_consistent_f0(tmp_path):
    sr = 16000
    x = synth_speech(sr)
    files = {
        "u8": np.round(x * 127 + 128).astype(np.uint8),
        "i16": np.round(x * 32767).astype(np.int16),
        "i32": np.round(x * (2**31 - 1)).astype(np.int32),
        "f32": x.astype(np.float32),
        "stereo": np.column_stack([np.round(x * 32767), np.round(x * 16000)]).astype(np.int16),
    }
    for name, data in files.items():
        wavfile.write(tmp_path / f"{name}.wav", sr, data)
    write_24bit(tmp_path / "i24.wav", x, sr)
    ref = extract_prosody(Audio(x, sr), sex="male")
    frames = interior(ref.times)
    for name in [*files, "i24"]:
        p = extract_prosody(tmp_path / f"{name}.wav", sex="male")
        assert np.all(np.isfinite(p.features)) and p.n_frames == ref.n_frames
        diff = np.abs(p.f0[frames] - ref.f0[frames])
        print(f"\n{name}: median |F0 - F0(float64)| {np.median(diff):.4f} Hz, max {diff.max():.4f} Hz")
        # 8-bit quantisation noise is ~40 dB below this signal; Praat's F0 must move by less
        # than the accuracy bound of test_f0_error_on_known_glide.
        assert np.median(diff) < F0_BOUND and diff.max() < 1.0
        assert p.source.endswith(f"{name}.wav")


@pytest.mark.parametrize("sr", [8000, 22050, 48000])
def test_sample_rates_give_consistent_f0(sr):
    ref = extract_prosody(Audio(synth_speech(16000), 16000), sex="male")
    p = extract_prosody(Audio(synth_speech(sr), sr), sex="male")
    assert p.n_frames == ref.n_frames and p.sample_rate == sr
    frames = interior(p.times) & p.voiced
    err = np.abs(p.f0[frames] - true_f0(p.times[frames]))
    diff = np.abs(p.f0[frames] - ref.f0[frames])
    print(f"\n{sr} Hz: median |F0 error| {np.median(err):.3f} Hz, median |F0 - F0(16 kHz)| {np.median(diff):.3f} Hz")
    assert np.median(err) < F0_BOUND
    assert np.median(diff) < F0_BOUND
    # Same waveform at another rate: same energy except near the ends (band-limiting differs).
    assert np.median(np.abs(p.energy - ref.energy)[frames]) < 0.2


def test_automatic_range_adapts_to_the_voice():
    p = extract_prosody(Audio(synth_speech(16000), 16000))
    # Voiced F0 spans 120-220 Hz: the range must contain it with room, and be narrower than 60-700.
    assert 60 <= p.pitch_floor < F0_START and F0_END < p.pitch_ceiling <= 700
    given = extract_prosody(Audio(synth_speech(16000), 16000), pitch_floor=90.0)
    assert given.pitch_floor == 90.0 and given.pitch_ceiling == p.pitch_ceiling
    sexed = extract_prosody(Audio(synth_speech(16000), 16000), sex="F", pitch_ceiling=400)
    assert (sexed.pitch_floor, sexed.pitch_ceiling) == (100.0, 400.0)


# ----------------------------------------------------------------------------
# Real speech (CREMA-D, actor 1002, female)
# ----------------------------------------------------------------------------
CREMA_EMOTIONS = ("ANG", "DIS", "FEA", "HAP", "NEU", "SAD")


@pytest.fixture(scope="module")
def crema(crema_d):
    files = {e: crema_d / "speech" / f"1002_DFA_{e}_XX.wav" for e in CREMA_EMOTIONS}
    missing = [str(f) for f in files.values() if not f.is_file()]
    assert not missing, f"shipped CREMA-D clips missing: {missing}"
    return files


@pytest.mark.parametrize("sex", ["female", None])
def test_crema_d_speech(crema, sex):
    stats = {}
    for emotion, path in crema.items():
        audio = load_audio(path, expected_sample_rate=16000)
        p = extract_prosody(audio, sex=sex)
        assert np.all(np.isfinite(p.features))
        assert p.n_frames == -(-audio.n_samples * PROSODY_RATE // 16000)
        assert 0.1 < p.voiced_fraction < 0.9
        stats[emotion] = (np.median(p.f0[p.voiced]), p.energy.mean(), p.pitch_floor, p.pitch_ceiling)
    print(f"\nsex={sex}")
    for e, (f0, en, lo, hi) in stats.items():
        print(f"  {e}: median voiced F0 {f0:6.1f} Hz, mean energy {en:6.2f} dB  (range {lo:.0f}-{hi:.0f} Hz)")
    for e, (f0, *_) in stats.items():
        assert 150 < f0 < 450, e  # adult female voice; anger is high
    assert stats["ANG"][0] > stats["SAD"][0]
    assert stats["ANG"][1] > stats["SAD"][1]


# ----------------------------------------------------------------------------
# Bad inputs
# ----------------------------------------------------------------------------
def _wav(path, x, sr=16000):
    wavfile.write(path, sr, np.round(np.asarray(x) * 32767).astype(np.int16))
    return path


def test_bad_files_name_the_file(tmp_path):
    cases = {}
    (tmp_path / "empty.wav").write_bytes(b"")
    cases["empty.wav"] = "0 bytes"
    (tmp_path / "image.wav").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(200))
    cases["image.wav"] = "not a WAV"
    good = _wav(tmp_path / "good.wav", synth_speech(16000, 0.5)).read_bytes()
    (tmp_path / "cut.wav").write_bytes(good[: len(good) // 2])
    cases["cut.wav"] = "truncated"
    (tmp_path / "header.wav").write_bytes(good[:30])
    cases["header.wav"] = "truncated"
    _wav(tmp_path / "nosamples.wav", np.zeros(0))
    cases["nosamples.wav"] = "no samples"
    cases["missing.wav"] = "not found"
    for name, what in cases.items():
        with pytest.raises(InputError, match=what) as err:
            load_audio(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)
        with pytest.raises(InputError, match=name):
            extract_prosody(tmp_path / name)
    with pytest.raises(InputError, match=r"good\.wav.*16000 Hz, expected 44100 Hz"):
        load_audio(tmp_path / "good.wav", expected_sample_rate=44100)


def test_unvoiced_and_short_audio_name_the_file(tmp_path, rng):
    _wav(tmp_path / "silence.wav", np.zeros(16000))
    _wav(tmp_path / "noise.wav", rng.normal(0, 0.1, 16000))
    _wav(tmp_path / "click.wav", synth_speech(16000)[4000:4016])  # 1 ms
    for name in ("silence.wav", "noise.wav"):
        for sex in (None, "female"):
            with pytest.raises(InputError, match=rf"{name}: no voiced frame found .* pitch floor \d+"):
                extract_prosody(tmp_path / name, sex=sex)
    with pytest.raises(InputError, match=r"click\.wav: audio is 1\.0 ms long.*40\.0 ms.*75 Hz"):
        extract_prosody(tmp_path / "click.wav", pitch_floor=75, pitch_ceiling=500)
    with pytest.raises(InputError, match=r"click\.wav.*50\.0 ms.*60 Hz"):
        extract_prosody(tmp_path / "click.wav")  # automatic: the 60 Hz first pass
    assert min_duration(75) == pytest.approx(0.04)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"pitch_floor": -5}, "pitch_floor"),
        ({"pitch_floor": float("nan")}, "pitch_floor"),
        ({"pitch_ceiling": "high"}, "pitch_ceiling"),
        ({"pitch_floor": 300, "pitch_ceiling": 200}, "must be above"),
        ({"pitch_floor": 75, "pitch_ceiling": 9000}, "Nyquist"),
        ({"sex": "child"}, "sex"),
    ],
)
def test_invalid_pitch_range(kwargs, match):
    with pytest.raises(InputError, match=match):
        extract_prosody(Audio(synth_speech(16000, 0.5), 16000), **kwargs)


def test_audio_validation():
    with pytest.raises(InputError, match="1-D"):
        Audio(np.zeros((10, 2)), 16000)
    with pytest.raises(InputError, match="NaN"):
        Audio(np.array([0.0, np.nan]), 16000)
    with pytest.raises(InputError, match="sample_rate"):
        Audio(np.zeros(10), 0)
    a = Audio(np.zeros(160), 16000)
    assert a.duration == 0.01 and not a.samples.flags.writeable


# ----------------------------------------------------------------------------
# Normalisation
# ----------------------------------------------------------------------------
def test_normalize_round_trip_and_cross_check(rng):
    from sklearn.preprocessing import StandardScaler

    arrays = [rng.normal([200, -30, 0, 0, 0, 0], [40, 6, 300, 80, 9000, 2000], size=(n, 6)) for n in (50, 80, 13)]
    stats = prosody_stats(arrays)
    pooled = np.concatenate(arrays)
    scaler = StandardScaler().fit(pooled)
    np.testing.assert_allclose(stats.mean, scaler.mean_, rtol=1e-12)
    np.testing.assert_allclose(stats.std, scaler.scale_, rtol=1e-12)
    assert stats.n_frames == 143
    z = normalize(pooled, stats)
    np.testing.assert_allclose(z, scaler.transform(pooled), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(z.std(axis=0), 1, rtol=1e-12)
    np.testing.assert_allclose(denormalize(z, stats), pooled, rtol=1e-12, atol=1e-9)
    back = ProsodyStats.from_dict(json.loads(json.dumps(stats.to_dict())))
    assert back == stats
    with pytest.raises(InputError, match="features"):
        ProsodyStats.from_dict({**stats.to_dict(), "features": ["a"] * 6})
    with pytest.raises(InputError, match=r"\(\.\.\., 6\)"):
        normalize(np.zeros((4, 5)), stats)


def test_constant_feature_guard():
    x = np.column_stack([np.linspace(100, 200, 30), np.full(30, -23.1), np.zeros((30, 4))])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        stats = prosody_stats([x])
        z = normalize(x, stats)
    assert stats.constant.tolist() == [False, True, True, True, True, True]
    assert np.all(np.isfinite(z)) and np.all(z[:, 1:] == 0)
    np.testing.assert_allclose(denormalize(z, stats), x, atol=1e-12)
    assert np.all(stats.scale[1:] == 1.0) and stats.std[1] < 1e-12
    with pytest.raises(InputError, match="no frames"):
        prosody_stats([np.zeros((0, 6))])


def test_speaker_stats(rng):
    motion = np.zeros((20, 3))
    utts = [
        Utterance("a1", "neutral", motion, rng.normal(200, 30, (10, 6)), speaker="A"),
        Utterance("a2", "anger", motion, rng.normal(250, 30, (7, 6)), speaker="A"),
        Utterance("b1", "sadness", motion, rng.normal(110, 10, (9, 6)), speaker="B"),
        Utterance("c1", "sadness", motion, None, speaker="C"),
    ]
    per = speaker_stats(Corpus(utts))
    assert list(per) == ["A", "B"]
    ref = prosody_stats([utts[0].prosody, utts[1].prosody])
    assert per["A"] == ref and per["A"].n_frames == 17
    with pytest.raises(InputError, match="no utterance"):
        speaker_stats(Corpus(utts[3:]))
