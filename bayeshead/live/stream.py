"""Live head motion: audio blocks in, head poses out with a bounded delay (DESIGN §11).

:class:`HeadMotionStream` runs the synthesizer's pipeline incrementally:
prosody (:mod:`bayeshead.live._prosody`), fixed-lag decoding and the base
pose (:mod:`bayeshead.live._decoder`), colored noise and SQUAD
(:mod:`bayeshead.live._trajectory`). All work happens at absolute audio
positions, every :data:`HOP_S` of audio (and once at :meth:`~HeadMotionStream.flush`),
never at block boundaries, so the poses are bit-identical however the audio
is cut into blocks. Most steps have nothing to do (a Praat run makes two
60 Hz frames final every 33 ms): a push skips them
(:meth:`~bayeshead.live._prosody.LiveProsody.next_work`), and at the default
lookahead the frames of a run are decoded and posed together
(:meth:`~bayeshead.live._decoder.FixedLagDecoder.step_many`).

Delay budget (worst case, seconds), :attr:`HeadMotionStream.delay`::

    hop (0.01) + F0 (0.04, two frames per Praat run) + derivatives (2 / 60)
        + lookahead (L / 60) + SQUAD (2 key_step / 120)

SQUAD between key-points ``i`` and ``i + 1`` needs key ``i + 2``, so the
first frame of an interval waits two key steps for it: with the regression
method's key step of 10 frames that is 167 ms, with the paper's 20 frames
333 ms. The energy window (12.5 ms) is hidden by the F0's wait.
The default lookahead is the largest whole number of 60 Hz frames that keeps
the delay within :data:`DELAY_TARGET_S` (0 frames for ``key_step`` 10, so the
decoder filters and the regression window holds frame ``t`` beyond ``t``);
pass ``lookahead`` to trade delay for agreement with the offline output.

Amplitude gains are applied about a running centre: the running mean of the
un-scaled output, started at the model's mean pose with weight
:data:`CENTER_PRIOR_FRAMES` (offline :func:`apply_amplitude` uses the
sentence mean, which a stream cannot know).
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import warnings

import numpy as np
from scipy.linalg.blas import ddot as _ddot

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead._random import as_generator
from bayeshead.bayes.sampler import MODES
from bayeshead.data.corpus import MOTION_RATE, PROSODY_FEATURES, PROSODY_RATE
from bayeshead.features.prominence import RunningProminence
from bayeshead.features.prosody import _positive_hz, _sex_range
from bayeshead.live._decoder import FixedLagDecoder
from bayeshead.live._prosody import (
    DEFAULT_RANGE, DERIVATIVE_FRAMES, F0_WAIT_S, PRAAT_FRAME_CHOICES, PRAAT_FRAMES, LiveProsody, _History, start_stats,
)
from bayeshead.live._trajectory import LiveTrajectory
from bayeshead.models._composite_kernels import use_numba
from bayeshead.synthesis._options import _check_alpha

N_PROSODY = len(PROSODY_FEATURES)  # the HMMs' columns of the stream's frames (the pose regression's may have more)

HOP_S = 0.01
"""Audio between two processing steps (s): one Praat run, the frames it makes final."""
DELAY_TARGET_S = 0.25
MAX_LOOKAHEAD_S = 2.0
CENTER_PRIOR_FRAMES = 120
"""Weight (120 Hz frames) of the model's mean pose in the running centre of the gains."""

__all__ = ["HeadMotionStream", "Poses"]


@dataclasses.dataclass(frozen=True, eq=False)
class Poses:
    """Head poses output by one call.

    Attributes
    ----------
    times : ndarray (n,)
        ``frame / 120`` in seconds from the start of the audio.
    angles : ndarray (n, 3)
        (pitch, yaw, roll) in degrees.
    clusters : ndarray of int64 (n,)
        Cluster of each frame (the decoded path).
    """

    times: np.ndarray
    angles: np.ndarray
    clusters: np.ndarray

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def frames(self) -> np.ndarray:
        return np.rint(self.times * MOTION_RATE).astype(np.int64)

    @classmethod
    def empty(cls) -> "Poses":
        return cls(np.empty(0), np.empty((0, 3)), np.empty(0, dtype=np.int64))

    @classmethod
    def concatenate(cls, parts) -> "Poses":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("times", "angles", "clusters")))


