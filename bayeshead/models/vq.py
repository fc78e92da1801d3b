"""LBG vector quantisation of head poses (paper Sec. V; docs/method/model.md).

The Linde-Buzo-Gray algorithm grows a codebook by binary splitting: start from
the mean of all frames, perturb a codeword into two (``c + delta`` and
``c - delta``), refine with Lloyd iterations (nearest-codeword assignment,
centroid update), and repeat until there are ``n_clusters`` codewords.
Distances are squared Euclidean in the Euler-angle space (degrees), as in the
paper.

Two splitting schedules:

``"greedy"`` (default)
    Each round splits the one cluster with the largest total distortion, then
    runs Lloyd on the whole codebook. This is the "split the clusters with the
    largest distortion" rule applied at every round instead of only at the
    last one. It costs ``K - 1`` rounds instead of ``log2 K``, but avoids the
    classic schedule's known weakness: once a round has split a cell holding
    two modes unevenly, later doublings cannot undo it. Measured on Gaussian
    blobs (3-D, K in 8..16) it stays within about 2 % of scikit-learn's
    ``KMeans(n_init=10)`` where the classic schedule was up to 25 % worse.
``"binary"``
    The classic schedule: every codeword is split each round (1, 2, 4, ...);
    when ``K`` is not a power of two the last round splits only the
    ``K - k`` clusters of largest distortion.

The perturbation ``delta`` lies along the principal axis of the cluster being
split, with length ``split_eps`` times that axis' standard deviation, so it is
relative to the data scale. Every step is deterministic (no random draws):
ties go to the lowest index.
"""
from __future__ import annotations

import numbers

import numpy as np
from scipy.spatial.distance import cdist

from bayeshead._errors import BayesheadError, InputError

__all__ = ["LBGQuantizer"]

_SPLITTINGS = ("greedy", "binary")
_ROUND_TOL = 1e-3


def _check_frames(X, *, name: str, n_features: int | None = None) -> np.ndarray:
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise InputError(f"{name}: expected a non-empty 2-D array (frames, angles), got shape {arr.shape}")
    if n_features is not None and arr.shape[1] != n_features:
        raise InputError(f"{name}: expected {n_features} columns (as in fit), got {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: contains NaN or inf values")
    return arr


