"""Baum-Welch for many small left-to-right GMM-HMMs at once: the kernels behind
:class:`~bayeshead.models.cluster_hmm.ClusterHMMSet`.

Parameters of one HMM in float64, the mixture emissions, an exact log-space
forward-backward over all segments of all models in a time-major packed
layout, the time-split initialisation, and the bridge to pomegranate (whose
``DenseHMM``/``GeneralMixtureModel`` do the M-step). The module notes of
:mod:`bayeshead.models.cluster_hmm` explain the choices (initialisation,
precision, ragged segments, short segments).
"""
from __future__ import annotations

import contextlib
import dataclasses

import numpy as np

from bayeshead._errors import BayesheadError
from bayeshead._parallel import OneThread, single_thread_blas
from bayeshead.models.vq import LBGQuantizer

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
