"""Objective evaluation of a fitted synthesizer (paper Sec. V-D, Table II, Fig. 4).

- First canonical correlation between original and synthesized head motion,
  per held-out sentence, mean and std per emotion (paper Table II), for the
  model and for two baselines that ignore the sentence's prosody:

  * *mismatched prosody* (``cca_baseline``): the same model driven by the
    prosody of another held-out sentence of the same emotion (cut or tiled to
    length). Its output has exactly the model's dynamics, so the gap to the
    model measures how much the synthesis follows *this* sentence's speech --
    per-sentence CCA of smooth signals is strongly biased upward, and only a
    baseline with matched smoothness makes the comparison fair;
  * *bigram walk* (``cca_walk``, per sentence the mean over :data:`N_WALKS`
    walks, so that the walk's own randomness does not swamp the paired
    comparison): a random walk on the emotion's bigram with
    geometric segment durations of the emotion's mean segment length, rendered
    through the same noise + SQUAD chain at the model's key-point spacing
    (its cluster means as the base poses: without speech there is no
    regression input), so that it is as smooth as the model's output.
- Table I statistics (motion coefficient, range, velocity) of the synthesized
  motion beside those of the originals.
- The KL distance rate between the emotion HMMs of every cluster (Do 2003;
  :mod:`bayeshead.evaluation.kldr`), as emotion x emotion matrices (Fig. 4).
- The evaluation protocol of DESIGN.md §9 (:mod:`bayeshead.evaluation.protocol`,
  ``protocol=True``): the model, its posterior takes and six baselines scored
  by CCA, Pearson r, Beat Align Score, Frechet distances, diversity, segment
  rate and velocity/acceleration distributions, with standard errors and
  paired differences. The three systems above are reused as they are, so
  ``metrics.cca.model`` is ``cca_synth``, ``mismatched_prosody`` is
  ``cca_baseline`` and ``random_walk`` is ``cca_walk`` (except for an emotion
  with one held-out sentence, whose "other sentence" would be itself: the
  protocol leaves those baselines out).

JSON (:meth:`Evaluation.to_json_dict`)::

    {"schema": "bayeshead.evaluation/1",
     "emotions": {e: {"n_sentences", "cca_synth_mean", "cca_synth_std",
                      "cca_baseline_mean", "cca_baseline_std", "cca_walk_mean", "cca_walk_std",
                      "motion_coefficient": {"original": [p, y, r], "synth": [...]},
                      "range": {...}, "velocity_mean": {...}, "velocity_std": {...}}},
     "kldr": {"emotions": [...], "clusters": {"0": [[...]], ...}, "mean": [[...]]},
     "alpha": float, "calibrated": bool, "seed": int, "held_out": [ids]}

(with a calibration also ``"theta": {e: {"alpha", "gains": [p, y, r]}}``, the
posterior means used; ``"alpha"`` is then the model's, unused)

and with the protocol, in every ``emotions.<e>``::

    "metrics": {metric: {system: {"mean", "se", "n"}}},
    "paired": {metric: {system: {"mean", "se", "n"}}}      # model - system

plus a top-level ``"protocol"`` with the settings (systems, metrics, units,
takes, BAS sigma, onset detector, bootstrap size, ridge penalties) and notes.
Metric and system names, and which metric applies to which system:
:mod:`bayeshead.evaluation.protocol`. Non-finite numbers are null.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator, spawn
from bayeshead.analysis.cca import first_canonical_correlation
from bayeshead.analysis.statistics import mean_range, motion_coefficient, velocity_stats
from bayeshead.data.corpus import Corpus
from bayeshead.evaluation import _checks as chk
from bayeshead.evaluation.kldr import GaussianHMM, kldr_matrix
from bayeshead.evaluation.metrics import DEFAULT_BAS_SIGMA
from bayeshead.evaluation.protocol import DEFAULT_N_BOOTSTRAP, DEFAULT_N_TAKES, ProtocolResult, run_protocol
from bayeshead.models.composite import upsample_path
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
from bayeshead.synthesis.trajectory import apply_amplitude, synthesize_trajectory


def _json_num(x):
    x = float(x)
    return x if np.isfinite(x) else None


@dataclasses.dataclass(frozen=True)
class EmotionEvaluation:
    n_sentences: int
    cca_synth: np.ndarray  # per sentence
    cca_baseline: np.ndarray  # mismatched prosody
    cca_walk: np.ndarray  # bigram random walk
    stats_original: dict
    stats_synth: dict


N_WALKS = 5
"""Bigram walks per held-out sentence (their scores are averaged per sentence)."""


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Evaluation results; see the module docstring for the JSON layout."""

    emotions: dict
    kldr_emotions: list
    kldr: np.ndarray  # (K, E, E)
    alpha: float
    seed: int
    held_out: tuple
    protocol: ProtocolResult | None = None
    theta: dict = dataclasses.field(default_factory=dict)  # emotion -> (alpha, gains) of a calibration

    def to_json_dict(self) -> dict:
        out = {"schema": "bayeshead.evaluation/1", "emotions": {}}
        for e, r in self.emotions.items():
            row = {
                "n_sentences": r.n_sentences,
                "cca_synth_mean": _json_num(np.mean(r.cca_synth)),
                "cca_synth_std": _json_num(np.std(r.cca_synth, ddof=1)) if r.n_sentences > 1 else None,
                "cca_baseline_mean": _json_num(np.mean(r.cca_baseline)),
                "cca_baseline_std": _json_num(np.std(r.cca_baseline, ddof=1)) if r.n_sentences > 1 else None,
                "cca_walk_mean": _json_num(np.mean(r.cca_walk)),
                "cca_walk_std": _json_num(np.std(r.cca_walk, ddof=1)) if r.n_sentences > 1 else None,
            }
            for key in ("motion_coefficient", "range", "velocity_mean", "velocity_std"):
                row[key] = {
                    "original": _to_json(r.stats_original[key]),
                    "synth": _to_json(r.stats_synth[key]),
                }
            if self.protocol is not None and e in self.protocol.emotions:
                row.update(self.protocol.emotion_json(e))
            out["emotions"][e] = row
        out["kldr"] = {
            "emotions": list(self.kldr_emotions),
            "clusters": {str(k): self.kldr[k].tolist() for k in range(self.kldr.shape[0])},
            "mean": self.kldr.mean(axis=0).tolist(),
        }
        out["alpha"] = self.alpha
        out["calibrated"] = bool(self.theta)
        if self.theta:
            out["theta"] = {
                e: {"alpha": float(a), "gains": [float(g) for g in gains]} for e, (a, gains) in self.theta.items()
            }
        out["seed"] = self.seed
        out["held_out"] = list(self.held_out)
        if self.protocol is not None:
            out["protocol"] = self.protocol.settings_json()
        return out

    def format(self) -> str:
        lines = [
            "Evaluation on held-out sentences (paper Table II): first canonical correlation",
            "original vs synthesized head motion, mean (std) over sentences",
            f"{'emotion':<10} {'n':>3}  {'model':>14}  {'mismatched prosody':>19}  {'bigram walk':>14}",
        ]
        for e, r in self.emotions.items():
            sd = lambda a: np.std(a, ddof=1) if a.size > 1 else float("nan")  # noqa: E731
            lines.append(
                f"{e:<10} {r.n_sentences:>3}  {np.mean(r.cca_synth):>7.3f} ({sd(r.cca_synth):.3f})"
                f"  {np.mean(r.cca_baseline):>11.3f} ({sd(r.cca_baseline):.3f})"
                f"  {np.mean(r.cca_walk):>6.3f} ({sd(r.cca_walk):.3f})"
            )
        if self.theta:
            lines.append("calibrated: posterior mean theta per emotion, " + "; ".join(
                f"{e} alpha {a:.2f}, gains {g[0]:.2f}/{g[1]:.2f}/{g[2]:.2f}" for e, (a, g) in self.theta.items()
            ))
        lines.append("")
        lines.append("Motion coefficient (deg, pitch/yaw/roll): original -> synthesized")
        for e, r in self.emotions.items():
            o, s = r.stats_original["motion_coefficient"], r.stats_synth["motion_coefficient"]
            lines.append(f"{e:<10} {o[0]:5.2f}/{o[1]:4.2f}/{o[2]:4.2f} -> {s[0]:5.2f}/{s[1]:4.2f}/{s[2]:4.2f}")
        lines.append("")
        lines.append("KL distance rate between emotion HMMs, mean over clusters (row || column):")
        lines.append(" " * 11 + "".join(f"{e:>11}" for e in self.kldr_emotions))
        mean = self.kldr.mean(axis=0)
        for i, e in enumerate(self.kldr_emotions):
            lines.append(f"{e:<11}" + "".join(f"{v:>11.3f}" for v in mean[i]))
        if self.protocol is not None:
            lines += ["", self.protocol.format()]
        return "\n".join(lines)


