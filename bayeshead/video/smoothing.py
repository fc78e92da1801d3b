"""Jitter filter for head angles tracked frame by frame: a short centred Savitzky-Golay filter.

MediaPipe's pose wobbles by a few hundredths of a degree from frame to frame
on a still face with camera noise (measured on the shipped CREMA-D clip:
0.023, 0.014 and 0.007 degrees standard deviation of the frame-to-frame
change of pitch, yaw and roll), against 0.1-0.5 degrees of real motion of a
calm speaker. A centred Savitzky-Golay filter (local least-squares
polynomial of degree :data:`POLYORDER`, window :data:`DEFAULT_WINDOW_S`)
halves that noise (to 0.010, 0.008, 0.004 degrees) and, being symmetric,
adds no lag: it passes any quadratic motion through unchanged, so the onset
and peak of a nod stay where they were (measured: a 10 degree roll step is
half-way 2.7 ms later than unfiltered, a tenth of a frame). The
measurements are tests in ``tests/test_video_pose.py``.
"""
from __future__ import annotations

import numpy as np

from bayeshead._errors import InputError

SMOOTHERS = ("savgol", "none")
"""Names accepted by ``smooth=`` (None means ``"none"``)."""
DEFAULT_WINDOW_S = 0.2
"""Default window of the filter in seconds (7 frames at 29.97 fps, 5 at 25 fps)."""
POLYORDER = 2


def window_frames(window_s: float, frame_interval: float) -> int:
    """Odd number of frames spanning about ``window_s`` seconds; 1 (no filtering) if that is too few for the polynomial."""
    n = int(round(float(window_s) / float(frame_interval)))
    if n % 2 == 0:
        n += 1
    return n if n > POLYORDER else 1


def check_smooth(smooth, window_s) -> str:
    """Canonical smoother name; raises :class:`InputError` for an unknown one or a bad window."""
    name = "none" if smooth in (None, False) else str(smooth).strip().lower()
    if name not in SMOOTHERS:
        raise InputError(f"smooth: unknown filter {smooth!r}; expected one of {', '.join(SMOOTHERS)} (or None)")
    w = float(window_s)
    if not np.isfinite(w) or w <= 0:
        raise InputError(f"smooth_window: expected a positive number of seconds, got {window_s!r}")
    return name


def smooth_angles(angles, times, *, smooth: str | None = "savgol", window_s: float = DEFAULT_WINDOW_S) -> np.ndarray:
    """Angles ``(N, 3)`` filtered along time (a copy; unchanged for ``smooth="none"``).

    The frames are taken as evenly spaced at their median interval (video
    frame rates vary little; a variable-rate file is filtered per frame).
    A clip shorter than the window is filtered with the longest odd window
    that fits, and not at all below :data:`POLYORDER` + 1 frames.
    """
    from scipy.signal import savgol_filter

    name = check_smooth(smooth, window_s)
    a = np.array(angles, dtype=float, copy=True)
    t = np.asarray(times, dtype=float)
    if name == "none" or a.shape[0] < POLYORDER + 2:
        return a
    dt = float(np.median(np.diff(t)))
    n = window_frames(window_s, dt)
    if n > a.shape[0]:
        n = a.shape[0] if a.shape[0] % 2 == 1 else a.shape[0] - 1
    if n <= POLYORDER:
        return a
    return savgol_filter(a, n, POLYORDER, axis=0, mode="interp")
