"""Vectorised quaternion algebra on ``(..., 4)`` arrays, scalar first ``(w, x, y, z)``.

Every function broadcasts over the leading axes like a numpy ufunc. The
functions are the textbook definitions (Shoemake 1985, Dam et al. 1998):

* product ``p q`` (Hamilton convention, as numpy-quaternion and scipy),
* conjugate ``q* = (w, -v)`` and inverse ``q^-1 = q* / |q|^2``,
* logarithm ``log q = (log|q|, v/|v| atan2(|v|, w))`` (principal value),
* exponential ``exp q = e^w (cos|v|, v/|v| sin|v|)``,
* power ``q^t = exp(t log q)`` and ``slerp(p, q, u) = p (p^-1 q)^u``.

A unit quaternion ``(cos(a/2), n sin(a/2))`` is the rotation by angle ``a``
about the unit axis ``n``; ``q`` and ``-q`` are the same rotation, and the
functions here never flip signs on their own (see
:func:`bayeshead.geometry.sign_continuous`).

Near the identity (vector part of norm 0 or tiny) nothing is divided by
zero: the direction ``v/|v|`` is only formed where ``|v| > 0``; where
``|v| = 0`` it is multiplied by ``sin(0) = 0`` or ``atan2(0, w) = 0`` and
does not matter. ``|v|`` comes from ``hypot`` (no underflow even for
``|v| ~ 1e-300``), and ``atan2(|v|, w) / |v|`` and ``sin|v| / |v|``
(``numpy.sinc``) are accurate for any tiny ``|v| > 0``, so no series is
needed.
"""
from __future__ import annotations

import numpy as np

from bayeshead._errors import InputError

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
"""The identity rotation as a scalar-first quaternion."""

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def _as_quat(q, name: str = "q") -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape[-1:] != (4,):
        raise InputError(f"{name}: expected quaternions of shape (..., 4), scalar first, got shape {a.shape}")
    return a


# The private helpers below take component-first arrays, quaternions ``(4, ...)``
# and vectors ``(3, ...)``: each component is then contiguous, which makes
# numpy's elementwise loops several times faster than on ``(..., 4)`` arrays.


def _mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of component-first quaternions ``(4, ...)`` (broadcasting)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    out = np.empty((4,) + np.broadcast_shapes(p.shape[1:], q.shape[1:]))
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy + py * qw + pz * qx - px * qz
    out[3] = pw * qz + pz * qw + px * qy - py * qx
    return out


def _conj(q: np.ndarray) -> np.ndarray:
    """Conjugate of component-first quaternions ``(4, ...)``."""
    out = -q
    out[0] = q[0]
    return out


