"""The live stream's amplitude compensation (bayeshead.live.compensation) and `bayeshead compensate`."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bayeshead._errors import FileFormatError, InputError
from bayeshead.analysis.statistics import per_sentence_statistics
from bayeshead.cli import main
from bayeshead.features.audio import load_audio
from bayeshead.live import HeadMotionStream, Poses, StreamCompensation, fit_compensation, load_compensation
from bayeshead.live.compensation import model_id_of


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A small regression model (4 clusters) on 24 training sentences, and speech WAVs of 2 of them per emotion."""
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic.audio import write_corpus_wavs

    corpus = load_demo_corpus()[0]
    train, _ = corpus.split(test_fraction=0.25, rng=0)
    ids = [u.utterance_id for e in ("neutral", "anger") for u in list(train.select(emotion=e))[:12]]
    sub = train.select(ids=ids)
    model = HeadMotionSynthesizer(n_clusters=4, max_iter=10, min_cluster_frames=20, rng=0).fit(sub)
    folder = tmp_path_factory.mktemp("wavs")
    two = [u.utterance_id for e in ("neutral", "anger") for u in list(sub.select(emotion=e))[:2]]
    wavs = write_corpus_wavs(sub.select(ids=two), folder, rng=0)
    return model, sub, [(Path(u.audio), u.emotion) for u in wavs]


def _live(model, wav, emotion, sizes=None, **kw):
    a = load_audio(wav)
    s = HeadMotionStream(model, emotion, sample_rate=a.sample_rate, rng=0, **kw)
    x, parts, i, k = a.samples, [], 0, 0
    while i < x.size:
        n = x.size if sizes is None else int(sizes[k % len(sizes)])
        parts.append(s.push(x[i : i + n]))
        i, k = i + n, k + 1
    parts.append(s.flush())
    return s, Poses.concatenate(parts).angles


def test_gains_are_the_geometric_mean_of_the_sd_and_range_ratios(setup):
    """Per emotion and angle, the gain is sqrt(mean sd ratio x mean range ratio), offline over live, both at
    alpha 0; recomputed here with the Table I statistics of bayeshead.analysis (the same definitions)."""
    model, _, items = setup
    comp = fit_compensation(model, items)
    assert comp.model_id == model_id_of(model) and comp.lag == HeadMotionStream(model, "anger").lag
    for e in ("neutral", "anger"):
        off, live = [], []
        for w, ee in items:
            if ee != e:
                continue
            lv = _live(model, w, e, alpha=0.0)[1]
            of = model.synthesize_wav(w, e, alpha=0.0, rng=0).angles
            n = min(len(lv), len(of))
            off.append(of[:n])
            live.append(lv[:n])
        so, sl = per_sentence_statistics(off), per_sentence_statistics(live)
        for d, a in enumerate(("pitch", "yaw", "roll")):
            want = np.sqrt(so[f"std_{a}"].mean() / sl[f"std_{a}"].mean() * so[f"range_{a}"].mean() / sl[f"range_{a}"].mean())
            assert comp.gains[e][d] == pytest.approx(want, rel=1e-12)
        assert comp.n_sentences[e] == 2


def test_the_stream_scales_its_base_pose_about_the_emotions_mean(setup):
    """With a compensation, every base pose handed to the trajectory is c + g (p - c), c the mean of the
    emotion's cluster means, p the uncompensated one (same seed, noise on); gains of 1 change nothing, bit
    for bit; an emotion the compensation lacks is left as it is; the output stays invariant to the blocks."""
    model, _, items = setup
    wav, e = next(i for i in items if i[1] == "anger")
    g = np.array([1.3, 0.8, 1.6])
    mid = model_id_of(model)
    lag = HeadMotionStream(model, e).lag
    comp = StreamCompensation(mid, lag, {"anger": g}, {"anger": 2})

    def base_poses(**kw):
        a = load_audio(wav)
        s = HeadMotionStream(model, e, sample_rate=a.sample_rate, rng=4, alpha=0.7, **kw)
        seen, add_many = [], s.traj.add_many

        def spy_many(poses, clusters, alpha):  # every base pose reaches the trajectory here (add calls it)
            seen.extend(np.array(poses))
            return add_many(poses, clusters, alpha)

        s.traj.add_many = spy_many
        s.push(a.samples)
        s.flush()
        assert len(seen) == s.next_t  # every 60 Hz frame's base pose was seen
        return np.array(seen)

    plain, scaled = base_poses(), base_poses(compensation=comp)
    c = model.means_[model.support(e)].mean(axis=0)
    np.testing.assert_allclose(scaled, c + g * (plain - c), rtol=0, atol=1e-12)
    ones = StreamCompensation(mid, lag, {"anger": np.ones(3)}, {"anger": 2})
    assert _live(model, wav, e, alpha=0.7, compensation=ones)[1].tobytes() == _live(model, wav, e, alpha=0.7)[1].tobytes()
    other = StreamCompensation(mid, lag, {"neutral": g}, {"neutral": 2})
    assert _live(model, wav, e, alpha=0.7, compensation=other)[1].tobytes() == _live(model, wav, e, alpha=0.7)[1].tobytes()
    whole = _live(model, wav, e, alpha=0.7, compensation=comp)[1]
    sizes = np.random.default_rng(2).integers(0, 900, size=300)
    assert _live(model, wav, e, sizes=sizes, alpha=0.7, compensation=comp)[1].tobytes() == whole.tobytes()


