"""The paper's Table I for a corpus: head-motion statistics per emotion.

:func:`table_one` computes, per emotion, the first canonical correlation
between head motion and prosody (per sentence, then mean and std), the
motion coefficient and mean range of each angle, the velocity magnitude
(mean and std), the leave-one-out Fisher LDA recognition rate, and, per
per-sentence statistic, a one-way ANOVA with Tukey HSD pairs.

JSON schema (``TableOne.to_json_dict()``, ``schema = "bayeshead.table_one/1"``)
-------------------------------------------------------------------------------
NaN (and anything undefined) is ``null``. Angle triples are ordered
``"angles": ["pitch", "yaw", "roll"]``; angles in degrees, velocities in deg/s,
rates as fractions in [0, 1]::

    {
      "schema": "bayeshead.table_one/1",
      "corpus": str,                      # corpus name
      "angles": ["pitch", "yaw", "roll"],
      "emotions": {                       # emotions present, in EMOTIONS order
        "<emotion>": {
          "n_sentences": int,
          "cca_mean": float|null,         # first canonical correlation, mean over sentences
          "cca_std": float|null,          # its std over sentences (ddof=1)
          "motion_coefficient": [p, y, r],     # paper eq. 3, degrees
          "motion_coefficient_se": [p, y, r],  # jackknife (over sentences) standard error
          "range": [p, y, r],             # mean over sentences of max - min, degrees
          "range_std": [p, y, r],         # std over sentences (ddof=1)
          "velocity_mean": float|null,    # |x_t - x_{t-1}| * 120, pooled over frames, deg/s
          "velocity_std": float|null,     # (ddof=0)
          "lda_recognition": float|null   # leave-one-out recognition rate
        }, ...
      },
      "lda_average": float|null,          # mean of the per-emotion rates
      "lda_accuracy": float|null,         # fraction of all sentences recognised
      "lda_confusion": {"labels": [str, ...],          # rows true, columns predicted
                        "matrix": [[int|null, ...], ...]},   # counts
      "anova": {
        "<statistic>": {                  # cca, std_pitch, std_yaw, std_roll, range_pitch,
                                          # range_yaw, range_roll, velocity_mean, velocity_std
          "F": float|null, "p": float|null,
          "n": {"<emotion>": int, ...},   # finite values used per emotion
          "means": {"<emotion>": float|null, ...},
          "tukey": [{"a": str, "b": str, "diff": float|null,   # mean(a) - mean(b)
                     "p": float|null, "ci_low": float|null, "ci_high": float|null}, ...],
          "notes": [str, ...]
        }, ...
      },
      "notes": [str, ...]                 # what could not be computed and why
    }

Keys are only ever added to this schema, never renamed or removed, without
changing the version in ``"schema"``.
"""
from __future__ import annotations

import dataclasses
import math
import types
import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from bayeshead._errors import InputError
from bayeshead.analysis.cca import motion_prosody_cca
from bayeshead.analysis.discriminant import DiscriminantResult, lda_leave_one_out
from bayeshead.analysis.statistics import (
    SENTENCE_FEATURES,
    AnalysisWarning,
    GroupComparison,
    compare_emotions,
    mean_range,
    motion_coefficient,
    per_sentence_statistics,
    sentence_features,
    velocity_stats,
)
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES

if TYPE_CHECKING:
    import xarray as xr

SCHEMA = "bayeshead.table_one/1"
"""Version tag of the JSON layout of :meth:`TableOne.to_json_dict`."""

ANOVA_STATISTICS = (
    "cca",
    *(f"std_{a}" for a in ANGLE_NAMES),
    *(f"range_{a}" for a in ANGLE_NAMES),
    "velocity_mean",
    "velocity_std",
)
"""Per-sentence statistics compared across emotions."""


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionRow:
    """Table I column of one emotion (see the module docstring for units)."""

    emotion: str
    n_sentences: int
    cca_mean: float
    cca_std: float
    motion_coefficient: np.ndarray
    motion_coefficient_se: np.ndarray
    range: np.ndarray
    range_std: np.ndarray
    velocity_mean: float
    velocity_std: float
    lda_recognition: float


