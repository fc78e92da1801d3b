"""The time loops of the composite-HMM decoder (:mod:`bayeshead.models.composite`).

Two engines work on the same plain arrays (the log parameters as
``CompositeHMM._kernel_args`` or ``CompositeHMM.dense`` give them, the
emissions ``(T, K, S)``):

- numba (when it is installed): the structured recursions, O(K S^2 + K^2)
  per frame: the within-model moves, plus one max (Viterbi) or log-sum-exp
  (forward, backward) over the mass leaving each model into each other
  model; and forward filtering, backward sampling one path at a time;
- numpy: dense O((K S)^2) recursions on the equivalent flat HMM
  (:meth:`~bayeshead.models.composite.CompositeHMM.dense`), the reference
  of the tests and the fallback (``engine="numpy"``), and a backward
  sampler vectorised over the samples that turns the same uniforms into the
  same paths as the numba one.

:data:`HAVE_NUMBA` is re-exported by :mod:`bayeshead.models.composite`.
"""
from __future__ import annotations

import importlib.util

import numpy as np

from bayeshead._errors import InputError

# numba speeds up the time loops; without it the numpy engine is used. Only
# looked up here: importing numba (and LLVM) waits for the first numba kernel.
HAVE_NUMBA = importlib.util.find_spec("numba") is not None
"""Whether the numba engine is available."""


def use_numba(engine: str) -> bool:
    """Whether ``engine`` ("auto", "numba" or "numpy") runs the numba kernels (InputError otherwise)."""
    if engine == "auto":
        return HAVE_NUMBA
    if engine == "numba":
        if not HAVE_NUMBA:
            raise InputError("engine: 'numba' was requested but numba is not installed")
        return True
    if engine == "numpy":
        return False
    raise InputError(f"engine: expected 'auto', 'numba' or 'numpy', got {engine!r}")


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log(sum(exp(a))) along ``axis``, -inf for empty mass, without warnings."""
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(m > -np.inf, m, 0.0)
    s = np.sum(np.exp(a - m), axis=axis)
    m = np.squeeze(m, axis=axis)
    return np.where(s > 0, m + np.log(np.where(s > 0, s, 1.0)), -np.inf)


# ---------------------------------------------------------------------------
# numpy engine: dense recursions (the reference) and vectorised FFBS


def _viterbi_dense(log_startprob, log_transmat, em):
    """Dense Viterbi; ``em`` (T, N). Returns (log_prob, states)."""
    T, N = em.shape
    back = np.empty((T, N), dtype=np.int64)
    delta = log_startprob + em[0]
    cols = np.arange(N)
    for t in range(1, T):
        scores = delta[:, None] + log_transmat
        back[t] = np.argmax(scores, axis=0)
        delta = scores[back[t], cols] + em[t]
    states = np.empty(T, dtype=np.int64)
    states[-1] = int(np.argmax(delta))
    for t in range(T - 1, 0, -1):
        states[t - 1] = back[t, states[t]]
    return float(delta[states[-1]]), states


def _forward_dense(log_startprob, log_transmat, em):
    """Dense log forward lattice, shape (T, N)."""
    T, N = em.shape
    alpha = np.empty((T, N))
    alpha[0] = log_startprob + em[0]
    for t in range(1, T):
        alpha[t] = _logsumexp(alpha[t - 1][:, None] + log_transmat, axis=0) + em[t]
    return alpha


def _backward_dense(log_transmat, em):
    """Dense log backward lattice, shape (T, N)."""
    T, N = em.shape
    beta = np.zeros((T, N))
    for t in range(T - 2, -1, -1):
        beta[t] = _logsumexp(log_transmat + (em[t + 1] + beta[t + 1])[None, :], axis=1)
    return beta


def _entry_log_mass(log_alpha, log_exit, gb):
    """``log_entry[t, l]``: forward mass leaving frame t to enter model l at t + 1."""
    exit_mass = _logsumexp(log_alpha + log_exit[None], axis=2)  # (T, K)
    return _logsumexp(exit_mass[:, :, None] + gb[None], axis=1)


def _categorical(logw: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-CDF draw per row of ``logw`` (n, m) with uniforms ``u`` (n,).

    The arithmetic (max shift, exp, sequential cumulative sum, ``u * total``)
    is the same as :func:`_categorical_nb`, so both engines agree.
    """
    m = np.max(logw, axis=1, keepdims=True)
    w = np.exp(logw - np.where(m > -np.inf, m, 0.0))
    cum = np.cumsum(w, axis=1)
    target = u * cum[:, -1]
    above = cum > target[:, None]
    idx = np.argmax(above, axis=1)
    # u * total can round up to total: take the last state with weight.
    none = ~above.any(axis=1)
    if none.any():
        idx[none] = w.shape[1] - 1 - np.argmax(w[none, ::-1] > 0, axis=1)
    residual = np.where(idx > 0, target - np.take_along_axis(cum, np.maximum(idx - 1, 0)[:, None], 1)[:, 0], target)
    chosen_w = np.take_along_axis(w, idx[:, None], 1)[:, 0]
    return idx, residual / chosen_w


def _ffbs_numpy(log_alpha, log_entry, log_start, log_trans, log_exit, gb, uniforms):
    """Backward sampling, vectorised over the samples (see :func:`_ffbs_numba`)."""
    n, T = uniforms.shape
    _, K, S = log_alpha.shape
    out = np.empty((n, T), dtype=np.int64)
    if n == 0:
        return out
    z, _ = _categorical(np.broadcast_to(log_alpha[-1].reshape(1, -1), (n, K * S)), uniforms[:, -1])
    out[:, -1] = z
    for t in range(T - 2, -1, -1):
        l, s2 = z // S, z % S
        cand = np.empty((n, S + 1))
        cand[:, :S] = log_alpha[t][l] + log_trans[l, :, s2]
        cand[:, S] = log_entry[t, l] + log_start[l, s2]
        idx, frac = _categorical(cand, uniforms[:, t])
        z = l * S + idx
        enter = idx == S
        if enter.any():
            # Which model and state the path left: weights alpha + exit + g log P(l | k).
            base = log_alpha[t] + log_exit  # (K, S)
            le = l[enter]
            w = base[None] + gb[:, le].T[:, :, None]  # (n_enter, K, S)
            k_s, _ = _categorical(w.reshape(le.size, K * S), frac[enter])
            z[enter] = k_s
        out[:, t] = z
    return out


# ---------------------------------------------------------------------------
# numba engine: structured recursions, O(K S^2 + K^2) per frame, in
# bayeshead.models._composite_numba, imported on first use (module __getattr__)

_NUMBA_KERNELS = frozenset({"_viterbi_numba", "_forward_numba", "_backward_numba", "_ffbs_numba"})


def __getattr__(name: str):
    if name in _NUMBA_KERNELS:
        if not HAVE_NUMBA:  # pragma: no cover - numba is installed in development
            return None
        from bayeshead.models import _composite_numba

        return getattr(_composite_numba, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
