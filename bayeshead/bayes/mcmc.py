"""The emcee run of one emotion's calibration posterior (docs/method/bayes.md).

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

The posterior is :class:`~bayeshead.bayes.likelihood.LogPosterior`; the
calibration of all emotions is :mod:`bayeshead.bayes.calibration`, which
re-exports :func:`sample_posterior` and :class:`EmotionPosterior`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import numbers
import time
import warnings

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.bayes.likelihood import LogPosterior
from bayeshead.bayes.priors import LOG_GAIN_LIMIT, Prior, _check_prior, to_theta
from bayeshead.bayes.simulator import MIN_REPLICATES, STATISTICS, StatisticsSimulator, single_thread_blas

__all__ = ["EmotionPosterior", "sample_posterior"]


@dataclasses.dataclass(frozen=True, eq=False)
class EmotionPosterior:
    """The emcee run of one emotion.

    Attributes
    ----------
    names : tuple of str
        Parameter names (:data:`~bayeshead.bayes.simulator.PARAMETERS`, plus ``"discrepancy"`` when sampled).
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
        Default :class:`~bayeshead.bayes.priors.Prior`.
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
