"""The rotation convention of bayeshead, written in one place.

Head rotation is given by three Euler angles in **degrees**, in this order:

========  ==========================  ==========================================
name      axis                        motion
========  ==========================  ==========================================
pitch     x (lateral, ear to ear)     nod
yaw       y (vertical, up)            turn left / right
roll      z (frontal, out of the face) tilt toward a shoulder
========  ==========================  ==========================================

The rotation matrix is the **intrinsic** product

    R = Rx(pitch) @ Ry(yaw) @ Rz(roll),

which is scipy's ``Rotation.from_euler("XYZ", [pitch, yaw, roll],
degrees=True)`` and the BVH channel order ``Xrotation Yrotation Zrotation``.
A vector in head coordinates ``v_head`` maps to world coordinates as
``R @ v_head``. The sign of each angle is the right-hand rule about its axis.
Yaw is the middle angle, so the representation is singular (gimbal lock) at
``|yaw| = 90`` degrees; conversions there are still exact as rotations, but
pitch and roll are not separately determined.

Quaternions in bayeshead are arrays ``(..., 4)`` stored **scalar first**,
``(w, x, y, z)``. (scipy stores the scalar last unless ``scalar_first=True``;
numpy-quaternion stores it first.)
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

EULER_SEQUENCE = "XYZ"
"""scipy Euler sequence of the package convention (upper case: intrinsic)."""

ANGLE_NAMES = ("pitch", "yaw", "roll")
"""Names of the three Euler angles, in storage order."""


def _as_angles(angles) -> np.ndarray:
    a = np.asarray(angles, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"angles: expected shape (..., 3) of (pitch, yaw, roll) in degrees, got {a.shape}")
    return a


def euler_to_rotation(angles) -> Rotation:
    """scipy ``Rotation`` (a flat stack) from angles ``(..., 3)`` in degrees."""
    a = _as_angles(angles)
    return Rotation.from_euler(EULER_SEQUENCE, a.reshape(-1, 3), degrees=True)


def rotation_to_euler(rot: Rotation, shape=None) -> np.ndarray:
    """Angles in degrees ``(..., 3)`` from a scipy ``Rotation``.

    Near gimbal lock scipy warns that the third angle is set to zero; the
    rotation is still represented exactly, so the warning is silenced here.
    """
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Gimbal lock.*")
        e = rot.as_euler(EULER_SEQUENCE, degrees=True)
    e = np.asarray(e, dtype=float).reshape(-1, 3)
    return e.reshape(tuple(shape) + (3,)) if shape is not None else e


def euler_to_quat(angles) -> np.ndarray:
    """Unit quaternions ``(..., 4)``, scalar first, from angles ``(..., 3)`` in degrees."""
    a = _as_angles(angles)
    q = euler_to_rotation(a).as_quat(scalar_first=True)
    return q.reshape(a.shape[:-1] + (4,))


def quat_to_euler(quat) -> np.ndarray:
    """Angles ``(..., 3)`` in degrees from quaternions ``(..., 4)``, scalar first.

    Quaternions need not be normalised (scipy normalises them); ``q`` and
    ``-q`` give the same angles.
    """
    q = np.asarray(quat, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quat: expected shape (..., 4) scalar-first quaternions, got {q.shape}")
    rot = Rotation.from_quat(q.reshape(-1, 4), scalar_first=True)
    return rotation_to_euler(rot, q.shape[:-1])


def euler_to_matrix(angles) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from angles ``(..., 3)`` in degrees."""
    a = _as_angles(angles)
    return euler_to_rotation(a).as_matrix().reshape(a.shape[:-1] + (3, 3))


def matrix_to_euler(matrix) -> np.ndarray:
    """Angles ``(..., 3)`` in degrees from rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(matrix, dtype=float)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"matrix: expected shape (..., 3, 3), got {m.shape}")
    return rotation_to_euler(Rotation.from_matrix(m.reshape(-1, 3, 3)), m.shape[:-2])


def sign_continuous(quat, axis: int = -2) -> np.ndarray:
    """Flip quaternion signs along ``axis`` so consecutive dot products are >= 0.

    ``q`` and ``-q`` are the same rotation; interpolation (slerp, SQUAD) needs
    the representative on the short arc. ``quat`` has shape ``(..., T, 4)`` by
    default (``axis`` indexes the time axis, counted with the component axis).
    """
    q = np.array(quat, dtype=float, copy=True)
    q = np.moveaxis(q, axis, 0)
    if q.shape[0] > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def unwrap_degrees(angles, axis: int = 0) -> np.ndarray:
    """Remove 360-degree jumps along ``axis`` (``numpy.unwrap`` in degrees)."""
    return np.unwrap(np.asarray(angles, dtype=float), period=360.0, axis=axis)
