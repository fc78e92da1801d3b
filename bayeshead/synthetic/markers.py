"""Synthetic 3-D facial markers: a rigid face-like template moved by the head pose.

Head coordinates (mm) have their origin at the head's centre of rotation
(between the ears), ``y`` up, ``z`` out of the face and ``x = y x z``
toward the speaker's left ear, so that the package's rotation convention
(:mod:`bayeshead.geometry.rotations`: pitch about x, yaw about y, roll about
z) applies directly: a marker ``v`` is at ``R(pitch, yaw, roll) @ v + p_t``
in the world, ``p_t`` the head translation. Index 0 is the nose tip, the
marker the pose estimation centres on (docs/method/data.md).
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import euler_to_matrix

_TEMPLATE = (
    ("nose_tip", 0.0, 5.0, 105.0),
    ("nose_bridge", 0.0, 32.0, 92.0),
    ("nostril_left", 12.0, -2.0, 95.0),
    ("nostril_right", -12.0, -2.0, 95.0),
    ("forehead_left", 30.0, 70.0, 82.0),
    ("forehead_right", -30.0, 70.0, 82.0),
    ("forehead_centre", 0.0, 75.0, 88.0),
    ("brow_inner_left", 15.0, 45.0, 90.0),
    ("brow_inner_right", -15.0, 45.0, 90.0),
    ("brow_outer_left", 40.0, 45.0, 75.0),
    ("brow_outer_right", -40.0, 45.0, 75.0),
    ("eye_outer_left", 42.0, 30.0, 70.0),
    ("eye_outer_right", -42.0, 30.0, 70.0),
    ("eye_inner_left", 15.0, 30.0, 82.0),
    ("eye_inner_right", -15.0, 30.0, 82.0),
    ("cheek_left", 45.0, 0.0, 72.0),
    ("cheek_right", -45.0, 0.0, 72.0),
    ("cheekbone_left", 55.0, 18.0, 60.0),
    ("cheekbone_right", -55.0, 18.0, 60.0),
    ("mouth_corner_left", 25.0, -30.0, 85.0),
    ("mouth_corner_right", -25.0, -30.0, 85.0),
    ("upper_lip", 0.0, -20.0, 98.0),
    ("lower_lip", 0.0, -38.0, 95.0),
    ("chin", 0.0, -62.0, 88.0),
    ("jaw_left", 50.0, -40.0, 55.0),
    ("jaw_right", -50.0, -40.0, 55.0),
    ("temple_left", 65.0, 40.0, 40.0),
    ("temple_right", -65.0, 40.0, 40.0),
    ("ear_left", 75.0, 20.0, 0.0),
    ("ear_right", -75.0, 20.0, 0.0),
    ("head_top", 0.0, 110.0, 10.0),
)

MARKER_NAMES = tuple(row[0] for row in _TEMPLATE)
"""Names of the template markers, in storage order (index 0 = nose tip)."""
FACE_TEMPLATE = np.array([row[1:] for row in _TEMPLATE], dtype=float)
"""Marker positions ``(31, 3)`` in head coordinates (mm), neutral pose."""
FACE_TEMPLATE.setflags(write=False)
NOSE_INDEX = 0
"""Index of the nose-tip marker."""


def render_markers(
    motion,
    *,
    template=None,
    translation=None,
    noise_mm: float = 0.0,
    rng=None,
) -> np.ndarray:
    """Marker positions of a rigid template rotated by a head-pose trajectory.

    Parameters
    ----------
    motion : array_like, shape (T, 3)
        Head rotation (pitch, yaw, roll) in degrees.
    template : array_like, shape (n, 3), optional
        Marker positions in head coordinates (mm); default :data:`FACE_TEMPLATE`.
    translation : array_like, shape (T, 3) or (3,), optional
        Head translation in world coordinates (mm); default none.
    noise_mm : float
        Standard deviation of isotropic Gaussian noise added to every
        coordinate (mm); 0 gives exact positions.
    rng : Generator, int or None
        Used only when ``noise_mm > 0``.

    Returns
    -------
    ndarray, shape (T, n, 3)
        ``R_t @ v + p_t (+ noise)`` for every frame ``t`` and marker ``v`` (mm).
    """
    motion = np.asarray(motion, dtype=float)
    if motion.ndim != 2 or motion.shape[1] != 3:
        raise InputError(f"motion: expected shape (T, 3) of (pitch, yaw, roll) in degrees, got {motion.shape}")
    v = FACE_TEMPLATE if template is None else np.asarray(template, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise InputError(f"template: expected shape (n, 3) with n >= 3 markers in mm, got {v.shape}")
    if not np.isfinite(noise_mm) or noise_mm < 0:
        raise InputError(f"noise_mm: expected a non-negative standard deviation in mm, got {noise_mm}")
    rot = euler_to_matrix(motion)  # (T, 3, 3)
    markers = np.einsum("tij,nj->tni", rot, v)
    if translation is not None:
        p = np.asarray(translation, dtype=float)
        if p.shape not in ((3,), (motion.shape[0], 3)):
            raise InputError(f"translation: expected shape (3,) or ({motion.shape[0]}, 3) in mm, got {p.shape}")
        markers += p.reshape(-1, 1, 3)
    if noise_mm > 0:
        markers += noise_mm * as_generator(rng).standard_normal(markers.shape)
    return markers


def head_translation(n_frames: int, *, sd_mm: float = 2.0, time_s: float = 1.5, rng=None) -> np.ndarray:
    """A slow random head translation: independent stationary OU paths per axis.

    Parameters
    ----------
    n_frames : int
        Frames at 120 Hz.
    sd_mm, time_s : float
        Stationary standard deviation (mm) and time constant (s).
    rng : Generator, int or None

    Returns
    -------
    ndarray, shape (n_frames, 3)
        Translation in mm.
    """
    rng = as_generator(rng)
    phi = np.exp(-1.0 / (MOTION_RATE * time_s))
    innov = sd_mm * np.sqrt(1.0 - phi * phi)
    e = rng.standard_normal((int(n_frames), 3))
    if n_frames:
        e[0] *= sd_mm / innov
    return signal.lfilter([innov], [1.0, -phi], e, axis=0)