@dataclasses.dataclass(frozen=True, eq=False)
class TableOne:
    """Head-motion statistics of a corpus per emotion (the paper's Table I).

    Attributes
    ----------
    corpus_name : str
    emotions : tuple of str
        Emotions present, in :data:`bayeshead.EMOTIONS` order.
    rows : Mapping of str to EmotionRow
    discriminant : DiscriminantResult
        Leave-one-out Fisher LDA on the 15 sentence-level features.
    anova : Mapping of str to GroupComparison
        One per name in :data:`ANOVA_STATISTICS`.
    sentences : xarray.Dataset
        Per-sentence values (dims ``utterance``, ``angle``, ``feature``):
        ``emotion``, ``cca``, ``std``, ``range``, ``velocity_mean``,
        ``velocity_std``, ``n_frames``, ``features``, ``lda_predicted``.
    notes : tuple of str
        Everything that could not be computed, and why.
    """

    corpus_name: str
    emotions: tuple[str, ...]
    rows: Mapping[str, EmotionRow]
    discriminant: DiscriminantResult
    anova: Mapping[str, GroupComparison]
    sentences: "xr.Dataset"
    notes: tuple[str, ...] = ()

    def __getitem__(self, emotion: str) -> EmotionRow:
        return self.rows[emotion]

    def to_json_dict(self) -> dict:
        """The table as plain JSON types, in the schema of the module docstring."""
        d = self.discriminant
        return {
            "schema": SCHEMA,
            "corpus": self.corpus_name,
            "angles": list(ANGLE_NAMES),
            "emotions": {
                e: {
                    "n_sentences": int(r.n_sentences),
                    "cca_mean": _num(r.cca_mean),
                    "cca_std": _num(r.cca_std),
                    "motion_coefficient": _nums(r.motion_coefficient),
                    "motion_coefficient_se": _nums(r.motion_coefficient_se),
                    "range": _nums(r.range),
                    "range_std": _nums(r.range_std),
                    "velocity_mean": _num(r.velocity_mean),
                    "velocity_std": _num(r.velocity_std),
                    "lda_recognition": _num(r.lda_recognition),
                }
                for e, r in self.rows.items()
            },
            "lda_average": _num(d.average),
            "lda_accuracy": _num(d.accuracy),
            "lda_confusion": {
                "labels": list(d.labels),
                "matrix": [[None if v is None else int(v) for v in _nums(row)] for row in d.confusion],
            },
            "anova": {name: _comparison_json(c) for name, c in self.anova.items()},
            "notes": list(self.notes),
        }

    def format(self) -> str:
        """A fixed-width text table laid out like the paper's Table I."""
        emos = self.emotions
        w = 11
        head = f"{'':<33}" + "".join(f"{e:>{w}}" for e in emos)
        rule = "-" * len(head)

        def line(label, sub, vals, fmt):
            return f"{label:<26}{sub:<7}" + "".join(f"{_fmt(v, fmt):>{w}}" for v in vals)

        r = [self.rows[e] for e in emos]
        out = [
            f"Table I. Statistics of rigid head motion: corpus {self.corpus_name!r}, "
            f"{sum(x.n_sentences for x in r)} sentences",
            rule,
            head,
            rule,
            line("sentences", "", [x.n_sentences for x in r], "d"),
            line("CCA head-prosody", "mean", [x.cca_mean for x in r], ".3f"),
            line("", "std", [x.cca_std for x in r], ".3f"),
        ]
        for label, attr in (("motion coefficient (deg)", "motion_coefficient"), ("range (deg)", "range")):
            for i, a in enumerate(ANGLE_NAMES):
                out.append(line(label if i == 0 else "", a, [getattr(x, attr)[i] for x in r], ".2f"))
        out += [
            line("velocity (deg/s)", "mean", [x.velocity_mean for x in r], ".2f"),
            line("", "std", [x.velocity_std for x in r], ".2f"),
            line("LDA recognition (%)", "", [100 * x.lda_recognition for x in r], ".1f"),
            rule,
        ]
        d = self.discriminant
        chance = 100.0 / len(d.labels) if d.labels else float("nan")
        out.append(f"LDA leave-one-out average recognition: {_fmt(100 * d.average, '.1f')} % (chance {chance:.1f} %)")
        out.append("")
        out.append("LDA confusion (rows true, columns predicted):")
        out.append(f"{'':<12}" + "".join(f"{e:>{w}}" for e in d.labels))
        for e, row in zip(d.labels, d.confusion):
            out.append(f"{e:<12}" + "".join(f"{_fmt(v, '.0f'):>{w}}" for v in row))
        out.append("")
        out.append("One-way ANOVA across emotions; Tukey HSD pairs with p < 0.05:")
        out.append(f"{'statistic':<15}{'F':>9}{'p':>11}  pairs")
        for name, c in self.anova.items():
            sig = [f"{t.a}-{t.b}" for t in c.pairs if np.isfinite(t.p) and t.p < 0.05]
            out.append(f"{name:<15}{_fmt(c.F, '.2f'):>9}{_fmt(c.p, '.2g'):>11}  {', '.join(sig) or '-'}")
        if self.notes:
            out.append("")
            out.append("Notes:")
            out += [f"  - {n}" for n in self.notes]
        return "\n".join(out)


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def _nums(a) -> list:
    return [_num(v) for v in np.asarray(a, dtype=float).ravel()]


