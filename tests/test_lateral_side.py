"""The pose regression's lateral side: yaw and roll with a per-sentence sign (hard EM).

The fit is checked against scikit-learn's Ridge given the recovered sides, the
sides against the true ones of simulated data, and the plumbing (storage,
lookahead maps, takes that draw the side) against the formulas.
"""
from __future__ import annotations

import io

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from bayeshead import FileFormatError, InputError
from bayeshead.models.pose_regression import PoseRegression, fit_lateral_side, stack_window

F, W = 4, 2
A_TRUE = np.random.default_rng(10).normal(0.0, 0.3, size=(3, (2 * W + 1) * F))
B_TRUE = np.random.default_rng(11).normal(0.0, 1.0, size=(3, (2 * W + 1) * F))
B_TRUE[0] = 0.0  # pitch has no side


def make_data(rng, n_sentences=16, noise=0.2):
    """Sentences whose yaw and roll are ``x a + s x b`` with a random side ``s`` per sentence and angle."""
    prosody, poses, labels, emos, sides = [], [], [], [], []
    for _ in range(n_sentences):
        t = int(rng.integers(120, 200))
        z = rng.standard_normal((t, F))
        x = stack_window(z, W)
        s = np.r_[1.0, rng.choice([-1.0, 1.0], size=2)]
        # pitch shares the accent-like part b's shape of yaw, so the start (covariance with pitch) is informative
        y = x @ A_TRUE.T + s * (x @ B_TRUE.T) + 0.5 * (x @ B_TRUE[1])[:, None] * np.r_[1.0, 0.0, 0.0]
        y = y + noise * rng.standard_normal((t, 3)) + np.r_[2.0, -1.0, 0.5]
        prosody.append(z), poses.append(y), labels.append(np.zeros(t, dtype=np.int64)), emos.append("neutral")
        sides.append(s)
    return prosody, poses, labels, emos, np.array(sides)


@pytest.fixture(scope="module")
def data():
    return make_data(np.random.default_rng(5))


@pytest.fixture(scope="module")
def fitted(data):
    prosody, poses, labels, emos, _ = data
    return PoseRegression(half_width=W, lam_global=1.0, min_frames=10**9, lateral_side=True).fit(
        prosody, poses, labels, emos, n_clusters=1
    )


def _sides_up_to_orientation(found, true):
    """The fitted sides equal the true ones up to one global sign (the orientation of b is arbitrary)."""
    return np.array_equal(found, true) or np.array_equal(found, -true)


def test_the_sides_of_simulated_sentences_are_recovered(data, fitted):
    *_, true = data
    n = true.shape[0]
    for d in (1, 2):
        plus, minus = fitted.side_counts_[0, d]
        assert plus + minus == n
        assert plus in (np.sum(true[:, d] > 0), np.sum(true[:, d] < 0))
    assert fitted.side_counts_[0, 0].tolist() == [n, 0]
    assert not fitted.side_coef_[0, 0].any()


