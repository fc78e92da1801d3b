"""Per-emotion, per-cluster left-to-right GMM-HMMs (paper Sec. V-A; DESIGN.md section 5.3).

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

import contextlib
import dataclasses
import numbers
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from bayeshead._errors import BayesheadError, FileFormatError, InputError
from bayeshead._parallel import OneThread, check_n_jobs, n_workers, single_thread_blas
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.models.vq import LBGQuantizer

__all__ = ["ClusterHMMSet", "FALLBACK_KINDS", "COVARIANCE_TYPES"]

FALLBACK_KINDS = ("none", "pooled", "broad")
"""Meaning of the codes in :attr:`ClusterHMMSet.fallback_` (index = code)."""
COVARIANCE_TYPES = ("full", "diag")

_LOG_2PI = float(np.log(2.0 * np.pi))
_MIN_SELF_LOOP = 1e-2  # floor of the initial self-loop probabilities
_MIN_COMPONENT_MASS = 1e-3  # frames; below this a component has collapsed
_CHUNK = 8192  # frames per block in emission evaluation


# ----------------------------------------------------------------------------
# Parameters of one HMM (float64)


@dataclasses.dataclass(frozen=True)
class _HMMParams:
    log_start: np.ndarray  # (S,)
    log_trans: np.ndarray  # (S, S)
    log_exit: np.ndarray  # (S,)
    weights: np.ndarray  # (S, M)
    means: np.ndarray  # (S, M, D)
    covs: np.ndarray  # (S, M, D, D), diagonal ones stored as full matrices

    def is_finite(self) -> bool:
        return bool(
            np.all(np.isfinite(self.weights))
            and np.all(np.isfinite(self.means))
            and np.all(np.isfinite(self.covs))
            and not np.any(np.isnan(self.log_trans))
            and not np.any(np.isnan(self.log_exit))
        )


def _safe_log(p: np.ndarray) -> np.ndarray:
    out = np.full(np.shape(p), -np.inf)
    np.log(p, out=out, where=p > 0)
    return out


def _left_to_right(self_loop: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """log start, transition and exit of a left-to-right chain with these self-loops."""
    s = self_loop.shape[0]
    trans = np.diag(self_loop)
    forward = 1.0 - self_loop
    trans[np.arange(s - 1), np.arange(1, s)] = forward[:-1]
    exit_ = np.zeros(s)
    exit_[-1] = forward[-1]
    start = np.zeros(s)
    start[0] = 1.0
    return _safe_log(start), _safe_log(trans), _safe_log(exit_)


# ----------------------------------------------------------------------------
# Gaussian mixtures in float64: one GEMM for all components


@dataclasses.dataclass(frozen=True)
class _MixtureBank:
    """C Gaussian components arranged so that one GEMM evaluates them all.

    With ``z = x - centre`` and precision ``P_c``, the log density of component
    ``c`` is a quadratic polynomial in ``z``:
    ``log w_c N(x) = -z'P_c z / 2 + z'P_c (mu_c - centre) + const_c``.
    Its coefficients on the monomials ``z_i z_j`` (i <= j) and ``z_i`` form
    ``coef``; evaluating T frames is then one (T, Q) x (Q, C) product.
    Centring at the mean of the component means keeps the monomials small,
    so the expansion loses no accuracy that matters (checked against
    scipy.stats.multivariate_normal in the tests).
    """

    centre: np.ndarray  # (D,)
    coef: np.ndarray  # (D (D + 1) / 2 + D, C)
    const: np.ndarray  # (C,)
    rows: np.ndarray  # (D (D + 1) / 2,) first index of each monomial z_i z_j
    cols: np.ndarray  # second index


def _mixture_bank(weights: np.ndarray, means: np.ndarray, covs: np.ndarray) -> _MixtureBank:
    """Factor components given as weights (..., M), means (..., M, D), covs (..., M, D, D)."""
    d = means.shape[-1]
    mu = means.reshape(-1, d)
    chol = np.linalg.cholesky(covs.reshape(-1, d, d))  # raises LinAlgError if not PD
    inv_chol = np.linalg.inv(chol)
    precision = np.swapaxes(inv_chol, 1, 2) @ inv_chol  # L^{-T} L^{-1} = Sigma^{-1}
    log_det = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    centre = mu.mean(axis=0)
    dm = mu - centre
    rows, cols = np.triu_indices(d)
    # -z'Pz/2 = sum_{i<=j} -P_ij z_i z_j (1/2 on the diagonal)
    quad = -precision[:, rows, cols] * np.where(rows == cols, 0.5, 1.0)
    lin = np.einsum("cij,cj->ci", precision, dm)
    const = (
        _safe_log(weights.reshape(-1))
        - 0.5 * (d * _LOG_2PI + log_det)
        - 0.5 * np.einsum("ci,ci->c", dm, lin)
    )
    return _MixtureBank(centre, np.concatenate([quad, lin], axis=1).T.copy(), const, rows, cols)


def _mixture_log_likelihood(X: np.ndarray, bank: _MixtureBank, n_mixtures: int) -> np.ndarray:
    """log sum_m w_m N(x; mu_m, Sigma_m) for every group of M consecutive components.

    Returns an array of shape (T, C // M).
    """
    n = X.shape[0]
    n_comp = bank.const.shape[0]
    out = np.empty((n, n_comp // n_mixtures))
    for lo in range(0, n, _CHUNK):
        z = X[lo : lo + _CHUNK] - bank.centre
        monomials = np.concatenate([z[:, bank.rows] * z[:, bank.cols], z], axis=1)
        comp = (monomials @ bank.coef + bank.const).reshape(z.shape[0], -1, n_mixtures)
        out[lo : lo + _CHUNK] = np.logaddexp.reduce(comp, axis=2) if n_mixtures > 1 else comp[:, :, 0]
    return out


# ----------------------------------------------------------------------------
# Exact forward-backward over ragged sequences, all at once


@dataclasses.dataclass(frozen=True)
class _Packing:
    """Time-major layout of sequences sorted by decreasing length (like a PackedSequence).

    Position ``offsets[t] + r`` holds frame ``t`` of the sequence of rank ``r``;
    ranks ``0 .. batch_sizes[t] - 1`` are exactly the sequences longer than ``t``.
    """

    order: np.ndarray  # (N,) sequence index of each rank
    batch_sizes: np.ndarray  # (T_max,)
    offsets: np.ndarray  # (T_max + 1,)
    rows: np.ndarray  # (F,) row of each packed position in the sequence-major frame array
    rank: np.ndarray  # (F,) rank of the sequence of each packed position
    last: np.ndarray  # (N,) packed position of each rank's last frame


def _pack(lengths: np.ndarray) -> _Packing:
    lengths = np.asarray(lengths, dtype=np.int64)
    order = np.argsort(-lengths, kind="stable")
    sorted_len = lengths[order]
    t_max = int(sorted_len[0])
    # number of sequences longer than t, for t = 0 .. t_max - 1
    batch_sizes = np.searchsorted(-sorted_len, -np.arange(t_max), side="left")
    offsets = np.concatenate([[0], np.cumsum(batch_sizes)])
    time = np.repeat(np.arange(t_max), batch_sizes)
    rank = np.arange(offsets[-1]) - offsets[time]
    seq_start = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    rows = seq_start[order[rank]] + time
    last = offsets[sorted_len - 1] + np.arange(order.shape[0])
    return _Packing(order, batch_sizes, offsets, rows, rank, last)


def _forward(log_b, pk: _Packing, log_start, log_trans, log_exit):
    """Log forward variables (F, S) and per-rank log-likelihoods (N,).

    ``log_b`` is packed; ``log_start`` (N, S), ``log_trans`` (N, S, S) and
    ``log_exit`` (N, S) are per rank.
    """
    alpha = np.empty_like(log_b)
    b0 = int(pk.batch_sizes[0])
    alpha[:b0] = log_start + log_b[:b0]
    for t in range(1, pk.batch_sizes.shape[0]):
        lo, hi, plo = pk.offsets[t], pk.offsets[t + 1], pk.offsets[t - 1]
        n = hi - lo
        prev = alpha[plo : plo + n, :, None] + log_trans[:n]
        alpha[lo:hi] = np.logaddexp.reduce(prev, axis=1) + log_b[lo:hi]
    log_p = np.logaddexp.reduce(alpha[pk.last] + log_exit, axis=1)
    return alpha, log_p


def _backward(log_b, pk: _Packing, log_trans, log_exit):
    """Log backward variables (F, S), packed, ending through ``log_exit``."""
    beta = np.empty_like(log_b)
    t_max = pk.batch_sizes.shape[0]
    for t in range(t_max - 1, -1, -1):
        lo, hi = pk.offsets[t], pk.offsets[t + 1]
        n_next = int(pk.batch_sizes[t + 1]) if t + 1 < t_max else 0
        # ranks n_next .. end at frame t
        beta[lo + n_next : hi] = log_exit[n_next : hi - lo]
        if n_next:
            nlo = pk.offsets[t + 1]
            nxt = (log_b[nlo : nlo + n_next] + beta[nlo : nlo + n_next])[:, None, :]
            beta[lo : lo + n_next] = np.logaddexp.reduce(log_trans[:n_next] + nxt, axis=2)
    return beta


def _forward_backward(log_b, pk: _Packing, log_start, log_trans, log_exit):
    """State posteriors (F, S), transition posteriors (F, S, S) and log-likelihoods (N,).

    ``xi[p, i, j]`` is the posterior of the transition ``i -> j`` into the
    frame at packed position ``p`` (zero for first frames). A segment with
    zero likelihood (log_p = -inf) gets NaN posteriors; the caller checks
    ``log_p``. Segments never mix, so that stays confined to its own rows.
    """
    alpha, log_p = _forward(log_b, pk, log_start, log_trans, log_exit)
    beta = _backward(log_b, pk, log_trans, log_exit)
    lp = log_p[pk.rank][:, None]
    b0 = int(pk.batch_sizes[0])
    xi = np.zeros(log_b.shape + log_b.shape[-1:])
    with np.errstate(invalid="ignore"):  # -inf - (-inf) only for zero-likelihood segments
        gamma = np.exp(alpha + beta - lp)
        if log_b.shape[0] > b0:
            time = np.repeat(np.arange(pk.batch_sizes.shape[0]), pk.batch_sizes)[b0:]
            prev = np.arange(b0, log_b.shape[0]) - pk.batch_sizes[time - 1]
            r = pk.rank[b0:]
            xi[b0:] = np.exp(
                alpha[prev][:, :, None]
                + log_trans[r]
                + (log_b[b0:] + beta[b0:])[:, None, :]
                - lp[b0:, :, None]
            )
        exit_post = np.exp(alpha[pk.last] + log_exit - log_p[:, None])
    return gamma, xi, exit_post, log_p


# ----------------------------------------------------------------------------
# Initialisation by time split


def _state_of_frames(lengths: np.ndarray, n_states: int) -> np.ndarray:
    """Frame j of a length-L segment -> state floor(j S / L), all segments concatenated."""
    seg = np.repeat(np.arange(lengths.shape[0]), lengths)
    j = np.arange(seg.shape[0]) - np.concatenate([[0], np.cumsum(lengths)[:-1]])[seg]
    return (j * n_states) // lengths[seg]


def _durations_to_self_loops(lengths: np.ndarray, state: np.ndarray, n_states: int) -> np.ndarray:
    """Self-loop probabilities from the time split: each segment leaves each state once."""
    frames = np.bincount(state, minlength=n_states).astype(np.float64)
    loops = 1.0 - lengths.shape[0] / frames
    return np.clip(loops, _MIN_SELF_LOOP, 1.0 - _MIN_SELF_LOOP)


def _init_mixture(frames: np.ndarray, n_mixtures: int, covariance_type: str, reg_covar: float):
    """Weights (M,), means (M, D), covs (M, D, D) from an LBG split of ``frames``."""
    d = frames.shape[1]
    n_distinct = np.unique(frames, axis=0).shape[0]
    if n_mixtures == 1 or n_distinct < n_mixtures:
        centred = frames - frames.mean(axis=0)
        cov = centred.T @ centred / frames.shape[0] + reg_covar * np.eye(d)
        weights = np.full(n_mixtures, 1.0 / n_mixtures)
        means = np.repeat(frames.mean(axis=0)[None], n_mixtures, axis=0)
        covs = np.repeat(cov[None], n_mixtures, axis=0)
    else:
        vq = LBGQuantizer(n_mixtures, tol=1e-4, max_iter=50, reg_covar=reg_covar).fit(frames)
        weights = vq.counts_ / vq.counts_.sum()
        means, covs = vq.means_, vq.covariances_
    if covariance_type == "diag":
        covs = np.stack([np.diag(np.diag(c)) for c in covs])
    return weights, means, covs


def _time_split_init(segments, *, n_states, n_mixtures, covariance_type, reg_covar) -> _HMMParams:
    """Initial parameters of one HMM from the time split of its segments."""
    lengths = np.array([s.shape[0] for s in segments], dtype=np.int64)
    X = np.concatenate(segments)
    state = _state_of_frames(lengths, n_states)
    log_start, log_trans, log_exit = _left_to_right(_durations_to_self_loops(lengths, state, n_states))
    parts = [_init_mixture(X[state == s], n_mixtures, covariance_type, reg_covar) for s in range(n_states)]
    weights, means, covs = (np.stack(p) for p in zip(*parts))
    return _HMMParams(log_start, log_trans, log_exit, weights, means, covs)


def _mix_up(segments, single: _HMMParams, *, n_mixtures, covariance_type, reg_covar) -> _HMMParams:
    """M-component start from a fitted single-Gaussian model: split each state's frames by LBG."""
    lengths = np.array([s.shape[0] for s in segments], dtype=np.int64)
    X = np.concatenate(segments)
    pk = _pack(lengths)
    bank = _mixture_bank(single.weights, single.means, single.covs)
    log_b = _mixture_log_likelihood(X, bank, 1)[pk.rows]
    n = lengths.shape[0]
    rep = lambda a: np.broadcast_to(a, (n,) + a.shape)  # noqa: E731
    gamma, _, _, _ = _forward_backward(log_b, pk, rep(single.log_start), rep(single.log_trans), rep(single.log_exit))
    state = np.empty(X.shape[0], dtype=np.int64)
    # first frames are in state 0 and last frames in state S-1 with posterior 1,
    # so every state keeps at least one frame per segment
    state[pk.rows] = np.argmax(gamma, axis=1)
    n_states = single.weights.shape[0]
    parts = [_init_mixture(X[state == s], n_mixtures, covariance_type, reg_covar) for s in range(n_states)]
    weights, means, covs = (np.stack(p) for p in zip(*parts))
    return _HMMParams(single.log_start, single.log_trans, single.log_exit, weights, means, covs)


def _broad_params(segments, *, n_states, n_mixtures, covariance_type, reg_covar) -> _HMMParams:
    """The fallback model for clusters without data: one Gaussian of all frames everywhere."""
    lengths = np.array([s.shape[0] for s in segments], dtype=np.int64)
    X = np.concatenate(segments)
    d = X.shape[1]
    state = _state_of_frames(lengths, n_states)
    log_start, log_trans, log_exit = _left_to_right(_durations_to_self_loops(lengths, state, n_states))
    centred = X - X.mean(axis=0)
    cov = centred.T @ centred / X.shape[0] + reg_covar * np.eye(d)
    if covariance_type == "diag":
        cov = np.diag(np.diag(cov))
    weights = np.full((n_states, n_mixtures), 1.0 / n_mixtures)
    means = np.broadcast_to(X.mean(axis=0), (n_states, n_mixtures, d)).copy()
    covs = np.broadcast_to(cov, (n_states, n_mixtures, d, d)).copy()
    return _HMMParams(log_start, log_trans, log_exit, weights, means, covs)


# ----------------------------------------------------------------------------
# pomegranate bridge (torch and pomegranate are imported on first use: importing
# pomegranate takes seconds, and only fitting needs it)


def _limit_torch():
    import pomegranate.hmm  # noqa: F401 - before set_num_threads, see _torch_single_thread
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    return previous


def _restore_torch(previous):
    import torch

    torch.set_num_threads(previous)


_torch_one_thread = OneThread(_limit_torch, _restore_torch)


@contextlib.contextmanager
def _torch_single_thread():
    """Run torch and BLAS on one thread, then restore the caller's settings.

    pomegranate's tensors here are tiny (6 x 6 covariances, a few thousand
    frames): intra-op threads cannot speed them up, and on a busy machine
    their synchronisation made each call several times slower (measured:
    a 6 x 6 Cholesky 6 us on one thread, 60 us on two). The E-step's BLAS
    products (frames x 27 by 27 x S M) are as small, so BLAS gets one thread
    too (the fit is the same bit for bit either way). One thread also makes
    torch's float32 reductions, hence the fit, independent of the machine.

    pomegranate is imported first: its import (apricot's numba kernels
    start numba's OpenMP layer, which shares torch's libgomp) sets the
    OpenMP thread count back to all cores, so a later first import silently
    undid the setting. Measured on the shipped corpus on a loaded two-core
    machine: 40-66 s instead of 6-10 s for the HMMs, 3-6 ms per Cholesky.
    """
    with _torch_one_thread(), single_thread_blas():
        yield


def _to_pomegranate(p: _HMMParams, covariance_type: str):
    """A pomegranate DenseHMM (float32 throughout) holding the parameters ``p``."""
    import torch
    from pomegranate.distributions import Normal
    from pomegranate.gmm import GeneralMixtureModel
    from pomegranate.hmm import DenseHMM

    states = []
    for s in range(p.weights.shape[0]):
        comps = []
        for m in range(p.weights.shape[1]):
            cov = p.covs[s, m] if covariance_type == "full" else np.diag(p.covs[s, m])
            comps.append(
                Normal(
                    means=torch.tensor(p.means[s, m], dtype=torch.float32),
                    covs=torch.tensor(cov, dtype=torch.float32),
                    covariance_type=covariance_type,
                )
            )
        w = torch.tensor(p.weights[s], dtype=torch.float32)
        states.append(GeneralMixtureModel(comps, priors=w / w.sum()))
    as32 = lambda a: torch.tensor(np.exp(a), dtype=torch.float32)  # noqa: E731
    return DenseHMM(
        states, edges=as32(p.log_trans), starts=as32(p.log_start), ends=as32(p.log_exit), random_state=0
    )


def _from_pomegranate(hmm, covariance_type: str) -> _HMMParams:
    """Parameters of ``hmm`` in float64, renormalised (pomegranate works in float32)."""
    as64 = lambda t: t.detach().cpu().numpy().astype(np.float64)  # noqa: E731
    trans, exit_ = np.exp(as64(hmm.edges)), np.exp(as64(hmm.ends))
    out = trans.sum(axis=1) + exit_
    start = np.exp(as64(hmm.starts))
    weights, means, covs = [], [], []
    for gmm in hmm.distributions:
        w = as64(gmm.priors)
        weights.append(w / w.sum())
        means.append(np.stack([as64(c.means) for c in gmm.distributions]))
        if covariance_type == "full":
            cs = np.stack([as64(c.covs) for c in gmm.distributions])
            covs.append(0.5 * (cs + np.swapaxes(cs, 1, 2)))
        else:
            covs.append(np.stack([np.diag(as64(c.covs)) for c in gmm.distributions]))
    return _HMMParams(
        _safe_log(start / start.sum()),
        _safe_log(trans / out[:, None]),
        _safe_log(exit_ / out),
        np.stack(weights),
        np.stack(means),
        np.stack(covs),
    )


def _pomegranate_m_step(hmm, X32, gamma, xi_sum, start_sum, exit_sum, *, covariance_type, reg_covar):
    """One M-step by pomegranate from our E-step; None if a component has collapsed."""
    import torch

    for s, gmm in enumerate(hmm.distributions):
        gmm.summarize(X32, sample_weight=torch.from_numpy(np.ascontiguousarray(gamma[:, s : s + 1], np.float32)))
        for comp in gmm.distributions:
            mass = comp._w_sum
            if not float(mass[0]) > _MIN_COMPONENT_MASS:
                return None
            # (xxw + reg w I) / w - mu mu^T = Sigma + reg I
            if covariance_type == "full":
                comp._xxw_sum += reg_covar * torch.diag(mass)
            else:
                comp._xxw_sum += reg_covar * mass
    hmm._xw_sum[:] = torch.from_numpy(xi_sum.astype(np.float32))
    hmm._xw_starts_sum[:] = torch.from_numpy(start_sum.astype(np.float32))
    hmm._xw_ends_sum[:] = torch.from_numpy(exit_sum.astype(np.float32))
    hmm.from_summaries()
    new = _from_pomegranate(hmm, covariance_type)
    if not new.is_finite():
        return None
    try:
        np.linalg.cholesky(new.covs)
    except np.linalg.LinAlgError:
        return None
    return new


# ----------------------------------------------------------------------------
# Batched Baum-Welch


@dataclasses.dataclass(frozen=True)
class _FitResult:
    params: _HMMParams
    log_likelihood: float
    n_iter: int
    converged: bool
    # why EM stopped early, if it did; ClusterHMMSet.fit turns these into warnings in the
    # caller's process (warnings raised in a joblib worker would never reach the caller)
    warnings: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Where the frames of the models still being trained sit in the packed E-step."""

    active: np.ndarray  # (A,) model indices
    frame_start: np.ndarray  # (A + 1,) rows of each model in the sequence-major frame array
    pk: _Packing
    rank_model: np.ndarray  # (N,) position in ``active`` of each rank's model
    pos_model: np.ndarray  # (F,) same for each packed frame


def _layout(active: np.ndarray, X: list[np.ndarray], lengths: list[np.ndarray]) -> _Layout:
    seq_model = np.concatenate([np.full(lengths[m].shape[0], i) for i, m in enumerate(active)])
    frame_start = np.concatenate([[0], np.cumsum([X[m].shape[0] for m in active])])
    pk = _pack(np.concatenate([lengths[m] for m in active]))
    rank_model = seq_model[pk.order]
    return _Layout(active, frame_start, pk, rank_model, rank_model[pk.rank])


@dataclasses.dataclass(frozen=True)
class _Stats:
    """Expected counts of one E-step, per active model."""

    log_likelihood: np.ndarray  # (A,)
    gamma: np.ndarray  # (F, S) state posteriors, sequence-major rows
    transitions: np.ndarray  # (A, S, S)
    starts: np.ndarray  # (A, S)
    exits: np.ndarray  # (A, S)


def _e_step(lay: _Layout, X: list[np.ndarray], params: list[_HMMParams]) -> _Stats:
    """Exact float64 E-step of all active models: emissions model by model, recursions at once."""
    n_states, n_mix = params[lay.active[0]].weights.shape
    log_b = np.empty((lay.frame_start[-1], n_states))
    for i, m in enumerate(lay.active):
        bank = _mixture_bank(params[m].weights, params[m].means, params[m].covs)
        log_b[lay.frame_start[i] : lay.frame_start[i + 1]] = _mixture_log_likelihood(X[m], bank, n_mix)
    per_rank = [np.stack([getattr(params[m], f) for m in lay.active])[lay.rank_model]
                for f in ("log_start", "log_trans", "log_exit")]
    gamma, xi, exit_post, log_p = _forward_backward(log_b[lay.pk.rows], lay.pk, *per_rank)
    n_act = lay.active.shape[0]
    by_frame = lambda w: np.bincount(lay.pos_model, weights=w, minlength=n_act)  # noqa: E731
    by_rank = lambda w: np.bincount(lay.rank_model, weights=w, minlength=n_act)  # noqa: E731
    gamma_seq = np.empty_like(gamma)
    gamma_seq[lay.pk.rows] = gamma
    first = np.zeros(gamma.shape[0])
    first[: lay.pk.batch_sizes[0]] = 1.0  # packed positions 0 .. N-1 are the first frames
    s_range = range(n_states)
    return _Stats(
        log_likelihood=by_rank(log_p),
        gamma=gamma_seq,
        transitions=np.stack([[by_frame(xi[:, a, b]) for b in s_range] for a in s_range]).transpose(2, 0, 1),
        starts=np.stack([by_frame(gamma[:, s] * first) for s in s_range], axis=1),
        exits=np.stack([by_rank(exit_post[:, s]) for s in s_range], axis=1),
    )


def _baum_welch(datasets, inits, names, *, covariance_type, max_iter, tol, reg_covar) -> list[_FitResult]:
    """Fit several independent HMMs, sharing one packed E-step per iteration.

    ``datasets[i]`` is a list of (L, D) arrays (L >= S), ``inits[i]`` the
    initial parameters, ``names[i]`` a label for messages. A model stops when
    its log-likelihood improves by less than ``tol`` per frame (converged) or
    after ``max_iter`` M-steps; its final parameters are those of its last
    E-step, whose log-likelihood is reported. A model whose EM fails (a
    zero-likelihood segment, a collapsed component) keeps its last finite
    parameters, with the reason in its result's ``warnings``.

    A model's result does not depend on which other models share the batch:
    every operation of the E-step is row-wise, and each model's expected
    counts are summed over its own frames in the same order whatever else is
    packed beside them (``test_batched_fit_equals_separate_fits``). This is
    what lets :meth:`ClusterHMMSet.fit` split the models between workers.
    """
    import torch

    X = [np.concatenate(d) for d in datasets]
    X32 = [torch.from_numpy(x.astype(np.float32)) for x in X]
    lengths = [np.array([s.shape[0] for s in d], dtype=np.int64) for d in datasets]
    n_frames = np.array([x.shape[0] for x in X], dtype=np.float64)
    params = list(inits)
    hmms = [_to_pomegranate(p, covariance_type) for p in params]
    previous = np.full(len(datasets), -np.inf)
    last_good = list(inits)
    results: list[_FitResult | None] = [None] * len(datasets)
    lay = _layout(np.arange(len(datasets)), X, lengths)

    def stop(m, it, why):
        message = f"HMM {names[m]}: Baum-Welch stopped after {it} iterations at the last finite parameters ({why})"
        results[m] = _FitResult(last_good[m], float(previous[m]), it, False, (message,))

    for it in range(max_iter + 1):
        stats = _e_step(lay, X, params)
        still = []
        for i, m in enumerate(lay.active):
            total = float(stats.log_likelihood[i])
            if not np.isfinite(total):
                if it == 0:
                    raise BayesheadError(f"HMM {names[m]}: a segment has zero likelihood under the initial parameters")
                stop(m, it - 1, "a segment got zero likelihood")
                continue
            if it > 0 and total - previous[m] < tol * n_frames[m]:
                results[m] = _FitResult(params[m], total, it, True)
                continue
            if it == max_iter:
                results[m] = _FitResult(params[m], total, it, False)
                continue
            new = _pomegranate_m_step(
                hmms[m], X32[m], stats.gamma[lay.frame_start[i] : lay.frame_start[i + 1]],
                stats.transitions[i], stats.starts[i], stats.exits[i],
                covariance_type=covariance_type, reg_covar=reg_covar,
            )
            previous[m], last_good[m] = total, params[m]
            if new is None:
                stop(m, it, "a mixture component lost all its frames or the update was not finite")
                continue
            params[m] = new
            still.append(m)
        if not still:
            break
        if len(still) < lay.active.shape[0]:
            lay = _layout(np.array(still), X, lengths)
    return results  # type: ignore[return-value]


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
