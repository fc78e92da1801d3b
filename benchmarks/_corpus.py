"""Inputs of the benchmarks: corpora, the HMM training sets, a fitted model, long prosody.

:func:`segment_groups` builds the per-(emotion, cluster) segment sets
exactly as :meth:`bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.fit`
does (LBG codebook over all frames, per-speaker z-normalised prosody,
segments of constant cluster at 60 Hz), so the HMM benchmark times the same
training problem the synthesizer solves.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from bayeshead.data.corpus import PROSODY_RATE, Corpus
from bayeshead.features.normalize import normalize, prosody_stats
from bayeshead.models.segments import group_segments, labels_to_prosody_rate, segment_labels
from bayeshead.models.vq import LBGQuantizer

PAPER_SENTENCES_PER_EMOTION = 160
"""The paper's corpus: 4 emotions x 160 sentences = 640."""


def paper_corpus(n_per_emotion: int, *, seed: int) -> Corpus:
    """A synthetic corpus with ``n_per_emotion`` sentences in each of the 4 emotions (~3 s each)."""
    from bayeshead.synthetic import generate_corpus

    return generate_corpus(n_sentences=int(n_per_emotion), rng=seed)


@dataclasses.dataclass(frozen=True)
class TrainingSet:
    """The HMM training problem of one corpus."""

    groups: dict  # (emotion, cluster) -> list of (L, 6) normalised prosody arrays
    n_clusters: int
    n_segments: int
    n_frames: int
    lbg_seconds: float


def segment_groups(corpus: Corpus, *, n_clusters: int = 16, rng=None) -> TrainingSet:
    """Segment sets of ``corpus`` as :meth:`HeadMotionSynthesizer.fit` builds them."""
    import time

    t0 = time.perf_counter()
    vq = LBGQuantizer(n_clusters, rng=rng).fit(np.concatenate([u.motion for u in corpus]))
    lbg = time.perf_counter() - t0
    stats = {spk: prosody_stats([u.prosody for u in corpus if u.speaker == spk]) for spk in corpus.speakers}
    prosody, segs, emos = [], [], []
    for u in corpus:
        labels60 = labels_to_prosody_rate(vq.predict(u.motion))
        n = min(labels60.shape[0], u.prosody.shape[0])
        prosody.append(normalize(u.prosody[:n], stats[u.speaker]))
        segs.append(segment_labels(labels60[:n]))
        emos.append(u.emotion)
    groups = group_segments(prosody, segs, emos)
    n_seg = sum(len(v) for v in groups.values())
    n_frames = sum(a.shape[0] for v in groups.values() for a in v)
    return TrainingSet(groups, n_clusters, n_seg, n_frames, lbg)


def demo_split(quick: bool, *, seed: int = 0):
    """The shipped demo corpus split like the CLI (``test_fraction=0.25``, seed 0).

    Quick mode keeps 10 sentences per emotion, so the fit takes about a second.
    """
    from bayeshead.demo import load_demo_corpus

    corpus, _ = load_demo_corpus()
    if quick:
        keep = sorted(set(corpus.sentences))[:10]
        corpus = corpus.select(sentence=keep)
    return corpus.split(test_fraction=0.25, rng=seed)


def fit_demo_model(quick: bool, *, seed: int = 0):
    """A fitted :class:`HeadMotionSynthesizer` on the demo training split, and its fit time.

    Quick mode also caps Baum-Welch at 10 iterations (the model only has to exist).
    """
    import time

    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    train, test = demo_split(quick, seed=seed)
    t0 = time.perf_counter()
    model = HeadMotionSynthesizer(rng=seed, **({"max_iter": 10} if quick else {})).fit(train)
    return model, train, test, time.perf_counter() - t0


def long_prosody(corpus: Corpus, seconds: float, *, emotion: str | None = None) -> np.ndarray:
    """``seconds`` of 60 Hz prosody: the corpus utterances' prosody concatenated, cycling if needed."""
    n = int(round(seconds * PROSODY_RATE))
    return np.concatenate(_cycled_prosody(corpus, n, emotion))[:n]


def _cycled_prosody(corpus: Corpus, n_frames: int, emotion: str | None) -> list[np.ndarray]:
    """Prosody arrays of the (emotion's) utterances in order, repeated until ``n_frames`` are covered."""
    utts = [u for u in corpus if emotion is None or u.emotion == emotion]
    parts, total = [], 0
    while total < n_frames:
        parts.append(utts[len(parts) % len(utts)].prosody)
        total += parts[-1].shape[0]
    return parts


def long_wav(corpus: Corpus, seconds: float, path, *, emotion: str | None = None, seed: int = 0) -> float:
    """Write a WAV of ``seconds`` of speech-like audio following concatenated corpus prosody.

    Voicing is estimated per utterance as in
    :func:`bayeshead.synthetic.audio.write_corpus_wavs` for a plain corpus
    (frames within 12 dB of the utterance's 90th energy percentile).
    Returns the duration written, in seconds.
    """
    from scipy.io import wavfile

    from bayeshead._io import atomic_path
    from bayeshead.synthetic import synthesize_waveform

    n = int(round(seconds * PROSODY_RATE))
    parts = _cycled_prosody(corpus, n, emotion)
    f0 = np.concatenate([p[:, 0] for p in parts])[:n]
    energy = np.concatenate([p[:, 1] for p in parts])[:n]
    voiced = np.concatenate([p[:, 1] >= np.percentile(p[:, 1], 90) - 12.0 for p in parts])[:n]
    sr = 16000
    y = synthesize_waveform(f0, energy, voiced, sample_rate=sr, duration=n / PROSODY_RATE, rng=seed)
    pcm = np.round(np.clip(y, -1.0, 1.0) * 32767.0).astype(np.int16)
    with atomic_path(path) as tmp:
        wavfile.write(tmp, sr, pcm)
    return pcm.shape[0] / sr


def shared_demo_model(ctx):
    """The demo model of this run, fitted on first use and kept in ``ctx.cache``."""
    if "demo_model" not in ctx.cache:
        model, train, test, seconds = fit_demo_model(ctx.quick, seed=0)
        ctx.log(f"  demo model fitted on {len(train)} utterances in {seconds:.1f} s")
        ctx.cache["demo_model"] = (model, train, test, seconds)
    return ctx.cache["demo_model"]
