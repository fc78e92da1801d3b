"""The head-motion synthesizer (paper Sec. V, and a regression method beyond it), end to end.

:class:`HeadMotionSynthesizer` is an estimator: ``fit(corpus)`` learns

1. an LBG codebook of head poses over all frames (shared by the emotions),
2. per-speaker z-normalisation statistics of the prosody,
3. per-emotion, per-cluster left-to-right GMM-HMMs on the prosody segments
   that the codebook labels cut out (pomegranate, see
   :mod:`bayeshead.models.cluster_hmm`),
4. per-emotion bigram transitions between clusters and initial clusters,
5. per emotion, the insertion term of the decoder (a log weight per
   cluster change, :mod:`bayeshead.models.insertion`),
6. with ``method="regression"``: per emotion and cluster, the pose given a
   window of prosody (:mod:`bayeshead.models.pose_regression`),

and :meth:`~HeadMotionSynthesizer.synthesize` turns prosody (or a WAV) plus
an emotion into head motion. Two methods (:data:`METHODS`):

``"regression"`` (the default)
    The decoder's insertion term is fitted so that its Viterbi paths on the
    training sentences have the recordings' segments per second. The base
    pose at 60 Hz is the minimum-mean-square-error output
    ``Y_t = sum_k gamma_tk E[y | x_t, k]``: ``gamma`` the forward-backward
    cluster posteriors of the composite HMM, ``E[y | x_t, k]`` the pose
    regression on the prosody window ``x_t``. Then colored noise along the
    Viterbi path, key-points every 10 frames (12 Hz), SQUAD.
``"paper"``
    Busso et al. (2007) as written: MAP cluster path (Viterbi, no insertion
    term), cluster means at 120 Hz, colored noise (eq. 6), key-points at
    6 Hz (every 20 frames), quaternion SQUAD, then Euler angles.

Why the regression method is the default: on the shipped synthetic corpus
(and a second one generated with another seed) the cluster HMMs decode the
absolute-pose cluster at chance, so the cluster means along the Viterbi path
barely follow the speech (held-out CCA with the recording hardly above the
same model driven by another sentence's prosody), and the paths have half
the recordings' segments (docs/method/model.md, "Beyond the paper").

Default ``alpha``: the paper attenuates the noise (``alpha < 1``) but its
value was lost in the text we have; bayeshead uses :data:`DEFAULT_ALPHA` =
0.5 and estimates ``alpha`` per emotion by calibration (``bayeshead
calibrate``).
"""
from __future__ import annotations

import dataclasses
import numbers
from pathlib import Path

import numpy as np
from scipy.spatial.distance import cdist

from bayeshead._errors import BayesheadError, InputError
from bayeshead._random import as_generator
from bayeshead.analysis.cca import motion_at_prosody_rate
from bayeshead.data.corpus import MOTION_RATE, PROSODY_FEATURES, PROSODY_RATE, Corpus
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.features.normalize import normalize, prosody_stats
from bayeshead.features.prominence import DEFAULT_TIME_CONSTANTS, check_time_constants, with_prominence
from bayeshead.models.bigram import BigramModel
from bayeshead._parallel import check_n_jobs
from bayeshead.models.cluster_hmm import ClusterHMMSet
from bayeshead.models.composite import CompositeHMM, upsample_path
from bayeshead.models.insertion import fit_insertion, segments_per_second
from bayeshead.geometry.rotations import ANGLE_NAMES
from bayeshead.models.pose_map import MonotonePoseMap, monotone_angles
from bayeshead.models.pose_regression import PoseRegression, shrink_factors, upsample_poses
from bayeshead.models.segments import group_label_sequences, group_segments, labels_to_prosody_rate, segment_labels
from bayeshead.models.vq import LBGQuantizer
from bayeshead.synthesis._options import KEY_STEP, METHODS, _check_alpha  # KEY_STEP also re-exported from here
from bayeshead.synthesis.trajectory import Trajectory, synthesize_pose_trajectory

DEFAULT_ALPHA = 0.5
"""Default noise attenuation of eq. 6 (see the module docstring)."""

REGRESSION_KEY_STEP = 10
"""Key-point spacing of ``method="regression"`` in 120 Hz frames: 12 key-points per second.
(The paper's 6 per second, :data:`KEY_STEP`, smooth the regression's output too much.)"""

REGRESSION_CLUSTER_SHRINK = (0.5, 1.0, 1.0)
"""Default ``cluster_shrink`` (pitch, yaw, roll): the pitch rows of the pose regression's cluster
corrections halved toward the pooled map (docs/method/model.md has the measurements)."""

REGRESSION_LATERAL_SIDE = False
"""Default ``lateral_side``: off. On, the pose regression gives yaw and roll a per-sentence side (the
sign of their accent-driven part), fitted by hard EM and drawn per take; measured on the protocol it
narrows the margin over the mismatched-prosody baseline (docs/method/model.md), so it is an option."""

REGRESSION_CLUSTER_WINDOW = 0
"""Default ``cluster_window``: the pose regression's cluster corrections see the current prosody
frame only, while the pooled map sees the whole window (docs/method/model.md has the measurements)."""

REGRESSION_MONOTONE = "pitch"
"""The default ``monotone`` of the regression method: the base pose's pitch goes through the
isotonic map of the recorded pitch on the predicted one (:mod:`bayeshead.models.pose_map`);
measured in docs/method/model.md."""


