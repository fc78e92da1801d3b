"""Prosody of long WAV files chunk by chunk (bayeshead.features.long_audio).

Oracle: extract_prosody of the whole file (load_audio). Files up to one
chunk take that path itself (bit-identical by construction); longer ones are
compared with small chunks (20 s) so that a ~70 s file has several seams.
Energy must be bit-identical (the running sum is carried in order). F0 is
bit-identical whenever Praat's path finder makes the same choices in a chunk
as in the whole file, which it did on every file we tried (CREMA-D clips at
random gains with a 7 s pause across a seam, 30 min of tiled speech); the
test allows 1e-9 Hz so that it checks the stitching, not Praat's rounding.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.io import wavfile

from bayeshead import InputError
from bayeshead.features.audio import WavStream, load_audio
from bayeshead.features.long_audio import wav_motion_frames, wav_prosody
from bayeshead.features.prosody import extract_prosody

CLIPS = sorted(str(p) for p in (Path(__file__).parent / "data" / "crema_d" / "speech").glob("*.wav"))


@pytest.fixture(scope="module")
def long_wav(tmp_path_factory):
    """~70 s of CREMA-D clips at random gains, with a 7 s pause across the 20 s seam at 40 s... and stereo."""
    rng = np.random.default_rng(1)
    clips = [wavfile.read(f)[1].astype(np.float64) for f in CLIPS]
    parts, total, sr = [], 0, 16000
    while total < 70 * sr:
        c = clips[rng.integers(len(clips))] * rng.uniform(0.05, 1.0)
        parts.append(c)
        total += c.size
        if 30 * sr < total < 40 * sr and not any(p.size == 7 * sr for p in parts):
            parts.append(np.zeros(7 * sr))
            total += 7 * sr
    x = np.concatenate(parts) + rng.normal(0, 3, total)
    stereo = np.stack([x, 0.5 * x + rng.normal(0, 30, total)], axis=1)
    folder = tmp_path_factory.mktemp("long")
    mono_path, stereo_path = folder / "mono.wav", folder / "stereo.wav"
    wavfile.write(mono_path, sr, np.clip(x, -32768, 32767).astype(np.int16))
    wavfile.write(stereo_path, sr, np.clip(stereo, -32768, 32767).astype(np.int16))
    return mono_path, stereo_path


def _same(a, b, f0_atol=0.0):
    assert (a.pitch_floor, a.pitch_ceiling, a.sample_rate) == (b.pitch_floor, b.pitch_ceiling, b.sample_rate)
    np.testing.assert_array_equal(a.energy, b.energy)
    np.testing.assert_array_equal(a.voiced, b.voiced)
    np.testing.assert_allclose(a.f0, b.f0, rtol=0, atol=f0_atol)


def test_wav_stream_reads_what_load_audio_reads(long_wav):
    for path in (*long_wav, CLIPS[0]):
        stream, audio = WavStream(path), load_audio(path)
        blocks = [stream.read(i, i + 77777) for i in range(0, stream.n_samples, 77777)]
        np.testing.assert_array_equal(np.concatenate(blocks), audio.samples)
        assert (stream.sample_rate, stream.n_channels_in, stream.path) == (audio.sample_rate, audio.n_channels_in, audio.path)


def test_short_files_take_the_direct_path(long_wav):
    for path in CLIPS[:2]:
        a, b = extract_prosody(path), wav_prosody(path)
        np.testing.assert_array_equal(a.features, b.features)
        np.testing.assert_array_equal(a.voiced, b.voiced)
    n, n60 = wav_motion_frames(CLIPS[0])
    assert n == max(round(load_audio(CLIPS[0]).duration * 120), 1) and n60 == -(-n // 2)


@pytest.mark.parametrize("which, options", [(0, {}), (1, {"sex": "male"})])
def test_chunked_equals_whole(long_wav, which, options):
    path = long_wav[which]
    whole = extract_prosody(path, **options)
    chunked = wav_prosody(path, chunk_seconds=20, **options)
    _same(whole, chunked, f0_atol=1e-9)
    np.testing.assert_allclose(chunked.features, whole.features, rtol=0, atol=1e-6)


def test_chunked_errors_name_the_file(tmp_path):
    silent = tmp_path / "silence.wav"
    wavfile.write(silent, 16000, np.zeros(30 * 16000, dtype=np.int16))
    with pytest.raises(InputError, match="silence.wav: no voiced frame"):
        wav_prosody(silent, chunk_seconds=10)
    with pytest.raises(InputError, match="chunk_seconds"):
        wav_prosody(silent, chunk_seconds=1)
    with pytest.raises(InputError, match="missing.wav: audio file not found"):
        wav_prosody(tmp_path / "missing.wav")
