"""Results of the evaluation protocol (:mod:`bayeshead.evaluation.protocol`): systems, metrics, estimates, tables.

Labelled, frozen results: an :class:`Estimate` (mean, standard error, number
of sentences) per metric and system, :class:`EmotionProtocol` per emotion
(with the per-sentence arrays and the paired differences model - system) and
:class:`ProtocolResult` for all emotions, which formats the tables and the
JSON of ``bayeshead evaluate``.
"""
from __future__ import annotations

import dataclasses

import numpy as np

SYSTEMS = ("model", "takes", "mismatched_prosody", "random_walk", "still", "other_recording", "ridge", "recorded")
"""System names, in the order of tables and figures."""
SENTENCE_METRICS = ("cca", "pearson", "bas", "diversity", "segments_per_second")
POOLED_METRICS = (
    "fd", "fd_velocity", "diversity_between_sentences", "velocity_wasserstein", "acceleration_wasserstein",
    "velocity_sd_ratio", "acceleration_sd_ratio",
)
METRICS = SENTENCE_METRICS + POOLED_METRICS

_SYNTH = ("model", "takes", "mismatched_prosody", "random_walk", "other_recording", "ridge")
_NOT_RECORDED = tuple(s for s in SYSTEMS if s != "recorded")
APPLIES = {
    "cca": _SYNTH,
    "pearson": _SYNTH,
    "bas": SYSTEMS,
    "diversity": ("model", "takes"),
    "segments_per_second": ("model", "takes", "mismatched_prosody", "random_walk", "other_recording", "recorded"),
    "fd": _NOT_RECORDED,
    "fd_velocity": _NOT_RECORDED,
    "diversity_between_sentences": SYSTEMS,
    "velocity_wasserstein": _NOT_RECORDED,
    "acceleration_wasserstein": _NOT_RECORDED,
    "velocity_sd_ratio": _NOT_RECORDED,
    "acceleration_sd_ratio": _NOT_RECORDED,
}
"""The systems each metric is reported for."""

UNITS = {
    "cca": "", "pearson": "", "bas": "", "diversity": "deg", "segments_per_second": "1/s", "fd": "deg^2",
    "fd_velocity": "(deg/s)^2", "diversity_between_sentences": "deg", "velocity_wasserstein": "deg/s",
    "acceleration_wasserstein": "deg/s^2", "velocity_sd_ratio": "", "acceleration_sd_ratio": "",
}
DEFAULT_N_TAKES = 5
DEFAULT_N_BOOTSTRAP = 200


