"""Key-points and spherical cubic interpolation (SQUAD) of head rotations (paper eq. 7-8).

Between key-points ``q_i`` and ``q_{i+1}`` (unit quaternions, made
sign-continuous so that ``q_i . q_{i+1} >= 0``)::

    squad(u) = slerp( slerp(q_i, q_{i+1}, u), slerp(a_i, b_i, u), 2u(1-u) ),
    slerp(p, q, u) = p (p^-1 q)^u,

with ``u = (t - t_i) / (t_{i+1} - t_i)`` from the actual key times and the
inner control points (Shoemake 1987; docs/method/trajectory.md)::

    s_i = q_i exp( -( log(q_i^-1 q_{i+1}) + log(q_i^-1 q_{i-1}) ) / 4 ),
    a_i = s_i,  b_i = s_{i+1},  s_0 = q_0,  s_n = q_n.

Time weighting (the default, ``time_weighted=True``) scales the neighbour
term by the ratio of the interval lengths, exactly as numpy-quaternion's
``squad`` does (writing ``L_i = log(q_i^-1 q_{i+1})`` and ``h_i`` for the
length of interval ``i``)::

    a_i     = q_i     exp( -( L_i - (h_i / h_{i-1}) L_{i-1} ) / 4 ),
    b_i     = q_{i+1} exp(  ( L_i - (h_i / h_{i+1}) L_{i+1} ) / 4 ).

For equally spaced key-points it *is* the formula above, bit for bit in
exact arithmetic. Key-points every ``step`` frames plus the last frame make
the last interval shorter; with the unweighted formula the angular
velocity then jumps by the factor ``h_{n-2} / h_{n-1}`` (up to ``step``) at
the last-but-one key-point, which shows as a velocity spike at the end of
every sentence. The weighted form keeps the curve C1 in time there.
``time_weighted=False`` gives the literal, unweighted formula.

The ``slerp`` here is the literal ``p (p^-1 q)^u``; it never switches to
the shorter arc by itself (numpy-quaternion's does), which only matters
when two consecutive control rotations differ by more than 180 degrees.

Two implementations compute the same curve over a leading batch axis
(takes, replicates): a numba-compiled loop (used when numba is installed;
about 50 ns per frame, no temporaries) and a numpy one (the fallback and
the reference in the tests) that evaluates a (interval, frame-in-interval)
grid in cache-sized blocks. They agree to a few ulp. A caller that needs one
interval at a time (the live stream) has :func:`squad_interval`, the same
curve in plain floats from the four keys around the interval, without the
per-call overhead of numpy on a handful of frames.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from bayeshead._errors import InputError
from bayeshead.geometry.rotations import _GIMBAL_EPS, euler_to_quat, quat_to_euler, sign_continuous, unwrap_degrees
from bayeshead.models._composite_kernels import use_numba
from bayeshead.synthesis.quaternion import _axis_angle, _conj, _exp_pure, _mul, _pure

DEFAULT_STEP = 20
"""Key-point spacing in frames: 20 frames at 120 Hz is 6 key-points per second."""

_BLOCK = 32768
"""Frames per block of the numpy path, so that its temporaries stay in the CPU cache."""


def _as_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def key_frames(n_frames: int, *, step: int = DEFAULT_STEP) -> np.ndarray:
    """Indices of the key-point frames: every ``step``-th frame plus the last.

    Parameters
    ----------
    n_frames : int
        Number of frames ``T >= 1`` of the trajectory.
    step : int, default 20
        Spacing in frames (20 at 120 Hz = 6 key-points per second).

    Returns
    -------
    ndarray of int, shape (n,)
        ``0, step, 2 step, ...`` and ``T - 1`` (once). ``T = 1`` gives ``[0]``;
        ``T <= step`` gives ``[0, T - 1]``.
    """
    n_frames = _as_count(n_frames, "n_frames", 1)
    step = _as_count(step, "step", 1)
    kf = np.arange(0, n_frames, step, dtype=np.int64)
    if kf[-1] != n_frames - 1:
        kf = np.append(kf, n_frames - 1)
    return kf


def _check_key_frames(key_frames, n_keys: int, n_frames: int) -> np.ndarray:
    kf = np.asarray(key_frames)
    if kf.ndim != 1 or kf.size != n_keys or not np.issubdtype(kf.dtype, np.integer):
        raise InputError(
            f"key_frames: expected {n_keys} integer frame indices (one per key), "
            f"got shape {kf.shape} of dtype {kf.dtype}"
        )
    if kf[0] != 0 or kf[-1] != n_frames - 1 or np.any(np.diff(kf) <= 0):
        raise InputError(
            f"key_frames: expected strictly increasing indices from 0 to n_frames - 1 = {n_frames - 1}, "
            f"got {kf[:3].tolist()}...{kf[-3:].tolist()}"
        )
    return kf.astype(np.int64)


# Rows of the per-interval table (see _interval_tables).
_ALPHA1, _ALPHA2, _Q, _QL, _C, _CM, _LC, _LCM = 0, 1, 2, 6, 10, 14, 18, 22
_N_ROWS = 26


def _interval_tables(q: np.ndarray, h: np.ndarray, time_weighted: bool, lo: int, hi: int) -> np.ndarray:
    """Per-interval constants of SQUAD for the intervals ``lo .. hi-1``, an array ``(26, B, hi - lo)``.

    ``q`` is ``(4, B, n)`` (component first, unit, sign-continuous), ``h`` the ``m = n - 1``
    interval lengths in frames. Write ``e(x) = exp((0, x))``, ``L^``, ``M^``
    for unit axes (as pure quaternions), ``a_i``, ``b_i`` for the inner
    control points. On interval ``i`` at ``u = j / h_i`` the curve is
    ``q_i e1 (e1^-1 c_i e2)^w`` with ``e1 = e(j alpha1 L^)``,
    ``e2 = e(j alpha2 M^)``, ``c_i = q_i^-1 a_i``,
    ``h_i alpha2 M^ = log(a_i^-1 b_i)`` and ``w = 2u(1-u)``. Expanding
    ``e1 = cos1 + sin1 L^`` and ``e2 = cos2 + sin2 M^`` leaves products of
    per-frame scalars with the constants stored here: ``alpha1``, ``alpha2``,
    ``q_i``, ``q_i L^``, ``c``, ``c M^``, ``L^ c`` and ``L^ c M^``.
    """
    m = h.size
    e0, e1 = max(lo - 1, 0), min(hi + 1, m)  # the neighbours' intervals are needed too
    qe = q[:, :, e0 : e1 + 1]
    rel = _mul(_conj(qe[..., :-1]), qe[..., 1:])  # q_i^-1 q_{i+1}, w >= 0 after sign continuity
    theta, lhat = _axis_angle(rel)
    big_l = lhat * theta  # L_i = log(q_i^-1 q_{i+1}); log(q_i^-1 q_{i-1}) = -L_{i-1} exactly

    i = np.arange(lo, hi)
    prev, nxt = np.maximum(i - 1, 0), np.minimum(i + 1, m - 1)
    prev_ratio, next_ratio = (h[i] / h[prev], h[i] / h[nxt]) if time_weighted else (1.0, 1.0)
    cur = slice(lo - e0, hi - e0)
    xy = np.empty((3, 2) + rel.shape[1:-1] + (hi - lo,))
    xy[:, 0] = -(big_l[..., cur] - prev_ratio * big_l[..., prev - e0]) / 4.0  # log(q_i^-1 a_i)
    xy[:, 1] = (big_l[..., cur] - next_ratio * big_l[..., nxt - e0]) / 4.0  # log(q_{i+1}^-1 b_i)
    xy[:, 0][..., i == 0] = 0.0  # a_0 = q_0
    xy[:, 1][..., i == m - 1] = 0.0  # b_{m-1} = q_n
    ce = _exp_pure(xy)
    c = ce[:, 0]
    # a_i^-1 b_i = c_i^-1 (q_i^-1 q_{i+1}) (q_{i+1}^-1 b_i)
    phi, mhat = _axis_angle(_mul(_conj(c), _mul(rel[..., cur], ce[:, 1])))

    q0 = q[:, :, lo:hi]
    l_q, m_q = _pure(lhat[..., cur]), _pure(mhat)
    # q_i L^, c M^ and L^ c in one product
    prods = _mul(np.stack([q0, c, l_q], axis=1), np.stack([l_q, m_q, c], axis=1))
    table = np.empty((_N_ROWS,) + phi.shape)
    table[_ALPHA1] = theta[..., cur] / h[lo:hi]
    table[_ALPHA2] = phi / h[lo:hi]
    table[_Q : _Q + 4] = q0
    table[_QL : _QL + 4] = prods[:, 0]
    table[_C : _C + 4] = c
    table[_CM : _CM + 4] = prods[:, 1]
    table[_LC : _LC + 4] = prods[:, 2]
    table[_LCM : _LCM + 4] = _mul(prods[:, 2], m_q)
    return table


def _evaluate_block(t: np.ndarray, h: np.ndarray, width: int) -> list[np.ndarray]:
    """SQUAD on a block of intervals: table ``t`` ``(26, p)``, lengths ``h`` ``(p,)``.

    Returns the four components, each ``(width, p)``: frame ``j`` of each
    interval (the constants broadcast along the leading axis, which numpy
    runs at full speed).
    """
    u = np.arange(width)[:, None] / h  # u > 1 only in padding cells, which are discarded
    wgt = 2.0 * u * (1.0 - u)
    j = np.arange(width)[:, None]
    x1, x2 = j * t[_ALPHA1], j * t[_ALPHA2]
    c1, s1, c2, s2 = np.cos(x1), np.sin(x1), np.cos(x2), np.sin(x2)
    a = [c1 * t[_Q + k] + s1 * t[_QL + k] for k in range(4)]  # q_i e1
    k1, k2, k3, k4 = c1 * c2, c1 * s2, s1 * c2, s1 * s2
    # r = e1^-1 c_i e2 = k1 c + k2 c M^ - k3 L^ c - k4 L^ c M^
    r = [k1 * t[_C + k] + k2 * t[_CM + k] - k3 * t[_LC + k] - k4 * t[_LCM + k] for k in range(4)]
    # outer slerp: (q_i e1) r^w, r^w = (cos(w psi), r_v sin(w psi) / |r_v|), psi = atan2(|r_v|, r_w)
    n = np.sqrt(r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
    beta = wgt * np.arctan2(n, r[0])
    c3 = np.cos(beta)
    f = np.divide(np.sin(beta), n, out=np.zeros_like(n), where=n > 0)
    dot = a[1] * r[1] + a[2] * r[2] + a[3] * r[3]
    return [
        c3 * a[0] - f * dot,
        c3 * a[1] + f * (a[0] * r[1] + a[2] * r[3] - a[3] * r[2]),
        c3 * a[2] + f * (a[0] * r[2] + a[3] * r[1] - a[1] * r[3]),
        c3 * a[3] + f * (a[0] * r[3] + a[1] * r[2] - a[2] * r[1]),
    ]


def _blocks(n_batch: int, n_int: int, width: int):
    """Slices ``(batch, interval)`` covering the grid in blocks of about ``_BLOCK`` frames."""
    per_traj = n_int * width
    if per_traj <= _BLOCK:
        nb = max(1, _BLOCK // per_traj)
        for b0 in range(0, n_batch, nb):
            yield slice(b0, min(b0 + nb, n_batch)), slice(0, n_int)
    else:
        ni = max(1, _BLOCK // width)
        for b in range(n_batch):
            for i0 in range(0, n_int, ni):
                yield slice(b, b + 1), slice(i0, min(i0 + ni, n_int))


def _squad_numpy(q: np.ndarray, kf: np.ndarray, time_weighted: bool, out: np.ndarray) -> None:
    """SQUAD with numpy, block by block: unit, sign-continuous keys ``q`` ``(B, n, 4)`` into ``out`` ``(B, T, 4)``."""
    n_batch = q.shape[0]
    h = np.diff(kf)
    m, width = h.size, int(h.max())
    hf = h.astype(float)
    qc = np.ascontiguousarray(np.moveaxis(q, -1, 0))
    for bs, is_ in _blocks(n_batch, m, width):
        nb, ni = bs.stop - bs.start, is_.stop - is_.start
        table = _interval_tables(qc[:, bs], hf, time_weighted, is_.start, is_.stop)
        comps = _evaluate_block(table.reshape(_N_ROWS, -1), np.tile(hf[is_], nb), width)
        values = np.stack(comps, axis=-1).reshape(width, nb, ni, 4).transpose(1, 2, 0, 3)
        f0, f1 = kf[is_.start], kf[is_.stop]
        if np.all(h[is_] == width):  # every cell is a frame: write through a view, one copy
            out[bs, f0:f1].reshape(nb, ni, width, 4)[...] = values
        else:  # drop the padding cells of the shorter intervals
            out[bs, f0:f1] = values[:, np.arange(width) < h[is_, None]]
    out[:, -1] = q[:, -1]


def _squad_loops(q, kf, time_weighted, out):  # pragma: no cover - runs compiled by numba
    """:func:`_squad_numpy` as explicit loops, compiled by numba: one pass, nothing temporary.

    Same control points and the same expansion per frame; ``cos/sin(j alpha)``
    come from the angle-addition recurrence, restarted from direct values
    every ``_ANCHOR`` frames so that rounding cannot build up.
    """
    n_batch, n = q.shape[0], q.shape[1]
    m = n - 1
    theta = np.empty(m)
    lhat = np.empty((m, 3))
    rel = np.empty((m, 4))
    for b in range(n_batch):
        for i in range(m):  # q_i^-1 q_{i+1} and L_i = lhat_i theta_i
            p0, p1, p2, p3 = q[b, i, 0], q[b, i, 1], q[b, i, 2], q[b, i, 3]
            r0, r1, r2, r3 = q[b, i + 1, 0], q[b, i + 1, 1], q[b, i + 1, 2], q[b, i + 1, 3]
            w = p0 * r0 + p1 * r1 + p2 * r2 + p3 * r3
            x = p0 * r1 - p1 * r0 - p2 * r3 + p3 * r2
            y = p0 * r2 - p2 * r0 - p3 * r1 + p1 * r3
            z = p0 * r3 - p3 * r0 - p1 * r2 + p2 * r1
            nv = np.sqrt(x * x + y * y + z * z)
            theta[i] = np.arctan2(nv, w)
            inv = 1.0 / nv if nv > 0 else 0.0
            lhat[i, 0], lhat[i, 1], lhat[i, 2] = x * inv, y * inv, z * inv
            rel[i, 0], rel[i, 1], rel[i, 2], rel[i, 3] = w, x, y, z
        for i in range(m):
            h = kf[i + 1] - kf[i]
            lx, ly, lz = lhat[i, 0], lhat[i, 1], lhat[i, 2]
            # x = log(q_i^-1 a_i), y = log(q_{i+1}^-1 b_i)
            x0 = x1 = x2 = y0 = y1 = y2 = 0.0
            if i > 0:
                rp = h / (kf[i] - kf[i - 1]) if time_weighted else 1.0
                x0 = -(theta[i] * lx - rp * theta[i - 1] * lhat[i - 1, 0]) / 4.0
                x1 = -(theta[i] * ly - rp * theta[i - 1] * lhat[i - 1, 1]) / 4.0
                x2 = -(theta[i] * lz - rp * theta[i - 1] * lhat[i - 1, 2]) / 4.0
            if i < m - 1:
                rn = h / (kf[i + 2] - kf[i + 1]) if time_weighted else 1.0
                y0 = (theta[i] * lx - rn * theta[i + 1] * lhat[i + 1, 0]) / 4.0
                y1 = (theta[i] * ly - rn * theta[i + 1] * lhat[i + 1, 1]) / 4.0
                y2 = (theta[i] * lz - rn * theta[i + 1] * lhat[i + 1, 2]) / 4.0
            nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            sx = np.sin(nx) / nx if nx > 0 else 1.0
            cw, cx, cy, cz = np.cos(nx), x0 * sx, x1 * sx, x2 * sx  # c_i = q_i^-1 a_i
            ny = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
            sy = np.sin(ny) / ny if ny > 0 else 1.0
            ew, ex, ey, ez = np.cos(ny), y0 * sy, y1 * sy, y2 * sy
            # t = rel e, then mm = c^-1 t = a_i^-1 b_i
            rw, rx, ry, rz = rel[i, 0], rel[i, 1], rel[i, 2], rel[i, 3]
            tw = rw * ew - rx * ex - ry * ey - rz * ez
            tx = rw * ex + rx * ew + ry * ez - rz * ey
            ty = rw * ey + ry * ew + rz * ex - rx * ez
            tz = rw * ez + rz * ew + rx * ey - ry * ex
            mw = cw * tw + cx * tx + cy * ty + cz * tz
            mx = cw * tx - cx * tw - cy * tz + cz * ty
            my = cw * ty - cy * tw - cz * tx + cx * tz
            mz = cw * tz - cz * tw - cx * ty + cy * tx
            nm = np.sqrt(mx * mx + my * my + mz * mz)
            phi = np.arctan2(nm, mw)
            inv = 1.0 / nm if nm > 0 else 0.0
            mx, my, mz = mx * inv, my * inv, mz * inv
            alpha1, alpha2 = theta[i] / h, phi / h
            ca1, sa1, ca2, sa2 = np.cos(alpha1), np.sin(alpha1), np.cos(alpha2), np.sin(alpha2)
            qw, qx, qy, qz = q[b, i, 0], q[b, i, 1], q[b, i, 2], q[b, i, 3]
            c1 = s1 = c2 = s2 = 0.0
            for j in range(h):
                if j % _ANCHOR == 0:
                    c1, s1, c2, s2 = np.cos(j * alpha1), np.sin(j * alpha1), np.cos(j * alpha2), np.sin(j * alpha2)
                else:
                    c1, s1 = c1 * ca1 - s1 * sa1, s1 * ca1 + c1 * sa1
                    c2, s2 = c2 * ca2 - s2 * sa2, s2 * ca2 + c2 * sa2
                u = j / h
                wgt = 2.0 * u * (1.0 - u)
                # a = q_i e1, e1 = (c1, s1 L^)
                e1x, e1y, e1z = s1 * lx, s1 * ly, s1 * lz
                aw = qw * c1 - qx * e1x - qy * e1y - qz * e1z
                ax = qw * e1x + qx * c1 + qy * e1z - qz * e1y
                ay = qw * e1y + qy * c1 + qz * e1x - qx * e1z
                az = qw * e1z + qz * c1 + qx * e1y - qy * e1x
                # d = c_i e2, e2 = (c2, s2 M^); r = e1^-1 d
                e2x, e2y, e2z = s2 * mx, s2 * my, s2 * mz
                dw = cw * c2 - cx * e2x - cy * e2y - cz * e2z
                dx = cw * e2x + cx * c2 + cy * e2z - cz * e2y
                dy = cw * e2y + cy * c2 + cz * e2x - cx * e2z
                dz = cw * e2z + cz * c2 + cx * e2y - cy * e2x
                r0 = c1 * dw + e1x * dx + e1y * dy + e1z * dz
                r1 = c1 * dx - e1x * dw - e1y * dz + e1z * dy
                r2 = c1 * dy - e1y * dw - e1z * dx + e1x * dz
                r3 = c1 * dz - e1z * dw - e1x * dy + e1y * dx
                # outer slerp: a r^w
                nr = np.sqrt(r1 * r1 + r2 * r2 + r3 * r3)
                beta = wgt * np.arctan2(nr, r0)
                c3 = np.cos(beta)
                f = np.sin(beta) / nr if nr > 0 else 0.0
                fx, fy, fz = f * r1, f * r2, f * r3
                k = kf[i] + j
                out[b, k, 0] = aw * c3 - ax * fx - ay * fy - az * fz
                out[b, k, 1] = aw * fx + ax * c3 + ay * fz - az * fy
                out[b, k, 2] = aw * fy + ay * c3 + az * fx - ax * fz
                out[b, k, 3] = aw * fz + az * c3 + ax * fy - ay * fx
        for k in range(4):
            out[b, kf[m], k] = q[b, m, k]


_ANCHOR = 32
"""Frames between direct cos/sin evaluations in the compiled kernel."""


# Plain-float versions of the quaternion module's _mul, _axis_angle and _exp_pure for one
# pair (squad_interval): numpy's per-call overhead dwarfs the arithmetic on four keys.


def _inv_mul_f(p, r) -> tuple:
    """``p^-1 r`` of unit quaternions as tuples of floats (scalar first)."""
    p0, p1, p2, p3 = p
    r0, r1, r2, r3 = r
    return (
        p0 * r0 + p1 * r1 + p2 * r2 + p3 * r3,
        p0 * r1 - p1 * r0 - p2 * r3 + p3 * r2,
        p0 * r2 - p2 * r0 - p3 * r1 + p1 * r3,
        p0 * r3 - p3 * r0 - p1 * r2 + p2 * r1,
    )


def _axis_angle_f(q) -> tuple:
    """``(atan2(|v|, w), v / |v|)`` of a quaternion tuple (axis 0 where ``|v| = 0``)."""
    n = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    inv = 1.0 / n if n > 0 else 0.0
    return math.atan2(n, q[0]), (q[1] * inv, q[2] * inv, q[3] * inv)


def _exp_pure_f(v) -> tuple:
    """``exp((0, v))`` as a quaternion tuple."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    s = math.sin(n) / n if n > 0 else 1.0
    return math.cos(n), v[0] * s, v[1] * s, v[2] * s


