"""Vectorised simulator of one emotion's corpus statistics (docs/method/bayes.md).

The calibration of ``theta = (alpha, a_pitch, a_yaw, a_roll)`` compares the
Sec. 4 statistics of an emotion's training sentences with those of R
synthesized replicates of the same sentences. This module is the simulator:
set up once per emotion, then evaluated for batches of ``theta``.

Setup (:func:`build_simulator`): the MAP cluster path and the noise-free
base pose path ``Y_u`` of every sentence are fixed (decoded once by the
model, :func:`emotion_sentences`: the cluster means along the path for
``method="paper"``, the MMSE output of the pose regression for
``method="regression"``, exactly what the model synthesizes), and the
standard normals of the colored noise are drawn once, ``E_u`` of shape
``(R, T_u, 3)`` per sentence (common random numbers, so the statistics are
smooth in ``theta``). A replicate ``r`` of sentence ``u`` is then the true
pipeline of :func:`bayeshead.synthesis.trajectory.synthesize_pose_trajectory`:
``Y_u`` plus colored noise ``alpha L_c E_{u,r}`` (the path's cluster
covariances) at every frame, key-points (the model's spacing), SQUAD, Euler
angles, and the gains about the sentence mean, ``X' = m + a (X - m)``
(:func:`~bayeshead.synthesis.trajectory.apply_amplitude`). There are **three
gains**, one per angle: the corpus statistics are per angle, and a shared
gain is the special case ``a_pitch = a_yaw = a_roll``.

Statistics (:data:`STATISTICS`, pooled over the emotion's sentences exactly
as :mod:`bayeshead.analysis.statistics` computes them): motion coefficient
per angle (deg), mean range per angle (deg), mean and std of the velocity
magnitude (deg/s).

Two evaluations of the same simulator:

``exact=True``
    The pipeline itself, for every (theta, replicate, sentence): about
    0.1 s per theta for 30 sentences and R = 20. For validation.
``exact=False`` (default, the surrogate)
    With the noise fixed, each replicate depends on ``alpha`` alone, and
    the gains act after SQUAD in closed form: the motion coefficients and
    ranges scale by ``a_d``, the mean squared velocity is
    ``sum_d a_d^2 M_d(alpha)``. Only the mean velocity magnitude
    ``mean_t |a * dx_t(alpha)|`` does not separate; it is homogeneous of
    degree one in ``a`` and smooth in the direction of ``a``. So the setup
    runs the exact pipeline at ``n_alpha_nodes`` Chebyshev-Lobatto nodes of
    ``sqrt(alpha / alpha_max)`` (nodes dense at small alpha, including
    alpha = 0) and tabulates, per replicate:

    - motion coefficient and ``M_d`` (Chebyshev interpolation: they are
      analytic in ``alpha``);
    - the mean velocity magnitude for unit gain vectors on a tensor grid of
      Chebyshev nodes of the two spherical angles of ``a / |a|`` on the
      positive octant, times the alpha nodes (tensor Chebyshev
      interpolation, then times ``|a|``);
    - the mean range on a grid uniform in ``sqrt(alpha / alpha_max)``
      (linear interpolation: a range is a max over frames, only piecewise
      smooth in ``alpha``), from the per-frame Chebyshev interpolant of the
      trajectories in ``alpha`` (its own error is about 1e-7 deg).

    One evaluation then costs O(R * table size) per theta, independent of
    the number of frames (about 0.5 ms for 32 thetas and R = 20, with one
    BLAS thread: :func:`single_thread_blas`). Its error against the exact
    pipeline is measured by :func:`surrogate_error` and in the tests. On the
    shipped corpus (4 emotions x 30 sentences, prior draws of theta) it is
    at most 3e-5 deg (motion coefficients), 9e-4 deg (ranges) and 0.015
    deg/s (velocity), below 3 % of the replicate standard deviation of every
    statistic for ``alpha >= 0.1``: an order of magnitude below the Monte
    Carlo error of the replicate mean (``sd / sqrt(R)``, 22 % of sd for R =
    20). As ``alpha -> 0`` the replicate spread itself vanishes while the
    error of the gain-direction interpolation (about 1e-3 deg/s) does not:
    for ``alpha < 0.1`` the error reaches 35 % of that (tiny) sd.
"""
from __future__ import annotations

