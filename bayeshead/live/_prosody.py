"""Incremental prosody for the live stream: Praat F0 on a sliding window, RMS energy, derivatives, running z-scores.

Everything is scheduled on absolute sample positions (:meth:`LiveProsody.advance`
is called at ``P = k * hop`` only), so the frames do not depend on how the
audio was cut into blocks. Differences from
:func:`bayeshead.features.prosody.extract_prosody` (DESIGN §11):

- F0: Praat (*To Pitch (ac)*, time step 1/120 s, *Smooth* 10 Hz) runs every
  hop on the last :data:`PRAAT_WINDOW_S` of audio; a 60 Hz frame is kept
  (final) once it lies :data:`PRAAT_MARGIN_S` before the window's right edge.
  Praat's *Interpolate* is replaced by linear interpolation between the last
  voiced frame already used and the voiced frames of the current window
  (an unvoiced stretch whose end is not yet in the window holds the last
  voiced value). Offline, the frame grid of Praat depends on the file's
  duration, so the two agree to about 1 Hz (median) where both are voiced.
- Pitch range: fixed (given, by ``sex``, or :data:`DEFAULT_RANGE`); the
  offline automatic range needs the whole file.
- Energy: exactly the offline windows (25 ms centred on ``i / 60``), final
  12.5 ms after the frame.
- Derivatives: ``numpy.gradient`` twice as :func:`prosody_features`: central,
  so a frame is final two frames (33 ms) after its raw values.
- Normalisation: running mean and variance over the final frames, started
  from the training statistics of the stream's emotion (:func:`start_stats`)
  with weight :data:`PRIOR_FRAMES`; offline uses the utterance's own
  statistics.
"""
from __future__ import annotations

import math

import numpy as np

from bayeshead.data.corpus import PROSODY_RATE
from bayeshead.features.derivatives import prosody_features
from bayeshead.features.normalize import CONSTANT_RTOL, ProsodyStats
from bayeshead.features.prosody import ENERGY_FLOOR_DB, ENERGY_WINDOW_S, PERIODS_PER_WINDOW, SMOOTH_BANDWIDTH_HZ

PRAAT_WINDOW_S = 0.08
"""Audio analysed by each Praat run (s), at least :data:`PRAAT_WINDOW_PERIODS` periods of the pitch floor and
:func:`min_praat_window`. Median CCA of the live with the offline output on 16 sentences
(benchmarks/bench_live.py, default lookahead, floor 75 Hz): 0.830 / 0.831 / 0.834 / 0.844 / 0.846 for
0.15 / 0.12 / 0.1 / 0.08 / 0.07 s, and 0.677 at 0.06 s (below the minimum, 0.068 s at 75 Hz). Praat's cost
grows with the frames analysed: 0.08 s costs about half of 0.15 s."""
PRAAT_WINDOW_PERIODS = 6.0
"""Periods of the pitch floor in a Praat window (0.08 s at 75 Hz): with a lower floor a shorter window leaves
Praat's path finder too few frames (median F0 error 22 Hz at 40 Hz in 0.09 s)."""
PRAAT_MARGIN_S = 0.04
"""A 60 Hz frame's F0 is final this long before the window's right edge (measured on CREMA-D:
median error vs the whole-file analysis 1.2 Hz at 40 ms, 1.6 Hz at 30 ms, 4 Hz at 20 ms)."""
DEFAULT_RANGE = (75.0, 500.0)
"""Pitch floor and ceiling (Hz) when neither a range nor ``sex`` is given."""
PRIOR_FRAMES = 300
"""Weight (60 Hz frames, 5 s) of the starting statistics (:func:`start_stats`) in the running normalisation."""
DERIVATIVE_FRAMES = 2
"""Lookahead of the second derivative (``numpy.gradient`` of ``numpy.gradient``)."""


def min_praat_window(floor: float) -> float:
    """Shortest Praat window (s) in which the frame :data:`PRAAT_MARGIN_S` before the right edge has its
    whole analysis window (``PERIODS_PER_WINDOW`` periods of the pitch floor) plus one 120 Hz frame."""
    return PERIODS_PER_WINDOW / (2.0 * floor) + PRAAT_MARGIN_S + 1.0 / (2 * PROSODY_RATE)


def start_stats(model, emotion: str) -> ProsodyStats:
    """Where the running normalisation starts: the emotion's training statistics (F0 and energy levels
    differ between emotions), or the speakers' pooled ones for a model folder that does not store them."""
    stats = getattr(model, "emotion_stats_", {}).get(emotion)
    return pooled_stats(model) if stats is None else stats


def pooled_stats(model) -> ProsodyStats:
    """The training speakers' statistics pooled (law of total variance), weighted by frames."""
    stats = list(model.speaker_stats_.values())
    n = np.array([s.n_frames for s in stats], dtype=float)
    means = np.stack([s.mean for s in stats])
    mean = (n[:, None] * means).sum(axis=0) / n.sum()
    var = (n[:, None] * (np.stack([s.std for s in stats]) ** 2 + (means - mean) ** 2)).sum(axis=0) / n.sum()
    return ProsodyStats(mean=mean, std=np.sqrt(var), n_frames=int(n.sum()))


