"""synth --gain / --gains: the motion scaled about the sentence mean, on top of the calibrated gains."""
from __future__ import annotations

import numpy as np
import pytest

from bayeshead.cli import main
from bayeshead.cli._synth_outputs import apply_user_gains
from bayeshead.data.motion_io import read_plain_csv

CSV = 5e-6
"""Degrees: the CSV prints six decimals (5e-7), with margin for the subtraction of two rows."""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """(model folder, corpus file, utterance id, fitted model): a tiny model, quick to fit (the time is torch's import)."""
    from bayeshead.data.corpus import save_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    d = tmp_path_factory.mktemp("gain")
    corpus = generate_corpus(n_sentences=2, rng=1)
    save_corpus(corpus, d / "c.nc")
    model = HeadMotionSynthesizer(4, n_states=1, n_mixtures=1, covariance_type="diag", max_iter=5, method="paper", rng=0)
    model.fit(corpus).save(d / "m")
    return d / "m", d / "c.nc", next(iter(corpus)).utterance_id, model


def _synth(small, out, *options) -> np.ndarray:
    model_dir, corpus, uid, _ = small
    code = main(["synth", str(model_dir), "--corpus", str(corpus), "--utterance", uid, "--no-plot",
                 "--format", "csv", "--mode", "posterior", "-o", str(out), *options])
    assert code == 0
    return read_plain_csv(out / "take_0.csv")[1]


def test_gain_zero_is_a_still_head_at_the_mean_and_two_doubles_the_motion(small, tmp_path):
    base = _synth(small, tmp_path / "g1")
    assert np.ptp(base, axis=0).min() > 0.1  # there is motion to scale
    mean = base.mean(axis=0)
    still = _synth(small, tmp_path / "g0", "--gain", "0")
    np.testing.assert_allclose(still, np.broadcast_to(mean, base.shape), atol=CSV)
    double = _synth(small, tmp_path / "g2", "--gain", "2")
    np.testing.assert_allclose(double - mean, 2 * (base - mean), atol=2 * CSV)
    np.testing.assert_allclose(double.mean(axis=0), mean, atol=CSV)  # about the sentence mean
    per_angle = _synth(small, tmp_path / "g012", "--gains", "0,1,2.5")
    np.testing.assert_allclose(per_angle - mean, (base - mean) * [0.0, 1.0, 2.5], atol=3 * CSV)
    assert (tmp_path / "g012").is_dir() and not (tmp_path / "g012" / "take_0.bvh").exists()  # --format csv


@pytest.mark.parametrize(
    "options",
    [["--gain", "-1"], ["--gain", "nan"], ["--gain", "inf"], ["--gain", "x"], ["--gains", "1,2"],
     ["--gains", "1,2,3,4"], ["--gains", "1,-2,3"], ["--gains", "1,inf,3"], ["--gains", "1,,3"],
     ["--gain", "1", "--gains", "1,1,1"]],
)
def test_bad_gains_are_usage_errors(options, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["synth", str(tmp_path / "m"), "--wav", "x.wav", "-o", str(tmp_path / "o"), *options])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--gain" in err and ("expected" in err or "not allowed with" in err)
    assert not (tmp_path / "o").exists()


class _FixedCalibration:
    """A calibration posterior with one draw of theta = (alpha, gain_pitch, gain_yaw, gain_roll) per emotion."""

    def __init__(self, theta):
        self.theta = np.asarray(theta, dtype=float)

    def draws(self, emotion):
        return self.theta[None]


def test_user_gains_multiply_the_calibrated_gains(small):
    """m + u (m + g (X - m) - m) = m + u g (X - m): the calibrated take scaled by u is the unit-gain take scaled by u g."""
    _, _, _, model = small
    from bayeshead.data.corpus import load_corpus

    u = load_corpus(small[1])[small[2]]
    kwargs = {"speaker": u.speaker, "n_frames": u.motion.shape[0], "mode": "posterior", "rng": 3}
    unit = model.sample(u.prosody, u.emotion, 2, calibration=_FixedCalibration([0.5, 1, 1, 1]), **kwargs)
    cal_gains = np.array([1.5, 0.5, 1.2])
    cal = model.sample(u.prosody, u.emotion, 2, calibration=_FixedCalibration([0.5, *cal_gains]), **kwargs)
    user = np.array([2.0, 0.0, 0.5])
    both = apply_user_gains(cal, user)
    m = unit.angles.mean(axis=1, keepdims=True)
    assert np.ptp(unit.angles, axis=1).min() > 0.1
    np.testing.assert_allclose(cal.angles - m, cal_gains * (unit.angles - m), atol=1e-9)  # the calibration's gains
    np.testing.assert_allclose(both.angles - m, user * cal_gains * (unit.angles - m), atol=1e-9)
    np.testing.assert_allclose(both.gains, np.tile(user * cal_gains, (2, 1)))
    assert apply_user_gains(cal, None) is cal


def test_synth_composes_the_gain_with_the_models_calibration(small, tmp_path, monkeypatch):
    """Through the command line: with a calibration in the model, --gains multiplies its gains."""
    from bayeshead.cli import commands

    cal_gains, user = np.array([1.5, 0.5, 1.2]), np.array([2.0, 0.0, 0.5])
    monkeypatch.setattr(commands, "load_model_calibration", lambda *a: _FixedCalibration([0.5, 1, 1, 1]))
    unit = _synth(small, tmp_path / "unit")
    monkeypatch.setattr(commands, "load_model_calibration", lambda *a: _FixedCalibration([0.5, *cal_gains]))
    cal = _synth(small, tmp_path / "cal")
    both = _synth(small, tmp_path / "both", "--gains", ",".join(map(str, user)))
    m = unit.mean(axis=0)
    np.testing.assert_allclose(cal - m, cal_gains * (unit - m), atol=3 * CSV)  # the calibration is used ...
    np.testing.assert_allclose(both - m, user * cal_gains * (unit - m), atol=3 * CSV)  # ... and the gains multiply


def test_synth_all_applies_the_gain_to_every_utterance(small, tmp_path):
    model_dir, corpus, _, _ = small
    out = tmp_path / "all"
    assert main(["synth", str(model_dir), "--corpus", str(corpus), "--all", "--no-plot", "--format", "csv,glb",
                 "--gain", "0", "-o", str(out)]) == 0
    from bayeshead.data.corpus import load_corpus

    folders = sorted(p for p in out.iterdir() if p.is_dir())
    assert [f.name for f in folders] == sorted(u.utterance_id for u in load_corpus(corpus))
    for f in folders:
        angles = read_plain_csv(f / "take_0.csv")[1]
        np.testing.assert_allclose(angles, np.broadcast_to(angles.mean(axis=0), angles.shape), atol=CSV)
        assert (f / "take_0.glb").is_file() and not (f / "take_0.bvh").exists()
    import json

    assert json.loads((out / "batch.json").read_text())["user_gains"] == [0.0, 0.0, 0.0]