@dataclasses.dataclass(frozen=True, eq=False)
class Synthesis:
    """One synthesized take.

    Attributes
    ----------
    angles : ndarray (T, 3)
        Head motion (pitch, yaw, roll) in degrees at 120 Hz.
    clusters : ndarray (T,)
        Cluster of every 120 Hz frame (the decoded path, upsampled).
    clusters_60 : ndarray (T',)
        The decoded cluster path at the prosody rate.
    trajectory : Trajectory
        Intermediate signals: the base pose path Y (cluster means, or the
        regression's MMSE output), noisy Z, key frames.
    emotion : str
    alpha : float
    log_prob : float
        log score of the decoded path.
    """

    angles: np.ndarray
    clusters: np.ndarray
    clusters_60: np.ndarray
    trajectory: Trajectory
    emotion: str
    alpha: float
    log_prob: float

    @property
    def duration(self) -> float:
        return self.angles.shape[0] / MOTION_RATE


@dataclasses.dataclass(frozen=True, eq=False)
class BaseTrajectory:
    """The noise-free base of a synthesis: decoded path and base pose path.

    Attributes
    ----------
    clusters_60 : ndarray of int64 (T',)
        The MAP (Viterbi) cluster path at the prosody rate.
    clusters : ndarray of int64 (T,)
        That path at 120 Hz: whose covariances colour the noise.
    poses : ndarray (T, 3)
        ``Y`` in degrees at 120 Hz: the cluster means along the path
        (``method="paper"``) or the MMSE output of the pose regression held
        over each pair of frames (``method="regression"``).
    log_prob : float
        Log weight of the Viterbi path.
    """

    clusters_60: np.ndarray
    clusters: np.ndarray
    poses: np.ndarray
    log_prob: float


def utterance_summary(u) -> np.ndarray:
    """What identifies a training utterance (:meth:`HeadMotionSynthesizer.check_training_utterances`).

    ``[prosody frames, mean F0, mean energy, mean pitch angle]`` (raw units).
    """
    p = np.asarray(u.prosody, dtype=np.float64)
    return np.array([p.shape[0], p[:, 0].mean(), p[:, 1].mean(), np.asarray(u.motion, dtype=np.float64)[:, 0].mean()])