class _History:
    """Rows with absolute indices, keeping only the most recent ones (bounded memory)."""

    def __init__(self, width: int, keep: int):
        self.start = 0  # absolute index of rows[0]
        self.rows = np.empty((0, width))
        self.keep = keep

    @property
    def end(self) -> int:
        return self.start + self.rows.shape[0]

    def append(self, rows: np.ndarray) -> None:
        self.rows = np.concatenate([self.rows, rows])
        extra = self.rows.shape[0] - self.keep
        if extra > self.keep:  # trim in chunks, not at every append
            self.rows = self.rows[extra:].copy()
            self.start += extra

    def get(self, lo: int, hi: int) -> np.ndarray:
        return self.rows[lo - self.start : hi - self.start]


class LiveProsody:
    """Final, normalised prosody frames from audio pushed in any blocks.

    Parameters
    ----------
    sample_rate : int
    floor, ceiling : float
        Pitch range (Hz).
    prior : ProsodyStats
        Start of the running normalisation.
    default_f0 : float
        F0 (Hz) of frames before the first voiced frame has been seen.
    """

    def __init__(self, sample_rate: int, floor: float, ceiling: float, prior: ProsodyStats, default_f0: float):
        self.sr = int(sample_rate)
        self.floor, self.ceiling = float(floor), float(ceiling)
        self.width = max(1, int(round(ENERGY_WINDOW_S * self.sr)))
        self.min_praat = int(math.ceil((PERIODS_PER_WINDOW / self.floor + 2.0 / (2 * PROSODY_RATE)) * self.sr))
        self.praat_n = max(int(round(max(PRAAT_WINDOW_S, PRAAT_WINDOW_PERIODS / self.floor) * self.sr)),
                           int(math.ceil(min_praat_window(self.floor) * self.sr)), self.min_praat)
        self.default_f0 = float(default_f0)
        self.prior = prior
        self.log = None  # a list to collect the (unnormalised) features, for tests and diagnostics
        self.keep_audio = max(self.praat_n, self.width) + self.sr // 10
        self.reset_stats()
        self.reset()

    def reset_stats(self) -> None:
        self.n = float(PRIOR_FRAMES)
        self.mean = np.array(self.prior.mean, dtype=float)
        self.m2 = self.n * np.asarray(self.prior.std, dtype=float) ** 2

    def reset(self) -> None:
        self.audio = np.empty(0)
        self.audio_start = 0  # absolute index of audio[0]
        self.n_f0 = 0  # 60 Hz frames with final F0
        self.n_energy = 0
        self.raw = _History(2, 16)  # (f0, energy) of final raw frames
        self.n_feat = 0  # frames with final features (and z-scores)
        self.anchor = None  # (time, f0) of the last voiced Praat frame used
        self.f0_pending: list[float] = []
        self.e_pending: list[float] = []

    # ---------------------------------------------------------------- audio
    def add_audio(self, x: np.ndarray) -> None:
        self.audio = np.concatenate([self.audio, x])

    def trim(self) -> None:
        """Forget audio no later step needs (call after the steps of a push)."""
        extra = self.audio.shape[0] - self.keep_audio
        if extra > self.keep_audio:
            self.audio = self.audio[extra:].copy()
            self.audio_start += extra

    def _samples(self, lo: int, hi: int) -> np.ndarray:
        return self.audio[lo - self.audio_start : hi - self.audio_start]

    # ------------------------------------------------------------------ F0
    def _praat(self, pos: int):
        """Smoothed Praat pitch of the window ending at ``pos``: frame times (s), F0 (0 = unvoiced)."""
        import parselmouth

        lo = max(0, pos - self.praat_n)
        if pos - lo < self.min_praat:
            return None
        sound = parselmouth.Sound(self._samples(lo, pos), sampling_frequency=self.sr, start_time=lo / self.sr)
        pitch = sound.to_pitch_ac(time_step=1.0 / (2 * PROSODY_RATE), pitch_floor=self.floor, pitch_ceiling=self.ceiling)
        smoothed = pitch.smooth(SMOOTH_BANDWIDTH_HZ)
        return np.asarray(smoothed.xs()), np.asarray(smoothed.selected_array["frequency"])

    def _commit_f0(self, pos: int, upto: int) -> None:
        """F0 of the 60 Hz frames ``n_f0 .. upto - 1`` from the Praat window ending at ``pos``."""
        if upto <= self.n_f0:
            return
        res = self._praat(pos)
        grid = np.arange(self.n_f0, upto) / PROSODY_RATE
        if res is None:
            times, f0 = np.empty(0), np.empty(0)
        else:
            times, f0 = res
        voiced = f0 > 0
        kt, kv = times[voiced], f0[voiced]
        if self.anchor is not None:
            keep = kt > self.anchor[0]
            kt, kv = np.concatenate([[self.anchor[0]], kt[keep]]), np.concatenate([[self.anchor[1]], kv[keep]])
        if kt.size == 0:
            values = np.full(grid.shape, self.default_f0)
        else:
            values = np.interp(grid, kt, kv)  # holds the ends, as extract_prosody does
            used = np.flatnonzero(kt <= grid[-1])
            if used.size:
                self.anchor = (float(kt[used[-1]]), float(kv[used[-1]]))
        self.f0_pending.extend(values.tolist())
        self.n_f0 = upto

    # -------------------------------------------------------------- energy
    def _energy(self, lo_frame: int, hi_frame: int, n_total: int | None) -> np.ndarray:
        t = np.arange(lo_frame, hi_frame) / PROSODY_RATE
        start = np.rint(t * self.sr - self.width / 2).astype(np.int64)
        out = np.empty(t.shape)
        floor_power = 10.0 ** (ENERGY_FLOOR_DB / 10.0)
        last = None
        for j, s in enumerate(start):
            lo, hi = max(int(s), 0), int(s) + self.width
            if n_total is not None:
                hi = min(hi, n_total)
            if hi <= lo:  # wholly past the end: hold the last covered frame
                out[j] = out[j - 1] if j else (last if last is not None else ENERGY_FLOOR_DB)
                continue
            seg = self._samples(lo, hi)
            out[j] = 10.0 * np.log10(max(float(np.dot(seg, seg)) / (hi - lo), floor_power))
        return out

    # ------------------------------------------------------------- advance
    def advance(self, pos: int, *, final_frames: int | None = None) -> np.ndarray:
        """Make everything final that the audio up to ``pos`` samples allows; return the new z-scores.

        ``final_frames``: at the end of the utterance, the total number of 60 Hz
        frames; all remaining frames are made final (ends as offline).

        Returns
        -------
        ndarray (n, 6)
            z-normalised prosody of the newly final frames (frames ``n_feat - n ... n_feat - 1``).
        """
        if final_frames is None:
            f0_upto = int(math.floor((pos / self.sr - PRAAT_MARGIN_S) * PROSODY_RATE)) + 1
            # energy of frame i is final when its whole window is in: rint(i sr / 60 - w / 2) + w <= pos
            e_upto = int(math.floor((pos - self.width / 2) * PROSODY_RATE / self.sr)) + 1
            while e_upto > 0 and int(np.rint((e_upto - 1) / PROSODY_RATE * self.sr - self.width / 2)) + self.width > pos:
                e_upto -= 1
            while int(np.rint(e_upto / PROSODY_RATE * self.sr - self.width / 2)) + self.width <= pos:
                e_upto += 1
            n_total = None
        else:
            f0_upto = e_upto = final_frames
            n_total = pos
        self._commit_f0(pos, max(f0_upto, 0))
        if e_upto > self.n_energy:
            self.e_pending.extend(self._energy(self.n_energy, e_upto, n_total).tolist())
            self.n_energy = e_upto
        n_new = min(len(self.f0_pending), len(self.e_pending))
        if n_new:
            self.raw.append(np.column_stack([self.f0_pending[:n_new], self.e_pending[:n_new]]))
            del self.f0_pending[:n_new], self.e_pending[:n_new]
        n_raw = self.raw.end
        upto = n_raw if final_frames is not None else n_raw - DERIVATIVE_FRAMES
        if upto <= self.n_feat:
            return np.empty((0, 6))
        lo = max(0, self.n_feat - DERIVATIVE_FRAMES)
        hi = min(n_raw, upto + DERIVATIVE_FRAMES)
        r = self.raw.get(lo, hi)
        feats = prosody_features(r[:, 0], r[:, 1], rate=PROSODY_RATE)[self.n_feat - lo : upto - lo]
        self.n_feat = upto
        if self.log is not None:
            self.log.append(feats.copy())
        return self._normalise(feats)

    def _normalise(self, feats: np.ndarray) -> np.ndarray:
        """Running z-scores: each frame with the statistics including it (Welford, prior-weighted)."""
        out = np.empty_like(feats)
        for j, x in enumerate(feats):
            self.n += 1.0
            d = x - self.mean
            self.mean = self.mean + d / self.n
            self.m2 = self.m2 + d * (x - self.mean)
            std = np.sqrt(self.m2 / self.n)
            scale = np.where(std < CONSTANT_RTOL * np.maximum(1.0, np.abs(self.mean)), 1.0, std)
            out[j] = (x - self.mean) / scale
        return out

    def raw_features(self) -> np.ndarray:
        """(f0, energy) of the final raw frames still held (for tests and diagnostics)."""
        return self.raw.rows.copy()
