"""Descriptive statistics of head motion and their comparison across emotions.

The statistics of the paper's Table I (Busso et al. 2007, Sec. IV;
docs/method/analysis.md), as plain functions of lists of per-sentence trajectories
``(T_u, 3)`` of Euler angles in degrees (pitch, yaw, roll) at 120 Hz. They
apply to recorded and synthesized motion alike.

Comparisons across emotions (:func:`compare_emotions`) are a one-way ANOVA
(:func:`scipy.stats.f_oneway`) and Tukey's HSD pairwise test
(:func:`scipy.stats.tukey_hsd`) on one per-sentence statistic. What cannot be
computed (an emotion with fewer than two sentences, no variance within
emotions) is NaN with a note, never an exception.
"""
from __future__ import annotations

import dataclasses
import functools
import itertools
from typing import NamedTuple

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.geometry.rotations import ANGLE_NAMES


class AnalysisWarning(UserWarning):
    """A statistic could not be computed as asked (it is NaN, or computed on less data)."""


SENTENCE_STATISTICS = ("mean", "std", "range", "max", "min")
"""Sentence-level statistics of each angle used as discriminant features."""

SENTENCE_FEATURES = tuple(f"{a}_{s}" for a in ANGLE_NAMES for s in SENTENCE_STATISTICS)
"""Names of the 15 sentence-level features, in column order of :func:`sentence_features`:
``pitch_mean, pitch_std, pitch_range, pitch_max, pitch_min, yaw_mean, ...``."""