class HeadMotionSynthesizer:
    """Speech-driven, emotion-dependent head motion (paper Sec. V; see the module notes).

    Parameters
    ----------
    n_clusters : int
        Codebook size K (paper: 16).
    method : {"regression", "paper"}
        How the base pose follows the speech (module notes): the prosody
        regression weighted by the cluster posteriors (default), or the
        paper's cluster means along the Viterbi path.
    n_states, n_mixtures : int
        States and Gaussian components per state of each cluster HMM (paper: 2, 2).
    covariance_type : {"full", "diag"}
        Covariance of the emission components.
    alpha : float
        Default noise attenuation (eq. 6); 0 disables the noise.
    grammar_scale : float
        Weight of the bigram in decoding (1: the plain posterior).
    insertion : "auto", float or None
        Log weight added to the decoder at every cluster change (nats).
        ``"auto"``: fitted per emotion so that the Viterbi paths of the
        training sentences have, on average, the recordings' codebook
        segments per second. None (default): the method's choice, ``"auto"``
        for ``"regression"`` and 0 for ``"paper"``.
    key_step : int or None
        Key-point spacing in 120 Hz frames; None (default): the method's,
        :data:`REGRESSION_KEY_STEP` = 10 or the paper's :data:`KEY_STEP` = 20.
    window : int
        ``method="regression"``: half width ``w`` of the prosody window, in
        60 Hz frames (the window spans ``2 w + 1`` frames; 15: +-0.25 s).
    lam_global, lam_cluster : float
        ``method="regression"``: ridge penalties of the pooled map and of the
        per-cluster corrections (:class:`~bayeshead.models.pose_regression.PoseRegression`).
    min_cluster_frames : int
        ``method="regression"``: fewer frames of a cluster for an emotion ->
        that cluster uses the pooled map.
    cluster_shrink : float in [0, 1], three of them, or None
        ``method="regression"``: scale of the per-cluster corrections toward
        the pooled map (0: the pooled map alone, 1: as fitted; three numbers
        for pitch, yaw and roll apart; see
        :class:`~bayeshead.models.pose_regression.PoseRegression`). None
        (default): :data:`REGRESSION_CLUSTER_SHRINK`, the pitch corrections
        halved.
    cluster_window : int in [0, window] or None
        ``method="regression"``: half width of the frames the per-cluster
        corrections see (``cluster_half_width`` of
        :class:`~bayeshead.models.pose_regression.PoseRegression`). None
        (default): :data:`REGRESSION_CLUSTER_WINDOW`, the current frame only.
    prominence : sequence of float, or None
        ``method="regression"``: time constants (s) of the local-prominence
        features (:mod:`bayeshead.features.prominence`: F0 and energy minus
        their causal moving averages) added to every frame of the pose
        regression's window; the HMMs do not see them. ``()``: the prosody
        window alone. None (default):
        :data:`~bayeshead.features.prominence.DEFAULT_TIME_CONSTANTS`.
    lateral_side : bool or None
        ``method="regression"``: a per-sentence side for yaw and roll in the
        pose regression (``lateral_side`` of
        :class:`~bayeshead.models.pose_regression.PoseRegression`), drawn per
        synthesis (:meth:`draw_side`). None (default):
        :data:`REGRESSION_LATERAL_SIDE`, off.
    monotone : str, sequence of str, or None
        ``method="regression"``: the angles of the base pose that go through
        a monotone map onto the recorded angle, fitted per emotion on the
        training sentences by isotonic regression
        (:class:`~bayeshead.models.pose_map.MonotonePoseMap`): ``"none"``,
        ``"all"``, an angle name or a comma-separated list of them. Yaw and
        roll cannot be mapped with ``lateral_side``. None (default):
        :data:`REGRESSION_MONOTONE`, the pitch.
    pseudo_count : float
        Dirichlet pseudo-count of the bigram estimates.
    max_iter, tol : int, float
        Baum-Welch stopping rule.
    min_segments : int
        Fewer usable segments for an (emotion, cluster) -> pooled model.
    rng : Generator, int or None
        Seed of anything random in fitting (the current pipeline draws nothing
        in ``fit``; kept for a uniform interface).

    Attributes
    ----------
    means_, covariances_ : ndarray (K, 3), (K, 3, 3)
        Head-pose codebook (degrees).
    hmms_ : ClusterHMMSet
    bigram_ : BigramModel
    insertion_ : dict[str, float]
        The decoder's insertion term per emotion (nats per cluster change).
    segment_rate_, decoded_segment_rate_ : dict[str, float]
        Mean segments per second of the training sentences per emotion: the
        recordings' codebook segmentation, and the Viterbi paths at
        ``insertion_`` (empty for models saved before they were recorded).
    key_step_ : int
        The key-point spacing used (frames at 120 Hz).
    pose_regression_ : PoseRegression
        ``method="regression"`` only.
    pose_map_ : MonotonePoseMap or None
        ``method="regression"`` with a ``monotone`` angle; None otherwise.
    speaker_stats_ : dict[str, ProsodyStats]
    emotion_stats_ : dict[str, ProsodyStats]
        Raw prosody statistics of each emotion's training utterances (all
        speakers): where the live stream's running normalisation starts.
        Empty for model folders written before they were stored.
    emotions_ : tuple of str
    train_ids_ : tuple of str
        Utterances the model was fitted on (evaluation uses the others).
    train_summary_ : ndarray (n_train, 4) or None
        Per training utterance: prosody frames, mean F0, mean energy and
        mean pitch angle, which :meth:`check_training_utterances` compares
        with a corpus. None for model folders written before it was stored.
    """

    def __init__(
        self,
        n_clusters: int = 16,
        *,
        method: str = METHODS[0],
        n_states: int = 2,
        n_mixtures: int = 2,
        covariance_type: str = "full",
        alpha: float = DEFAULT_ALPHA,
        grammar_scale: float = 1.0,
        insertion: str | float | None = None,
        key_step: int | None = None,
        window: int = 15,
        lam_global: float = 10.0,
        lam_cluster: float = 3000.0,
        min_cluster_frames: int = 60,
        cluster_shrink: float | tuple | None = None,
        cluster_window: int | None = None,
        prominence=None,
        lateral_side: bool | None = None,
        monotone=None,
        pseudo_count: float = 0.5,
        max_iter: int = 100,
        tol: float = 1e-4,
        min_segments: int = 5,
        rng=None,
    ):
        self.n_clusters = n_clusters
        self.method = method
        self.n_states = n_states
        self.n_mixtures = n_mixtures
        self.covariance_type = covariance_type
        self.alpha = alpha
        self.grammar_scale = grammar_scale
        self.insertion = insertion
        self.key_step = key_step
        self.window = window
        self.lam_global = lam_global
        self.lam_cluster = lam_cluster
        self.min_cluster_frames = min_cluster_frames
        self.cluster_shrink = cluster_shrink
        self.cluster_window = cluster_window
        self.prominence = prominence
        self.lateral_side = lateral_side
        self.monotone = monotone
        self.pseudo_count = pseudo_count
        self.max_iter = max_iter
        self.tol = tol
        self.min_segments = min_segments
        self.rng = rng

    # -------------------------------------------------------------- options
    def _check_options(self) -> None:
        """Validate the method and its options (InputError naming the parameter)."""
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise InputError(f"method: expected one of {', '.join(repr(m) for m in METHODS)}, got {self.method!r}")
        _check_alpha(self.alpha)
        ins = self.insertion
        if not (ins is None or (isinstance(ins, str) and ins == "auto") or (_is_real(ins) and np.isfinite(ins))):
            raise InputError(
                f"insertion: expected 'auto', None (the method's default) or a finite log weight per cluster "
                f"change in nats, got {ins!r}"
            )
        if self.key_step is not None and not _is_int(self.key_step, 1):
            raise InputError(f"key_step: expected None (the method's default) or an integer >= 1 (frames at 120 Hz), got {self.key_step!r}")
        if not _is_int(self.window, 0):
            raise InputError(f"window: expected an integer >= 0 (half width in 60 Hz prosody frames), got {self.window!r}")
        for name in ("lam_global", "lam_cluster"):
            value = getattr(self, name)
            if not (_is_real(value) and np.isfinite(value) and value > 0):
                raise InputError(f"{name}: expected a finite ridge penalty > 0, got {value!r}")
        if not _is_int(self.min_cluster_frames, 1):
            raise InputError(f"min_cluster_frames: expected an integer >= 1 (60 Hz frames), got {self.min_cluster_frames!r}")
        if self.cluster_shrink is not None:
            shrink_factors(self.cluster_shrink)
        if self.cluster_window is not None and not (_is_int(self.cluster_window, 0) and self.cluster_window <= self.window):
            raise InputError(
                f"cluster_window: expected None (the method's default) or an integer in [0, window = {self.window}], "
                f"got {self.cluster_window!r}"
            )
        if self.prominence is not None:
            check_time_constants(self.prominence)
        if self.lateral_side is not None and not isinstance(self.lateral_side, (bool, np.bool_)):
            raise InputError(f"lateral_side: expected None (the method's default), True or False, got {self.lateral_side!r}")
        if self.monotone is not None:
            angles = monotone_angles(self.monotone)
            if self._method_lateral_side() and any(d > 0 for d in angles):
                raise InputError(
                    f"monotone: {self.monotone!r} maps yaw or roll, which lateral_side gives a per-sentence side; "
                    "expected 'none' or 'pitch' with lateral_side"
                )

    def _method_insertion(self):
        """``insertion`` with None resolved: "auto" or a float."""
        if self.insertion is None:
            return "auto" if self.method == "regression" else 0.0
        return self.insertion if isinstance(self.insertion, str) else float(self.insertion)

    def _method_cluster_shrink(self) -> float | tuple[float, float, float]:
        """``cluster_shrink`` with None resolved (one float, or three for pitch, yaw, roll)."""
        if self.cluster_shrink is None:
            return REGRESSION_CLUSTER_SHRINK
        return float(self.cluster_shrink) if _is_real(self.cluster_shrink) else shrink_factors(self.cluster_shrink)

    def _method_lateral_side(self) -> bool:
        """``lateral_side`` with None resolved: :data:`REGRESSION_LATERAL_SIDE` (off) for the regression method, never for the paper's."""
        if self.method != "regression":
            return False
        return REGRESSION_LATERAL_SIDE if self.lateral_side is None else bool(self.lateral_side)

    def _method_monotone(self) -> tuple[int, ...]:
        """``monotone`` with None resolved: the mapped angles' indices (always ``()`` for the paper's method)."""
        if self.method != "regression":
            return ()
        return monotone_angles(REGRESSION_MONOTONE if self.monotone is None else self.monotone)

    def _method_cluster_window(self) -> int:
        """``cluster_window`` with None resolved (never wider than ``window``)."""
        return min(REGRESSION_CLUSTER_WINDOW, int(self.window)) if self.cluster_window is None else int(self.cluster_window)

    def _method_prominence(self) -> tuple[float, ...]:
        """``prominence`` with None resolved: the time constants (s), ``()`` for none (always ``()`` for the paper's method)."""
        if self.method != "regression":
            return ()
        return DEFAULT_TIME_CONSTANTS if self.prominence is None else check_time_constants(self.prominence)

    def _regression_input(self, z) -> np.ndarray:
        """The pose regression's frames: normalised prosody, with the prominence features if the method has them."""
        return with_prominence(z, self._method_prominence())

    def _method_key_step(self) -> int:
        if self.key_step is None:
            return REGRESSION_KEY_STEP if self.method == "regression" else KEY_STEP
        return int(self.key_step)

    # ------------------------------------------------------------------ fit
    def fit(self, corpus: Corpus, *, progress=None, n_jobs: int | None = None) -> "HeadMotionSynthesizer":
        """Learn codebook, HMMs, bigram, insertion term (and pose regression) from ``corpus``.

        Every utterance needs prosody; the motion is the training target.

        Parameters
        ----------
        corpus : Corpus
        progress : callable(str) or None
            Called with a short message at each stage (the CLI prints them).
        n_jobs : int or None
            joblib workers for the per-(emotion, cluster) HMMs, the bulk of
            the fit (joblib's convention: None is 1 unless set by
            ``joblib.parallel_config``; -1 is all cores). How the fit runs,
            not what it learns: the model is bit-identical for every value
            (see :meth:`ClusterHMMSet.fit`), so, like ``progress``, it is an
            argument of ``fit`` and is not stored with the model.
        """
        say = progress or (lambda msg: None)
        self._check_options()
        n_jobs = check_n_jobs(n_jobs)
        if len(corpus) == 0:
            raise InputError("corpus: no utterances to fit on")
        missing = [u.utterance_id for u in corpus if not u.has_prosody]
        if missing:
            raise InputError(
                f"corpus: {len(missing)} utterance(s) have no prosody (first: {missing[0]}); "
                "import them with audio so prosody is extracted"
            )
        say(f"codebook: LBG with K={self.n_clusters} on {sum(u.motion.shape[0] for u in corpus)} frames")
        frames = np.concatenate([u.motion for u in corpus])
        vq = LBGQuantizer(self.n_clusters, rng=self.rng).fit(frames)
        self.means_ = vq.means_.copy()
        self.covariances_ = vq.covariances_.copy()
        self.speaker_stats_ = {
            spk: prosody_stats([u.prosody for u in corpus if u.speaker == spk]) for spk in corpus.speakers
        }
        self.emotion_stats_ = {e: prosody_stats([u.prosody for u in corpus if u.emotion == e]) for e in corpus.emotions}
        prosody, segs, emos = [], [], []
        for u in corpus:
            seg = self._segment(u)
            prosody.append(normalize(u.prosody[: seg.n_frames], self.speaker_stats_[u.speaker]))
            segs.append(seg)
            emos.append(u.emotion)
        groups = group_segments(prosody, segs, emos)
        n_seg = sum(len(s) for s in segs)
        how = "Baum-Welch" if n_jobs in (None, 1) else f"Baum-Welch, n_jobs={n_jobs}"
        say(f"HMMs: {len(corpus.emotions)} emotions x {self.n_clusters} clusters on {n_seg} segments ({how})")
        self.hmms_ = ClusterHMMSet(
            self.n_states,
            self.n_mixtures,
            self.covariance_type,
            max_iter=self.max_iter,
            tol=self.tol,
            min_segments=self.min_segments,
            rng=self.rng,
        ).fit(groups, n_clusters=self.n_clusters, n_jobs=n_jobs)
        say("bigram: cluster transitions per emotion")
        self.bigram_ = BigramModel(self.pseudo_count).fit(group_label_sequences(segs, emos), n_clusters=self.n_clusters)
        self.emotions_ = tuple(e for e in EMOTIONS if e in self.hmms_.emotions_)
        self.train_ids_ = tuple(corpus.ids)
        self.train_summary_ = np.stack([utterance_summary(u) for u in corpus])
        self.key_step_ = self._method_key_step()
        self._fit_insertion(prosody, segs, emos, say)
        self.__dict__.pop("pose_regression_", None)
        if self.method == "regression":
            say(f"pose regression: +-{self.window} prosody frames -> pose, per emotion and cluster")
            self.pose_regression_ = PoseRegression(
                half_width=self.window, lam_global=self.lam_global, lam_cluster=self.lam_cluster,
                min_frames=self.min_cluster_frames, cluster_shrink=self._method_cluster_shrink(),
                cluster_half_width=self._method_cluster_window(), lateral_side=self._method_lateral_side(),
            ).fit(
                [self._regression_input(z) for z in prosody],
                [motion_at_prosody_rate(u.motion)[: seg.n_frames] for u, seg in zip(corpus, segs)],
                [np.repeat(seg.labels, seg.lengths) for seg in segs],
                emos,
                n_clusters=self.n_clusters,
            )
        self.pose_map_ = None
        angles = self._method_monotone()
        if angles:
            say(f"monotone map: {', '.join(ANGLE_NAMES[d] for d in angles)} per emotion, recorded on predicted (isotonic)")
            predicted = []
            for z, e in zip(prosody, emos):
                gamma = self.composite(e).forward_backward(self.hmms_.emission_log_likelihood(z, e)).cluster_posteriors
                predicted.append(self.pose_regression_.predict_weighted(self._regression_input(z), e, gamma))
            recorded = [motion_at_prosody_rate(u.motion)[: seg.n_frames] for u, seg in zip(corpus, segs)]
            self.pose_map_ = MonotonePoseMap(angles).fit(predicted, recorded, emos)
        return self

    def _fit_insertion(self, prosody, segs, emos, say) -> None:
        """``insertion_`` and the segment rates, per emotion, on the training sentences."""
        setting = self._method_insertion()
        self._composites = {}
        self.insertion_, self.segment_rate_, self.decoded_segment_rate_ = {}, {}, {}
        if setting == "auto":
            say("insertion: per emotion, Viterbi segments per second = the recordings' on the training sentences")
        for e in self.emotions_:
            mine = [i for i, x in enumerate(emos) if x == e and segs[i].n_frames > 0]
            if not mine:
                self.insertion_[e] = 0.0 if setting == "auto" else float(setting)
                continue
            ems = [self.hmms_.emission_log_likelihood(prosody[i], e) for i in mine]
            target = float(np.mean([len(segs[i]) / (segs[i].n_frames / PROSODY_RATE) for i in mine]))
            self.segment_rate_[e] = target
            if setting == "auto":
                res = fit_insertion(self.composite(e), ems, target, rate=PROSODY_RATE)
                self.insertion_[e], self.decoded_segment_rate_[e] = res.insertion, res.rate
            else:
                self.insertion_[e] = float(setting)
                comp = dataclasses.replace(self.composite(e), insertion=float(setting))
                self.decoded_segment_rate_[e] = float(
                    np.mean([segments_per_second(comp.viterbi(em).clusters, rate=PROSODY_RATE) for em in ems])
                )
        self._composites = {}  # built without the insertion term while it was fitted

    # ------------------------------------------------------------- helpers
    def _segment(self, u):
        """Codebook segmentation of an utterance's recorded motion at 60 Hz (trimmed to its prosody)."""
        labels = np.argmin(cdist(u.motion, self.means_, "sqeuclidean"), axis=1)  # as LBGQuantizer.predict
        labels60 = labels_to_prosody_rate(labels)
        if u.has_prosody:
            if abs(labels60.shape[0] - u.prosody.shape[0]) > 1:
                raise InputError(
                    f"utterance {u.utterance_id}: {u.prosody.shape[0]} prosody frames for "
                    f"{u.motion.shape[0]} motion frames; expected ceil(T/2) = {labels60.shape[0]}"
                )
            labels60 = labels60[: u.prosody.shape[0]]
        return segment_labels(labels60)

    def label_sequences(self, utterances) -> dict[str, list[np.ndarray]]:
        """Segment-label sequences of recorded motion under the codebook, by emotion.

        On the training utterances these are exactly the sequences the bigram counted.
        """
        if not hasattr(self, "means_"):
            raise BayesheadError("HeadMotionSynthesizer: not fitted yet; call fit(corpus) or load(path)")
        out: dict[str, list[np.ndarray]] = {}
        for u in utterances:
            out.setdefault(u.emotion, []).append(self._segment(u).labels)
        return {e: out[e] for e in EMOTIONS if e in out}

    def _check_fitted(self):
        if not hasattr(self, "hmms_"):
            raise BayesheadError("HeadMotionSynthesizer: not fitted yet; call fit(corpus) or load(path)")

    def check_training_utterances(self, utterances) -> None:
        """Refuse utterances that carry a training id but are not the ones the model was fitted on.

        :func:`~bayeshead.evaluation.evaluate.evaluate` and the calibration
        tell the training sentences from the held-out ones by their ids, and
        every synthetic corpus (whatever its seed) has the same ids: a model
        fitted on one corpus would otherwise be evaluated or calibrated on
        another without a word. Each utterance whose id is in
        ``train_ids_`` must match :attr:`train_summary_` (frame count
        exactly, means to 1e-6 relative: a corpus stored on another machine
        differs in the last bits). Models without a summary check nothing.

        Raises
        ------
        InputError
            Naming the first utterance that differs.
        """
        self._check_fitted()
        summary = getattr(self, "train_summary_", None)
        if summary is None:
            return
        index = {uid: i for i, uid in enumerate(self.train_ids_)}
        for u in utterances:
            i = index.get(u.utterance_id)
            if i is None or not u.has_prosody:
                continue
            got = utterance_summary(u)
            if got[0] != summary[i, 0] or not np.allclose(got[1:], summary[i, 1:], rtol=1e-6, atol=1e-9):
                raise InputError(
                    f"corpus: utterance {u.utterance_id} has a training id of the model but is not the utterance it was "
                    f"fitted on ({got[0]:.0f} prosody frames, mean F0 {got[1]:.6g}, energy {got[2]:.6g}, pitch "
                    f"{got[3]:.6g}; fitted on {summary[i, 0]:.0f}, {summary[i, 1]:.6g}, {summary[i, 2]:.6g}, "
                    f"{summary[i, 3]:.6g}): evaluate and calibrate need the corpus the model was fitted on"
                )

    def _emotion(self, emotion) -> str:
        self._check_fitted()
        name = normalize_emotion(emotion, where="emotion")
        if name not in self.emotions_:
            raise InputError(f"emotion: the model has no {name!r} models; it was fitted on {', '.join(self.emotions_)}")
        return name

    def composite(self, emotion) -> CompositeHMM:
        """The composite HMM of one emotion (docs/method/model.md), in float64, with its insertion term."""
        e = self._emotion(emotion)
        if e not in self._composites:
            i = self.hmms_.emotion_index(e)
            trans = np.asarray(self.hmms_.log_transmat_[i], dtype=np.float64)
            exit_ = np.asarray(self.hmms_.log_exit_[i], dtype=np.float64)
            log_initial, log_bigram = self._restricted_grammar(e)
            # a cluster with no allowed successor (an emotion seen in one cluster only) cannot be left:
            # its model gets no exit, the path stays in it
            exit_ = np.where(np.all(log_bigram == -np.inf, axis=1)[:, None], -np.inf, exit_)
            # renormalise each state's outgoing mass (transitions + exit) exactly in float64
            total = np.logaddexp(np.logaddexp.reduce(trans, axis=-1), exit_)
            self._composites[e] = CompositeHMM(
                log_initial=log_initial,
                log_start=np.asarray(self.hmms_.log_start_[i], dtype=np.float64),
                log_transmat=trans - total[..., None],
                log_exit=exit_ - total,
                log_bigram=log_bigram,
                grammar_scale=float(self.grammar_scale),
                insertion=float(getattr(self, "insertion_", {}).get(e, 0.0)),
            )
        return self._composites[e]

    def support(self, emotion) -> np.ndarray:
        """Clusters the emotion visited in training, a boolean mask (K,).

        The paper builds an HMM only where an emotion has data; bayeshead keeps
        a (pooled) model for every cluster, but decoding for an emotion is
        restricted to the head poses that emotion was seen in, so the
        Dirichlet pseudo-counts of the bigram do not send, say, neutral speech
        to poses only anger used.
        """
        e = self._emotion(emotion)
        i = self.bigram_.emotions_.index(e)
        counts = self.bigram_.counts_[i]
        return (counts.sum(axis=0) + counts.sum(axis=1) + self.bigram_.initial_counts_[i]) > 0

    def _restricted_grammar(self, e: str) -> tuple[np.ndarray, np.ndarray]:
        """Initial and bigram log probabilities renormalised on the emotion's support."""
        keep = self.support(e)
        init = np.where(keep, np.exp(self.bigram_.log_initial(e)), 0.0)
        big = np.exp(self.bigram_.log_transmat(e)) * keep[None, :]
        with np.errstate(divide="ignore"):
            log_init = np.log(init / init.sum())
            rows = big.sum(axis=1, keepdims=True)
            log_big = np.log(np.divide(big, rows, out=np.zeros_like(big), where=rows > 0))
        np.fill_diagonal(log_big, -np.inf)  # a new segment changes cluster
        return log_init, log_big

    def normalize_prosody(self, prosody, *, speaker: str | None = None) -> np.ndarray:
        """z-normalise prosody with the speaker's training statistics, or its own if unknown."""
        p = np.asarray(prosody, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != len(PROSODY_FEATURES) or p.shape[0] == 0:
            raise InputError(f"prosody: expected shape (T, {len(PROSODY_FEATURES)}) with T >= 1, got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise InputError("prosody: contains NaN or inf values")
        self._check_fitted()
        stats = self.speaker_stats_.get(speaker) if speaker is not None else None
        if stats is None:
            stats = prosody_stats([p])
        return normalize(p, stats)

    def emission_log_likelihood(self, prosody, emotion, *, speaker=None) -> np.ndarray:
        """(T', K, S) emission log densities of the normalised prosody."""
        e = self._emotion(emotion)
        return self.hmms_.emission_log_likelihood(self.normalize_prosody(prosody, speaker=speaker), e)

    # ----------------------------------------------------------- synthesis
    def decode(self, prosody, emotion, *, speaker=None):
        """MAP cluster path (Viterbi on the composite HMM) at 60 Hz; a DecodeResult."""
        e = self._emotion(emotion)
        return self.composite(e).viterbi(self.emission_log_likelihood(prosody, e, speaker=speaker))

    def base_trajectory(self, prosody, emotion, *, speaker=None, n_frames=None) -> BaseTrajectory:
        """The noise-free base of :meth:`synthesize`: Viterbi path and base pose path ``Y``.

        Parameters
        ----------
        prosody : array_like (T', 6)
            Prosody at 60 Hz (not normalised).
        emotion : str
        speaker : str, optional
            As in :meth:`synthesize`.
        n_frames : int >= 1, optional
            Length at 120 Hz (default ``2 T'``); the path is cut, or its last
            frame held.

        Returns
        -------
        BaseTrajectory
        """
        e = self._emotion(emotion)
        z = self.normalize_prosody(prosody, speaker=speaker)
        n = 2 * z.shape[0] if n_frames is None else n_frames
        if not _is_int(n, 1):
            raise InputError(f"n_frames: expected an integer >= 1, got {n_frames!r}")
        return self._base(z, e, int(n))

    def _base(self, z, e, n_frames, log_em=None, engine: str = "auto", side=None) -> BaseTrajectory:
        """:meth:`base_trajectory` from normalised prosody ``z`` (and its emissions, if at hand)."""
        if log_em is None:
            log_em = self.hmms_.emission_log_likelihood(z, e)
        comp = self.composite(e)
        dec = comp.viterbi(log_em, engine=engine)
        path = upsample_path(dec.clusters, n_frames)
        if self.method == "paper":
            poses = self.means_[path]
        else:
            gamma = comp.forward_backward(log_em, engine=engine).cluster_posteriors
            poses = self.pose_regression_.predict_weighted(self._regression_input(z), e, gamma, side=side)
            poses = upsample_poses(self._map_poses(poses, e), n_frames)
        return BaseTrajectory(dec.clusters, path, poses, float(dec.log_prob))

    def cluster_poses(self, prosody, emotion, clusters_60, *, speaker=None) -> np.ndarray:
        """The base pose along given cluster paths at 60 Hz: ``E[y_t | x_t, c_t]``, or ``mu_{c_t}`` (paper).

        Parameters
        ----------
        prosody : array_like (T', 6)
            Prosody at 60 Hz (not normalised).
        emotion : str
        clusters_60 : array_like of int, shape (..., T')
            Cluster paths (e.g. posterior draws of the composite HMM).
        speaker : str, optional

        Returns
        -------
        ndarray (..., T', 3)
            Degrees at 60 Hz.
        """
        e = self._emotion(emotion)
        return self._cluster_poses(self.normalize_prosody(prosody, speaker=speaker), e, clusters_60)

    def _cluster_poses(self, z, e, clusters_60, sides=None) -> np.ndarray:
        c = np.asarray(clusters_60)
        if c.ndim < 1 or c.shape[-1] != z.shape[0] or not np.issubdtype(c.dtype, np.integer) or (
            c.size and (c.min() < 0 or c.max() >= self.n_clusters)
        ):
            raise InputError(
                f"clusters_60: expected integer labels in [0, {self.n_clusters - 1}] of shape (..., {z.shape[0]}), "
                f"got shape {c.shape} of dtype {c.dtype}"
            )
        if self.method == "paper":
            return self.means_[c]
        x = self._regression_input(z)
        frames = np.arange(z.shape[0])
        if sides is None:
            per = self.pose_regression_.predict(x, e)  # (T', K, 3)
            return self._map_poses(per[frames, c], e)
        # one side (pitch, yaw, roll of +-1) per path: paths (n, T'), sides (n, 3)
        sides = np.asarray(sides, dtype=np.float64)
        out = np.empty((*c.shape, 3))
        for row in np.unique(sides, axis=0):
            sel = np.all(sides == row, axis=1)
            out[sel] = self.pose_regression_.predict(x, e, side=row)[frames, c[sel]]
        return self._map_poses(out, e)

    def _map_poses(self, poses: np.ndarray, e: str) -> np.ndarray:
        """The regression's poses (..., 3) through the monotone map of emotion ``e`` (unchanged without one)."""
        pose_map = getattr(self, "pose_map_", None)
        return poses if pose_map is None else pose_map.apply(poses, e)

    def draw_side(self, emotion, rng=None):
        """A sentence's lateral side (pitch, yaw, roll of +-1) from its posterior predictive; None without one.

        The pose regression's yaw and roll have a per-sentence side
        (``lateral_side``); the prosody does not tell it, so a take draws it
        with the probability of :meth:`PoseRegression.side_probability
        <bayeshead.models.pose_regression.PoseRegression.side_probability>`.
        """
        e = self._emotion(emotion)
        reg = getattr(self, "pose_regression_", None)
        if reg is None or not reg.lateral_side:
            return None
        return reg.draw_sides(e, rng)

    def synthesize(
        self, prosody, emotion, *, speaker=None, alpha=None, n_frames=None, rng=None, engine: str = "auto", side=None
    ) -> Synthesis:
        """Head motion for one utterance: the deterministic base path plus colored noise.

        Parameters
        ----------
        prosody : array_like (T', 6)
            Prosody at 60 Hz in the units of :data:`PROSODY_FEATURES` (not normalised).
        emotion : str
        speaker : str, optional
            A training speaker (its normalisation statistics are used), else the
            utterance is normalised with its own statistics.
        alpha : float, optional
            Noise attenuation; default the model's ``alpha``.
        n_frames : int, optional
            Output length at 120 Hz (default ``2 T'``).
        rng : Generator, int or None
            Seed of the colored noise (irrelevant when alpha = 0) and of the
            lateral side (models with ``lateral_side``).
        engine : {"auto", "numba", "numpy"}
            The loops of the decoder (:meth:`CompositeHMM.viterbi
            <bayeshead.models.composite.CompositeHMM.viterbi>`) and of SQUAD:
            ``"auto"`` compiles them with numba when it is installed. Both
            give the same output to rounding; numpy never imports numba,
            which spares the memory of its compiler (about 100 MB) and is as
            fast on short utterances, numba is faster on long ones (about
            1.5 times on 30 minutes of audio).
        side : two (yaw, roll) or three +-1, optional
            The sentence's lateral side (models with ``lateral_side``): None
            draws it from ``rng`` (:meth:`draw_side`), before the noise.
        """
        e = self._emotion(emotion)
        a = _check_alpha(self.alpha if alpha is None else alpha)
        z = self.normalize_prosody(prosody, speaker=speaker)
        n = self._check_n_frames(n_frames, z.shape[0])
        gen = as_generator(rng)
        if side is None:
            side = self.draw_side(e, gen)
        base = self._base(z, e, n, engine=engine, side=side)
        traj = synthesize_pose_trajectory(
            base.poses, base.clusters, self.covariances_, alpha=a, step=self.key_step_, rng=gen,
            return_intermediate=True, engine=engine,
        )
        return Synthesis(traj.angles, base.clusters, base.clusters_60, traj, e, a, base.log_prob)

    @staticmethod
    def _check_n_frames(n_frames, t60: int) -> int:
        """The output length at 120 Hz: ``2 T'`` by default, else within 2 frames of it."""
        n = 2 * t60 if n_frames is None else int(n_frames)
        if n < 1 or abs(n - 2 * t60) > 2:
            raise InputError(f"n_frames: {n} does not match {t60} prosody frames (expected about {2 * t60})")
        return n

    def sample(self, prosody, emotion, n_takes: int = 1, rng=None, **kwargs):
        """Several takes for one utterance (see :func:`bayeshead.bayes.sampler.sample_takes`)."""
        from bayeshead.bayes.sampler import sample_takes

        return sample_takes(self, prosody, emotion, n_takes, rng=rng, **kwargs)

    def synthesize_wav(self, wav, emotion, **kwargs) -> Synthesis:
        """Head motion for a WAV file: Praat prosody, then :meth:`synthesize`.

        The output lasts as long as the audio (``round(duration * 120)`` frames).
        """
        from bayeshead.features.long_audio import wav_motion_frames, wav_prosody

        n, n60 = wav_motion_frames(wav)
        pro = wav_prosody(wav, n_frames=n60)  # long files chunk by chunk (bayeshead.features.long_audio)
        return self.synthesize(pro.features, emotion, n_frames=n, **kwargs)

    # ------------------------------------------------------------- storage
    def _settings(self) -> dict:
        return {
            "n_clusters": int(self.n_clusters),
            "method": str(self.method),
            "n_states": int(self.n_states),
            "n_mixtures": int(self.n_mixtures),
            "covariance_type": str(self.covariance_type),
            "alpha": float(self.alpha),
            "grammar_scale": float(self.grammar_scale),
            "insertion": self.insertion if self.insertion is None or isinstance(self.insertion, str) else float(self.insertion),
            "key_step": None if self.key_step is None else int(self.key_step),
            "window": int(self.window),
            "lam_global": float(self.lam_global),
            "lam_cluster": float(self.lam_cluster),
            "min_cluster_frames": int(self.min_cluster_frames),
            "cluster_shrink": _json_shrink(self._method_cluster_shrink()),
            "cluster_window": self._method_cluster_window(),
            "prominence": [float(t) for t in self._method_prominence()],
            "lateral_side": self._method_lateral_side(),
            "monotone": [ANGLE_NAMES[d] for d in self._method_monotone()],
            "pseudo_count": float(self.pseudo_count),
            "max_iter": int(self.max_iter),
            "tol": float(self.tol),
            "min_segments": int(self.min_segments),
        }

    def to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]:
        """(JSON-ready metadata, plain arrays) describing the fitted model."""
        from bayeshead.synthesis._model_arrays import model_to_arrays

        return model_to_arrays(self)

    @classmethod
    def from_arrays(cls, meta: dict, arrays: dict) -> "HeadMotionSynthesizer":
        """Rebuild a fitted synthesizer from :meth:`to_arrays` output.

        A model folder of format version 1 (written before the methods
        existed) has no ``method`` setting: it is the paper's method, without
        insertion term, and loads as ``method="paper"``.
        """
        from bayeshead.synthesis._model_arrays import model_from_arrays

        return model_from_arrays(cls, meta, arrays)

    def save(self, path, *, force: bool = False) -> Path:
        """Write the model folder (``model.json`` + ``arrays.npz``) atomically."""
        from bayeshead._io import atomic_dir
        from bayeshead.models.store import write_model_dir

        meta, arrays = self.to_arrays()
        path = Path(path)
        with atomic_dir(path, force=force) as tmp:
            self.model_id_ = write_model_dir(tmp, meta, arrays)
        return path

    @classmethod
    def load(cls, path) -> "HeadMotionSynthesizer":
        """Read a model folder written by :meth:`save` (data only; versions checked)."""
        from bayeshead.models.store import read_model_dir

        meta, arrays = read_model_dir(path)
        self = cls.from_arrays(meta, arrays)
        self.model_id_ = meta["model_id"]
        return self

    def __repr__(self) -> str:
        fitted = f", fitted on {len(self.train_ids_)} utterances" if hasattr(self, "train_ids_") else ""
        return f"HeadMotionSynthesizer(n_clusters={self.n_clusters}, method={self.method!r}, alpha={self.alpha}{fitted})"


def model_summary(model: HeadMotionSynthesizer) -> str:
    """A few lines describing a fitted model (fallbacks, segments, iterations, insertion, segment rates)."""
    h = model.hmms_
    lines = [repr(model), f"  key-points every {model.key_step_} frames ({MOTION_RATE / model.key_step_:g} per second)"]
    from bayeshead.models.cluster_hmm import FALLBACK_KINDS

    for i, e in enumerate(h.emotions_):
        fb = np.bincount(h.fallback_[i].astype(int), minlength=len(FALLBACK_KINDS))
        line = (
            f"  {e:<10} segments {int(h.n_segments_[i].sum()):>5}  own/pooled/broad models "
            f"{fb[0]}/{fb[1]}/{fb[2]}  EM iterations <= {int(h.n_iter_[i].max())}"
        )
        if e in model.insertion_:
            line += f"  insertion {model.insertion_[e]:+.2f}"
        if e in model.segment_rate_ and e in model.decoded_segment_rate_:
            line += f"  segments/s decoded {model.decoded_segment_rate_[e]:.2f} vs recorded {model.segment_rate_[e]:.2f}"
        lines.append(line)
    pose_map = getattr(model, "pose_map_", None)
    if pose_map is not None:
        knots = ", ".join(f"{e} {sum(kx.size for _, kx, _ in pose_map.knots(e))}" for e in pose_map.emotions_)
        lines.append(f"  monotone map of {', '.join(ANGLE_NAMES[d] for d in pose_map.angles)}: knots {knots}")
    return "\n".join(lines)


def _json_shrink(value):
    """A resolved ``cluster_shrink`` for model.json: a number, or a list of three."""
    return value if isinstance(value, float) else [float(v) for v in value]


def _is_real(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Real)


def _is_int(value, minimum: int) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Integral) and value >= minimum