def _json_num(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A mean with its standard error.

    Attributes
    ----------
    mean : float
        NaN when no sentence had a defined value.
    se : float or None
        None when it cannot be estimated (one sentence, no bootstrap).
    n : int
        Sentences that count.
    """

    mean: float
    se: float | None
    n: int

    def to_json(self) -> dict:
        return {"mean": _json_num(self.mean), "se": _json_num(self.se), "n": int(self.n)}

    def format(self) -> str:
        """``mean±se``, both to the decimals of the SE's second significant digit (without SE: the mean's third)."""
        if not np.isfinite(self.mean):
            return "-"
        has_se = self.se is not None and np.isfinite(self.se)
        if has_se and self.se > 0:
            dec = 1 - int(np.floor(np.log10(self.se)))
        elif self.mean != 0:
            dec = 2 - int(np.floor(np.log10(abs(self.mean))))
        else:
            dec = 2
        dec = min(max(dec, 0), 4)
        return f"{self.mean:.{dec}f}" + (f"±{self.se:.{dec}f}" if has_se else "")


@dataclasses.dataclass(frozen=True, eq=False)
class SentenceOutputs:
    """What every system produced for one held-out sentence.

    Attributes
    ----------
    utterance_id, emotion : str
    recorded : ndarray (T, 3)
        The recording (degrees, 120 Hz).
    energy : ndarray (T',)
        The sentence's energy contour (dB, 60 Hz): the speech beats.
    draws : dict[str, ndarray (k, T_s, 3)]
        Each system's output(s); ``k`` = 1 except for ``takes``.
    paths : dict[str, list of ndarray (T',)]
        Cluster path(s) at 60 Hz of the systems that have one.
    diversity_draws : dict[str, ndarray (k, T, 3)]
        Several outputs of a system for its ``diversity`` (``model``: MAP path,
        fresh noise; ``takes``: the takes).
    sentence_draws : dict[str, list of ndarray (T_i, 3)]
        Where a system's per-sentence scores average over other outputs than
        ``draws`` (``other_recording``: every other held-out recording of the
        emotion, of any length; the pooled metrics keep ``draws``).
    """

    utterance_id: str
    emotion: str
    recorded: np.ndarray
    energy: np.ndarray
    draws: dict
    paths: dict
    diversity_draws: dict
    sentence_draws: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionProtocol:
    """The protocol's results for one emotion.

    Attributes
    ----------
    n_sentences : int
    utterance_ids : tuple of str
    per_sentence : dict[str, dict[str, ndarray (n_sentences,)]]
        metric -> system -> score of every sentence (NaN: undefined), for
        :data:`SENTENCE_METRICS`.
    metrics : dict[str, dict[str, Estimate]]
        metric -> system -> mean and SE.
    paired : dict[str, dict[str, Estimate]]
        metric -> system -> mean and SE of ``model - system``.
    """

    n_sentences: int
    utterance_ids: tuple
    per_sentence: dict
    metrics: dict
    paired: dict


@dataclasses.dataclass(frozen=True, eq=False)
class ProtocolResult:
    """Results of :func:`run_protocol` for every emotion, and the settings used.

    Attributes
    ----------
    emotions : dict[str, EmotionProtocol]
    settings : dict
        JSON-ready settings (takes, BAS sigma, bootstrap size, ridge penalties, ...).
    notes : tuple of str
        Systems left out and why.
    """

    emotions: dict
    settings: dict
    notes: tuple

    def emotion_json(self, emotion: str) -> dict:
        """``{"metrics": {metric: {system: {mean, se, n}}}, "paired": {...}}`` of one emotion."""
        r = self.emotions[emotion]
        return {
            "metrics": {m: {s: est.to_json() for s, est in d.items()} for m, d in r.metrics.items()},
            "paired": {m: {s: est.to_json() for s, est in d.items()} for m, d in r.paired.items()},
        }

    def settings_json(self) -> dict:
        return {**self.settings, "notes": list(self.notes)}

    def format(self, *, metrics=None) -> str:
        """Tables: mean±SE per (metric, emotion) and system; then the paired differences."""
        names = list(metrics or METRICS)
        short = {"mismatched_prosody": "mismatch", "random_walk": "walk", "other_recording": "other"}
        width = 16
        others = [s for s in SYSTEMS if s != "model"]

        def head(systems):
            return f"{'metric':<28}{'emotion':<10}" + "".join(f" {short.get(s, s):>{width - 1}}" for s in systems)

        def row(label, e, cells):
            return f"{label:<28}{e:<10}" + "".join(f" {c:>{width - 1}}" for c in cells)

        lines = [
            (
                "Evaluation protocol, held-out sentences: mean±SE over sentences "
                f"(pooled metrics: SE over {self.settings['n_bootstrap']} bootstrap resamples of the sentences)"
            ),
            head(SYSTEMS),
        ]
        for m in names:
            for e, r in self.emotions.items():
                got = r.metrics.get(m, {})
                lines.append(row(m, e, [got[s].format() if s in got else "" for s in SYSTEMS]))
        lines += ["", "Paired differences model - system, mean±SE (* |mean| > 2 SE)", head(others)]
        for m in names:
            for e, r in self.emotions.items():
                got = r.paired.get(m, {})
                if not got:
                    continue
                cells = []
                for s in others:
                    est = got.get(s)
                    if est is None:
                        cells.append("")
                        continue
                    star = "*" if est.se is not None and np.isfinite(est.mean) and abs(est.mean) > 2 * est.se else ""
                    cells.append(est.format() + star)
                lines.append(row(m, e, cells))
        lines.append("units: " + ", ".join(f"{m} {u}" for m, u in UNITS.items() if u and m in names))
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)
