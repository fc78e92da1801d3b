"""How well head motion alone tells the emotions apart: Fisher LDA, leave-one-out.

Paper Sec. IV: the 15 sentence-level features of
:func:`bayeshead.analysis.statistics.sentence_features` (mean, std, range,
max, min of each angle) are classified with Fisher's linear discriminant
(scikit-learn :class:`~sklearn.discriminant_analysis.LinearDiscriminantAnalysis`,
SVD solver, class priors from the training fold) under leave-one-out cross
validation. The paper reports 65.5 % on average, chance being 25 %.

The range feature is exactly max - min, so the within-class scatter is always
singular; the SVD solver works in the span of the data (rank decided by its
``tol``), which is the Fisher discriminant of the 12 independent features.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from bayeshead._errors import InputError
from bayeshead.analysis.statistics import AnalysisWarning
from bayeshead.data.emotions import EMOTIONS, normalize_emotion


@dataclasses.dataclass(frozen=True, eq=False)
class DiscriminantResult:
    """Leave-one-out recognition of the emotions.

    Attributes
    ----------
    labels : tuple of str
        Emotions present, in :data:`EMOTIONS` order (rows and columns of
        ``confusion``).
    n_sentences : ndarray (k,) int
        Sentences per emotion.
    confusion : ndarray (k, k) float
        Counts, rows true emotion, columns predicted; a row is NaN for an
        emotion that could not be analysed (fewer than 2 sentences).
    recognition : ndarray (k,)
        Fraction of each emotion's sentences recognised (NaN when not analysed).
    average : float
        Mean of ``recognition`` over the analysed emotions (the paper's
        "average"); NaN when nothing could be analysed.
    accuracy : float
        Fraction of analysed sentences recognised.
    predicted : tuple of (str or None)
        Leave-one-out prediction per sentence, None when not analysed.
    notes : tuple of str
        Why something is NaN.
    """

    labels: tuple[str, ...]
    n_sentences: np.ndarray
    confusion: np.ndarray
    recognition: np.ndarray
    average: float
    accuracy: float
    predicted: tuple[str | None, ...]
    notes: tuple[str, ...] = ()


def _nan_result(labels, counts, u, notes) -> DiscriminantResult:
    k = len(labels)
    return DiscriminantResult(
        labels=tuple(labels),
        n_sentences=np.asarray(counts, dtype=int),
        confusion=np.full((k, k), np.nan),
        recognition=np.full(k, np.nan),
        average=float("nan"),
        accuracy=float("nan"),
        predicted=(None,) * u,
        notes=tuple(notes),
    )


def lda_leave_one_out(features, labels, *, tol: float = 1e-4) -> DiscriminantResult:
    """Fisher LDA with leave-one-out cross validation.

    Parameters
    ----------
    features : array_like, shape (U, f)
        One row of features per sentence, finite.
    labels : sequence of str, length U
        Emotion per sentence (aliases accepted).
    tol : float
        Rank threshold of the LDA SVD solver (scikit-learn's ``tol``).

    Returns
    -------
    DiscriminantResult
        Emotions with fewer than 2 sentences are not analysed (their
        sentences are left out of training and testing; NaN row and rate, and
        a note). With fewer than 2 analysable emotions, or no feature
        varying within emotions, everything is NaN with a note.
    """
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    x = np.asarray(features, dtype=float)
    if x.ndim != 2:
        raise InputError(f"features: expected shape (U, n_features), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InputError("features: has NaN or inf values")
    labs = [normalize_emotion(e, where=f"labels[{i}]") for i, e in enumerate(labels)]
    if len(labs) != x.shape[0]:
        raise InputError(f"labels: expected {x.shape[0]} labels (one per sentence), got {len(labs)}")
    present = [e for e in EMOTIONS if e in set(labs)]
    y = np.array([present.index(e) for e in labs], dtype=int)
    counts = np.bincount(y, minlength=len(present))
    notes = []
    keep_class = counts >= 2
    for e, c in zip(present, counts):
        if c < 2:
            notes.append(f"LDA: {e} has {c} sentence; leave-one-out needs 2 per emotion, so it is not analysed")
    use = keep_class[y] if len(present) else np.zeros(0, dtype=bool)
    if int(keep_class.sum()) < 2:
        notes.append("LDA: fewer than 2 emotions with 2 or more sentences; recognition undefined")
        return _nan_result(present, counts, x.shape[0], notes)
    xu, yu = x[use], y[use]
    means = np.array([xu[yu == c].mean(axis=0) for c in range(len(present)) if keep_class[c]])
    resid = xu - means[np.searchsorted(np.flatnonzero(keep_class), yu)]
    if not np.any(np.abs(resid) > 1e3 * np.finfo(float).eps * (1.0 + np.abs(xu))):
        notes.append("LDA: no feature varies within emotions; the discriminant is undefined")
        return _nan_result(present, counts, x.shape[0], notes)

    idx = np.flatnonzero(use)
    pred = np.full(x.shape[0], -1, dtype=int)
    failed = 0
    for i in idx:
        train = idx[idx != i]
        lda = LinearDiscriminantAnalysis(solver="svd", tol=tol)
        try:
            with warnings.catch_warnings():
                # Collinearity is expected (range = max - min); the solver handles it.
                warnings.filterwarnings("ignore", message=".*collinear.*")
                lda.fit(x[train], y[train])
                pred[i] = int(lda.predict(x[i : i + 1])[0])
        except (ValueError, IndexError, np.linalg.LinAlgError) as exc:  # degenerate training fold
            failed += 1
            last = exc
    if failed:
        notes.append(f"LDA: {failed} leave-one-out fold(s) could not be fitted ({last}); counted as not recognised")
        warnings.warn(notes[-1], AnalysisWarning, stacklevel=2)

    k = len(present)
    confusion = np.zeros((k, k))
    ok = use & (pred >= 0)
    np.add.at(confusion, (y[ok], pred[ok]), 1.0)
    confusion[~keep_class] = np.nan
    recognition = np.full(k, np.nan)
    recognition[keep_class] = np.array([np.sum(pred[y == c] == c) / counts[c] for c in np.flatnonzero(keep_class)])
    return DiscriminantResult(
        labels=tuple(present),
        n_sentences=counts.astype(int),
        confusion=confusion,
        recognition=recognition,
        average=float(np.mean(recognition[keep_class])),
        accuracy=float(np.mean(pred[use] == y[use])),
        predicted=tuple(present[p] if p >= 0 else None for p in pred),
        notes=tuple(notes),
    )
