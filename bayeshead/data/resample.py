"""Resampling head motion to 120 Hz on the rotation group."""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import euler_to_rotation, rotation_to_euler, unwrap_degrees


def check_times(times, *, where: str) -> np.ndarray:
    """Validate time stamps: finite, strictly increasing, at least two.

    Errors name ``where`` and the 1-based data row of the first bad stamp.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"{where}: need at least 2 frames of motion, got {t.size}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"{where}: row {bad[0] + 1}: time stamp {t[bad[0]]} is not finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        kind = "duplicated" if dt[i - 1] == 0 else "decreasing"
        raise InputError(
            f"{where}: row {i + 1}: time stamp {t[i]} is {kind} (previous {t[i - 1]}); "
            "expected strictly increasing times in seconds"
        )
    return t


def warn_if_radians(angles, *, where: str) -> None:
    """Warn when angles meant as degrees look like radians: every angle within
    +-pi and the take moving, but by less than 0.6 units (a head that moves by
    less than 0.6 degrees in a whole take is implausible; a constant pose is not
    flagged)."""
    a = np.asarray(angles, dtype=float)
    if a.size == 0:
        return
    span = np.nanmax(np.ptp(a, axis=0))
    if np.nanmax(np.abs(a)) <= np.pi and 0 < span < 0.6:
        warnings.warn(
            f"{where}: head angles span at most {span:.3g} and stay within +-pi: "
            "are they radians? bayeshead expects degrees",
            BayesheadWarning,
            stacklevel=3,
        )


def resample_rotations(times, angles, *, rate: float = MOTION_RATE, where: str = "motion") -> np.ndarray:
    """Resample Euler angles at arbitrary, possibly irregular times onto a uniform grid.

    Interpolation is spherical-linear between neighbouring samples (scipy
    ``Slerp``), so it acts on rotations rather than on each angle separately,
    and 360-degree wraps in the input do not produce spurious spins.

    Parameters
    ----------
    times : array_like, shape (N,)
        Strictly increasing time stamps in seconds. The first stamp is taken as
        the start of the utterance (t = 0 of the output).
    angles : array_like, shape (N, 3)
        (pitch, yaw, roll) in degrees, package convention.
    rate : float
        Output rate in Hz.

    Returns
    -------
    ndarray, shape (M, 3)
        Angles in degrees at ``t0 + j / rate`` for ``j = 0 .. floor((t_end - t0) * rate)``,
        unwrapped so that no angle jumps by 360 degrees.
    """
    t = check_times(times, where=where)
    a = np.asarray(angles, dtype=float)
    if a.shape != (t.size, 3):
        raise InputError(f"{where}: angles must have shape ({t.size}, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        row = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0]) + 1
        raise InputError(f"{where}: row {row}: angle is NaN or inf; expected finite degrees")
    n_out = int(np.floor((t[-1] - t[0]) * rate + 1e-9)) + 1
    grid = t[0] + np.arange(n_out) / rate
    grid[-1] = min(grid[-1], t[-1])
    rot = euler_to_rotation(a)
    out = rotation_to_euler(Slerp(t, rot)(grid))
    return unwrap_degrees(out, axis=0)


def rotations_to_euler_track(rot: Rotation) -> np.ndarray:
    """Euler angles (T, 3) in degrees of a rotation track, unwrapped in time."""
    return unwrap_degrees(rotation_to_euler(rot), axis=0)
