"""Kullback-Leibler distance rate between HMMs (Do 2003; paper Sec. V-D, Fig. 4).

For two HMMs with matched states, Do (IEEE SPL 10(4), 2003) bounds the KL
divergence of the observation sequences by the divergence of the joint
(state, observation) processes. For sequences of length ``T`` and state
occupancy ``p_t(i)`` under the first model,

    D(P_T || P'_T) <= D(pi || pi')
                      + sum_{t=1..T}   sum_i p_t(i) D(b_i || b'_i)
                      + sum_{t=1..T-1} sum_i p_t(i) D(a_i || a'_i),

and the *rate* is that bound divided by ``T``. For ergodic models it tends to
``sum_i nu_i [D(a_i||a'_i) + D(b_i||b'_i)]`` with ``nu`` the stationary
distribution; bayeshead's cluster HMMs are left-to-right with an exit, so the
finite-length form is used with ``T`` the mean training segment length
(DESIGN.md §7). Each transition row ``a_i`` includes the exit probability as
an extra outcome; after the exit the sequence has ended, so ``p_t`` sums to
the probability of still being inside the model.

Gaussian-mixture emissions have no closed-form divergence; they are bounded
component-wise after matching (the same chain-rule argument):
``D(sum_m w_m N_m || sum_n w'_n N'_n) <= sum_m w_m [log(w_m / w'_pi(m)) +
D(N_m || N'_pi(m))]`` minimised over one-to-one matchings ``pi`` (linear
assignment).

The divergence is not symmetric; :func:`kldr_matrix` returns
``D(row model || column model)``.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclasses.dataclass(frozen=True)
class GaussianHMM:
    """Plain arrays of one left-to-right (or any) GMM-HMM with an exit.

    Parameters
    ----------
    log_start : (S,)
    log_transmat : (S, S) within-model transitions
    log_exit : (S,) probability of leaving the model from each state
    weights : (S, M) mixture weights
    means : (S, M, D)
    covariances : (S, M, D, D)
    """

    log_start: np.ndarray
    log_transmat: np.ndarray
    log_exit: np.ndarray
    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray


def gaussian_kl(mu0, cov0, mu1, cov1) -> float:
    """KL(N(mu0, cov0) || N(mu1, cov1)) in nats (closed form, Cholesky based)."""
    mu0, mu1 = np.asarray(mu0, float), np.asarray(mu1, float)
    l0 = np.linalg.cholesky(np.asarray(cov0, float))
    l1 = np.linalg.cholesky(np.asarray(cov1, float))
    d = mu0.size
    a = np.linalg.solve(l1, l0)  # L1^-1 L0
    trace = np.sum(a * a)
    z = np.linalg.solve(l1, mu1 - mu0)
    logdet = 2.0 * (np.sum(np.log(np.diag(l1))) - np.sum(np.log(np.diag(l0))))
    return max(0.5 * (trace + z @ z - d + logdet), 0.0)


def _discrete_kl(p, q) -> float:
    p = np.asarray(p, float)
    q = np.asarray(q, float)
    mask = p > 0
    if np.any(q[mask] <= 0):
        return np.inf
    return float(np.sum(p[mask] * (np.log(p[mask]) - np.log(q[mask]))))


def gmm_kl_bound(w0, mu0, cov0, w1, mu1, cov1) -> float:
    """Matched component-wise upper bound on KL between two Gaussian mixtures."""
    w0, w1 = np.asarray(w0, float), np.asarray(w1, float)
    m0, m1 = w0.size, w1.size
    if m0 != m1:
        raise ValueError(f"mixtures must have the same number of components, got {m0} and {m1}")
    cost = np.empty((m0, m1))
    for i in range(m0):
        for j in range(m1):
            if w0[i] <= 0:
                cost[i, j] = 0.0
            elif w1[j] <= 0:
                cost[i, j] = 1e300
            else:
                cost[i, j] = w0[i] * (np.log(w0[i]) - np.log(w1[j]) + gaussian_kl(mu0[i], cov0[i], mu1[j], cov1[j]))
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].sum())


def kldr(a: GaussianHMM, b: GaussianHMM, *, n_steps: float) -> float:
    """Upper bound on the KL divergence rate D(a || b) per frame over ``n_steps`` frames.

    Parameters
    ----------
    a, b : GaussianHMM
        Models with the same number of states and mixtures, states matched by index.
    n_steps : float
        Sequence length T (e.g. the mean segment length of the model's training
        data); non-integer values are rounded up, at least 1.
    """
    s = a.log_start.shape[0]
    if b.log_start.shape[0] != s:
        raise ValueError(f"models must have the same number of states, got {s} and {b.log_start.shape[0]}")
    t_len = max(int(np.ceil(n_steps)), 1)
    emis = np.array(
        [
            gmm_kl_bound(a.weights[i], a.means[i], a.covariances[i], b.weights[i], b.means[i], b.covariances[i])
            for i in range(s)
        ]
    )
    rows_a = np.concatenate([np.exp(a.log_transmat), np.exp(a.log_exit)[:, None]], axis=1)
    rows_b = np.concatenate([np.exp(b.log_transmat), np.exp(b.log_exit)[:, None]], axis=1)
    trans = np.array([_discrete_kl(rows_a[i], rows_b[i]) for i in range(s)])
    p = np.exp(a.log_start)
    total = _discrete_kl(p, np.exp(b.log_start))
    within = np.exp(a.log_transmat)
    for t in range(t_len):
        occupied = p > 0
        total += float(np.sum(p[occupied] * emis[occupied]))
        if t < t_len - 1:
            total += float(np.sum(p[occupied] * trans[occupied]))
            p = p @ within
    return total / t_len


def kldr_matrix(models: dict, *, n_steps: dict | float) -> tuple[list, np.ndarray]:
    """Emotion x emotion KLDR matrix for one cluster.

    Parameters
    ----------
    models : dict emotion -> GaussianHMM
    n_steps : float or dict emotion -> float
        Sequence length for the row model (its mean segment length).

    Returns
    -------
    labels : list of emotions (row/column order)
    matrix : ndarray (E, E) with ``matrix[i, j] = D(models[i] || models[j])``
    """
    labels = list(models)
    out = np.zeros((len(labels), len(labels)))
    for i, ei in enumerate(labels):
        n = n_steps[ei] if isinstance(n_steps, dict) else n_steps
        for j, ej in enumerate(labels):
            if i != j:
                out[i, j] = kldr(models[ei], models[ej], n_steps=n)
    return labels, out
