"""Resampling head motion to 120 Hz on the rotation group."""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import euler_to_rotation, rotation_to_euler, unwrap_degrees


MAX_MOTION_SECONDS = 4 * 3600.0
"""Longest head-motion recording accepted (s). One utterance is seconds long; a
span of hours means time stamps in another unit, and resampling days of
"motion" to 120 Hz would exhaust memory."""


def check_times(times, *, where: str) -> np.ndarray:
    """Validate time stamps: finite, strictly increasing, at least two, spanning
    at most :data:`MAX_MOTION_SECONDS`.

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
    span = t[-1] - t[0]
    if span > MAX_MOTION_SECONDS:
        raise InputError(
            f"{where}: time stamps span {span:.6g} s (from {t[0]:.6g} to {t[-1]:.6g}); expected one "
            f"utterance of at most {MAX_MOTION_SECONDS / 3600:g} h, with times in seconds"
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


def warn_if_implausible_degrees(angles, *, where: str) -> None:
    """Warn when an angle goes beyond +-360 degrees: no head turns more than a full
    turn, so the file is likely in another unit (e.g. hundredths of a degree) or
    accumulates a tracker's drift. Angles within a turn (0..360 or -180..180,
    with wraps) are read as rotations and are fine."""
    a = np.asarray(angles, dtype=float).reshape(-1, 3)
    if a.size == 0:
        return
    peak = np.nanmax(np.abs(a), axis=0)
    bad = np.flatnonzero(peak > 360.0)
    if bad.size:
        names = ("pitch", "yaw", "roll")
        k = int(bad[np.argmax(peak[bad])])
        warnings.warn(
            f"{where}: {names[k]} reaches {peak[k]:.0f} degrees, beyond +-360 degrees: "
            "is the unit right? bayeshead expects degrees",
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
    if n_out < 2:
        raise InputError(
            f"{where}: motion lasts {t[-1] - t[0]:.3g} s, less than one frame at {rate:g} Hz; "
            "expected at least 2 frames after resampling"
        )
    step = float(np.median(np.diff(t)))
    if step > 1.0:
        warnings.warn(
            f"{where}: frames are {step:.3g} s apart (median): are the time stamps in milliseconds? "
            "bayeshead expects seconds",
            BayesheadWarning,
            stacklevel=2,
        )
    grid = t[0] + np.arange(n_out) / rate
    grid[-1] = min(grid[-1], t[-1])
    rot = euler_to_rotation(a)
    out = rotation_to_euler(Slerp(t, rot)(grid))
    return unwrap_degrees(out, axis=0)


def rotations_at(angles, times, *, rate: float = MOTION_RATE) -> Rotation:
    """The rotations of a uniformly sampled take at arbitrary times.

    Spherical-linear between the neighbouring samples (sample ``j`` at
    ``j / rate`` s), held before the first and after the last.

    Parameters
    ----------
    angles : ndarray, shape (T, 3)
        (pitch, yaw, roll) in degrees, T >= 1 (checked by the caller).
    times : array_like, shape (N,)
        Seconds.
    """
    rot = euler_to_rotation(angles)
    t = np.asarray(times, dtype=float).reshape(-1)
    if len(rot) == 1:
        return rot[np.zeros(t.size, dtype=int)]
    knots = np.arange(len(rot)) / float(rate)
    return Slerp(knots, rot)(np.clip(t, 0.0, knots[-1]))


def rotations_to_euler_track(rot: Rotation) -> np.ndarray:
    """Euler angles (T, 3) in degrees of a rotation track, unwrapped in time."""
    return unwrap_degrees(rotation_to_euler(rot), axis=0)
