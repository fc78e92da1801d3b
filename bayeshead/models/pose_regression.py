"""Head pose from a window of prosody, per emotion and pose cluster (DESIGN.md §9, beyond the paper).

The paper outputs the mean ``mu_k`` of the decoded cluster. That follows the
speech only as far as the decoder recovers the cluster, and on the corpora we
measured the cluster HMMs decode the absolute-pose cluster at chance. This
module gives instead the conditional mean of the pose given the prosody *and*
the cluster, which the synthesizer (``method="regression"``) weights by the
decoder's cluster posteriors.

For an emotion, the z-normalised prosody frames (60 Hz) ``t - w ... t + w``
(edge-padded at the ends of the sentence) are stacked into
``x_t`` of ``D = (2 w + 1) F`` features (:func:`stack_window`; ``F = 6``),
and the pose ``y_t`` (pitch, yaw, roll in degrees at 60 Hz) is modelled as

    E[y_t | x_t, k] = x_t A^T + b_k + x_t D_k^T

- ``A`` (3, D) and the pooled intercept ``a`` (3,): ridge regression of
  ``y`` on ``x`` over all of the emotion's frames, penalty ``lam_global``;
- ``b_k`` (3,) and ``D_k`` (3, D): ridge regression of the residual
  ``y - x A^T`` on ``x`` over the frames the codebook labels ``k``, penalty
  ``lam_cluster``: ``D_k`` is shrunk toward zero, i.e. the cluster's map
  toward the pooled one, while its intercept is free. A cluster with fewer
  than ``min_frames`` frames for the emotion uses the pooled model
  (``b_k = a``, ``D_k = 0``), and that is recorded.

With ``cluster_half_width = c < w`` the corrections see only the frames
``t - c ... t + c`` (``D_k`` is fitted on those columns and is zero in the
others): a cluster has a small share of the emotion's frames, so its
correction can afford fewer coefficients than the pooled map.

Intercepts are never penalised (the data are centred first), as in
:class:`sklearn.linear_model.Ridge`. This is the conditional mean of a joint
Gaussian of (prosody window, pose) per cluster whose cross-covariance is
shrunk to the emotion's pooled one: a GMM regression in the sense of Toda et
al. (2007), used for head motion by Le et al. (2012).

With ``lateral_side=True`` the yaw and roll rows of the pooled map get a
per-sentence side ``s = +-1`` (the prosody does not tell on which side the
head leans at the accents, and a plain regression averages the two sides
away): ``x_t A^T + s x_t B^T + a``, fitted by hard EM
(:func:`fit_lateral_side`); :meth:`PoseRegression.predict` takes the side,
:meth:`PoseRegression.side_probability` gives its posterior predictive.

For a caller that sees only ``L < w`` frames past ``t`` (the live stream at a
short lookahead), :meth:`PoseRegression.fit` also fits the pooled map on the
truncated window ``t - w ... t + L`` for every ``L = 0 ... w - 1``
(``lookahead_coef_``, ``lookahead_intercept_``, same penalty): the best
linear map from what that caller has, in place of the full map fed with
frame ``t + L`` held in the unseen slots, which is an input the full map
never saw in training.
"""
from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np
from scipy import linalg

from bayeshead._errors import BayesheadError, FileFormatError, InputError
from bayeshead._random import as_generator
from bayeshead.data.emotions import EMOTIONS, normalize_emotion

__all__ = ["PREDICT_BLOCK", "PoseRegression", "shrink_factors", "stack_window", "upsample_poses"]

PREDICT_BLOCK = 4096
"""Frames (60 Hz, 68 s) predicted at a time: longer prosody is predicted block by block, so
that its stacked windows ((2 w + 1) F floats a frame, 3 kB at w = 15 with the 12 features of the
default regression) are never held whole."""


def stack_window(features, half_width: int) -> np.ndarray:
    """Stack the frames ``t - w ... t + w`` of every frame ``t`` side by side.

    Parameters
    ----------
    features : array_like, shape (T, F)
        Frames (here z-normalised prosody at 60 Hz).
    half_width : int >= 0
        ``w``; the first and last frames are repeated beyond the ends.

    Returns
    -------
    ndarray, shape (T, (2 w + 1) F)
        Column ``i F + f`` is feature ``f`` of frame ``t - w + i``.
    """
    z = np.asarray(features, dtype=np.float64)
    w = _check_int(half_width, "half_width", 0)
    if z.ndim != 2 or z.shape[0] < 1:
        raise InputError(f"features: expected shape (T, F) with T >= 1, got {z.shape}")
    t = z.shape[0]
    pad = np.concatenate([np.repeat(z[:1], w, axis=0), z, np.repeat(z[-1:], w, axis=0)])
    return np.concatenate([pad[i : i + t] for i in range(2 * w + 1)], axis=1)


