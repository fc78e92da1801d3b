"""Sampling several takes per sentence."""
import numpy as np
import pytest

from bayeshead import InputError
from bayeshead.bayes.sampler import sample_takes
from bayeshead.models.composite import upsample_path
from bayeshead.models.pose_regression import upsample_poses
from bayeshead.synthesis.trajectory import synthesize_pose_trajectory


@pytest.fixture(scope="module")
def setup(demo_model, demo_split):
    """The default method ("regression") on the shipped corpus's training split."""
    _, train, test = demo_split
    return demo_model, train, test


@pytest.mark.reproducibility
@pytest.mark.parametrize("method", ["regression", "paper"])
def test_map_single_take_reproduces_synthesize(method, setup, demo_paper_model):
    model, _, test = setup
    model = model if method == "regression" else demo_paper_model
    for u in test[:3]:
        syn = model.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=11)
        takes = sample_takes(model, u.prosody, u.emotion, 1, rng=11, mode="map", n_frames=u.motion.shape[0])
        assert takes.angles.shape == (1,) + u.motion.shape
        assert takes.angles[0].tobytes() == syn.angles.tobytes()


@pytest.mark.parametrize("method", ["regression", "paper"])
def test_a_posterior_take_is_the_base_pose_along_its_sampled_path(method, setup, demo_paper_model):
    """Without noise, take i is the SQUAD of E[pose | prosody, c_t] (regression) or mu_{c_t} (paper) along
    its own FFBS path c, at the model's key-point spacing; and the paths are the composite's draws."""
    model, _, test = setup
    model = model if method == "regression" else demo_paper_model
    u = test[4]
    takes = model.sample(u.prosody, u.emotion, 4, rng=2, alpha=0.0, mode="posterior")
    n = takes.angles.shape[1]
    for angles, c60 in zip(takes.angles, takes.clusters_60):
        y60 = model.cluster_poses(u.prosody, u.emotion, c60)
        if method == "paper":
            np.testing.assert_array_equal(y60, model.means_[c60])
        ref = synthesize_pose_trajectory(upsample_poses(y60, n), upsample_path(c60, n), model.covariances_, alpha=0.0,
                                         step=model.key_step_)
        assert angles.tobytes() == ref.angles.tobytes()
    em = model.emission_log_likelihood(u.prosody, u.emotion)
    comp = model.composite(u.emotion)
    draws = comp.sample(em, 4, rng=np.random.default_rng(2)) // comp.n_sub_states
    np.testing.assert_array_equal(takes.clusters_60, draws)


@pytest.mark.reproducibility
def test_same_seed_same_takes_different_seed_differs(setup):
    model, _, test = setup
    u = test[1]
    a = model.sample(u.prosody, u.emotion, 5, rng=3)
    b = model.sample(u.prosody, u.emotion, 5, rng=3)
    c = model.sample(u.prosody, u.emotion, 5, rng=4)
    assert a.angles.tobytes() == b.angles.tobytes()
    assert np.array_equal(a.clusters_60, b.clusters_60)
    assert not np.array_equal(a.angles, c.angles)


def test_diversity_positive_and_grows_with_temperature(setup):
    """Paired over the 40 held-out sentences; the mean difference must exceed 3 standard errors.

    (With the pitch corrections of the pose regression halved, the clusters a take can visit differ less
    in pitch and the effect is about half what it was: 0.10 deg on the first 24 sentences, 2.8 SE.)"""
    model, _, test = setup
    diffs, divs = [], []
    for j, u in enumerate(test):
        d1 = model.sample(u.prosody, u.emotion, 12, rng=j).diversity()
        d3 = model.sample(u.prosody, u.emotion, 12, rng=j, temperature=4.0).diversity()
        divs.append(d1)
        diffs.append(d3 - d1)
    diffs = np.array(diffs)
    assert min(divs) > 0
    assert diffs.mean() > 3 * diffs.std(ddof=1) / np.sqrt(diffs.size)


def test_each_take_stays_within_the_corpus_spread(setup):
    """Per-take std per angle inside the range of the emotion's per-sentence stds in the corpus."""
    model, train, test = setup
    inside = []
    for e in model.emotions_:
        stds = np.array([u.motion.std(axis=0) for u in train.select(emotion=e)])
        lo, hi = stds.min(axis=0), stds.max(axis=0)
        for j, u in enumerate(test.select(emotion=e)[:5]):
            t = model.sample(u.prosody, e, 8, rng=j)
            s = t.angles.std(axis=1)
            inside.append(np.all((s >= 0.5 * lo) & (s <= 1.5 * hi), axis=1))
    inside = np.concatenate(inside)
    # most takes look like the emotion's corpus (the model is not calibrated here)
    assert inside.mean() > 0.8, inside.mean()


def test_band_and_xarray(setup):
    model, _, test = setup
    u = test[2]
    t = model.sample(u.prosody, u.emotion, 20, rng=0)
    lo, hi = t.band(0.9)
    assert lo.shape == hi.shape == t.angles.shape[1:] and np.all(lo <= hi)
    ds = t.to_xarray()
    assert ds["angles"].dims == ("take", "frame", "angle")
    assert ds.sizes["take"] == 20


@pytest.mark.parametrize(
    "kwargs, match",
    [(dict(n_takes=0), "n_takes"), (dict(mode="best"), "mode"), (dict(temperature=0.0), "temperature"),
     (dict(alpha=-0.1), "alpha"), (dict(gains=[1.0, 0.0, 1.0]), "gains"), (dict(gains=[1.0, 2.0]), "gains"),
     (dict(gains=[1.0, 1.0, 1.0], calibration=object()), "not both")],
)
def test_bad_arguments(setup, kwargs, match):
    model, _, test = setup
    u = test[0]
    args = dict(n_takes=2)
    args.update(kwargs)
    n = args.pop("n_takes")
    with pytest.raises(InputError, match=match):
        sample_takes(model, u.prosody, u.emotion, n, rng=0, **args)


def test_fixed_gains_scale_the_same_takes_about_the_neutral_pose(setup):
    """gains= is apply_amplitude on the unit-gain takes (same seed, same paths and noise): checked
    against the independent implementation, and unit gains reproduce the default bit for bit."""
    from bayeshead.synthesis.trajectory import apply_amplitude

    model, _, test = setup
    u = test[2]
    base = sample_takes(model, u.prosody, u.emotion, 3, rng=5, alpha=0.3)
    same = sample_takes(model, u.prosody, u.emotion, 3, rng=5, alpha=0.3, gains=[1.0, 1.0, 1.0])
    assert same.angles.tobytes() == base.angles.tobytes()
    g = np.array([1.5, 0.5, 0.8])
    scaled = sample_takes(model, u.prosody, u.emotion, 3, rng=5, alpha=0.3, gains=g)
    np.testing.assert_array_equal(scaled.clusters_60, base.clusters_60)
    np.testing.assert_allclose(scaled.angles, apply_amplitude(base.angles, np.repeat(g[None], 3, axis=0)), atol=1e-12)
    np.testing.assert_array_equal(scaled.gains, np.repeat(g[None], 3, axis=0))
