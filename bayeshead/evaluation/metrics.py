"""Metrics of the evaluation protocol (DESIGN.md §9): plain arrays in, numbers out.

Conventions
-----------
- Head motion is an array ``(T, 3)`` of Euler angles (pitch, yaw, roll) in
  degrees at ``rate`` Hz (the corpus rate, 120 Hz, by default).
- Per-sentence metrics that compare two signals (:func:`canonical_correlation`,
  :func:`mean_pearson`, :func:`rms_distance`, :func:`beat_align_score` through
  its beat times) cut both to the shorter one first (:func:`truncate`).
- Distribution metrics (:func:`frechet_distance`, :func:`magnitude_wasserstein`,
  :func:`sd_ratio`) take frames pooled over sentences, shape ``(N, d)``.

Beat Align Score (Li et al. 2021, *AI Choreographer*; Siyao et al. 2022,
*Bailando*), adapted to talking heads: *motion beats* are the local minima
of the head's angular speed after Gaussian smoothing
(:func:`motion_beats`: the moments the head stops or turns round); *speech
beats* are the onsets of the energy contour (:func:`speech_beats`); and

    BAS = mean over speech beats b of exp(-d_b^2 / (2 sigma^2)),

``d_b`` the distance in seconds from ``b`` to the nearest motion beat,
``sigma`` in seconds (default 0.1 s). Bailando averages over music beats,
here speech beats: the question is whether the head marks the speech, not
whether every head stop has a syllable. BAS rewards dense motion beats, so
compare systems on the same sentences (paired), never against a fixed bar.

Onset detector of :func:`speech_beats`: the energy contour (dB) is smoothed
by a Gaussian of ``smoothing`` seconds, differentiated (dB/s) and half-wave
rectified, and its peaks (:func:`scipy.signal.find_peaks`) that rise at
least ``threshold`` dB/s and lie at least ``min_interval`` s apart are the
onsets, placed at the steepest point of each rise: the energy-envelope
onset detection function of Klapuri (1999) / Bello et al. (2005, "a
tutorial on onset detection", the temporal-difference detector) with fixed
peak picking. Because energy is in dB the slope does not depend on the
recording gain. The defaults (30 ms, 10 dB/s, 0.1 s) find the syllable-nucleus
onsets of the synthetic corpus (its ground truth) with precision and recall
of about 0.9 at 50 ms tolerance, nearly the same for thresholds from 5 to
30 dB/s (``tests/test_evaluation_protocol.py`` checks it).

References
----------
Bello, J. P., et al. (2005). A tutorial on onset detection in music
signals. IEEE TSAP 13(5).
Dowson, D. C., Landau, B. V. (1982). The Frechet distance between
multivariate normal distributions. J. Multivariate Anal. 12(3).
Siyao, L., et al. (2022). Bailando: 3D dance generation by actor-critic
GPT with choreographic memory. CVPR.
"""
from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg
import scipy.ndimage
import scipy.signal
import scipy.stats

from bayeshead._errors import InputError
from bayeshead.analysis.cca import first_canonical_correlation
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE
from bayeshead.evaluation import _checks as chk

__all__ = [
    "truncate",
    "canonical_correlation",
    "pearson_per_angle",
    "mean_pearson",
    "angular_speed",
    "angular_velocity",
    "angular_acceleration",
    "motion_beats",
    "speech_beats",
    "beat_align_score",
    "gaussian_frechet_distance",
    "frechet_distance",
    "magnitude_wasserstein",
    "sd_ratio",
    "rms_distance",
    "mean_pairwise_distance",
    "count_segments",
    "segments_per_second",
]

DEFAULT_BAS_SIGMA = 0.1
"""Width of the Beat Align Score kernel (seconds)."""
DEFAULT_SPEED_SMOOTHING = 0.05
"""Gaussian smoothing of the head speed before picking motion beats (seconds)."""
DEFAULT_ONSET_SMOOTHING = 0.03
"""Gaussian smoothing of the energy contour before onset detection (seconds)."""
DEFAULT_ONSET_THRESHOLD = 10.0
"""Least energy slope of a speech onset (dB/s)."""
DEFAULT_ONSET_INTERVAL = 0.1
"""Least time between two speech onsets (seconds)."""