def upsample_poses(poses, n_frames: int, *, factor: int = 2) -> np.ndarray:
    """Bring a pose path from the prosody rate to the motion rate by holding each frame.

    Frame ``i`` covers output frames ``factor i ... factor i + factor - 1``
    (as :func:`bayeshead.models.composite.upsample_path` does for labels); the
    result is cut to ``n_frames`` or extended by holding the last pose.

    Parameters
    ----------
    poses : array_like, shape (..., T', 3)
        Degrees at the low rate.
    n_frames : int >= 1
    factor : int >= 1

    Returns
    -------
    ndarray, shape (..., n_frames, 3)
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim < 2 or p.shape[-1] != 3 or p.shape[-2] < 1:
        raise InputError(f"poses: expected shape (..., T, 3) with T >= 1, got {p.shape}")
    n = _check_int(n_frames, "n_frames", 1)
    out = np.repeat(p, _check_int(factor, "factor", 1), axis=-2)[..., :n, :]
    if out.shape[-2] < n:
        hold = np.repeat(out[..., -1:, :], n - out.shape[-2], axis=-2)
        out = np.concatenate([out, hold], axis=-2)
    return out


def _ridge_prefixes(X: np.ndarray, Y: np.ndarray, lam: float, sizes) -> list[tuple[np.ndarray, np.ndarray]]:
    """:func:`_ridge` on the leading ``v`` columns of ``X`` for every ``v`` in ``sizes``.

    One centring and one Gram matrix serve them all (the regression's full
    map and its maps on the windows cut after ``t + L``). Returns
    ``(coef (q, v), intercept (q,))`` per size.
    """
    x_mean, y_mean = X.mean(axis=0), Y.mean(axis=0)
    Xc = X - x_mean
    return _solve_prefixes(Xc.T @ Xc, Xc.T @ (Y - y_mean), x_mean, y_mean, lam, sizes)


def _solve_prefixes(gram, cross, x_mean, y_mean, lam: float, sizes) -> list[tuple[np.ndarray, np.ndarray]]:
    """Ridge solutions from the centred Gram matrix and cross products, on the leading ``v`` columns per size."""
    gram = np.array(gram, dtype=np.float64)
    gram[np.diag_indices_from(gram)] += lam
    out = []
    for v in sizes:
        coef = linalg.solve(gram[:v, :v], cross[:v], assume_a="pos").T
        out.append((coef, y_mean - coef @ x_mean[:v]))
    return out


class _SideMoments:
    """Centred Gram matrix, cross products and means of the design ``[X, s X]`` (one sign per sentence) for
    one angle; what does not depend on the signs is computed once."""

    def __init__(self, Xs, ys):
        self.Xs = Xs
        X_all, y_all = np.concatenate(Xs), np.concatenate(ys)
        self.n = X_all.shape[0]
        self.g_all = X_all.T @ X_all
        self.xy = X_all.T @ y_all
        self.sums = np.stack([x.sum(axis=0) for x in Xs])  # per sentence
        self.cross = np.stack([x.T @ y for x, y in zip(Xs, ys)])
        self.y_mean = y_all.mean()

    def __call__(self, signs):
        plus = [x for x, sg in zip(self.Xs, signs) if sg > 0]
        stacked = np.concatenate(plus) if plus else None
        g_plus = stacked.T @ stacked if plus else np.zeros_like(self.g_all)
        g_side = 2.0 * g_plus - self.g_all  # sum_i s_i X_i^T X_i
        m = np.concatenate([self.sums.sum(axis=0), signs @ self.sums]) / self.n
        gram = np.block([[self.g_all, g_side], [g_side, self.g_all]]) - self.n * np.outer(m, m)
        cross = np.concatenate([self.xy, signs @ self.cross]) - self.n * m * self.y_mean
        return gram, cross, m, self.y_mean


def fit_lateral_side(Xs, ys, start, lam: float, *, n_features: int, sizes=(), max_iter: int = 50):
    """One angle's map with a per-sentence side: ``y_t = x_t a + s x_t b + c``, ``s = +-1`` per sentence.

    Hard EM (alternating least squares): given the sides, ``(a, b, c)`` is a
    ridge regression on ``[x, s x]`` (penalty ``lam`` on ``a`` and ``b``,
    intercept free); given the map, each sentence takes the side of smaller
    squared error, ``s = sign(sum_t (y_t - x_t a - c) x_t b)``. Neither step
    raises the penalised squared error, so the sides settle in a few iterations.

    Parameters
    ----------
    Xs : list of ndarray (T_i, D)
        Stacked prosody windows per sentence (frame-major: ``D = (2 w + 1) F``,
        see :func:`stack_window`).
    ys : list of ndarray (T_i,)
        The angle (degrees) per sentence.
    start : array_like (n,)
        Starting sides (+1 or -1; 0 counts as +1).
    lam : float
    n_features : int
        ``F``.
    sizes : sequence of int
        Also return the maps on the windows cut after frame ``t + L``: the
        leading ``v`` columns of ``x``, as in :func:`_ridge_prefixes`, with the
        sides fixed at the fitted ones.
    max_iter : int

    Returns
    -------
    a, b : ndarray (D,)
    c : float
    signs : ndarray (n,) of +-1.0
    prefixes : list of (a_v (v,), b_v (v,), c_v), one per size
    n_iter : int
        Iterations run (``max_iter`` if the sides still changed at the end).
    """
    signs = np.where(np.asarray(start, dtype=np.float64) < 0, -1.0, 1.0)
    D = Xs[0].shape[1]
    moments = _SideMoments(Xs, ys)

    def solve(signs):
        gram, cross, m, y_mean = moments(signs)
        ((coef, c),) = _solve_prefixes(gram, cross[:, None], m, np.array([y_mean]), lam, [2 * D])
        return (gram, cross, m, y_mean), coef[0, :D], coef[0, D:], float(c[0])

    stats, a, b, c = solve(signs)
    n_iter = 0
    for n_iter in range(1, int(max_iter) + 1):
        new = np.array([1.0 if np.dot(y - x @ a - c, x @ b) >= 0 else -1.0 for x, y in zip(Xs, ys)])
        if np.array_equal(new, signs):
            break
        signs = new
        stats, a, b, c = solve(signs)
    gram, cross, m, y_mean = stats
    prefixes = []
    if len(sizes):
        # frame-major order of [x, s x]: frame i's F features of x, then its F of s x, so that the
        # window cut after t + L is a prefix of the columns
        f = int(n_features)
        frames = D // f
        order = np.concatenate([np.r_[i * f : (i + 1) * f, D + i * f : D + (i + 1) * f] for i in range(frames)])
        g, x_cross, mm = gram[np.ix_(order, order)], cross[order][:, None], m[order]
        for v in sizes:
            ((cv, iv),) = _solve_prefixes(g, x_cross, mm, np.array([y_mean]), lam, [2 * v])
            full = np.zeros(2 * D)
            full[order[: 2 * v]] = cv[0]
            prefixes.append((full[:v], full[D : D + v], float(iv[0])))
    return a, b, c, signs, prefixes, n_iter


def _ridge(X: np.ndarray, Y: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Ridge regression with an unpenalised intercept: (coef (q, D), intercept (q,)).

    Minimises ``|Y - X W^T - c|^2 + lam |W|^2``: centre, then solve
    ``(Xc^T Xc + lam I) W^T = Xc^T Yc`` by Cholesky (what scikit-learn's
    ``Ridge(alpha=lam)`` computes with its Cholesky solver).
    """
    return _ridge_prefixes(X, Y, lam, [X.shape[1]])[0]


