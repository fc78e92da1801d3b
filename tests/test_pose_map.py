"""The monotone map of the base pose (bayeshead.models.pose_map) and its place in the synthesizer."""
import json

import numpy as np
import pytest
from sklearn.isotonic import IsotonicRegression

from bayeshead._errors import FileFormatError, InputError
from bayeshead.analysis.cca import motion_at_prosody_rate
from bayeshead.models.pose_map import MonotonePoseMap, monotone_angles
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer


def _sentences(rng, n, f, noise):
    """n sentences of (predicted, recorded) poses: recorded = f(predicted) + noise, angle by angle."""
    pred = [rng.normal(0.0, 2.0, (int(rng.integers(50, 400)), 3)) for _ in range(n)]
    for p in pred:  # ties, as a held pose gives
        p[::7] = np.round(p[::7], 1)
    rec = [f(p) + noise * rng.standard_normal(p.shape) for p in pred]
    return pred, rec


def test_the_map_is_scikit_learns_isotonic_regression(rng):
    """Per emotion and mapped angle: scikit-learn's IsotonicRegression(out_of_bounds="clip") on the pooled frames,
    inside and outside the fitted range; an unmapped angle passes bit for bit."""
    pred, rec = _sentences(rng, 12, lambda p: 3.0 * np.tanh(p), 0.5)
    emos = ["anger", "neutral"] * 6
    m = MonotonePoseMap((0, 2)).fit(pred, rec, emos)
    assert m.emotions_ == ("neutral", "anger")
    new = rng.normal(0.0, 4.0, (500, 3))  # reaches beyond the fitted range
    for e in ("neutral", "anger"):
        mine = [i for i, x in enumerate(emos) if x == e]
        out = m.apply(new, e)
        np.testing.assert_array_equal(out[:, 1], new[:, 1])
        for d in (0, 2):
            ref = IsotonicRegression(out_of_bounds="clip").fit(
                np.concatenate([pred[i][:, d] for i in mine]), np.concatenate([rec[i][:, d] for i in mine])
            )
            np.testing.assert_allclose(out[:, d], ref.predict(new[:, d]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m.apply(new, "sadness"), new)  # an emotion it was not fitted on: unchanged


def test_the_map_recovers_a_saturating_response(rng):
    """recorded = L tanh(2 p / L) + noise: the fitted map is within the isotonic estimator's error of the truth
    at the central deciles, while the best straight line is not.

    At an interior point the estimate's error is about (4 s^2 g'(p) / (n f(p)))^(1/3) C (Brunk 1970;
    f the density of p, s the noise sd), C of Chernoff's distribution (sd 0.52): the tolerance is 5 sd of it,
    over 9 points."""
    L, s, n = 2.0, 0.4, 40_000
    g = lambda p: L * np.tanh(2.0 * p / L)  # noqa: E731
    p = rng.standard_normal((n, 3))
    m = MonotonePoseMap((0,)).fit([p], [g(p) + s * rng.standard_normal(p.shape)], ["neutral"])
    grid = np.quantile(p[:, 0], np.linspace(0.1, 0.9, 9))
    slope = 2.0 / np.cosh(2.0 * grid / L) ** 2
    density = np.exp(-grid**2 / 2) / np.sqrt(2 * np.pi)
    tol = 5 * 0.52 * (4 * s**2 * slope / (n * density)) ** (1 / 3)
    x = np.zeros((grid.size, 3))
    x[:, 0] = grid
    err = np.abs(m.apply(x, "neutral")[:, 0] - g(grid))
    assert np.all(err <= tol), (err, tol)
    line = np.polyval(np.polyfit(p[:, 0], g(p[:, 0]), 1), grid)
    assert np.any(np.abs(line - g(grid)) > tol)  # the test tells a map from a straight line


def test_arrays_round_trip_and_bad_arrays_are_refused(rng):
    pred, rec = _sentences(rng, 6, lambda p: p**3, 1.0)
    m = MonotonePoseMap((0, 1)).fit(pred, rec, ["happiness", "sadness"] * 3)
    arrays = m.to_arrays()
    back = MonotonePoseMap.from_arrays(arrays)
    x = rng.normal(0.0, 3.0, (200, 3))
    for e in m.emotions_:
        np.testing.assert_array_equal(back.apply(x, e), m.apply(x, e))

    def refused(match, **change):
        with pytest.raises(FileFormatError, match=match):
            MonotonePoseMap.from_arrays({**arrays, **change})

    y = arrays["y"].copy()
    y[1] = y[0] - 1.0
    refused("not decrease in y", y=y)
    x_ = arrays["x"].copy()
    x_[1] = x_[0]
    refused("increase strictly in x", x=x_)
    refused("finite", x=np.where(np.arange(x_.size) == 3, np.nan, arrays["x"]))
    refused("knot offsets", starts=arrays["starts"][:-1])
    refused("angles must be", angles=np.array([0, 3]))
    refused("emotion codes", emotion_codes=np.array([9, 1]))
    with pytest.raises(FileFormatError, match="missing array"):
        MonotonePoseMap.from_arrays({k: v for k, v in arrays.items() if k != "x"})


@pytest.mark.parametrize("value, angles", [
    ("none", ()), ("all", (0, 1, 2)), ("Pitch", (0,)), ("roll, pitch", (0, 2)), (["yaw"], (1,)), ([], ()),
])
def test_monotone_angles(value, angles):
    assert monotone_angles(value) == angles


@pytest.mark.parametrize("value", ["nod", "pitch,pitch", "", 3, None, ["pitch", 1]])
def test_bad_monotone_settings_are_refused(value):
    with pytest.raises(InputError, match="monotone: expected 'none', 'all' or distinct angle names"):
        monotone_angles(value)


def _unmapped_training_base(model, corpus):
    """Per training utterance: the posterior-weighted regression (60 Hz), the recorded pose, and the emotion."""
    pred, rec, emos = [], [], []
    train = set(model.train_ids_)
    for u in corpus:
        if u.utterance_id not in train:
            continue
        n = model._segment(u).n_frames
        z = model.normalize_prosody(u.prosody[:n], speaker=u.speaker)
        gamma = model.composite(u.emotion).forward_backward(model.hmms_.emission_log_likelihood(z, u.emotion)).cluster_posteriors
        pred.append(model.pose_regression_.predict_weighted(model._regression_input(z), u.emotion, gamma))
        rec.append(motion_at_prosody_rate(u.motion)[:n])
        emos.append(u.emotion)
    return pred, rec, emos


def test_the_synthesizers_map_is_fitted_on_its_training_base_pose(demo_model, demo_split):
    """The default model maps the pitch: its knots are scikit-learn's isotonic regression of the training
    sentences' recorded pitch on their unmapped base pose, and being the least-squares monotone fit, the map
    brings that base pose no farther from the recording than the identity (a monotone map too) does."""
    model = demo_model
    assert model.pose_map_.angles == (0,) and model.pose_map_.emotions_ == model.emotions_
    pred, rec, emos = _unmapped_training_base(model, demo_split[0])
    for e in model.emotions_:
        p = np.concatenate([x for x, k in zip(pred, emos) if k == e])
        r = np.concatenate([x for x, k in zip(rec, emos) if k == e])
        ref = IsotonicRegression(out_of_bounds="clip").fit(p[:, 0], r[:, 0])
        (d, kx, ky), = model.pose_map_.knots(e)
        np.testing.assert_allclose(kx, ref.X_thresholds_, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ky, ref.y_thresholds_, rtol=0, atol=1e-12)
        mapped = model.pose_map_.apply(p, e)
        assert np.mean((mapped[:, 0] - r[:, 0]) ** 2) <= np.mean((p[:, 0] - r[:, 0]) ** 2)
        np.testing.assert_array_equal(mapped[:, 1:], p[:, 1:])


def test_monotone_none_and_the_paper_method_have_no_map(demo_split, demo_paper_model, tmp_path):
    assert demo_paper_model.pose_map_ is None and demo_paper_model._settings()["monotone"] == []
    small = demo_split[1].select(emotion="anger")
    plain = HeadMotionSynthesizer(rng=0, monotone="none").fit(small)
    assert plain.pose_map_ is None
    plain.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    assert back.pose_map_ is None and json.loads((tmp_path / "m" / "model.json").read_text())["settings"]["monotone"] == []
    u = small[0]
    base = plain.base_trajectory(u.prosody, u.emotion, speaker=u.speaker)
    gamma = plain.composite(u.emotion).forward_backward(
        plain.hmms_.emission_log_likelihood(plain.normalize_prosody(u.prosody, speaker=u.speaker), u.emotion)
    ).cluster_posteriors
    y60 = plain.pose_regression_.predict_weighted(
        plain._regression_input(plain.normalize_prosody(u.prosody, speaker=u.speaker)), u.emotion, gamma
    )
    np.testing.assert_allclose(base.poses[::2], y60, rtol=0, atol=1e-12)


def test_yaw_or_roll_maps_are_refused_with_a_lateral_side():
    with pytest.raises(InputError, match="monotone: 'pitch,yaw' maps yaw or roll, which lateral_side"):
        HeadMotionSynthesizer(lateral_side=True, monotone="pitch,yaw")._check_options()
    HeadMotionSynthesizer(lateral_side=True, monotone="pitch")._check_options()


def test_the_map_is_plotted_per_angle_and_emotion(demo_model, tmp_path):
    from bayeshead.evaluation.plots import plot_pose_map

    fig = plot_pose_map(demo_model, tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 0
    (ax,) = fig.axes
    assert [line.get_label() for line in ax.lines] == [*demo_model.emotions_, "identity"]
    kx, ky = demo_model.pose_map_.knots_["anger"][0]
    np.testing.assert_array_equal(ax.lines[demo_model.emotions_.index("anger")].get_xydata(), np.column_stack([kx, ky]))
    with pytest.raises(InputError, match="pose_map: expected a fitted MonotonePoseMap"):
        plot_pose_map(HeadMotionSynthesizer(monotone="none"))