def test_the_map_is_scikit_learns_ridge_given_the_sides(data):
    """At the fixed point, (a, b, c) is Ridge on [x, s x] with the fitted sides, and each side is the better one."""
    prosody, poses, _, _, _ = data
    Xs = [stack_window(z, W) for z in prosody]
    for d in (1, 2):
        ys = [y[:, d] for y in poses]
        start = [np.dot(y[:, 0] - y[:, 0].mean(), y[:, d] - y[:, d].mean()) for y in poses]
        a, b, c, signs, _, n_iter = fit_lateral_side(Xs, ys, start, 1.0, n_features=F, max_iter=50)
        assert n_iter < 50
        Z = np.concatenate([np.hstack([x, s * x]) for x, s in zip(Xs, signs)])
        ref = Ridge(alpha=1.0).fit(Z, np.concatenate(ys))
        D = Xs[0].shape[1]
        np.testing.assert_allclose(a, ref.coef_[:D], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(b, ref.coef_[D:], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(c, ref.intercept_, rtol=1e-7, atol=1e-9)
        for x, y, s in zip(Xs, ys, signs):  # no sentence would fit better on the other side
            err = lambda side: np.sum((y - x @ a - c - side * (x @ b)) ** 2)
            assert err(s) <= err(-s)
        # the true map is found, to the noise's precision (its orientation is arbitrary)
        sign = np.sign(np.dot(b, B_TRUE[d]))
        assert np.max(np.abs(sign * b - B_TRUE[d])) < 0.1 and np.max(np.abs(a - A_TRUE[d])) < 0.1


def test_the_side_fit_never_increases_the_squared_error(data):
    prosody, poses, _, _, _ = data
    Xs = [stack_window(z, W) for z in prosody]
    ys = [y[:, 1] for y in poses]
    rng = np.random.default_rng(0)
    start = rng.choice([-1.0, 1.0], size=len(Xs))
    sse = []
    for it in range(1, 6):
        a, b, c, s, _, _ = fit_lateral_side(Xs, ys, start, 1.0, n_features=F, max_iter=it)
        sse.append(sum(np.sum((y - x @ a - c - si * (x @ b)) ** 2) for x, y, si in zip(Xs, ys, s)) + np.sum(a**2) + np.sum(b**2))
    assert all(later <= earlier * (1 + 1e-12) for earlier, later in zip(sse, sse[1:]))


def test_lookahead_side_maps_are_ridge_on_the_cut_window(data, fitted):
    prosody, poses, _, _, _ = data
    Xs = [stack_window(z, W) for z in prosody]
    for d in (1, 2):
        start = [np.dot(y[:, 0] - y[:, 0].mean(), y[:, d] - y[:, d].mean()) for y in poses]
        *_, signs, _, _ = fit_lateral_side(Xs, [y[:, d] for y in poses], start, 1.0, n_features=F)
        for L in range(W):
            v = (W + L + 1) * F
            Z = np.concatenate([np.hstack([x[:, :v], s * x[:, :v]]) for x, s in zip(Xs, signs)])
            ref = Ridge(alpha=1.0).fit(Z, np.concatenate([y[:, d] for y in poses]))
            for side in (1.0, -1.0):
                coef, intercept = fitted.lookahead_map("neutral", L, side=(side, side))
                np.testing.assert_allclose(coef[d, :v], ref.coef_[:v] + side * ref.coef_[v:], rtol=1e-7, atol=1e-9)
                assert not coef[d, v:].any()
                np.testing.assert_allclose(intercept[d], ref.intercept_, rtol=1e-7, atol=1e-9)


def test_predict_adds_the_side_term(data, fitted):
    z = data[0][0]
    x = stack_window(z, W)
    for side in [(1, 1), (-1, 1), (1, -1), (-1, -1)]:
        s = np.r_[1.0, side]
        want = x @ fitted.coef_[0].T + s * (x @ fitted.side_coef_[0].T) + fitted.cluster_intercept_[0, 0]
        np.testing.assert_allclose(fitted.predict(z, "neutral", side=side)[:, 0], want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(fitted.predict(z, "neutral"), fitted.predict(z, "neutral", side=(1, 1, 1)))
    for bad in [(1, 0), (1, 1, 1, 1), (-1, 1, 1), (2, 1)]:
        with pytest.raises(InputError, match="side"):
            fitted.predict(z, "neutral", side=bad)


def test_side_probability_is_the_beta_posterior_mean(fitted):
    c = fitted.side_counts_[0]
    p = fitted.side_probability("neutral")
    assert p[0] == 1.0
    np.testing.assert_allclose(p[1:], (1.0 + c[1:, 0]) / (2.0 + c[1:].sum(axis=1)))
    off = PoseRegression(half_width=W, lam_global=1.0, min_frames=10**9)
    prosody, poses, labels, emos, _ = make_data(np.random.default_rng(1), n_sentences=4)
    off.fit(prosody, poses, labels, emos, n_clusters=1)
    assert off.side_probability("neutral").tolist() == [1.0, 1.0, 1.0]
    assert not off.side_coef_.any()


@pytest.mark.reproducibility
def test_side_arrays_round_trip_without_pickle(data, fitted):
    buf = io.BytesIO()
    np.savez(buf, **fitted.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        back = PoseRegression.from_arrays({k: f[k] for k in f.files})
    assert back.lateral_side and np.array_equal(back.side_counts_, fitted.side_counts_)
    z = data[0][2]
    for side in [(1, 1), (-1, 1)]:
        assert back.predict(z, "neutral", side=side).tobytes() == fitted.predict(z, "neutral", side=side).tobytes()
    assert np.array_equal(back.lookahead_map("neutral", 0, side=(-1, -1))[0], fitted.lookahead_map("neutral", 0, side=(-1, -1))[0])


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda a: a.pop("side_coef"), "side_coef"),
        (lambda a: a.pop("lookahead_side_coef"), "lookahead_side_coef"),
        (lambda a: a.update(side_counts=-a["side_counts"]), "side_counts"),
        (lambda a: a.update(lateral_side=np.array(2)), "lateral_side"),
        (lambda a: a.update(side_coef=np.ones_like(a["side_coef"])), "zero for pitch"),
    ],
)
def test_bad_side_arrays_are_refused(fitted, edit, match):
    arrays = fitted.to_arrays()
    edit(arrays)
    with pytest.raises(FileFormatError, match=match):
        PoseRegression.from_arrays(arrays)


def test_bad_lateral_side_setting(data):
    prosody, poses, labels, emos, _ = data
    with pytest.raises(InputError, match="lateral_side"):
        PoseRegression(lateral_side="yes").fit(prosody, poses, labels, emos, n_clusters=1)
    with pytest.raises(InputError, match="max_side_iter"):
        PoseRegression(lateral_side=True, max_side_iter=0).fit(prosody, poses, labels, emos, n_clusters=1)


# ----------------------------------------------------------------------------
# the synthesizer with lateral_side=True
# ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def side_model(demo_split):
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    train = demo_split[1].select(emotion=["neutral", "anger"])
    return HeadMotionSynthesizer(8, lateral_side=True, max_iter=20, rng=0).fit(train)


def test_synthesize_draws_the_side_and_takes_the_given_one(side_model, demo_split):
    u = next(x for x in demo_split[2] if x.emotion == "anger")
    kw = dict(alpha=0.0, speaker=u.speaker)
    plus = side_model.synthesize(u.prosody, "anger", side=(1, 1), **kw).trajectory.mean_path
    flip = side_model.synthesize(u.prosody, "anger", side=(-1, 1), **kw).trajectory.mean_path
    np.testing.assert_array_equal(plus[:, [0, 2]], flip[:, [0, 2]])  # the yaw side moves yaw only
    assert np.abs(plus[:, 1] - flip[:, 1]).max() > 0.1
    # None draws it from the rng: same seed, same side; the drawn side is one of the four
    a = side_model.synthesize(u.prosody, "anger", rng=3, **kw).angles
    assert a.tobytes() == side_model.synthesize(u.prosody, "anger", rng=3, **kw).angles.tobytes()
    side = side_model.draw_side("anger", rng=3)
    assert side[0] == 1.0 and set(side[1:]) <= {-1.0, 1.0}
    assert a.tobytes() == side_model.synthesize(u.prosody, "anger", side=side[1:], **kw).angles.tobytes()


def test_posterior_takes_draw_their_sides(side_model, demo_split):
    """The share of posterior takes on side +1 is the side probability, within 4 binomial SEs."""
    u = next(x for x in demo_split[2] if x.emotion == "neutral")
    n = 400
    kw = dict(rng=1, mode="posterior", alpha=0.0, speaker=u.speaker)
    takes = side_model.sample(u.prosody, "neutral", n, **kw)
    assert takes.sources["side"] and takes.sides.shape == (n, 3)
    assert np.all(takes.sides[:, 0] == 1.0) and set(np.unique(takes.sides)) <= {-1.0, 1.0}
    p = side_model.pose_regression_.side_probability("neutral")
    for d in (1, 2):
        share = np.mean(takes.sides[:, d] > 0)
        assert abs(share - p[d]) < 4 * np.sqrt(p[d] * (1 - p[d]) / n)
    assert side_model.sample(u.prosody, "neutral", n, **kw).angles.tobytes() == takes.angles.tobytes()
    # MAP takes share synthesize()'s side and base: at alpha 0 they are identical
    same = side_model.sample(u.prosody, "neutral", 5, rng=2, mode="map", alpha=0.0, speaker=u.speaker)
    assert not same.sources["side"] and np.all(same.sides == same.sides[0])
    assert np.ptp(same.angles, axis=0).max() == 0.0
    one = side_model.synthesize(u.prosody, "neutral", rng=2, alpha=0.0, speaker=u.speaker)
    np.testing.assert_allclose(same.angles[0], one.angles, rtol=0, atol=1e-9)


def test_lateral_models_save_and_load_bit_identical(side_model, demo_split, tmp_path):
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    side_model.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    assert back.lateral_side is True and back.pose_regression_.lateral_side
    u = next(x for x in demo_split[2] if x.emotion == "neutral")
    for side in [(1, 1), (-1, -1)]:
        a = side_model.synthesize(u.prosody, "neutral", rng=0, side=side, speaker=u.speaker).angles
        assert a.tobytes() == back.synthesize(u.prosody, "neutral", rng=0, side=side, speaker=u.speaker).angles.tobytes()


def test_the_default_model_has_no_side(demo_model):
    assert not demo_model.pose_regression_.lateral_side and demo_model.draw_side("neutral", rng=0) is None


def test_the_live_stream_draws_the_side_as_synthesize_does(side_model, demo_split):
    """Same seed, same side (drawn before any noise); side= fixes it; a new utterance draws again."""
    from bayeshead.live import HeadMotionStream

    for seed in range(4):
        s = HeadMotionStream(side_model, "anger", rng=seed)
        assert np.array_equal(s.side, side_model.draw_side("anger", np.random.default_rng(seed)))
    s = HeadMotionStream(side_model, "anger", rng=0, side=(-1, 1))
    assert s.side.tolist() == [1.0, -1.0, 1.0]
    s.reset()
    assert s.side.tolist() == [1.0, -1.0, 1.0]
    draws = []
    s = HeadMotionStream(side_model, "anger", rng=1)
    for _ in range(40):
        draws.append(s.side.copy())
        s.reset()
    assert len({tuple(d) for d in draws}) > 1  # each utterance draws its own
    with pytest.raises(InputError, match="side"):
        HeadMotionStream(side_model, "anger", side=(0, 1))


def test_the_live_decoder_uses_the_side(side_model, demo_split):
    """With a lag covering the utterance, the stream's base pose is the offline one of the same side."""
    from bayeshead.live._decoder import FixedLagDecoder

    u = next(x for x in demo_split[2] if x.emotion == "anger")
    z = side_model.normalize_prosody(u.prosody, speaker=u.speaker)[:80]
    em = side_model.hmms_.emission_log_likelihood(z, "anger")
    zr = side_model._regression_input(z)
    w = side_model.pose_regression_.half_width
    for side in ((1, 1), (-1, 1), (1, -1)):
        sd = np.array([1.0, *side])
        dec = FixedLagDecoder(side_model, "anger", z.shape[0], "map", np.random.default_rng(0), 0, side=sd)
        for row in em:
            dec.feed(row)
        poses = []
        while dec.ready(True):
            poses.append(dec.step(lambda t, hi: zr[np.clip(np.arange(t - w, t + w + 1), 0, hi)])[0])
        base = side_model._base(z, "anger", 2 * z.shape[0], side=sd)
        np.testing.assert_allclose(np.array(poses), base.poses[::2], atol=1e-9)