class PoseRegression:
    """``E[pose | prosody window, cluster]`` per emotion (see the module notes).

    Parameters
    ----------
    half_width : int, default 15
        ``w``: the window spans ``2 w + 1`` prosody frames (15: +-0.25 s at 60 Hz).
    lam_global : float, default 10
        Ridge penalty of the pooled map ``A`` (per emotion).
    lam_cluster : float, default 3000
        Ridge penalty of the per-cluster corrections ``D_k`` (shrinkage toward ``A``).
    min_frames : int, default 60
        Fewer frames of a cluster for an emotion (1 s at 60 Hz) -> the pooled model.
    cluster_shrink : float in [0, 1] or three of them, default 1
        Scale of the fitted cluster corrections: ``b_k`` becomes
        ``a + s (b_k - a)`` and ``D_k`` becomes ``s D_k``. 0 is the pooled map
        alone, 1 the corrections as fitted. Three numbers scale the pitch,
        yaw and roll rows apart.
    cluster_half_width : int in [0, half_width] or None
        ``c``: the corrections ``D_k`` use the frames ``t - c ... t + c``
        only (zero coefficients elsewhere). None (default): the whole window.
    lateral_side : bool, default False
        Give yaw and roll a per-sentence side (see the module notes).
    max_side_iter : int, default 50
        Iteration cap of the side fit's hard EM.

    Attributes
    ----------
    emotions_ : tuple of str
    n_clusters_, n_features_ : int
        ``K`` and ``F`` (prosody features per frame).
    coef_ : ndarray (E, 3, D)
        ``A`` per emotion (degrees per unit of normalised prosody).
    intercept_ : ndarray (E, 3)
        The pooled intercept ``a`` (degrees).
    cluster_coef_ : ndarray (E, K, 3, D)
        ``D_k`` (zero for pooled clusters).
    cluster_intercept_ : ndarray (E, K, 3)
        ``b_k`` (degrees; ``a`` for pooled clusters).
    n_frames_ : ndarray of int64 (E, K)
        Training frames per emotion and cluster.
    pooled_ : ndarray of bool (E, K)
        Where the pooled model is used.
    lookahead_coef_ : ndarray (E, w, 3, D) or None
        Row ``L``: the pooled map fitted on the window cut after ``t + L``
        (zero in the columns of the later frames), for ``L = 0 ... w - 1``.
        None for regressions stored before these maps were (see
        :meth:`lookahead_map`).
    lookahead_intercept_ : ndarray (E, w, 3) or None
        Their intercepts.
    side_coef_ : ndarray (E, 3, D)
        ``B`` per emotion (zero for pitch, and everywhere without a lateral side).
    lookahead_side_coef_ : ndarray (E, w, 3, D) or None
        ``B`` of the truncated maps.
    side_counts_ : ndarray of int64 (E, 3, 2)
        Training sentences on side +1 and -1 per emotion and angle.
    """

    _ARRAY_FIELDS = ("coef", "intercept", "cluster_coef", "cluster_intercept", "n_frames", "pooled")
    _LOOKAHEAD_FIELDS = ("lookahead_coef", "lookahead_intercept")

    def __init__(self, *, half_width: int = 15, lam_global: float = 10.0, lam_cluster: float = 3000.0, min_frames: int = 60,
                 cluster_shrink: float | Sequence[float] = 1.0, cluster_half_width: int | None = None,
                 lateral_side: bool = False, max_side_iter: int = 50):
        self.half_width = half_width
        self.lateral_side = lateral_side
        self.max_side_iter = max_side_iter
        self.lam_global = lam_global
        self.lam_cluster = lam_cluster
        self.min_frames = min_frames
        self.cluster_shrink = cluster_shrink
        self.cluster_half_width = cluster_half_width

    def _check_settings(self) -> None:
        _check_int(self.half_width, "half_width", 0)
        _check_int(self.min_frames, "min_frames", 1)
        for name in ("lam_global", "lam_cluster"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not np.isfinite(v) or v <= 0:
                raise InputError(f"{name}: expected a finite ridge penalty > 0, got {v!r}")
        shrink_factors(self.cluster_shrink)
        self._cluster_width()
        if not isinstance(self.lateral_side, (bool, np.bool_)):
            raise InputError(f"lateral_side: expected True or False, got {self.lateral_side!r}")
        _check_int(self.max_side_iter, "max_side_iter", 1)

    def _cluster_width(self) -> int:
        """``cluster_half_width`` with None resolved to ``half_width`` (InputError if outside [0, half_width])."""
        w = _check_int(self.half_width, "half_width", 0)
        c = self.cluster_half_width
        if c is None:
            return w
        if isinstance(c, bool) or not isinstance(c, numbers.Integral) or not 0 <= c <= w:
            raise InputError(f"cluster_half_width: expected None or an integer in [0, half_width = {w}], got {c!r}")
        return int(c)

    def cluster_columns(self) -> slice:
        """The columns of a stacked window that the corrections ``D_k`` use (frames ``t - c .. t + c``)."""
        w, c, f = int(self.half_width), self._cluster_width(), int(self.n_features_)
        return slice((w - c) * f, (w + c + 1) * f)

    @property
    def n_window_features(self) -> int:
        """``D``: features of a stacked window."""
        return (2 * int(self.half_width) + 1) * self.n_features_

    # ------------------------------------------------------------------ fit
    def fit(self, prosody: Sequence, poses: Sequence, labels: Sequence, emotions: Sequence, *, n_clusters: int) -> PoseRegression:
        """Fit on sentences: one entry per sentence in each sequence.

        Parameters
        ----------
        prosody : sequence of array_like (T_u, F)
            z-normalised prosody at 60 Hz.
        poses : sequence of array_like (T_u, 3)
            Head pose at 60 Hz in degrees (same frames).
        labels : sequence of array_like of int (T_u,)
            Codebook cluster of every frame, in ``[0, n_clusters)``.
        emotions : sequence of str
            Emotion of each sentence.
        n_clusters : int
            ``K``.
        """
        self._check_settings()
        K = _check_int(n_clusters, "n_clusters", 1)
        if not (len(prosody) == len(poses) == len(labels) == len(emotions)) or len(prosody) == 0:
            raise InputError(
                f"prosody, poses, labels, emotions: expected one entry per sentence each (at least one), got lengths "
                f"{len(prosody)}, {len(poses)}, {len(labels)}, {len(emotions)}"
            )
        by_emotion: dict[str, list[int]] = {}
        n_feat = None
        for i, (z, y, lab, e) in enumerate(zip(prosody, poses, labels, emotions)):
            z, y, lab = np.asarray(z), np.asarray(y), np.asarray(lab)
            n_feat = z.shape[1] if n_feat is None and z.ndim == 2 else n_feat
            if z.ndim != 2 or z.shape[0] < 1 or z.shape[1] != n_feat or y.shape != (z.shape[0], 3) or lab.shape != (z.shape[0],):
                raise InputError(
                    f"sentence {i}: expected prosody (T, {n_feat}), poses (T, 3) and labels (T,) with one T >= 1, "
                    f"got {z.shape}, {y.shape}, {lab.shape}"
                )
            if not (np.all(np.isfinite(z)) and np.all(np.isfinite(y))):
                raise InputError(f"sentence {i}: prosody and poses must be finite")
            if not np.issubdtype(lab.dtype, np.integer) or lab.min() < 0 or lab.max() >= K:
                raise InputError(f"sentence {i}: labels must be integers in [0, {K - 1}]")
            by_emotion.setdefault(normalize_emotion(e, where=f"emotions[{i}]"), []).append(i)
        self.emotions_ = tuple(e for e in EMOTIONS if e in by_emotion)
        self.n_clusters_, self.n_features_ = K, int(n_feat)
        E, D = len(self.emotions_), self.n_window_features
        self.coef_ = np.zeros((E, 3, D))
        self.intercept_ = np.zeros((E, 3))
        self.cluster_coef_ = np.zeros((E, K, 3, D))
        self.cluster_intercept_ = np.zeros((E, K, 3))
        self.n_frames_ = np.zeros((E, K), dtype=np.int64)
        self.pooled_ = np.ones((E, K), dtype=bool)
        w = int(self.half_width)
        c = self._cluster_width()
        cols = self.cluster_columns()
        self.lookahead_coef_ = np.zeros((E, w, 3, D))
        self.lookahead_intercept_ = np.zeros((E, w, 3))
        self.side_coef_ = np.zeros((E, 3, D))
        self.lookahead_side_coef_ = np.zeros((E, w, 3, D))
        self.side_counts_ = np.zeros((E, 3, 2), dtype=np.int64)  # sentences on side +1, -1
        self.side_counts_[:, 0, 0] = [len(by_emotion[e]) for e in self.emotions_]
        for j, e in enumerate(self.emotions_):
            idx = by_emotion[e]
            X = np.concatenate([stack_window(prosody[i], self.half_width) for i in idx])
            Y = np.concatenate([np.asarray(poses[i], dtype=np.float64) for i in idx])
            L = np.concatenate([np.asarray(labels[i]) for i in idx])
            # the cut windows t - w .. t + L (L < w) and the full window, from one Gram matrix
            sizes = [(w + lag + 1) * self.n_features_ for lag in range(w + 1)]
            *cut, (self.coef_[j], self.intercept_[j]) = _ridge_prefixes(X, Y, float(self.lam_global), sizes)
            for lag, (coef, intercept) in enumerate(cut):
                self.lookahead_coef_[j, lag, :, : coef.shape[1]] = coef
                self.lookahead_intercept_[j, lag] = intercept
            residual = Y - X @ self.coef_[j].T
            if self.lateral_side:
                side = np.ones_like(Y)  # per frame, the sentence's side of each angle (pitch always +1)
                self._fit_sides(j, X, Y, [len(poses[i]) for i in idx], sizes, side)
                residual = Y - X @ self.coef_[j].T - side * (X @ self.side_coef_[j].T)
            self.n_frames_[j] = np.bincount(L, minlength=K)
            for k in range(K):
                if self.n_frames_[j, k] < self.min_frames:
                    self.cluster_intercept_[j, k] = self.intercept_[j]
                    continue
                sel = L == k
                Xk = X[sel] if c == w else np.ascontiguousarray(X[sel][:, cols])
                self.cluster_coef_[j, k, :, cols], self.cluster_intercept_[j, k] = _ridge(Xk, residual[sel], float(self.lam_cluster))
                self.pooled_[j, k] = False
        own = ~self.pooled_
        for d, s in enumerate(shrink_factors(self.cluster_shrink)):
            if s != 1.0:  # the rows left at 1 stay bit for bit as fitted
                a = np.broadcast_to(self.intercept_[:, None, d], own.shape)
                self.cluster_intercept_[own, d] = a[own] + s * (self.cluster_intercept_[own, d] - a[own])
                self.cluster_coef_[:, :, d] *= s
        return self

    def _fit_sides(self, j: int, X: np.ndarray, Y: np.ndarray, lengths, sizes, side: np.ndarray) -> None:
        """The lateral-side maps of emotion ``j`` (yaw and roll rows), filling ``side`` with each frame's side."""
        cuts = np.cumsum(lengths)[:-1]
        Xs, Ys = np.split(X, cuts), np.split(Y, cuts)
        f = self.n_features_
        for d in (1, 2):
            # start: the side on which the angle moves with the nods (its covariance with pitch)
            start = [np.dot(y[:, 0] - y[:, 0].mean(), y[:, d] - y[:, d].mean()) for y in Ys]
            a, b, c, signs, prefixes, _ = fit_lateral_side(
                Xs, [y[:, d] for y in Ys], start, float(self.lam_global), n_features=f, sizes=sizes[:-1],
                max_iter=int(self.max_side_iter),
            )
            self.coef_[j, d], self.side_coef_[j, d], self.intercept_[j, d] = a, b, c
            for lag, (av, bv, cv) in enumerate(prefixes):  # the same columns as the pooled fit's cut maps
                self.lookahead_coef_[j, lag, d, : av.size] = av
                self.lookahead_side_coef_[j, lag, d, : bv.size] = bv
                self.lookahead_intercept_[j, lag, d] = cv
            self.side_counts_[j, d] = [int(np.sum(signs > 0)), int(np.sum(signs < 0))]
            side[:, d] = np.repeat(signs, lengths)

    # ------------------------------------------------------------- predict
    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise BayesheadError("PoseRegression: not fitted yet; call fit(...) or from_arrays(...)")

    def _index(self, emotion) -> int:
        self._check_fitted()
        e = normalize_emotion(emotion, where="emotion")
        if e not in self.emotions_:
            raise InputError(f"emotion: the pose regression has no {e!r} model; it was fitted on {', '.join(self.emotions_)}")
        return self.emotions_.index(e)

    def lookahead_map(self, emotion, lookahead: int, *, side=None) -> tuple[np.ndarray, np.ndarray]:
        """The pooled map for a caller that sees ``lookahead`` frames past ``t``: (coef (3, D), intercept (3,)).

        At ``lookahead >= w``, or for a regression stored without the
        truncated maps, this is the full map (``coef_``, ``intercept_``);
        below, the map fitted on the window cut after ``t + lookahead``,
        whose columns of the later frames are zero. ``side`` (see
        :meth:`predict`) is folded into the coefficients.
        """
        j = self._index(emotion)
        L = _check_int(lookahead, "lookahead", 0)
        sd = self._side(side)
        full = L >= int(self.half_width) or self.lookahead_coef_ is None
        coef, intercept = (self.coef_[j], self.intercept_[j]) if full else (self.lookahead_coef_[j, L], self.lookahead_intercept_[j, L])
        if self.lateral_side:
            coef = coef + sd[:, None] * (self.side_coef_[j] if full else self.lookahead_side_coef_[j, L])
        return coef, intercept

    def _side(self, side) -> np.ndarray:
        """``side`` as three floats +-1 (pitch +1); None: (1, 1, 1)."""
        if side is None:
            return np.ones(3)
        v = np.asarray(side, dtype=np.float64)
        if v.shape == (2,):
            v = np.concatenate([[1.0], v])
        if v.shape != (3,) or not np.all(np.abs(v) == 1.0) or v[0] != 1.0:
            raise InputError(f"side: expected +1 or -1 for yaw and roll (two numbers, or three with pitch +1), got {side!r}")
        return v

    def side_probability(self, emotion) -> np.ndarray:
        """Posterior mean probability of side +1 for pitch, yaw, roll: ``(1 + n_+) / (2 + n)`` (uniform prior).

        ``n_+`` and ``n`` count the emotion's training sentences on side +1 and
        in all (:attr:`side_counts_`); pitch has no side (1). Without a
        lateral side every row is 1.
        """
        j = self._index(emotion)
        if not self.lateral_side:
            return np.ones(3)
        c = self.side_counts_[j].astype(np.float64)
        p = (1.0 + c[:, 0]) / (2.0 + c.sum(axis=1))
        p[0] = 1.0
        return p

    def draw_sides(self, emotion, rng, size: int | None = None) -> np.ndarray:
        """Sides (pitch, yaw, roll of +-1; pitch +1) drawn with :meth:`side_probability`: shape (3,) or (size, 3)."""
        p = self.side_probability(emotion)
        sides = np.where(as_generator(rng).random(3 if size is None else (size, 3)) < p, 1.0, -1.0)
        sides[..., 0] = 1.0
        return sides

    def predict(self, prosody, emotion, *, side=None) -> np.ndarray:
        """``E[y_t | x_t, k]`` for every frame and cluster.

        Parameters
        ----------
        prosody : array_like, shape (T, F)
            z-normalised prosody at 60 Hz.
        emotion : str
        side : array_like of two (yaw, roll) or three +-1, optional
            The sentence's lateral side (``lateral_side=True``): the sign of
            ``x_t B^T``. None: +1 (``B`` is oriented as the fit's start: the
            side on which the angle moves with the nods). The prosody does
            not tell the side; :meth:`side_probability` gives its posterior
            predictive.

        Returns
        -------
        ndarray, shape (T, K, 3)
            Degrees.
        """
        j, z = self._prosody(prosody, emotion)
        sd = self._side(side)
        if z.shape[0] <= PREDICT_BLOCK:
            return self._predict(stack_window(z, self.half_width), j, sd)
        out = np.empty((z.shape[0], self.n_clusters_, 3))
        for a, b, X in self._blocks(z):
            out[a:b] = self._predict(X, j, sd)
        return out

    def predict_weighted(self, prosody, emotion, weights, *, side=None) -> np.ndarray:
        """``sum_k weights_tk E[y_t | x_t, k]``, e.g. the MMSE pose under cluster posteriors.

        Equals ``np.einsum("tk,tkj->tj", weights, self.predict(prosody, emotion))``
        (bit for bit), computed :data:`PREDICT_BLOCK` frames at a time so
        that neither the stacked windows nor the per-cluster predictions of
        a long utterance are held whole.

        Parameters
        ----------
        prosody : array_like, shape (T, F)
        emotion : str
        weights : array_like, shape (T, K)
        side : optional
            As in :meth:`predict`.

        Returns
        -------
        ndarray, shape (T, 3)
            Degrees.
        """
        j, z = self._prosody(prosody, emotion)
        sd = self._side(side)
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (z.shape[0], self.n_clusters_):
            raise InputError(f"weights: expected shape ({z.shape[0]}, {self.n_clusters_}), got {w.shape}")
        if z.shape[0] <= PREDICT_BLOCK:
            return np.einsum("tk,tkj->tj", w, self._predict(stack_window(z, self.half_width), j, sd))
        out = np.empty((z.shape[0], 3))
        for a, b, X in self._blocks(z):
            out[a:b] = np.einsum("tk,tkj->tj", w[a:b], self._predict(X, j, sd))
        return out

    def _prosody(self, prosody, emotion) -> tuple[int, np.ndarray]:
        j = self._index(emotion)
        z = np.asarray(prosody, dtype=np.float64)
        if z.ndim != 2 or z.shape[1] != self.n_features_:
            raise InputError(f"prosody: expected shape (T, {self.n_features_}), got {z.shape}")
        return j, z

    def _predict(self, X: np.ndarray, j: int, side: np.ndarray) -> np.ndarray:
        pooled = X @ self.coef_[j].T  # (T, 3)
        if self.lateral_side:
            pooled = pooled + side * (X @ self.side_coef_[j].T)
        cols = self.cluster_columns()  # D_k is zero elsewhere
        return pooled[:, None, :] + self.cluster_intercept_[j][None] + np.einsum("td,kqd->tkq", X[:, cols], self.cluster_coef_[j][..., cols])

    def _blocks(self, z: np.ndarray):
        """``(a, b, stack_window(z)[a:b])`` for blocks of :data:`PREDICT_BLOCK` frames (the same numbers)."""
        w, t = int(self.half_width), z.shape[0]
        for a in range(0, t, PREDICT_BLOCK):
            b = min(a + PREDICT_BLOCK, t)
            around = z[np.clip(np.arange(a - w, b + w), 0, t - 1)]  # the block and w frames of context each side
            yield a, b, stack_window(around, w)[w : w + b - a]

    # ------------------------------------------------------------- storage
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything learned, plus the settings, as plain numeric arrays (see :meth:`from_arrays`)."""
        self._check_fitted()
        out = {name: np.array(getattr(self, name + "_"), copy=True) for name in self._ARRAY_FIELDS}
        if self.lookahead_coef_ is not None:
            out.update({name: np.array(getattr(self, name + "_"), copy=True) for name in self._LOOKAHEAD_FIELDS})
        out["emotion_codes"] = np.array([EMOTIONS.index(e) for e in self.emotions_], dtype=np.int64)
        out["half_width"] = np.array(int(self.half_width), dtype=np.int64)
        out["min_frames"] = np.array(int(self.min_frames), dtype=np.int64)
        out["lam_global"] = np.array(float(self.lam_global))
        out["lam_cluster"] = np.array(float(self.lam_cluster))
        shrink = shrink_factors(self.cluster_shrink)
        out["cluster_shrink"] = np.array(shrink[0]) if _is_one_number(self.cluster_shrink) else np.array(shrink)
        out["n_features"] = np.array(int(self.n_features_), dtype=np.int64)
        out["cluster_half_width"] = np.array(self._cluster_width(), dtype=np.int64)
        if self.lateral_side:
            out["lateral_side"] = np.array(1, dtype=np.int64)
            out["side_coef"] = np.array(self.side_coef_, copy=True)
            out["side_counts"] = np.array(self.side_counts_, copy=True)
            if self.lookahead_coef_ is not None:
                out["lookahead_side_coef"] = np.array(self.lookahead_side_coef_, copy=True)
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> PoseRegression:
        """Rebuild a fitted regression from :meth:`to_arrays` output (FileFormatError if inconsistent)."""
        try:
            get = {name: np.asarray(arrays[name]) for name in (*cls._ARRAY_FIELDS, "emotion_codes")}
            settings = {name: np.asarray(arrays[name]).item() for name in ("half_width", "min_frames", "lam_global", "lam_cluster", "n_features")}
        except KeyError as exc:
            raise FileFormatError(f"pose regression arrays: missing {exc.args[0]!r}") from None
        except ValueError:
            raise FileFormatError("pose regression arrays: settings must be scalars") from None
        n_features = settings.pop("n_features")
        if "cluster_shrink" in arrays:  # absent from arrays written before the setting existed: 1
            shrink = np.asarray(arrays["cluster_shrink"])
            if shrink.shape not in ((), (3,)) or shrink.dtype.kind not in "fiu":
                raise FileFormatError(
                    f"pose regression arrays: cluster_shrink must be a number or three, got shape {shrink.shape} of {shrink.dtype}"
                )
            settings["cluster_shrink"] = shrink.item() if shrink.ndim == 0 else tuple(float(v) for v in shrink)
        if "cluster_half_width" in arrays:  # absent from arrays written before the setting existed: the whole window
            try:
                settings["cluster_half_width"] = np.asarray(arrays["cluster_half_width"]).item()
            except ValueError:
                raise FileFormatError("pose regression arrays: cluster_half_width must be a scalar") from None
        if "lateral_side" in arrays:  # absent from arrays written before the setting existed, and when off
            flag = np.asarray(arrays["lateral_side"])
            if flag.shape != () or flag.dtype.kind not in "iub" or int(flag) not in (0, 1):
                raise FileFormatError("pose regression arrays: lateral_side must be 0 or 1")
            settings["lateral_side"] = bool(int(flag))
        self = cls(**settings)
        try:
            self._check_settings()
        except InputError as exc:
            raise FileFormatError(f"pose regression arrays: {exc}") from None
        codes = get["emotion_codes"]
        if codes.ndim != 1 or not np.issubdtype(codes.dtype, np.integer) or np.any((codes < 0) | (codes >= len(EMOTIONS))):
            raise FileFormatError(f"pose regression arrays: bad emotion codes {codes.tolist()}")
        E = codes.shape[0]
        K = get["n_frames"].shape[1] if get["n_frames"].ndim == 2 else -1
        if not isinstance(n_features, int) or n_features < 1:
            raise FileFormatError(f"pose regression arrays: n_features must be a positive integer, got {n_features!r}")
        D = (2 * self.half_width + 1) * n_features
        shapes = {
            "coef": (E, 3, D), "intercept": (E, 3), "cluster_coef": (E, K, 3, D), "cluster_intercept": (E, K, 3),
            "n_frames": (E, K), "pooled": (E, K),
        }
        for name, shape in shapes.items():
            if get[name].shape != shape:
                raise FileFormatError(f"pose regression arrays: {name} must have shape {shape}, got {get[name].shape}")
        for name in ("coef", "intercept", "cluster_coef", "cluster_intercept"):
            if get[name].dtype.kind != "f" or not np.all(np.isfinite(get[name])):
                raise FileFormatError(f"pose regression arrays: {name} must be finite floats")
        self.emotions_ = tuple(EMOTIONS[int(c)] for c in codes)
        self.n_clusters_, self.n_features_ = int(K), int(n_features)
        for name in ("coef", "intercept", "cluster_coef", "cluster_intercept"):
            setattr(self, name + "_", get[name].astype(np.float64))
        outside = np.ones(D, dtype=bool)
        outside[self.cluster_columns()] = False
        if np.any(self.cluster_coef_[..., outside] != 0):
            raise FileFormatError(
                f"pose regression arrays: cluster_coef must be zero outside the cluster window (cluster_half_width = "
                f"{self._cluster_width()})"
            )
        self.n_frames_ = get["n_frames"].astype(np.int64)
        self.pooled_ = get["pooled"].astype(bool)
        self.lookahead_coef_ = self.lookahead_intercept_ = None  # absent from arrays written before them
        present = [name for name in cls._LOOKAHEAD_FIELDS if name in arrays]
        if present:
            if len(present) != 2:
                raise FileFormatError("pose regression arrays: lookahead_coef and lookahead_intercept come together")
            w = self.half_width
            for name, shape in (("lookahead_coef", (E, w, 3, D)), ("lookahead_intercept", (E, w, 3))):
                value = np.asarray(arrays[name])
                if value.shape != shape:
                    raise FileFormatError(f"pose regression arrays: {name} must have shape {shape}, got {value.shape}")
                if value.dtype.kind != "f" or not np.all(np.isfinite(value)):
                    raise FileFormatError(f"pose regression arrays: {name} must be finite floats")
                setattr(self, name + "_", value.astype(np.float64))
        self.side_coef_ = np.zeros((E, 3, D))
        self.side_counts_ = np.zeros((E, 3, 2), dtype=np.int64)
        self.lookahead_side_coef_ = None if self.lookahead_coef_ is None else np.zeros_like(self.lookahead_coef_)
        if self.lateral_side:
            need = [("side_coef", (E, 3, D), "f"), ("side_counts", (E, 3, 2), "iu")]
            if self.lookahead_coef_ is not None:
                need.append(("lookahead_side_coef", (E, self.half_width, 3, D), "f"))
            for name, shape, kinds in need:
                if name not in arrays:
                    raise FileFormatError(f"pose regression arrays: lateral_side is set but {name!r} is missing")
                value = np.asarray(arrays[name])
                if value.shape != shape or value.dtype.kind not in kinds or not np.all(np.isfinite(value)):
                    raise FileFormatError(f"pose regression arrays: {name} must be finite numbers of shape {shape}, got {value.shape}")
                if name == "side_counts" and np.any(value < 0):
                    raise FileFormatError("pose regression arrays: side_counts must be >= 0")
            self.side_coef_ = np.asarray(arrays["side_coef"], dtype=np.float64)
            self.side_counts_ = np.asarray(arrays["side_counts"], dtype=np.int64)
            if self.lookahead_coef_ is not None:
                self.lookahead_side_coef_ = np.asarray(arrays["lookahead_side_coef"], dtype=np.float64)
            if np.any(self.side_coef_[:, 0] != 0):
                raise FileFormatError("pose regression arrays: side_coef must be zero for pitch")
        return self


def _is_one_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def shrink_factors(value) -> tuple[float, float, float]:
    """``cluster_shrink`` as (pitch, yaw, roll) factors: one number in [0, 1] for all three, or three.

    InputError naming ``cluster_shrink`` otherwise.
    """
    values = (value,) * 3 if _is_one_number(value) else value
    try:
        values = tuple(values)
    except TypeError:
        values = ()
    if len(values) != 3 or not all(_is_one_number(v) and 0.0 <= v <= 1.0 for v in values):
        raise InputError(f"cluster_shrink: expected a number in [0, 1] or three of them (pitch, yaw, roll), got {value!r}")
    return tuple(float(v) for v in values)


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)
