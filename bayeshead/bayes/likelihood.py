"""The synthetic likelihood of the calibration and the log posterior it gives (docs/method/bayes.md).

For each emotion, the Sec. 4 statistics of its training sentences (motion
coefficient and mean range per angle, velocity magnitude mean and std:
:data:`~bayeshead.bayes.simulator.STATISTICS`) are compared with R
synthesized replicates of the same sentences
(:mod:`bayeshead.bayes.simulator`).

Likelihood
----------
The Gaussian synthetic likelihood of Price, Drovandi, Lee and Nott (2018),
on the **logarithms** of the (positive) statistics ``y = log s``::

    log p(y | theta, delta) = log N(y | mu(theta), c Sigma(theta) + delta^2 I),

``mu``, ``Sigma`` the sample mean and covariance (ddof 1) of the R
replicates' log statistics.

- Logarithms: the gains then only shift the motion coefficients and
  ranges (their log variances do not depend on the gains), the statistics
  are closer to Gaussian, and all eight are on one relative scale.
- ``c = (1 + 1/R) (R - 1) / (R - d - 2)``. The replicates use common
  random numbers (noise drawn once), so the estimates do not average out
  along the chain as in Price et al.'s fresh-simulation BSL; two frozen
  errors are corrected instead. ``1 + 1/R`` (``inflate``): ``mu`` carries a
  Monte Carlo error of covariance ``Sigma / R``, so ``y - mu`` is
  ``N(0, (1 + 1/R) Sigma)`` for Gaussian statistics. ``(R - 1) / (R - d -
  2)`` (``debias``): the likelihood uses the inverse of the sample
  covariance, whose mean is ``(R - 1) / (R - d - 2)`` times the true
  precision (Wishart; 1.9 for R = 20, d = 8); without the factor the
  posterior is too narrow by about that square root (measured: 81 % instead
  of 90 % coverage of 90 % intervals). With it the precision is unbiased.
- ``delta`` (model discrepancy, on by default): the relative error to which
  the model reproduces the corpus statistics, ``s_obs = s_model exp(delta
  eps)``, ``eps ~ N(0, I)``, with its own prior and posterior. Without it
  (``Prior(discrepancy_scale=None)``: plain BSL) a model that cannot match
  the statistics jointly is pushed to whatever inflates the replicate
  variance most, a known failure of synthetic likelihood under
  misspecification (Frazier & Drovandi 2021). On the shipped corpus plain
  BSL puts alpha at its upper bound (2.94-3.0) in 6 of 8 emotion x seed
  runs, and two seeds of the common random numbers give gains with
  disjoint 90 % intervals (e.g. anger's roll gain 0.55-0.61 against
  0.16-0.19): an artefact, not an estimate. On the shipped corpus the
  model cannot match the statistics jointly (the decoded paths' ranges are
  too large for their motion coefficients, the velocity is not spiky
  enough), and ``delta`` comes out at 0.15 to 0.3.
- A relative ridge ``Sigma_ii * ridge`` (default 1e-9) only guards against
  round-off; a covariance that is still singular (alpha -> 0 without the
  discrepancy: replicates identical up to rounding) gives ``-inf``.

The prior is :mod:`bayeshead.bayes.priors`; :class:`LogPosterior` adds the
two. The calibration itself is :mod:`bayeshead.bayes.calibration`, which
re-exports these names.
"""
from __future__ import annotations

import math
import time

import numpy as np

from bayeshead._errors import InputError
from bayeshead.bayes.priors import Prior, to_theta
from bayeshead.bayes.simulator import STATISTICS, StatisticsSimulator

__all__ = ["LogPosterior", "synthetic_log_likelihood"]


