"""The rotation convention of bayeshead, written in one place.

Head rotation is given by three Euler angles in **degrees**, in this order:

========  ============================  ========================================
name      axis                          motion
========  ============================  ========================================
pitch     x (lateral, ear to ear)       nod
yaw       y (vertical, up)              turn left / right
roll      z (frontal, out of the face)  tilt toward a shoulder
========  ============================  ========================================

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
    """Angles in degrees ``(..., 3)`` from a scipy ``Rotation`` (a flat stack or one rotation)."""
    e = quat_to_euler(np.atleast_2d(rot.as_quat(scalar_first=True)))
    return e.reshape(tuple(shape) + (3,)) if shape is not None else e


def euler_to_quat(angles) -> np.ndarray:
    """Unit quaternions ``(..., 4)``, scalar first, from angles ``(..., 3)`` in degrees.

    Closed form of q = qx(pitch) qy(yaw) qz(roll) (vectorised numpy; equal to
    scipy's ``from_euler("XYZ")`` up to rounding, tested).
    """
    a = _as_angles(angles)
    h = np.radians(a) * 0.5
    c, s = np.cos(h), np.sin(h)
    ca, cb, cc = c[..., 0], c[..., 1], c[..., 2]
    sa, sb, sc = s[..., 0], s[..., 1], s[..., 2]
    q = np.empty(a.shape[:-1] + (4,))
    q[..., 0] = ca * cb * cc - sa * sb * sc
    q[..., 1] = sa * cb * cc + ca * sb * sc
    q[..., 2] = ca * sb * cc - sa * cb * sc
    q[..., 3] = ca * cb * sc + sa * sb * cc
    return q


_GIMBAL_EPS = 1e-9
"""cos(yaw) below this is treated as gimbal lock (roll set to 0, as scipy does)."""


def _matrix_elements_to_euler(r00, r01, r02, r10, r11, r12, r22) -> np.ndarray:
    cos_yaw = np.hypot(r00, r01)
    yaw = np.arctan2(r02, cos_yaw)
    pitch = np.arctan2(-r12, r22)
    roll = np.arctan2(-r01, r00)
    lock = cos_yaw < _GIMBAL_EPS
    if np.any(lock):
        # yaw = +-90: R10 = sin(roll +- pitch), R11 = cos(roll +- pitch); put it all in pitch
        sign = np.sign(r02)
        pitch = np.where(lock, sign * np.arctan2(r10, r11), pitch)
        roll = np.where(lock, 0.0, roll)
    return np.degrees(np.stack([pitch, yaw, roll], axis=-1))


def quat_to_euler(quat) -> np.ndarray:
    """Angles ``(..., 3)`` in degrees from quaternions ``(..., 4)``, scalar first.

    Quaternions need not be normalised; ``q`` and ``-q`` give the same angles.
    Closed form (vectorised numpy), equal to scipy's ``as_euler("XYZ")`` up
    to rounding away from gimbal lock; at ``|yaw| = 90`` roll is set to 0.
    """
    q = np.asarray(quat, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quat: expected shape (..., 4) scalar-first quaternions, got {q.shape}")
    n2 = np.sum(q * q, axis=-1)
    if np.any(n2 == 0) or not np.all(np.isfinite(n2)):
        raise ValueError("quat: quaternions must be finite and non-zero")
    w, x, y, z = (q[..., i] for i in range(4))
    k = 2.0 / n2
    return _matrix_elements_to_euler(
        1.0 - k * (y * y + z * z),
        k * (x * y - w * z),
        k * (x * z + w * y),
        k * (x * y + w * z),
        1.0 - k * (x * x + z * z),
        k * (y * z - w * x),
        1.0 - k * (x * x + y * y),
    )


def euler_to_matrix(angles) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from angles ``(..., 3)`` in degrees."""
    a = _as_angles(angles)
    return euler_to_rotation(a).as_matrix().reshape(a.shape[:-1] + (3, 3))


def matrix_to_euler(matrix) -> np.ndarray:
    """Angles ``(..., 3)`` in degrees from rotation matrices ``(..., 3, 3)``."""
    m = np.asarray(matrix, dtype=float)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"matrix: expected shape (..., 3, 3), got {m.shape}")
    return _matrix_elements_to_euler(
        m[..., 0, 0], m[..., 0, 1], m[..., 0, 2], m[..., 1, 0], m[..., 1, 1], m[..., 1, 2], m[..., 2, 2]
    )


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
    """Remove 360-degree jumps along ``axis`` (like ``numpy.unwrap`` with period 360).

    Each step is brought into [-180, 180) and the steps are summed, so the
    first sample is kept and every later one moves by less than 180 degrees.
    """
    a = np.asarray(angles, dtype=float)
    if a.shape[axis] < 2:
        return a.copy()
    d = np.diff(a, axis=axis)
    jumps = np.round(d / 360.0) * 360.0
    if not np.any(jumps):
        return a.copy()
    out = a.copy()
    idx = [slice(None)] * a.ndim
    idx[axis] = slice(1, None)
    out[tuple(idx)] -= np.cumsum(jumps, axis=axis)
    return out
