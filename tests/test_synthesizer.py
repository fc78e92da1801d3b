"""The end-to-end synthesizer: fit, decode, synthesize, save/load, evaluate."""
import json

import numpy as np
import pytest
from scipy.special import logsumexp

from bayeshead import BayesheadError, FileFormatError, InputError
from bayeshead.demo import load_demo_corpus
from bayeshead.evaluation.evaluate import evaluate, kldr_per_cluster
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer


@pytest.fixture(scope="module")
def corpus():
    return load_demo_corpus()[0]


@pytest.fixture(scope="module")
def fitted(corpus):
    train, _ = corpus.split(test_fraction=0.25, rng=0)
    return HeadMotionSynthesizer(rng=0).fit(train)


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


def test_decoding_stays_on_the_emotions_support(fitted, corpus):
    for e in fitted.emotions_:
        keep = fitted.support(e)
        for u in corpus.select(emotion=e)[:5]:
            assert np.all(keep[fitted.decode(u.prosody, e).clusters])


@pytest.mark.reproducibility
def test_save_load_bit_identical(fitted, corpus, tmp_path):
    fitted.save(tmp_path / "m")
    back = HeadMotionSynthesizer.load(tmp_path / "m")
    u = corpus[-1]
    a = fitted.synthesize(u.prosody, u.emotion, rng=7).angles
    b = back.synthesize(u.prosody, u.emotion, rng=7).angles
    assert a.tobytes() == b.tobytes()
    with pytest.raises(InputError, match="not empty"):
        fitted.save(tmp_path / "m")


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
])
def test_hand_edited_settings_are_refused_on_load(fitted, key, value, match):
    meta, arrays = fitted.to_arrays()
    meta = json.loads(json.dumps(meta))
    meta["settings"][key] = value
    with pytest.raises(FileFormatError, match=match):
        HeadMotionSynthesizer.from_arrays(meta, arrays)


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


def test_input_shorter_than_one_keypoint_interval(fitted, corpus):
    u = corpus[0]
    out = fitted.synthesize(u.prosody[:4], u.emotion, n_frames=7, rng=0)  # 7 frames < 20-frame key step
    assert out.angles.shape == (7, 3) and np.all(np.isfinite(out.angles))


def test_decoder_recovers_paths_simulated_from_the_model(fitted, rng):
    """Simulate cluster paths and prosody from a fitted emotion's composite HMM; Viterbi recovers them.

    Chance level is the frequency of the most common cluster; with N simulated
    frames the accuracy's standard error is at most 0.5/sqrt(N_eff), N_eff
    conservatively the number of segments (frames within a segment are
    dependent). We require accuracy > chance + 5 SE.
    """
    e = "happiness"
    comp = fitted.composite(e)
    log_start, log_trans = comp.dense()
    h = fitted.hmms_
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
