"""Per-emotion, per-cluster left-to-right GMM-HMMs (paper Sec. V-A; docs/method/model.md).

For every emotion ``e`` and head-pose cluster ``k`` an HMM ``lambda_{e,k}``
models the prosody of the segments labelled ``k``: left-to-right, ``S`` states
(default 2), each emitting a mixture of ``M`` Gaussians (default 2). A segment
enters in state 0, moves only forward one state at a time, and leaves the
model from the last state; the exit probability is learned, because the
decoder's composite HMM uses it to move from model ``k`` to the next cluster.

Training is Baum-Welch with pomegranate 1.1.2 (``DenseHMM`` over
``GeneralMixtureModel`` states of ``Normal`` components), organised around
measured pitfalls of that version:

(a) *Initialisation.* From pomegranate's default k-means initialisation a
    left-to-right model can return all-NaN parameters without an error.
    k-means ignores time, so state 0 may get the frames that come last; in
    the float32 forward-backward the mass of the unlikely state is then
    flushed to zero, the one-way transitions cannot bring it back, and frames
    whose forward mass sits only in one state and backward mass only in the
    other get zero posterior everywhere (0/0). Here, as in HTK: the initial
    state of frame ``j`` of a length-``L`` segment is ``floor(j * S / L)`` (a
    time split, which the paper's known segmentation suggests);
    single-Gaussian states are fitted to it and refined by at most
    ``init_iter`` Baum-Welch iterations; then every frame goes to its most
    probable state and each state's mixture starts from an LBG split of its
    frames (HTK's "mixing up"). Splitting the time-split frames directly was
    measured to get stuck: a state whose initial frames mix two true states
    keeps a component on the wrong one. Nothing here is random. Every M-step
    result is checked; a non-finite or degenerate one stops that model's EM
    at its last good parameters with a warning naming the model.
(b) *Precision.* pomegranate computes in float32 whatever it is given. Its
    tensors are built in float32 explicitly; the parameters it returns are
    read back, renormalised and symmetrised in float64, and every likelihood
    reported here is computed in float64 numpy from the stored parameters.
    pomegranate runs on one torch thread during the fit (the caller's
    setting is restored): its tensors are tiny, and float32 reductions
    depend on the thread count, so this also makes fits reproducible.
(c) *Ragged segments.* ``DenseHMM.fit`` runs one forward-backward batch per
    distinct segment length, and its cost grows with the number of distinct
    lengths. Instead the E-step (forward-backward) is run here, exactly, in
    log space, over all segments of all models at once, in a time-major
    "packed" layout of segments sorted by decreasing length: at step ``t``
    only the segments longer than ``t`` are touched, so there is neither
    padding nor approximation. The expected counts go into pomegranate's
    sufficient statistics (``GeneralMixtureModel.summarize`` with the state
    posteriors as weights computes the mixture part; the transition counts
    fill ``DenseHMM``'s accumulators) and ``DenseHMM.from_summaries`` performs
    the M-step.
(d) *Short segments.* Without skips a segment needs at least ``S`` frames;
    shorter ones are left out of HMM training (counted in
    ``n_short_segments_``) but still count in the bigram.
(e) *Start and end.* ``starts = [1, 0, ..., 0]`` (log 0 = -inf, which stays
    fixed under Baum-Welch) and ``ends = [0, ..., 0, p]``: a segment must end
    in the last state, whose exit probability ``p`` is learned.

Covariances get ``reg_covar * I`` added at every M-step (through the
sufficient statistics, so that pomegranate's Cholesky never sees a singular
matrix). Training stops when the total log-likelihood of a model's segments
improves by less than ``tol`` per frame, or after ``max_iter`` M-steps.

Parallel fitting: the models are independent, so ``fit(..., n_jobs=N)``
splits them into N batches of similar size (by frames) and trains each
batch, with the batched E-step above, in a joblib worker. A model's result
does not depend on its batch and the fit draws no random numbers, so the
fitted set is bit-identical for every ``n_jobs`` and joblib backend. Each
worker runs torch and BLAS on one thread (the serial fit does too).

Sparse data: a cluster with fewer than ``min_segments`` usable segments or
``min_frames`` frames for an emotion uses the *pooled* model of that cluster,
trained on its segments of all emotions. If the pooled data are sparse too
(or absent) the cluster gets the *broad* model: every state and component is
the single Gaussian of all usable training frames (all emotions and
clusters), with durations from the time split of all usable segments; it is
uninformative about prosody, so the decoder picks such a cluster by the
bigram alone. ``fallback_`` records which model each (emotion, cluster) uses.
"""
from __future__ import annotations