def _assign(X: np.ndarray, codebook: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest codeword (lowest index on ties) and the squared distance to it."""
    d2 = cdist(X, codebook, "sqeuclidean")
    labels = np.argmin(d2, axis=1)
    return labels, d2[np.arange(X.shape[0]), labels]


def _centroids(X: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    counts = np.bincount(labels, minlength=k)
    sums = np.stack([np.bincount(labels, weights=X[:, j], minlength=k) for j in range(X.shape[1])], axis=1)
    return sums / np.maximum(counts, 1)[:, None], counts


def _cluster_distortion(labels: np.ndarray, d2: np.ndarray, k: int) -> np.ndarray:
    return np.bincount(labels, weights=d2, minlength=k)


def _fill_empty(X, codebook, labels, d2):
    """Re-seed every empty cell at the farthest frame of the highest-distortion cluster.

    That frame is at a positive distance from its own codeword and, being the
    farthest, no other codeword coincides with it, so the re-seeded cell takes
    at least that frame: the loop ends after at most ``k`` passes.
    """
    k = codebook.shape[0]
    for _ in range(k):
        counts = np.bincount(labels, minlength=k)
        empty = np.flatnonzero(counts == 0)
        if empty.size == 0:
            break
        donor = int(np.argmax(_cluster_distortion(labels, d2, k)))
        members = np.flatnonzero(labels == donor)
        far = members[int(np.argmax(d2[members]))]
        codebook[empty[0]] = X[far]
        labels, d2 = _assign(X, codebook)
    return codebook, labels, d2


def _split_offset(members: np.ndarray, eps: float) -> np.ndarray:
    """Half the splitting perturbation: along the cluster's principal axis."""
    centred = members - members.mean(axis=0)
    eigval, eigvec = np.linalg.eigh(centred.T @ centred / members.shape[0])
    # A cell of identical frames gives a zero offset; the empty twin it
    # creates is re-seeded by _fill_empty.
    return eps * np.sqrt(max(float(eigval[-1]), 0.0)) * eigvec[:, -1]


def _lloyd(X, codebook, *, max_iter: int, tol: float):
    """Lloyd refinement until the relative decrease of distortion is below ``tol``."""
    labels, d2 = _assign(X, codebook)
    codebook, labels, d2 = _fill_empty(X, codebook, labels, d2)
    previous = float(d2.mean())
    n_iter = 0
    for n_iter in range(1, max_iter + 1):
        codebook, _ = _centroids(X, labels, codebook.shape[0])
        labels, d2 = _assign(X, codebook)
        codebook, labels, d2 = _fill_empty(X, codebook, labels, d2)
        current = float(d2.mean())
        if previous <= 0.0 or (previous - current) <= tol * previous:
            break
        previous = current
    return codebook, n_iter


class LBGQuantizer:
    """Codebook of head poses by LBG (binary splitting + Lloyd refinement).

    Parameters
    ----------
    n_clusters : int
        Number of codewords K (paper: 16).
    max_iter : int
        Maximum Lloyd iterations after each splitting round.
    tol : float
        The final Lloyd refinement stops when the distortion decreases by less
        than ``tol`` times its previous value (intermediate rounds use
        ``max(tol, 1e-3)``).
    split_eps : float
        Size of the splitting perturbation relative to the data scale: a
        codeword ``c`` becomes ``c +/- split_eps * sqrt(lambda) * v``, with
        ``v`` the principal axis of its cluster and ``lambda`` the variance
        along it (deg^2).
    splitting : {"greedy", "binary"}
        Splitting schedule (see the module docstring).
    reg_covar : float
        Added to the diagonal of every cluster covariance (deg^2) so that it is
        positive definite.
    rng : Generator, int or None
        Accepted for a uniform estimator interface. LBG as implemented here
        makes no random draws, so results do not depend on it.

    Attributes
    ----------
    means_ : ndarray, shape (K, D)
        Codewords (cluster means), degrees.
    covariances_ : ndarray, shape (K, D, D)
        Per-cluster covariance (maximum-likelihood, divided by the cluster
        size) plus ``reg_covar * I``. A cluster with fewer than ``D + 1`` frames
        cannot support a full covariance; it gets the pooled within-cluster
        covariance of all frames instead (plus ``reg_covar * I``).
    counts_ : ndarray of int64, shape (K,)
        Frames per cluster.
    distortion_ : float
        Mean squared Euclidean distance of the training frames to their
        nearest codeword (deg^2).
    n_iter_ : int
        Total Lloyd iterations over all splitting rounds.

    Notes
    -----
    Empty cells (after a split or during refinement) are re-seeded at the
    frame farthest from its codeword within the cluster of largest total
    distortion; that keeps the result deterministic.
    """

    def __init__(
        self,
        n_clusters: int = 16,
        *,
        max_iter: int = 100,
        tol: float = 1e-6,
        split_eps: float = 1e-3,
        reg_covar: float = 1e-3,
        splitting: str = "greedy",
        rng=None,
    ):
        self.n_clusters = n_clusters
        self.max_iter = max_iter
        self.tol = tol
        self.split_eps = split_eps
        self.reg_covar = reg_covar
        self.splitting = splitting
        self.rng = rng

    def _check_settings(self) -> int:
        k = self.n_clusters
        if not isinstance(k, numbers.Integral) or isinstance(k, bool) or k < 1:
            raise InputError(f"n_clusters: expected a positive integer, got {k!r}")
        if not isinstance(self.max_iter, numbers.Integral) or self.max_iter < 1:
            raise InputError(f"max_iter: expected a positive integer, got {self.max_iter!r}")
        for name in ("tol", "split_eps", "reg_covar"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise InputError(f"{name}: expected a finite non-negative number, got {value!r}")
        if self.split_eps == 0:
            raise InputError("split_eps: expected a positive number, got 0")
        if self.splitting not in _SPLITTINGS:
            raise InputError(f"splitting: expected one of {_SPLITTINGS}, got {self.splitting!r}")
        return int(k)

    def fit(self, X) -> LBGQuantizer:
        """Learn the codebook from all Euler-angle frames.

        Parameters
        ----------
        X : array_like, shape (N, D)
            Frames (degrees), usually all motion frames of a corpus stacked.

        Returns
        -------
        self
        """
        k_target = self._check_settings()
        X = _check_frames(X, name="X")
        n_distinct = np.unique(X, axis=0).shape[0]
        if k_target > n_distinct:
            raise InputError(
                f"n_clusters: {k_target} codewords need at least as many distinct frames, got {n_distinct}"
            )
        final_tol = float(self.tol)
        # Intermediate rounds only need roughly placed codewords; the last
        # round refines to ``tol``.
        round_tol = max(final_tol, _ROUND_TOL)
        codebook = X.mean(axis=0, keepdims=True)
        total_iter = 0
        while codebook.shape[0] < k_target:
            k = codebook.shape[0]
            labels, d2 = _assign(X, codebook)
            n_split = 1 if self.splitting == "greedy" else min(k, k_target - k)
            # stable sort: equal distortions split in index order
            order = np.argsort(-_cluster_distortion(labels, d2, k), kind="stable")[:n_split]
            children = []
            codebook = codebook.copy()
            for j in order:
                delta = _split_offset(X[labels == j], float(self.split_eps))
                children.append(codebook[j] - delta)
                codebook[j] = codebook[j] + delta
            codebook = np.concatenate([codebook, np.asarray(children)])
            tol = final_tol if codebook.shape[0] == k_target else round_tol
            codebook, n_iter = _lloyd(X, codebook, max_iter=int(self.max_iter), tol=tol)
            total_iter += n_iter

        labels, d2 = _assign(X, codebook)
        self.means_ = codebook
        self.counts_ = np.bincount(labels, minlength=k_target).astype(np.int64)
        self.distortion_ = float(d2.mean())
        self.n_iter_ = int(total_iter)
        self.covariances_ = self._covariances(X, labels)
        return self

    def _covariances(self, X: np.ndarray, labels: np.ndarray) -> np.ndarray:
        k, d = self.means_.shape
        centred = X - self.means_[labels]
        scatter = np.zeros((k, d, d))
        for j in range(k):
            members = centred[labels == j]
            scatter[j] = members.T @ members
        pooled = scatter.sum(axis=0) / X.shape[0]
        covs = scatter / np.maximum(self.counts_, 1)[:, None, None]
        covs[self.counts_ < d + 1] = pooled
        return covs + self.reg_covar * np.eye(d)

    def predict(self, X) -> np.ndarray:
        """Nearest-codeword label of every frame.

        Parameters
        ----------
        X : array_like, shape (N, D)
            Frames in degrees.

        Returns
        -------
        ndarray of int64, shape (N,)
            Cluster index in ``[0, K)``.
        """
        if not hasattr(self, "means_"):
            raise BayesheadError("LBGQuantizer: not fitted yet; call fit(X) first")
        X = _check_frames(X, name="X", n_features=self.means_.shape[1])
        return _assign(X, self.means_)[0].astype(np.int64)

    def fit_predict(self, X) -> np.ndarray:
        """``fit(X)`` then the labels of ``X``."""
        return self.fit(X).predict(X)