def _fmt(v, fmt: str) -> str:
    v = float(v)
    if not math.isfinite(v):
        return "--"
    return format(int(round(v)), "d") if fmt == "d" else format(v, fmt)


def _comparison_json(c: GroupComparison) -> dict:
    return {
        "F": _num(c.F),
        "p": _num(c.p),
        "n": dict(zip(c.emotions, map(int, c.n))),
        "means": {e: _num(m) for e, m in zip(c.emotions, c.means)},
        "tukey": [
            {"a": t.a, "b": t.b, "diff": _num(t.diff), "p": _num(t.p), "ci_low": _num(t.ci_low), "ci_high": _num(t.ci_high)}
            for t in c.pairs
        ],
        "notes": list(c.notes),
    }


def _std(v) -> float:
    """Sample std (ddof=1) over finite values; NaN with fewer than 2."""
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.std(ddof=1)) if v.size >= 2 else float("nan")


def _mean(v) -> float:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def jackknife_motion_coefficient_se(std, n_frames) -> np.ndarray:
    """Jackknife (leave-one-sentence-out) standard error of the motion coefficient.

    Parameters
    ----------
    std : array_like, shape (U, 3)
        Per-sentence std (ddof=0) of each angle, degrees.
    n_frames : array_like, shape (U,)
        Frames per sentence.

    Returns
    -------
    ndarray, shape (3,)
        Degrees; NaN with fewer than 2 sentences.
    """
    s = np.asarray(std, dtype=float)
    t = np.asarray(n_frames, dtype=float)
    u = s.shape[0]
    if u < 2:
        return np.full(3, np.nan)
    ss = t[:, None] * s**2
    loo = np.sqrt(np.clip(ss.sum(axis=0) - ss, 0.0, None) / (t.sum() - t)[:, None])
    return np.sqrt((u - 1) / u * np.sum((loo - loo.mean(axis=0)) ** 2, axis=0))


