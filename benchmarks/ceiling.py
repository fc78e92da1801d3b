"""How far the synthetic corpus lets a speech-driven predictor go: the generator's own speech-driven motion.

usage::

    python benchmarks/ceiling.py                 # the shipped corpus (seed 2007), ~15 s
    python benchmarks/ceiling.py --seed 99       # the corpus of `bayeshead corpus synth --seed 99`

A measurement of the corpus, not of bayeshead. Each held-out sentence (the
split of ``bayeshead fit``: 0.25 of the sentences, seed 0) is rendered again
by :func:`bayeshead.synthetic.generator.render` with the same random streams
(the recording is checked to be bit-identical to the corpus), but with the
parts the speech cannot tell switched off: prosody-independent gestures,
drift, the per-nod size jitter and the measurement noise. What remains is the
motion the generator derives from the speech events (accents, loudness,
phrase targets), the best a predictor could know. Its first canonical
correlation with the recording is a ceiling for the ``cca`` metric of
``bayeshead evaluate``; ablations show where the predictable part lies:

- ``no_accent_lean``: without the yaw and roll of the accents (the side the
  head leans to at every accent, one per sentence);
- ``no_phrase``: without the phrase targets (held per phrase, sides
  alternating between phrases from a random first side);
- ``no_loudness``: without the loudness drive;
- ``pitch_only``: the ceiling's pitch angle alone (a 3 x 1 CCA).

``other_recording`` is the mean CCA of the recording with the other held-out
recordings of the emotion, both cut to the shorter (as ``evaluate`` scores it).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys

import numpy as np

VARIANTS = ("ceiling", "no_accent_lean", "no_phrase", "no_loudness", "pitch_only")


@contextlib.contextmanager
def _no_measurement_noise():
    from bayeshead.synthetic import generator

    old = generator.NOISE_SD_DEG
    generator.NOISE_SD_DEG = 0.0
    try:
        yield
    finally:
        generator.NOISE_SD_DEG = old


def _renderer(seed: int, n_sentences: int):
    """render(index, emotion, parameters, head_rng=None) with the random streams of generate_corpus (one speaker).

    The motion, or with ``rendition=True`` the whole :class:`Rendition`;
    ``head_rng`` as in :func:`bayeshead.synthetic.render`.

    Spawning advances a generator's spawn counter, so every call grows the tree anew from the seed.
    """
    from bayeshead.synthetic import generator as g

    def render(index: int, emotion: str, parameters, head_rng=None, *, rendition: bool = False):
        sentence_root, speaker_root = g.as_generator(seed).spawn(2)
        speaker = g.draw_speaker(0, rng=speaker_root.spawn(1)[0])
        skel_rng, *children = sentence_root.spawn(n_sentences)[index].spawn(1 + len(g.EMOTIONS))
        skeleton = g.draw_skeleton(g.sentence_id(index), rng=skel_rng)
        process_rng, _ = children[g.EMOTIONS.index(emotion)].spawn(2)
        r = g.render(skeleton, emotion, speaker=speaker, parameters=parameters, rng=process_rng, head_rng=head_rng)
        return r if rendition else r.motion

    return render


def known_parameters(par):
    """``par`` without the parts no speech can tell: gestures, drift and the per-nod size jitter."""
    return dataclasses.replace(par, nod_jitter=0.0, gesture_gain=(0.0, 0.0, 0.0), drift_sd=(0.0, 0.0, 0.0))


def measure(seed: int = 2007, n_sentences: int = 40) -> dict:
    from bayeshead.analysis.cca import first_canonical_correlation as cca
    from bayeshead.synthetic import generate_corpus
    from bayeshead.synthetic.parameters import EMOTION_PARAMETERS

    corpus = generate_corpus(n_sentences=n_sentences, rng=seed)
    _, test = corpus.split(test_fraction=0.25, rng=0)
    render = _renderer(seed, n_sentences)
    out = {}
    for e in corpus.emotions:
        held = [u for u in test if u.emotion == e]
        index = [int(u.sentence.lstrip("s")) for u in held]
        par = EMOTION_PARAMETERS[e]
        for u, i in zip(held, index):  # the same random streams as the corpus
            if not np.array_equal(render(i, e, par), u.motion):
                raise RuntimeError(f"{u.utterance_id}: re-rendered motion differs from the corpus")
        known = known_parameters(par)
        variants = {
            "ceiling": known,
            "no_accent_lean": dataclasses.replace(known, accent_gain=(par.accent_gain[0], 0.0, 0.0)),
            "no_phrase": dataclasses.replace(known, phrase_gain=(0.0, 0.0, 0.0)),
            "no_loudness": dataclasses.replace(known, energy_gain=(0.0, 0.0, 0.0)),
        }
        scores = {}
        with _no_measurement_noise():
            for name, p in variants.items():
                scores[name] = [cca(u.motion, render(i, e, p)) for u, i in zip(held, index)]
            scores["pitch_only"] = [cca(u.motion, render(i, e, known)[:, :1]) for u, i in zip(held, index)]
        other = []
        for k, u in enumerate(held):
            s = [cca(u.motion[: min(len(u.motion), len(v.motion))], v.motion[: min(len(u.motion), len(v.motion))])
                 for j, v in enumerate(held) if j != k]
            other.append(float(np.mean(s)))
        scores["other_recording"] = other
        d = np.array(scores["ceiling"]) - np.array(other)
        out[e] = {
            "n": len(held),
            **{k: float(np.mean(v)) for k, v in scores.items()},
            "ceiling_minus_other": {"mean": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(d.size))},
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/ceiling.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=2007, help="corpus seed (default 2007, the shipped corpus)")
    p.add_argument("--sentences", type=int, default=40, help="sentences of the corpus (default 40)")
    args = p.parse_args(argv)
    res = measure(args.seed, args.sentences)
    cols = (*VARIANTS, "other_recording")
    print(f"corpus seed {args.seed}, held-out sentences; first canonical correlation with the recording")
    print(f"{'emotion':10s} {'n':>3s} " + " ".join(f"{c:>15s}" for c in cols) + "  ceiling - other (SE)")
    for e, r in res.items():
        d = r["ceiling_minus_other"]
        print(f"{e:10s} {r['n']:3d} " + " ".join(f"{r[c]:15.3f}" for c in cols) + f"  {d['mean']:+.3f} ({d['se']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
