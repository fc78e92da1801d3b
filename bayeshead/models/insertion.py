"""The insertion term of the composite decoder, fitted to a segment rate (DESIGN.md §9).

In connected-word recognition a log weight added at every word boundary (the
word insertion penalty, or bonus) trades deletions for insertions. Here the
"words" are pose-cluster segments: :class:`~bayeshead.models.composite.CompositeHMM`
adds ``insertion`` to the log weight of every cluster change. Its Viterbi
paths on the training sentences of the paper's decoder have far fewer
segments than the codebook segmentation of the recorded motion;
:func:`fit_insertion` finds, by bisection, the insertion at which the mean
number of decoded segments per second over a set of sentences equals a
target (the recordings' rate).

Bisection is valid because the number of segments ``n(p)`` of the Viterbi
path is non-decreasing in the insertion ``p``: if ``c1`` is optimal at ``p1``
and ``c2`` at ``p2 > p1``, adding the two optimality inequalities
``W(c1) + p1 n(c1) >= W(c2) + p1 n(c2)`` and
``W(c2) + p2 n(c2) >= W(c1) + p2 n(c1)`` gives
``(p2 - p1) (n(c2) - n(c1)) >= 0``; so is the mean over sentences.
"""
from __future__ import annotations

import dataclasses
import numbers
from collections.abc import Sequence

import numpy as np

from bayeshead._errors import InputError

__all__ = ["InsertionFit", "fit_insertion", "segments_per_second"]

DEFAULT_BOUNDS = (-10.0, 40.0)
"""Search interval of the insertion (nats per cluster change)."""


@dataclasses.dataclass(frozen=True)
class InsertionFit:
    """Result of :func:`fit_insertion`.

    Attributes
    ----------
    insertion : float
        Log weight per cluster change (nats).
    target_rate : float
        The segments per second aimed at.
    rate : float
        Mean segments per second of the Viterbi paths at ``insertion``.
    """

    insertion: float
    target_rate: float
    rate: float


def segments_per_second(labels, *, rate: float = 60.0) -> float:
    """Segments of constant label per second of a label path at ``rate`` Hz."""
    lab = np.asarray(labels)
    if lab.ndim != 1 or lab.size == 0:
        raise InputError(f"labels: expected a non-empty 1-D label path, got shape {lab.shape}")
    return (1 + int(np.count_nonzero(np.diff(lab)))) / (lab.size / float(rate))


def fit_insertion(
    composite,
    log_emissions: Sequence,
    target_rate: float,
    *,
    rate: float = 60.0,
    bounds: tuple[float, float] = DEFAULT_BOUNDS,
    n_iter: int = 20,
) -> InsertionFit:
    """Insertion at which the Viterbi paths have ``target_rate`` segments per second on average.

    Parameters
    ----------
    composite : CompositeHMM
        The decoder; its own ``insertion`` is replaced.
    log_emissions : sequence of array_like (T_u, K, S)
        Emission log-likelihoods of the sentences.
    target_rate : float > 0
        Segments per second to match (the mean over sentences of each
        sentence's rate).
    rate : float
        Frame rate of the emissions in Hz.
    bounds : (float, float)
        Search interval; the nearer end is returned when the target lies
        outside the rates reachable within it.
    n_iter : int
        Bisection steps (the interval shrinks by ``2 ** n_iter``).

    Returns
    -------
    InsertionFit
    """
    if not log_emissions:
        raise InputError("log_emissions: expected at least one sentence, got none")
    if isinstance(target_rate, bool) or not isinstance(target_rate, numbers.Real) or not (0 < target_rate < np.inf):
        raise InputError(f"target_rate: expected a finite number > 0 (segments per second), got {target_rate!r}")
    lo, hi = (float(b) for b in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise InputError(f"bounds: expected finite (low, high) with low < high, got {bounds!r}")
    if isinstance(n_iter, bool) or not isinstance(n_iter, numbers.Integral) or n_iter < 1:
        raise InputError(f"n_iter: expected an integer >= 1, got {n_iter!r}")

    def mean_rate(p: float) -> float:
        c = dataclasses.replace(composite, insertion=p)
        return float(np.mean([segments_per_second(c.viterbi(em).clusters, rate=rate) for em in log_emissions]))

    r_lo, r_hi = mean_rate(lo), mean_rate(hi)
    if r_lo >= target_rate:
        return InsertionFit(lo, float(target_rate), r_lo)
    if r_hi <= target_rate:
        return InsertionFit(hi, float(target_rate), r_hi)
    for _ in range(int(n_iter)):
        mid = 0.5 * (lo + hi)
        if mean_rate(mid) < target_rate:
            lo = mid
        else:
            hi = mid
    p = 0.5 * (lo + hi)
    return InsertionFit(p, float(target_rate), mean_rate(p))
