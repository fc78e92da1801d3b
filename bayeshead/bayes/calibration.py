"""Calibration of ``theta_e = (alpha_e, a_e)`` per emotion by Bayesian synthetic likelihood (docs/method/bayes.md).

For each emotion, the Sec. 4 statistics of its training sentences (motion
coefficient and mean range per angle, velocity magnitude mean and std:
:data:`~bayeshead.bayes.simulator.STATISTICS`) are compared with R
synthesized replicates of the same sentences
(:mod:`bayeshead.bayes.simulator`).

This module runs all emotions and holds the result; the parts are
:mod:`bayeshead.bayes.priors` (the prior and the sampling coordinates),
:mod:`bayeshead.bayes.likelihood` (the synthetic likelihood and the log
posterior) and :mod:`bayeshead.bayes.mcmc` (the emcee run of one emotion).
Their public names are re-exported here.

Parallelism
-----------
With ``vectorize=True`` emcee does not use a pool. ``n_jobs`` (joblib) or
``pool`` (any object with ``map``) run the *emotions* in parallel. Each
emotion's seed is spawned from ``rng`` by its position in
:data:`~bayeshead.data.emotions.EMOTIONS`, so an emotion's result does not
depend on ``n_jobs``, on the pool, or on which other emotions are calibrated.
"""
from __future__ import annotations

