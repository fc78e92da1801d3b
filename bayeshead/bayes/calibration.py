"""Calibration of ``theta_e = (alpha_e, a_e)`` per emotion by Bayesian synthetic likelihood (DESIGN.md §6b).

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

Parameters and priors
---------------------
Sampled as ``u = (sqrt(alpha), log a_pitch, log a_yaw, log a_roll[,
delta])`` and reported as ``(alpha, gain_pitch, gain_yaw, gain_roll[,
discrepancy])``. The square root turns a posterior piled against alpha = 0
(the shipped corpus) into a smooth bump, which the moves below sample
twice as efficiently.
:class:`Prior`: ``alpha ~ Uniform(0, 3)`` by default (its support is the
surrogate's domain), or a half-normal truncated at ``alpha_max``;
``log a_d ~ Normal(0, 0.5)`` independently (a gain of 1 at the prior median;
a factor 2.7 is two prior sd); ``delta ~ HalfNormal(0.2)``.

Sampling
--------
emcee's :class:`~emcee.EnsembleSampler` with ``vectorize=True`` (each call
evaluates a batch of walkers). The walkers start around the posterior mode:
the best of many prior draws, refined by Nelder-Mead, then a Laplace
(Gaussian) cloud from a finite-difference Hessian. Burn-in (``n_burn``
steps, discarded) uses differential-evolution moves (80 % ``DEMove``, 20 %
``DESnookerMove``, the mix the emcee documentation suggests). The kept
steps add, with probability 1/2, an independence Metropolis-Hastings move
from a multivariate t (5 degrees of freedom) fitted to the second half of
the burn-in: a fixed kernel, so the kept chain is a valid MCMC, and the
autocorrelation time falls from about 25-45 steps (stretch or DE moves
alone) to 5-10, which is what makes R-hat <= 1.01 reachable with the
walkers as chains (split R-hat is about sqrt(1 + 2 tau / N) for N kept
steps even when converged). Randomness: every draw comes from the ``rng`` given; emcee's own
``RandomState`` is seeded from it through the initial :class:`emcee.State`,
so numpy's global random state is neither used nor changed.

Parallelism
-----------
With ``vectorize=True`` emcee does not use a pool. ``n_jobs`` (joblib) or
``pool`` (any object with ``map``) run the *emotions* in parallel. Each
emotion's seed is spawned from ``rng`` by its position in
:data:`~bayeshead.data.emotions.EMOTIONS`, so an emotion's result does not
depend on ``n_jobs``, on the pool, or on which other emotions are calibrated.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import numbers
import time
import warnings
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadWarning, FileFormatError, InputError
from bayeshead._parallel import check_n_jobs
from bayeshead._random import as_generator
from bayeshead.bayes.simulator import (
    MIN_REPLICATES,
    PARAMETERS,
    STATISTICS,
    StatisticsSimulator,
    build_simulator,
    emotion_sentences,
    single_thread_blas,
)
from bayeshead.data.emotions import EMOTIONS

FILE_KIND = "calibration"
FORMAT_VERSION = 1
DISCREPANCY = "discrepancy"
"""Name of the model-discrepancy parameter ``delta`` (relative error of the statistics)."""
LOG_GAIN_LIMIT = 30.0
"""``|log a|`` beyond this has zero prior density (60 prior sd), so ``exp`` cannot overflow."""

ESS_MIN = 400
RHAT_MAX = 1.01
TAU_FACTOR = 50
"""Diagnostic thresholds: bulk and tail ESS, R-hat, kept chain length in autocorrelation times."""


class CalibrationWarning(BayesheadWarning):
    """The calibration chains look unconverged or too short (see ``Calibration.warnings``)."""


def _positive(value, name: str, *, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0 < value < np.inf):
        raise InputError(f"{name}: expected a finite positive number, got {value!r}")
    return float(value)


# ---------------------------------------------------------------------------
# prior


@dataclasses.dataclass(frozen=True)
class Prior:
    """Prior of ``theta = (alpha, gain_pitch, gain_yaw, gain_roll)`` and the discrepancy ``delta``.

    Parameters
    ----------
    alpha : {"uniform", "halfnormal"}, default "uniform"
        ``Uniform(0, alpha_scale)``, or ``HalfNormal(alpha_scale)`` truncated
        at ``alpha_max``.
    alpha_scale : float, default 3
        Upper end (uniform) or scale (half-normal) of alpha.
    log_gain_sd : float, default 0.5
        Standard deviation of ``log a_d ~ Normal(0, log_gain_sd)``.
    alpha_max : float, optional
        Truncation of the half-normal (default ``4 alpha_scale``, losing
        6e-5 of its mass); for the uniform it is ``alpha_scale``. It is the
        upper end of the simulator's alpha domain.
    discrepancy_scale : float or None, default 0.2
        ``delta ~ HalfNormal(discrepancy_scale)``, the relative model error
        of the statistics (see the module notes); None: no discrepancy
        (plain synthetic likelihood).
    """

    alpha: str = "uniform"
    alpha_scale: float = 3.0
    log_gain_sd: float = 0.5
    alpha_max: float | None = None
    discrepancy_scale: float | None = 0.2

    def __post_init__(self):
        if self.alpha not in ("uniform", "halfnormal"):
            raise InputError(f"prior.alpha: expected 'uniform' or 'halfnormal', got {self.alpha!r}")
        _positive(self.alpha_scale, "prior.alpha_scale")
        _positive(self.log_gain_sd, "prior.log_gain_sd")
        _positive(self.alpha_max, "prior.alpha_max", allow_none=True)
        _positive(self.discrepancy_scale, "prior.discrepancy_scale", allow_none=True)
        if self.alpha == "uniform" and self.alpha_max is not None and self.alpha_max != self.alpha_scale:
            raise InputError(f"prior.alpha_max: the uniform prior ends at alpha_scale={self.alpha_scale}; got alpha_max={self.alpha_max}")

    @property
    def upper(self) -> float:
        """Upper end of alpha's support."""
        if self.alpha == "uniform":
            return float(self.alpha_scale)
        return float(self.alpha_max) if self.alpha_max is not None else 4.0 * float(self.alpha_scale)

    @property
    def names(self) -> tuple:
        """Names of the sampled parameters, in column order."""
        return PARAMETERS + ((DISCREPANCY,) if self.discrepancy_scale is not None else ())

    @property
    def ndim(self) -> int:
        return len(self.names)

    def log_prob(self, u) -> np.ndarray:
        """Log prior density of the sampling coordinates ``u = (sqrt(alpha), log gains[, delta])`` ``(n, ndim)``.

        A density in ``u`` (the Jacobian ``2 sqrt(alpha)`` of the square root
        included), normalised (the truncated half-normal up to its lost tail
        mass); ``-inf`` outside the support (which excludes alpha = 0, a set
        of measure zero).
        """
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if u.shape[1] != self.ndim:
            raise InputError(f"u: expected {self.ndim} columns {self.names}, got shape {u.shape}")
        finite = np.all(np.isfinite(u), axis=1)
        uf = np.where(finite[:, None], u, 1.0)
        root, lg = uf[:, 0], uf[:, 1:4]
        alpha = root * root
        inside = finite & (root > 0) & (alpha <= self.upper) & np.all(np.abs(lg) <= LOG_GAIN_LIMIT, axis=1)
        jacobian = np.log(2.0 * np.where(root > 0, root, 1.0))
        if self.alpha == "uniform":
            lp = jacobian - math.log(self.upper)
        else:
            lp = jacobian + _half_normal_logpdf(alpha, self.alpha_scale)
        sd = self.log_gain_sd
        lp = lp + np.sum(-0.5 * (lg / sd) ** 2 - math.log(sd) - 0.5 * math.log(2 * math.pi), axis=1)
        if self.discrepancy_scale is not None:
            delta = uf[:, 4]
            inside &= delta >= 0
            lp = lp + _half_normal_logpdf(delta, self.discrepancy_scale)
        return np.where(inside, lp, -np.inf)

    def quantile(self, q) -> np.ndarray:
        """Prior quantiles of the reported parameters ``(alpha, gains[, discrepancy])``, ``(len(q), ndim)``.

        Exact (the marginals are independent): alpha uniform or truncated
        half-normal, each gain log-normal, the discrepancy half-normal.
        """
        from scipy import stats

        q = np.atleast_1d(np.asarray(q, dtype=float))
        if np.any(~np.isfinite(q)) or np.any((q < 0) | (q > 1)):
            raise InputError(f"q: expected probabilities in [0, 1], got {q.tolist()}")
        if self.alpha == "uniform":
            alpha = q * self.upper
        else:
            alpha = stats.halfnorm.ppf(q * stats.halfnorm.cdf(self.upper / self.alpha_scale)) * self.alpha_scale
        gain = np.exp(stats.norm.ppf(q) * self.log_gain_sd)
        cols = [alpha] + [gain] * 3
        if self.discrepancy_scale is not None:
            cols.append(stats.halfnorm.ppf(q) * self.discrepancy_scale)
        return np.stack(cols, axis=1)

    def sample(self, n: int, *, rng=None) -> np.ndarray:
        """``n`` draws of ``u = (sqrt(alpha), log gains[, delta])``, ``(n, ndim)``."""
        gen = as_generator(rng)
        if self.alpha == "uniform":
            alpha = gen.uniform(0.0, self.upper, n)
        else:
            alpha = np.abs(gen.standard_normal(n)) * self.alpha_scale
            bad = alpha > self.upper
            while np.any(bad):  # truncation: redraw the (rare) excess
                alpha[bad] = np.abs(gen.standard_normal(int(bad.sum()))) * self.alpha_scale
                bad = alpha > self.upper
        cols = [np.sqrt(alpha)[:, None], np.clip(gen.normal(0.0, self.log_gain_sd, (n, 3)), -LOG_GAIN_LIMIT, LOG_GAIN_LIMIT)]
        if self.discrepancy_scale is not None:
            cols.append(np.abs(gen.standard_normal((n, 1))) * self.discrepancy_scale)
        return np.concatenate(cols, axis=1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"alpha_max": self.upper if self.alpha == "halfnormal" else None}


