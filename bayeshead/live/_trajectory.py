"""Incremental trajectory for the live stream: colored noise, key-points, SQUAD (DESIGN §11).

The offline stage (:func:`bayeshead.synthesis.trajectory.synthesize_pose_trajectory`)
on a stream: ``Z_k = Y_k + alpha L_{c_k} E_k`` at every key frame ``k``
(``key_step`` apart), one standard normal triple ``E`` per 120 Hz frame drawn
in frame order from the stream's generator (so a stream and
``synthesize(..., rng=seed)`` see the same ``E``), and SQUAD between the
key-points. The interval ``[k_i, k_{i+1})`` needs ``q_{i-1} .. q_{i+2}``
(the control points ``a_i, b_i``), so it is output once key ``i + 2`` is
known: up to ``2 key_step`` frames of lookahead. Each interval is
computed by :func:`~bayeshead.synthesis.squad.squad_interval_euler` from the
four keys around it: the Euler-to-quaternion conversion, the formula of the
whole-sentence call and the conversion back in plain floats (equal to them
to rounding; tested), because numpy calls on four keys cost more than the
arithmetic. At the end of the utterance the
last frame is a key-point, as :func:`~bayeshead.synthesis.squad.key_frames`
makes it.
"""
from __future__ import annotations

import numpy as np

from bayeshead.synthesis.squad import _squad_euler, _squad_interval_euler_f
from bayeshead.synthesis.trajectory import _check_covariances


class LiveTrajectory:
    """120 Hz angles from a stream of 60 Hz base poses.

    Parameters
    ----------
    covariances : ndarray (K, 3, 3)
    step : int
        Key-point spacing in 120 Hz frames.
    rng : Generator
        Source of the standard normals (one triple per 120 Hz frame).
    engine : {"numpy", "numba"}
        The engine of :func:`~bayeshead.synthesis.squad.squad` for an
        utterance of a single frame; the intervals do not need one.
    """

    def __init__(self, covariances, step: int, rng, *, engine: str = "numpy"):
        self.engine = engine
        self.chol = _check_covariances(covariances)
        self.chol_rows = self.chol.tolist()
        self.step = int(step)
        self.rng = rng
        self.n_known = 0  # 120 Hz frames whose base pose is known
        self.keys: list[tuple[int, np.ndarray]] = []  # (frame, Z) of keys not yet released
        self.next_interval = 0  # first key frame of the next interval to output (frames before it are out)

    def add(self, pose: np.ndarray, cluster: int, alpha: float) -> None:
        """The base pose of the next 60 Hz frame: 120 Hz frames ``2 t`` and ``2 t + 1``."""
        self.add_many(np.asarray(pose, dtype=float)[None], [cluster], alpha)

    def add_many(self, poses: np.ndarray, clusters, alpha: float) -> None:
        """The base poses of the next ``n`` 60 Hz frames: one standard normal triple per 120 Hz frame, in frame
        order (one draw of ``(2 n, 3)`` is ``n`` draws of ``(2, 3)``, so batches do not change the noise)."""
        n = poses.shape[0]
        e = self.rng.standard_normal((2 * n, 3))
        step, f = self.step, self.n_known
        for j in range(2 * n):
            if (f + j) % step == 0:
                self._add_key(f + j, poses[j // 2], int(clusters[j // 2]), alpha, e[j])
        self._last = (poses[-1], int(clusters[-1]), alpha, e[-2:])
        self.n_known += 2 * n

    def _add_key(self, f, pose, cluster, alpha, e) -> None:
        # Z = Y + alpha L_c E in Python floats: the products and sums of _color, in its order (the same bits)
        (l00, _, _), (l10, l11, _), (l20, l21, l22) = self.chol_rows[cluster]
        e0, e1, e2 = (float(v) for v in e)
        p0, p1, p2 = (float(v) for v in pose)
        w = (l00 * e0, l10 * e0 + l11 * e1, l20 * e0 + l21 * e1 + l22 * e2)
        self.keys.append((f, (p0 + alpha * w[0], p1 + alpha * w[1], p2 + alpha * w[2])))

    def emit(self) -> tuple[np.ndarray, np.ndarray]:
        """Frames whose SQUAD inputs are all known: (frames (n,), angles (n, 3))."""
        frames, angles = [], []
        while True:
            i = self._index(self.next_interval)
            if i is None or i + 2 >= len(self.keys):
                break
            fr, an = self._interval(i, last=False)
            frames.append(fr)
            angles.append(an)
            self._release(i)
        return self._cat(frames, angles)

    def finish(self, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
        """End of the utterance at ``n_frames`` 120 Hz frames: the rest, the last frame a key."""
        self.keys = [k for k in self.keys if k[0] < n_frames]
        last = n_frames - 1
        if not self.keys or self.keys[-1][0] != last:
            pose, cluster, alpha, e = self._last
            j = last - (self.n_known - 2)
            self._add_key(last, pose, cluster, alpha, e[j])
        frames, angles = [], []
        i = self._index(self.next_interval)
        while i is not None and i + 1 < len(self.keys):
            fr, an = self._interval(i, last=i + 2 == len(self.keys))
            frames.append(fr)
            angles.append(an)
            self._release(i)
            i = 1
        if not frames and self.next_interval == last:  # only the last key is left
            z = np.array(self.keys[-1][1])
            frames.append(np.array([last]))
            angles.append(_squad_euler(z[None], np.array([0]), 1, time_weighted=True, engine=self.engine))
        self.keys = []
        return self._cat(frames, angles)

    # ------------------------------------------------------------ helpers
    def _index(self, frame):
        for i, (f, _) in enumerate(self.keys):
            if f == frame:
                return i
        return None

    def _interval(self, i: int, *, last: bool):
        lo = max(i - 1, 0)
        hi = min(i + 2, len(self.keys) - 1)
        kf = [self.keys[j][0] for j in range(lo, hi + 1)]
        z = [self.keys[j][1] for j in range(lo, hi + 1)]
        x = _squad_interval_euler_f(z, [b - a for a, b in zip(kf, kf[1:])], i - lo, True, last)
        f0 = self.keys[i][0]
        return np.arange(f0, f0 + x.shape[0]), x

    def _release(self, i: int) -> None:
        self.next_interval = self.keys[i + 1][0]
        # keep key i (it is q_{i-1} of the next interval) and everything after
        del self.keys[: i]

    @staticmethod
    def _cat(frames, angles):
        if not frames:
            return np.empty(0, dtype=np.int64), np.empty((0, 3))
        return np.concatenate(frames).astype(np.int64), np.concatenate(angles)
