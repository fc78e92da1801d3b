"""The evaluation protocol (DESIGN.md §9): does the synthesized motion follow the speech?

On held-out sentences, for every emotion, every *system* produces head motion
for every sentence and every *metric* scores it against the recording; the
result is the mean and standard error over sentences per (metric, system),
and the paired differences ``model - system`` on the same sentences.

Systems (:data:`SYSTEMS`)
-------------------------
``model``
    :meth:`HeadMotionSynthesizer.synthesize`: the MAP (Viterbi) cluster path
    with the model's colored noise (the paper's output, the one of
    ``cca_synth``).
``takes``
    :meth:`HeadMotionSynthesizer.sample` with ``mode="posterior"``:
    ``n_takes`` (default 5) takes from the cluster-path posterior. Its
    per-sentence score is the mean of the scores of its takes; pooled metrics
    pool the frames of all takes.
``mismatched_prosody``
    The model driven by the prosody of another held-out sentence of the same
    emotion (cut or tiled to length; ``cca_baseline``).
``random_walk``
    Cluster paths from the emotion's bigram alone, through the same noise and
    SQUAD stage (``cca_walk``); several walks per sentence (``N_WALKS`` of
    :mod:`~bayeshead.evaluation.evaluate`), scored like the takes.
``still``
    The emotion's mean training pose at every frame (:class:`StillHead`);
    with no training utterance in the corpus, the codebook means weighted by
    the emotion's training frames.
``other_recording``
    Natural motion, not in sync with this speech: the recordings of the
    other held-out sentences of the emotion. The per-sentence scores average
    over all of them (one partner alone makes the paired SE large); the
    pooled metrics and the segment rate use the recording of the sentence
    that gives the mismatched prosody.
``ridge``
    :class:`RidgeReference`, one per emotion, fitted on that emotion's
    training utterances (absent when the corpus holds none).
``recorded``
    The recording itself: the reference level of BAS, of the segment rate and
    of the diversity between sentences.

The other sentence of ``mismatched_prosody`` and ``other_recording`` is the
next held-out sentence of the same emotion (:func:`partner_indices`); an
emotion with a single held-out sentence has neither.

Metrics (:data:`METRICS`)
-------------------------
Per sentence (:data:`SENTENCE_METRICS`; mean and SE over sentences, SE =
sd / sqrt(n); sentences where a score is undefined are left out, ``n`` says
how many count):

- ``cca``: first canonical correlation, recorded vs system (120 Hz);
- ``pearson``: per-angle Pearson r, mean over the three angles;
- ``bas``: Beat Align Score (:func:`~bayeshead.evaluation.metrics.beat_align_score`,
  speech beats from this sentence's energy, sigma ``bas_sigma``);
- ``diversity``: mean pairwise RMS distance between takes of the sentence
  (deg): ``takes``, and ``model`` for ``n_takes`` takes with its MAP path and
  fresh noise (:meth:`sample` with ``mode="map"``): the diversity the noise
  alone gives;
- ``segments_per_second``: of the decoded cluster path (``model``, ``takes``,
  ``mismatched_prosody``, ``random_walk``); of the codebook segmentation of the
  recording (``recorded``, ``other_recording``; the segmentation the model was
  trained on).

Pooled over the held-out sentences of an emotion (:data:`POOLED_METRICS`;
every sentence's recording and output cut to the shorter one; the SE is the
standard deviation over ``n_bootstrap`` bootstrap resamples of the sentences,
null when ``n_bootstrap`` is 0 or there is one sentence):

- ``fd``: Frechet distance of the per-frame pose distributions (deg^2);
- ``fd_velocity``: the same for the angular velocity ((deg/s)^2);
- ``diversity_between_sentences``: mean RMS distance between the outputs of
  two different sentences (deg; the ``recorded`` value is the natural one);
- ``velocity_wasserstein``, ``acceleration_wasserstein``: 1-Wasserstein
  distance of the speed (deg/s) and of the acceleration magnitude (deg/s^2)
  distributions, system vs recorded;
- ``velocity_sd_ratio``, ``acceleration_sd_ratio``: total sd of the angular
  velocity (acceleration), system / recorded.

Where a metric does not apply the system is left out (:data:`APPLIES`): the
correlations of ``recorded`` with itself (1) and of ``still`` (undefined: a
constant signal has no correlation, so they are not 0 but absent); the
distribution distances of ``recorded`` to itself (0); ``diversity`` of the
single-output systems. ``still`` keeps BAS (0: a still head has no motion
beat), FD and the rest.

Paired differences ``model - system``: per-sentence metrics, the mean and SE
of the per-sentence differences over the sentences where both are defined;
pooled metrics, the difference of the pooled values with the SE of the same
difference over the bootstrap resamples (the same resamples for every system).
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.distance import cdist

from bayeshead._random import as_generator
from bayeshead.analysis.statistics import AnalysisWarning
from bayeshead.data.corpus import MOTION_RATE, PROSODY_FEATURES, PROSODY_RATE
from bayeshead.data.emotions import EMOTIONS
from bayeshead.evaluation import _checks as chk
from bayeshead.evaluation import metrics as M
from bayeshead.evaluation.baselines import RidgeReference, StillHead
from bayeshead.evaluation.results import (  # noqa: F401 - re-exported
    SYSTEMS, SENTENCE_METRICS, POOLED_METRICS, METRICS, _SYNTH, _NOT_RECORDED, APPLIES, UNITS, DEFAULT_N_TAKES, DEFAULT_N_BOOTSTRAP, _json_num, Estimate, SentenceOutputs, EmotionProtocol, ProtocolResult,
)
from bayeshead.models.segments import labels_to_prosody_rate

_ENERGY = PROSODY_FEATURES.index("energy")


# ----------------------------------------------------------------------------
# per-sentence scores
# ----------------------------------------------------------------------------
def _mean_over(values) -> float:
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    return float(v[ok].mean()) if ok.any() else float("nan")


def score_sentence(
    out: SentenceOutputs, *, bas_sigma: float = M.DEFAULT_BAS_SIGMA, speed_smoothing: float = M.DEFAULT_SPEED_SMOOTHING
) -> dict[str, dict[str, float]]:
    """The per-sentence metrics of every system present for one sentence.

    Returns
    -------
    dict
        metric -> system -> score (NaN where undefined), for :data:`SENTENCE_METRICS`
        and the systems of :data:`APPLIES`.
    """
    rec = out.recorded
    speech = M.speech_beats(out.energy, rate=PROSODY_RATE)
    scores: dict[str, dict[str, float]] = {m: {} for m in SENTENCE_METRICS}
    for s, draws in out.draws.items():
        draws = out.sentence_draws.get(s, draws)
        if s in APPLIES["cca"]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", AnalysisWarning)  # an undefined correlation is NaN, left out
                scores["cca"][s] = _mean_over([M.canonical_correlation(rec, d) for d in draws])
            scores["pearson"][s] = _mean_over([M.mean_pearson(rec, d) for d in draws])
        bas = []
        for d in draws:
            t = min(d.shape[0], rec.shape[0])
            beats = M.motion_beats(d[:t], rate=MOTION_RATE, smoothing=speed_smoothing)
            bas.append(M.beat_align_score(speech[speech < t / MOTION_RATE], beats, sigma=bas_sigma))
        scores["bas"][s] = _mean_over(bas)
    for s, draws in out.diversity_draws.items():
        scores["diversity"][s] = M.mean_pairwise_distance(draws)
    for s, paths in out.paths.items():
        scores["segments_per_second"][s] = _mean_over([M.segments_per_second(p, rate=PROSODY_RATE) for p in paths])
    return scores


# ----------------------------------------------------------------------------
# pooled scores and the bootstrap
# ----------------------------------------------------------------------------
class _Pooled:
    """One system's frames in one emotion, kept per sentence so that bootstrap resamples are weights."""

    def __init__(self, pairs):
        # pairs: per sentence (recorded (T, 3), draws (k, T, 3)), both cut to the same T
        self.pose = [(r, d.reshape(-1, 3)) for r, d in pairs]
        self.vel = [(M.angular_velocity(r), np.concatenate([M.angular_velocity(x) for x in d])) for r, d in pairs]
        self.acc = [(M.angular_acceleration(r), np.concatenate([M.angular_acceleration(x) for x in d])) for r, d in pairs]

    @staticmethod
    def _stats(arrays):
        n = np.array([a.shape[0] for a in arrays], dtype=float)
        s1 = np.stack([a.sum(axis=0) for a in arrays])
        s2 = np.stack([a.T @ a for a in arrays])
        return n, s1, s2

    @staticmethod
    def _moments(stats, w):
        n, s1, s2 = stats
        tot = w @ n
        m = (w @ s1.reshape(len(n), -1)).reshape(w.shape[0], -1) / tot[:, None]
        c = (w @ s2.reshape(len(n), -1)).reshape(w.shape[0], 3, 3) / tot[:, None, None] - m[:, :, None] * m[:, None, :]
        return m, c

    def fd(self, which: str, w: np.ndarray) -> np.ndarray:
        pairs = getattr(self, which)
        mr, cr = self._moments(self._stats([p[0] for p in pairs]), w)
        ms, cs = self._moments(self._stats([p[1] for p in pairs]), w)
        return batched_frechet(ms, cs, mr, cr)

    def sd_ratio(self, which: str, w: np.ndarray) -> np.ndarray:
        pairs = getattr(self, which)
        _, cr = self._moments(self._stats([p[0] for p in pairs]), w)
        _, cs = self._moments(self._stats([p[1] for p in pairs]), w)
        tr, ts = np.trace(cr, axis1=1, axis2=2), np.trace(cs, axis1=1, axis2=2)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(tr > 0, np.sqrt(np.maximum(ts, 0.0) / np.where(tr > 0, tr, 1.0)), np.nan)

    def wasserstein(self, which: str, w: np.ndarray) -> np.ndarray:
        pairs = getattr(self, which)
        u = [np.linalg.norm(p[1], axis=1) for p in pairs]
        v = [np.linalg.norm(p[0], axis=1) for p in pairs]
        return weighted_wasserstein(u, v, w)