import dataclasses
import json
import time
import warnings
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadWarning, FileFormatError, InputError
from bayeshead._parallel import check_n_jobs
from bayeshead._random import as_generator
from bayeshead.bayes.likelihood import LogPosterior, synthetic_log_likelihood  # noqa: F401 (re-exported)
from bayeshead.bayes.mcmc import EmotionPosterior, _check_run, _count, sample_posterior
from bayeshead.bayes.priors import DISCREPANCY, LOG_GAIN_LIMIT, Prior, _check_prior, to_theta, to_u  # noqa: F401 (re-exported)
from bayeshead.bayes.simulator import (  # noqa: F401 (StatisticsSimulator, single_thread_blas: re-exported)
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

ESS_MIN = 400
RHAT_MAX = 1.01
TAU_FACTOR = 50
"""Diagnostic thresholds: bulk and tail ESS, R-hat, kept chain length in autocorrelation times."""


class CalibrationWarning(BayesheadWarning):
    """The calibration chains look unconverged or too short (see ``Calibration.warnings``)."""


# ---------------------------------------------------------------------------
# all emotions


@dataclasses.dataclass(frozen=True)
class _Task:
    """Everything a worker needs for one emotion (picklable, no model)."""

    emotion: str
    paths: tuple
    poses: tuple | None
    step: int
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
    # One BLAS thread for the whole task, the simulator's set-up included: a joblib worker
    # has one, and the serial run must do the same arithmetic to give the same bytes
    # (OpenBLAS may pick another kernel for another thread count).
    with single_thread_blas():
        sim = build_simulator(
            task.paths, task.means, task.covariances, poses=task.poses, step=task.step,
            n_replicates=task.n_replicates, rng=gen, alpha_max=task.prior.upper, surrogate=not task.exact,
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
        Fitted. Its training sentences of each emotion are decoded once (MAP
        paths and the noise-free base poses the model synthesizes, with its
        key-point spacing: :func:`~bayeshead.bayes.simulator.emotion_sentences`).
    corpus : Corpus
        Holds the training utterances (ids in ``model.train_ids_``).
    emotions : str or sequence of str, optional
        Default all the model's emotions.
    n_walkers, n_steps, n_burn, thin : int
        See :func:`~bayeshead.bayes.mcmc.sample_posterior` (burn-in default ``n_steps // 4``).
    n_replicates : int, default 20
        Replicates per synthetic likelihood, at least
        :data:`~bayeshead.bayes.simulator.MIN_REPLICATES`.
    prior : Prior, optional
        Default :class:`~bayeshead.bayes.priors.Prior` (with the discrepancy).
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
            emotion=e, paths=sents.paths, poses=sents.poses, step=sents.step, observed=sents.observed_statistics(),
            means=np.asarray(model.means_),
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
        return _calibrated_name(self.emotions, emotion)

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

    def predictive_check(self) -> dict:
        """Per emotion, per statistic: the corpus' value against the posterior predictive.

        ``{"observed", "predictive_mean", "ratio", "p"}``: ``ratio`` is the
        predictive mean over the observed value (1: matched on average), ``p``
        the posterior predictive p-value ``P(s_rep >= s_obs)`` over the draws
        (near 0 or 1: the model cannot reproduce that statistic at any
        plausible theta).
        """
        pred = self.idata.posterior_predictive["statistics"]
        obs = self.idata.observed_data["statistics"]
        out = {}
        for e in self.emotions:
            rep = np.asarray(pred.sel(emotion=e).values).reshape(-1, pred.sizes["statistic"])
            o = np.asarray(obs.sel(emotion=e).values)
            out[e] = {
                str(name): {
                    "observed": float(o[i]), "predictive_mean": float(rep[:, i].mean()),
                    "ratio": float(rep[:, i].mean() / o[i]), "p": float(np.mean(rep[:, i] >= o[i])),
                }
                for i, name in enumerate(pred["statistic"].values.tolist())
            }
        return out

    def draws(self, emotion) -> np.ndarray:
        """Flattened posterior draws ``(n_walkers * n_draws, 4)``: alpha, gain_pitch, gain_yaw, gain_roll."""
        e = self._name(emotion)
        post = self.idata.posterior
        return np.stack([np.asarray(post[p].sel(emotion=e).values).ravel() for p in PARAMETERS], axis=1)

    def to_json_dict(self) -> dict:
        """The summary as plain JSON types: ``emotions.<e>.<param>.{mean, q05, q95, r_hat, ess_bulk, ess_tail,
        autocorr_time}``, plus ``seconds``, ``seconds_per_likelihood``, the run settings, ``warnings`` and
        ``predictive.<e>.<statistic>`` (:meth:`predictive_check`)."""
        return {
            "emotions": self.summary(),
            "seconds": float(self.seconds),
            "seconds_per_likelihood": float(self.seconds_per_likelihood),
            "n_walkers": int(self.idata.posterior.sizes["chain"]),
            "n_steps": self.n_steps,
            "n_burn": self.n_burn,
            "warnings": list(self.warnings),
            "predictive": self.predictive_check(),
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
        check = self.predictive_check()
        names = list(next(iter(check.values())))
        lines.append("posterior predictive mean / corpus, per statistic:")
        lines.append(f"{'emotion':<10} " + " ".join(f"{n:>13}" for n in names))
        for e, row in check.items():
            lines.append(f"{e:<10} " + " ".join(f"{row[n]['ratio']:>13.2f}" for n in names))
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


def _calibrated_name(emotions: tuple, emotion) -> str:
    from bayeshead.data.emotions import normalize_emotion

    e = normalize_emotion(emotion, where="emotion")
    if e not in emotions:
        raise InputError(f"emotion: no calibration for {e!r}; calibrated: {', '.join(emotions)}")
    return e


def _check_file_attrs(path: Path, attrs: dict, model_id: str | None) -> None:
    """The posterior group's tags: a bayeshead calibration, of this format version and (if given) this model."""
    if attrs.get("bayeshead_file") != FILE_KIND:
        raise FileFormatError(f"{path}: not a bayeshead calibration file (bayeshead_file={attrs.get('bayeshead_file')!r})")
    if int(attrs.get("format_version", -1)) != FORMAT_VERSION:
        raise FileFormatError(f"{path}: calibration format version {attrs.get('format_version')!r}; this bayeshead reads {FORMAT_VERSION}")
    stored = attrs.get("model_id")
    if model_id is not None and stored != model_id:
        raise FileFormatError(f"{path}: calibration posterior belongs to another model (file: {stored!r}, model: {model_id!r})")


@dataclasses.dataclass(frozen=True, eq=False)
class CalibrationDraws:
    """The posterior draws of a stored calibration, read without arviz (:func:`load_calibration_draws`).

    What synthesis, evaluation and the live stream take from a calibration:
    :meth:`draws` equals :meth:`Calibration.draws` of the same file, value
    for value.

    Attributes
    ----------
    emotions : tuple of str
    samples : dict
        Emotion -> ``(n_walkers * n_draws, 4)`` array: alpha, gain_pitch,
        gain_yaw, gain_roll.
    """

    emotions: tuple
    samples: dict

    def draws(self, emotion) -> np.ndarray:
        """Flattened posterior draws ``(n_walkers * n_draws, 4)``: alpha, gain_pitch, gain_yaw, gain_roll."""
        return self.samples[_calibrated_name(self.emotions, emotion)]


def _attr(value):
    """An HDF5 attribute as a plain value: bytes -> str, a one-element array -> its element."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray) and value.size == 1:
        return value.reshape(()).item()
    return value


def load_calibration_draws(path, *, model_id: str | None = None) -> CalibrationDraws:
    """The posterior draws of a calibration file, read with h5py only.

    :func:`load_calibration` reads the whole InferenceData through arviz,
    whose imports (xarray, pandas, matplotlib, ...) take about 230 MB; a
    process that only synthesizes needs the draws. The same checks as
    :func:`load_calibration` apply.

    Parameters
    ----------
    path : path-like
        A file written by :meth:`Calibration.to_netcdf`.
    model_id : str, optional
        The id of the model it must belong to.

    Raises
    ------
    FileFormatError
        Missing or unreadable file, not a bayeshead calibration, another
        format version, a posterior of another model, or a variable whose
        dimensions are not (chain, draw, emotion).
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: no such calibration file")
    try:
        with h5py.File(path, "r") as f:
            post = f["posterior"] if "posterior" in f else None
            attrs = {} if post is None else {k: _attr(v) for k, v in post.attrs.items()}
            _check_file_attrs(path, attrs, model_id)
            emotions = tuple(_attr(e) for e in post["emotion"][()])
            missing = [p for p in PARAMETERS if p not in post]
            if missing:
                raise KeyError(f"posterior variables {missing}")
            columns = []
            for p in PARAMETERS:
                ds = post[p]
                dims = tuple(d[0].name.rsplit("/", 1)[-1] if len(d) else "" for d in ds.dims)
                if dims != ("chain", "draw", "emotion") or ds.shape[2] != len(emotions):
                    raise ValueError(f"{p}: dimensions {dims} of shape {ds.shape}, expected (chain, draw, emotion)")
                columns.append(np.asarray(ds[()], dtype=float))
    except FileFormatError:
        raise
    except (KeyError, ValueError, TypeError) as exc:
        raise FileFormatError(f"{path}: incomplete calibration file ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # h5py raises OSError for a file that is not HDF5, ...
        raise FileFormatError(f"{path}: not a readable calibration file ({type(exc).__name__}: {exc})") from None
    samples = {e: np.stack([c[:, :, j].ravel() for c in columns], axis=1) for j, e in enumerate(emotions)}
    return CalibrationDraws(emotions=emotions, samples=samples)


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
    _check_file_attrs(path, attrs, model_id)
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