# ----------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------
def truncate(*signals) -> list[np.ndarray]:
    """Cut every signal to the number of frames of the shortest (axis 0).

    Parameters
    ----------
    *signals : array_like, each (T_i, ...)

    Returns
    -------
    list of ndarray, each (min_i T_i, ...)
    """
    arrays = [np.asarray(s, dtype=float) for s in signals]
    n = min(a.shape[0] for a in arrays)
    return [a[:n] for a in arrays]


def _motion(x, name: str, *, min_rows: int = 0) -> np.ndarray:
    return chk.signal(x, name, ndim=2, min_rows=min_rows)


def _weights(w, n: int, name: str) -> np.ndarray | None:
    if w is None:
        return None
    a = chk.signal(w, name, ndim=1)
    if a.shape[0] != n or np.any(a < 0) or not a.sum() > 0:
        raise InputError(f"{name}: expected {n} non-negative weights with a positive sum, got shape {a.shape}")
    return a


# ----------------------------------------------------------------------------
# correlation with the recording
# ----------------------------------------------------------------------------
def canonical_correlation(original, synthesized, *, where: str = "") -> float:
    """First canonical correlation between recorded and synthesized head motion (paper Table II).

    Parameters
    ----------
    original, synthesized : array_like, (T1, 3) and (T2, 3)
        Degrees, same frame rate; cut to ``min(T1, T2)`` frames.
    where : str
        Prefix of warnings (e.g. the utterance id).

    Returns
    -------
    float
        In [0, 1]; NaN (with an ``AnalysisWarning``) when undefined, e.g. for
        a constant signal (see :func:`bayeshead.analysis.cca.first_canonical_correlation`).
    """
    a, b = truncate(_motion(original, "original"), _motion(synthesized, "synthesized"))
    return first_canonical_correlation(a, b, where=where)


def pearson_per_angle(original, synthesized) -> np.ndarray:
    """Pearson correlation of each angle between recorded and synthesized motion.

    Parameters
    ----------
    original, synthesized : array_like, (T1, d) and (T2, d)
        Cut to the shorter signal.

    Returns
    -------
    ndarray, shape (d,)
        In [-1, 1]; NaN for an angle that is constant in either signal (the
        correlation is undefined) or with fewer than 2 frames.
    """
    a, b = truncate(_motion(original, "original"), _motion(synthesized, "synthesized"))
    if a.shape[1] != b.shape[1]:
        raise InputError(f"synthesized: expected {a.shape[1]} columns like original, got {b.shape[1]}")
    out = np.full(a.shape[1], np.nan)
    if a.shape[0] < 2:
        return out
    ca, cb = a - a.mean(axis=0), b - b.mean(axis=0)
    na, nb = np.linalg.norm(ca, axis=0), np.linalg.norm(cb, axis=0)
    eps = a.shape[0] * np.finfo(float).eps
    # constant up to rounding of its values: no correlation is defined
    ok = (na > eps * np.linalg.norm(a, axis=0)) & (nb > eps * np.linalg.norm(b, axis=0))
    out[ok] = np.clip(np.sum(ca[:, ok] * cb[:, ok], axis=0) / (na[ok] * nb[ok]), -1.0, 1.0)
    return out


def mean_pearson(original, synthesized) -> float:
    """Mean over the angles of :func:`pearson_per_angle`, over the angles where it is defined.

    Returns
    -------
    float
        NaN when no angle has a defined correlation (e.g. a still head).
    """
    r = pearson_per_angle(original, synthesized)
    ok = np.isfinite(r)
    return float(r[ok].mean()) if ok.any() else float("nan")


# ----------------------------------------------------------------------------
# kinematics
# ----------------------------------------------------------------------------
def angular_velocity(motion, *, rate: float = MOTION_RATE) -> np.ndarray:
    """Per-frame angular velocity of the Euler angles.

    Parameters
    ----------
    motion : array_like, (T, 3)
        Degrees.
    rate : float
        Frame rate (Hz).

    Returns
    -------
    ndarray, (T - 1, 3)
        ``(x_t - x_{t-1}) * rate`` in degrees per second (empty for T < 2).
    """
    m = _motion(motion, "motion")
    return np.diff(m, axis=0) * chk.rate(rate)


def angular_acceleration(motion, *, rate: float = MOTION_RATE) -> np.ndarray:
    """Per-frame angular acceleration, ``(T - 2, 3)``, degrees per second squared."""
    m = _motion(motion, "motion")
    r = chk.rate(rate)
    return np.diff(m, n=2, axis=0) * r * r