_NO_POSES = Poses.empty()  # what most pushes return (shared: its arrays are empty)


def _check_gains(gains, name="gains") -> np.ndarray:
    g = np.broadcast_to(np.asarray(gains, dtype=float), (3,)) if np.ndim(gains) == 0 else np.asarray(gains, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g < 0):
        raise InputError(f"{name}: expected a gain >= 0 or three (pitch, yaw, roll), got {np.asarray(gains).tolist()}")
    return np.array(g, dtype=float)


def _check_seconds(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
        raise InputError(f"{name}: expected a finite duration >= 0 in seconds, got {value!r}")
    return float(value)


def stream_lag(model, sample_rate: int, lookahead: float | None = None) -> tuple[int, float]:
    """(lookahead in 60 Hz frames, the fixed part of the delay in s) of a stream on ``model``.

    ``lookahead`` None: the largest lag that keeps the delay within
    :data:`DELAY_TARGET_S`.
    """
    step = int(model.key_step_)
    hop = max(1, int(round(HOP_S * sample_rate)))
    fixed = hop / sample_rate + F0_WAIT_S + DERIVATIVE_FRAMES / PROSODY_RATE + 2 * step / MOTION_RATE
    if lookahead is None:
        return max(0, int(math.floor((DELAY_TARGET_S - fixed) * PROSODY_RATE + 1e-9))), fixed
    if isinstance(lookahead, bool) or not isinstance(lookahead, numbers.Real) or not 0 <= lookahead <= MAX_LOOKAHEAD_S:
        raise InputError(f"lookahead: expected seconds in [0, {MAX_LOOKAHEAD_S:g}], got {lookahead!r}")
    return int(round(float(lookahead) * PROSODY_RATE)), fixed


class HeadMotionStream:
    """Speech audio in blocks -> head poses at 120 Hz with a bounded delay.

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    emotion : str
    sample_rate : int
        Hz of the pushed samples.
    lookahead : float, optional
        Prosody lookahead of the decoder (fixed lag) and of the regression
        window, seconds in [0, 2] (rounded to 60 Hz frames). Default: the
        largest that keeps :attr:`delay` within 0.25 s (see the module notes).
    mode : {"map", "posterior"}
        Fixed-lag MAP decisions and the MMSE base pose, or a path drawn
        from the fixed-lag posterior (and the pose along it).
    alpha : float, optional
        Noise attenuation; default the calibration's draw, else the model's.
    calibration : Calibration, optional
        One theta = (alpha, gains) drawn per emotion from its posterior draws.
    gains : float or (3,), optional
        User amplitude (pitch, yaw, roll), composed with calibrated gains.
    pitch_floor, pitch_ceiling : float, optional
        Pitch range in Hz; default from ``sex``, else 75-500 Hz.
    sex : {"female", "male"}, optional
    rng : Generator, int or None
        Noise (one standard normal triple per 120 Hz frame, in frame order,
        as :meth:`HeadMotionSynthesizer.synthesize` draws it); the path and
        theta draws come from generators spawned from it.
    engine : {"numpy", "numba"}, default "numpy"
        Recursions of the decoder and SQUAD. A stream works one frame at a
        time, where compiled loops gain little; "numpy" never imports numba
        and LLVM, which keeps the process about 100 MB smaller. The two
        engines agree to rounding (~1e-14 deg), not bit for bit.
    side : two (yaw, roll) or three +-1, optional
        The utterance's lateral side, for a model fitted with
        ``lateral_side``: None draws one per utterance (at the start and at
        every :meth:`reset`) from ``rng`` before any noise, as
        :meth:`HeadMotionSynthesizer.synthesize` does; the drawn side is
        :attr:`side`. Models without a side ignore it (:attr:`side` None).
    compensation : StreamCompensation, optional
        Gains that scale the base pose about the emotion's mean pose to the
        offline amplitude (:mod:`bayeshead.live.compensation`), measured
        for this model at this lookahead and ``praat_frames``; emotions it
        does not hold are left unscaled.
    praat_frames : {1, 2}, default 2
        60 Hz frames made final by each Praat run. The delay is the same
        (the first frame of a run waits 40 ms, the second 23 ms); 2 runs
        Praat and the rest of the pipeline half as often (about 40 % less
        compute), 1 keeps every frame 40 ms from the window's edge and
        agrees a little better with ``synth --wav`` (docs/live.md).
    """

    def __init__(self, model, emotion, *, sample_rate: int = 16000, lookahead: float | None = None, mode: str = "map",
                 alpha: float | None = None, calibration=None, gains=None, pitch_floor=None, pitch_ceiling=None,
                 sex=None, rng=None, engine: str = "numpy", side=None, compensation=None,
                 praat_frames: int = PRAAT_FRAMES):
        model._check_fitted()
        if engine not in ("numpy", "numba"):
            raise InputError(f"engine: expected 'numpy' or 'numba', got {engine!r}")
        use_numba(engine)  # InputError when numba is asked for and not installed
        self.engine = engine
        self.model = model
        if isinstance(sample_rate, bool) or not isinstance(sample_rate, numbers.Integral) or sample_rate <= 0:
            raise InputError(f"sample_rate: expected a positive integer (Hz), got {sample_rate!r}")
        self.sample_rate = int(sample_rate)
        if not isinstance(mode, str) or mode not in MODES:
            raise InputError(f"mode: expected one of {', '.join(repr(m) for m in MODES)}, got {mode!r}")
        self.mode = mode
        if isinstance(praat_frames, bool) or praat_frames not in PRAAT_FRAME_CHOICES:
            raise InputError(f"praat_frames: expected one of {', '.join(map(str, PRAAT_FRAME_CHOICES))} "
                             f"(60 Hz frames per Praat run), got {praat_frames!r}")
        self.praat_frames = int(praat_frames)
        self.step = int(model.key_step_)
        self.hop = max(1, int(round(HOP_S * self.sample_rate)))
        self.lag, fixed = stream_lag(model, self.sample_rate, lookahead)
        self.lookahead = self.lag / PROSODY_RATE
        self.delay = fixed + self.lookahead
        self.compensation = self._check_compensation(compensation)
        floor, ceiling = self._pitch_range(pitch_floor, pitch_ceiling, sex)
        self.alpha = None if alpha is None else _check_alpha(alpha)
        self.calibration = calibration
        self.user_gains = np.ones(3) if gains is None else _check_gains(gains)
        self.rng = as_generator(rng)
        self.path_rng, self.theta_rng = self.rng.spawn(2)
        self._emotion = model._emotion(emotion)
        reg = getattr(model, "pose_regression_", None)
        lateral = reg is not None and bool(reg.lateral_side)
        self._given_side = reg._side(side) if side is not None and lateral else None
        prior = start_stats(model, self._emotion)
        self.prosody = LiveProsody(self.sample_rate, floor, ceiling, prior, float(prior.mean[PROSODY_FEATURES.index("f0")]),
                                   praat_frames=self.praat_frames)
        self.trajectory_step = self.step
        # the pose regression's frames carry the local-prominence features of the model (none for the paper's method)
        self.prominence = RunningProminence(model._method_prominence())
        self._warned_clip = False
        self._center_priors: dict[str, np.ndarray] = {}
        self.record = None  # a list to collect (raw features) for diagnostics
        self.reset()

    def _check_compensation(self, comp):
        if comp is None:
            return None
        from bayeshead.live.compensation import StreamCompensation, model_id_of

        if not isinstance(comp, StreamCompensation):
            raise InputError(f"compensation: expected a StreamCompensation (load_compensation), got {type(comp).__name__}")
        mine = model_id_of(self.model)
        if comp.model_id != mine:
            raise InputError(f"compensation: measured for model {comp.model_id[:12]}, not this one "
                             f"({mine[:12]}); measure it again (fit_compensation)")
        if comp.lag != self.lag:
            raise InputError(f"compensation: measured at a lookahead of {comp.lag} frames ({comp.lag / PROSODY_RATE:.3f} s), "
                             f"the stream's is {self.lag} ({self.lookahead:.3f} s); use that lookahead or measure it again")
        if comp.praat_frames != self.praat_frames:
            raise InputError(f"compensation: {comp.describe_praat()}, the stream keeps {self.praat_frames} frame(s) "
                             "per Praat run; measure it again (fit_compensation)")
        return comp

    def _pitch_range(self, floor, ceiling, sex):
        floor, ceiling = _positive_hz(floor, "pitch_floor"), _positive_hz(ceiling, "pitch_ceiling")
        default = DEFAULT_RANGE if sex is None else _sex_range(sex)
        floor = default[0] if floor is None else floor
        ceiling = default[1] if ceiling is None else ceiling
        if ceiling <= floor:
            raise InputError(f"pitch_ceiling: {ceiling:g} Hz must be above pitch_floor ({floor:g} Hz)")
        if ceiling > self.sample_rate / 2:
            raise InputError(f"pitch_ceiling: {ceiling:g} Hz is above the Nyquist frequency {self.sample_rate / 2:g} Hz")
        return floor, ceiling

    # ------------------------------------------------------------- state
    def reset(self) -> None:
        """Start a new utterance at time 0 (the running normalisation and the generators continue)."""
        self.prosody.reset()
        self.n_samples = 0
        self.n_ticks = 0  # processing steps done (at positions hop, 2 hop, ...)
        self.frames_out = 0
        self.next_t = 0  # next 60 Hz frame of the base pose
        self.flushed = False
        w = int(getattr(getattr(self.model, "pose_regression_", None), "half_width", 0) or 0)
        self.prominence.reset()
        # the utterance's side, drawn before any noise as synthesize draws it (None for models without one)
        self.side = self._given_side if self._given_side is not None else self.model.draw_side(self._emotion, self.rng)
        self.z = _History(self.prominence.n_features, w + self.lag + 64)
        self.branches = [self._branch(self._emotion, 0, 0)]
        self.traj = LiveTrajectory(self.model.covariances_, self.step, self.rng, engine=self.engine)
        self.gain_schedule = [(0, 1, self.user_gains.copy())]
        self.center_sum = np.zeros(3)
        self.center_n = 0.0
        self.cal_gain_rows: dict[int, np.ndarray] = {}
        self.cluster_rows: dict[int, int] = {}

    def _branch(self, emotion: str, start: int, ramp: int) -> dict:
        alpha, gains = self._theta(emotion)
        comp = None if self.compensation is None else self.compensation.gain(emotion)
        comp = None if comp is None or np.all(comp == 1.0) else comp  # gains of 1: the base pose as it is, bit for bit
        return {"emotion": emotion, "start": start, "ramp": ramp, "alpha": alpha, "gains": gains, "comp": comp,
                "center": None if comp is None else self._center_prior(emotion),
                "decoder": FixedLagDecoder(self.model, emotion, self.lag, self.mode, self.path_rng, start,
                                           engine=self.engine, side=self.side)}

    def _theta(self, emotion: str):
        cal_alpha, cal_gains = None, np.ones(3)
        if self.calibration is not None:
            draws = np.asarray(self.calibration.draws(emotion), dtype=float)
            pick = draws[int(self.theta_rng.integers(0, draws.shape[0]))]
            cal_alpha, cal_gains = float(pick[0]), pick[1:4].copy()
        alpha = self.alpha if self.alpha is not None else (cal_alpha if cal_alpha is not None else float(self.model.alpha))
        return alpha, cal_gains

    @property
    def emotion(self) -> str:
        return self.branches[-1]["emotion"]

    def set_emotion(self, emotion, *, transition: float = 0.5) -> None:
        """Change the emotion from the current audio position on, cross-fading the base pose over ``transition`` s."""
        e = self.model._emotion(emotion)
        ramp = int(round(_check_seconds(transition, "transition") * PROSODY_RATE))
        self._check_open()
        start = -(-self.n_samples * PROSODY_RATE // self.sample_rate)
        start = max(start, self.branches[-1]["decoder"].n_in)
        if start == 0:
            self.branches = [self._branch(e, 0, 0)]
        else:
            self.branches.append(self._branch(e, start, ramp))
        self._emotion = e

    def set_gains(self, gains, *, transition: float = 0.0) -> None:
        """Change the user amplitude gains from the current audio position on (ramp over ``transition`` s)."""
        g = _check_gains(gains)
        ramp = int(round(_check_seconds(transition, "transition") * MOTION_RATE))
        start = max(-(-self.n_samples * MOTION_RATE // self.sample_rate), self.frames_out)
        self.gain_schedule.append((start, max(ramp, 1), g))
        self.user_gains = g

    def _check_open(self) -> None:
        if self.flushed:
            raise InputError("samples: the stream was flushed (end of utterance); call reset() to start a new one")

    # -------------------------------------------------------------- input
    def _check_samples(self, samples) -> np.ndarray:
        x = np.asarray(samples)
        if x.ndim != 1:
            raise InputError(f"samples: expected a 1-D array of audio samples, got shape {x.shape}")
        if x.size == 0:
            return x
        if x.dtype == np.int16:
            clipped = int(x.max()) == 32767 or int(x.min()) == -32768
            x = x / 32768.0
        elif x.dtype.kind == "f":
            x = x.astype(np.float64, copy=False)
            # BLAS's dot product, which (unlike numpy's) does not warn when huge samples overflow: NaN or inf when
            # a sample is, or when huge ones overflow; only a test against thresholds, so its rounding does not matter
            power = float(_ddot(x, x))
            if not math.isfinite(power) and not np.all(np.isfinite(x)):
                raise InputError("samples: contains NaN or infinite values; expected finite audio in [-1, 1]")
            clipped = power >= 1.0 and float(np.abs(x).max()) >= 1.0  # below 1, no sample reaches full scale
        else:
            raise InputError(f"samples: expected float samples (full scale 1.0) or int16, got dtype {x.dtype}")
        if clipped and not self._warned_clip:
            self._warned_clip = True
            warnings.warn("samples: the audio is clipped (samples at full scale); energy and F0 may be off",
                          BayesheadWarning, stacklevel=3)
        return x

    def push(self, samples) -> Poses:
        """Add audio (any length, even 0); return the poses that became ready."""
        self._check_open()
        x = self._check_samples(samples)
        if x.size == 0:
            return Poses.empty()
        self.prosody.add_audio(x)
        self.n_samples += x.size
        out = []
        while (self.n_ticks + 1) * self.hop <= self.n_samples:
            # the steps before the prosody's next frame do nothing: skip them (the output is the same)
            skip = -(-self.prosody.next_work() // self.hop) - 1
            if skip > self.n_ticks:
                self.n_ticks = min(skip, self.n_samples // self.hop)
                continue
            self.n_ticks += 1
            p = self._tick(self.n_ticks * self.hop, final=False)
            if p is not None:
                out.append(p)
        self.prosody.trim()
        if not out:
            return _NO_POSES
        return out[0] if len(out) == 1 else Poses.concatenate(out)

    def flush(self) -> Poses:
        """End the utterance: the remaining poses (the last frame at ``round(duration * 120) - 1``)."""
        self._check_open()
        self.flushed = True
        if self.n_samples == 0:
            return Poses.empty()
        n120 = max(int(round(self.n_samples / self.sample_rate * MOTION_RATE)), 1)
        p = self._tick(self.n_samples, final=True, n120=n120)
        return Poses.empty() if p is None else p

    # --------------------------------------------------------- processing
    def _tick(self, pos: int, *, final: bool, n120: int | None = None) -> Poses | None:
        """One processing step at audio position ``pos``: the poses that became ready, or None."""
        n60 = None if not final else -(-n120 // 2)
        z = self.prosody.advance(pos, final_frames=n60)
        if z is None and not final:  # no new prosody frame, so no new pose either
            return None
        if z is not None:
            if self.record is not None:
                self.record.append(z)
            self.z.append(self.prominence.update(z))
        for b in self.branches:
            dec = b["decoder"]
            if dec.n_in < self.z.end:
                dec.feed_many(self.z.get(dec.n_in, self.z.end)[:, :N_PROSODY])
        while len(self.branches) == 1:  # the frames of one emotion in a batch where the decoder can
            b = self.branches[0]
            n = b["decoder"].batch_ready()
            if n == 0:
                break
            self._pose_frames(b, n)
        while True:
            active = [b for b in self.branches if b["start"] <= self.next_t]
            if not all(b["decoder"].next_out == self.next_t and b["decoder"].ready(final) > 0 for b in active):
                break
            self._pose_frame(active)
        if final:
            frames, angles = self.traj.finish(n120)
        else:
            frames, angles = self.traj.emit()
        return None if frames.size == 0 else self._output(frames, angles)

    def _z_window(self, t: int, hi: int) -> np.ndarray:
        w = self.model.pose_regression_.half_width
        if t - w >= 0 and t + w <= hi:  # the whole window is in: a slice
            return self.z.get(t - w, t + w + 1)
        idx = np.clip(np.arange(t - w, t + w + 1), 0, hi)
        return self.z.get(int(idx[0]), hi + 1)[idx - idx[0]]

    def _pose_frames(self, b: dict, n: int) -> None:
        """:meth:`_pose_frame` for ``n`` frames of the one branch ``b`` (:meth:`FixedLagDecoder.step_many`)."""
        t = self.next_t
        poses, clusters = b["decoder"].step_many(n, self.z.get)
        poses = self._compensate(b, poses)
        self.next_t += n
        self.traj.add_many(poses, clusters, b["alpha"])
        for j, c in enumerate(clusters.tolist()):
            self.cal_gain_rows[t + j] = b["gains"]
            self.cluster_rows[t + j] = c

    @staticmethod
    def _compensate(b: dict, poses: np.ndarray) -> np.ndarray:
        """The branch's causal base pose(s) scaled to the offline amplitude, if it has a compensation."""
        return poses if b["comp"] is None else b["center"] + b["comp"] * (poses - b["center"])

    def _pose_frame(self, active: list) -> None:
        pose = cluster = None
        alpha, gains = 0.0, np.ones(3)
        t = self.next_t
        for b in active:
            p, c, _ = b["decoder"].step(self._z_window, self.z.get)
            p = self._compensate(b, p)
            if pose is None:
                pose, cluster, alpha, gains = p, c, b["alpha"], b["gains"]
                continue
            w = 1.0 if b["ramp"] <= 0 else min(1.0, (t - b["start"] + 1) / (b["ramp"] + 1))
            pose = (1.0 - w) * pose + w * p
            alpha = (1.0 - w) * alpha + w * b["alpha"]
            gains = (1.0 - w) * gains + w * b["gains"]
            cluster = c if w >= 0.5 else cluster
        # a newer branch at full weight makes the older ones irrelevant
        for j in range(len(active) - 1, 0, -1):
            b = active[j]
            if b["ramp"] <= 0 or t - b["start"] + 1 >= b["ramp"] + 1:
                self.branches = self.branches[j:]
                break
        self.next_t += 1
        self.traj.add(pose, cluster, alpha)
        self.cal_gain_rows[t] = gains
        self.cluster_rows[t] = cluster

    def _output(self, frames: np.ndarray, angles: np.ndarray) -> Poses:
        t60 = (frames // 2).tolist()
        rows, last = self.cal_gain_rows, t60[-1]
        first = rows[t60[0]]
        # one emotion's gains (the same array) for every frame: one row, broadcast (the same products)
        cal = first if all(rows[t] is first for t in t60) else np.array([rows[t] for t in t60])
        clusters = np.array([self.cluster_rows[t] for t in t60], dtype=np.int64)
        done = []  # the frames before the last output one: the dicts' first keys (frames are added in order)
        for t in rows:
            if t >= last:
                break
            done.append(t)
        for t in done:
            del rows[t], self.cluster_rows[t]
        if len(self.gain_schedule) == 1:
            user = self.gain_schedule[0][2]
        else:
            user = np.array([self._user_gain(f) for f in frames.tolist()])
        gain = cal * user
        out = angles
        # running centre: the mean of the un-scaled output, started at the model's mean pose
        csum = self.center_sum + np.cumsum(angles, axis=0)
        cn = self.center_n + np.arange(1, frames.size + 1)
        self.center_sum, self.center_n = csum[-1], float(cn[-1])
        if np.any(gain != 1.0):
            center = (CENTER_PRIOR_FRAMES * self._center_prior() + csum) / (CENTER_PRIOR_FRAMES + cn)[:, None]
            out = center + gain * (angles - center)
        self.frames_out = int(frames[-1]) + 1
        return Poses(frames / MOTION_RATE, out, clusters)

    def _center_prior(self, emotion: str | None = None) -> np.ndarray:
        e = self.emotion if emotion is None else emotion
        if e not in self._center_priors:  # the mean of the emotion's cluster means, once per emotion
            self._center_priors[e] = self.model.means_[self.model.support(e)].mean(axis=0)
        return self._center_priors[e]

    def _user_gain(self, f: int) -> np.ndarray:
        g = self.gain_schedule[0][2]
        for start, ramp, new in self.gain_schedule[1:]:
            if f >= start:
                w = min(1.0, (f - start + 1) / ramp)
                g = (1.0 - w) * g + w * new
        return g

    def __repr__(self) -> str:
        return (f"HeadMotionStream(emotion={self.emotion!r}, mode={self.mode!r}, sample_rate={self.sample_rate}, "
                f"lookahead={self.lookahead:.3f} s, delay={self.delay:.3f} s)")
