"""Sampling several takes per sentence (docs/method/bayes.md).

A take is a draw from the posterior predictive of head motion given the
prosody and the emotion. Each source of uncertainty can be switched on or off:

- the cluster path: the MAP path (Viterbi, ``mode="map"``) or a draw from
  P(c | O, Lambda) by forward filtering, backward sampling on the composite
  HMM (``mode="posterior"``); ``temperature`` tempers the emissions, so paths
  are drawn exactly from q(c | O) proportional to P(c) p(O | c)^(1/temperature):
  temperature > 1 lets the prior (bigram and durations) weigh more and gives
  more diverse paths, temperature -> 0 concentrates on the maximum-likelihood
  paths (not the Viterbi path);
- the transition matrix: the model's bigram estimate, or a fresh draw per take
  from its Dirichlet posterior (``transitions=``, a
  :class:`bayeshead.bayes.transitions.TransitionPosterior`);
- theta = (alpha, gains): the model's alpha with unit gains, or a draw per
  take from the emcee calibration posterior (``calibration=``);
- the colored noise: always fresh per take (alpha = 0 removes it).

The base pose of a take follows the model's method: with
``method="regression"`` the MAP take is the MMSE output of
:meth:`HeadMotionSynthesizer.synthesize` and a posterior take is
``E[pose | prosody window, c_t]`` along its sampled path ``c``; with
``method="paper"`` both are the cluster means along the path. The noise is
coloured by the path's cluster covariances in both.

``n_takes=1, mode="map"`` with no posteriors reproduces
:meth:`HeadMotionSynthesizer.synthesize` bit for bit for the same seed.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES
from bayeshead.models.composite import CompositeHMM, upsample_path
from bayeshead.models.pose_regression import upsample_poses
from bayeshead.synthesis._options import _check_alpha
from bayeshead.synthesis.trajectory import apply_amplitude, synthesize_pose_trajectory

MODES = ("map", "posterior")


@dataclasses.dataclass(frozen=True, eq=False)
class Takes:
    """Several takes of head motion for one sentence.

    Attributes
    ----------
    angles : ndarray (n_takes, T, 3)
        Degrees at 120 Hz, (pitch, yaw, roll).
    clusters_60 : ndarray (n_takes, T')
        Cluster path of each take at the prosody rate.
    alpha : ndarray (n_takes,)
    gains : ndarray (n_takes, 3)
        The theta used by each take.
    emotion, mode : str
    temperature : float
    sources : dict
        Which uncertainty sources were sampled (paths, transitions, theta,
        noise, side).
    sides : ndarray (n_takes, 3) or None
        The lateral side (pitch, yaw, roll of +-1) of each take, for models
        with ``lateral_side``; None for the others.
    """

    angles: np.ndarray
    clusters_60: np.ndarray
    alpha: np.ndarray
    gains: np.ndarray
    emotion: str
    mode: str
    temperature: float
    sources: dict
    sides: np.ndarray | None = None

    @property
    def n_takes(self) -> int:
        return self.angles.shape[0]

    def to_xarray(self):
        """The takes as an ``xarray.Dataset`` (dims take, frame, angle, frame60)."""
        import xarray as xr

        n, t, _ = self.angles.shape
        return xr.Dataset(
            {
                "angles": (("take", "frame", "angle"), self.angles, {"units": "degree"}),
                "clusters": (("take", "frame60"), self.clusters_60),
                "alpha": (("take",), self.alpha),
                "gains": (("take", "angle"), self.gains),
            },
            coords={"take": np.arange(n), "time": ("frame", np.arange(t) / MOTION_RATE), "angle": list(ANGLE_NAMES)},
            attrs={"emotion": self.emotion, "mode": self.mode, "temperature": self.temperature},
        )

    def band(self, level: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
        """Pointwise (lower, upper) quantiles over takes, each (T, 3)."""
        if not 0 < level < 1:
            raise InputError(f"level: expected a number in (0, 1), got {level}")
        lo, hi = np.quantile(self.angles, [(1 - level) / 2, (1 + level) / 2], axis=0)
        return lo, hi

    def diversity(self) -> float:
        """Mean pairwise RMS distance between takes (degrees); 0 for one take."""
        n = self.n_takes
        if n < 2:
            return 0.0
        flat = self.angles.reshape(n, -1)
        sq = np.sum(flat**2, axis=1)
        d2 = np.maximum(sq[:, None] + sq[None, :] - 2 * flat @ flat.T, 0.0) / (flat.shape[1] / 3)
        iu = np.triu_indices(n, 1)
        return float(np.mean(np.sqrt(d2[iu] / 3)))


def _with_bigram(comp: CompositeHMM, transmat: np.ndarray, initial: np.ndarray) -> CompositeHMM:
    with np.errstate(divide="ignore"):
        log_big = np.log(transmat)
        log_init = np.log(initial)
    np.fill_diagonal(log_big, -np.inf)
    empty = ~np.isfinite(log_big).any(axis=1)
    if np.any(empty):  # rows of clusters the emotion never uses: unreachable, any valid row will do
        allowed = np.isfinite(log_init)
        for k in np.flatnonzero(empty):
            cand = allowed.copy()
            cand[k] = False
            if cand.any():
                log_big[k] = np.where(cand, -np.log(cand.sum()), -np.inf)
    return dataclasses.replace(comp, log_bigram=log_big, log_initial=log_init)


def _check_gains(gains) -> np.ndarray:
    g = np.asarray(gains, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise InputError(f"gains: expected three finite gains > 0 (pitch, yaw, roll), got {np.asarray(gains).tolist()}")
    return g


def sample_takes(
    model,
    prosody,
    emotion,
    n_takes: int,
    *,
    rng=None,
    mode: str = "posterior",
    speaker=None,
    n_frames: int | None = None,
    temperature: float = 1.0,
    transitions=None,
    calibration=None,
    alpha: float | None = None,
    gains=None,
    engine: str = "auto",
) -> Takes:
    """Draw ``n_takes`` takes of head motion for one utterance.

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    prosody : array_like (T', 6)
        Prosody at 60 Hz (not normalised).
    emotion : str
    n_takes : int >= 1
    rng : Generator, int or None
        Same seed, same takes, bit for bit.
    mode : {"map", "posterior"}
        MAP cluster path (and base pose, as :meth:`HeadMotionSynthesizer.synthesize`)
        for every take, or one FFBS draw of the path per take.
    speaker : str, optional
        Training speaker whose normalisation to use.
    n_frames : int, optional
        Output length at 120 Hz (default ``2 T'``).
    temperature : float > 0
        Emission tempering of the path posterior (mode="posterior" only).
    transitions : TransitionPosterior, optional
        Draw a transition matrix (and initial distribution) per take from it.
    calibration : Calibration, optional
        Draw theta = (alpha, gains) per take from its posterior draws.
    alpha : float, optional
        Noise attenuation when no calibration is given (default: the model's).
    gains : array_like (3,), optional
        Fixed amplitude gains (pitch, yaw, roll) > 0 when no calibration is
        given (default 1): with ``alpha`` a fixed theta, e.g. a posterior
        mean or median, to compare with draws from the posterior.
    engine : {"auto", "numba", "numpy"}
        The decoder's and SQUAD's loops, as in
        :meth:`~bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.synthesize`.
    """
    if mode not in MODES:
        raise InputError(f"mode: expected one of {MODES}, got {mode!r}")
    n = int(n_takes)
    if n != n_takes or n < 1:
        raise InputError(f"n_takes: expected an integer >= 1, got {n_takes!r}")
    temperature = float(temperature)
    if not np.isfinite(temperature) or temperature <= 0:
        raise InputError(f"temperature: expected a number > 0, got {temperature}")
    if calibration is not None and gains is not None:
        raise InputError("gains: the calibration draws the gains; pass gains= or calibration=, not both")
    e = model._emotion(emotion)
    gen = as_generator(rng)
    z = model.normalize_prosody(prosody, speaker=speaker)
    log_em = model.hmms_.emission_log_likelihood(z, e)
    t60 = log_em.shape[0]
    t120 = model._check_n_frames(n_frames, t60)
    comp = model.composite(e)
    if mode == "map":  # as synthesize(): the sentence's side, then the base
        map_side = model.draw_side(e, gen)
        base = model._base(z, e, t120, log_em=log_em, engine=engine, side=map_side)
        paths = np.repeat(base.clusters_60[None], n, axis=0)
    elif transitions is None:
        states = comp.sample(log_em, n, temperature=temperature, rng=gen, engine=engine)
        paths = states // comp.n_sub_states
    else:
        mats = transitions.sample(e, n, rng=gen)
        inits = transitions.sample_initial(e, n, rng=gen)
        paths = np.empty((n, t60), dtype=np.int64)
        for j in range(n):
            cj = _with_bigram(comp, mats[j], inits[j])
            paths[j] = cj.sample(log_em, 1, temperature=temperature, rng=gen, engine=engine)[0] // comp.n_sub_states
    if calibration is not None:
        draws = np.asarray(calibration.draws(e), dtype=float)
        pick = draws[gen.integers(0, draws.shape[0], size=n)]
        alphas, gains = pick[:, 0], pick[:, 1:4]
    else:
        a = _check_alpha(model.alpha if alpha is None else alpha)
        fixed = np.ones(3) if gains is None else _check_gains(gains)
        alphas, gains = np.full(n, a), np.repeat(fixed[None], n, axis=0)
    path120 = np.stack([upsample_path(p, t120) for p in paths])
    noise = gen.standard_normal((n, t120, 3))
    sides = None
    if mode == "map":  # the MAP base of every take is synthesize()'s
        poses = np.broadcast_to(base.poses, (n, t120, 3))
        sides = None if map_side is None else np.repeat(map_side[None], n, axis=0)
    else:
        reg = getattr(model, "pose_regression_", None)
        if reg is not None and reg.lateral_side:  # each take's lateral side, from its posterior predictive
            sides = reg.draw_sides(e, gen, n)
        poses = upsample_poses(model._cluster_poses(z, e, paths, sides), t120)
    angles = np.empty((n, t120, 3))
    for a_val in np.unique(alphas):  # one batched trajectory call per distinct alpha
        idx = np.flatnonzero(alphas == a_val)
        traj = synthesize_pose_trajectory(
            poses[idx], path120[idx], model.covariances_, alpha=float(a_val), step=model.key_step_, standard_normal=noise[idx],
            engine=engine,
        )
        angles[idx] = traj.angles
    if calibration is not None or np.any(gains != 1.0):
        angles = apply_amplitude(angles, gains)
    sources = {
        "paths": mode == "posterior",
        "transitions": transitions is not None and mode == "posterior",
        "theta": calibration is not None,
        "noise": bool(np.any(alphas > 0)),
        "side": sides is not None and mode == "posterior",
    }
    return Takes(angles, paths, alphas, gains, e, mode, temperature, sources, sides)
