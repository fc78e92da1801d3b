"""Bigram prior over cluster sequences, per emotion (paper Sec. V-A; docs/method/model.md).

From the segment-label sequences of the training utterances of emotion ``e``:

- ``counts[e, k, l]``: number of times a segment of cluster ``k`` is followed
  by one of cluster ``l``. Consecutive segments differ by construction, so
  the diagonal is zero;
- ``initial_counts[e, k]``: number of utterances whose first segment is ``k``.

Estimates are posterior means under a symmetric Dirichlet prior of
concentration ``pseudo_count`` on every allowed entry (``l != k`` for
transitions, every ``k`` for the initial distribution)::

    P(l | k) = (counts[k, l] + beta) / (sum_{m != k} counts[k, m] + (K - 1) beta),  l != k
    P(k)     = (initial[k] + beta) / (sum_m initial[m] + K beta)

The default ``beta = 0.5`` is the Jeffreys prior of a multinomial: it keeps
every observed-zero transition possible without swamping rows with many
counts. The Dirichlet posterior itself (bayeshead.bayes) starts from the same
counts, which stay accessible as ``counts_`` and ``initial_counts_``.
"""
from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np

from bayeshead._errors import BayesheadError, FileFormatError, InputError
from bayeshead.data.emotions import EMOTIONS, normalize_emotion

__all__ = ["BigramModel"]


def _log_normalise(counts: np.ndarray, allowed: np.ndarray, beta: float) -> np.ndarray:
    """log of ``(counts + beta) / row sum`` on allowed entries, -inf elsewhere.

    A row with no counts and ``beta == 0`` is uniform over its allowed entries
    (the limit of ``beta -> 0``) rather than 0/0.
    """
    alpha = np.where(allowed, counts + beta, 0.0)
    empty = alpha.sum(axis=-1, keepdims=True) == 0
    alpha = np.where(empty & allowed, 1.0, alpha)
    total = alpha.sum(axis=-1, keepdims=True)
    out = np.full(alpha.shape, -np.inf)
    np.log(alpha / np.where(total > 0, total, 1.0), out=out, where=alpha > 0)
    return out


