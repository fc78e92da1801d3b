"""Prior of ``theta_e = (alpha_e, a_e)`` and the discrepancy ``delta`` of the calibration (docs/method/bayes.md).

Parameters and priors
---------------------
Sampled as ``u = (sqrt(alpha), log a_pitch, log a_yaw, log a_roll[,
delta])`` and reported as ``(alpha, gain_pitch, gain_yaw, gain_roll[,
discrepancy])`` (:func:`to_theta`, :func:`to_u`). The square root turns a
posterior piled against alpha = 0 (the shipped corpus) into a smooth bump,
which the moves of :mod:`bayeshead.bayes.mcmc` sample twice as efficiently.
:class:`Prior`: ``alpha ~ Uniform(0, 3)`` by default (its support is the
surrogate's domain), or a half-normal truncated at ``alpha_max``;
``log a_d ~ Normal(0, 0.5)`` independently (a gain of 1 at the prior median;
a factor 2.7 is two prior sd); ``delta ~ HalfNormal(0.2)`` (the model
discrepancy, see :mod:`bayeshead.bayes.likelihood`).

The calibration itself is :mod:`bayeshead.bayes.calibration`, which
re-exports these names.
"""
from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.bayes.simulator import PARAMETERS

__all__ = ["DISCREPANCY", "LOG_GAIN_LIMIT", "Prior", "to_theta", "to_u"]

DISCREPANCY = "discrepancy"
"""Name of the model-discrepancy parameter ``delta`` (relative error of the statistics)."""
LOG_GAIN_LIMIT = 30.0
"""``|log a|`` beyond this has zero prior density (60 prior sd), so ``exp`` cannot overflow."""


def _positive(value, name: str, *, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0 < value < np.inf):
        raise InputError(f"{name}: expected a finite positive number, got {value!r}")
    return float(value)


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
        of the statistics (see :mod:`bayeshead.bayes.likelihood`); None: no discrepancy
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


def _check_prior(prior) -> Prior:
    if prior is None:
        return Prior()
    if not isinstance(prior, Prior):
        raise InputError(f"prior: expected a bayeshead.bayes.calibration.Prior, got {type(prior).__name__}")
    return prior