def _to_json(v):
    arr = np.asarray(v, dtype=float)
    return [_json_num(x) for x in arr] if arr.ndim else _json_num(arr)


def _stats(motions) -> dict:
    vel = velocity_stats(motions)
    return {
        "motion_coefficient": motion_coefficient(motions),
        "range": mean_range(motions),
        "velocity_mean": float(vel.mean),
        "velocity_std": float(vel.std),
    }


def hmm_params(model: HeadMotionSynthesizer, emotion: str, cluster: int) -> GaussianHMM:
    """The (emotion, cluster) HMM of a fitted model as plain arrays for :func:`kldr`."""
    h = model.hmms_
    i = h.emotion_index(emotion)
    return GaussianHMM(
        h.log_start_[i, cluster], h.log_transmat_[i, cluster], h.log_exit_[i, cluster],
        h.weights_[i, cluster], h.means_[i, cluster], h.covariances_[i, cluster],
    )


def kldr_per_cluster(model: HeadMotionSynthesizer) -> tuple[list, np.ndarray]:
    """(emotions, (K, E, E) KLDR matrices) with the row model's mean segment length as T."""
    h = model.hmms_
    emotions = list(model.emotions_)
    mats = []
    for k in range(model.n_clusters):
        models = {e: hmm_params(model, e, k) for e in emotions}
        steps = {}
        for e in emotions:
            i = h.emotion_index(e)
            nseg = int(h.n_segments_[i, k])
            steps[e] = h.n_frames_[i, k] / nseg if nseg > 0 else 2.0 * h.log_start_.shape[-1]
        mats.append(kldr_matrix(models, n_steps=steps)[1])
    return emotions, np.stack(mats)