def as_sentences(motions, *, name: str = "motions", min_frames: int = 1) -> list[np.ndarray]:
    """Validate a list of per-sentence trajectories.

    Parameters
    ----------
    motions : sequence of array_like, each (T_u, 3)
        A single ``(T, 3)`` array is taken as one sentence.
    name : str
        Parameter name for error messages.
    min_frames : int
        Fewest frames a sentence may have.

    Returns
    -------
    list of ndarray (T_u, 3), float64
    """
    if isinstance(motions, np.ndarray) and motions.ndim == 2:
        motions = [motions]
    out = []
    for i, m in enumerate(motions):
        a = np.asarray(m, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3:
            raise InputError(f"{name}[{i}]: expected shape (T, 3) of (pitch, yaw, roll) in degrees, got {a.shape}")
        if a.shape[0] < min_frames:
            raise InputError(f"{name}[{i}]: expected at least {min_frames} frames, got {a.shape[0]}")
        if not np.all(np.isfinite(a)):
            raise InputError(f"{name}[{i}]: has NaN or inf values; expected finite degrees")
        out.append(a)
    if not out:
        raise InputError(f"{name}: expected at least one sentence, got none")
    return out


def motion_coefficient(motions) -> np.ndarray:
    """Motion coefficient per angle (paper eq. 3).

    The standard deviation of the sentence-mean-removed signal, pooled over
    all frames of all sentences::

        psi_d = sqrt( sum_u sum_t (x_utd - mean_t x_utd)^2 / sum_u T_u )

    Parameters
    ----------
    motions : sequence of array_like, each (T_u, 3)
        Euler angles in degrees.

    Returns
    -------
    ndarray, shape (3,)
        psi for pitch, yaw, roll in degrees.
    """
    sents = as_sentences(motions)
    ss = sum(np.sum((m - m.mean(axis=0)) ** 2, axis=0) for m in sents)
    return np.sqrt(ss / sum(m.shape[0] for m in sents))


def mean_range(motions) -> np.ndarray:
    """Mean over sentences of the per-sentence range (max - min) of each angle.

    Returns
    -------
    ndarray, shape (3,)
        Degrees.
    """
    sents = as_sentences(motions)
    return np.mean([np.ptp(m, axis=0) for m in sents], axis=0)


class VelocityStats(NamedTuple):
    """Mean and standard deviation of the head-motion velocity magnitude (deg/s)."""

    mean: float
    std: float


def velocity_magnitude(motion, *, rate: float = MOTION_RATE) -> np.ndarray:
    """Per-frame 3-D angular velocity magnitude ``|x_t - x_{t-1}| * rate``.

    Parameters
    ----------
    motion : array_like, shape (T, 3)
        Degrees.
    rate : float
        Frame rate in Hz.

    Returns
    -------
    ndarray, shape (T - 1,)
        Degrees per second.
    """
    m = as_sentences([motion], name="motion")[0]
    return np.linalg.norm(np.diff(m, axis=0), axis=1) * float(rate)


def velocity_stats(motions, *, rate: float = MOTION_RATE) -> VelocityStats:
    """Mean and std (ddof=0) of the velocity magnitude pooled over all frames.

    Frame differences are taken within sentences only (never across a
    sentence boundary); sentences with a single frame contribute nothing.

    Parameters
    ----------
    motions : sequence of array_like, each (T_u, 3)
        Degrees.
    rate : float
        Frame rate in Hz (120 for the corpus).

    Returns
    -------
    VelocityStats
        ``(mean, std)`` in degrees per second; NaN when no sentence has two frames.
    """
    if not float(rate) > 0:
        raise InputError(f"rate: expected a positive frame rate in Hz, got {rate}")
    sents = as_sentences(motions)
    v = np.concatenate([velocity_magnitude(m, rate=rate) for m in sents])
    if v.size == 0:
        return VelocityStats(float("nan"), float("nan"))
    return VelocityStats(float(v.mean()), float(v.std()))


def sentence_features(motions) -> np.ndarray:
    """The 15 sentence-level discriminant features (paper Sec. IV).

    Parameters
    ----------
    motions : sequence of array_like, each (T_u, 3)
        Degrees.

    Returns
    -------
    ndarray, shape (U, 15)
        Columns named by :data:`SENTENCE_FEATURES`: for each angle its mean,
        std (ddof=0), range, max and min over the sentence, in degrees.
    """
    sents = as_sentences(motions)
    rows = []
    for m in sents:
        mx, mn = m.max(axis=0), m.min(axis=0)
        per = np.stack([m.mean(axis=0), m.std(axis=0), mx - mn, mx, mn], axis=1)  # (angle, stat)
        rows.append(per.reshape(-1))
    return np.asarray(rows)


def per_sentence_statistics(motions, *, rate: float = MOTION_RATE) -> dict[str, np.ndarray]:
    """Per-sentence values of the Table I motion statistics (the ANOVA inputs).

    Returns
    -------
    dict of str to ndarray (U,)
        ``std_<angle>`` (mean-removed std, ddof=0, degrees), ``range_<angle>``
        (degrees), ``velocity_mean`` and ``velocity_std`` (deg/s; NaN for a
        one-frame sentence), ``n_frames``.
    """
    sents = as_sentences(motions)
    std = np.array([m.std(axis=0) for m in sents])
    rng = np.array([np.ptp(m, axis=0) for m in sents])
    vel = [velocity_magnitude(m, rate=rate) for m in sents]
    out = {f"std_{a}": std[:, i] for i, a in enumerate(ANGLE_NAMES)}
    out.update({f"range_{a}": rng[:, i] for i, a in enumerate(ANGLE_NAMES)})
    out["velocity_mean"] = np.array([v.mean() if v.size else np.nan for v in vel])
    out["velocity_std"] = np.array([v.std() if v.size else np.nan for v in vel])
    out["n_frames"] = np.array([m.shape[0] for m in sents])
    return out


# ----------------------------------------------------------------------------
# Comparison across emotions
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class TukeyPair:
    """Tukey HSD comparison of two emotions (``diff = mean(a) - mean(b)``)."""

    a: str
    b: str
    diff: float
    p: float
    ci_low: float
    ci_high: float


@dataclasses.dataclass(frozen=True)
class GroupComparison:
    """One-way ANOVA across emotions and Tukey HSD pairs for one statistic.

    Attributes
    ----------
    statistic : str
        Name of the compared per-sentence statistic.
    emotions : tuple of str
        Emotions present, in :data:`EMOTIONS` order.
    n : tuple of int
        Finite values per emotion.
    means : tuple of float
        Mean per emotion (NaN without values).
    F, p : float
        ANOVA statistic and p-value over the emotions with at least two
        values (NaN when fewer than two such emotions, or no variance within
        emotions).
    pairs : tuple of TukeyPair
        Every pair of present emotions; NaN for pairs not testable.
    notes : tuple of str
        What was left out and why.
    """

    statistic: str
    emotions: tuple[str, ...]
    n: tuple[int, ...]
    means: tuple[float, ...]
    F: float
    p: float
    pairs: tuple[TukeyPair, ...]
    notes: tuple[str, ...] = ()


@functools.lru_cache(maxsize=64)
def _studentized_range_quantile(level: float, k: int, df: int) -> float:
    # The quantile costs ~0.1 s of numerical integration; it depends only on
    # (level, k, df), which repeat across the statistics of one corpus.
    from scipy import stats

    return float(stats.studentized_range.ppf(level, k, df))


def _tukey_half_widths(groups: list[np.ndarray], alpha: float) -> np.ndarray:
    """Half widths (k, k) of Tukey-Kramer simultaneous intervals for mean differences.

    Same formula as :meth:`scipy.stats.TukeyHSDResult.confidence_interval`,
    with the studentized-range quantile cached.
    """
    n = np.array([g.size for g in groups], dtype=float)
    df = int(n.sum() - n.size)
    mse = sum(float(np.sum((g - g.mean()) ** 2)) for g in groups) / df
    q = _studentized_range_quantile(1.0 - float(alpha), len(groups), df)
    return q * np.sqrt(mse / 2.0 * (1.0 / n[:, None] + 1.0 / n[None, :]))


def compare_emotions(values, labels, *, statistic: str = "value", alpha: float = 0.05) -> GroupComparison:
    """One-way ANOVA and Tukey HSD of a per-sentence statistic across emotions.

    Parameters
    ----------
    values : array_like, shape (U,)
        One value per sentence; NaN values are left out (and counted in a note).
    labels : sequence of str, length U
        Emotion of each sentence (aliases accepted).
    statistic : str
        Name used in notes and the result.
    alpha : float
        Level of the Tukey confidence intervals (``1 - alpha`` coverage).

    Returns
    -------
    GroupComparison
    """
    from scipy import stats

    if not 0.0 < float(alpha) < 1.0:
        raise InputError(f"alpha: expected a level in (0, 1), got {alpha}")
    v = np.asarray(values, dtype=float)
    if v.ndim != 1:
        raise InputError(f"values: expected a 1-D array of per-sentence values, got shape {v.shape}")
    labs = [normalize_emotion(x, where=f"labels[{i}]") for i, x in enumerate(labels)]
    if len(labs) != v.size:
        raise InputError(f"labels: expected {v.size} labels (one per value), got {len(labs)}")
    present = [e for e in EMOTIONS if e in set(labs)]
    labs_arr = np.asarray(labs, dtype=object)
    notes = []
    n_nan = int(np.sum(~np.isfinite(v)))
    if n_nan:
        notes.append(f"{statistic}: {n_nan} sentence(s) with NaN left out")
    groups = {e: v[(labs_arr == e) & np.isfinite(v)] for e in present}
    usable = [e for e in present if groups[e].size >= 2]
    for e in present:
        if groups[e].size < 2:
            notes.append(f"{statistic}: {e} has {groups[e].size} value(s); it needs 2 for ANOVA and Tukey HSD and is left out")
    F = p = float("nan")
    tukey = None
    if len(usable) < 2:
        notes.append(f"{statistic}: fewer than 2 emotions with 2 or more values; no ANOVA or Tukey HSD")
    else:
        within = sum(float(np.sum((groups[e] - groups[e].mean()) ** 2)) for e in usable)
        scale = max(float(np.max(np.abs(np.concatenate([groups[e] for e in usable])))), np.finfo(float).tiny)
        if within <= (np.finfo(float).eps * scale) ** 2 * sum(groups[e].size for e in usable):
            notes.append(f"{statistic}: no variance within emotions; F and Tukey p undefined")
        else:
            res = stats.f_oneway(*[groups[e] for e in usable])
            F, p = float(res.statistic), float(res.pvalue)
            tukey = stats.tukey_hsd(*[groups[e] for e in usable])
            ci = _tukey_half_widths([groups[e] for e in usable], alpha)
    pairs = []
    for a, b in itertools.combinations(present, 2):
        if tukey is not None and a in usable and b in usable:
            i, j = usable.index(a), usable.index(b)
            diff = float(tukey.statistic[i, j])
            half = float(ci[i, j])
            pairs.append(TukeyPair(a, b, diff, float(tukey.pvalue[i, j]), diff - half, diff + half))
        else:
            diff = float(groups[a].mean() - groups[b].mean()) if groups[a].size and groups[b].size else float("nan")
            pairs.append(TukeyPair(a, b, diff, float("nan"), float("nan"), float("nan")))
    return GroupComparison(
        statistic=str(statistic),
        emotions=tuple(present),
        n=tuple(int(groups[e].size) for e in present),
        means=tuple(float(groups[e].mean()) if groups[e].size else float("nan") for e in present),
        F=F,
        p=p,
        pairs=tuple(pairs),
        notes=tuple(notes),
    )