def angular_speed(motion, *, rate: float = MOTION_RATE) -> np.ndarray:
    """Angular speed ``|x_t - x_{t-1}| * rate`` (Euclidean norm over the 3 angles).

    The velocity magnitude of the paper's Table I. Sample ``i`` lies between
    frames ``i`` and ``i + 1``, at time ``(i + 0.5) / rate``.

    Returns
    -------
    ndarray, (T - 1,)
        Degrees per second.
    """
    return np.linalg.norm(angular_velocity(motion, rate=rate), axis=1)


# ----------------------------------------------------------------------------
# Beat Align Score
# ----------------------------------------------------------------------------
def motion_beats(motion, *, rate: float = MOTION_RATE, smoothing: float = DEFAULT_SPEED_SMOOTHING) -> np.ndarray:
    """Motion beats: times of the local minima of the smoothed head speed.

    Parameters
    ----------
    motion : array_like, (T, 3)
        Degrees at ``rate`` Hz.
    rate : float
        Frame rate (Hz).
    smoothing : float >= 0
        Standard deviation of the Gaussian applied to the speed (seconds); 0
        leaves it raw.

    Returns
    -------
    ndarray, (n,)
        Seconds from the first frame, increasing (speed sample ``i`` lies at
        ``(i + 0.5) / rate``; a flat minimum counts once, at its middle). A
        still head (constant speed) has none, and the end points never count.
    """
    r = chk.rate(rate)
    s = chk.nonneg_number(smoothing, "smoothing")
    speed = angular_speed(motion, rate=r)
    if speed.size < 3:
        return np.empty(0)
    if s > 0:
        speed = scipy.ndimage.gaussian_filter1d(speed, sigma=s * r, mode="nearest")
    # minima as peaks of -speed: a flat minimum (equal neighbours, e.g. a symmetric turning point sampled
    # on both sides) counts once, at its middle; a constant speed and the end points have none
    _, props = scipy.signal.find_peaks(-speed, plateau_size=1)
    mid = 0.5 * (props["left_edges"] + props["right_edges"])
    return (mid + 0.5) / r


def speech_beats(
    energy,
    *,
    rate: float = PROSODY_RATE,
    smoothing: float = DEFAULT_ONSET_SMOOTHING,
    threshold: float = DEFAULT_ONSET_THRESHOLD,
    min_interval: float = DEFAULT_ONSET_INTERVAL,
) -> np.ndarray:
    """Speech beats: onsets of the energy contour (see the module docstring for the detector).

    Parameters
    ----------
    energy : array_like, (T',)
        Energy contour in dB (the prosody ``energy`` feature) at ``rate`` Hz.
    rate : float
        Frame rate (Hz; prosody: 60).
    smoothing : float >= 0
        Gaussian smoothing of the contour (seconds).
    threshold : float >= 0
        Least slope of the smoothed contour at an onset (dB/s).
    min_interval : float >= 0
        Least time between onsets (seconds).

    Returns
    -------
    ndarray, (n,)
        Onset times (seconds from the first frame), increasing.
    """
    e = chk.signal(energy, "energy", ndim=1)
    r = chk.rate(rate)
    s = chk.nonneg_number(smoothing, "smoothing")
    h = chk.nonneg_number(threshold, "threshold")
    gap = chk.nonneg_number(min_interval, "min_interval")
    if e.size < 3:
        return np.empty(0)
    if s > 0:
        e = scipy.ndimage.gaussian_filter1d(e, sigma=s * r, mode="nearest")
    slope = np.maximum(np.gradient(e) * r, 0.0)
    idx, _ = scipy.signal.find_peaks(slope, height=max(h, np.finfo(float).tiny), distance=max(1, round(gap * r)))
    return idx / r


def beat_align_score(speech, motion, *, sigma: float = DEFAULT_BAS_SIGMA) -> float:
    """Beat Align Score: how closely motion beats follow speech beats.

    Parameters
    ----------
    speech : array_like, (n,)
        Speech beat times (seconds).
    motion : array_like, (m,)
        Motion beat times (seconds).
    sigma : float > 0
        Kernel width (seconds).

    Returns
    -------
    float
        ``mean_b exp(-d_b^2 / (2 sigma^2))`` over speech beats ``b``, ``d_b``
        the distance to the nearest motion beat: 1 when every speech beat has a
        motion beat on it, near 0 when all are far away; 0 with no motion beat
        (a still head); NaN with no speech beat (undefined).
    """
    sb = chk.signal(speech, "speech", ndim=1)
    mb = np.sort(chk.signal(motion, "motion", ndim=1))
    sg = chk.positive_number(sigma, "sigma")
    if sb.size == 0:
        return float("nan")
    if mb.size == 0:
        return 0.0
    pos = np.searchsorted(mb, sb)
    left = mb[np.clip(pos - 1, 0, mb.size - 1)]
    right = mb[np.clip(pos, 0, mb.size - 1)]
    d = np.minimum(np.abs(sb - left), np.abs(sb - right))
    return float(np.mean(np.exp(-(d**2) / (2 * sg**2))))