def test_compensation_files_round_trip_and_are_checked(setup, tmp_path):
    model, _, _ = setup
    mid, lag = model_id_of(model), HeadMotionStream(model, "anger").lag
    comp = StreamCompensation(mid, lag, {"anger": np.array([1.25, 0.5, 2.0])}, {"anger": 3})
    back = load_compensation(comp.save(tmp_path / "c.json"))
    assert back.model_id == mid and back.lag == lag and back.n_sentences == {"anger": 3}
    assert back.praat_frames == comp.praat_frames == HeadMotionStream(model, "anger").praat_frames
    # a file from before the stream had the option: no stream of today matches it
    legacy = {k: v for k, v in comp.to_json().items() if k != "praat_frames"}
    (tmp_path / "old.json").write_text(json.dumps(legacy))
    old = load_compensation(tmp_path / "old.json")
    assert old.praat_frames is None
    for frames in (1, 2):
        with pytest.raises(InputError, match="earlier version of the stream"):
            HeadMotionStream(model, "anger", praat_frames=frames, compensation=old)
    with pytest.raises(InputError, match="measured with 2 frame"):
        HeadMotionStream(model, "anger", praat_frames=1, compensation=comp)
    one = StreamCompensation(mid, lag, comp.gains, comp.n_sentences, 1)
    assert HeadMotionStream(model, "anger", praat_frames=1, compensation=one).compensation is one
    assert back.gains["anger"].tobytes() == comp.gains["anger"].tobytes()
    with pytest.raises(InputError, match="measured for model"):
        HeadMotionStream(model, "anger", compensation=StreamCompensation("0" * 64, lag, {}, {}))
    with pytest.raises(InputError, match="lookahead of 3 frames"):
        HeadMotionStream(model, "anger", lookahead=0.2, compensation=StreamCompensation(mid, 3, {}, {}))
    with pytest.raises(InputError, match="expected a StreamCompensation"):
        HeadMotionStream(model, "anger", compensation={"anger": [1, 1, 1]})
    good = comp.to_json()
    bad = [
        ("not json", "not a JSON"),
        (json.dumps({**good, "format": "x"}), "not a stream compensation"),
        (json.dumps({**good, "gains": {"anger": [1.0, -1.0, 1.0]}}), "three finite positive"),
        (json.dumps({**good, "gains": {"anger": [1.0, 1.0]}}), "three finite positive"),
        (json.dumps({**good, "gains": {"calm": [1.0, 1.0, 1.0]}, "n_sentences": {"calm": 1}}), "bad stream compensation"),
        (json.dumps({**good, "lookahead_frames": -1}), "lookahead_frames"),
        (json.dumps({**good, "praat_frames": 0}), "praat_frames"),
        (json.dumps({**good, "praat_frames": "2"}), "praat_frames"),
        (json.dumps({k: v for k, v in good.items() if k != "model_id"}), "bad stream compensation"),
    ]
    for text, match in bad:
        (tmp_path / "b.json").write_text(text)
        with pytest.raises(FileFormatError, match=match):
            load_compensation(tmp_path / "b.json")
    with pytest.raises(FileFormatError, match="no such"):
        load_compensation(tmp_path / "missing.json")


def test_fit_compensation_needs_two_sentences_per_emotion(setup):
    model, _, items = setup
    with pytest.raises(InputError, match="at least 2 per emotion"):
        fit_compensation(model, items[:1])
    with pytest.raises(InputError, match="no audio given"):
        fit_compensation(model, [])


def test_cli_compensate_then_live_applies_it_at_its_lookahead(setup, tmp_path, capsys):
    """`bayeshead compensate` renders the training sentences as speech (the corpus has no audio) and stores the
    gains in the model folder; `live` applies them (its output differs from --uncompensated), says so, and at
    another lookahead leaves them out with a note; a second `compensate` needs --force."""
    from bayeshead.data.corpus import save_corpus

    model, sub, items = setup
    folder = tmp_path / "m"
    model.save(folder)
    corpus = tmp_path / "c.nc"
    save_corpus(sub, corpus)
    assert main(["compensate", str(folder), str(corpus), "--sentences", "2"]) == 0
    out = capsys.readouterr()
    assert "anger" in out.out and "stream compensation at a lookahead of" in out.out
    comp = load_compensation(folder / "stream_compensation.json")
    assert set(comp.gains) == {"neutral", "anger"} and comp.n_sentences == {"neutral": 2, "anger": 2}
    assert main(["compensate", str(folder), str(corpus)]) == 1
    assert "use --force" in capsys.readouterr().err
    wav = str(items[-1][0])
    runs = {}
    for extra in ([], ["--uncompensated"]):
        assert main(["live", str(folder), "--emotion", "anger", "--wav", wav, "--alpha", "0", "-o",
                     str(tmp_path / f"o{len(extra)}.csv")] + extra) == 0
        runs[len(extra)] = (tmp_path / f"o{len(extra)}.csv").read_text()
        err = capsys.readouterr().err
        assert ("compensated" in err) == (not extra)
    assert runs[0] != runs[1]
    assert main(["live", str(folder), "--emotion", "anger", "--wav", wav, "--alpha", "0", "--lookahead", "0.3",
                 "-o", str(tmp_path / "o2.csv")]) == 0
    assert "not applied" in capsys.readouterr().err
    assert (tmp_path / "o2.csv").read_text() != runs[0]
    # measured with two frames per Praat run: a stream with one leaves it out, with a note
    assert main(["live", str(folder), "--emotion", "anger", "--wav", wav, "--alpha", "0", "--praat-frames", "1",
                 "-o", str(tmp_path / "o3.csv")]) == 0
    err = capsys.readouterr().err
    assert "measured with 2 frame(s) per Praat run, not with 1: not applied" in err and "compensated" not in err
    assert main(["compensate", str(folder), str(corpus), "--sentences", "2", "--praat-frames", "1", "--force"]) == 0
    assert "1 frame(s) per Praat run" in capsys.readouterr().out
    assert load_compensation(folder / "stream_compensation.json").praat_frames == 1