import dataclasses
import numbers

import numpy as np
from numpy.polynomial import chebyshev

from bayeshead._errors import InputError
from bayeshead._parallel import single_thread_blas  # noqa: F401 - re-exported (calibration, tests)
from bayeshead._random import as_generator
from bayeshead.analysis.statistics import mean_range, motion_coefficient, velocity_stats
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES
from bayeshead.synthesis.squad import DEFAULT_STEP as KEY_STEP
from bayeshead.synthesis.trajectory import apply_amplitude, synthesize_pose_trajectory

STATISTICS = tuple(f"motion_{a}" for a in ANGLE_NAMES) + tuple(f"range_{a}" for a in ANGLE_NAMES) + (
    "velocity_mean",
    "velocity_std",
)
"""Names of the 8 statistics, in column order: motion coefficient per angle
(deg), mean range per angle (deg), velocity magnitude mean and std (deg/s)."""

PARAMETERS = ("alpha", "gain_pitch", "gain_yaw", "gain_roll")
"""Names of the 4 columns of ``theta``."""

MIN_REPLICATES = len(STATISTICS) + 3
"""Fewest replicates for the synthetic likelihood: the sample covariance of the 8 statistics is
non-singular from R = 9 on, and the inverse of it, which the likelihood uses, has a finite,
correctable bias, E[S^-1] = (R - 1) / (R - d - 2) Sigma^-1, from R = d + 3 = 11 on."""

MIN_SENTENCES = 2
"""Fewest training sentences an emotion needs to be calibrated."""

_BATCH = 256
"""Thetas per block of the exact pipeline (bounds its memory)."""


# ---------------------------------------------------------------------------
# statistics of recorded (or any) motion


def corpus_statistics(motions, *, rate: float = MOTION_RATE) -> np.ndarray:
    """The 8 calibration statistics of a list of sentences, via :mod:`bayeshead.analysis.statistics`.

    Parameters
    ----------
    motions : sequence of array_like, each (T_u, 3)
        Euler angles (pitch, yaw, roll) in degrees at ``rate``.
    rate : float
        Frame rate in Hz.

    Returns
    -------
    ndarray, shape (8,)
        In the order of :data:`STATISTICS`.
    """
    vel = velocity_stats(motions, rate=rate)
    return np.concatenate([motion_coefficient(motions), mean_range(motions), [vel.mean, vel.std]])


class _Accumulator:
    """Pooled sums of the statistics over sentences, for a batch of trajectories ``(..., T_u, 3)``."""

    def __init__(self, rate: float):
        self.rate = float(rate)
        self.ss = self.rng = self.vsum = self.v2sum = self.m2 = 0.0
        self.n_frames = self.n_vel = self.n_sent = 0

    def add(self, x: np.ndarray) -> None:
        centred = x - x.mean(axis=-2, keepdims=True)
        self.ss = self.ss + np.einsum("...td,...td->...d", centred, centred)
        self.rng = self.rng + (x.max(axis=-2) - x.min(axis=-2))
        d = np.diff(x, axis=-2) * self.rate
        q = d * d
        v2 = q.sum(axis=-1)
        self.m2 = self.m2 + q.sum(axis=-2)
        self.vsum = self.vsum + np.sqrt(v2).sum(axis=-1)
        self.v2sum = self.v2sum + v2.sum(axis=-1)
        self.n_frames += x.shape[-2]
        self.n_vel += x.shape[-2] - 1
        self.n_sent += 1

    def statistics(self) -> np.ndarray:
        """``(..., 8)`` in the order of :data:`STATISTICS`."""
        psi = np.sqrt(self.ss / self.n_frames)
        vmean = self.vsum / self.n_vel
        vstd = np.sqrt(np.maximum(self.v2sum / self.n_vel - vmean * vmean, 0.0))
        return np.concatenate([psi, self.rng / self.n_sent, vmean[..., None], vstd[..., None]], axis=-1)


