"""SQUAD: bayeshead's (numba, batched) against numpy-quaternion's ``quaternion.squad``.

One take: 3 s at 120 Hz with a key-point every 20 frames, equally spaced so
that both libraries compute the same curve (numpy-quaternion's squad is
time-weighted, bayeshead's default is too, and they coincide for equal
spacing): 19 key-points at frames 0, 20, ..., 360, hence 361 frames.
A batch: 100 such takes, bayeshead in one call on a (100, 19, 4) array,
numpy-quaternion in a loop of 100 calls (its documented use: one time series
per call); numpy-quaternion's own vectorisation over trailing axes is timed
too, as a detail. Inputs are converted to each library's type beforehand, so
only the interpolation is timed; the outputs are compared.
"""
from __future__ import annotations

import numpy as np

from _common import Context, Section, at_least, best_of

from bayeshead.geometry.rotations import euler_to_quat, sign_continuous
from bayeshead.synthesis.squad import squad

STEP = 20
N_KEYS = 19
RATE = 120.0


def _keys(n_takes: int, rng) -> np.ndarray:
    """Key-point quaternions (n_takes, 19, 4) of head-like poses (random walks in degrees)."""
    angles = np.cumsum(rng.normal(scale=[3.0, 1.0, 1.0], size=(n_takes, N_KEYS, 3)), axis=1)
    return sign_continuous(euler_to_quat(angles), axis=-2)


def _max_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Largest rotation angle between unit quaternions a and b (either sign), in degrees.

    From the chord: for unit quaternions at 4-D angle phi, |a - b| = 2 sin(phi / 2)
    and the rotation between them is 2 phi (accurate near 0, unlike arccos of the dot).
    """
    chord = np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))
    return float(np.degrees(4.0 * np.arcsin(np.minimum(chord / 2.0, 1.0))).max())


def run(ctx: Context) -> Section:
    import quaternion

    rng = np.random.default_rng(ctx.seed)
    n_batch = 20 if ctx.quick else 100
    kf = np.arange(N_KEYS) * STEP
    n_frames = int(kf[-1]) + 1
    t_in, t_out = kf / RATE, np.arange(n_frames) / RATE
    keys = _keys(n_batch, rng)
    qkeys = [quaternion.as_quat_array(k) for k in keys]
    qbatch = quaternion.as_quat_array(np.ascontiguousarray(np.swapaxes(keys, 0, 1)))  # (19, B) time first

    repeats = 5 if ctx.quick else 30
    one_ours = best_of(lambda: squad(keys[0], kf, n_frames), repeats=repeats * 3, warmup=1)
    one_theirs = best_of(lambda: quaternion.squad(qkeys[0], t_in, t_out), repeats=repeats * 3, warmup=1)
    batch_ours = best_of(lambda: squad(keys, kf, n_frames), repeats=repeats, warmup=1)
    batch_loop = best_of(lambda: [quaternion.squad(q, t_in, t_out) for q in qkeys], repeats=max(3, repeats // 5), warmup=1)
    try:
        batch_vec = best_of(lambda: quaternion.squad(qbatch, t_in, t_out), repeats=repeats, warmup=1)
        vec_out = np.swapaxes(quaternion.as_float_array(quaternion.squad(qbatch, t_in, t_out)), 0, 1)
    except Exception as exc:  # noqa: BLE001 - an optional comparison; record why it failed
        batch_vec, vec_out = None, repr(exc)

    ours_out = squad(keys, kf, n_frames)
    loop_out = np.stack([quaternion.as_float_array(quaternion.squad(q, t_in, t_out)) for q in qkeys])
    diff = _max_angle_deg(ours_out, loop_out)
    targets = [
        at_least(f"SQUAD, one take ({n_frames} frames, {N_KEYS} keys): speed vs quaternion.squad",
                 one_theirs.best / one_ours.best, 1.0, "x"),
        at_least(f"SQUAD, batch of {n_batch} takes: speed vs looping quaternion.squad",
                 batch_loop.best / batch_ours.best, 10.0, "x"),
    ]
    details = {
        "frames": n_frames,
        "key_points": N_KEYS,
        "batch": n_batch,
        "one_bayeshead": one_ours.to_json(),
        "one_quaternion": one_theirs.to_json(),
        "batch_bayeshead": batch_ours.to_json(),
        "batch_quaternion_loop": batch_loop.to_json(),
        "batch_quaternion_vectorised": None if batch_vec is None else batch_vec.to_json(),
        "batch_speed_vs_quaternion_vectorised": None if batch_vec is None else batch_vec.best / batch_ours.best,
        "max_angle_difference_deg": diff,
        "max_angle_difference_vectorised_deg": _max_angle_deg(ours_out, vec_out) if batch_vec is not None else vec_out,
        "frames_per_second_bayeshead_batch": n_batch * n_frames / batch_ours.best,
    }
    return Section("squad", targets, details)