def batched_frechet(m1, c1, m2, c2) -> np.ndarray:
    """Frechet distances of many Gaussian pairs at once, (B, d) means and (B, d, d) covariances.

    ``tr (S1 S2)^(1/2)`` is the sum of the square roots of the eigenvalues of
    ``S1 S2`` (real and >= 0: they are those of ``S1^(1/2) S2 S1^(1/2)``), the
    same number as :func:`~bayeshead.evaluation.metrics.gaussian_frechet_distance`
    computes with :func:`scipy.linalg.sqrtm`, batched for the bootstrap.
    """
    ev = np.linalg.eigvals(c1 @ c2)
    root = np.sum(np.sqrt(np.clip(ev.real, 0.0, None)), axis=-1)
    fd = np.sum((m1 - m2) ** 2, axis=-1) + np.trace(c1, axis1=-2, axis2=-1) + np.trace(c2, axis1=-2, axis2=-1) - 2 * root
    return np.maximum(fd, 0.0)


def weighted_wasserstein(u_groups, v_groups, weights) -> np.ndarray:
    """1-Wasserstein distances of two grouped samples under many weightings of the groups.

    Equal to :func:`scipy.stats.wasserstein_distance` with every value of
    group ``i`` weighted ``weights[b, i]``, for each row ``b``, at the cost of
    one sort for all rows (the bootstrap over sentences).

    Parameters
    ----------
    u_groups, v_groups : sequence of ndarray (n_i,), (m_i,)
        Values per group (sentence); the same number of groups.
    weights : ndarray (B, G)
        Non-negative group weights per row.

    Returns
    -------
    ndarray (B,)
        NaN for a row that gives either sample no weight.
    """
    w = np.atleast_2d(np.asarray(weights, dtype=float))
    u = np.concatenate(u_groups)
    v = np.concatenate(v_groups)
    gu = np.repeat(np.arange(len(u_groups)), [len(g) for g in u_groups])
    gv = np.repeat(np.arange(len(v_groups)), [len(g) for g in v_groups])
    values = np.concatenate([u, v])
    order = np.argsort(values, kind="mergesort")
    deltas = np.diff(values[order])
    g = w.shape[1]
    # column c of `steps`: +1 (u) or -1 (v) at the sorted positions of group c's values; cumulated along the
    # sorted values, row c says how many of group c's u values minus v values lie at or below each point
    group = np.concatenate([gu, gv + g])[order]
    steps = np.zeros((2 * g, values.size))
    steps[group, np.arange(values.size)] = np.where(order < u.size, 1.0, -1.0)
    counts = np.cumsum(steps, axis=1)[:, :-1]
    su, sv = w @ np.bincount(gu, minlength=g), w @ np.bincount(gv, minlength=g)
    out = np.full(w.shape[0], np.nan)
    ok = np.flatnonzero((su > 0) & (sv > 0))
    chunk = max(1, 4_000_000 // max(values.size, 1))  # rows per block: bounded memory
    for start in range(0, ok.size, chunk):
        rows = ok[start : start + chunk]
        scaled = np.concatenate([w[rows] / su[rows, None], w[rows] / sv[rows, None]], axis=1)
        out[rows] = np.abs(scaled @ counts) @ deltas  # |F_u - F_v| between consecutive sorted values
    return out


def _between_sentences(draws_per_sentence) -> np.ndarray:
    """(n, n) mean RMS distance between the outputs of two sentences (take j with take j)."""
    n = len(draws_per_sentence)
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            a, b = draws_per_sentence[i], draws_per_sentence[j]
            k = min(a.shape[0], b.shape[0])
            d[i, j] = d[j, i] = np.mean([M.rms_distance(a[t], b[t]) for t in range(k)])
    return d


def _between_pairs_mean(d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Mean of ``d`` over ordered pairs of resampled sentences that are different sentences.

    ``w`` (B, n) holds each sentence's multiplicity in each resample; ``d`` has
    a zero diagonal, so the sum over such pairs is ``w d w`` and their number
    ``(sum w)^2 - sum w^2``.
    """
    num = np.einsum("bi,ij,bj->b", w, d, w)
    den = w.sum(axis=1) ** 2 - np.sum(w * w, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def pooled_scores(sentences, *, n_bootstrap: int = DEFAULT_N_BOOTSTRAP, rng=None) -> tuple[dict, dict]:
    """The pooled metrics of one emotion's sentences, with bootstrap SEs and paired differences.

    Parameters
    ----------
    sentences : sequence of SentenceOutputs
        One emotion's held-out sentences.
    n_bootstrap : int >= 0
        Resamples of the sentences (with replacement) for the SEs.
    rng : Generator, int or None
        Seed of the resamples.

    Returns
    -------
    (metrics, paired) : dict, dict
        metric -> system -> :class:`Estimate`, for :data:`POOLED_METRICS`.
    """
    n_boot = chk.integer(n_bootstrap, "n_bootstrap", minimum=0)
    gen = as_generator(rng)
    n = len(sentences)
    idx = gen.integers(0, n, size=(n_boot, n)) if n > 1 else np.zeros((0, n), dtype=np.int64)
    # row 0: every sentence once (the point estimate); row b > 0: sentence multiplicities of resample b
    weights = np.ones((1 + idx.shape[0], n))
    for b, r in enumerate(idx):
        weights[b + 1] = np.bincount(r, minlength=n)
    values: dict[str, dict[str, np.ndarray]] = {m: {} for m in POOLED_METRICS}  # per row of `weights`
    present = {s: [i for i, o in enumerate(sentences) if s in o.draws] for s in SYSTEMS}
    for s in SYSTEMS:
        keep = present[s]
        if not keep:
            continue
        w = weights[:, keep]
        outs = [sentences[i] for i in keep]
        draws = [o.draws[s] for o in outs]
        values["diversity_between_sentences"][s] = _between_pairs_mean(_between_sentences(draws), w)
        if s == "recorded":
            continue
        pairs = []
        for o, x in zip(outs, draws):
            t = min(x.shape[1], o.recorded.shape[0])
            pairs.append((o.recorded[:t], x[:, :t]))
        pool = _Pooled(pairs)
        zero = w.sum(axis=1) == 0  # a resample without any of this system's sentences
        w_safe = np.where(zero[:, None], 1.0, w)
        for metric, method, which in (
            ("fd", pool.fd, "pose"), ("fd_velocity", pool.fd, "vel"),
            ("velocity_wasserstein", pool.wasserstein, "vel"), ("acceleration_wasserstein", pool.wasserstein, "acc"),
            ("velocity_sd_ratio", pool.sd_ratio, "vel"), ("acceleration_sd_ratio", pool.sd_ratio, "acc"),
        ):
            v = method(which, w_safe)
            v[zero] = np.nan
            values[metric][s] = v
    # the point estimates through the plain metric functions (the bootstrap rows use the fast forms above)
    for s in SYSTEMS:
        if s == "recorded" or not present[s]:
            continue
        outs = [sentences[i] for i in present[s]]
        rec, sys_, vr, vs, ar, as_ = [], [], [], [], [], []
        for o in outs:
            x = o.draws[s]
            t = min(x.shape[1], o.recorded.shape[0])
            rec.append(o.recorded[:t])
            vr.append(M.angular_velocity(o.recorded[:t]))
            ar.append(M.angular_acceleration(o.recorded[:t]))
            for y in x[:, :t]:
                sys_.append(y)
                vs.append(M.angular_velocity(y))
                as_.append(M.angular_acceleration(y))
        rec, sys_ = np.concatenate(rec), np.concatenate(sys_)
        vr, vs, ar, as_ = (np.concatenate(a) for a in (vr, vs, ar, as_))
        values["fd"][s][0] = M.frechet_distance(sys_, rec)
        values["fd_velocity"][s][0] = M.frechet_distance(vs, vr)
        values["velocity_wasserstein"][s][0] = M.magnitude_wasserstein(vs, vr)
        values["acceleration_wasserstein"][s][0] = M.magnitude_wasserstein(as_, ar)
        values["velocity_sd_ratio"][s][0] = M.sd_ratio(vs, vr)
        values["acceleration_sd_ratio"][s][0] = M.sd_ratio(as_, ar)
    metrics, paired = {}, {}
    for m in POOLED_METRICS:
        metrics[m], paired[m] = {}, {}
        for s in SYSTEMS:
            if s not in values[m] or s not in APPLIES[m]:
                continue
            v = values[m][s]
            metrics[m][s] = Estimate(float(v[0]), _boot_se(v[1:]), len(present[s]))
            if s != "model" and "model" in values[m]:
                dv = values[m]["model"] - v
                both = len(set(present[s]) & set(present["model"]))
                paired[m][s] = Estimate(float(dv[0]), _boot_se(dv[1:]), both)
    return metrics, paired


def _boot_se(reps: np.ndarray) -> float | None:
    r = reps[np.isfinite(reps)]
    return float(np.std(r, ddof=1)) if r.size > 1 else None


def summarize_sentences(per_sentence: dict) -> tuple[dict, dict]:
    """Mean and SE over sentences, and paired differences ``model - system``.

    Parameters
    ----------
    per_sentence : dict[str, dict[str, ndarray (n,)]]
        metric -> system -> per-sentence scores (NaN: undefined).

    Returns
    -------
    (metrics, paired) : dict, dict of metric -> system -> :class:`Estimate`
    """
    metrics, paired = {}, {}
    for m, by_sys in per_sentence.items():
        metrics[m], paired[m] = {}, {}
        for s, v in by_sys.items():
            metrics[m][s] = _mean_se(v)
            if s != "model" and "model" in by_sys:
                paired[m][s] = _mean_se(by_sys["model"] - v)
    return metrics, paired


def _mean_se(v) -> Estimate:
    v = np.asarray(v, dtype=float)
    ok = v[np.isfinite(v)]
    if ok.size == 0:
        return Estimate(float("nan"), None, 0)
    se = float(np.std(ok, ddof=1) / np.sqrt(ok.size)) if ok.size > 1 else None
    return Estimate(float(ok.mean()), se, int(ok.size))


# ----------------------------------------------------------------------------
# the systems
# ----------------------------------------------------------------------------
def codebook_path(model, motion, n_frames_60: int | None = None) -> np.ndarray:
    """Codebook segmentation of recorded motion at 60 Hz (nearest codebook mean, as in fitting).

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    motion : array_like (T, 3)
        Degrees at 120 Hz.
    n_frames_60 : int, optional
        Cut to this many prosody frames (the utterance's prosody).

    Returns
    -------
    ndarray of int64, (min(ceil(T / 2), n_frames_60),)
    """
    labels = np.argmin(cdist(np.asarray(motion, dtype=float), model.means_, "sqeuclidean"), axis=1)
    lab60 = labels_to_prosody_rate(labels)
    return lab60 if n_frames_60 is None else lab60[:n_frames_60]


def _still_heads(model, training) -> dict:
    out = {}
    for e in model.emotions_:
        motions = [u.motion for u in training if u.emotion == e]
        if motions:
            out[e] = StillHead().fit(motions)
        else:
            i = model.hmms_.emotion_index(e)
            counts = np.asarray(model.hmms_.n_frames_[i], dtype=float)
            if counts.sum() > 0:
                out[e] = StillHead.from_pose(counts @ model.means_ / counts.sum())
    return out


def _ridges(model, training, emotions, *, window: float) -> dict:
    out = {}
    for e in emotions:
        utts = [u for u in training if u.emotion == e and u.has_prosody]
        if not utts:
            continue
        pros = [model.normalize_prosody(u.prosody, speaker=u.speaker) for u in utts]
        out[e] = RidgeReference(window=window).fit(pros, [u.motion for u in utts], groups=[u.sentence for u in utts])
    return out


def run_protocol(
    model,
    held_out,
    outputs,
    *,
    training=(),
    alpha: float | None = None,
    n_takes: int = DEFAULT_N_TAKES,
    bas_sigma: float = M.DEFAULT_BAS_SIGMA,
    n_bootstrap: int = DEFAULT_N_BOOTSTRAP,
    ridge_window: float = 0.25,
    synthesis_options=None,
    rng=None,
    calibration=None,
    theta=None,
) -> ProtocolResult:
    """Score every system on the held-out sentences (called by :func:`bayeshead.evaluation.evaluate.evaluate`).

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    held_out : sequence of Utterance
        The evaluated sentences (with prosody).
    outputs : sequence of dict
        Per held-out sentence, what :func:`evaluate` already synthesized:
        ``"model"`` and ``"mismatched_prosody"`` (:class:`Synthesis`, the latter
        None when the sentence has no partner), ``"random_walk"``
        (angles (T, 3), path (T',)) and ``"partner"`` (index into
        ``held_out`` or -1).
    training : sequence of Utterance
        The model's training utterances in the corpus (for ``still`` and
        ``ridge``).
    alpha : float, optional
        Noise attenuation of the takes (default: the model's).
    n_takes : int >= 1
        Takes of ``takes`` (and of the ``model`` diversity).
    bas_sigma : float > 0
        Beat Align Score kernel width (seconds).
    n_bootstrap : int >= 0
        Bootstrap resamples for the SEs of the pooled metrics.
    ridge_window : float >= 0
        Half-width of the ridge reference's prosody window (seconds).
    synthesis_options : mapping, optional
        Extra keyword arguments of :meth:`HeadMotionSynthesizer.sample` for
        the takes (e.g. a decoding option of the synthesizer).
    rng : Generator, int or None
        Seed of the takes and of the bootstrap (one child stream per sentence).
    calibration : Calibration, optional
        The takes draw theta (alpha, gains) from it, one draw per take.
    theta : mapping, optional
        emotion -> (alpha, gains): the fixed theta of the MAP takes (the
        ``model`` diversity), as the ``model`` outputs were made with.
    """
    k = chk.integer(n_takes, "n_takes", minimum=1)
    sigma = chk.positive_number(bas_sigma, "bas_sigma")
    n_boot = chk.integer(n_bootstrap, "n_bootstrap", minimum=0)
    window = chk.nonneg_number(ridge_window, "ridge_window")
    held_out = list(held_out)
    gen = as_generator(rng)
    streams = gen.spawn(2 * len(held_out) + 1)
    training = list(training)
    still = _still_heads(model, training)
    ridge = _ridges(model, training, sorted({u.emotion for u in held_out}), window=window)
    a = model.alpha if alpha is None else alpha
    extra = dict(synthesis_options or {})
    # one bootstrap stream per emotion, whichever emotions are evaluated
    boot = dict(zip(EMOTIONS, streams[-1].spawn(len(EMOTIONS))))
    per_emotion: dict[str, list[SentenceOutputs]] = {}
    for j, (u, o) in enumerate(zip(held_out, outputs)):
        n = u.motion.shape[0]
        n60 = u.prosody.shape[0]
        common = {"speaker": u.speaker, "n_frames": n, **extra}
        fixed_a, fixed_gains = (theta or {}).get(u.emotion, (a, None))
        drawn = {"calibration": calibration} if calibration is not None else {"alpha": a}
        takes = model.sample(u.prosody, u.emotion, k, rng=streams[2 * j], mode="posterior", **common, **drawn)
        map_takes = model.sample(
            u.prosody, u.emotion, k, rng=streams[2 * j + 1], mode="map", alpha=fixed_a, gains=fixed_gains, **common
        )
        walk_angles, walk_path = o["random_walk"]
        walk_angles = np.asarray(walk_angles)
        draws = {
            "model": o["model"].angles[None],
            "takes": takes.angles,
            "random_walk": walk_angles if walk_angles.ndim == 3 else walk_angles[None],  # (n_walks, T, 3)
            "recorded": u.motion[None],
        }
        paths = {
            "model": [o["model"].clusters_60],
            "takes": list(takes.clusters_60),
            "random_walk": [np.asarray(p) for p in walk_path] if isinstance(walk_path, (list, tuple)) else [np.asarray(walk_path)],
            "recorded": [codebook_path(model, u.motion, n60)],
        }
        p = int(o.get("partner", -1))
        if p >= 0 and o.get("mismatched_prosody") is not None:
            other = held_out[p]
            draws["mismatched_prosody"] = o["mismatched_prosody"].angles[None]
            paths["mismatched_prosody"] = [o["mismatched_prosody"].clusters_60]
            draws["other_recording"] = other.motion[None]
            paths["other_recording"] = [codebook_path(model, other.motion, other.prosody.shape[0])]
        if u.emotion in still:
            draws["still"] = still[u.emotion].predict(n)[None]
        if u.emotion in ridge:
            z = model.normalize_prosody(u.prosody, speaker=u.speaker)
            draws["ridge"] = ridge[u.emotion].predict(z, n_frames=n)[None]
        others = [v for v in held_out if v.emotion == u.emotion and v is not u]
        out = SentenceOutputs(
            u.utterance_id, u.emotion, u.motion, u.prosody[:, _ENERGY],
            {s: draws[s] for s in SYSTEMS if s in draws}, {s: paths[s] for s in SYSTEMS if s in paths},
            {"model": map_takes.angles, "takes": takes.angles} if k > 1 else {},
            {"other_recording": [v.motion for v in others]} if "other_recording" in draws else {},
        )
        per_emotion.setdefault(u.emotion, []).append(out)
    emotions = {}
    for e in model.emotions_:
        if e not in per_emotion:
            continue
        outs = per_emotion[e]
        scores = [score_sentence(o, bas_sigma=sigma) for o in outs]
        per_sentence = {}
        for m in SENTENCE_METRICS:
            systems = [s for s in SYSTEMS if s in APPLIES[m] and any(s in sc[m] for sc in scores)]
            per_sentence[m] = {s: np.array([sc[m].get(s, np.nan) for sc in scores]) for s in systems}
        metrics, paired = summarize_sentences(per_sentence)
        pm, pp = pooled_scores(outs, n_bootstrap=n_boot, rng=boot[e])
        metrics.update(pm)
        paired.update(pp)
        emotions[e] = EmotionProtocol(len(outs), tuple(o.utterance_id for o in outs), per_sentence, metrics, paired)
    notes = []
    train_ids = {u.utterance_id for u in training}
    in_sample = sum(u.utterance_id in train_ids for u in held_out)
    if in_sample:
        notes.append(f"{in_sample} evaluated utterance(s) were used to fit the model, the still head and the ridge reference")
    for e in emotions:
        if e not in ridge:
            notes.append(f"{e}: no training utterance in the corpus, so no ridge reference")
        if not any("other_recording" in o.draws for o in per_emotion[e]):
            notes.append(f"{e}: one held-out sentence, so no mismatched prosody or other recording")
        if e in still and not any(u.emotion == e for u in training):
            notes.append(f"{e}: still head from the codebook (no training utterance in the corpus)")
    settings = {
        "systems": list(SYSTEMS),
        "sentence_metrics": list(SENTENCE_METRICS),
        "pooled_metrics": list(POOLED_METRICS),
        "units": dict(UNITS),
        "n_takes": k,
        "alpha": float(a),
        "calibrated": calibration is not None,
        "bas_sigma_s": sigma,
        "speed_smoothing_s": M.DEFAULT_SPEED_SMOOTHING,
        "onsets": {
            "smoothing_s": M.DEFAULT_ONSET_SMOOTHING, "threshold_db_per_s": M.DEFAULT_ONSET_THRESHOLD,
            "min_interval_s": M.DEFAULT_ONSET_INTERVAL,
        },
        "n_bootstrap": n_boot,
        "ridge": {"window_s": window, "alpha": {e: r.alpha_ for e, r in ridge.items()}},
        "still": "mean training pose of the emotion",
        "paired": "model - system",
    }
    return ProtocolResult(emotions, settings, tuple(notes))

