"""The six prosodic features from F0 and energy contours."""
from __future__ import annotations

import numpy as np

from bayeshead.data.corpus import PROSODY_RATE


def prosody_features(f0, energy, *, rate: float = PROSODY_RATE) -> np.ndarray:
    """Stack F0, energy and their first and second time derivatives.

    Parameters
    ----------
    f0 : array_like, shape (T,)
        F0 in Hz on a uniform grid (unvoiced frames already interpolated).
    energy : array_like, shape (T,)
        RMS energy in dB on the same grid.
    rate : float
        Frame rate in Hz (derivatives are per second).

    Returns
    -------
    ndarray, shape (T, 6)
        Columns ``f0, energy, df0, denergy, ddf0, ddenergy`` (see
        :data:`bayeshead.data.corpus.PROSODY_FEATURES`). Derivatives are
        central differences (one-sided at the ends, ``numpy.gradient``); a
        one-frame contour has zero derivatives.
    """
    f0 = np.asarray(f0, dtype=float)
    energy = np.asarray(energy, dtype=float)
    if f0.ndim != 1 or energy.shape != f0.shape:
        raise ValueError(f"f0 and energy must be 1-D of equal length, got {f0.shape} and {energy.shape}")
    if f0.size < 2:
        zeros = np.zeros_like(f0)
        return np.column_stack([f0, energy, zeros, zeros, zeros, zeros])
    dt = 1.0 / float(rate)
    contours = np.column_stack([f0, energy])
    first = _gradient(contours, dt)
    out = np.empty((f0.size, 6))
    out[:, :2] = contours
    out[:, 2:4] = first
    out[:, 4:] = _gradient(first, dt)
    return out


def _gradient(f: np.ndarray, dx: float) -> np.ndarray:
    """``numpy.gradient(f, dx, axis=0)`` (uniform spacing, first-order edges; at least two rows).

    The same arithmetic, so the same bits, without numpy.gradient's general
    argument handling: the live stream calls this for a few frames at a time,
    where that handling cost more than the differences.
    """
    out = np.empty_like(f)
    out[1:-1] = (f[2:] - f[:-2]) / (2.0 * dx)
    out[0] = (f[1] - f[0]) / dx
    out[-1] = (f[-1] - f[-2]) / dx
    return out


def n_prosody_frames(n_motion_frames: int) -> int:
    """Number of 60 Hz prosody frames spanning ``n_motion_frames`` at 120 Hz."""
    return -(-int(n_motion_frames) // 2)