def _sentence_cca(corpus, notes: list) -> np.ndarray:
    cca = np.full(len(corpus), np.nan)
    missing = [u.utterance_id for u in corpus if not u.has_prosody]
    if missing:
        notes.append(
            f"cca: {len(missing)} of {len(corpus)} utterance(s) have no prosody; their CCA is NaN"
            + (f" (e.g. {', '.join(missing[:3])})" if len(missing) < len(corpus) else "")
        )
    undefined, reduced = [], []
    for i, u in enumerate(corpus):
        if not u.has_prosody:
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", AnalysisWarning)
            cca[i] = motion_prosody_cca(u.motion, u.prosody, utterance_id=u.utterance_id)
        for w in caught:
            if not issubclass(w.category, AnalysisWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            elif np.isnan(cca[i]):
                undefined.append(str(w.message))
            else:
                reduced.append(u.utterance_id)
    if undefined:
        notes.append(f"cca: undefined (NaN) for {len(undefined)} utterance(s), e.g. {undefined[0]}")
        warnings.warn(notes[-1], AnalysisWarning, stacklevel=3)
    if reduced:
        notes.append(
            f"cca: {len(set(reduced))} utterance(s) have constant or dependent channels; "
            f"computed on their column span (e.g. {reduced[0]})"
        )
    return cca


def table_one(corpus, *, rate: float = MOTION_RATE) -> TableOne:
    """Compute the paper's Table I for a corpus.

    Parameters
    ----------
    corpus : Corpus
        Utterances with head motion; prosody is needed for the CCA rows (NaN
        with a note without it).
    rate : float
        Head-motion frame rate in Hz (velocities are per second).

    Returns
    -------
    TableOne

    Raises
    ------
    InputError
        For an empty corpus, or an utterance whose motion and prosody lengths
        differ by more than one 60 Hz frame (named in the message).

    Warns
    -----
    AnalysisWarning
        Once, when the CCA is undefined for some utterances (details in ``notes``).
    """
    import xarray as xr

    if len(corpus) == 0:
        raise InputError("corpus: expected at least one utterance, got an empty corpus")
    notes: list[str] = []
    motions = [u.motion for u in corpus]
    labels = [u.emotion for u in corpus]
    per = per_sentence_statistics(motions, rate=rate)
    per["cca"] = _sentence_cca(corpus, notes)
    feats = sentence_features(motions)
    disc = lda_leave_one_out(feats, labels)
    notes += list(disc.notes)
    emotions = tuple(corpus.emotions)
    lab = np.asarray(labels, dtype=object)

    rows = {}
    for e in emotions:
        sel = np.flatnonzero(lab == e)
        sub = [motions[i] for i in sel]
        std = np.stack([per[f"std_{a}"][sel] for a in ANGLE_NAMES], axis=1)
        rng_ = np.stack([per[f"range_{a}"][sel] for a in ANGLE_NAMES], axis=1)
        vel = velocity_stats(sub, rate=rate)
        rows[e] = EmotionRow(
            emotion=e,
            n_sentences=int(sel.size),
            cca_mean=_mean(per["cca"][sel]),
            cca_std=_std(per["cca"][sel]),
            motion_coefficient=motion_coefficient(sub),
            motion_coefficient_se=jackknife_motion_coefficient_se(std, per["n_frames"][sel]),
            range=mean_range(sub),
            range_std=np.array([_std(rng_[:, i]) for i in range(3)]),
            velocity_mean=vel.mean,
            velocity_std=vel.std,
            lda_recognition=float(disc.recognition[disc.labels.index(e)]),
        )

    anova = {}
    reasons: dict[str, list[str]] = {}  # one table note per reason, listing the statistics
    for name in ANOVA_STATISTICS:
        comp = compare_emotions(per[name], labels, statistic=name)
        anova[name] = comp
        if name == "cca" and not np.any(np.isfinite(per["cca"])):
            continue  # already one corpus-level note
        for n in comp.notes:
            reasons.setdefault(n.removeprefix(f"{name}: "), []).append(name)
    notes += [f"ANOVA of {', '.join(names)}: {reason}" for reason, names in reasons.items()]

    ids = [u.utterance_id for u in corpus]
    sentences = xr.Dataset(
        {
            "emotion": ("utterance", np.asarray(labels, dtype=str)),
            "cca": ("utterance", per["cca"]),
            "std": (("utterance", "angle"), np.stack([per[f"std_{a}"] for a in ANGLE_NAMES], axis=1)),
            "range": (("utterance", "angle"), np.stack([per[f"range_{a}"] for a in ANGLE_NAMES], axis=1)),
            "velocity_mean": ("utterance", per["velocity_mean"]),
            "velocity_std": ("utterance", per["velocity_std"]),
            "n_frames": ("utterance", per["n_frames"]),
            "features": (("utterance", "feature"), feats),
            "lda_predicted": ("utterance", np.asarray([p or "" for p in disc.predicted], dtype=str)),
        },
        coords={"utterance": ids, "angle": list(ANGLE_NAMES), "feature": list(SENTENCE_FEATURES)},
        attrs={"corpus": corpus.name, "motion_rate_hz": float(rate)},
    )
    return TableOne(
        corpus_name=corpus.name,
        emotions=emotions,
        rows=types.MappingProxyType(rows),
        discriminant=disc,
        anova=types.MappingProxyType(anova),
        sentences=sentences,
        notes=tuple(notes),
    )
