"""Numerical edge cases end to end (issue 8).

- a sentence of constant head pose (analysis, import and synthesis stay finite, no RuntimeWarning);
- a corpus in which an emotion lacks a cluster (decoding keeps to the emotion's support; the
  CLI's JSON outputs stay NaN-free);
- |yaw| close to 90 degrees (gimbal lock of the pitch-yaw-roll convention): import is exact as
  rotations, synthesis moves smoothly;
- extremely short input, below one key-point interval (20 frames at 120 Hz = 1/6 s);
- extremely long input: 30 minutes of audio through ``bayeshead synth`` in a subprocess, peak
  RSS measured with ``resource.getrusage`` (``@pytest.mark.slow``).

RuntimeWarnings from bayeshead are errors (pyproject), so "no RuntimeWarning" is checked everywhere.
"""
from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
import warnings
import wave

import numpy as np
import pytest
from scipy.io import wavfile
from scipy.spatial.transform import Rotation, Slerp

from bayeshead import Corpus, save_corpus
from bayeshead.cli import main
from bayeshead.data.manifest import import_corpus
from bayeshead.synthesis.synthesizer import KEY_STEP, HeadMotionSynthesizer

SR = 16000
CONSTANT = np.array([3.0, -2.0, 1.0])


def _voiced(seconds, sr=SR, f0=150.0):
    t = np.arange(int(round(seconds * sr))) / sr
    phase = 2 * np.pi * np.cumsum(f0 * (1 + 0.1 * np.sin(2 * np.pi * 1.7 * t))) / sr
    return 0.1 * sum(np.sin(k * phase) / k for k in range(1, 8))


def _wav(path, x, sr=SR):
    wavfile.write(path, sr, np.round(np.asarray(x) * 32767).astype(np.int16))
    return path


def _quiet_main(argv) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main([str(a) for a in argv])


def _fit(corpus, *, k=4, seed=0):
    train, _ = corpus.split(test_fraction=0.25, rng=seed)
    return HeadMotionSynthesizer(k, n_states=1, n_mixtures=1, covariance_type="diag", rng=seed).fit(train)


def _steps_deg(angles) -> np.ndarray:
    """Geodesic angle between consecutive frames (degrees): motion, whatever the Euler angles do."""
    r = Rotation.from_euler("XYZ", angles, degrees=True)
    return np.degrees((r[:-1].inv() * r[1:]).magnitude())


@pytest.fixture(scope="module")
def corpus():
    from bayeshead.synthetic import generate_corpus

    return generate_corpus(n_sentences=4, rng=11, name="edge")


# ----------------------------------------------------------------------------
def test_constant_head_pose_sentence_end_to_end(corpus, tmp_path):
    from bayeshead.analysis import table_one

    first = corpus.sentences[0]
    const = Corpus(
        [u.replace(motion=np.tile(CONSTANT, (u.motion.shape[0], 1))) if u.sentence == first else u for u in corpus],
        name="const",
    )
    with pytest.warns(UserWarning, match="X is constant; canonical correlation undefined"):
        table = table_one(const)  # reported, not a RuntimeWarning (which would be an error)
    json.dumps(table.to_json_dict(), allow_nan=False)  # what `analyze --json` writes
    # the other sentences still move: the pooled statistics are defined
    for row in table.to_json_dict()["emotions"].values():
        assert all(v is not None and np.isfinite(v) for v in row["motion_coefficient"])

    # importing a constant-pose file: no radians warning (nothing moves), exact pose
    d = tmp_path / "data"
    d.mkdir()
    t = np.arange(0, 1.0, 1 / 100)
    rows = "\n".join(f"{float(x)!r},3.0,-2.0,1.0" for x in t)
    (d / "u0.csv").write_text("time,pitch,yaw,roll\n" + rows + "\n")
    (d / "manifest.csv").write_text("utterance_id,emotion,audio,motion\nu0,neutral,,u0.csv\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        imported = import_corpus(d, prosody=False)
    np.testing.assert_allclose(imported["u0"].motion, np.tile(CONSTANT, (imported["u0"].motion.shape[0], 1)), atol=1e-9)

    # fitting on it and synthesizing from the constant sentence's prosody
    model = _fit(const)
    u = const.select(sentence=first)[0]
    syn = model.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=0)
    assert syn.angles.shape == u.motion.shape and np.all(np.isfinite(syn.angles))


