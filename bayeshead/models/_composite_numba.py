"""The numba engine of the composite-HMM recursions (see :mod:`bayeshead.models._composite_kernels`).

Imported on the first use of a numba kernel, not with the models: a process
that only uses the numpy engine (the live stream) never loads numba and
LLVM (about 100 MB of resident memory).
"""
from __future__ import annotations

import numba
import numpy as np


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