def _norm3(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of component-first vectors ``(3, ...)``; hypot cannot underflow for tiny ``v``."""
    return np.hypot(np.hypot(v[0], v[1]), v[2])


def _pure(v: np.ndarray) -> np.ndarray:
    """The pure quaternion ``(0, v)`` ``(4, ...)`` from vectors ``(3, ...)``."""
    out = np.empty((4,) + v.shape[1:])
    out[0] = 0.0
    out[1:] = v
    return out


def _axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``atan2(|v|, w)`` ``(...)`` and the unit direction ``v/|v|`` ``(3, ...)`` (0 where ``|v| = 0``)."""
    n = _norm3(q[1:])
    axis = np.divide(q[1:], n, out=np.zeros(q[1:].shape), where=n > 0)
    return np.arctan2(n, q[0]), axis


def _exp_pure(v: np.ndarray) -> np.ndarray:
    """``exp((0, v))`` ``(4, ...)`` for vectors ``(3, ...)``: ``(cos|v|, v sin|v| / |v|)``."""
    n = _norm3(v)
    out = np.empty((4,) + v.shape[1:])
    out[0] = np.cos(n)
    # np.sinc(x) = sin(pi x) / (pi x) is exact and warning-free at x = 0.
    out[1:] = v * np.sinc(n / np.pi)
    return out


def _first(q: np.ndarray) -> np.ndarray:
    """View ``(4, ...)`` of quaternions ``(..., 4)``."""
    return np.moveaxis(q, -1, 0)


def _last(q: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` from component-first ``(4, ...)`` (a view)."""
    return np.moveaxis(q, 0, -1)


def _nonzero_norm(q: np.ndarray, name: str) -> np.ndarray:
    n = np.linalg.norm(q, axis=-1)
    if not np.all(np.isfinite(n)) or np.any(n == 0):
        raise InputError(
            f"{name}: expected finite, non-zero quaternions, got norms in [{np.min(n)}, {np.max(n)}]"
        )
    return n


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p q`` of quaternions ``(..., 4)`` (broadcasting)."""
    return _last(_mul(_first(_as_quat(p, "p")), _first(_as_quat(q, "q"))))


def quat_conjugate(q) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)``; the inverse of a unit quaternion."""
    return _as_quat(q) * _CONJ


def quat_norm(q) -> np.ndarray:
    """Euclidean norm ``|q|`` of quaternions ``(..., 4)``, shape ``(...)``."""
    return np.linalg.norm(_as_quat(q), axis=-1)


def quat_inverse(q) -> np.ndarray:
    """Inverse ``q^-1 = q* / |q|^2``; raises :class:`InputError` for a zero quaternion."""
    q = _as_quat(q)
    n = _nonzero_norm(q, "q")
    return q * _CONJ / (n * n)[..., None]


def quat_normalize(q) -> np.ndarray:
    """Unit quaternions ``q / |q|``; raises :class:`InputError` for a zero quaternion."""
    q = _as_quat(q)
    return q / _nonzero_norm(q, "q")[..., None]


def quat_log(q) -> np.ndarray:
    """Principal logarithm ``(log|q|, v/|v| atan2(|v|, w))`` of quaternions ``(..., 4)``.

    For a unit quaternion the scalar part is 0 and the vector part is the
    rotation axis times half the rotation angle (radians, in ``[0, pi]``).
    A negative real quaternion (``v = 0``, ``w < 0``) has no unique
    logarithm; this returns ``(log|w|, pi, 0, 0)`` (the x axis, by choice).
    Raises :class:`InputError` for a zero quaternion.
    """
    q = _as_quat(q)
    size = _nonzero_norm(q, "q")
    angle, axis = _axis_angle(_first(q))
    # A negative real quaternion has no direction: choose the x axis there. Test the axis itself, not
    # atan2(|v|, w) == pi, which also holds for a tiny non-zero |v| (e.g. 1e-62) with w = -1.
    axis[0] = np.where((angle == np.pi) & ~np.any(axis != 0, axis=0), 1.0, axis[0])
    out = np.empty(q.shape)
    out[..., 0] = np.log(size)
    out[..., 1:] = _last(axis * angle)
    return out


def quat_exp(q) -> np.ndarray:
    """Exponential ``e^w (cos|v|, v/|v| sin|v|)`` of quaternions ``(..., 4)``."""
    q = _as_quat(q)
    return np.exp(q[..., :1]) * _last(_exp_pure(_first(q)[1:]))


def quat_power(q, t) -> np.ndarray:
    """``q^t = exp(t log q)`` for quaternions ``(..., 4)`` and real ``t`` (broadcasting)."""
    return quat_exp(np.asarray(t, dtype=float)[..., None] * quat_log(q))


def slerp(p, q, u) -> np.ndarray:
    """Spherical linear interpolation ``p (p^-1 q)^u`` (paper eq. 7).

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Unit quaternions, scalar first (broadcasting); ``p^-1`` is taken as
        the conjugate, so ``p`` must be normalised.
    u : array_like, shape (...)
        Interpolation parameter; ``u = 0`` gives ``p``, ``u = 1`` gives ``q``.

    Returns
    -------
    ndarray, shape (..., 4)

    Notes
    -----
    This is the literal formula: it follows the arc from ``p`` to the given
    sign of ``q``, the long way round when ``p . q < 0``. Make the inputs
    sign-continuous (``p . q >= 0``) for the shorter arc. (numpy-quaternion's
    ``slerp_evaluate`` turns to the shorter arc by itself.)
    """
    p, q, u = _as_quat(p, "p"), _as_quat(q, "q"), np.asarray(u, dtype=float)
    shape = np.broadcast_shapes(p.shape[:-1], q.shape[:-1], u.shape)
    p, q = _first(np.broadcast_to(p, shape + (4,))), _first(np.broadcast_to(q, shape + (4,)))
    angle, axis = _axis_angle(_mul(_conj(p), q))
    t = u * angle
    step = np.empty((4,) + shape)
    step[0] = np.cos(t)
    step[1:] = axis * np.sin(t)
    return _last(_mul(p, step))


def quat_angle(p, q) -> np.ndarray:
    """Rotation angle (radians, in ``[0, pi]``) of ``p^-1 q``: the geodesic distance of two rotations.

    Sign-agnostic (``q`` and ``-q`` give the same angle); inputs are unit quaternions.
    """
    r = _mul(_conj(_first(_as_quat(p, "p"))), _first(_as_quat(q, "q")))
    return 2.0 * np.arctan2(_norm3(r[1:]), np.abs(r[0]))
