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

import numpy as np

try:  # numba speeds up the time loops; without it the numpy engine is used.
    import numba
except ImportError:  # pragma: no cover - numba is installed in development
    numba = None

HAVE_NUMBA = numba is not None
"""Whether the numba engine is available."""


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
# numba engine: structured recursions, O(K S^2 + K^2) per frame

if HAVE_NUMBA:

    @numba.njit(cache=True)
    def _lse(buf, n):
        m = -np.inf
        for i in range(n):
            if buf[i] > m:
                m = buf[i]
        if m == -np.inf:
            return -np.inf
        acc = 0.0
        for i in range(n):
            acc += np.exp(buf[i] - m)
        return m + np.log(acc)

    @numba.njit(cache=True)
    def _viterbi_numba(log_init, log_start, log_trans, log_exit, gb, em):
        # The forward sweep keeps only the scores delta (T, K, S); back-pointers
        # are recomputed for the T states of the path during backtracking, which
        # keeps the O(K^2) entry step a branch-free (max, +) product.
        T, K, S = em.shape
        delta = np.empty((T, K, S))
        exit_best = np.empty(K)
        enter = np.empty(K)
        for k in range(K):
            for s in range(S):
                delta[0, k, s] = log_init[k, s] + em[0, k, s]
        for t in range(1, T):
            for k in range(K):
                best = -np.inf
                for s in range(S):
                    v = delta[t - 1, k, s] + log_exit[k, s]
                    best = v if v > best else best
                exit_best[k] = best
            enter[:] = -np.inf
            for k in range(K):
                e = exit_best[k]
                for l in range(K):
                    v = e + gb[k, l]  # gb[l, l] = -inf
                    enter[l] = v if v > enter[l] else enter[l]
            for l in range(K):
                for s2 in range(S):
                    best = enter[l] + log_start[l, s2]
                    for s in range(S):
                        v = delta[t - 1, l, s] + log_trans[l, s, s2]
                        best = v if v > best else best
                    delta[t, l, s2] = best + em[t, l, s2]
        best = -np.inf
        last = 0
        for k in range(K):
            for s in range(S):
                if delta[T - 1, k, s] > best:
                    best = delta[T - 1, k, s]
                    last = k * S + s
        states = np.empty(T, dtype=np.int64)
        states[T - 1] = last
        for t in range(T - 1, 0, -1):
            l = states[t] // S
            s2 = states[t] % S
            # Same sums as the sweep, so the winner is found again exactly;
            # ties go to the within-model move, then to the lowest index.
            top = -np.inf
            arg = l * S
            for s in range(S):
                v = delta[t - 1, l, s] + log_trans[l, s, s2]
                if v > top:
                    top = v
                    arg = l * S + s
            for k in range(K):
                if k == l:
                    continue
                for s in range(S):
                    v = (delta[t - 1, k, s] + log_exit[k, s] + gb[k, l]) + log_start[l, s2]
                    if v > top:
                        top = v
                        arg = k * S + s
            states[t - 1] = arg
        return best, states

    @numba.njit(cache=True)
    def _forward_numba(log_init, log_start, log_trans, log_exit, gb, em):
        T, K, S = em.shape
        alpha = np.empty((T, K, S))
        entry = np.full((T, K), -np.inf)
        exit_mass = np.empty(K)
        buf = np.empty(max(K, S + 1))
        for k in range(K):
            for s in range(S):
                alpha[0, k, s] = log_init[k, s] + em[0, k, s]
        for t in range(1, T):
            for k in range(K):
                for s in range(S):
                    buf[s] = alpha[t - 1, k, s] + log_exit[k, s]
                exit_mass[k] = _lse(buf, S)
            for l in range(K):
                for k in range(K):
                    buf[k] = exit_mass[k] + gb[k, l]  # gb[l, l] = -inf
                ent = _lse(buf, K)
                entry[t - 1, l] = ent
                for s2 in range(S):
                    for s in range(S):
                        buf[s] = alpha[t - 1, l, s] + log_trans[l, s, s2]
                    buf[S] = ent + log_start[l, s2]
                    alpha[t, l, s2] = _lse(buf, S + 1) + em[t, l, s2]
        return alpha, entry

    @numba.njit(cache=True)
    def _backward_numba(log_init, log_start, log_trans, log_exit, gb, em):
        T, K, S = em.shape
        beta = np.zeros((T, K, S))
        phi = np.empty((K, S))
        into = np.empty(K)
        buf = np.empty(max(K, S + 1))
        for t in range(T - 2, -1, -1):
            for l in range(K):
                for s2 in range(S):
                    phi[l, s2] = em[t + 1, l, s2] + beta[t + 1, l, s2]
                    buf[s2] = log_start[l, s2] + phi[l, s2]
                into[l] = _lse(buf, S)
            for k in range(K):
                for l in range(K):
                    buf[l] = gb[k, l] + into[l]
                out = _lse(buf, K)
                for s in range(S):
                    for s2 in range(S):
                        buf[s2] = log_trans[k, s, s2] + phi[k, s2]
                    buf[S] = log_exit[k, s] + out
                    beta[t, k, s] = _lse(buf, S + 1)
        return beta

    @numba.njit(cache=True)
    def _categorical_nb(buf, n, u, w):
        """Inverse-CDF draw from log weights buf[:n]; returns (index, residual fraction)."""
        m = -np.inf
        for i in range(n):
            if buf[i] > m:
                m = buf[i]
        shift = m if m > -np.inf else 0.0
        total = 0.0
        for i in range(n):
            w[i] = np.exp(buf[i] - shift)
            total += w[i]
        target = u * total
        cum = 0.0
        for i in range(n):
            prev = cum
            cum += w[i]
            if cum > target:
                return i, (target - prev) / w[i]
        for i in range(n - 1, -1, -1):  # u * total rounded up to total
            if w[i] > 0:
                prev = 0.0
                for j in range(i):
                    prev += w[j]
                return i, (target - prev) / w[i]
        return n - 1, 0.0

    @numba.njit(cache=True)
    def _ffbs_numba(log_alpha, log_entry, log_start, log_trans, log_exit, gb, uniforms):
        n, T = uniforms.shape
        _, K, S = log_alpha.shape
        out = np.empty((n, T), dtype=np.int64)
        buf = np.empty(K * S + S + 1)
        w = np.empty(K * S + S + 1)
        for i in range(n):
            for k in range(K):
                for s in range(S):
                    buf[k * S + s] = log_alpha[T - 1, k, s]
            z, _ = _categorical_nb(buf, K * S, uniforms[i, T - 1], w)
            out[i, T - 1] = z
            for t in range(T - 2, -1, -1):
                l = z // S
                s2 = z % S
                # Predecessor of (l, s2): a state of l, or "entered l" (last slot).
                for s in range(S):
                    buf[s] = log_alpha[t, l, s] + log_trans[l, s, s2]
                buf[S] = log_entry[t, l] + log_start[l, s2]
                idx, frac = _categorical_nb(buf, S + 1, uniforms[i, t], w)
                if idx < S:
                    z = l * S + idx
                else:
                    for k in range(K):
                        for s in range(S):
                            buf[k * S + s] = (log_alpha[t, k, s] + log_exit[k, s]) + gb[k, l]
                    z, _ = _categorical_nb(buf, K * S, frac, w)
                out[i, t] = z
        return out

else:  # pragma: no cover
    _viterbi_numba = _forward_numba = _backward_numba = _ffbs_numba = None