def baseline_path(model: HeadMotionSynthesizer, emotion: str, n_frames_60: int, rng) -> np.ndarray:
    """A cluster path (60 Hz) from the emotion's bigram alone, ignoring prosody."""
    rng = as_generator(rng)
    h = model.hmms_
    i = h.emotion_index(emotion)
    mean_len = max(h.n_frames_[i].sum() / max(h.n_segments_[i].sum(), 1), 1.0)
    p_init = np.exp(model.bigram_.log_initial(emotion))
    trans = np.exp(model.bigram_.log_transmat(emotion))
    out = np.empty(n_frames_60, dtype=np.int64)
    t, k = 0, rng.choice(p_init.size, p=p_init / p_init.sum())
    while t < n_frames_60:
        length = rng.geometric(1.0 / mean_len)
        out[t : t + length] = k
        t += length
        row = trans[k]
        if row.sum() > 0:
            k = rng.choice(row.size, p=row / row.sum())
    return out


def _fit_length(prosody: np.ndarray, n: int) -> np.ndarray:
    """Cut or tile (repeat from the start) a prosody track to ``n`` frames."""
    reps = -(-n // prosody.shape[0])
    return np.concatenate([prosody] * reps)[:n]


def evaluate(
    model: HeadMotionSynthesizer,
    corpus: Corpus,
    *,
    alpha: float | None = None,
    rng=0,
    held_out_only: bool = True,
    protocol: bool = True,
    n_takes: int = DEFAULT_N_TAKES,
    bas_sigma: float = DEFAULT_BAS_SIGMA,
    n_bootstrap: int = DEFAULT_N_BOOTSTRAP,
    synthesis_options=None,
    calibration=None,
) -> Evaluation:
    """Evaluate ``model`` on the utterances of ``corpus`` it was not fitted on.

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    corpus : Corpus (with prosody)
        The training utterances it holds (``model.train_ids_``) fit the
        protocol's ridge reference and still head.
    alpha : float, optional
        Noise attenuation (default: the model's).
    rng : int or Generator
        Seed of the noise and the baseline (one child stream per utterance).
        The protocol draws from further child streams, so the other results
        do not depend on ``protocol`` or its options.
    held_out_only : bool
        If False, evaluate on every utterance (e.g. a separate test corpus).
    protocol : bool
        Also run the evaluation protocol (:mod:`bayeshead.evaluation.protocol`);
        the result is ``Evaluation.protocol``.
    n_takes : int >= 1
        Posterior takes per sentence of the protocol's ``takes`` system.
    bas_sigma : float > 0
        Beat Align Score kernel width (seconds).
    n_bootstrap : int >= 0
        Bootstrap resamples of the sentences for the SEs of the pooled metrics
        (0: those SEs are null).
    synthesis_options : mapping, optional
        Extra keyword arguments for :meth:`HeadMotionSynthesizer.synthesize`
        (the model and mismatched-prosody outputs) and
        :meth:`HeadMotionSynthesizer.sample` (the protocol's takes), e.g. a
        decoding option, to evaluate it against the same baselines.
    calibration : Calibration, optional
        Evaluate the calibrated synthesizer, as ``bayeshead synth`` uses it:
        per emotion, the model, mismatched-prosody and walk outputs use the
        posterior mean theta (alpha and the amplitude gains, applied about
        each sentence's mean); the protocol's takes draw theta from the
        posterior. Not with ``alpha``.
    """
    if protocol:  # bad options fail before any work
        chk.integer(n_takes, "n_takes", minimum=1)
        chk.positive_number(bas_sigma, "bas_sigma")
        chk.integer(n_bootstrap, "n_bootstrap", minimum=0)
    model._check_fitted()
    train = set(model.train_ids_)
    if held_out_only:  # the split goes by id: the training ids must be the fit's utterances
        model.check_training_utterances(corpus)
    test = [u for u in corpus if u.utterance_id not in train] if held_out_only else list(corpus)
    test = [u for u in test if u.emotion in model.emotions_]
    if not test:
        raise InputError(
            "corpus: no held-out utterances (every utterance was used to fit the model); "
            "fit on a split (bayeshead fit --test-fraction) or evaluate on another corpus"
        )
    missing = [u.utterance_id for u in test if not u.has_prosody]
    if missing:
        raise InputError(f"corpus: utterance {missing[0]} has no prosody; cannot synthesize from it")
    if calibration is not None and alpha is not None:
        raise InputError("alpha: the calibration sets alpha per emotion; pass alpha= or calibration=, not both")
    a = model.alpha if alpha is None else alpha
    theta = {e: calibration_theta(calibration, e) for e in model.emotions_ if any(u.emotion == e for u in test)} if calibration is not None else {}
    extra = dict(synthesis_options or {})
    gen = as_generator(rng)
    seed = int(rng) if isinstance(rng, (int, np.integer)) else -1
    streams = spawn(gen, 3 * len(test))
    by_emotion = {}
    for j, u in enumerate(test):
        by_emotion.setdefault(u.emotion, []).append(j)
    per = {}
    outputs = []
    for j, u in enumerate(test):
        n = u.motion.shape[0]
        a_u, gains = theta.get(u.emotion, (a, None))
        syn = _with_gains(model.synthesize(
            u.prosody, u.emotion, speaker=u.speaker, alpha=a_u, n_frames=n, rng=streams[3 * j], **extra
        ), gains)
        peers = by_emotion[u.emotion]
        partner = peers[(peers.index(j) + 1) % len(peers)]
        other = test[partner]
        mism = _with_gains(model.synthesize(
            _fit_length(other.prosody, u.prosody.shape[0]), u.emotion, speaker=other.speaker, alpha=a_u,
            n_frames=n, rng=streams[3 * j + 1], **extra,
        ), gains)
        walk_paths, walks = [], []
        for _ in range(N_WALKS):  # one stream, consumed in order
            walk60 = baseline_path(model, u.emotion, syn.clusters_60.shape[0], streams[3 * j + 2])
            walk = synthesize_trajectory(
                upsample_path(walk60, n), model.means_, model.covariances_, alpha=a_u, step=model.key_step_,
                rng=streams[3 * j + 2],
            ).angles
            walk_paths.append(walk60)
            walks.append(walk if gains is None else apply_amplitude(walk, gains))
        if protocol:
            outputs.append({
                "model": syn, "mismatched_prosody": mism if partner != j else None,
                "random_walk": (np.stack(walks), walk_paths), "partner": partner if partner != j else -1,
            })
        d = per.setdefault(u.emotion, {"orig": [], "syn": [], "cca": [], "cca_base": [], "cca_walk": []})
        d["orig"].append(u.motion)
        d["syn"].append(syn.angles)
        d["cca"].append(first_canonical_correlation(u.motion, syn.angles, where=u.utterance_id))
        d["cca_base"].append(first_canonical_correlation(u.motion, mism.angles, where=u.utterance_id))
        d["cca_walk"].append(np.mean([first_canonical_correlation(u.motion, w, where=u.utterance_id) for w in walks]))
    emotions = {}
    for e in model.emotions_:
        if e not in per:
            continue
        d = per[e]
        emotions[e] = EmotionEvaluation(
            n_sentences=len(d["orig"]),
            cca_synth=np.array(d["cca"]),
            cca_baseline=np.array(d["cca_base"]),
            cca_walk=np.array(d["cca_walk"]),
            stats_original=_stats(d["orig"]),
            stats_synth=_stats(d["syn"]),
        )
    labels, mats = kldr_per_cluster(model)
    result = None
    if protocol:
        training = [u for u in corpus if u.utterance_id in train and u.emotion in model.emotions_]
        result = run_protocol(
            model, test, outputs, training=training, alpha=a, n_takes=n_takes, bas_sigma=bas_sigma,
            n_bootstrap=n_bootstrap, synthesis_options=extra, rng=spawn(gen, 1)[0],
            calibration=calibration, theta=theta,
        )
    return Evaluation(emotions, labels, mats, float(a), seed, tuple(u.utterance_id for u in test), result, theta)


def calibration_theta(calibration, emotion) -> tuple[float, np.ndarray]:
    """The posterior mean theta of an emotion: (alpha, gains (3,))."""
    draws = np.asarray(calibration.draws(emotion), dtype=float)
    mean = draws.mean(axis=0)
    return float(mean[0]), mean[1:4]


def _with_gains(syn, gains):
    """A Synthesis with its angles scaled about the sentence mean by ``gains`` (None: unchanged)."""
    if gains is None:
        return syn
    return dataclasses.replace(syn, angles=apply_amplitude(syn.angles, gains))