def synthetic_log_likelihood(
    stats, observed, *, extra_variance=None, ridge: float = 1e-9, inflate: bool = True, debias: bool = True
) -> np.ndarray:
    """Gaussian synthetic log-likelihood of ``observed`` given replicate statistics (Price et al. 2018).

    Parameters
    ----------
    stats : array_like, shape (..., R, d)
        Statistics of R replicates at each of the leading parameter values.
    observed : array_like, shape (d,)
        Observed statistics.
    extra_variance : array_like, shape (...), optional
        Added to every diagonal element of the covariance (the discrepancy ``delta^2``).
    ridge : float, default 1e-9
        Added to the covariance as ``ridge * diag(Sigma)`` (round-off guard).
    inflate : bool, default True
        Scale ``Sigma`` by ``1 + 1/R``: the Monte Carlo error of ``mu`` under
        common random numbers (see the module notes).
    debias : bool, default True
        Scale ``Sigma`` by ``(R - 1) / (R - d - 2)``, so that its inverse is
        an unbiased estimate of the precision (needs ``R >= d + 3``).

    Returns
    -------
    ndarray, shape (...)
        ``log N(observed | mu, c Sigma + extra I)`` in nats; ``-inf`` where
        the statistics are not finite or the covariance is singular: not
        positive definite, numerically singular (a Cholesky pivot below
        1e-13 of its variance), or a variance of rounding noise (sd below
        1e-10 of the statistic: replicates identical up to rounding).
    """
    x = np.asarray(stats, dtype=float)
    s = np.asarray(observed, dtype=float)
    if x.ndim < 2 or s.shape != x.shape[-1:]:
        raise InputError(f"stats, observed: expected shapes (..., R, d) and (d,), got {x.shape} and {s.shape}")
    n_rep, d = x.shape[-2], x.shape[-1]
    need = d + 3 if debias else d + 1
    if n_rep < need:
        raise InputError(f"stats: {n_rep} replicates for {d} statistics; the synthetic likelihood needs at least {need}")
    batch = x.shape[:-2]
    x = x.reshape((-1, n_rep, d))
    extra = np.zeros(x.shape[0]) if extra_variance is None else np.broadcast_to(np.asarray(extra_variance, dtype=float), batch).reshape(-1)
    out = np.full(x.shape[0], -np.inf)
    finite = np.all(np.isfinite(x), axis=(1, 2)) & np.all(np.isfinite(s)) & np.isfinite(extra) & (extra >= 0)
    if np.any(finite):
        xf = x[finite]
        mu = xf.mean(axis=1)
        c = xf - mu[:, None, :]
        cov = np.einsum("nri,nrj->nij", c, c) / (n_rep - 1)
        if inflate:
            cov *= 1.0 + 1.0 / n_rep
        if debias:
            cov *= (n_rep - 1) / (n_rep - d - 2)
        diag = np.arange(d)
        cov[:, diag, diag] += ridge * cov[:, diag, diag] + extra[finite][:, None]
        # replicates equal up to rounding leave a covariance of rounding noise: treat it as singular
        floor = (_REL_SD_FLOOR * np.maximum(np.abs(mu), np.abs(s))) ** 2
        proper = np.all(cov[:, diag, diag] > floor, axis=1)
        ll = np.full(xf.shape[0], -np.inf)
        for i, chol in _cholesky(cov, proper):
            pivots = chol[:, diag, diag] ** 2 / cov[i][:, diag, diag]
            z = np.linalg.solve(chol, (s - mu[i])[..., None])[..., 0]
            logdet = 2.0 * np.sum(np.log(chol[:, diag, diag]), axis=-1)
            ll[i] = np.where(
                np.all(pivots > _PIVOT_FLOOR, axis=1), -0.5 * (d * math.log(2 * math.pi) + logdet + np.sum(z * z, axis=-1)), -np.inf
            )
        out[finite] = np.where(np.isfinite(ll), ll, -np.inf)
    return out.reshape(batch)


_REL_SD_FLOOR = 1e-10
"""A statistic whose replicate sd is below this fraction of its size is degenerate (rounding noise)."""
_PIVOT_FLOOR = 1e-13
"""A Cholesky pivot below this fraction of its variance is a numerically singular covariance."""


def _cholesky(cov: np.ndarray, proper: np.ndarray):
    """Yield ``(indices, lower Cholesky factors)`` of the positive definite matrices among ``cov[proper]``."""
    diag = np.arange(cov.shape[-1])
    idx = np.flatnonzero(proper & np.all(np.isfinite(cov), axis=(1, 2)) & np.all(cov[:, diag, diag] > 0, axis=1))
    if idx.size == 0:
        return
    try:
        yield idx, np.linalg.cholesky(cov[idx])
    except np.linalg.LinAlgError:  # some are not positive definite: one at a time
        good, factors = [], []
        for i in idx:
            try:
                factors.append(np.linalg.cholesky(cov[i]))
            except np.linalg.LinAlgError:
                continue
            good.append(i)
        if good:
            yield np.asarray(good), np.stack(factors)


def _log_statistics(stats: np.ndarray) -> np.ndarray:
    """``log`` of the statistics; NaN (not a warning) where a statistic is not positive."""
    return np.log(np.where(stats > 0, stats, np.nan))


class LogPosterior:
    """Vectorised log posterior of ``u`` ``(n, ndim)`` -> ``(n,)`` in nats; never NaN (``-inf`` instead).

    Also counts parameter vectors and wall time (``n_evaluated``, ``seconds``).
    """

    def __init__(
        self, simulator: StatisticsSimulator, observed, prior: "Prior", *, exact: bool = False, ridge: float = 1e-9,
        inflate: bool = True, debias: bool = True,
    ):
        obs = np.asarray(observed, dtype=float)
        if obs.shape != (len(STATISTICS),) or not np.all(np.isfinite(obs)) or np.any(obs <= 0):
            raise InputError(f"observed: expected {len(STATISTICS)} finite positive statistics {STATISTICS}, got {obs.tolist()}")
        self.simulator = simulator
        self.log_observed = np.log(obs)
        self.prior = prior
        self.exact = bool(exact)
        self.ridge = ridge
        self.inflate = inflate
        self.debias = debias
        self.n_evaluated = 0
        self.seconds = 0.0

    def __call__(self, u) -> np.ndarray:
        t0 = time.perf_counter()
        u = np.atleast_2d(np.asarray(u, dtype=float))
        lp = self.prior.log_prob(u)
        ok = np.isfinite(lp)
        if np.any(ok):
            uo = u[ok]
            stats = self.simulator.simulate(to_theta(uo[:, :4]), exact=self.exact)
            extra = uo[:, 4] ** 2 if uo.shape[1] > 4 else None
            lp[ok] += synthetic_log_likelihood(
                _log_statistics(stats), self.log_observed, extra_variance=extra, ridge=self.ridge, inflate=self.inflate,
                debias=self.debias,
            )
        lp[~np.isfinite(lp)] = -np.inf
        self.n_evaluated += u.shape[0]
        self.seconds += time.perf_counter() - t0
        return lp