def _mul_f(p, q) -> tuple:
    """``p q`` of quaternions as tuples of floats (scalar first)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy + py * qw + pz * qx - px * qz,
        pw * qz + pz * qw + px * qy - py * qx,
    )


def squad_interval(keys, lengths, i: int, *, time_weighted: bool = True, include_end: bool = False) -> np.ndarray:
    """SQUAD on one interval, from the (up to) four keys around it, in plain floats.

    The curve of :func:`squad` between keys ``i`` and ``i + 1``, for a
    caller that needs one interval at a time (the live stream completes one
    about every 83 ms): it costs a few microseconds per frame, where a call
    of :func:`squad` costs about a millisecond of numpy overhead.

    Parameters
    ----------
    keys : array_like, shape (n, 4)
        Unit, sign-continuous quaternions (scalar first), ``2 <= n``: the
        interval's keys and, where they exist, the keys before and after it.
        A missing neighbour is an end of the trajectory (``a_0 = q_0``,
        ``b = q_n``, as in :func:`squad`).
    lengths : sequence of int, shape (n - 1,)
        Interval lengths in frames (the differences of the key frames).
    i : int
        The interval: from ``keys[i]`` to ``keys[i + 1]``.
    time_weighted : bool
        As in :func:`squad`.
    include_end : bool
        Also return the frame of ``keys[i + 1]`` (the last frame of a
        trajectory).

    Returns
    -------
    ndarray, shape (lengths[i] (+ 1), 4)
        The quaternions at the interval's frames; :func:`squad`'s on the same
        keys to rounding (tested).
    """
    q = [tuple(float(c) for c in k) for k in np.asarray(keys, dtype=float)]
    return np.array(_squad_interval_f(q, [int(v) for v in lengths], i, time_weighted, include_end), dtype=float).reshape(-1, 4)


def _squad_interval_f(q: list, hs: list, i: int, time_weighted: bool, include_end: bool) -> list:
    """:func:`squad_interval` on tuples: the interval's quaternions as a list of 4-tuples."""
    m = len(hs)
    h = hs[i]
    theta, lhat = _axis_angle_f(rel := _inv_mul_f(q[i], q[i + 1]))
    x = y = (0.0, 0.0, 0.0)
    if i > 0:  # log(q_i^-1 a_i)
        tp, lp = _axis_angle_f(_inv_mul_f(q[i - 1], q[i]))
        rp = h / hs[i - 1] if time_weighted else 1.0
        x = tuple(-(theta * lhat[k] - rp * tp * lp[k]) / 4.0 for k in range(3))
    if i < m - 1:  # log(q_{i+1}^-1 b_i)
        tn, ln = _axis_angle_f(_inv_mul_f(q[i + 1], q[i + 2]))
        rn = h / hs[i + 1] if time_weighted else 1.0
        y = tuple((theta * lhat[k] - rn * tn * ln[k]) / 4.0 for k in range(3))
    c = _exp_pure_f(x)  # c_i = q_i^-1 a_i
    phi, mhat = _axis_angle_f(_inv_mul_f(c, _mul_f(rel, _exp_pure_f(y))))  # a_i^-1 b_i
    alpha1, alpha2 = theta / h, phi / h
    qi = q[i]
    out = []
    for j in range(h):
        c1, s1, c2, s2 = math.cos(j * alpha1), math.sin(j * alpha1), math.cos(j * alpha2), math.sin(j * alpha2)
        u = j / h
        e1 = (c1, s1 * lhat[0], s1 * lhat[1], s1 * lhat[2])
        a = _mul_f(qi, e1)  # slerp(q_i, q_{i+1}, u)
        r = _inv_mul_f(e1, _mul_f(c, (c2, s2 * mhat[0], s2 * mhat[1], s2 * mhat[2])))  # a^-1 slerp(a_i, b_i, u)
        nr = math.sqrt(r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
        beta = 2.0 * u * (1.0 - u) * math.atan2(nr, r[0])
        f = math.sin(beta) / nr if nr > 0 else 0.0
        out.append(_mul_f(a, (math.cos(beta), f * r[1], f * r[2], f * r[3])))
    if include_end:
        out.append(q[i + 1])
    return out


def squad_interval_euler(angles, lengths, i: int, *, time_weighted: bool = True, include_end: bool = False) -> np.ndarray:
    """:func:`squad_interval` from Euler keys to Euler angles, all in plain floats.

    What the live stream does with each interval: the keys' quaternions
    (:func:`~bayeshead.geometry.rotations.euler_to_quat`, made
    sign-continuous), SQUAD on the interval, and the frames' Euler angles
    (:func:`~bayeshead.geometry.rotations.quat_to_euler`) unwrapped on the
    360-degree branch of key ``i``, as :func:`squad` does for a whole
    trajectory. The numpy functions cost tens of microseconds each on four
    keys; this costs a few per frame. Equal to them to rounding (tested).

    Parameters
    ----------
    angles : array_like, shape (n, 3)
        Key poses (pitch, yaw, roll) in degrees, ``2 <= n``, as ``keys`` of
        :func:`squad_interval`.
    lengths, i, time_weighted, include_end
        As in :func:`squad_interval`.

    Returns
    -------
    ndarray, shape (lengths[i] (+ 1), 3)
        Degrees.
    """
    z = [tuple(float(c) for c in k) for k in np.asarray(angles, dtype=float)]
    return _squad_interval_euler_f(z, [int(v) for v in lengths], i, time_weighted, include_end)


def _squad_interval_euler_f(z: list, lengths: list, i: int, time_weighted: bool, include_end: bool) -> np.ndarray:
    """:func:`squad_interval_euler` on keys given as tuples of floats and lengths as ints."""
    q = []
    for k in z:
        e = _euler_to_quat_f(k)
        if q and sum(a * b for a, b in zip(e, q[-1])) < 0:
            e = (-e[0], -e[1], -e[2], -e[3])
        q.append(e)
    out = [_quat_to_euler_f(r) for r in _squad_interval_f(q, lengths, i, time_weighted, include_end)]
    first = z[i]
    rows = out
    # the unwrap (a step of more than 180 degrees is a wrap; rounding (r - prev) / 360 is 0 otherwise), then the
    # branch of key i; without a wrap every shift is 0 (adding it changes no bit the branch's addition keeps)
    if any(abs(b[d] - a[d]) > 180.0 for a, b in zip(out, out[1:]) for d in range(3)):
        shift = [0.0, 0.0, 0.0]
        prev = out[0]
        rows = []
        for j, r in enumerate(out):
            if j:
                shift = [shift[d] - round((r[d] - prev[d]) / 360.0) * 360.0 for d in range(3)]
                prev = r
            rows.append([r[d] + shift[d] for d in range(3)])
    branch = [360.0 * round((first[d] - rows[0][d]) / 360.0) for d in range(3)]
    return np.array(rows, dtype=float) + np.array(branch)


def _euler_to_quat_f(a) -> tuple:
    """:func:`~bayeshead.geometry.rotations.euler_to_quat` of one pose, in floats."""
    ca, cb, cc = (math.cos(math.radians(v) * 0.5) for v in a)
    sa, sb, sc = (math.sin(math.radians(v) * 0.5) for v in a)
    return (ca * cb * cc - sa * sb * sc, sa * cb * cc + ca * sb * sc, ca * sb * cc - sa * cb * sc, ca * cb * sc + sa * sb * cc)


def _quat_to_euler_f(q) -> tuple:
    """:func:`~bayeshead.geometry.rotations.quat_to_euler` of one quaternion, in floats (degrees)."""
    w, x, y, z = q
    k = 2.0 / (w * w + x * x + y * y + z * z)
    r00, r01, r02 = 1.0 - k * (y * y + z * z), k * (x * y - w * z), k * (x * z + w * y)
    r10, r11 = k * (x * y + w * z), 1.0 - k * (x * x + z * z)
    r12, r22 = k * (y * z - w * x), 1.0 - k * (x * x + y * y)
    cos_yaw = math.hypot(r00, r01)
    yaw = math.atan2(r02, cos_yaw)
    if cos_yaw < _GIMBAL_EPS:  # yaw = +-90: all in pitch, as quat_to_euler
        pitch, roll = math.copysign(1.0, r02) * math.atan2(r10, r11) if r02 != 0 else 0.0, 0.0
    else:
        pitch, roll = math.atan2(-r12, r22), math.atan2(-r01, r00)
    return (math.degrees(pitch), math.degrees(yaw), math.degrees(roll))


_KERNEL: list = []


def _numba_kernel():
    """The numba-compiled :func:`_squad_loops`, or None when numba is not installed.

    Compiled on first use (cached on disk by numba), so importing this module
    stays cheap.
    """
    if not _KERNEL:
        try:
            import numba
        except ImportError:  # numpy path
            _KERNEL.append(None)
        else:
            _KERNEL.append(numba.njit(cache=True, nogil=True)(_squad_loops))
    return _KERNEL[0]


def squad(keys, key_frames, n_frames: int, *, time_weighted: bool = True, engine: str = "auto") -> np.ndarray:
    """SQUAD interpolation of key-point rotations at every frame.

    Parameters
    ----------
    keys : array_like, shape (..., n, 4)
        Key-point quaternions, scalar first. They are normalised and made
        sign-continuous along the key axis here; a leading batch shape
        ``...`` (takes, replicates) is evaluated in one vectorised pass.
    key_frames : array_like of int, shape (n,)
        Frame index of each key-point, strictly increasing, from ``0`` to
        ``n_frames - 1`` (see :func:`key_frames`). Shared by the batch.
    n_frames : int
        Number of output frames ``T``.
    time_weighted : bool, default True
        Scale the inner control points by the interval lengths (C1 in time
        for unequal intervals); identical to the unweighted formula of the
        paper when the key-points are equally spaced. See the module notes.
    engine : {"auto", "numba", "numpy"}, default "auto"
        The compiled loop when numba is installed ("auto"), or numpy
        ("numpy" never imports numba: the live stream's memory).

    Returns
    -------
    ndarray, shape (..., T, 4)
        Unit quaternions, equal to the (normalised, sign-continuous) keys at
        the key frames.

    Notes
    -----
    With numba installed the curve is computed by a compiled loop (compiled
    on the first call, then cached on disk by numba); without it by numpy.
    The two agree to a few ulp, so outputs are bit-reproducible for a given
    installation.
    """
    n_frames = _as_count(n_frames, "n_frames", 1)
    compiled = use_numba(engine)
    keys = np.asarray(keys, dtype=float)
    if keys.ndim < 2 or keys.shape[-1] != 4:
        raise InputError(f"keys: expected quaternions of shape (..., n, 4), scalar first, got shape {keys.shape}")
    batch, n = keys.shape[:-2], keys.shape[-2]
    kf = _check_key_frames(key_frames, n, n_frames)
    norms = np.linalg.norm(keys, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norms)) or np.any(norms == 0):
        raise InputError("keys: expected finite, non-zero quaternions, got a zero or non-finite key")
    q = sign_continuous((keys / norms).reshape(-1, n, 4), axis=-2)
    n_batch = q.shape[0]
    if n == 1:
        return q.reshape(batch + (1, 4))

    out = np.empty((n_batch, n_frames, 4))
    kernel = _numba_kernel() if compiled else None
    if kernel is not None:
        kernel(np.ascontiguousarray(q), kf, bool(time_weighted), out)
    else:
        _squad_numpy(q, kf, bool(time_weighted), out)
    return out.reshape(batch + (n_frames, 4))