# ----------------------------------------------------------------------------
# distributions
# ----------------------------------------------------------------------------
def gaussian_frechet_distance(mean1, cov1, mean2, cov2) -> float:
    """Frechet distance between two Gaussians (Dowson and Landau 1982).

    ``|m1 - m2|^2 + tr(S1 + S2 - 2 (S1 S2)^(1/2))``, the squared 2-Wasserstein
    distance of N(m1, S1) and N(m2, S2), with the matrix square root from
    :func:`scipy.linalg.sqrtm` (its real part; a singular product, e.g. a still
    head's zero covariance, is fine).

    Parameters
    ----------
    mean1, mean2 : array_like, (d,)
    cov1, cov2 : array_like, (d, d)
        Symmetric positive semi-definite.

    Returns
    -------
    float
        >= 0, in the squared unit of the data (deg^2 for poses).
    """
    m1, m2 = chk.signal(mean1, "mean1", ndim=1), chk.signal(mean2, "mean2", ndim=1)
    s1, s2 = chk.signal(cov1, "cov1", ndim=2), chk.signal(cov2, "cov2", ndim=2)
    d = m1.shape[0]
    for name, s in (("cov1", s1), ("cov2", s2)):
        if s.shape != (d, d):
            raise InputError(f"{name}: expected shape ({d}, {d}) to match the means, got {s.shape}")
    if m2.shape != (d,):
        raise InputError(f"mean2: expected shape ({d},) like mean1, got {m2.shape}")
    with warnings.catch_warnings():
        # singular S1 S2 (degenerate distributions) has a square root all the same
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
        root = scipy.linalg.sqrtm(s1 @ s2)
    tr_root = float(np.real(np.trace(root)))
    if not np.isfinite(tr_root):
        # the eigenvalues of S1 S2 are those of the PSD S1^(1/2) S2 S1^(1/2)
        ev = np.linalg.eigvals(s1 @ s2)
        tr_root = float(np.sum(np.sqrt(np.clip(ev.real, 0.0, None))))
    fd = float(np.sum((m1 - m2) ** 2) + np.trace(s1) + np.trace(s2) - 2.0 * tr_root)
    return max(fd, 0.0)


def _moments(x: np.ndarray, w: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    if w is None:
        m = x.mean(axis=0)
        c = x - m
        return m, c.T @ c / x.shape[0]
    w = w / w.sum()
    m = w @ x
    c = x - m
    return m, (c * w[:, None]).T @ c


def frechet_distance(x, y, *, x_weights=None, y_weights=None) -> float:
    """Frechet distance between the Gaussians fitted to two samples of frames.

    Parameters
    ----------
    x, y : array_like, (N, d) and (M, d)
        Frames pooled over sentences, e.g. poses (deg) or angular velocities
        (deg/s). Covariances are the maximum-likelihood (ddof = 0) ones.
    x_weights, y_weights : array_like (N,) and (M,), optional
        Non-negative frame weights (e.g. bootstrap multiplicities).

    Returns
    -------
    float
        :func:`gaussian_frechet_distance` of the two fitted Gaussians; 0 for
        identical samples, ``|shift|^2`` for a sample and its shifted copy.
    """
    a, b = _motion(x, "x", min_rows=1), _motion(y, "y", min_rows=1)
    if a.shape[1] != b.shape[1]:
        raise InputError(f"y: expected {a.shape[1]} columns like x, got {b.shape[1]}")
    ma, sa = _moments(a, _weights(x_weights, a.shape[0], "x_weights"))
    mb, sb = _moments(b, _weights(y_weights, b.shape[0], "y_weights"))
    return gaussian_frechet_distance(ma, sa, mb, sb)


def magnitude_wasserstein(x, y, *, x_weights=None, y_weights=None) -> float:
    """1-Wasserstein distance between the distributions of the row norms of two samples.

    For angular velocities (deg/s) this compares the speed distributions, for
    accelerations the distributions of their magnitudes
    (:func:`scipy.stats.wasserstein_distance`).

    Parameters
    ----------
    x, y : array_like, (N, d) and (M, d)
    x_weights, y_weights : array_like (N,) and (M,), optional

    Returns
    -------
    float
        In the unit of the rows (deg/s for velocities).
    """
    a, b = _motion(x, "x", min_rows=1), _motion(y, "y", min_rows=1)
    return float(
        scipy.stats.wasserstein_distance(
            np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1),
            _weights(x_weights, a.shape[0], "x_weights"), _weights(y_weights, b.shape[0], "y_weights"),
        )
    )


