"""Would the synthetic corpus's own generating process pass the speech-following criteria?

usage::

    python benchmarks/oracle.py --model M            # M: `bayeshead fit` (+ `calibrate`) of the shipped corpus
    python benchmarks/oracle.py --seed 99 --model M99 --draws 20 --json oracle99.json
    python benchmarks/oracle.py                       # fits and calibrates the default model first (~2 min)

A measurement of the corpus and of the acceptance criteria, not of
bayeshead. The synthetic corpus knows the distribution its head motion is
drawn from, given the speech. ``bayeshead evaluate`` is run with that
process standing in for the model, so every system and metric is computed
by the same code as for a fitted model:

- *process draw*: for each held-out sentence, another draw of the head
  motion from the generator for the *same* speech
  (:func:`bayeshead.synthetic.render` with ``head_rng``): fresh per-nod
  sizes, gestures, drift, activity factors, posture and measurement noise.
  This is what a perfect stochastic synthesizer would output. Its takes are
  further draws; its *mismatched prosody* output is a draw for the partner
  sentence's speech, cut or tiled to length (as ``evaluate`` cuts or tiles
  the partner's prosody).
- *ceiling*: the generator's speech-driven motion alone (the ``ceiling`` of
  ``benchmarks/ceiling.py``: no gestures, drift, nod jitter or noise), a
  deterministic predictor that knows the speech events exactly.

The random walk, the still head, the ridge reference and the other
recording are the fitted model's, as in its own evaluation (the walk with
the model's calibrated alpha and gains when the folder holds a calibration;
the process's outputs reach the metrics unscaled). Each criterion of
:data:`CRITERIA` is then checked per emotion, and the share of process
draws that meet it is reported beside the model's own result.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

if str(Path(__file__).resolve().parent) not in sys.path:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
from ceiling import _no_measurement_noise, _renderer, known_parameters  # noqa: E402

EMOTIONS = ("neutral", "sadness", "happiness", "anger")

CRITERIA = {
    "margin": "CCA - mismatched prosody > 0.10, by more than 3 paired SE",
    "cca_above_walk": "CCA above the random walk by more than 3 paired SE",
    "cca_above_other": "CCA above another sentence's recording by more than 3 paired SE",
    "cca_vs_ridge": "CCA no more than 0.03 below the ridge reference",
    "bas": "Beat Align Score above the random walk's and the still head's",
    "fd": "Frechet distance of pose below the random walk's",
    "fd_velocity": "Frechet distance of angular velocity below the random walk's",
    "segments_per_second": "segments per second within 15 % of the recordings'",
    "velocity_sd": "velocity sd within 15 % of the recordings'",
}
"""The acceptance criteria of the speech-following synthesis, per emotion (what :func:`criteria` checks)."""


def criteria(emotion: dict) -> dict[str, bool]:
    """Which of :data:`CRITERIA` one emotion's ``evaluate --json`` entry meets (system ``model``).

    Parameters
    ----------
    emotion : dict
        ``emotions.<emotion>`` of :meth:`Evaluation.to_json_dict`, with the
        protocol's ``metrics`` and ``paired`` (``model - system``).
    """
    m, p = emotion["metrics"], emotion["paired"]

    def beats(metric, system, by=0.0):
        d = p[metric][system]
        return d["mean"] - by > 3.0 * d["se"]

    seg = m["segments_per_second"]
    return {
        "margin": beats("cca", "mismatched_prosody", by=0.10),
        "cca_above_walk": beats("cca", "random_walk"),
        "cca_above_other": beats("cca", "other_recording"),
        "cca_vs_ridge": p["cca"]["ridge"]["mean"] >= -0.03,
        "bas": p["bas"]["random_walk"]["mean"] > 0 and p["bas"]["still"]["mean"] > 0,
        "fd": p["fd"]["random_walk"]["mean"] < 0,
        "fd_velocity": p["fd_velocity"]["random_walk"]["mean"] < 0,
        "segments_per_second": abs(seg["model"]["mean"] / seg["recorded"]["mean"] - 1.0) <= 0.15,
        "velocity_sd": abs(m["velocity_sd_ratio"]["model"]["mean"] - 1.0) <= 0.15,
    }


class ProcessSynthesizer:
    """Stands in for a fitted synthesizer in :func:`~bayeshead.evaluation.evaluate.evaluate`.

    ``synthesize`` and ``sample`` return the generator's motion for the
    held-out sentence whose prosody they are given (recognised by its first
    frames; a partner's prosody cut or tiled to length starts with them, and
    its motion is cut or tiled the same way). Everything else (the codebook,
    the bigram, the key-point spacing of the walk, the split, the prosody
    normalisation of the ridge) is the wrapped model's.

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    held_out : sequence of Utterance
        The held-out sentences of the corpus.
    motion : callable (utterance, numpy Generator) -> ndarray (T, 3)
        The process's motion for a sentence (drawn from the generator given).
    gains : dict, optional
        emotion -> the gains ``evaluate`` will apply to the model's outputs;
        the outputs are divided by them first, so they reach the metrics as
        the process made them.
    """

    def __init__(self, model, held_out, motion, gains=None):
        self._model = model
        self._motion = motion
        self._gains = dict(gains or {})
        self._by_start = {}
        for u in held_out:
            k = u.prosody[:20].tobytes()
            if k in self._by_start:
                raise ValueError(f"{u.utterance_id}: its first prosody frames do not identify it")
            self._by_start[k] = u

    def __getattr__(self, name):
        return getattr(self._model, name)

    def _draw(self, prosody, emotion, n_frames, gen, *, unscale):
        from bayeshead.evaluation.evaluate import _fit_length
        from bayeshead.evaluation.protocol import codebook_path
        from bayeshead.synthesis.trajectory import apply_amplitude

        u = self._by_start[np.asarray(prosody)[:20].tobytes()]
        angles = _fit_length(np.asarray(self._motion(u, gen), dtype=float), n_frames)
        path = codebook_path(self._model, angles, np.asarray(prosody).shape[0])
        g = self._gains.get(emotion)
        if unscale and g is not None:
            angles = apply_amplitude(angles, 1.0 / np.asarray(g, dtype=float))
        return angles, path

    def synthesize(self, prosody, emotion, *, n_frames, rng, **_):
        from bayeshead.synthesis.synthesizer import Synthesis

        angles, path = self._draw(prosody, emotion, n_frames, np.random.default_rng(rng), unscale=True)
        clusters = np.repeat(path, 2)[:n_frames]
        return Synthesis(angles, clusters, path, None, emotion, float("nan"), float("nan"))

    def sample(self, prosody, emotion, n_takes, *, rng, n_frames, **_):
        gen = np.random.default_rng(rng)
        # evaluate does not rescale the takes
        draws = [self._draw(prosody, emotion, n_frames, gen, unscale=False) for _ in range(n_takes)]
        return _Takes(np.stack([a for a, _ in draws]), [p for _, p in draws])


@dataclasses.dataclass
class _Takes:
    angles: np.ndarray
    clusters_60: list


def _process(seed: int, n_sentences: int, kind: str, draw_seed: int):
    """motion(u, gen) of the generator for corpus ``seed``: ``kind`` "draw" or "ceiling"."""
    from bayeshead.synthetic.parameters import EMOTION_PARAMETERS

    render = _renderer(seed, n_sentences)

    def motion(u, gen):
        index = int(u.sentence.lstrip("s"))
        par = EMOTION_PARAMETERS[u.emotion]
        if kind == "ceiling":
            with _no_measurement_noise():
                r = render(index, u.emotion, known_parameters(par), rendition=True)
        else:
            head = np.random.default_rng([draw_seed, int(gen.integers(2**63))])
            r = render(index, u.emotion, par, head, rendition=True)
        # a stored corpus made on another machine differs in the last bits (BLAS kernels): about 1e-9 here
        if not np.allclose(r.prosody, u.prosody, rtol=1e-8, atol=1e-8):
            raise RuntimeError(f"{u.utterance_id}: re-rendered prosody differs from the corpus")
        return np.asarray(r.motion)

    return motion


def _calibration(model_dir):
    from bayeshead.bayes.calibration import load_calibration_draws
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    model = HeadMotionSynthesizer.load(model_dir)
    path = Path(model_dir) / "calibration.nc"
    return model, (load_calibration_draws(path, model_id=model.model_id_) if path.exists() else None)


def measure(model, corpus, *, seed: int = 2007, n_sentences: int = 40, calibration=None, n_draws: int = 20,
            n_takes: int = 5, progress=None) -> dict:
    """The criteria met by the model, the ceiling and ``n_draws`` process draws, per emotion.

    Returns
    -------
    dict
        ``{"model": {emotion: {criterion: bool}}, "ceiling": {...}, "draws": [{...}, ...],
        "json": {"model": .., "ceiling": .., "draws": [..]}}`` (the last: the
        ``evaluate --json`` dicts they come from).
    """
    from bayeshead.evaluation.evaluate import calibration_theta, evaluate

    say = progress or (lambda msg: None)
    held = [u for u in corpus if u.utterance_id not in set(model.train_ids_)]
    gains = {e: calibration_theta(calibration, e)[1] for e in model.emotions_} if calibration is not None else None
    runs = {}
    say("evaluating the model")
    runs["model"] = evaluate(model, corpus, calibration=calibration, n_takes=n_takes).to_json_dict()
    say("evaluating the ceiling")
    stand_in = ProcessSynthesizer(model, held, _process(seed, n_sentences, "ceiling", 0), gains)
    runs["ceiling"] = evaluate(stand_in, corpus, calibration=calibration, n_takes=n_takes).to_json_dict()
    runs["draws"] = []
    for k in range(n_draws):
        say(f"process draw {k + 1}/{n_draws}")
        stand_in = ProcessSynthesizer(model, held, _process(seed, n_sentences, "draw", k), gains)
        runs["draws"].append(evaluate(stand_in, corpus, calibration=calibration, n_takes=n_takes).to_json_dict())
    met = lambda j: {e: criteria(j["emotions"][e]) for e in EMOTIONS if e in j["emotions"]}  # noqa: E731
    return {"model": met(runs["model"]), "ceiling": met(runs["ceiling"]),
            "draws": [met(j) for j in runs["draws"]], "json": runs}


def table(res: dict) -> str:
    """The criteria per emotion: the model and the ceiling (met or not), the share of process draws that meet it."""
    emotions = [e for e in EMOTIONS if e in res["model"]]
    head = " / ".join(e[:3] for e in emotions)
    lines = [f"{'criterion':21s} {'model (' + head + ')':28s} {'ceiling':18s} share of process draws",
             "-" * 90]
    mark = lambda b: "ok" if b else "NO"  # noqa: E731
    for c in CRITERIA:
        mo = " / ".join(mark(res["model"][e][c]) for e in emotions)
        ce = " / ".join(mark(res["ceiling"][e][c]) for e in emotions)
        dr = " / ".join(f"{np.mean([d[e][c] for d in res['draws']]):.2f}" for e in emotions)
        lines.append(f"{c:21s} {mo:28s} {ce:18s} {dr}")
    every = lambda r: all(all(r[e].values()) for e in emotions)  # noqa: E731
    lines.append(f"{'all, every emotion':21s} {mark(every(res['model'])):28s} {mark(every(res['ceiling'])):18s} "
                 f"{np.mean([every(d) for d in res['draws']]):.2f} of {len(res['draws'])}")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/oracle.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=2007, help="corpus seed (default 2007, the shipped corpus)")
    p.add_argument("--sentences", type=int, default=40, help="sentences of the corpus (default 40)")
    p.add_argument("--model", help="a model folder fitted on the corpus of --seed and --sentences (evaluate checks "
                   "it for model folders that store their train_summary); default: fit and calibrate one")
    p.add_argument("--draws", type=int, default=20, help="process draws (default 20)")
    p.add_argument("--json", help="write the criteria and the evaluations to this file")
    args = p.parse_args(argv)
    if args.draws < 1:
        p.error(f"--draws: expected an integer >= 1, got {args.draws}")
    from bayeshead._errors import BayesheadError
    from bayeshead.synthetic import generate_corpus

    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    corpus = generate_corpus(n_sentences=args.sentences, rng=args.seed)
    try:
        return _run(args, corpus, say)
    except (BayesheadError, RuntimeError, OSError) as exc:  # e.g. a model of another corpus
        print(f"benchmarks/oracle.py: error: {exc}", file=sys.stderr)
        return 1


def _run(args, corpus, say) -> int:
    if args.model:
        model, calibration = _calibration(args.model)
    else:
        from bayeshead.bayes.calibration import calibrate
        from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

        say("fitting the default model (seed 0) and calibrating it")
        train, _ = corpus.split(test_fraction=0.25, rng=0)
        model = HeadMotionSynthesizer(rng=0).fit(train)
        calibration = calibrate(model, corpus, rng=0)
    res = measure(model, corpus, seed=args.seed, n_sentences=args.sentences, calibration=calibration,
                  n_draws=args.draws, progress=say)
    print(f"corpus seed {args.seed}: criteria met per emotion (neutral / sadness / happiness / anger)")
    print(table(res))
    if args.json:
        out = Path(args.json)
        with tempfile.NamedTemporaryFile("w", dir=out.parent or ".", suffix=".tmp", delete=False) as f:
            json.dump(res, f, indent=1)
        os.replace(f.name, out)
    return 0


if __name__ == "__main__":
    with contextlib.suppress(BrokenPipeError):
        sys.exit(main())
