"""First canonical correlation, and its per-sentence use between head motion and prosody.

The first canonical correlation of ``X (T, p)`` and ``Y (T, q)`` is the
largest Pearson correlation between a linear combination of the columns of X
and one of the columns of Y. It is computed without forming covariance
matrices: centre both, take an orthonormal basis of each column space from
the SVD of the column-standardised data (rank decided relative to the
largest singular value), and the answer is the largest singular value of
``Qx^T Qy`` (Bjorck and Golub 1973). Standardising the columns first makes
the rank decision independent of the columns' units (F0 in Hz beside
energy accelerations in dB/s^2).

Degenerate input never raises and never emits numpy RuntimeWarnings:

- X or Y constant (no column varies) -> NaN with :class:`AnalysisWarning`;
- some columns constant or linearly dependent -> the correlation of the
  column spans (what R's ``cancor`` computes), with an
  :class:`AnalysisWarning` saying which rank was used;
- too few frames (``T - 1 < rank(X) + rank(Y)``: the centred spans must
  intersect, so the correlation is identically 1) -> NaN with a warning.

Head motion (120 Hz) is brought to the prosody rate (60 Hz) by averaging the
pair of motion frames ``2i, 2i+1`` that prosody frame ``i`` covers (a box
filter before decimation, so the 60 Hz signal is not aliased; an odd final
frame stands alone). See :func:`bayeshead.features.derivatives.n_prosody_frames`.
"""
from __future__ import annotations

import warnings

import numpy as np

from bayeshead._errors import InputError
from bayeshead.analysis.statistics import AnalysisWarning


def _as_matrix(a, name: str) -> np.ndarray:
    m = np.asarray(a, dtype=float)
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2:
        raise InputError(f"{name}: expected a (T, p) array, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise InputError(f"{name}: has NaN or inf values")
    return m


def _span_basis(m: np.ndarray) -> np.ndarray:
    """Orthonormal basis (T, r) of the centred column space of ``m`` (r may be 0)."""
    t, p = m.shape
    centred = m - m.mean(axis=0)
    norms = np.linalg.norm(centred, axis=0)
    # A column is constant when centring leaves only rounding error of its values.
    raw = np.linalg.norm(m, axis=0)
    varying = norms > max(t, p) * np.finfo(float).eps * raw
    if not np.any(varying):
        return np.zeros((t, 0))
    scaled = centred[:, varying] / norms[varying]
    u, s, _ = np.linalg.svd(scaled, full_matrices=False)
    rank = int(np.sum(s > max(t, p) * np.finfo(float).eps * s[0]))
    return u[:, :rank]


def first_canonical_correlation(X, Y, *, where: str = "") -> float:
    """First canonical correlation between two multivariate signals.

    Parameters
    ----------
    X : array_like, shape (T, p) or (T,)
    Y : array_like, shape (T, q) or (T,)
        Same number of frames, finite.
    where : str
        Prefix of warning messages (e.g. the utterance id).

    Returns
    -------
    float
        In [0, 1]; NaN (with :class:`AnalysisWarning`) when undefined.

    Raises
    ------
    InputError
        If the shapes do not match or values are not finite.
    """
    x, y = _as_matrix(X, "X"), _as_matrix(Y, "Y")
    if x.shape[0] != y.shape[0]:
        raise InputError(f"X and Y: expected the same number of frames, got {x.shape[0]} and {y.shape[0]}")
    pre = f"{where}: " if where else ""
    t = x.shape[0]
    if t < 2:
        warnings.warn(f"{pre}canonical correlation needs at least 2 frames, got {t}; returning NaN", AnalysisWarning, stacklevel=2)
        return float("nan")
    qx, qy = _span_basis(x), _span_basis(y)
    for q, name in ((qx, "X"), (qy, "Y")):
        if q.shape[1] == 0:
            warnings.warn(f"{pre}{name} is constant; canonical correlation undefined, returning NaN", AnalysisWarning, stacklevel=2)
            return float("nan")
    if t - 1 < qx.shape[1] + qy.shape[1]:
        warnings.warn(
            f"{pre}{t} frames are too few for ranks {qx.shape[1]} + {qy.shape[1]} "
            "(the correlation would be 1 by construction); returning NaN",
            AnalysisWarning,
            stacklevel=2,
        )
        return float("nan")
    for q, name, p in ((qx, "X", x.shape[1]), (qy, "Y", y.shape[1])):
        if q.shape[1] < p:
            warnings.warn(
                f"{pre}{name} has rank {q.shape[1]} of {p} columns (constant or dependent columns); "
                "correlation computed on its column span",
                AnalysisWarning,
                stacklevel=2,
            )
    s = np.linalg.svd(qx.T @ qy, compute_uv=False)
    return float(min(max(s[0], 0.0), 1.0))


def motion_at_prosody_rate(motion) -> np.ndarray:
    """Head motion at 60 Hz: the mean of each pair of 120 Hz frames.

    Parameters
    ----------
    motion : array_like, shape (T, 3)

    Returns
    -------
    ndarray, shape (ceil(T / 2), 3)
        Row ``i`` is the mean of frames ``2i`` and ``2i+1`` (frame ``2i`` alone
        for the last row when T is odd).
    """
    m = np.asarray(motion, dtype=float)
    if m.ndim != 2:
        raise InputError(f"motion: expected shape (T, 3), got {m.shape}")
    t = m.shape[0]
    half = t // 2
    pairs = 0.5 * (m[0 : 2 * half : 2] + m[1 : 2 * half : 2])
    return np.concatenate([pairs, m[2 * half :]], axis=0) if t % 2 else pairs


def motion_prosody_cca(motion, prosody, *, utterance_id: str = "utterance") -> float:
    """First canonical correlation between one sentence's head motion and prosody.

    Parameters
    ----------
    motion : array_like, shape (T, 3)
        Degrees at 120 Hz.
    prosody : array_like, shape (T', 6)
        Prosody at 60 Hz.
    utterance_id : str
        Named in errors and warnings.

    Returns
    -------
    float
        NaN (with :class:`AnalysisWarning`) when undefined.

    Raises
    ------
    InputError
        If the motion at 60 Hz and the prosody differ by more than one frame
        (a one-frame difference is rounding at the sentence end; the longer
        signal is cut).
    """
    m60 = motion_at_prosody_rate(motion)
    o = _as_matrix(prosody, f"utterance {utterance_id}: prosody")
    if abs(m60.shape[0] - o.shape[0]) > 1:
        raise InputError(
            f"utterance {utterance_id}: head motion has {np.asarray(motion).shape[0]} frames at 120 Hz "
            f"({m60.shape[0]} at 60 Hz) but prosody has {o.shape[0]} frames at 60 Hz; expected them to match within one frame"
        )
    n = min(m60.shape[0], o.shape[0])
    return first_canonical_correlation(m60[:n], o[:n], where=f"utterance {utterance_id}")
