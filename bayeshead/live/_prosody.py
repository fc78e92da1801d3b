"""Incremental prosody for the live stream: Praat F0 on a sliding window, RMS energy, derivatives, running z-scores.

Everything is scheduled on absolute sample positions (:meth:`LiveProsody.advance`
is called at ``P = k * hop`` only), so the frames do not depend on how the
audio was cut into blocks. Differences from
:func:`bayeshead.features.prosody.extract_prosody` (DESIGN §11):

- F0: Praat (*To Pitch (ac)*, time step :data:`PRAAT_TIME_STEP_S`, *Smooth* 10 Hz) runs on the
  last :data:`PRAAT_WINDOW_S` of audio at the first hop where
  ``praat_frames`` (default :data:`PRAAT_FRAMES`) more 60 Hz frames lie
  before the window's right edge, the first at least :data:`F0_WAIT_S`;
  those frames are kept (final).
  Praat's *Interpolate* is replaced by linear interpolation between the last
  voiced frame already used and the voiced frames of the current window
  (an unvoiced stretch whose end is not yet in the window holds the last
  voiced value). Offline, the frame grid of Praat depends on the file's
  duration, so the two agree to about 1 Hz (median) where both are voiced.
- Pitch range: fixed (given, by ``sex``, or :data:`DEFAULT_RANGE`); the
  offline automatic range needs the whole file.
- Energy: exactly the offline windows (25 ms centred on ``i / 60``), final
  12.5 ms after the frame.
- Derivatives: ``numpy.gradient`` twice as
  :func:`~bayeshead.features.derivatives.prosody_features`: central,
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
PRAAT_TIME_STEP_S = 1.0 / PROSODY_RATE
"""Praat's frame step in the stream: the stream's own 60 Hz (offline analyses at 1/120 s and interpolates).
A run on the 0.08 s window then has three frames instead of five and costs 0.16 ms instead of 0.23 ms; on the six
shipped CREMA-D clips (two frames per run) the median F0 error against the whole-file analysis is 2.7 Hz, against
3.5 Hz at 1/120 s."""
PRAAT_FRAMES = 2
"""60 Hz frames made final by one Praat run, by default (``praat_frames`` of :class:`LiveProsody`): a run on the
0.08 s window costs about the same for one or two, and every step that makes a frame final does the rest of
the pipeline's work, so two per run cut the stream's compute by about 40 % (1 agrees a little better with the offline
analysis; see docs/live.md). :data:`PRAAT_FRAME_CHOICES` are allowed."""
PRAAT_FRAME_CHOICES = (1, 2)
F0_WAIT_S = 0.04
"""The first frame of a Praat run lies this long before the window's right edge (so no frame waits longer
for its F0, plus a hop), the last one :func:`praat_margin` before it."""


def praat_margin(praat_frames: int) -> float:
    """How long (s) before the Praat window's right edge the last of ``praat_frames`` kept frames lies."""
    return F0_WAIT_S - (praat_frames - 1) / PROSODY_RATE


PRAAT_MARGIN_S = praat_margin(PRAAT_FRAMES)
"""The last frame of a default Praat run lies this long (23 ms) before the window's right edge. Median F0 error against
the whole-file analysis in voiced frames of the six shipped CREMA-D clips (304 frames, the comparison of
tests/test_live_stream.py::test_f0_close_to_offline_in_voiced_speech), at Praat's 1/120 s step: 2.8 Hz for one
frame per run at 40 ms, 3.5 Hz for pairs at 40 and 23 ms, 4.2 Hz for one frame at 23 ms."""
DEFAULT_RANGE = (75.0, 500.0)
"""Pitch floor and ceiling (Hz) when neither a range nor ``sex`` is given."""
PRIOR_FRAMES = 300
"""Weight (60 Hz frames, 5 s) of the starting statistics (:func:`start_stats`) in the running normalisation."""
DERIVATIVE_FRAMES = 2
"""Lookahead of the second derivative (``numpy.gradient`` of ``numpy.gradient``)."""


