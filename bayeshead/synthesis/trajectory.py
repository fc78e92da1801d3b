"""From a cluster path to a head-motion trajectory (paper Sec. V-B, eq. 6; docs/method/trajectory.md).

The chain, per frame ``t`` at 120 Hz:

1. ``Y_t = mu_{c_t}``, the mean of the decoded cluster ``c_t``
   (:func:`synthesize_trajectory`, the paper), or any base pose path, e.g.
   the prosody regression's (:func:`synthesize_pose_trajectory`);
2. colored noise (eq. 6): ``Z_t = Y_t + alpha W_t`` with
   ``W_t ~ N(0, Sigma_{c_t})``, ``W_t = L_{c_t} E_t`` for the Cholesky factor
   ``L_k`` of ``Sigma_k`` and a standard normal ``E_t``;
3. key-points: ``Z`` at every ``step``-th frame plus the last;
4. SQUAD between the key-points on the rotation group, back to Euler angles:
   ``X`` (:mod:`bayeshead.synthesis.squad`).

Random numbers: one standard normal triple ``E_t`` is drawn for **every**
frame, as ``rng.standard_normal(cluster_path.shape + (3,))``, even though
only the key frames reach ``X``. The stream, and ``Z`` at every frame, are
then well defined, and passing that same array as ``standard_normal`` gives
the same trajectory bit for bit: the common-random-numbers path of the
calibration (draw ``E`` once, vary ``alpha``). Internally only the key rows
of ``E`` are coloured, with elementwise arithmetic that does not depend on
which rows are computed.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.synthesis.squad import DEFAULT_STEP, _squad_euler, key_frames


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A synthesized head-motion trajectory.

    Attributes
    ----------
    angles : ndarray, shape (..., T, 3)
        The smoothed trajectory ``X``: (pitch, yaw, roll) in degrees at 120 Hz.
    key_frames : ndarray of int, shape (n,)
        Frames used as key-points for SQUAD.
    mean_path : ndarray, shape (..., T, 3) or None
        ``Y``, the base pose path (with ``return_intermediate``): the cluster
        means along the path, or the poses given to
        :func:`synthesize_pose_trajectory`.
    noisy : ndarray, shape (..., T, 3) or None
        ``Z = Y + alpha W`` at every frame (with ``return_intermediate``).
    """

    angles: np.ndarray
    key_frames: np.ndarray
    mean_path: np.ndarray | None = None
    noisy: np.ndarray | None = None


def _check_alpha(alpha) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) or not np.isfinite(alpha) or alpha < 0:
        raise InputError(f"alpha: expected a finite noise attenuation >= 0, got {alpha!r}")
    return float(alpha)