# ---------------------------------------------------------------------------
# the emotion's training sentences


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionSentences:
    """An emotion's training sentences with their decoded cluster paths and base poses.

    Attributes
    ----------
    emotion : str
    utterance_ids : tuple of str
    paths : tuple of ndarray of int64, each (T_u,)
        MAP cluster path (Viterbi, at 60 Hz) brought to the sentence's 120 Hz length.
    motions : tuple of ndarray, each (T_u, 3)
        The recorded head motion in degrees.
    poses : tuple of ndarray, each (T_u, 3), or None
        The model's noise-free base pose path ``Y`` in degrees at 120 Hz
        (:meth:`HeadMotionSynthesizer.base_trajectory`); None: the cluster
        means along the paths.
    step : int
        The model's key-point spacing in frames.
    """

    emotion: str
    utterance_ids: tuple
    paths: tuple
    motions: tuple
    poses: tuple | None = None
    step: int = KEY_STEP

    def observed_statistics(self) -> np.ndarray:
        """The 8 statistics of the recorded motion, ``(8,)`` (:func:`corpus_statistics`)."""
        return corpus_statistics(list(self.motions))


def emotion_sentences(model, corpus, emotion) -> EmotionSentences:
    """Decode an emotion's training sentences: the utterances of ``corpus`` in ``model.train_ids_``.

    Parameters
    ----------
    model : HeadMotionSynthesizer
        Fitted; its ``train_ids_`` select the sentences.
    corpus : Corpus
        Holds the training utterances (motion and prosody).
    emotion : str

    Raises
    ------
    InputError
        When the emotion has fewer than :data:`MIN_SENTENCES` training
        sentences in ``corpus``.
    """
    e = model._emotion(emotion)
    train = set(model.train_ids_)
    utts = [u for u in corpus if u.emotion == e and u.utterance_id in train]
    model.check_training_utterances(utts)
    if len(utts) < MIN_SENTENCES:
        raise InputError(
            f"emotion {e!r}: {len(utts)} training sentence(s) in the corpus; calibration needs at least "
            f"{MIN_SENTENCES} (utterances of the corpus whose ids are in the model's train_ids_)"
        )
    missing = [u.utterance_id for u in utts if not u.has_prosody]
    if missing:
        raise InputError(f"corpus: training utterance {missing[0]} has no prosody; cannot decode it")
    bases = [model.base_trajectory(u.prosody, e, speaker=u.speaker, n_frames=u.motion.shape[0]) for u in utts]
    return EmotionSentences(
        emotion=e,
        utterance_ids=tuple(u.utterance_id for u in utts),
        paths=tuple(b.clusters for b in bases),
        motions=tuple(np.asarray(u.motion, dtype=np.float64) for u in utts),
        poses=tuple(b.poses for b in bases),
        step=int(model.key_step_),
    )


# ---------------------------------------------------------------------------
# the simulator


def _cheb_nodes(n: int) -> np.ndarray:
    """Chebyshev nodes of the first kind on [-1, 1], ``(n,)``."""
    return np.cos(np.pi * (np.arange(n) + 0.5) / n)


def _lobatto_nodes(n: int) -> np.ndarray:
    """Chebyshev-Lobatto nodes (extrema, including both ends) on [-1, 1], ``(n,)``."""
    return np.cos(np.pi * np.arange(n) / (n - 1))


def _to_x(u):
    """Chebyshev variable ``x`` in [-1, 1] of ``u = alpha / alpha_max`` in [0, 1]: ``x = 2 sqrt(u) - 1``.

    The square root puts more nodes at small alpha, where the mean velocity
    magnitude bends fastest (frames whose velocity is near zero at alpha = 0).
    """
    return 2.0 * np.sqrt(u) - 1.0


def _from_x(x):
    """Inverse of :func:`_to_x`."""
    return (0.5 * (x + 1.0)) ** 2


def _to_coefficients(values: np.ndarray, vinv: np.ndarray, axis: int) -> np.ndarray:
    """Chebyshev coefficients along ``axis`` from values at the nodes (``vinv`` = inverse Vandermonde)."""
    return np.moveaxis(np.tensordot(vinv, values, axes=([1], [axis])), 0, axis)


