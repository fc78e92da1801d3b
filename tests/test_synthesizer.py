"""The end-to-end synthesizer: fit, decode, synthesize, save/load, evaluate."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.special import logsumexp

from bayeshead import BayesheadError, FileFormatError, InputError
from bayeshead.evaluation.evaluate import evaluate, kldr_per_cluster
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer, model_summary


@pytest.fixture(scope="module")
def corpus(demo_split):
    return demo_split[0]


@pytest.fixture(scope="module")
def fitted(demo_model):
    """The default method ("regression") on the training split of the shipped corpus."""
    return demo_model


@pytest.fixture(scope="module")
def paper(demo_paper_model):
    """method="paper" on the same split."""
    return demo_paper_model


def test_unfitted_model_is_a_clear_error():
    with pytest.raises(BayesheadError, match="not fitted"):
        HeadMotionSynthesizer().decode(np.zeros((10, 6)), "neutral")


def test_synthesis_shapes_and_determinism(fitted, corpus):
    u = corpus["s005_anger"] if "s005_anger" in corpus else corpus[0]
    a = fitted.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=3)
    b = fitted.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=3)
    c = fitted.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=4)
    assert a.angles.shape == u.motion.shape
    assert np.array_equal(a.angles, b.angles)
    assert not np.array_equal(a.angles, c.angles)
    # alpha = 0 removes the randomness entirely
    z1 = fitted.synthesize(u.prosody, u.emotion, alpha=0.0, rng=1).angles
    z2 = fitted.synthesize(u.prosody, u.emotion, alpha=0.0, rng=2).angles
    assert np.array_equal(z1, z2)


@pytest.mark.parametrize("which", ["fitted", "paper"])
def test_engines_agree(which, corpus, request):
    """engine="numpy" and "numba" (decoder and SQUAD loops): the same MAP path and sampled paths, the same
    angles to rounding (the arithmetic differs in order only: well below 1e-9 degrees on 10-degree motion)."""
    from bayeshead.models.composite import HAVE_NUMBA

    if not HAVE_NUMBA:
        pytest.skip("numba is not installed")
    model = request.getfixturevalue(which)
    for u in list(corpus)[:8]:
        a = model.synthesize(u.prosody, u.emotion, rng=1, engine="numpy")
        b = model.synthesize(u.prosody, u.emotion, rng=1, engine="numba")
        assert np.array_equal(a.clusters, b.clusters)
        np.testing.assert_allclose(a.angles, b.angles, rtol=0, atol=1e-9)
        ta = model.sample(u.prosody, u.emotion, 3, rng=2, engine="numpy")
        tb = model.sample(u.prosody, u.emotion, 3, rng=2, engine="numba")
        assert np.array_equal(ta.clusters_60, tb.clusters_60)
        np.testing.assert_allclose(ta.angles, tb.angles, rtol=0, atol=1e-9)
    with pytest.raises(InputError, match="engine"):
        model.synthesize(u.prosody, u.emotion, engine="cuda")


def test_decoding_stays_on_the_emotions_support(fitted, corpus):
    for e in fitted.emotions_:
        keep = fitted.support(e)
        for u in corpus.select(emotion=e)[:5]:
            assert np.all(keep[fitted.decode(u.prosody, e).clusters])


@pytest.mark.reproducibility
@pytest.mark.parametrize("which", ["fitted", "paper"])
def test_save_load_bit_identical(which, corpus, tmp_path, request):
    model = request.getfixturevalue(which)
    model.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    assert back.method == model.method and back.key_step_ == model.key_step_ and back.insertion_ == model.insertion_
    for u in (corpus[-1], corpus[3]):
        a = model.synthesize(u.prosody, u.emotion, rng=7)
        b = back.synthesize(u.prosody, u.emotion, rng=7)
        assert a.angles.tobytes() == b.angles.tobytes() and a.trajectory.mean_path.tobytes() == b.trajectory.mean_path.tobytes()
        a, b = (m.sample(u.prosody, u.emotion, 3, rng=8) for m in (model, back))
        assert a.angles.tobytes() == b.angles.tobytes()
    with pytest.raises(InputError, match="not empty"):
        model.save(tmp_path / "m")


def test_emotion_statistics_are_the_training_utterances_and_survive_saving(fitted, demo_split, tmp_path):
    """emotion_stats_: mean and sd (ddof 0) of every raw prosody frame of the emotion's training utterances,
    stored with the model; a folder without them (written before) loads with none, and refuses bad shapes."""
    for e in fitted.emotions_:
        x = np.concatenate([u.prosody for u in demo_split[1] if u.emotion == e])
        st = fitted.emotion_stats_[e]
        np.testing.assert_allclose(st.mean, x.mean(axis=0), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(st.std, x.std(axis=0), rtol=1e-12, atol=1e-9)
        assert st.n_frames == x.shape[0]
    fitted.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    for e in fitted.emotions_:
        a, b = fitted.emotion_stats_[e], back.emotion_stats_[e]
        assert a.mean.tobytes() == b.mean.tobytes() and a.std.tobytes() == b.std.tobytes() and a.n_frames == b.n_frames
    meta, arrays = fitted.to_arrays()
    older = {k: v for k, v in arrays.items() if not k.startswith("emotion_")}
    assert HeadMotionSynthesizer.from_arrays(meta, older).emotion_stats_ == {}
    with pytest.raises(FileFormatError, match="emotion statistics have shapes"):
        HeadMotionSynthesizer.from_arrays(meta, {**arrays, "emotion_mean": arrays["emotion_mean"][:1]})


def test_training_utterances_are_checked_against_the_fit(fitted, demo_split, tmp_path):
    """train_summary_: one row per training utterance (frames, mean F0, energy, pitch angle), stored with the
    model. evaluate and the calibration refuse a corpus whose training ids hold other utterances (another
    seed's synthetic corpus has the same ids), accept the fit's corpus and held_out_only=False; a folder
    written before the summary checks nothing; a bad summary is refused on load."""
    from bayeshead.bayes.simulator import emotion_sentences
    from bayeshead.synthetic import generate_corpus

    corpus, train, _ = demo_split
    assert fitted.train_summary_.shape == (len(fitted.train_ids_), 4)
    u = train[0]
    np.testing.assert_array_equal(
        fitted.train_summary_[0], [u.prosody.shape[0], u.prosody[:, 0].mean(), u.prosody[:, 1].mean(), u.motion[:, 0].mean()]
    )
    fitted.check_training_utterances(corpus)  # the fit's own corpus passes
    other = generate_corpus(n_sentences=40, rng=5)
    assert set(fitted.train_ids_) <= set(other.ids)
    with pytest.raises(InputError, match=r"utterance s\d+_\w+ has a training id of the model but is not"):
        evaluate(fitted, other, protocol=False)
    with pytest.raises(InputError, match="not the utterance it was fitted on"):
        emotion_sentences(fitted, other, "anger")
    evaluate(fitted, other.select(sentence=other.sentences[:2]), protocol=False, held_out_only=False)
    # the last bits of a corpus stored on another machine do not count; a changed frame does
    fitted.check_training_utterances([dataclasses.replace(u, prosody=u.prosody * (1 + 1e-12))])
    changed = u.prosody.copy()
    changed[len(changed) // 2, 1] += 10.0
    with pytest.raises(InputError, match=u.utterance_id):
        fitted.check_training_utterances([dataclasses.replace(u, prosody=changed)])
    fitted.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    assert back.train_summary_.tobytes() == fitted.train_summary_.tobytes()
    meta, arrays = fitted.to_arrays()
    older = HeadMotionSynthesizer.from_arrays(meta, {k: v for k, v in arrays.items() if k != "train_summary"})
    assert older.train_summary_ is None
    older.check_training_utterances(other)  # nothing to check against
    with pytest.raises(FileFormatError, match="train_summary has shape"):
        HeadMotionSynthesizer.from_arrays(meta, {**arrays, "train_summary": arrays["train_summary"][:3]})


def test_model_from_another_version_is_refused(fitted, tmp_path):
    fitted.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    meta["format_version"] = 0
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="version 0"):
        HeadMotionSynthesizer.load(tmp_path / "m")


@pytest.mark.parametrize("key, value, match", [
    ("n_states", "x", "settings.n_states is 'x'"),
    ("n_states", 3, "settings.n_states is 3, the HMM arrays have 2"),
    ("alpha", -1.0, "settings.alpha"),
    ("grammar_scale", "big", "settings.grammar_scale"),
    ("method", "bogus", "settings.method: expected one of 'regression', 'paper', got 'bogus'"),
    ("method", "paper", None),  # a regression model relabelled: loads, but is the paper's method on its arrays
    ("key_step", 0, "settings.key_step: expected None"),
    ("insertion", "sometimes", "settings.insertion: expected 'auto'"),
    ("window", 3, "do not describe the pose regression arrays"),
    ("lam_cluster", 1.0, "do not describe the pose regression arrays"),
    ("cluster_shrink", 0.5, "do not describe the pose regression arrays"),
    ("cluster_shrink", 2.0, "settings.cluster_shrink: expected a number in"),
    ("cluster_window", 3, "do not describe the pose regression arrays"),
    ("cluster_window", 16, r"settings.cluster_window: expected None .* or an integer in \[0, window = 15\], got 16"),
    ("prominence", [], "do not describe the pose regression arrays"),
    ("prominence", [0.5, -1.0], "settings.prominence: expected time constants > 0"),
    ("monotone", [], "settings.monotone is empty, but the arrays hold a monotone map"),
    ("monotone", ["yaw"], "do not describe the monotone map's arrays"),
    ("monotone", ["nod"], "settings.monotone: expected 'none', 'all' or distinct angle names"),
])
def test_hand_edited_settings_are_refused_on_load(fitted, key, value, match):
    meta, arrays = fitted.to_arrays()
    meta = json.loads(json.dumps(meta))
    meta["settings"][key] = value
    if match is None:
        assert HeadMotionSynthesizer.from_arrays(meta, arrays).method == value
        return
    with pytest.raises(FileFormatError, match=match):
        HeadMotionSynthesizer.from_arrays(meta, arrays)


def test_a_regression_model_without_its_arrays_or_method_is_refused(fitted):
    meta, arrays = fitted.to_arrays()
    with pytest.raises(FileFormatError, match="pose regression arrays: missing"):
        HeadMotionSynthesizer.from_arrays(meta, {k: v for k, v in arrays.items() if not k.startswith("pose_")})
    meta = json.loads(json.dumps(meta))
    del meta["settings"]["method"]
    with pytest.raises(FileFormatError, match="settings.method is missing"):
        HeadMotionSynthesizer.from_arrays(meta, arrays)


def test_default_cluster_shrink_halves_the_pitch_corrections(fitted):
    """cluster_shrink=None resolves to REGRESSION_CLUSTER_SHRINK, which model.json records as a list; a
    regression folder written before the setting existed (no cluster_shrink in its settings or arrays) was
    fitted without shrinkage and loads as 1; the settings and the arrays must agree."""
    from bayeshead.synthesis.synthesizer import REGRESSION_CLUSTER_SHRINK

    assert fitted.cluster_shrink is None and REGRESSION_CLUSTER_SHRINK == (0.5, 1.0, 1.0)
    assert fitted.pose_regression_.cluster_shrink == REGRESSION_CLUSTER_SHRINK
    meta, arrays = fitted.to_arrays()
    assert meta["settings"]["cluster_shrink"] == [0.5, 1.0, 1.0]
    again = HeadMotionSynthesizer.from_arrays(json.loads(json.dumps(meta)), arrays)
    assert again.cluster_shrink == [0.5, 1.0, 1.0] and again._method_cluster_shrink() == REGRESSION_CLUSTER_SHRINK
    old_meta = json.loads(json.dumps(meta))
    del old_meta["settings"]["cluster_shrink"]
    with pytest.raises(FileFormatError, match="do not describe the pose regression arrays"):
        HeadMotionSynthesizer.from_arrays(old_meta, arrays)  # these arrays were shrunk: not an old folder
    old_arrays = {k: v for k, v in arrays.items() if k != "pose_cluster_shrink"}
    with pytest.raises(FileFormatError, match="do not describe the pose regression arrays"):
        HeadMotionSynthesizer.from_arrays(meta, old_arrays)
    old = HeadMotionSynthesizer.from_arrays(old_meta, old_arrays)
    assert old._method_cluster_shrink() == 1.0 and old.pose_regression_.cluster_shrink == 1.0


def test_default_regression_input_has_prominence_and_the_corrections_see_one_frame(fitted, paper):
    """The regression method's defaults: the pose regression's frames carry the local-prominence features
    (12 columns) and its cluster corrections see the current frame only; model.json records both resolved;
    the paper's method has neither."""
    from bayeshead.features.prominence import DEFAULT_TIME_CONSTANTS
    from bayeshead.synthesis.synthesizer import REGRESSION_CLUSTER_WINDOW

    assert fitted.prominence is None and fitted.cluster_window is None and REGRESSION_CLUSTER_WINDOW == 0
    assert fitted._method_prominence() == DEFAULT_TIME_CONSTANTS
    reg = fitted.pose_regression_
    assert reg.n_features_ == 6 + 2 * len(DEFAULT_TIME_CONSTANTS) and reg._cluster_width() == 0
    assert reg.cluster_columns() == slice(15 * reg.n_features_, 16 * reg.n_features_)
    settings = fitted.to_arrays()[0]["settings"]
    assert settings["prominence"] == list(DEFAULT_TIME_CONSTANTS) and settings["cluster_window"] == 0
    assert paper._method_prominence() == () and not hasattr(paper, "pose_regression_")


def test_a_regression_folder_from_before_prominence_loads_as_fitted(demo_split):
    """A regression folder written before prominence and cluster_window existed (neither in its settings,
    no cluster_half_width array) was fitted on the prosody alone with corrections on the whole window: it
    loads as such and synthesizes bit for bit as the model it was saved from."""
    train = demo_split[1].select(sentence=demo_split[1].sentences[:6], emotion=["neutral", "anger"])
    before = HeadMotionSynthesizer(n_clusters=6, prominence=(), cluster_window=15, rng=0).fit(train)
    meta, arrays = before.to_arrays()
    meta = json.loads(json.dumps(meta))
    del meta["settings"]["prominence"], meta["settings"]["cluster_window"]
    arrays = {k: v for k, v in arrays.items() if k != "pose_cluster_half_width"}
    old = HeadMotionSynthesizer.from_arrays(meta, arrays)
    assert old._method_prominence() == () and old._method_cluster_window() == 15
    assert old.pose_regression_.n_features_ == 6
    u = train[0]
    a = before.synthesize(u.prosody, u.emotion, speaker=u.speaker, rng=2).angles
    assert old.synthesize(u.prosody, u.emotion, speaker=u.speaker, rng=2).angles.tobytes() == a.tobytes()


@pytest.mark.reproducibility
def test_a_model_saved_before_the_methods_loads_as_the_paper_method(paper, corpus, tmp_path):
    """Format version 1: no method, insertion, key step or regression settings, no per-emotion arrays."""
    from bayeshead.models.store import write_model_dir

    meta, arrays = paper.to_arrays()
    for name in ("method", "insertion", "key_step", "window", "lam_global", "lam_cluster", "min_cluster_frames",
                 "cluster_shrink", "cluster_window", "prominence"):
        del meta["settings"][name]
    arrays = {k: v for k, v in arrays.items() if k not in ("insertion", "segment_rate", "decoded_segment_rate")}
    (tmp_path / "old").mkdir()
    write_model_dir(tmp_path / "old", meta, arrays)
    path = tmp_path / "old" / "model.json"
    path.write_text(path.read_text().replace('"format_version": 2', '"format_version": 1'))
    old = HeadMotionSynthesizer.load(tmp_path / "old")
    assert old.method == "paper" and old.key_step_ == 20 and set(old.insertion_.values()) == {0.0}
    assert old.segment_rate_ == {} and "segments/s" not in model_summary(old)
    for u in (corpus[2], corpus[-2]):
        a = old.synthesize(u.prosody, u.emotion, rng=4).angles
        assert a.tobytes() == paper.synthesize(u.prosody, u.emotion, rng=4).angles.tobytes()
    # the same folder with version 2 lacks the method: refused, not guessed
    path.write_text(path.read_text().replace('"format_version": 1', '"format_version": 2'))
    with pytest.raises(FileFormatError, match="settings.method is missing"):
        HeadMotionSynthesizer.load(tmp_path / "old")


@pytest.mark.parametrize("kwargs, match", [
    ({"method": "speech"}, "method: expected one of 'regression', 'paper', got 'speech'"),
    ({"method": None}, "method: expected one of"),
    ({"insertion": "manual"}, "insertion: expected 'auto', None .* got 'manual'"),
    ({"insertion": np.nan}, "insertion: expected .* got nan"),
    ({"insertion": True}, "insertion: expected .* got True"),
    ({"key_step": 0}, r"key_step: expected None \(the method's default\) or an integer >= 1 .* got 0"),
    ({"key_step": 2.5}, "key_step: .* got 2.5"),
    ({"window": -1}, "window: expected an integer >= 0 .* got -1"),
    ({"lam_global": 0.0}, r"lam_global: expected a finite ridge penalty > 0, got 0\.0"),
    ({"lam_cluster": np.inf}, "lam_cluster: expected a finite ridge penalty > 0, got inf"),
    ({"min_cluster_frames": 0}, "min_cluster_frames: expected an integer >= 1 .* got 0"),
    ({"alpha": -0.5}, "alpha"),
])
def test_bad_options_are_rejected_before_any_work(kwargs, match, corpus):
    with pytest.raises(InputError, match=match):
        HeadMotionSynthesizer(**kwargs).fit(corpus)


def test_method_settings_and_model_summary(fitted, paper):
    assert fitted.method == "regression" and fitted.key_step_ == 10 and hasattr(fitted, "pose_regression_")
    assert paper.method == "paper" and paper.key_step_ == 20 and not hasattr(paper, "pose_regression_")
    assert set(paper.insertion_.values()) == {0.0} and all(v > 0 for v in fitted.insertion_.values())
    assert "method='regression'" in repr(fitted) and "insertion +" in model_summary(fitted)
    syn = fitted.synthesize(np.zeros((100, 6)) + np.arange(6), "neutral", rng=0)
    np.testing.assert_array_equal(syn.trajectory.key_frames[:3], [0, 10, 20])


def test_insertion_gives_the_recordings_segment_rate_on_the_training_sentences(fitted, paper):
    """The bisection's target: the mean Viterbi segments per second on the training sentences equal the
    recordings' codebook rate within 2 % (a rate changes in steps of one segment of one sentence, about
    0.3 % of the mean). The paper's decoder, without the insertion term, has far fewer segments."""
    for e in fitted.emotions_:
        assert fitted.decoded_segment_rate_[e] == pytest.approx(fitted.segment_rate_[e], rel=0.02)
        assert paper.segment_rate_[e] == fitted.segment_rate_[e]  # same codebook, same training sentences
        assert paper.decoded_segment_rate_[e] < 0.75 * paper.segment_rate_[e]


def test_the_base_pose_is_the_posterior_weighted_regression(fitted, corpus):
    """method="regression": Y (60 Hz) = g(sum_k gamma_tk E[y | x_t, k]), x_t the window of the prosody and its
    prominence features and g the monotone map of the pitch (yaw and roll unmapped), held over each pair of
    120 Hz frames; alpha = 0 gives the SQUAD of Y's key frames; the noise is coloured by the Viterbi path."""
    from bayeshead.features.prominence import DEFAULT_TIME_CONSTANTS, with_prominence
    from bayeshead.synthesis.squad import _squad_euler

    u = corpus[7]
    syn = fitted.synthesize(u.prosody, u.emotion, speaker=u.speaker, alpha=0.0, rng=0)
    z = fitted.normalize_prosody(u.prosody, speaker=u.speaker)
    comp = fitted.composite(u.emotion)
    gamma = comp.forward_backward(fitted.hmms_.emission_log_likelihood(z, u.emotion)).cluster_posteriors
    per = fitted.pose_regression_.predict(with_prominence(z, DEFAULT_TIME_CONSTANTS), u.emotion)
    y60 = np.sum(gamma[:, :, None] * per, axis=1)
    (d, kx, ky), = fitted.pose_map_.knots(u.emotion)
    assert d == 0 and not np.allclose(np.interp(y60[:, 0], kx, ky), y60[:, 0], atol=0.05)  # the map is not the identity
    y60[:, 0] = np.interp(y60[:, 0], kx, ky)
    np.testing.assert_allclose(syn.trajectory.mean_path[::2], y60, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(syn.trajectory.mean_path[1::2], syn.trajectory.mean_path[::2])
    kf = syn.trajectory.key_frames
    np.testing.assert_allclose(
        syn.angles, _squad_euler(syn.trajectory.mean_path[kf], kf, syn.angles.shape[0], time_weighted=True), atol=1e-12
    )
    np.testing.assert_array_equal(syn.clusters_60, fitted.decode(u.prosody, u.emotion, speaker=u.speaker).clusters)
    base = fitted.base_trajectory(u.prosody, u.emotion, speaker=u.speaker)
    assert base.poses.tobytes() == syn.trajectory.mean_path.tobytes()


def _fit_length(prosody, n):
    """Cut or tile (from the start) a prosody track to n frames (as the evaluation does)."""
    return np.concatenate([prosody] * -(-n // prosody.shape[0]))[:n]


def test_the_default_follows_the_speech_by_a_margin(fitted, paper, corpus):
    """Held-out sentences of the shipped corpus: CCA(recorded, synthesized) of the default method
    against the same model driven by the next held-out sentence of the emotion (mismatched prosody),
    paired per sentence. Pooled, the mean paired difference must exceed 0.1 and 3 standard errors;
    per emotion, 3 standard errors (one-sided, each about 0.1 % false alarm). The paper's method on
    the same sentences and noise streams is lower than the default by more than 3 SE (measured:
    +0.18 to +0.32 per emotion for the default, +0.02 to +0.17 for the paper's)."""
    from bayeshead._random import spawn
    from bayeshead.analysis.cca import first_canonical_correlation as cca

    held = [u for u in corpus if u.utterance_id not in set(fitted.train_ids_)]
    streams = spawn(np.random.default_rng(0), 2 * len(held))
    gap, better = {}, []
    for j, u in enumerate(held):
        peers = [v for v in held if v.emotion == u.emotion]
        other = peers[(peers.index(u) + 1) % len(peers)]
        n = u.motion.shape[0]
        mism_prosody = _fit_length(other.prosody, u.prosody.shape[0])
        own = fitted.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=n, rng=streams[2 * j])
        mism = fitted.synthesize(mism_prosody, u.emotion, speaker=other.speaker, n_frames=n, rng=streams[2 * j + 1])
        old = paper.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=n, rng=streams[2 * j])
        c = cca(u.motion, own.angles)
        gap.setdefault(u.emotion, []).append(c - cca(u.motion, mism.angles))
        better.append(c - cca(u.motion, old.angles))

    def mean_se(d):
        d = np.asarray(d)
        return d.mean(), d.std(ddof=1) / np.sqrt(d.size)

    pooled, se = mean_se(np.concatenate(list(gap.values())))
    assert pooled > max(0.1, 3 * se), (pooled, se)
    for e, d in gap.items():
        m, s = mean_se(d)
        assert m > 3 * s, (e, m, s)
    m, s = mean_se(better)
    assert m > 3 * s, (m, s)


@pytest.mark.reproducibility
def test_the_paper_method_is_unchanged(paper, demo_split):
    """Against outputs of the code before the methods existed (tests/regression/paper_reference.npz,
    made by make_paper_reference.py; bit-identical on the machine that made it). The tolerance allows
    another machine's last-bit differences (float32 HMM parameters, BLAS), not a change of the method."""
    ref = np.load(Path(__file__).parent / "regression" / "paper_reference.npz", allow_pickle=False)
    _, _, test = demo_split
    for j in ref["sentences"]:
        u = test[int(j)]
        syn = paper.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=3)
        np.testing.assert_array_equal(syn.clusters_60, ref[f"clusters_{j}"])
        np.testing.assert_allclose(syn.angles, ref[f"angles_{j}"], rtol=0, atol=1e-6)
        takes = paper.sample(u.prosody, u.emotion, 3, rng=5, speaker=u.speaker)
        np.testing.assert_array_equal(takes.clusters_60, ref[f"takes_clusters_{j}"])
        np.testing.assert_allclose(takes.angles, ref[f"takes_{j}"], rtol=0, atol=1e-6)


def test_bad_inputs(fitted, corpus, tmp_path):
    u = corpus[0]
    fewer = HeadMotionSynthesizer.from_arrays(*fitted.to_arrays())
    object.__setattr__(fewer, "emotions_", ("neutral",))
    with pytest.raises(InputError, match="no 'anger' models"):
        fewer.synthesize(u.prosody, "anger")
    with pytest.raises(InputError, match="unknown emotion"):
        fitted.synthesize(u.prosody, "bored")
    with pytest.raises(InputError, match="alpha"):
        fitted.synthesize(u.prosody, u.emotion, alpha=-1)
    with pytest.raises(InputError, match="prosody"):
        fitted.synthesize(np.full((10, 6), np.nan), u.emotion)
    from scipy.io import wavfile

    wavfile.write(tmp_path / "silence.wav", 16000, np.zeros(16000, dtype=np.int16))
    with pytest.raises(InputError, match="silence.wav"):
        fitted.synthesize_wav(tmp_path / "silence.wav", "neutral")


def test_input_shorter_than_one_keypoint_interval(fitted, paper, corpus):
    u = corpus[0]
    for model in (fitted, paper):  # 7 frames < the 10- and 20-frame key steps
        out = model.synthesize(u.prosody[:4], u.emotion, n_frames=7, rng=0)
        assert out.angles.shape == (7, 3) and np.all(np.isfinite(out.angles))


def test_decoder_recovers_paths_simulated_from_the_model(paper, rng):
    """Simulate cluster paths and prosody from a fitted emotion's composite HMM; Viterbi recovers them.

    The paper's decoder (no insertion term), so that the dense chain simulated from is the model.

    Chance level is the frequency of the most common cluster; with N simulated
    frames the accuracy's standard error is at most 0.5/sqrt(N_eff), N_eff
    conservatively the number of segments (frames within a segment are
    dependent). We require accuracy > chance + 5 SE.
    """
    e = "happiness"
    comp = paper.composite(e)
    log_start, log_trans = comp.dense()
    h = paper.hmms_
    i = h.emotion_index(e)
    k_n, s_n, m_n = h.weights_.shape[1:]
    truth, correct, n_seg = [], 0, 0
    for _ in range(20):
        t_len = 180
        states = np.empty(t_len, int)
        states[0] = rng.choice(log_start.size, p=np.exp(log_start - logsumexp(log_start)))
        for t in range(1, t_len):
            p = np.exp(log_trans[states[t - 1]])
            states[t] = rng.choice(p.size, p=p / p.sum())
        x = np.empty((t_len, 6))
        for t, st in enumerate(states):
            k, s = divmod(st, s_n)
            m = rng.choice(m_n, p=h.weights_[i, k, s] / h.weights_[i, k, s].sum())
            x[t] = rng.multivariate_normal(h.means_[i, k, s, m], h.covariances_[i, k, s, m])
        dec = comp.viterbi(h.emission_log_likelihood(x, e))
        clusters = states // s_n
        correct += np.sum(dec.clusters == clusters)
        truth.append(clusters)
        n_seg += 1 + np.count_nonzero(np.diff(clusters))
    allc = np.concatenate(truth)
    acc = correct / allc.size
    chance = np.bincount(allc).max() / allc.size
    assert acc > chance + 5 * 0.5 / np.sqrt(n_seg), (acc, chance, n_seg)


def test_kldr_zero_for_shared_models_positive_otherwise(fitted):
    emotions, mats = kldr_per_cluster(fitted)
    assert mats.shape == (fitted.n_clusters, len(emotions), len(emotions))
    assert np.all(mats >= 0) and np.all(np.diagonal(mats, axis1=1, axis2=2) == 0)
    fb = fitted.hmms_.fallback_
    for k in range(fitted.n_clusters):
        pooled = [j for j, e in enumerate(emotions) if fb[fitted.hmms_.emotion_index(e), k] != 0]
        own = [j for j, e in enumerate(emotions) if fb[fitted.hmms_.emotion_index(e), k] == 0]
        for a in pooled:  # two emotions sharing the pooled model are at distance 0
            for b in pooled:
                assert mats[k, a, b] == pytest.approx(0.0, abs=1e-9)
        for a in own:
            for b in own:
                if a != b:
                    assert mats[k, a, b] > 0


def test_evaluate_reports_every_emotion(fitted, corpus):
    ev = evaluate(fitted, corpus, rng=0)
    d = ev.to_json_dict()
    assert set(d["emotions"]) == set(fitted.emotions_)
    for row in d["emotions"].values():
        assert 0 < row["cca_synth_mean"] <= 1 and row["n_sentences"] > 0
    assert set(ev.held_out).isdisjoint(fitted.train_ids_)
    with pytest.raises(InputError, match="no held-out"):
        evaluate(fitted, corpus.select(ids=list(fitted.train_ids_)), rng=0)


def test_held_out_synthesis_follows_the_sentences_prosody(fitted, corpus):
    """Model CCA (original vs synthesized) beats the same model driven by another sentence's prosody.

    Paired over all held-out sentences: the mean paired difference must exceed
    3 standard errors of the paired differences (one-sided, ~0.1 % false alarm).
    The bigram random walk is reported beside it in the closing note.
    """
    ev = evaluate(fitted, corpus, rng=0)
    diffs = np.concatenate([r.cca_synth - r.cca_baseline for r in ev.emotions.values()])
    assert diffs.mean() > 3 * diffs.std(ddof=1) / np.sqrt(diffs.size), (diffs.mean(), diffs.std(ddof=1))