import dataclasses
import numbers
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from bayeshead._errors import BayesheadError, FileFormatError, InputError
from bayeshead._parallel import check_n_jobs, n_workers
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.models._baum_welch import (
    _baum_welch,
    _broad_params,
    _FitResult,
    _forward,
    _HMMParams,
    _mix_up,
    _mixture_bank,
    _mixture_log_likelihood,
    _MixtureBank,
    _pack,
    _time_split_init,
    _torch_single_thread,
)

__all__ = ["ClusterHMMSet", "FALLBACK_KINDS", "COVARIANCE_TYPES"]

FALLBACK_KINDS = ("none", "pooled", "broad")
"""Meaning of the codes in :attr:`ClusterHMMSet.fallback_` (index = code)."""
COVARIANCE_TYPES = ("full", "diag")

# ----------------------------------------------------------------------------
# The estimator


def _check_int(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_real(value, name: str, *, positive: bool = False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and np.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        kind = "> 0" if positive else ">= 0"
        raise InputError(f"{name}: expected a finite number {kind}, got {value!r}")
    return float(value)


def _balance(costs: Sequence[float], n_batches: int) -> list[list[int]]:
    """Indices split into ``n_batches`` non-empty batches of similar total cost (largest first, to the lightest)."""
    loads = [0.0] * n_batches
    batches: list[list[int]] = [[] for _ in range(n_batches)]
    for i in sorted(range(len(costs)), key=lambda j: -costs[j]):
        b = min(range(n_batches), key=lambda j: loads[j])
        batches[b].append(i)
        loads[b] += costs[i]
    return [sorted(b) for b in batches if b]


_SETTINGS = ("n_states", "n_mixtures", "covariance_type", "max_iter", "tol", "init_iter", "reg_covar",
             "min_segments", "min_frames")


def _train_batch(settings: dict, datasets: list, names: list[str]) -> list[_FitResult]:
    """One worker's share of :meth:`ClusterHMMSet.fit` (module level, so joblib can send it)."""
    return ClusterHMMSet(**settings)._train(datasets, names)


class ClusterHMMSet:
    """Left-to-right GMM-HMMs for every (emotion, head-pose cluster).

    Parameters
    ----------
    n_states : int
        States S per HMM (paper: 2).
    n_mixtures : int
        Gaussian components M per state (paper: 2).
    covariance_type : {"full", "diag"}
        Covariance of each component. Diagonal ones are stored as full
        matrices with zero off-diagonal, so both kinds read the same.
    max_iter : int
        Maximum Baum-Welch iterations (M-steps) per HMM with the full mixtures.
    tol : float
        Convergence threshold: stop when the training log-likelihood improves
        by less than ``tol`` nats per frame between two iterations.
    init_iter : int
        Maximum Baum-Welch iterations of the single-Gaussian model that
        precedes mixing up to ``n_mixtures`` components (same ``tol``; unused
        when ``n_mixtures == 1``). See the module docstring, pitfall (a).
    reg_covar : float
        Added to the diagonal of every covariance at every M-step (units of
        the features: the caller passes z-normalised prosody).
    min_segments : int
        Fewer usable segments (>= S frames) for an (emotion, cluster) -> the
        pooled model.
    min_frames : int or None
        Fewer frames in the usable segments -> the pooled model. None means
        ``5 * n_features * n_states * n_mixtures`` (120 for the paper's 2x2
        models on 6 features): about five frames per dimension for every
        Gaussian component.
    rng : Generator, int or None
        Accepted for the package's uniform estimator interface. The fit
        draws no random numbers (the time-split initialisation is
        deterministic and no pomegranate routine that uses torch's global
        generator is called), so results do not depend on it.

    Attributes
    ----------
    emotions_ : tuple of str
        Emotions in the training data, in the package order (axis 0 below).
    n_clusters_, n_features_ : int
        K and D.
    log_start_ : ndarray, shape (E, K, S)
        log initial-state probabilities: ``[0, -inf, ...]``.
    log_transmat_ : ndarray, shape (E, K, S, S)
        log within-model transition probabilities (upper bidiagonal).
    log_exit_ : ndarray, shape (E, K, S)
        log probability of leaving the model after each state: -inf except
        the last state; ``exp(log_transmat_).sum(-1) + exp(log_exit_) == 1``.
    weights_ : ndarray, shape (E, K, S, M)
    means_ : ndarray, shape (E, K, S, M, D)
    covariances_ : ndarray, shape (E, K, S, M, D, D)
        Emission mixtures of every state.
    fallback_ : ndarray of int8, shape (E, K)
        Index into :data:`FALLBACK_KINDS`: 0 own data, 1 pooled over
        emotions, 2 broad.
    n_segments_, n_frames_ : ndarray of int64, shape (E, K)
        Usable (>= S frames) segments of (e, k) and their frames.
    n_short_segments_ : ndarray of int64, shape (E, K)
        Segments of (e, k) shorter than S frames, left out of HMM training.
    train_frames_ : ndarray of int64, shape (E, K)
        Frames the model used by (e, k) was trained on (its own or the pooled
        set; 0 for the broad model).
    log_likelihood_ : ndarray, shape (E, K)
        Total float64 log-likelihood of that training set under the final
        parameters (NaN for the broad model).
    n_iter_ : ndarray of int64, shape (E, K)
        Baum-Welch iterations, single-Gaussian stage included.
    converged_ : ndarray of bool, shape (E, K)
        Whether the final stage reached the tolerance (True for the broad
        model).
    """

    def __init__(
        self,
        n_states: int = 2,
        n_mixtures: int = 2,
        covariance_type: str = "full",
        *,
        max_iter: int = 100,
        tol: float = 1e-4,
        init_iter: int = 10,
        reg_covar: float = 1e-3,
        min_segments: int = 5,
        min_frames: int | None = None,
        rng=None,
    ):
        self.n_states = n_states
        self.n_mixtures = n_mixtures
        self.covariance_type = covariance_type
        self.max_iter = max_iter
        self.tol = tol
        self.init_iter = init_iter
        self.reg_covar = reg_covar
        self.min_segments = min_segments
        self.min_frames = min_frames
        self.rng = rng

    # -- fitting -------------------------------------------------------------

    def _check_settings(self) -> None:
        _check_int(self.n_states, "n_states", 1)
        _check_int(self.n_mixtures, "n_mixtures", 1)
        if self.covariance_type not in COVARIANCE_TYPES:
            raise InputError(f"covariance_type: expected one of {COVARIANCE_TYPES}, got {self.covariance_type!r}")
        _check_int(self.max_iter, "max_iter", 0)
        _check_int(self.init_iter, "init_iter", 0)
        _check_real(self.tol, "tol")
        _check_real(self.reg_covar, "reg_covar", positive=True)
        _check_int(self.min_segments, "min_segments", 1)
        if self.min_frames is not None:
            _check_int(self.min_frames, "min_frames", 1)

    @staticmethod
    def _parse(segments: Mapping, n_clusters: int) -> tuple[dict, int]:
        if not isinstance(segments, Mapping) or not segments:
            raise InputError("segments: expected a non-empty mapping (emotion, cluster) -> list of (L, D) arrays")
        parsed: dict[tuple[str, int], list[np.ndarray]] = {}
        n_features = None
        for key, seqs in segments.items():
            if not (isinstance(key, tuple) and len(key) == 2):
                raise InputError(f"segments: keys must be (emotion, cluster) pairs, got {key!r}")
            emotion = normalize_emotion(key[0], where=f"segments key {key!r}")
            k = key[1]
            if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 0 <= k < n_clusters:
                raise InputError(f"segments key {key!r}: cluster must be an integer in [0, {n_clusters}), got {k!r}")
            if (emotion, int(k)) in parsed:
                raise InputError(f"segments: ({emotion!r}, {k}) given twice (as {key!r})")
            arrays = []
            for i, s in enumerate(seqs):
                where = f"segments[{key!r}][{i}]"
                a = np.asarray(s, dtype=np.float64)
                if a.ndim != 2 or a.shape[0] == 0:
                    raise InputError(f"{where}: expected a non-empty (L, D) array, got shape {a.shape}")
                if n_features is None:
                    n_features = a.shape[1]
                if a.shape[1] != n_features:
                    raise InputError(f"{where}: expected {n_features} features like the others, got {a.shape[1]}")
                if not np.all(np.isfinite(a)):
                    raise InputError(f"{where}: contains NaN or inf values")
                arrays.append(a)
            parsed[(emotion, int(k))] = arrays
        if n_features is None:
            raise InputError("segments: every list is empty; there is nothing to train on")
        return parsed, int(n_features)

    def fit(self, segments: Mapping, *, n_clusters: int, n_jobs: int | None = None) -> ClusterHMMSet:
        """Train every (emotion, cluster) HMM.

        Parameters
        ----------
        segments : mapping
            ``(emotion, cluster) -> sequence of (L, D) arrays``: the
            (z-normalised) prosody of each segment, e.g. from
            :func:`bayeshead.models.segments.group_segments`. Missing keys
            mean no segments.
        n_clusters : int
            K, the codebook size (clusters without any segment get the broad
            model).
        n_jobs : int or None
            joblib workers for the independent models (joblib's convention:
            None is 1 unless set by ``joblib.parallel_config``, which also
            chooses the backend; -1 is all cores). The models are split into
            one batch per worker, balanced by frames, each trained with the
            batched E-step. The result is bit-identical for every ``n_jobs``
            and backend: a model's result does not depend on the other models
            in its batch, and nothing in the fit is random.

        Returns
        -------
        self

        Warns
        -----
        UserWarning
            For each model whose EM stopped early at its last finite
            parameters (emitted here, in the caller's process, in model order,
            whatever ``n_jobs`` is).
        """
        self._check_settings()
        n_jobs = check_n_jobs(n_jobs)
        k_total = _check_int(n_clusters, "n_clusters", 1)
        parsed, d = self._parse(segments, k_total)
        s, m = int(self.n_states), int(self.n_mixtures)
        min_frames = 5 * d * s * m if self.min_frames is None else int(self.min_frames)
        emotions = tuple(e for e in EMOTIONS if any(key[0] == e for key in parsed))
        shape = (len(emotions), k_total)

        # (d): segments shorter than S frames cannot pass through the model
        usable = {(emotions.index(e), k): [a for a in seqs if a.shape[0] >= s] for (e, k), seqs in parsed.items()}
        n_seg, n_short, n_frm = (np.zeros(shape, dtype=np.int64) for _ in range(3))
        for (e, k), seqs in parsed.items():
            ik = (emotions.index(e), k)
            n_seg[ik] = len(usable[ik])
            n_short[ik] = len(seqs) - n_seg[ik]
            n_frm[ik] = sum(a.shape[0] for a in usable[ik])
        all_usable = [a for seqs in usable.values() for a in seqs]
        if not all_usable:
            raise InputError(f"segments: no segment has at least n_states = {s} frames; nothing to train on")

        fallback, jobs = self._plan(usable, emotions, k_total, min_frames)
        fits = self._train_in_batches([data for _, data, _ in jobs], [name for name, _, _ in jobs], n_jobs)
        for fit in fits:
            for message in fit.warnings:
                warnings.warn(message, UserWarning, stacklevel=2)
        broad = _broad_params(
            all_usable, n_states=s, n_mixtures=m, covariance_type=self.covariance_type, reg_covar=float(self.reg_covar)
        )

        chosen: dict[tuple[int, int], _HMMParams] = {}
        ll = np.full(shape, np.nan)
        n_iter = np.zeros(shape, dtype=np.int64)
        converged = np.ones(shape, dtype=bool)
        train_frames = np.zeros(shape, dtype=np.int64)
        for (_, data, targets), fit in zip(jobs, fits):
            for ik in targets:
                chosen[ik] = fit.params
                ll[ik], n_iter[ik], converged[ik] = fit.log_likelihood, fit.n_iter, fit.converged
                train_frames[ik] = sum(a.shape[0] for a in data)
        for i, k in zip(*np.nonzero(fallback == 2)):
            chosen[int(i), int(k)] = broad

        def stack(field):
            return np.stack([np.stack([getattr(chosen[i, k], field) for k in range(k_total)]) for i in range(shape[0])])

        self._set_learned(
            emotions=emotions,
            log_start=stack("log_start"),
            log_transmat=stack("log_trans"),
            log_exit=stack("log_exit"),
            weights=stack("weights"),
            means=stack("means"),
            covariances=stack("covs"),
            fallback=fallback,
            n_segments=n_seg,
            n_short_segments=n_short,
            n_frames=n_frm,
            train_frames=train_frames,
            log_likelihood=ll,
            n_iter=n_iter,
            converged=converged,
        )
        return self

    def _plan(self, usable: dict, emotions: tuple[str, ...], n_clusters: int, min_frames: int):
        """Which (emotion, cluster) gets its own, the pooled or the broad model.

        Returns the (E, K) fallback codes and the training jobs
        ``(name, segments, cells served)``: one per own model and one per
        cluster whose pooled model some emotion needs.
        """
        def enough(segs):
            return len(segs) >= self.min_segments and sum(a.shape[0] for a in segs) >= min_frames

        fallback = np.zeros((len(emotions), n_clusters), dtype=np.int8)
        jobs = []
        for k in range(n_clusters):
            pooled = [a for i in range(len(emotions)) for a in usable.get((i, k), [])]
            for i, emotion in enumerate(emotions):
                own = usable.get((i, k), [])
                if enough(own):
                    jobs.append((f"(emotion={emotion!r}, cluster={k})", own, [(i, k)]))
                else:
                    fallback[i, k] = 1 if enough(pooled) else 2
            served = [(int(i), k) for i in np.flatnonzero(fallback[:, k] == 1)]
            if served:
                jobs.append((f"(pooled over emotions, cluster={k})", pooled, served))
        return fallback, jobs

    def _train_in_batches(self, datasets: list, names: list[str], n_jobs: int | None) -> list[_FitResult]:
        """:meth:`_train` on the models split into one batch per joblib worker (results in model order)."""
        n_batches = min(n_workers(n_jobs), len(datasets))
        if n_batches <= 1:
            return self._train(datasets, names)
        from joblib import Parallel, delayed

        batches = _balance([sum(a.shape[0] for a in data) for data in datasets], n_batches)
        settings = {name: getattr(self, name) for name in _SETTINGS}
        parts = Parallel(n_jobs=n_jobs)(
            delayed(_train_batch)(settings, [datasets[i] for i in b], [names[i] for i in b]) for b in batches
        )
        fits: list[_FitResult | None] = [None] * len(datasets)
        for batch, part in zip(batches, parts):
            for i, fit in zip(batch, part):
                fits[i] = fit
        return fits  # type: ignore[return-value]

    def _train(self, datasets: list, names: list[str]) -> list[_FitResult]:
        """Time split, single-Gaussian Baum-Welch, mix up, Baum-Welch (all models batched)."""
        if not datasets:
            return []
        s, m, ct, reg = int(self.n_states), int(self.n_mixtures), self.covariance_type, float(self.reg_covar)
        em = dict(covariance_type=ct, tol=float(self.tol), reg_covar=reg)
        with _torch_single_thread():
            single = []
            for name, data in zip(names, datasets):
                p = _time_split_init(data, n_states=s, n_mixtures=1, covariance_type=ct, reg_covar=reg)
                if not p.is_finite():
                    raise BayesheadError(f"HMM {name}: the time-split initialisation is not finite")
                single.append(p)
            if m == 1:
                return _baum_welch(datasets, single, names, max_iter=int(self.max_iter), **em)
            first = _baum_welch(datasets, single, names, max_iter=int(self.init_iter), **em)
            mixed = [
                _mix_up(data, f.params, n_mixtures=m, covariance_type=ct, reg_covar=reg)
                for data, f in zip(datasets, first)
            ]
            fits = _baum_welch(datasets, mixed, names, max_iter=int(self.max_iter), **em)
        return [
            dataclasses.replace(f, n_iter=f.n_iter + g.n_iter, warnings=g.warnings + f.warnings)
            for f, g in zip(fits, first)
        ]

    def _set_learned(self, **learned) -> None:
        self.emotions_ = tuple(learned.pop("emotions"))
        for name, value in learned.items():
            setattr(self, name + "_", value)
        self.n_clusters_ = int(self.means_.shape[1])
        self.n_features_ = int(self.means_.shape[-1])
        self._banks: dict[int, _MixtureBank] = {}

    # -- using the fitted models ----------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise BayesheadError("ClusterHMMSet: not fitted yet; call fit(...) or from_arrays(...) first")

    def emotion_index(self, emotion: str) -> int:
        """Position of ``emotion`` (aliases accepted) on axis 0 of the learned arrays."""
        self._check_fitted()
        name = normalize_emotion(emotion, where="emotion")
        if name not in self.emotions_:
            raise InputError(f"emotion: {name!r} was not in the training data; fitted: {', '.join(self.emotions_)}")
        return self.emotions_.index(name)

    def _check_features(self, X, name: str) -> np.ndarray:
        arr = np.asarray(X, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.n_features_:
            raise InputError(f"{name}: expected shape (T, {self.n_features_}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{name}: contains NaN or inf values")
        return arr

    def emission_log_likelihood(self, X, emotion: str) -> np.ndarray:
        """log b_{k,s}(x_t) of every frame under every state of every cluster model.

        Parameters
        ----------
        X : array_like, shape (T, D)
            Prosody frames (normalised like the training data).
        emotion : str
            Which emotion's models.

        Returns
        -------
        ndarray, shape (T, K, S)
            float64 log densities of the state mixtures.
        """
        e = self.emotion_index(emotion)
        X = self._check_features(X, "X")
        if e not in self._banks:
            self._banks[e] = _mixture_bank(self.weights_[e], self.means_[e], self.covariances_[e])
        k, s, m = self.weights_.shape[1:]
        return _mixture_log_likelihood(X, self._banks[e], m).reshape(-1, k, s)

    def segment_log_likelihood(self, segments: Sequence, *, emotion: str, cluster: int) -> np.ndarray:
        """log P(segment, exit | lambda_{e,k}) of each segment (forward algorithm, float64).

        Parameters
        ----------
        segments : sequence of array_like, shape (L_j, D)
        emotion : str
        cluster : int

        Returns
        -------
        ndarray, shape (n,)
            -inf for segments shorter than ``S`` frames (they cannot pass
            through a left-to-right model without skips).
        """
        e = self.emotion_index(emotion)
        k = _check_int(cluster, "cluster", 0)
        if k >= self.n_clusters_:
            raise InputError(f"cluster: expected an integer in [0, {self.n_clusters_}), got {cluster!r}")
        arrays = [self._check_features(a, f"segments[{j}]") for j, a in enumerate(segments)]
        out = np.full(len(arrays), -np.inf)
        keep = [j for j, a in enumerate(arrays) if a.shape[0] >= self.log_start_.shape[-1]]
        if not keep:
            return out
        X = np.concatenate([arrays[j] for j in keep])
        bank = _mixture_bank(self.weights_[e, k], self.means_[e, k], self.covariances_[e, k])
        log_b = _mixture_log_likelihood(X, bank, self.weights_.shape[-1])
        pk = _pack(np.array([arrays[j].shape[0] for j in keep]))
        n = len(keep)
        rep = lambda a: np.broadcast_to(a, (n,) + a.shape)  # noqa: E731
        _, log_p = _forward(
            log_b[pk.rows], pk, rep(self.log_start_[e, k]), rep(self.log_transmat_[e, k]), rep(self.log_exit_[e, k])
        )
        out[np.asarray(keep)[pk.order]] = log_p
        return out

    # -- plain-array round trip ---------------------------------------------------

    _ARRAY_FIELDS = (
        "log_start", "log_transmat", "log_exit", "weights", "means", "covariances", "fallback",
        "n_segments", "n_short_segments", "n_frames", "train_frames", "log_likelihood", "n_iter", "converged",
    )

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything learned, plus the settings, as plain float/int/bool arrays.

        Suitable for ``np.savez`` and ``np.load(..., allow_pickle=False)``;
        :meth:`from_arrays` rebuilds an identical model. Emotions are stored
        as indices into :data:`bayeshead.data.emotions.EMOTIONS`.
        """
        self._check_fitted()
        out = {name: np.array(getattr(self, name + "_"), copy=True) for name in self._ARRAY_FIELDS}
        out["emotion_codes"] = np.array([EMOTIONS.index(e) for e in self.emotions_], dtype=np.int64)
        out["covariance_type_code"] = np.array(COVARIANCE_TYPES.index(self.covariance_type), dtype=np.int64)
        for name in ("n_states", "n_mixtures", "max_iter", "init_iter", "min_segments"):
            out[name] = np.array(int(getattr(self, name)), dtype=np.int64)
        out["min_frames"] = np.array(-1 if self.min_frames is None else int(self.min_frames), dtype=np.int64)
        out["tol"] = np.array(float(self.tol))
        out["reg_covar"] = np.array(float(self.reg_covar))
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> ClusterHMMSet:
        """Rebuild a fitted set from :meth:`to_arrays` output (checked; FileFormatError if bad)."""
        try:
            get = {name: np.asarray(arrays[name]) for name in (*cls._ARRAY_FIELDS, "emotion_codes")}
            settings = {name: np.asarray(arrays[name]).item() for name in (
                "covariance_type_code", "n_states", "n_mixtures", "max_iter", "init_iter", "min_segments", "min_frames",
                "tol", "reg_covar",
            )}
        except KeyError as exc:
            raise FileFormatError(f"cluster HMM arrays: missing {exc.args[0]!r}") from None
        except ValueError:
            raise FileFormatError("cluster HMM arrays: settings must be scalars") from None
        if any(a.dtype == object for a in get.values()):
            raise FileFormatError("cluster HMM arrays: object arrays are not allowed")
        codes = get["emotion_codes"]
        w = get["weights"]
        if w.ndim != 4 or codes.shape != (w.shape[0],) or not np.issubdtype(codes.dtype, np.integer):
            raise FileFormatError("cluster HMM arrays: weights must be (E, K, S, M) with one emotion code per E")
        if np.any((codes < 0) | (codes >= len(EMOTIONS))):
            raise FileFormatError(f"cluster HMM arrays: emotion codes out of range: {codes.tolist()}")
        e, k, s, m = w.shape
        d = get["means"].shape[-1] if get["means"].ndim == 5 else -1
        shapes = {
            "log_start": (e, k, s), "log_transmat": (e, k, s, s), "log_exit": (e, k, s),
            "means": (e, k, s, m, d), "covariances": (e, k, s, m, d, d),
        }
        for name, shape in shapes.items():
            if get[name].shape != shape:
                raise FileFormatError(f"cluster HMM arrays: {name} must have shape {shape}, got {get[name].shape}")
        for name in ("fallback", "n_segments", "n_short_segments", "n_frames", "train_frames", "log_likelihood",
                     "n_iter", "converged"):
            if get[name].shape != (e, k):
                raise FileFormatError(f"cluster HMM arrays: {name} must have shape {(e, k)}, got {get[name].shape}")
        ct = int(settings["covariance_type_code"])
        if not 0 <= ct < len(COVARIANCE_TYPES) or s != settings["n_states"] or m != settings["n_mixtures"]:
            raise FileFormatError("cluster HMM arrays: settings disagree with the array shapes")
        probs_ok = (
            np.all(np.isfinite(get["means"]))
            and np.all(np.isfinite(get["covariances"]))
            and np.all(w >= 0)
            and np.allclose(w.sum(-1), 1.0, rtol=0, atol=1e-9)
            and np.allclose(
                np.exp(get["log_transmat"]).sum(-1) + np.exp(get["log_exit"]), 1.0, rtol=0, atol=1e-9
            )
            and np.allclose(np.exp(get["log_start"]).sum(-1), 1.0, rtol=0, atol=1e-9)
            and np.all((get["fallback"] >= 0) & (get["fallback"] < len(FALLBACK_KINDS)))
        )
        if not probs_ok:
            raise FileFormatError("cluster HMM arrays: parameters are not valid probabilities/finite numbers")
        try:
            np.linalg.cholesky(get["covariances"])
        except np.linalg.LinAlgError:
            raise FileFormatError("cluster HMM arrays: a covariance matrix is not positive definite") from None
        model = cls(
            n_states=s,
            n_mixtures=m,
            covariance_type=COVARIANCE_TYPES[ct],
            max_iter=int(settings["max_iter"]),
            tol=float(settings["tol"]),
            init_iter=int(settings["init_iter"]),
            reg_covar=float(settings["reg_covar"]),
            min_segments=int(settings["min_segments"]),
            min_frames=None if int(settings["min_frames"]) < 0 else int(settings["min_frames"]),
        )
        learned = {name: np.array(get[name], copy=True) for name in cls._ARRAY_FIELDS}
        model._set_learned(emotions=tuple(EMOTIONS[c] for c in codes.tolist()), **learned)
        return model