def _check_covariances(covariances) -> np.ndarray:
    """Lower Cholesky factors ``(K, 3, 3)`` of the cluster covariances."""
    cov = np.asarray(covariances, dtype=float)
    if cov.ndim != 3 or cov.shape[1:] != (3, 3) or cov.shape[0] < 1:
        raise InputError(f"covariances: expected shape (K, 3, 3) in degrees^2, got {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise InputError("covariances: expected finite values, got NaN or infinity")
    scale = np.max(np.abs(cov), axis=(1, 2))
    asym = np.max(np.abs(cov - np.swapaxes(cov, 1, 2)), axis=(1, 2))
    bad = np.flatnonzero(asym > 1e-10 * np.maximum(scale, np.finfo(float).tiny))
    if bad.size:
        raise InputError(f"covariances: cluster {bad[0]} is not symmetric (max |S - S^T| = {asym[bad[0]]:.3g})")
    chol = np.zeros_like(cov)
    for k in range(cov.shape[0]):  # K is small (16); a per-cluster loop names the bad cluster
        try:
            chol[k] = np.linalg.cholesky(cov[k])
        except np.linalg.LinAlgError:
            eig = np.linalg.eigvalsh(cov[k])
            raise InputError(
                f"covariances: cluster {k} is not positive definite (smallest eigenvalue {eig[0]:.3g})"
            ) from None
    return chol


def _check_path(cluster_path, n_clusters: int) -> np.ndarray:
    path = np.asarray(cluster_path)
    if path.ndim < 1 or path.shape[-1] < 1 or not np.issubdtype(path.dtype, np.integer):
        raise InputError(
            f"cluster_path: expected integer cluster labels of shape (..., T) with T >= 1, "
            f"got shape {path.shape} of dtype {path.dtype}"
        )
    if path.size and (path.min() < 0 or path.max() >= n_clusters):
        raise InputError(
            f"cluster_path: labels must lie in [0, {n_clusters - 1}], got range [{path.min()}, {path.max()}]"
        )
    return path


def _standard_normal(shape: tuple, rng, standard_normal) -> np.ndarray:
    """The per-frame standard normals ``shape + (3,)``: given, or drawn from ``rng``."""
    if standard_normal is None:
        return as_generator(rng).standard_normal(shape + (3,))
    if rng is not None:
        raise InputError("standard_normal: pass either rng or pre-drawn standard_normal, not both")
    e = np.asarray(standard_normal, dtype=float)
    if e.shape != shape + (3,):
        raise InputError(f"standard_normal: expected shape {shape + (3,)} (cluster_path.shape + (3,)), got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise InputError("standard_normal: expected finite values, got NaN or infinity")
    return e


def _color(chol: np.ndarray, path: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``W_t = L_{c_t} E_t`` with ``L`` lower triangular, written out elementwise.

    Elementwise, so that each row's result does not depend on which other
    rows are computed (the key-rows-only path is bit-identical).
    """
    w = np.empty(e.shape)
    e0, e1, e2 = e[..., 0], e[..., 1], e[..., 2]
    w[..., 0] = chol[path, 0, 0] * e0
    w[..., 1] = chol[path, 1, 0] * e0 + chol[path, 1, 1] * e1
    w[..., 2] = chol[path, 2, 0] * e0 + chol[path, 2, 1] * e1 + chol[path, 2, 2] * e2
    return w


def colored_noise(cluster_path, covariances, *, alpha: float, rng=None, standard_normal=None) -> np.ndarray:
    """Colored noise ``alpha W_t``, ``W_t ~ N(0, Sigma_{c_t})`` (paper eq. 6).

    Parameters
    ----------
    cluster_path : array_like of int, shape (..., T)
        Cluster label of every frame (120 Hz).
    covariances : array_like, shape (K, 3, 3)
        Cluster covariances of (pitch, yaw, roll) in degrees^2, symmetric
        positive definite.
    alpha : float
        Noise attenuation, ``alpha >= 0``; 0 gives zeros.
    rng : Generator, int, SeedSequence or None
        Source of the standard normals (see the module notes for the draw).
    standard_normal : array_like, shape (..., T, 3), optional
        Pre-drawn standard normals ``E`` instead of ``rng`` (common random
        numbers: the result is exactly ``alpha`` times the ``alpha = 1`` one).

    Returns
    -------
    ndarray, shape (..., T, 3)
        ``alpha W`` in degrees. Add ``means[cluster_path]`` for ``Z``.
    """
    alpha = _check_alpha(alpha)
    chol = _check_covariances(covariances)
    path = _check_path(cluster_path, chol.shape[0])
    e = _standard_normal(path.shape, rng, standard_normal)
    return alpha * _color(chol, path, e)


def synthesize_trajectory(
    cluster_path,
    means,
    covariances,
    *,
    alpha: float,
    step: int = DEFAULT_STEP,
    rng=None,
    standard_normal=None,
    return_intermediate: bool = False,
    time_weighted: bool = True,
    engine: str = "auto",
) -> Trajectory:
    """Head motion from a cluster path: means, colored noise, key-points, SQUAD, Euler angles.

    Parameters
    ----------
    cluster_path : array_like of int, shape (T,) or (..., T)
        Cluster label per 120 Hz frame; a leading batch shape (takes,
        replicates) is synthesized in one vectorised pass.
    means : array_like, shape (K, 3)
        Cluster means ``mu_k`` of (pitch, yaw, roll) in degrees.
    covariances : array_like, shape (K, 3, 3)
        Cluster covariances ``Sigma_k`` in degrees^2 (positive definite).
    alpha : float
        Noise attenuation ``alpha >= 0``; 0 smooths the path of means.
    step : int, default 20
        Key-point spacing in frames (6 key-points per second at 120 Hz).
    rng : Generator, int, SeedSequence or None
        Source of the noise: ``rng.standard_normal(cluster_path.shape + (3,))``.
    standard_normal : array_like, shape (..., T, 3), optional
        Those standard normals, pre-drawn (common random numbers); excludes ``rng``.
    return_intermediate : bool, default False
        Also return ``Y`` and ``Z`` at every frame.
    time_weighted : bool, default True
        SQUAD control points weighted by the interval lengths (see
        :func:`bayeshead.synthesis.squad`); equal to the paper's formula on
        equally spaced key-points.
    engine : {"auto", "numba", "numpy"}, default "auto"
        SQUAD's loop (:func:`bayeshead.synthesis.squad.squad`): compiled by
        numba when it is installed, or numpy (which never imports numba).

    Returns
    -------
    Trajectory
        ``angles`` ``(..., T, 3)`` in degrees, and the key frames.
    """
    alpha = _check_alpha(alpha)
    chol = _check_covariances(covariances)
    mu = np.asarray(means, dtype=float)
    if mu.shape != (chol.shape[0], 3) or not np.all(np.isfinite(mu)):
        raise InputError(
            f"means: expected finite cluster means of shape (K, 3) = {(chol.shape[0], 3)} "
            f"(K from covariances), got shape {mu.shape}"
        )
    path = _check_path(cluster_path, chol.shape[0])
    e = _standard_normal(path.shape, rng, standard_normal)
    # Y_t = mu_{c_t}, looked up only at the frames needed
    return _render(lambda rows: mu[path[..., rows]], path, chol, e, alpha, step, return_intermediate, time_weighted, engine)


def synthesize_pose_trajectory(
    poses,
    cluster_path,
    covariances,
    *,
    alpha: float,
    step: int = DEFAULT_STEP,
    rng=None,
    standard_normal=None,
    return_intermediate: bool = False,
    time_weighted: bool = True,
    engine: str = "auto",
) -> Trajectory:
    """Head motion from a continuous base pose path: colored noise, key-points, SQUAD, Euler angles.

    The same stage as :func:`synthesize_trajectory` with ``Y`` given instead
    of looked up: ``Z_t = Y_t + alpha W_t``, ``W_t ~ N(0, Sigma_{c_t})``, the
    noise still coloured by the cluster path. ``synthesize_trajectory(c,
    means, ...)`` is ``synthesize_pose_trajectory(means[c], c, ...)`` bit for
    bit (the paper's ``Y``); the synthesizer's ``method="regression"`` passes
    the prosody regression's output.

    Parameters
    ----------
    poses : array_like, shape (..., T, 3)
        ``Y``, the base pose (pitch, yaw, roll) in degrees at every 120 Hz
        frame; broadcast against ``cluster_path.shape + (3,)`` (one path of
        poses for a batch of replicates, say).
    cluster_path : array_like of int, shape (T,) or (..., T)
        Cluster label per frame: whose covariance colours the noise.
    covariances : array_like, shape (K, 3, 3)
        Cluster covariances ``Sigma_k`` in degrees^2 (positive definite).
    alpha, step, rng, standard_normal, return_intermediate, time_weighted, engine
        As in :func:`synthesize_trajectory`.

    Returns
    -------
    Trajectory
        ``angles`` with the broadcast batch shape, ``(..., T, 3)``.
    """
    alpha = _check_alpha(alpha)
    chol = _check_covariances(covariances)
    path = _check_path(cluster_path, chol.shape[0])
    y = np.asarray(poses, dtype=float)
    if y.ndim < 2 or y.shape[-2:] != (path.shape[-1], 3) or not np.all(np.isfinite(y)):
        raise InputError(
            f"poses: expected finite poses of shape (..., T, 3) with T = {path.shape[-1]} frames "
            f"(the cluster path's), got shape {y.shape}"
        )
    try:
        shape = np.broadcast_shapes(y.shape[:-2], path.shape[:-1])
    except ValueError:
        raise InputError(
            f"poses, cluster_path: batch shapes {y.shape[:-2]} and {path.shape[:-1]} do not broadcast"
        ) from None
    path = np.broadcast_to(path, shape + path.shape[-1:])
    y = np.broadcast_to(y, shape + y.shape[-2:])
    e = _standard_normal(path.shape, rng, standard_normal)
    return _render(lambda rows: y[..., rows, :], path, chol, e, alpha, step, return_intermediate, time_weighted, engine)


def _render(base, path, chol, e, alpha, step, return_intermediate, time_weighted, engine="auto") -> Trajectory:
    """The shared stage: ``Z = Y + alpha L_c E`` at the key frames (or every frame), SQUAD, Euler angles.

    ``base(rows)`` gives ``Y`` at the frames ``rows`` (an index array or
    ``slice(None)``). Only the key rows are computed unless the intermediate
    signals are asked for; the arithmetic is elementwise, so both give the
    same key values bit for bit.
    """
    n_frames = path.shape[-1]
    kf = key_frames(n_frames, step=step)
    if return_intermediate:
        y = np.array(base(slice(None)))
        z = y + alpha * _color(chol, path, e)
        z_keys = z[..., kf, :]
    else:
        z_keys = base(kf) + alpha * _color(chol, path[..., kf], e[..., kf, :])
        y = z = None
    x = _squad_euler(z_keys, kf, n_frames, time_weighted=time_weighted, engine=engine)
    return Trajectory(angles=x, key_frames=kf, mean_path=y, noisy=z)


def apply_amplitude(angles, gains, *, center=None) -> np.ndarray:
    """Scale a trajectory about its sentence mean: ``X' = m + a (X - m)`` (docs/method/trajectory.md).

    Parameters
    ----------
    angles : array_like, shape (..., T, 3)
        Trajectories in degrees.
    gains : float or array_like, shape (3,) or (..., 3)
        Non-negative gain per angle (pitch, yaw, roll), one shared gain, or
        one row per trajectory of the batch.
    center : array_like, shape (..., 3), optional
        The centre ``m``; default the mean over time of each trajectory.

    Returns
    -------
    ndarray, shape (..., T, 3)
    """
    x = np.asarray(angles, dtype=float)
    if x.ndim < 2 or x.shape[-1] != 3:
        raise InputError(f"angles: expected shape (..., T, 3) in degrees, got {x.shape}")
    a = np.asarray(gains, dtype=float)
    if a.ndim > 0 and a.shape[-1] != 3:
        raise InputError(f"gains: expected a scalar or shape (..., 3) (pitch, yaw, roll), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(f"gains: expected finite gains >= 0, got {a.tolist()}")
    if center is None:
        m = x.mean(axis=-2, keepdims=True)
    else:
        m = np.asarray(center, dtype=float)
        if m.shape[-1:] != (3,):
            raise InputError(f"center: expected shape (..., 3) in degrees, got {m.shape}")
        m = m[..., None, :]
    a = a[..., None, :] if a.ndim > 0 else a
    try:
        return m + a * (x - m)
    except ValueError:
        raise InputError(
            f"gains, center: shapes {np.shape(gains)}, {np.shape(center)} do not broadcast "
            f"against angles {x.shape} (batch {x.shape[:-2]})"
        ) from None
