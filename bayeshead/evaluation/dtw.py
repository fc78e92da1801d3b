"""Dynamic time warping of two renditions of a sentence (paper Sec. VII, Fig. 8).

The renditions are aligned on their (z-normalised) prosody with dtw-python;
the alignment is then applied to the head motion of one rendition so that it
follows the timing of the other -- the paper's mismatched stimuli (speech of
one emotion with head motion of another).
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Slerp

from bayeshead._errors import InputError
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE
from bayeshead.geometry.rotations import euler_to_rotation, rotation_to_euler, unwrap_degrees


@dataclasses.dataclass(frozen=True)
class Alignment:
    """A DTW alignment of sequence ``a`` (reference timing) with ``b``.

    Attributes
    ----------
    index_a, index_b : ndarray (L,)
        The optimal path (monotone, from (0, 0) to (Ta-1, Tb-1)).
    distance : float
        Accumulated cost along the path.
    warp : ndarray (Ta,)
        For each frame of ``a``, the (fractional) frame of ``b`` aligned with it
        (mean of the matched frames).
    """

    index_a: np.ndarray
    index_b: np.ndarray
    distance: float
    warp: np.ndarray


def _zscore(x):
    x = np.asarray(x, float)
    sd = x.std(axis=0)
    return (x - x.mean(axis=0)) / np.where(sd > 0, sd, 1.0)


def dtw_align(prosody_a, prosody_b, *, normalize: bool = True, step_pattern: str = "symmetric2") -> Alignment:
    """Align two feature sequences ``(Ta, D)`` and ``(Tb, D)`` (e.g. prosody at 60 Hz)."""
    import dtw as dtw_lib

    a = np.asarray(prosody_a, float)
    b = np.asarray(prosody_b, float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise InputError(f"dtw_align: expected (Ta, D) and (Tb, D) arrays, got {a.shape} and {b.shape}")
    if a.shape[0] < 2 or b.shape[0] < 2:
        raise InputError(f"dtw_align: need at least 2 frames in each sequence, got {a.shape[0]} and {b.shape[0]}")
    if normalize:
        a, b = _zscore(a), _zscore(b)
    res = dtw_lib.dtw(a, b, step_pattern=step_pattern, keep_internals=False)
    ia, ib = np.asarray(res.index1, int), np.asarray(res.index2, int)
    sums = np.bincount(ia, weights=ib, minlength=a.shape[0])
    counts = np.bincount(ia, minlength=a.shape[0])
    return Alignment(ia, ib, float(res.distance), sums / counts)


def warp_motion(motion_b, alignment: Alignment, *, n_frames: int | None = None,
                motion_rate: float = MOTION_RATE, feature_rate: float = PROSODY_RATE) -> np.ndarray:
    """Head motion of rendition ``b`` re-timed to follow rendition ``a``.

    Parameters
    ----------
    motion_b : (Tb_motion, 3) degrees at ``motion_rate``
    alignment : from :func:`dtw_align` on features at ``feature_rate``
    n_frames : output length at ``motion_rate`` (default: the duration of ``a``)

    Returns
    -------
    (n_frames, 3) degrees: at time t of ``a``, the pose of ``b`` at the aligned
    time w(t), interpolated on the rotation group.
    """
    mb = np.asarray(motion_b, float)
    if mb.ndim != 2 or mb.shape[1] != 3 or mb.shape[0] < 2:
        raise InputError(f"motion_b: expected (T, 3) with T >= 2, got {mb.shape}")
    ta = alignment.warp.shape[0]
    if n_frames is None:
        n_frames = int(round(ta * motion_rate / feature_rate))
    t_out = np.arange(n_frames) / motion_rate
    t_b = np.interp(t_out * feature_rate, np.arange(ta), alignment.warp) / feature_rate
    times_b = np.arange(mb.shape[0]) / motion_rate
    t_b = np.clip(t_b, 0.0, times_b[-1])
    rot = Slerp(times_b, euler_to_rotation(mb))(t_b)
    return unwrap_degrees(rotation_to_euler(rot), axis=0)