@dataclasses.dataclass(frozen=True, eq=False)
class _Tables:
    """Surrogate tables (see the module notes); ``J`` alpha nodes, ``K`` direction nodes per angle."""

    psi: np.ndarray  # (J, R, 3) Chebyshev coefficients in alpha of the motion coefficient at gain 1
    m2: np.ndarray  # (J, R, 3) ... of the mean squared velocity per angle, (deg/s)^2
    velocity: np.ndarray  # (J, R, K, K) coefficients in (alpha, phi, psi) of the mean |v| at |a| = 1
    range_grid: np.ndarray  # (G, R, 3) mean range at gain 1 on a uniform alpha grid


@dataclasses.dataclass(frozen=True, eq=False)
class StatisticsSimulator:
    """Corpus statistics of one emotion's sentences as a function of ``theta`` (see the module notes).

    Build with :func:`build_simulator`.

    Attributes
    ----------
    paths : tuple of ndarray of int, each (T_u,)
        Cluster path per sentence at 120 Hz (fixed): whose covariances colour the noise.
    means, covariances : ndarray (K, 3), (K, 3, 3)
        The codebook (degrees, degrees^2).
    standard_normals : tuple of ndarray, each (R, T_u, 3)
        The common random numbers.
    alpha_max : float
        Upper end of the surrogate's alpha domain ``[0, alpha_max]``.
    step : int
        Key-point spacing in frames.
    rate : float
        Frame rate in Hz.
    tables : _Tables or None
        Surrogate tables (None: exact evaluation only).
    poses : tuple of ndarray, each (T_u, 3), or None
        The noise-free base pose path per sentence (degrees); None: the
        cluster means along the paths, ``means[paths[u]]`` (the paper's).
    """

    paths: tuple
    means: np.ndarray
    covariances: np.ndarray
    standard_normals: tuple
    alpha_max: float
    step: int = KEY_STEP
    rate: float = MOTION_RATE
    tables: _Tables | None = None
    poses: tuple | None = None

    def base_poses(self) -> tuple:
        """``Y_u`` per sentence, ``(T_u, 3)`` each: ``poses``, or the cluster means along the paths."""
        if self.poses is not None:
            return self.poses
        return tuple(self.means[p] for p in self.paths)

    @property
    def n_replicates(self) -> int:
        return int(self.standard_normals[0].shape[0])

    @property
    def n_sentences(self) -> int:
        return len(self.paths)

    @property
    def n_frames(self) -> int:
        """Total number of frames over the sentences (one replicate)."""
        return int(sum(p.size for p in self.paths))

    # ----------------------------------------------------------------- input
    def _theta(self, theta, exact: bool) -> np.ndarray:
        th = np.asarray(theta, dtype=float)
        if th.ndim == 1:
            th = th[None]
        if th.ndim != 2 or th.shape[1] != len(PARAMETERS):
            raise InputError(f"theta: expected shape (n, 4) = (alpha, gain_pitch, gain_yaw, gain_roll), got {np.shape(theta)}")
        if not np.all(np.isfinite(th)):
            raise InputError("theta: expected finite values, got NaN or infinity")
        if np.any(th < 0):
            raise InputError(f"theta: alpha and gains must be >= 0, got minimum {th.min():.4g}")
        if not exact and np.any(th[:, 0] > self.alpha_max):
            raise InputError(
                f"theta: alpha {th[:, 0].max():.4g} outside the surrogate's domain [0, {self.alpha_max:g}]; "
                "build the simulator with a larger alpha_max or use exact=True"
            )
        return th

    def _replicates(self, replicates, n: int) -> np.ndarray | None:
        if replicates is None:
            return None
        idx = np.asarray(replicates)
        if idx.shape != (n,) or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"replicates: expected {n} integer replicate indices (one per theta), got shape {idx.shape}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_replicates):
            raise InputError(f"replicates: indices must lie in [0, {self.n_replicates - 1}], got [{idx.min()}, {idx.max()}]")
        return idx.astype(np.int64)

    # -------------------------------------------------------------- simulate
    def simulate(self, theta, *, exact: bool | None = None, replicates=None) -> np.ndarray:
        """Statistics of the replicates at each ``theta``.

        Parameters
        ----------
        theta : array_like, shape (n, 4) or (4,)
            ``(alpha, gain_pitch, gain_yaw, gain_roll)``, all ``>= 0``.
        exact : bool, optional
            Run the true pipeline (slow) instead of the surrogate; default
            the surrogate when its tables exist.
        replicates : array_like of int, shape (n,), optional
            One replicate index per theta: only that replicate is simulated.

        Returns
        -------
        ndarray, shape (n, R, 8), or (n, 8) with ``replicates``
            Columns as :data:`STATISTICS` (degrees, deg/s).
        """
        if exact is None:
            exact = self.tables is None
        if not exact and self.tables is None:
            raise InputError("exact: this simulator was built without surrogate tables; use exact=True")
        th = self._theta(theta, exact)
        idx = self._replicates(replicates, th.shape[0])
        if exact:
            blocks = [
                self._exact(th[i : i + _BATCH], None if idx is None else idx[i : i + _BATCH])
                for i in range(0, th.shape[0], _BATCH)
            ]
            out = np.concatenate(blocks) if blocks else np.zeros((0, self.n_replicates, len(STATISTICS)))
        else:  # blocks of thetas keep the (theta, replicate, table) temporaries near 16 MB
            per = (1 if idx is not None else self.n_replicates) * self.tables.velocity[:, 0].size
            block = max(1, 2**21 // per)
            out = np.concatenate(
                [self._surrogate(th[i : i + block], None if idx is None else idx[i : i + block]) for i in range(0, th.shape[0], block)]
            ) if th.shape[0] else np.zeros((0, self.n_replicates, len(STATISTICS)))
        return out[:, 0] if idx is not None else out

    def _exact(self, th: np.ndarray, idx) -> np.ndarray:
        """The true pipeline: ``(n, R or 1, 8)``."""
        acc = _Accumulator(self.rate)
        alpha, gains = th[:, 0], th[:, 1:]
        for path, y, e in zip(self.paths, self.base_poses(), self.standard_normals):
            e = e[None] if idx is None else e[idx][:, None]  # (1, R, T, 3) or (n, 1, T, 3)
            # colored noise is linear in E: alpha L E = L (alpha E), so one call covers every alpha
            sn = alpha[:, None, None, None] * e
            x = synthesize_pose_trajectory(
                y, np.broadcast_to(path, sn.shape[:-1]), self.covariances, alpha=1.0, step=self.step, standard_normal=sn
            ).angles
            acc.add(apply_amplitude(x, gains[:, None, :]))
        return acc.statistics()

    def _surrogate(self, th: np.ndarray, idx) -> np.ndarray:
        """The tabulated surrogate: ``(n, R or 1, 8)``."""
        t = self.tables
        n = th.shape[0]
        alpha, gains = th[:, 0], th[:, 1:]
        ta = chebyshev.chebvander(_to_x(alpha / self.alpha_max), t.psi.shape[0] - 1)  # (n, J)

        def in_alpha(coef):  # (J, R, ...) -> (n, R or 1, ...)
            if idx is None:
                return (ta @ coef.reshape(coef.shape[0], -1)).reshape((n,) + coef.shape[1:])
            return np.einsum("nj,jn...->n...", ta, coef[:, idx])[:, None]

        psi = in_alpha(t.psi) * gains[:, None, :]
        m2 = np.einsum("nrd,nd->nr", in_alpha(t.m2), gains * gains)

        g = t.range_grid.shape[0] - 1
        pos = np.sqrt(alpha / self.alpha_max) * g
        i0 = np.clip(np.floor(pos).astype(np.int64), 0, g - 1)
        w = (pos - i0)[:, None, None]
        lo = t.range_grid[i0] if idx is None else t.range_grid[i0, idx][:, None]
        hi = t.range_grid[i0 + 1] if idx is None else t.range_grid[i0 + 1, idx][:, None]
        rng = ((1.0 - w) * lo + w * hi) * gains[:, None, :]

        norm = np.sqrt(np.sum(gains * gains, axis=1))
        unit = np.divide(gains, norm[:, None], out=np.zeros_like(gains), where=norm[:, None] > 0)
        phi = np.arccos(np.clip(unit[:, 2], 0.0, 1.0))
        azimuth = np.arctan2(unit[:, 1], unit[:, 0])
        k = t.velocity.shape[-1] - 1
        tp = chebyshev.chebvander(phi / (np.pi / 4) - 1.0, k)
        ts = chebyshev.chebvander(azimuth / (np.pi / 4) - 1.0, k)
        vel = in_alpha(t.velocity)  # (n, R, K, K)
        vmean = np.einsum("nrj,nj->nr", np.einsum("nrjk,nk->nrj", vel, ts), tp) * norm[:, None]
        vstd = np.sqrt(np.maximum(m2 - vmean * vmean, 0.0))
        return np.concatenate([psi, rng, vmean[..., None], vstd[..., None]], axis=-1)


def _check_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def build_simulator(
    paths,
    means,
    covariances,
    *,
    poses=None,
    n_replicates: int = 20,
    rng=None,
    alpha_max: float = 3.0,
    surrogate: bool = True,
    step: int = KEY_STEP,
    rate: float = MOTION_RATE,
    n_alpha_nodes: int = 13,
    n_direction_nodes: int = 12,
    n_range_grid: int = 257,
) -> StatisticsSimulator:
    """Set up the simulator of one emotion: draw the common random numbers, tabulate the surrogate.

    Parameters
    ----------
    paths : sequence of array_like of int, each (T_u,)
        Cluster path per sentence at 120 Hz (:func:`emotion_sentences`):
        the noise of frame t is coloured by the covariance of ``paths[u][t]``.
    means : array_like, shape (K, 3)
        Cluster means in degrees: the base pose ``means[paths[u]]`` when
        ``poses`` is not given (the paper's method).
    covariances : array_like, shape (K, 3, 3)
        Cluster covariances in degrees^2.
    poses : sequence of array_like, each (T_u, 3), optional
        The noise-free base pose path of each sentence in degrees
        (:attr:`EmotionSentences.poses`: what the model synthesizes before
        the noise); default ``means[paths[u]]``.
    n_replicates : int, default 20
        ``R``; at least :data:`MIN_REPLICATES` for the synthetic likelihood.
    rng : Generator, int, SeedSequence or None
        Source of the standard normals: ``rng.standard_normal((R, T_u, 3))``
        for each sentence in order.
    alpha_max : float, default 3
        The surrogate covers ``alpha`` in ``[0, alpha_max]`` (the prior's support).
    surrogate : bool, default True
        Build the tables (a few seconds for 30 sentences); without them only
        ``exact=True`` evaluation is possible.
    step : int, default 20
        Key-point spacing in frames.
    rate : float, default 120
        Frame rate in Hz.
    n_alpha_nodes, n_direction_nodes, n_range_grid : int
        Table sizes: Chebyshev nodes in alpha (13), in each spherical angle
        of the gain direction (12), grid points in ``sqrt(alpha)`` for the
        ranges (257). See the module notes for the error they give.

    Returns
    -------
    StatisticsSimulator
    """
    n_rep = _check_count(n_replicates, "n_replicates", 1)
    plist = [np.asarray(p) for p in paths]
    if not plist:
        raise InputError("paths: expected at least one sentence, got none")
    for i, p in enumerate(plist):
        if p.ndim != 1 or p.size < 2 or not np.issubdtype(p.dtype, np.integer):
            raise InputError(f"paths[{i}]: expected integer cluster labels of shape (T,) with T >= 2, got shape {p.shape} of dtype {p.dtype}")
    if isinstance(alpha_max, bool) or not isinstance(alpha_max, numbers.Real) or not (0 < alpha_max < np.inf):
        raise InputError(f"alpha_max: expected a finite positive upper end of the alpha domain, got {alpha_max!r}")
    ylist = None
    if poses is None and np.ndim(means) != 2:
        raise InputError(f"means: expected cluster means of shape (K, 3) in degrees (or pass poses), got shape {np.shape(means)}")
    if poses is not None:
        ylist = [np.asarray(y, dtype=float) for y in poses]
        if len(ylist) != len(plist):
            raise InputError(f"poses: expected one base pose path per sentence ({len(plist)}), got {len(ylist)}")
        for i, (y, p) in enumerate(zip(ylist, plist)):
            if y.shape != (p.size, 3) or not np.all(np.isfinite(y)):
                raise InputError(f"poses[{i}]: expected finite poses of shape ({p.size}, 3) in degrees (the path's frames), got shape {y.shape}")
    gen = as_generator(rng)
    normals = tuple(gen.standard_normal((n_rep, p.size, 3)) for p in plist)
    sim = StatisticsSimulator(
        paths=tuple(p.astype(np.int64) for p in plist),
        means=np.asarray(means, dtype=float),
        covariances=np.asarray(covariances, dtype=float),
        standard_normals=normals,
        alpha_max=float(alpha_max),
        step=_check_count(step, "step", 1),
        rate=float(rate),
        poses=None if ylist is None else tuple(ylist),
    )
    if not surrogate:
        return sim
    tables = _build_tables(
        sim,
        _check_count(n_alpha_nodes, "n_alpha_nodes", 2),
        _check_count(n_direction_nodes, "n_direction_nodes", 2),
        _check_count(n_range_grid, "n_range_grid", 2),
    )
    return dataclasses.replace(sim, tables=tables)


def _velocity_sums_numpy(q: np.ndarray, unit2: np.ndarray, out: np.ndarray) -> None:
    """``out[j, r, k] += sum_t sqrt(q[j, r, t] . unit2[:, k])``: q ``(J, R, T, 3)``, unit2 ``(3, D)``."""
    for j in range(q.shape[0]):  # (R, T, D) per node keeps the temporary small
        out[j] += np.sqrt(q[j] @ unit2).sum(axis=1)


def _velocity_sums_loops(q, unit2, out):  # pragma: no cover - runs compiled by numba
    """:func:`_velocity_sums_numpy` as loops: no (R, T, D) temporary."""
    n_j, n_r, n_t = q.shape[0], q.shape[1], q.shape[2]
    n_d = unit2.shape[1]
    acc = np.empty(n_d)
    for j in range(n_j):
        for r in range(n_r):
            acc[:] = 0.0
            for t in range(n_t):
                q0, q1, q2 = q[j, r, t, 0], q[j, r, t, 1], q[j, r, t, 2]
                for k in range(n_d):
                    acc[k] += np.sqrt(q0 * unit2[0, k] + q1 * unit2[1, k] + q2 * unit2[2, k])
            for k in range(n_d):
                out[j, r, k] += acc[k]


_KERNEL: list = []


def _velocity_sums(q: np.ndarray, unit2: np.ndarray, out: np.ndarray) -> None:
    """The numba-compiled kernel when numba is installed (compiled once, cached on disk), else numpy."""
    if not _KERNEL:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNEL.append(None)
        else:
            _KERNEL.append(numba.njit(cache=True, nogil=True)(_velocity_sums_loops))
    if _KERNEL[0] is None:  # pragma: no cover
        _velocity_sums_numpy(q, unit2, out)
    else:
        _KERNEL[0](q, np.ascontiguousarray(unit2), out)


def _build_tables(sim: StatisticsSimulator, n_alpha: int, n_dir: int, n_grid: int) -> _Tables:
    """Run the exact pipeline at the alpha nodes and tabulate (see the module notes)."""
    # Lobatto nodes include alpha = 0, where the replicate spread vanishes: the error does too
    x_nodes = _lobatto_nodes(n_alpha)
    alphas = sim.alpha_max * _from_x(x_nodes)
    vinv_a = np.linalg.inv(chebyshev.chebvander(x_nodes, n_alpha - 1))
    d_nodes = _cheb_nodes(n_dir)
    vinv_d = np.linalg.inv(chebyshev.chebvander(d_nodes, n_dir - 1))
    phi, azi = np.meshgrid(np.pi / 4 * (d_nodes + 1.0), np.pi / 4 * (d_nodes + 1.0), indexing="ij")
    unit = np.stack([np.sin(phi) * np.cos(azi), np.sin(phi) * np.sin(azi), np.cos(phi)], axis=-1).reshape(-1, 3)
    unit2 = (unit * unit).T  # (3, K*K)
    grid_x = np.linspace(-1.0, 1.0, n_grid)  # uniform in sqrt(alpha / alpha_max)
    grid_basis = chebyshev.chebvander(grid_x, n_alpha - 1)  # (G, J)

    n_rep = sim.n_replicates
    acc = _Accumulator(sim.rate)
    vsum = np.zeros((n_alpha, n_rep, unit.shape[0]))
    range_sum = np.zeros((n_grid, n_rep, 3))
    for path, y, e in zip(sim.paths, sim.base_poses(), sim.standard_normals):
        sn = alphas[:, None, None, None] * e[None]
        x = synthesize_pose_trajectory(
            y, np.broadcast_to(path, sn.shape[:-1]), sim.covariances, alpha=1.0, step=sim.step, standard_normal=sn
        ).angles  # (J, R, T, 3)
        acc.add(x)
        d = np.diff(x, axis=-2) * sim.rate
        _velocity_sums(np.ascontiguousarray(d * d), unit2, vsum)
        # per-frame Chebyshev coefficients in alpha, frames leading so that max/min run over rows
        coef = vinv_a @ np.moveaxis(x, 2, 1).reshape(n_alpha, -1)  # (J, T * R * 3)
        gblock = max(1, 2**22 // coef.shape[1])
        for g0 in range(0, n_grid, gblock):
            xg = (grid_basis[g0 : g0 + gblock] @ coef).reshape(-1, path.size, n_rep, 3)
            range_sum[g0 : g0 + gblock] += xg.max(axis=1) - xg.min(axis=1)
    psi = np.sqrt(acc.ss / acc.n_frames)  # (J, R, 3)
    m2 = acc.m2 / acc.n_vel
    vel = (vsum / acc.n_vel).reshape(n_alpha, n_rep, n_dir, n_dir)
    vel = _to_coefficients(_to_coefficients(_to_coefficients(vel, vinv_a, 0), vinv_d, 2), vinv_d, 3)
    return _Tables(
        psi=_to_coefficients(psi, vinv_a, 0),
        m2=_to_coefficients(m2, vinv_a, 0),
        velocity=np.ascontiguousarray(vel),
        range_grid=range_sum / acc.n_sent,
    )


# ---------------------------------------------------------------------------
# error of the surrogate


@dataclasses.dataclass(frozen=True)
class SurrogateError:
    """Error of the surrogate against the exact pipeline at a set of thetas.

    Attributes
    ----------
    max_abs : ndarray (8,)
        Largest absolute error per statistic (degrees, deg/s) over thetas and replicates.
    max_relative_sd : ndarray (8,)
        Largest error divided by the replicate standard deviation of that
        statistic at the same theta (the scale the synthetic likelihood sees).
    n_theta : int
    """

    max_abs: np.ndarray
    max_relative_sd: np.ndarray
    n_theta: int

    def format(self) -> str:
        rows = [f"{'statistic':<15} {'max |err|':>11} {'max |err|/sd':>13}"]
        for name, a, r in zip(STATISTICS, self.max_abs, self.max_relative_sd):
            rows.append(f"{name:<15} {a:>11.3g} {r:>13.3g}")
        return "\n".join(rows)


def surrogate_error(sim: StatisticsSimulator, theta) -> SurrogateError:
    """Compare the surrogate with the exact pipeline at ``theta`` ``(n, 4)`` (all replicates)."""
    th = sim._theta(theta, exact=False)
    exact = sim.simulate(th, exact=True)
    with single_thread_blas():
        approx = sim.simulate(th, exact=False)
    err = np.abs(approx - exact)
    sd = exact.std(axis=1, ddof=1)
    rel = np.max(err / np.maximum(sd, np.finfo(float).tiny)[:, None, :], axis=(0, 1))
    return SurrogateError(max_abs=err.max(axis=(0, 1)), max_relative_sd=rel, n_theta=int(th.shape[0]))