def min_praat_window(floor: float) -> float:
    """Shortest Praat window (s) in which the frame :data:`F0_WAIT_S` before the right edge has its
    whole analysis window (``PERIODS_PER_WINDOW`` periods of the pitch floor) plus one 120 Hz frame."""
    return PERIODS_PER_WINDOW / (2.0 * floor) + F0_WAIT_S + 1.0 / (2 * PROSODY_RATE)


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
    praat_frames : int
        60 Hz frames kept from each Praat run (:data:`PRAAT_FRAMES`).
    """

    def __init__(self, sample_rate: int, floor: float, ceiling: float, prior: ProsodyStats, default_f0: float,
                 praat_frames: int = PRAAT_FRAMES):
        self.frames_per_run = int(praat_frames)
        self.margin = praat_margin(self.frames_per_run)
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
        self.buf = np.empty(4 * self.keep_audio)  # audio[audio_start + j] = buf[j], j < n_buf
        self.n_buf = 0
        self.audio_start = 0  # absolute index of buf[0]
        self.n_f0 = 0  # 60 Hz frames with final F0
        self.n_energy = 0
        self.raw: list[list[float]] = []  # [f0, energy] of the final raw frames raw_start ...
        self.raw_start = 0
        self.n_feat = 0  # frames with final features (and z-scores)
        self.anchor = None  # (time, f0) of the last voiced Praat frame used
        self.f0_pending: list[float] = []
        self.e_pending: list[float] = []
        self._work_at = (-1, 0)  # (frames needed, the position next_work found for them)

    # ---------------------------------------------------------------- audio
    @property
    def audio(self) -> np.ndarray:
        """The audio held (from sample :attr:`audio_start` on)."""
        return self.buf[: self.n_buf]

    def add_audio(self, x: np.ndarray) -> None:
        k = x.shape[0]
        if self.n_buf + k > self.buf.shape[0]:
            self._drop_old()
            if self.n_buf + k > self.buf.shape[0]:
                grown = np.empty(max(2 * self.buf.shape[0], self.n_buf + k))
                grown[: self.n_buf] = self.buf[: self.n_buf]
                self.buf = grown
        self.buf[self.n_buf : self.n_buf + k] = x
        self.n_buf += k

    def _drop_old(self) -> None:
        """Move the last :attr:`keep_audio` samples to the front of the buffer."""
        extra = self.n_buf - self.keep_audio
        if extra > 0:
            self.buf[: self.keep_audio] = self.buf[extra : self.n_buf]
            self.n_buf = self.keep_audio
            self.audio_start += extra

    def trim(self) -> None:
        """Forget audio no later step needs (call after the steps of a push); a long push's buffer is released."""
        if self.buf.shape[0] > 4 * self.keep_audio:
            self._drop_old()
            self.buf = self.buf[: 4 * self.keep_audio].copy()

    def _samples(self, lo: int, hi: int) -> np.ndarray:
        return self.buf[lo - self.audio_start : hi - self.audio_start]

    # ------------------------------------------------------------------ F0
    def _praat(self, pos: int):
        """Smoothed Praat pitch of the window ending at ``pos``: frame times (s), F0 (0 = unvoiced)."""
        import parselmouth

        lo = max(0, pos - self.praat_n)
        if pos - lo < self.min_praat:
            return None
        sound = parselmouth.Sound(self._samples(lo, pos), sampling_frequency=self.sr, start_time=lo / self.sr)
        pitch = sound.to_pitch_ac(time_step=PRAAT_TIME_STEP_S, pitch_floor=self.floor, pitch_ceiling=self.ceiling)
        smoothed = pitch.smooth(SMOOTH_BANDWIDTH_HZ)
        return smoothed.xs().tolist(), smoothed.selected_array["frequency"].tolist()

    def _commit_f0(self, pos: int, upto: int) -> None:
        """F0 of the 60 Hz frames ``n_f0 .. upto - 1`` from the Praat window ending at ``pos``.

        In Python floats (a Praat run has three frames), with numpy's interpolation.
        """
        res = self._praat(pos)
        grid = [j / PROSODY_RATE for j in range(self.n_f0, upto)]
        kt, kv = [], []
        if self.anchor is not None:
            kt.append(self.anchor[0])
            kv.append(self.anchor[1])
        if res is not None:
            after = -math.inf if self.anchor is None else self.anchor[0]
            for t, v in zip(*res):
                if v > 0 and t > after:
                    kt.append(t)
                    kv.append(v)
        if not kt:
            values = [self.default_f0] * len(grid)
        else:
            values = np.interp(grid, kt, kv).tolist()  # holds the ends, as extract_prosody does
            used = [j for j, t in enumerate(kt) if t <= grid[-1]]
            if used:
                self.anchor = (kt[used[-1]], kv[used[-1]])
        self.f0_pending.extend(values)
        self.n_f0 = upto

    # -------------------------------------------------------------- energy
    def _energy(self, lo_frame: int, hi_frame: int, n_total: int | None) -> list:
        """RMS energy (dB) of the frames ``lo_frame .. hi_frame - 1``: 25 ms windows centred on ``i / 60``."""
        out: list[float] = []
        floor_power = 10.0 ** (ENERGY_FLOOR_DB / 10.0)
        half = self.width / 2
        for i in range(lo_frame, hi_frame):
            s = round(i / PROSODY_RATE * self.sr - half)  # numpy.rint: halves to even
            lo, hi = max(s, 0), s + self.width
            if n_total is not None:
                hi = min(hi, n_total)
            if hi <= lo:  # wholly past the end: hold the last covered frame
                out.append(out[-1] if out else ENERGY_FLOOR_DB)
                continue
            seg = self._samples(lo, hi)
            out.append(10.0 * math.log10(max(float(np.dot(seg, seg)) / (hi - lo), floor_power)))
        return out

    # ------------------------------------------------------------- advance
    def _energy_upto(self, pos: int) -> int:
        """Frames whose energy window lies wholly in the first ``pos`` samples: rint(i sr / 60 - w / 2) + w <= pos."""
        e_upto = int(math.floor((pos - self.width / 2) * PROSODY_RATE / self.sr)) + 1
        # round() is numpy.rint for floats (halves to even), as in _energy
        while e_upto > 0 and round((e_upto - 1) / PROSODY_RATE * self.sr - self.width / 2) + self.width > pos:
            e_upto -= 1
        while round(e_upto / PROSODY_RATE * self.sr - self.width / 2) + self.width <= pos:
            e_upto += 1
        return e_upto

    def _f0_upto(self, pos: int) -> int:
        """60 Hz frames whose F0 a Praat window ending at ``pos`` could make final (the last at the margin)."""
        return max(int(math.floor((pos / self.sr - self.margin) * PROSODY_RATE)) + 1, 0)

    def next_work(self) -> int:
        """The first sample position at which :meth:`advance` (not at the end) can make a frame final.

        Before it, ``advance`` returns None and changes nothing, so a caller may skip the steps in between.
        """
        if self.f0_pending:  # frames wait for their energy: it is due at every step
            return 0
        # f0_upto = floor((pos / sr - margin) 60) + 1 reaches n_f0 + frames_per_run
        need = self.n_f0 + self.frames_per_run
        if self._work_at[0] == need:
            return self._work_at[1]

        def ready(p):
            return self._f0_upto(p) >= need

        pos = max(int(math.floor(((need - 1) / PROSODY_RATE + self.margin) * self.sr)), 0)
        while not ready(pos):
            pos += 1
        while pos > 0 and ready(pos - 1):
            pos -= 1
        self._work_at = (need, pos)
        return pos

    def advance(self, pos: int, *, final_frames: int | None = None):
        """Make everything final that the audio up to ``pos`` samples allows; return the new z-scores.

        ``final_frames``: at the end of the utterance, the total number of 60 Hz
        frames; all remaining frames are made final (ends as offline).

        Returns
        -------
        ndarray (n, 6) or None
            z-normalised prosody of the newly final frames (frames ``n_feat - n ... n_feat - 1``);
            None when there are none.
        """
        if final_frames is None:
            f0_upto = self._f0_upto(pos)
            if f0_upto - self.n_f0 < self.frames_per_run:
                f0_upto = self.n_f0  # Praat runs once frames_per_run frames can be kept
                if not self.f0_pending:  # nothing can become final: F0 gates every frame
                    return None
            # energy is computed when F0 frames wait for it (the values do not depend on when)
            e_upto, n_total = self._energy_upto(pos), None
        else:
            f0_upto = e_upto = final_frames
            n_total = pos
        if f0_upto > self.n_f0:
            self._commit_f0(pos, f0_upto)
        if e_upto > self.n_energy:
            self.e_pending.extend(self._energy(self.n_energy, e_upto, n_total))
            self.n_energy = e_upto
        n_new = min(len(self.f0_pending), len(self.e_pending))
        if n_new:
            self.raw.extend([f, e] for f, e in zip(self.f0_pending[:n_new], self.e_pending[:n_new]))
            del self.f0_pending[:n_new], self.e_pending[:n_new]
        n_raw = self.raw_start + len(self.raw)
        upto = n_raw if final_frames is not None else n_raw - DERIVATIVE_FRAMES
        if upto <= self.n_feat:
            return None
        lo = max(0, self.n_feat - DERIVATIVE_FRAMES)
        hi = min(n_raw, upto + DERIVATIVE_FRAMES)
        r = self.raw[lo - self.raw_start : hi - self.raw_start]
        feats = _features(r)[self.n_feat - lo : upto - lo]
        self.n_feat = upto
        if len(self.raw) > 64:  # the derivatives look back DERIVATIVE_FRAMES frames
            cut = len(self.raw) - 16
            del self.raw[:cut]
            self.raw_start += cut
        if self.log is not None:
            self.log.append(np.array(feats))
        return self._normalise(feats)

    def _normalise(self, feats: list) -> np.ndarray:
        """Running z-scores: each frame with the statistics including it (Welford, prior-weighted).

        In Python floats, the same IEEE operations as numpy's on the six columns (the same bits),
        because numpy's calls on six values cost more than the arithmetic.
        """
        n, mean, m2 = self.n, self.mean.tolist(), self.m2.tolist()
        rows = [list(r) for r in feats]
        for row in rows:
            n += 1.0
            for i, x in enumerate(row):
                d = x - mean[i]
                mi = mean[i] + d / n
                mean[i] = mi
                m2[i] = m2[i] + d * (x - mi)
                std = math.sqrt(m2[i] / n)
                row[i] = (x - mi) / (1.0 if std < CONSTANT_RTOL * max(1.0, abs(mi)) else std)
        self.n, self.mean, self.m2 = n, np.array(mean), np.array(m2)
        return np.array(rows)

    def raw_features(self) -> np.ndarray:
        """(f0, energy) of the final raw frames still held (for tests and diagnostics)."""
        return np.array(self.raw, dtype=float).reshape(-1, 2)


def _gradient_list(f: list, dx: float) -> list:
    """:func:`bayeshead.features.derivatives._gradient` of one column as a list (the same operations, bits)."""
    n = len(f)
    return [(f[1] - f[0]) / dx] + [(f[j + 1] - f[j - 1]) / (2.0 * dx) for j in range(1, n - 1)] + [(f[-1] - f[-2]) / dx]


def _features(raw: list) -> list:
    """:func:`~bayeshead.features.derivatives.prosody_features` of a few [f0, energy] rows, in Python floats.

    The same operations as numpy's there (so the same bits): on six numbers
    numpy's calls cost more than the arithmetic.
    """
    if len(raw) < 2:
        return [[f, e, 0.0, 0.0, 0.0, 0.0] for f, e in raw]
    dt = 1.0 / float(PROSODY_RATE)
    f0, en = [r[0] for r in raw], [r[1] for r in raw]
    df, de = _gradient_list(f0, dt), _gradient_list(en, dt)
    ddf, dde = _gradient_list(df, dt), _gradient_list(de, dt)
    return [list(row) for row in zip(f0, en, df, de, ddf, dde)]