def smooth_euler(angles, *, step: int = DEFAULT_STEP, time_weighted: bool = True) -> np.ndarray:
    """Key-points of an Euler-angle trajectory, SQUAD between them, back to Euler angles.

    Parameters
    ----------
    angles : array_like, shape (..., T, 3)
        (pitch, yaw, roll) in degrees at the frame rate (120 Hz), the package
        convention (:mod:`bayeshead.geometry.rotations`).
    step : int, default 20
        Key-point spacing in frames (:func:`key_frames`).
    time_weighted : bool, default True
        See :func:`squad`.

    Returns
    -------
    ndarray, shape (..., T, 3)
        Smoothed angles in degrees. They are unwrapped along time (no 360
        degree jumps) and start on the 360-degree branch nearest the input's
        first frame. At the key frames the rotation equals the input's.
    """
    z = np.asarray(angles, dtype=float)
    if z.ndim < 2 or z.shape[-1] != 3 or z.shape[-2] < 1:
        raise InputError(f"angles: expected shape (..., T, 3) of (pitch, yaw, roll) in degrees, got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise InputError("angles: expected finite angles in degrees, got NaN or infinity")
    n_frames = z.shape[-2]
    kf = key_frames(n_frames, step=step)
    return _squad_euler(z[..., kf, :], kf, n_frames, time_weighted=time_weighted)


def _squad_euler(
    key_angles: np.ndarray, kf: np.ndarray, n_frames: int, *, time_weighted: bool, engine: str = "auto"
) -> np.ndarray:
    """Euler key-points ``(..., n, 3)`` in degrees -> SQUAD -> Euler angles ``(..., T, 3)``, unwrapped."""
    quats = squad(euler_to_quat(key_angles), kf, n_frames, time_weighted=time_weighted, engine=engine)
    return _euler_on_branch(quats, key_angles[..., :1, :])


def _euler_on_branch(quats: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Euler angles of ``quats`` ``(..., T, 4)``, unwrapped along T, starting on the 360-degree branch of ``first`` ``(..., 1, 3)``.

    Euler angles are defined modulo 360: the curve starts where its first key does.
    """
    x = unwrap_degrees(quat_to_euler(quats), axis=-2)
    return x + 360.0 * np.round((first - x[..., :1, :]) / 360.0)