def _shrunk_sadness(corpus, factor):
    """Sadness keeps to a sliver of pose space (``factor`` of its motion around its mean):
    with K = 4 the codebook spends clusters on the others' wide poses, which sadness never visits."""

    def shrink(u):
        if u.emotion != "sadness":
            return u
        m = u.motion.mean(axis=0)
        return u.replace(motion=m + factor * (u.motion - m))

    return Corpus([shrink(u) for u in corpus], name="skewed")


def test_an_emotion_lacking_a_cluster(corpus, tmp_path):
    skewed = _shrunk_sadness(corpus, 0.5)
    model = _fit(skewed)
    lacking = [e for e in model.emotions_ if not model.support(e).all()]
    assert lacking, "construction failed: every emotion visited every cluster"
    held = [u for u in skewed if u.utterance_id not in set(model.train_ids_)]
    for e in lacking:
        support = model.support(e)
        u = next(x for x in held if x.emotion == e) if any(x.emotion == e for x in held) else held[0]
        syn = model.synthesize(u.prosody, e, n_frames=u.motion.shape[0], rng=1)
        assert np.all(np.isfinite(syn.angles)) and support[syn.clusters].all()
        takes = model.sample(u.prosody, e, 3, rng=2, mode="posterior", n_frames=u.motion.shape[0])
        assert np.all(np.isfinite(takes.angles))

    # the CLI's evaluate and check write NaN-free JSON (allow_nan=False) for such a model
    cpath, mpath = save_corpus(skewed, tmp_path / "skewed.nc"), tmp_path / "model"
    model.save(mpath)
    assert _quiet_main(["evaluate", mpath, cpath, "--json", tmp_path / "e.json"]) == 0
    assert _quiet_main(["check", mpath, cpath, "--draws", "50", "--json", tmp_path / "k.json"]) == 0
    for name in ("e.json", "k.json"):
        json.loads((tmp_path / name).read_text())


def test_an_emotion_confined_to_one_cluster(corpus):
    skewed = _shrunk_sadness(corpus, 0.1)
    model = _fit(skewed)
    assert model.support("sadness").sum() == 1  # the construction
    u = next(x for x in skewed if x.emotion == "sadness")
    syn = model.synthesize(u.prosody, "sadness", n_frames=u.motion.shape[0], rng=1)
    assert np.all(np.isfinite(syn.angles))


def test_yaw_near_90_import_is_exact_as_rotations(tmp_path):
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate([[0.0, 2.0], rng.uniform(0, 2, 150)]))
    t = np.unique(t)
    a = np.column_stack([10 * np.sin(2 * t), 89.9 + 0.099 * np.sin(3 * t), 5 * np.cos(t)])  # |yaw| < 89.999
    d = tmp_path / "data"
    d.mkdir()
    (d / "u.csv").write_text("time,pitch,yaw,roll\n" + "\n".join(",".join(repr(float(v)) for v in (x, *r)) for x, r in zip(t, a)) + "\n")
    (d / "manifest.csv").write_text("utterance_id,emotion,audio,motion\nu,anger,,u.csv\n")
    motion = import_corpus(d, prosody=False)["u"].motion
    # independent reference: scipy's Slerp of the input rotations on the 120 Hz grid
    grid = np.arange(motion.shape[0]) / 120
    want = Slerp(t, Rotation.from_euler("XYZ", a, degrees=True))(grid)
    got = Rotation.from_euler("XYZ", motion, degrees=True)
    # 1e-7 rad: the near-lock conversion is exact to ~eps / cos(yaw) = 2e-16 / 1.7e-5 ~ 1e-11 rad
    # per angle at 89.999 deg; 1e-7 leaves room for the arc length of a slerp step.
    assert np.max((want.inv() * got).magnitude()) < 1e-7
    assert np.all(np.abs(motion[:, 1]) <= 90.0)
    assert np.all(np.abs(np.diff(motion, axis=0)) <= 180.0)  # unwrapped: no 360-degree jumps
    assert _steps_deg(motion).max() < 1.0  # the head itself moves slowly