def _half_normal_logpdf(x: np.ndarray, scale: float) -> np.ndarray:
    return math.log(2.0) - 0.5 * math.log(2 * math.pi) - math.log(scale) - 0.5 * (x / scale) ** 2


def to_theta(u) -> np.ndarray:
    """Sampling coordinates -> reported ones: ``(sqrt(alpha), log gains[, delta])`` -> ``(alpha, gains[, delta])``."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    out = u.copy()
    out[:, 0] = u[:, 0] ** 2
    out[:, 1:4] = np.exp(u[:, 1:4])
    return out


def to_u(theta) -> np.ndarray:
    """Inverse of :func:`to_theta`; alpha must be >= 0 and the gains positive."""
    th = np.atleast_2d(np.asarray(theta, dtype=float))
    if np.any(th[:, 1:4] <= 0) or np.any(th[:, 0] < 0):
        raise InputError(f"theta: expected alpha >= 0 and positive gains, got {th.tolist()}")
    out = th.copy()
    out[:, 0] = np.sqrt(th[:, 0])
    out[:, 1:4] = np.log(th[:, 1:4])
    return out


# ---------------------------------------------------------------------------
# synthetic likelihood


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


# ---------------------------------------------------------------------------
# one emotion


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionPosterior:
    """The emcee run of one emotion.

    Attributes
    ----------
    names : tuple of str
        Parameter names (:data:`PARAMETERS`, plus ``"discrepancy"`` when sampled).
    samples : ndarray (n_walkers, n_draws, ndim)
        After burn-in and thinning, in the reported coordinates (gains, not log gains).
    log_prob : ndarray (n_walkers, n_draws)
        Log posterior (nats) at the samples, in the sampling coordinates.
    accepted : ndarray of bool (n_walkers, n_draws)
        Whether the move that produced each sample was accepted.
    predictive : ndarray (n_walkers, n_draws, 8)
        Posterior predictive statistics: at each sample one replicate, chosen
        at random among the R common-random-number replicates, times
        ``exp(delta eps)`` with the discrepancy.
    observed : ndarray (8,)
    autocorr_time : ndarray (ndim,)
        Integrated autocorrelation time per parameter, in steps (emcee).
    acceptance_fraction : ndarray (n_walkers,)
        Over the kept steps (before thinning).
    n_steps, n_burn, thin : int
    seconds : float
        Wall time of the whole run (setup, start, sampling, predictive).
    seconds_per_likelihood : float
        Mean wall time of the log posterior per parameter vector.
    """

    names: tuple
    samples: np.ndarray
    log_prob: np.ndarray
    accepted: np.ndarray
    predictive: np.ndarray
    observed: np.ndarray
    autocorr_time: np.ndarray
    acceptance_fraction: np.ndarray
    n_steps: int
    n_burn: int
    thin: int
    seconds: float
    seconds_per_likelihood: float


def _count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_run(n_walkers, n_steps, n_burn, thin, ndim: int) -> tuple[int, int, int, int]:
    n_walkers = _count(n_walkers, "n_walkers", 2 * ndim)
    n_steps = _count(n_steps, "n_steps", 2)
    n_burn = n_steps // 4 if n_burn is None else _count(n_burn, "n_burn", 0)
    if n_burn >= n_steps:
        raise InputError(f"n_burn: expected fewer burn-in steps than n_steps={n_steps}, got {n_burn}")
    thin = _count(thin, "thin", 1)
    if (n_steps - n_burn) // thin < 2:
        raise InputError(f"thin: {thin} leaves fewer than 2 draws of the {n_steps - n_burn} kept steps")
    return n_walkers, n_steps, n_burn, thin


def _bounds(prior: Prior) -> tuple[np.ndarray, np.ndarray]:
    lower = [0.0] + [-LOG_GAIN_LIMIT] * 3 + ([0.0] if prior.ndim > 4 else [])
    upper = [math.sqrt(prior.upper)] + [LOG_GAIN_LIMIT] * 3 + ([np.inf] if prior.ndim > 4 else [])
    return np.asarray(lower), np.asarray(upper)


def _start(logpost: LogPosterior, prior: Prior, n_walkers: int, gen: np.random.Generator, *, n_prior: int) -> np.ndarray:
    """Initial walkers ``(n_walkers, ndim)`` in ``u``: best prior draw -> Nelder-Mead -> Laplace cloud."""
    from scipy.optimize import minimize

    cand = prior.sample(n_prior, rng=gen)
    lp = logpost(cand)
    if not np.any(np.isfinite(lp)):
        raise InputError(
            f"calibration: the log posterior is -inf at all {n_prior} prior draws; the observed statistics "
            "cannot be reached by the simulator (check the corpus and the model)"
        )
    best = cand[int(np.argmax(lp))]
    lower, upper = _bounds(prior)

    def neg(x):
        return -float(logpost(x[None])[0])

    res = minimize(
        neg, best, method="Nelder-Mead", bounds=list(zip(lower, upper)),
        options={"xatol": 1e-7, "fatol": 1e-7, "maxiter": 4000, "maxfev": 400 if logpost.exact else 8000},
    )
    mode = res.x if np.isfinite(res.fun) and res.fun <= -lp.max() else best
    scale = np.r_[0.01 * math.sqrt(prior.upper), [0.01] * 3, [0.01 * prior.discrepancy_scale] if prior.ndim > 4 else []]
    cov = None
    for _ in range(2):  # second pass: steps from the first pass's posterior sd
        hess = _hessian(logpost, np.clip(mode, lower + 2 * scale, upper - 2 * scale), scale)
        try:
            cov_try = np.linalg.inv(-hess)
            np.linalg.cholesky(cov_try)
        except (np.linalg.LinAlgError, TypeError):
            break
        cov = cov_try
        scale = np.minimum(np.sqrt(np.diag(cov)), 0.25 * (upper - lower))
    if cov is None:  # not locally concave at the mode: a small ball
        cov = np.diag((0.1 * scale) ** 2)
    walkers = np.empty((n_walkers, prior.ndim))
    filled = 0
    for _ in range(60):
        prop = gen.multivariate_normal(mode, cov, size=2 * n_walkers, method="cholesky")
        keep = prop[np.isfinite(logpost(prop))]
        take = min(keep.shape[0], n_walkers - filled)
        walkers[filled : filled + take] = keep[:take]
        filled += take
        if filled == n_walkers:
            return walkers
        cov = cov / 4.0
    raise InputError("calibration: could not place the walkers where the posterior is finite")


def _hessian(logpost: LogPosterior, x: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """Central finite-difference Hessian of the log posterior at ``x`` (one batched call); None if not finite."""
    d = x.size
    eye = np.diag(h)
    pts = [x]
    for i in range(d):
        pts += [x + eye[i], x - eye[i]]
    pairs = [(i, j) for i in range(d) for j in range(i + 1, d)]
    for i, j in pairs:
        pts += [x + eye[i] + eye[j], x + eye[i] - eye[j], x - eye[i] + eye[j], x - eye[i] - eye[j]]
    f = logpost(np.asarray(pts))
    if not np.all(np.isfinite(f)):
        return None
    hess = np.empty((d, d))
    for i in range(d):
        hess[i, i] = (f[1 + 2 * i] - 2 * f[0] + f[2 + 2 * i]) / h[i] ** 2
    base = 1 + 2 * d
    for k, (i, j) in enumerate(pairs):
        pp, pm, mp, mm = f[base + 4 * k : base + 4 * k + 4]
        hess[i, j] = hess[j, i] = (pp - pm - mp + mm) / (4 * h[i] * h[j])
    return hess


@contextlib.contextmanager
def _quiet_emcee():
    """Silence emcee's "chain is too short" log record and its 0/0 on a walker that never moved
    (tau is then NaN); the diagnostics become CalibrationWarnings instead."""
    logger = logging.getLogger("emcee.autocorr")
    reject = logging.Filter("not.emcee")  # passes only records of loggers named not.emcee*: none here
    logger.addFilter(reject)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning, module="emcee")
            yield
    finally:
        logger.removeFilter(reject)


class _StudentProposal:
    """Independence proposal for emcee's ``MHMove``: a multivariate t with ``df`` degrees of freedom.

    Fitted to the burn-in draws and then fixed, so the kept chain uses one
    fixed (valid) kernel. Heavier tails than the posterior keep the
    importance ratio bounded.
    """

    def __init__(self, mean: np.ndarray, scale: np.ndarray, df: float = 5.0):
        self.mean = mean
        self.chol = np.linalg.cholesky(scale)
        self.df = float(df)

    def _log_density(self, x: np.ndarray) -> np.ndarray:  # up to a constant
        z = np.linalg.solve(self.chol, (x - self.mean).T)
        return -0.5 * (self.df + x.shape[1]) * np.log1p(np.sum(z * z, axis=0) / self.df)

    def __call__(self, coords: np.ndarray, random) -> tuple[np.ndarray, np.ndarray]:
        n, d = coords.shape
        w = np.sqrt(self.df / random.chisquare(self.df, size=n))
        new = self.mean + (random.standard_normal((n, d)) @ self.chol.T) * w[:, None]
        return new, self._log_density(coords) - self._log_density(new)


def _moves(pilot: np.ndarray | None = None):
    """Differential evolution (emcee's suggested mix); with burn-in draws, half the moves are
    independence proposals from a t fitted to them (autocorrelation times fall several fold)."""
    import emcee

    de = [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]
    if pilot is None or pilot.shape[0] < 10 * pilot.shape[1]:
        return de
    cov = np.cov(pilot, rowvar=False)
    try:
        proposal = _StudentProposal(pilot.mean(axis=0), cov)
    except np.linalg.LinAlgError:  # degenerate burn-in (walkers collapsed): no independence move
        return de
    return [(m, 0.5 * w) for m, w in de] + [(emcee.moves.MHMove(proposal), 0.5)]


def sample_posterior(
    simulator: StatisticsSimulator,
    observed,
    *,
    prior: Prior | None = None,
    n_walkers: int = 32,
    n_steps: int = 2000,
    n_burn: int | None = None,
    thin: int = 1,
    exact: bool = False,
    rng=None,
    progress: bool = False,
    label: str = "",
) -> EmotionPosterior:
    """Run emcee on the synthetic-likelihood posterior of one simulator.

    Parameters
    ----------
    simulator : StatisticsSimulator
        With at least :data:`~bayeshead.bayes.simulator.MIN_REPLICATES` replicates.
    observed : array_like (8,)
        Observed statistics (:data:`~bayeshead.bayes.simulator.STATISTICS`), positive.
    prior : Prior, optional
        Default :class:`Prior`.
    n_walkers, n_steps : int
        Ensemble size (at least twice the number of parameters) and steps per walker.
    n_burn : int, optional
        Steps discarded as burn-in (default ``n_steps // 4``).
    thin : int, default 1
        Keep every ``thin``-th step after burn-in.
    exact : bool, default False
        Evaluate the exact pipeline instead of the surrogate (slow).
    rng : Generator, int, SeedSequence or None
        Start, emcee's moves (through a seeded ``RandomState``), predictive.
    progress : bool
        emcee's tqdm progress bar.
    label : str
        Progress bar description.

    Returns
    -------
    EmotionPosterior
    """
    t0 = time.perf_counter()
    prior = _check_prior(prior)
    n_walkers, n_steps, n_burn, thin = _check_run(n_walkers, n_steps, n_burn, thin, prior.ndim)
    if simulator.n_replicates < MIN_REPLICATES:
        raise InputError(
            f"n_replicates: got {simulator.n_replicates}; the synthetic likelihood of {len(STATISTICS)} statistics "
            f"needs at least {MIN_REPLICATES} replicates (a non-singular covariance with an unbiased inverse: R >= d + 3)"
        )
    if not exact and prior.upper > simulator.alpha_max * (1 + 1e-12):
        raise InputError(f"prior: alpha reaches {prior.upper}, beyond the simulator's domain [0, {simulator.alpha_max}]")
    gen = as_generator(rng)
    logpost = LogPosterior(simulator, observed, prior, exact=exact)
    with single_thread_blas():
        return _sample(simulator, logpost, prior, n_walkers, n_steps, n_burn, thin, exact, gen, progress, label, t0)


def _sample(simulator, logpost, prior, n_walkers, n_steps, n_burn, thin, exact, gen, progress, label, t0) -> EmotionPosterior:
    import emcee

    p0 = _start(logpost, prior, n_walkers, gen, n_prior=max(8 * n_walkers, 64 if exact else 1024))
    # emcee draws from its own RandomState; seed it from our stream through the initial State
    # (the sampler's constructor only reads numpy's global state, and sample() replaces it by this one)
    state = emcee.State(p0, random_state=np.random.RandomState(int(gen.integers(2**32))).get_state())
    bar = {"desc": label} if label else None
    pilot = None
    if n_burn > 0:  # burn-in with differential evolution; its second half fits the independence proposal
        burn = emcee.EnsembleSampler(n_walkers, prior.ndim, logpost, vectorize=True, moves=_moves())
        state = burn.run_mcmc(state, n_burn, progress=progress, progress_kwargs={"desc": f"{label} burn-in".strip()})
        pilot = burn.get_chain()[n_burn // 2 :].reshape(-1, prior.ndim)
        state.random_state = burn.random_state
    start = state.coords.copy()
    sampler = emcee.EnsembleSampler(n_walkers, prior.ndim, logpost, vectorize=True, moves=_moves(pilot))
    sampler.run_mcmc(state, n_steps - n_burn, progress=progress, progress_kwargs=bar)

    chain = sampler.get_chain()  # (n_steps - n_burn, n_walkers, ndim) in u
    moved = np.any(np.diff(np.concatenate([start[None], chain]), axis=0) != 0, axis=-1)
    keep = slice(None, None, thin)
    u = np.swapaxes(chain[keep], 0, 1)
    samples = to_theta(u.reshape(-1, prior.ndim)).reshape(u.shape)
    with _quiet_emcee():
        tau = np.asarray(sampler.get_autocorr_time(quiet=True), dtype=float)
    flat = samples.reshape(-1, prior.ndim)
    idx = gen.integers(simulator.n_replicates, size=flat.shape[0])
    pred = simulator.simulate(flat[:, :4], exact=exact, replicates=idx)
    if prior.ndim > 4:
        pred = pred * np.exp(flat[:, 4:5] * gen.standard_normal(pred.shape))
    return EmotionPosterior(
        names=prior.names,
        samples=samples,
        log_prob=np.swapaxes(sampler.get_log_prob()[keep], 0, 1),
        accepted=np.swapaxes(moved[keep], 0, 1),
        predictive=pred.reshape(samples.shape[:2] + (len(STATISTICS),)),
        observed=np.exp(logpost.log_observed),
        autocorr_time=tau,
        acceptance_fraction=np.asarray(sampler.acceptance_fraction, dtype=float),
        n_steps=n_steps,
        n_burn=n_burn,
        thin=thin,
        seconds=time.perf_counter() - t0,
        seconds_per_likelihood=logpost.seconds / max(logpost.n_evaluated, 1),
    )


def _check_prior(prior) -> Prior:
    if prior is None:
        return Prior()
    if not isinstance(prior, Prior):
        raise InputError(f"prior: expected a bayeshead.bayes.calibration.Prior, got {type(prior).__name__}")
    return prior


# ---------------------------------------------------------------------------
# all emotions


@dataclasses.dataclass(frozen=True)
class _Task:
    """Everything a worker needs for one emotion (picklable, no model)."""

    emotion: str
    paths: tuple
    observed: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    prior: Prior
    n_replicates: int
    n_walkers: int
    n_steps: int
    n_burn: int | None
    thin: int
    exact: bool
    progress: bool
    seed: np.random.SeedSequence


def _run_task(task: _Task) -> EmotionPosterior:
    gen = np.random.default_rng(task.seed)
    t0 = time.perf_counter()
    sim = build_simulator(
        task.paths, task.means, task.covariances, n_replicates=task.n_replicates, rng=gen,
        alpha_max=task.prior.upper, surrogate=not task.exact,
    )
    post = sample_posterior(
        sim, task.observed, prior=task.prior, n_walkers=task.n_walkers, n_steps=task.n_steps, n_burn=task.n_burn,
        thin=task.thin, exact=task.exact, rng=gen, progress=task.progress, label=task.emotion,
    )
    return dataclasses.replace(post, seconds=time.perf_counter() - t0)


def calibrate(
    model,
    corpus,
    *,
    emotions=None,
    n_walkers: int = 32,
    n_steps: int = 2000,
    n_burn: int | None = None,
    thin: int = 1,
    n_replicates: int = 20,
    prior: Prior | None = None,
    exact: bool = False,
    rng=None,
    progress: bool = False,
    pool=None,
    n_jobs: int | None = None,
) -> "Calibration":
    """Calibrate ``(alpha, gains)`` per emotion against the corpus statistics of its training sentences.

    Parameters
    ----------
    model : HeadMotionSynthesizer
        Fitted. Its training sentences of each emotion are decoded once (MAP paths).
    corpus : Corpus
        Holds the training utterances (ids in ``model.train_ids_``).
    emotions : str or sequence of str, optional
        Default all the model's emotions.
    n_walkers, n_steps, n_burn, thin : int
        See :func:`sample_posterior` (burn-in default ``n_steps // 4``).
    n_replicates : int, default 20
        Replicates per synthetic likelihood, at least
        :data:`~bayeshead.bayes.simulator.MIN_REPLICATES`.
    prior : Prior, optional
        Default :class:`Prior` (with the discrepancy).
    exact : bool, default False
        The exact pipeline in every likelihood (about 1000 times slower; validation).
    rng : Generator, int, SeedSequence or None
    progress : bool
        tqdm progress bar per emotion.
    pool : object with ``map``, optional
        Runs the emotions (not the walkers: with ``vectorize=True`` emcee
        does not use a pool). Excludes ``n_jobs``.
    n_jobs : int, optional
        Emotions in parallel with joblib. Results do not depend on it.

    Returns
    -------
    Calibration

    Raises
    ------
    InputError
        Too few replicates or training sentences (the minimum is named),
        an unknown emotion, bad settings.

    Warns
    -----
    CalibrationWarning
        When a kept chain is shorter than 50 autocorrelation times, or an
        R-hat > 1.01, or a bulk or tail ESS < 400.
    """
    t0 = time.perf_counter()
    prior = _check_prior(prior)
    n_rep = _count(n_replicates, "n_replicates", 1)
    if n_rep < MIN_REPLICATES:
        raise InputError(
            f"n_replicates: got {n_rep}; the synthetic likelihood of {len(STATISTICS)} statistics needs at least "
            f"{MIN_REPLICATES} replicates (a non-singular covariance with an unbiased inverse: R >= d + 3)"
        )
    _check_run(n_walkers, n_steps, n_burn, thin, prior.ndim)
    n_jobs = check_n_jobs(n_jobs)
    if pool is not None and n_jobs is not None:
        raise InputError("pool, n_jobs: pass one of them, not both")
    if pool is not None and not callable(getattr(pool, "map", None)):
        raise InputError(f"pool: expected an object with a map method, got {type(pool).__name__}")
    if emotions is None:
        names = list(model.emotions_)
    else:
        names = [model._emotion(e) for e in ([emotions] if isinstance(emotions, str) else list(emotions))]
    if not names or len(set(names)) != len(names):
        raise InputError(f"emotions: expected distinct emotions of the model, got {names}")
    names = [e for e in EMOTIONS if e in names]
    seeds = np.random.SeedSequence(int(as_generator(rng).integers(2**63))).spawn(len(EMOTIONS))
    tasks = []
    for e in names:
        sents = emotion_sentences(model, corpus, e)
        tasks.append(_Task(
            emotion=e, paths=sents.paths, observed=sents.observed_statistics(), means=np.asarray(model.means_),
            covariances=np.asarray(model.covariances_), prior=prior, n_replicates=n_rep, n_walkers=n_walkers,
            n_steps=n_steps, n_burn=n_burn, thin=thin, exact=bool(exact), progress=bool(progress),
            seed=seeds[EMOTIONS.index(e)],
        ))
    if pool is not None:
        posts = list(pool.map(_run_task, tasks))
    elif n_jobs is not None and n_jobs != 1 and len(tasks) > 1:
        from joblib import Parallel, delayed

        posts = Parallel(n_jobs=n_jobs)(delayed(_run_task)(t) for t in tasks)
    else:
        posts = [_run_task(t) for t in tasks]
    return Calibration.from_posteriors(
        dict(zip(names, posts)), prior=prior, n_replicates=n_rep, exact=bool(exact), seconds=time.perf_counter() - t0
    )


# ---------------------------------------------------------------------------
# result


@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """Posterior of ``theta_e`` per emotion, as an arviz InferenceData with diagnostics.

    Attributes
    ----------
    idata : arviz.InferenceData
        ``posterior``: ``alpha``, ``gain_pitch``, ``gain_yaw``, ``gain_roll``
        (and ``discrepancy`` when sampled) with dims ``(chain, draw,
        emotion)`` (chain = emcee walker, after burn-in and thinning);
        ``sample_stats``: ``lp`` (log posterior in the sampling
        coordinates), ``accepted`` ``(chain, draw, emotion)``,
        ``acceptance_fraction`` ``(chain, emotion)``, ``autocorr_time``
        ``(emotion, parameter)`` (steps);
        ``posterior_predictive`` and ``observed_data``: ``statistics`` over
        the ``statistic`` coordinate (:data:`STATISTICS`).
    emotions : tuple of str
    warnings : tuple of str
        Diagnostics that failed (see :func:`calibrate`).
    seconds : float
        Total wall time.
    seconds_per_likelihood : float
        Mean wall time of the log posterior per parameter vector.
    """

    idata: object
    emotions: tuple
    warnings: tuple
    seconds: float
    seconds_per_likelihood: float

    @classmethod
    def from_posteriors(cls, posts: dict, *, prior: Prior, n_replicates: int, exact: bool, seconds: float, warn: bool = True) -> "Calibration":
        """Assemble the InferenceData from per-emotion runs (same walkers and draws), check diagnostics."""
        import arviz as az
        import xarray as xr

        names = tuple(posts)
        shapes = {p.samples.shape for p in posts.values()}
        if len(shapes) != 1 or {p.names for p in posts.values()} != {prior.names}:
            raise InputError(f"posteriors: every emotion needs the same (walkers, draws, parameters), got {sorted(shapes)}")
        params = prior.names

        def stack(field):  # one array per emotion, emotion last
            return np.stack([field(posts[e]) for e in names], axis=-1)

        dims = ("chain", "draw", "emotion")
        posterior = xr.Dataset({p: (dims, stack(lambda r, i=i: r.samples[..., i])) for i, p in enumerate(params)})
        posterior = posterior.assign_coords(emotion=list(names))
        first = posts[names[0]]
        sample_stats = xr.Dataset(
            {
                "lp": (dims, stack(lambda r: r.log_prob)),
                "accepted": (dims, stack(lambda r: r.accepted.astype(np.int8))),
                "acceptance_fraction": (("chain", "emotion"), stack(lambda r: r.acceptance_fraction)),
                "autocorr_time": (("emotion", "parameter"), np.stack([posts[e].autocorr_time for e in names])),
            },
            coords={"emotion": list(names), "parameter": list(params)},
        )
        pred = xr.Dataset(
            {"statistics": (dims[:2] + ("emotion", "statistic"), np.stack([posts[e].predictive for e in names], axis=2))},
            coords={"emotion": list(names), "statistic": list(STATISTICS)},
        )
        obs = xr.Dataset(
            {"statistics": (("emotion", "statistic"), np.stack([posts[e].observed for e in names]))},
            coords={"emotion": list(names), "statistic": list(STATISTICS)},
        )
        spl = float(np.mean([posts[e].seconds_per_likelihood for e in names]))
        attrs = {
            "bayeshead_file": FILE_KIND,
            "format_version": FORMAT_VERSION,
            "prior": json.dumps(prior.to_dict()),
            "n_replicates": int(n_replicates),
            "n_steps": int(first.n_steps),
            "n_burn": int(first.n_burn),
            "thin": int(first.thin),
            "exact": int(exact),
            "seconds": float(seconds),
            "seconds_per_likelihood": spl,
        }
        posterior.attrs.update(attrs)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="arviz")
            idata = az.InferenceData(posterior=posterior, sample_stats=sample_stats, posterior_predictive=pred, observed_data=obs)
        cal = cls(idata=idata, emotions=names, warnings=(), seconds=float(seconds), seconds_per_likelihood=spl)
        msgs = tuple(cal._diagnose())
        idata.posterior.attrs["warnings"] = json.dumps(list(msgs))
        cal = dataclasses.replace(cal, warnings=msgs)
        if msgs and warn:
            warnings.warn(CalibrationWarning("calibration: " + "; ".join(msgs)), stacklevel=3)
        return cal

    # ------------------------------------------------------------ diagnostics
    @property
    def n_steps(self) -> int:
        return int(self.idata.posterior.attrs["n_steps"])

    @property
    def n_burn(self) -> int:
        return int(self.idata.posterior.attrs["n_burn"])

    @property
    def parameters(self) -> tuple:
        """Names of the posterior variables: :data:`PARAMETERS`, plus ``"discrepancy"`` when it was sampled."""
        return tuple(p for p in PARAMETERS + (DISCREPANCY,) if p in self.idata.posterior)

    @property
    def prior(self) -> Prior:
        return Prior(**json.loads(self.idata.posterior.attrs["prior"]))

    def autocorr_time(self, emotion) -> np.ndarray:
        """Integrated autocorrelation time per parameter (steps), ``(n_parameters,)``."""
        return np.asarray(self.idata.sample_stats["autocorr_time"].sel(emotion=self._name(emotion)).values, dtype=float)

    def acceptance_fraction(self, emotion) -> float:
        """Mean acceptance fraction over the walkers (kept steps, before thinning)."""
        return float(self.idata.sample_stats["acceptance_fraction"].sel(emotion=self._name(emotion)).mean())

    def _name(self, emotion) -> str:
        from bayeshead.data.emotions import normalize_emotion

        e = normalize_emotion(emotion, where="emotion")
        if e not in self.emotions:
            raise InputError(f"emotion: no calibration for {e!r}; calibrated: {', '.join(self.emotions)}")
        return e

    def summary(self) -> dict:
        """Per emotion, per parameter: mean, q05, q95, r_hat, ess_bulk, ess_tail, autocorr_time.

        R-hat and ESS are arviz's (rank-normalised split R-hat, bulk and tail
        ESS) with the walkers as chains.
        """
        import arviz as az

        post = self.idata.posterior[list(self.parameters)]
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning)  # arviz on constant chains
            rhat = az.rhat(post)
            bulk = az.ess(post, method="bulk")
            tail = az.ess(post, method="tail")
        out = {}
        for e in self.emotions:
            tau = self.autocorr_time(e)
            row = {}
            for i, p in enumerate(self.parameters):
                x = np.asarray(post[p].sel(emotion=e).values).ravel()
                row[p] = {
                    "mean": float(x.mean()),
                    "q05": float(np.quantile(x, 0.05)),
                    "q95": float(np.quantile(x, 0.95)),
                    "r_hat": float(rhat[p].sel(emotion=e)),
                    "ess_bulk": float(bulk[p].sel(emotion=e)),
                    "ess_tail": float(tail[p].sel(emotion=e)),
                    "autocorr_time": float(tau[i]),
                }
            out[e] = row
        return out

    def _diagnose(self):
        kept = self.n_steps - self.n_burn
        for e, row in self.summary().items():
            tau = max(r["autocorr_time"] for r in row.values())
            if not np.isfinite(tau) or kept < TAU_FACTOR * tau:
                yield f"{e}: kept chain of {kept} steps is shorter than {TAU_FACTOR} autocorrelation times ({TAU_FACTOR} x {tau:.1f})"
            for p, r in row.items():
                if not r["r_hat"] <= RHAT_MAX:
                    yield f"{e}: R-hat of {p} is {r['r_hat']:.4f} > {RHAT_MAX}"
                if not min(r["ess_bulk"], r["ess_tail"]) >= ESS_MIN:
                    yield f"{e}: ESS of {p} is {min(r['ess_bulk'], r['ess_tail']):.0f} < {ESS_MIN} (bulk {r['ess_bulk']:.0f}, tail {r['ess_tail']:.0f})"

    def draws(self, emotion) -> np.ndarray:
        """Flattened posterior draws ``(n_walkers * n_draws, 4)``: alpha, gain_pitch, gain_yaw, gain_roll."""
        e = self._name(emotion)
        post = self.idata.posterior
        return np.stack([np.asarray(post[p].sel(emotion=e).values).ravel() for p in PARAMETERS], axis=1)

    def to_json_dict(self) -> dict:
        """The summary as plain JSON types: ``emotions.<e>.<param>.{mean, q05, q95, r_hat, ess_bulk, ess_tail,
        autocorr_time}``, plus ``seconds``, ``seconds_per_likelihood``, the run settings and ``warnings``."""
        return {
            "emotions": self.summary(),
            "seconds": float(self.seconds),
            "seconds_per_likelihood": float(self.seconds_per_likelihood),
            "n_walkers": int(self.idata.posterior.sizes["chain"]),
            "n_steps": self.n_steps,
            "n_burn": self.n_burn,
            "warnings": list(self.warnings),
        }

    def format(self) -> str:
        """A table of posterior means, 90 % intervals and diagnostics."""
        lines = [f"{'emotion':<10} {'parameter':<11} {'mean':>7} {'q05':>7} {'q95':>7} {'r_hat':>6} {'ess_bulk':>8} {'ess_tail':>8} {'tau':>6}"]
        for e, row in self.summary().items():
            for p, r in row.items():
                lines.append(
                    f"{e:<10} {p:<11} {r['mean']:>7.3f} {r['q05']:>7.3f} {r['q95']:>7.3f} {r['r_hat']:>6.3f} "
                    f"{r['ess_bulk']:>8.0f} {r['ess_tail']:>8.0f} {r['autocorr_time']:>6.1f}"
                )
            lines.append(f"{e:<10} acceptance fraction {self.acceptance_fraction(e):.3f}")
        lines.append(f"{self.seconds:.1f} s in total, {self.seconds_per_likelihood * 1e6:.1f} us per likelihood evaluation")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    # ---------------------------------------------------------------- files
    def to_netcdf(self, path, *, model_id: str) -> Path:
        """Write the InferenceData to a netCDF file (atomically), tagged with ``model_id``."""
        from bayeshead._io import atomic_path

        if not isinstance(model_id, str) or not model_id:
            raise InputError(f"model_id: expected the id of the model this posterior belongs to, got {model_id!r}")
        import arviz as az

        path = Path(path)
        groups = {g: self.idata[g] for g in self.idata.groups()}
        groups["posterior"] = groups["posterior"].assign_attrs(model_id=model_id)  # a copy: self stays as it was
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="arviz")
            tagged = az.InferenceData(**groups)
        with atomic_path(path, suffix=".nc") as tmp:
            tagged.to_netcdf(str(tmp), engine="h5netcdf")
        return path


def load_calibration(path, *, model_id: str | None = None) -> Calibration:
    """Read a calibration written by :meth:`Calibration.to_netcdf`.

    Parameters
    ----------
    path : path-like
    model_id : str, optional
        The id of the model it must belong to.

    Raises
    ------
    FileFormatError
        Missing or unreadable file, not a bayeshead calibration, another
        format version, or a posterior of another model.
    """
    import arviz as az

    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such calibration file")
    try:
        with az.rc_context({"data.load": "eager"}), warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="arviz")
            idata = az.from_netcdf(str(path), engine="h5netcdf")
        attrs = dict(idata.posterior.attrs) if "posterior" in idata.groups() else {}
    except Exception as exc:  # h5py/h5netcdf/arviz raise OSError, KeyError, AttributeError, ...
        raise FileFormatError(f"{path}: not a readable calibration file ({type(exc).__name__}: {exc})") from None
    if attrs.get("bayeshead_file") != FILE_KIND:
        raise FileFormatError(f"{path}: not a bayeshead calibration file (bayeshead_file={attrs.get('bayeshead_file')!r})")
    if int(attrs.get("format_version", -1)) != FORMAT_VERSION:
        raise FileFormatError(f"{path}: calibration format version {attrs.get('format_version')!r}; this bayeshead reads {FORMAT_VERSION}")
    stored = attrs.get("model_id")
    if model_id is not None and stored != model_id:
        raise FileFormatError(f"{path}: calibration posterior belongs to another model (file: {stored!r}, model: {model_id!r})")
    try:
        emotions = tuple(str(e) for e in idata.posterior["emotion"].values.tolist())
        missing = [p for p in PARAMETERS if p not in idata.posterior]
        if missing:
            raise KeyError(f"posterior variables {missing}")
        msgs = tuple(json.loads(attrs.get("warnings", "[]")))
        cal = Calibration(
            idata=idata, emotions=emotions, warnings=msgs, seconds=float(attrs["seconds"]),
            seconds_per_likelihood=float(attrs["seconds_per_likelihood"]),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise FileFormatError(f"{path}: incomplete calibration file ({type(exc).__name__}: {exc})") from None
    return cal