class BigramModel:
    """Per-emotion segment-to-segment transition counts and their estimates.

    Parameters
    ----------
    pseudo_count : float
        Dirichlet concentration ``beta >= 0`` added to every allowed entry
        (see the module docstring).

    Attributes
    ----------
    emotions_ : tuple of str
        Emotions seen in ``fit``, in the package order (:data:`EMOTIONS`).
    n_clusters_ : int
        K.
    counts_ : ndarray of int64, shape (E, K, K)
        Transition counts; zero diagonal.
    initial_counts_ : ndarray of int64, shape (E, K)
        First-segment counts.
    log_transmat_ : ndarray, shape (E, K, K)
        log P(next cluster l | cluster k); the diagonal is -inf and every row
        sums to 1 over ``l != k`` (for K = 1 the single entry is -inf: there is
        no other cluster to move to).
    log_initial_ : ndarray, shape (E, K)
        log P(first cluster).
    """

    def __init__(self, pseudo_count: float = 0.5):
        self.pseudo_count = pseudo_count

    def fit(self, label_sequences: Mapping[str, Sequence], *, n_clusters: int) -> BigramModel:
        """Count transitions in the segment-label sequences of each emotion.

        Parameters
        ----------
        label_sequences : mapping
            ``emotion -> sequence of int arrays``, one array of segment labels
            per utterance (e.g. from
            :func:`bayeshead.models.segments.group_label_sequences`).
        n_clusters : int
            K, the codebook size.

        Returns
        -------
        self
        """
        beta = self.pseudo_count
        if isinstance(beta, bool) or not isinstance(beta, numbers.Real) or not np.isfinite(beta) or beta < 0:
            raise InputError(f"pseudo_count: expected a finite number >= 0, got {beta!r}")
        if not isinstance(n_clusters, numbers.Integral) or isinstance(n_clusters, bool) or n_clusters < 1:
            raise InputError(f"n_clusters: expected a positive integer, got {n_clusters!r}")
        k = int(n_clusters)
        by_emotion: dict[str, list[np.ndarray]] = {}
        for key, seqs in label_sequences.items():
            emotion = normalize_emotion(key, where="label_sequences")
            if emotion in by_emotion:
                raise InputError(f"label_sequences: emotion {emotion!r} given twice (as {key!r})")
            by_emotion[emotion] = [self._check_sequence(s, emotion, i, k) for i, s in enumerate(seqs)]
        if not by_emotion:
            raise InputError("label_sequences: expected at least one emotion, got an empty mapping")
        emotions = tuple(e for e in EMOTIONS if e in by_emotion)
        counts = np.zeros((len(emotions), k, k), dtype=np.int64)
        initial = np.zeros((len(emotions), k), dtype=np.int64)
        for i, emotion in enumerate(emotions):
            for seq in by_emotion[emotion]:
                if seq.size == 0:
                    continue
                initial[i, seq[0]] += 1
                np.add.at(counts[i], (seq[:-1], seq[1:]), 1)
        self._set(emotions, counts, initial)
        return self

    @staticmethod
    def _check_sequence(seq, emotion: str, index: int, k: int) -> np.ndarray:
        where = f"label_sequences[{emotion!r}][{index}]"
        arr = np.asarray(seq)
        if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
            raise InputError(f"{where}: expected a 1-D array of integer labels, got {arr.dtype} of shape {arr.shape}")
        arr = arr.astype(np.int64)
        if arr.size and (arr.min() < 0 or arr.max() >= k):
            raise InputError(f"{where}: labels must be in [0, {k}), got range [{arr.min()}, {arr.max()}]")
        if np.any(arr[1:] == arr[:-1]):
            raise InputError(
                f"{where}: consecutive labels repeat; expected segment labels (one per run), not frame labels"
            )
        return arr

    def _set(self, emotions, counts, initial) -> None:
        k = counts.shape[-1]
        beta = float(self.pseudo_count)
        off_diagonal = ~np.eye(k, dtype=bool)
        self.emotions_ = tuple(emotions)
        self.n_clusters_ = k
        self.counts_ = counts
        self.initial_counts_ = initial
        self.log_transmat_ = _log_normalise(counts.astype(np.float64), off_diagonal, beta)
        self.log_initial_ = _log_normalise(initial.astype(np.float64), np.ones(k, dtype=bool), beta)

    def _check_fitted(self) -> None:
        if not hasattr(self, "counts_"):
            raise BayesheadError("BigramModel: not fitted yet; call fit(...) first")

    def _index(self, emotion: str) -> int:
        self._check_fitted()
        name = normalize_emotion(emotion, where="emotion")
        if name not in self.emotions_:
            raise InputError(f"emotion: {name!r} was not in the training data; fitted: {', '.join(self.emotions_)}")
        return self.emotions_.index(name)

    def log_transmat(self, emotion: str) -> np.ndarray:
        """log P(next cluster | cluster) of one emotion, shape (K, K)."""
        i = self._index(emotion)
        return self.log_transmat_[i]

    def log_initial(self, emotion: str) -> np.ndarray:
        """log P(first cluster) of one emotion, shape (K,)."""
        i = self._index(emotion)
        return self.log_initial_[i]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (for ``np.savez``; load with ``allow_pickle=False``)."""
        self._check_fitted()
        return {
            "emotion_codes": np.array([EMOTIONS.index(e) for e in self.emotions_], dtype=np.int64),
            "pseudo_count": np.array(float(self.pseudo_count)),
            "counts": self.counts_.copy(),
            "initial_counts": self.initial_counts_.copy(),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> BigramModel:
        """Rebuild a fitted model from :meth:`to_arrays` output."""
        try:
            codes = np.asarray(arrays["emotion_codes"])
            beta = float(np.asarray(arrays["pseudo_count"]))
            counts = np.asarray(arrays["counts"])
            initial = np.asarray(arrays["initial_counts"])
        except KeyError as exc:
            raise FileFormatError(f"bigram arrays: missing {exc.args[0]!r}") from None
        e = codes.shape[0] if codes.ndim == 1 else -1
        ok = (
            codes.ndim == 1
            and np.issubdtype(codes.dtype, np.integer)
            and np.all((codes >= 0) & (codes < len(EMOTIONS)))
            and counts.ndim == 3
            and counts.shape[0] == e
            and counts.shape[1] == counts.shape[2]
            and initial.shape == counts.shape[:2]
            and np.issubdtype(counts.dtype, np.integer)
            and np.issubdtype(initial.dtype, np.integer)
            and np.all(counts >= 0)
            and np.all(initial >= 0)
            and np.all(np.diagonal(counts, axis1=1, axis2=2) == 0)
            and np.isfinite(beta)
            and beta >= 0
        )
        if not ok:
            raise FileFormatError("bigram arrays: inconsistent shapes, dtypes or values")
        model = cls(pseudo_count=beta)
        model._set(tuple(EMOTIONS[c] for c in codes.tolist()), counts.astype(np.int64), initial.astype(np.int64))
        return model