def test_yaw_near_90_synthesis_moves_smoothly(corpus):
    # yaw squeezed into (85.5, 89.5) degrees, the rest as generated
    def near_lock(u):
        m = u.motion.copy()
        m[:, 1] = 89.5 - 2.0 * (1.0 + np.tanh(u.motion[:, 1] / 5.0))
        return u.replace(motion=m)

    lock = Corpus([near_lock(u) for u in corpus], name="lock")
    model = _fit(lock)
    assert np.all(model.means_[:, 1] < 90.0)
    held = [u for u in lock if u.utterance_id not in set(model.train_ids_)]
    for u in held[:4]:
        syn = model.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=0)
        assert np.all(np.isfinite(syn.angles)) and np.all(np.abs(syn.angles[:, 1]) <= 90.0)
        # SQUAD through key-points 1/6 s apart: a smooth head. The data's own fastest frame
        # step bounds how fast the model can ask it to move; allow twice that (the noise
        # term adds at most the same again at alpha <= 1).
        bound = 2 * max(_steps_deg(x.motion).max() for x in lock)
        assert _steps_deg(syn.angles).max() < bound


@pytest.mark.parametrize("seconds", [0.06, 0.1, 0.15])
def test_input_shorter_than_one_key_point_interval(corpus, tmp_path, seconds):
    assert seconds * 120 < KEY_STEP
    model = _fit(corpus)
    mpath = tmp_path / "model"
    model.save(mpath)
    wav = _wav(tmp_path / "short.wav", _voiced(seconds))
    out = tmp_path / "out"
    assert _quiet_main(["synth", mpath, "--wav", wav, "--emotion", "happy", "--takes", "2", "--no-plot", "-o", out]) == 0
    for i in range(2):
        rows = (out / f"take_{i}.csv").read_text().strip().splitlines()
        values = np.array([r.split(",") for r in rows[1:]], dtype=float)
        assert values.shape == (round(seconds * 120), 4) and np.all(np.isfinite(values))
    # and directly: one prosody frame (two motion frames)
    u = corpus[0]
    syn = model.synthesize(u.prosody[:1], u.emotion, n_frames=2, rng=0)
    assert syn.angles.shape == (2, 3) and np.all(np.isfinite(syn.angles))


# ----------------------------------------------------------------------------
_MEASURE = r"""
import resource, subprocess, sys
r = subprocess.run(sys.argv[1:], capture_output=True, text=True)
sys.stderr.write(r.stderr)
print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def _write_long_wav(path, minutes: float, sr: int = SR) -> int:
    """Speech-like audio (2 s voiced, 0.5 s pause) written in 10 s chunks: little memory here."""
    chunk_s, n_chunks = 10, int(round(minutes * 6))
    t = np.arange(chunk_s * sr) / sr
    gate = ((t % 2.5) < 2.0).astype(float)
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(sr)
        for k in range(n_chunks):
            f0 = 120 + 40 * np.sin(2 * np.pi * (t + k * chunk_s) / 7.0)
            phase = 2 * np.pi * np.cumsum(f0) / sr
            x = 0.1 * gate * sum(np.sin(h * phase) / h for h in range(1, 6))
            w.writeframes(np.round(x * 32767).astype("<i2").tobytes())
    return n_chunks * chunk_s * sr


@pytest.mark.slow
def test_thirty_minutes_of_audio_in_bounded_memory(corpus, tmp_path):
    model = _fit(corpus)
    mpath = tmp_path / "model"
    model.save(mpath)
    n_samples = _write_long_wav(tmp_path / "long.wav", 30.0)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "bayeshead", "synth", str(mpath), "--wav", str(tmp_path / "long.wav"),
           "--emotion", "neutral", "--no-plot", "-o", str(out)]
    r = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], capture_output=True, text=True, timeout=1800)
    code, peak_kib = map(int, r.stdout.split())
    assert code == 0, r.stderr
    peak_mib = peak_kib / 1024  # Linux reports ru_maxrss in KiB
    print(f"\n30 min of 16 kHz audio: peak RSS of `bayeshead synth` {peak_mib:.0f} MiB")
    n_rows = sum(1 for _ in open(out / "take_0.csv")) - 1
    assert n_rows == round(n_samples / SR * 120)
    # Bounded: the waveform as float64 is 28.8 M x 8 B = 220 MiB; reading, the Praat copy and
    # the energy's running sums hold a few such copies at once. Memory must stay linear in the
    # audio with a small constant: below 8 copies plus 600 MiB for the interpreter and libraries.
    waveform_mib = n_samples * 8 / 2**20
    assert peak_mib < 8 * waveform_mib + 600