def sd_ratio(synthesized, recorded, *, synthesized_weights=None, recorded_weights=None) -> float:
    """Ratio of the total standard deviations ``sqrt(tr Cov(synthesized) / tr Cov(recorded))``.

    For angular velocities: below 1 the synthesized head moves less briskly
    than the recorded one, above 1 more.

    Parameters
    ----------
    synthesized, recorded : array_like, (N, d) and (M, d)
    synthesized_weights, recorded_weights : array_like (N,) and (M,), optional

    Returns
    -------
    float
        >= 0; NaN when the recorded sample does not vary.
    """
    a, b = _motion(synthesized, "synthesized", min_rows=1), _motion(recorded, "recorded", min_rows=1)
    _, sa = _moments(a, _weights(synthesized_weights, a.shape[0], "synthesized_weights"))
    _, sb = _moments(b, _weights(recorded_weights, b.shape[0], "recorded_weights"))
    den = float(np.trace(sb))
    return float(np.sqrt(max(np.trace(sa), 0.0) / den)) if den > 0 else float("nan")


# ----------------------------------------------------------------------------
# diversity
# ----------------------------------------------------------------------------
def rms_distance(a, b) -> float:
    """Root-mean-square distance between two trajectories, over frames and angles.

    Parameters
    ----------
    a, b : array_like, (T1, 3) and (T2, 3)
        Degrees; cut to the shorter one.

    Returns
    -------
    float
        Degrees (the per-angle RMS difference); the distance of
        :meth:`bayeshead.bayes.sampler.Takes.diversity`.
    """
    x, y = truncate(_motion(a, "a", min_rows=1), _motion(b, "b", min_rows=1))
    if x.shape[1] != y.shape[1]:
        raise InputError(f"b: expected {x.shape[1]} columns like a, got {y.shape[1]}")
    return float(np.sqrt(np.mean((x - y) ** 2)))


def mean_pairwise_distance(trajectories) -> float:
    """Mean :func:`rms_distance` over all pairs of trajectories (diversity).

    Parameters
    ----------
    trajectories : sequence of array_like, each (T_i, 3), or an array (n, T, 3)
        E.g. the takes of one sentence (diversity between takes).

    Returns
    -------
    float
        Degrees; NaN for fewer than two trajectories.
    """
    items = list(trajectories)
    if len(items) < 2:
        return float("nan")
    d = [rms_distance(items[i], items[j]) for i in range(len(items)) for j in range(i + 1, len(items))]
    return float(np.mean(d))


# ----------------------------------------------------------------------------
# dynamics of cluster paths
# ----------------------------------------------------------------------------
def count_segments(labels) -> int:
    """Number of runs of constant label in a per-frame label sequence (0 for an empty one)."""
    a = np.asarray(labels)
    if a.ndim != 1:
        raise InputError(f"labels: expected a 1-D sequence of cluster labels, got shape {a.shape}")
    return int(a.size and 1 + np.count_nonzero(a[1:] != a[:-1]))


def segments_per_second(labels, *, rate: float = PROSODY_RATE) -> float:
    """Segments (runs of constant cluster) per second of a per-frame cluster path.

    Parameters
    ----------
    labels : array_like, (T',)
        Cluster of every frame (e.g. a decoded path at 60 Hz, or the codebook
        labels of a recording).
    rate : float
        Frame rate of ``labels`` (Hz).

    Returns
    -------
    float
        ``count_segments(labels) / (T' / rate)``; NaN for an empty path.
    """
    r = chk.rate(rate)
    n = count_segments(labels)
    size = np.asarray(labels).size
    return n / (size / r) if size else float("nan")
