"""Prosody of long WAV files chunk by chunk, in memory that does not grow with the length.

:func:`wav_prosody` is :func:`~bayeshead.features.prosody.extract_prosody`
for a WAV file. A file of at most one chunk (:data:`CHUNK_SECONDS`) goes
through :func:`~bayeshead.features.audio.load_audio` and ``extract_prosody``
unchanged, so its features are bit-identical to those. A longer file is
read a chunk at a time (:class:`~bayeshead.features.audio.WavStream`) and
never held whole:

- Energy is exact: the running sum of squares is carried from chunk to
  chunk in the same order as :func:`~bayeshead.features.prosody.rms_energy_db`
  adds it, so the result equals the whole-file computation bit for bit.
- F0: each chunk is analysed by Praat with :data:`MARGIN_SECONDS` of audio
  on either side, and only its central frames are kept. The chunk is cut so
  that its pitch frames fall on the frames of the whole-file analysis (Praat
  centres the frames on the sound), and Praat's silence threshold, relative
  to the sound's absolute peak, is given the whole file's peak by setting
  one sample at the outer edge of a margin to it. Frame by frame the
  autocorrelation is then that of the whole file; what can still differ is
  the path finder's choice between candidates (a Viterbi search over the
  whole sound, whose influence fades over a few frames; the margins are
  dropped). The chosen frames are stitched into one Praat Pitch on the
  whole file's grid, and *Smooth* and *Interpolate* run on it once, so an
  unvoiced stretch across a seam is filled as in the whole file. On 30
  minutes of tiled CREMA-D speech, and on clips at random gains with a 7 s
  pause across a seam, the features were bit-identical to the whole-file
  analysis (tests/test_long_audio.py checks about a minute).
- The automatic pitch range's first pass is done the same way, chunk by
  chunk, and its quantiles taken over all the kept frames.
"""
from __future__ import annotations

import math

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.corpus import PROSODY_RATE
from bayeshead.features.audio import WavStream, load_audio
from bayeshead.features.prosody import (
    ENERGY_WINDOW_S,
    PERIODS_PER_WINDOW,
    _PITCH_TIME_STEP,
    Prosody,
    _check_range,
    _energy_from_sums,
    _energy_windows,
    _first_pass_range,
    _from_pitch,
    _options,
    _praat_pitch,
    _range_from_first_pass,
    extract_prosody,
)

__all__ = ["CHUNK_SECONDS", "MARGIN_SECONDS", "wav_motion_frames", "wav_prosody"]

CHUNK_SECONDS = 60.0
"""Audio analysed per chunk (s); files up to this long are analysed whole."""
MARGIN_SECONDS = 2.0
"""Audio on either side of a chunk given to Praat and then dropped (s)."""
_ALIGN_TOLERANCE = 1e-6
"""Largest offset (in frames) between a chunk's pitch frames and the whole file's taken as aligned."""


def wav_prosody(
    path,
    *,
    pitch_floor: float | None = None,
    pitch_ceiling: float | None = None,
    sex: str | None = None,
    n_frames: int | None = None,
    chunk_seconds: float = CHUNK_SECONDS,
) -> Prosody:
    """:func:`~bayeshead.features.prosody.extract_prosody` of a WAV file, chunk by chunk if it is long.

    Parameters
    ----------
    path : str or path-like
        The WAV file.
    pitch_floor, pitch_ceiling, sex, n_frames
        As in :func:`~bayeshead.features.prosody.extract_prosody`.
    chunk_seconds : float
        Files longer than this are analysed in chunks of about this length
        (see the module notes); shorter ones exactly as ``extract_prosody(load_audio(path))``.

    Returns
    -------
    Prosody

    Raises
    ------
    InputError
        As :func:`~bayeshead.features.audio.load_audio` and ``extract_prosody``;
        the message names the file.
    """
    try:
        seconds = float(chunk_seconds)
    except (TypeError, ValueError):
        seconds = math.nan
    if not math.isfinite(seconds) or seconds < 4 * MARGIN_SECONDS:
        raise InputError(f"chunk_seconds: expected a number of seconds >= {4 * MARGIN_SECONDS:g}, got {chunk_seconds!r}")
    stream = WavStream(path)
    chunk = int(round(seconds * stream.sample_rate))
    if stream.n_samples <= chunk:
        del stream
        return extract_prosody(load_audio(path), pitch_floor=pitch_floor, pitch_ceiling=pitch_ceiling, sex=sex, n_frames=n_frames)
    where = stream.path
    sex_range, floor, ceiling, n_frames = _options(stream, where, pitch_floor, pitch_ceiling, sex, n_frames)
    _mean, peak = stream.scan()
    n_tiles = -(-stream.n_samples // chunk)
    tiles = np.rint(np.linspace(0, stream.n_samples, n_tiles + 1)).astype(np.int64)
    if floor is None or ceiling is None:
        if sex_range is not None:
            default = sex_range
        else:
            first_floor, first_ceiling = _first_pass_range(floor, ceiling)
            first_ceiling = min(first_ceiling, stream.sample_rate / 2)
            _check_range(first_floor, first_ceiling, stream, where)
            f0 = _ChunkedPitch(stream, tiles, peak, first_floor, first_ceiling, None).first_pass()
            default = _range_from_first_pass(f0, stream, first_floor, first_ceiling)
        floor = default[0] if floor is None else floor
        ceiling = default[1] if ceiling is None else ceiling
    _check_range(floor, ceiling, stream, where)

    times = np.arange(n_frames) / PROSODY_RATE
    pitch = _ChunkedPitch(stream, tiles, peak, floor, ceiling, _PITCH_TIME_STEP)
    raw, energy = pitch.second_pass(times)
    out = _from_pitch(raw, times, energy, stream, floor, ceiling, where)
    del raw
    _release_heap()
    return out


def wav_motion_frames(path) -> tuple[int, int]:
    """Frames of head motion (120 Hz, ``round(duration * 120)``, at least 1) and of prosody (60 Hz) for a WAV file.

    Reads the header only (InputError naming the file as :func:`load_audio`).
    """
    from bayeshead.data.corpus import MOTION_RATE
    from bayeshead.features.derivatives import n_prosody_frames

    stream = WavStream(path)
    n = max(int(round(stream.duration * MOTION_RATE)), 1)
    return n, n_prosody_frames(n)


class _ChunkedPitch:
    """Praat's *To Pitch (ac)* over a :class:`WavStream`, one tile (plus margins) at a time."""

    def __init__(self, stream: WavStream, tiles: np.ndarray, peak: float, floor: float, ceiling: float, time_step):
        self.stream, self.tiles, self.peak = stream, tiles, float(peak)
        self.floor, self.ceiling, self.time_step = float(floor), float(ceiling), time_step
        # Praat's default time step of the ac method is a quarter of its window (3 periods of the floor)
        self.window = PERIODS_PER_WINDOW / self.floor
        self.dt = time_step if time_step is not None else self.window / 4
        self.n_frames, self.t1 = self._frames(0, stream.n_samples)

    def _frames(self, start: int, stop: int) -> tuple[int, float]:
        """Praat's frame count and first frame time of samples ``start ... stop - 1`` (Sampled_shortTermAnalysis)."""
        sr = self.stream.sample_rate
        n = math.floor(((stop - start) / sr - self.window) / self.dt) + 1
        mid = start / sr + 0.5 * (stop - start) / sr
        return n, mid - 0.5 * n * self.dt + 0.5 * self.dt

    def frame_times(self) -> np.ndarray:
        return self.t1 + np.arange(self.n_frames) * self.dt

    def _padding(self, start: int, stop: int) -> tuple[int, int]:
        """Zeros to put before and after samples ``[start, stop)`` so that the chunk's frames lie on the grid.

        Praat centres its frames on the sound, so a chunk's frames are offset
        from the whole file's by a fraction of a frame that depends on where
        the chunk starts and how long it is; a few hundred samples of padding
        at the outer edges of the margins (or of the file) remove it. The
        padded samples are outside every window of the whole file's frames.
        """
        sr = self.stream.sample_rate
        reach = min(int(math.ceil(2 * sr * self.dt)) + 2, 2000)
        d, g = np.meshgrid(np.arange(reach), np.arange(reach), indexing="ij")
        n = stop - start + d + g
        nc = np.floor((n / sr - self.window) / self.dt) + 1
        first = (start - d) / sr + 0.5 * n / sr - 0.5 * nc * self.dt + 0.5 * self.dt
        off = (first - self.t1) / self.dt
        miss = np.abs(off - np.rint(off))
        ok = miss < _ALIGN_TOLERANCE
        cost = np.where(ok, d + g, np.inf) if ok.any() else miss
        i, j = np.unravel_index(np.argmin(cost), cost.shape)
        return int(i), int(j)

    def _chunks(self):
        """Per tile ``[a, b)``: its samples, the chunk's Praat pitch, the grid frames kept ``[lo, hi)``
        and where they are in the chunk's frames ``[j0, j1)``."""
        import parselmouth

        sr = self.stream.sample_rate
        times = self.frame_times()
        margin = int(math.ceil(MARGIN_SECONDS * sr))
        for a, b in zip(self.tiles[:-1].tolist(), self.tiles[1:].tolist()):
            s, e = max(0, a - margin), min(self.stream.n_samples, b + margin)
            before, after = self._padding(s, e)
            x = np.concatenate([np.zeros(before), self.stream.read(s, e), np.zeros(after)])
            s -= before
            tile = x[a - s : b - s]  # the edge sample set below lies in a margin, outside the tile
            natural = float(np.max(np.abs(x - x.mean())))
            if natural < self.peak:  # Praat's silence threshold is relative to the whole sound's peak
                i = 0 if a > 0 else x.size - 1
                total, n = float(x.sum()), x.size
                x[i] = (self.peak + (total - x[i]) / n) / (1.0 - 1.0 / n)  # |x[i] - mean| = peak
            sound = parselmouth.Sound(x, sampling_frequency=sr, start_time=s / sr)
            pitch = _praat_pitch(sound, self.floor, self.ceiling, time_step=self.time_step)
            first = int(round((pitch.xs()[0] - self.t1) / self.dt))
            lo, hi = (int(k) for k in np.searchsorted(times, [a / sr, b / sr]))
            if b == self.stream.n_samples:
                hi = self.n_frames
            if first > lo or first + pitch.n_frames < hi:  # margins of 2 s always cover the tile
                raise InputError(f"{self.stream.path}: chunked pitch analysis lost frames {lo}-{hi} (internal error)")
            yield a, b, tile, pitch, lo, hi, lo - first, hi - first

    def first_pass(self) -> np.ndarray:
        """Voiced F0 (Hz) of the whole file's frames, as ``to_pitch_ac`` of the whole file would give."""
        out = []
        for _a, _b, _tile, pitch, _lo, _hi, j0, j1 in self._chunks():
            f = pitch.selected_array["frequency"][j0:j1]
            out.append(f[f > 0])
        return np.concatenate(out)

    def second_pass(self, times: np.ndarray):
        """(the whole file's Praat pitch, stitched from the chunks' central frames; energy in dB at ``times``).

        The pitch is rebuilt as one Praat object on the whole file's frame
        grid, so that *Smooth* and *Interpolate* see the whole contour (an
        unvoiced stretch can run past a chunk's margins) and give what they
        give on the whole file.
        """
        from parselmouth.praat import call

        n = self.stream.n_samples
        lo_s, hi_s, count = _energy_windows(n, self.stream.sample_rate, times, ENERGY_WINDOW_S)
        sum_lo, sum_hi = np.zeros(times.size), np.zeros(times.size)
        frequency = np.zeros(self.n_frames)
        carry, grid = 0.0, None
        for a, b, tile, pitch, lo, hi, j0, j1 in self._chunks():
            frequency[lo:hi] = pitch.selected_array["frequency"][j0:j1]
            grid = grid or (pitch.dx, self.t1, pitch.ceiling)
            # csum[a + j] for j = 0 ... b - a, added in the order of rms_energy_db's np.cumsum
            csum = np.cumsum(np.concatenate(([carry], tile * tile)))
            carry = float(csum[-1])
            for sums, idx in ((sum_lo, lo_s), (sum_hi, hi_s)):
                sel = (idx > a) & (idx <= b)
                sums[sel] = csum[idx[sel] - a]
        dx, x1, ceiling = grid
        matrix = call("Create Matrix", "f0", 0.0, n / self.stream.sample_rate, self.n_frames, dx, x1, 1, 1, 1, 1, 1, "0")
        matrix.values = frequency[None, :]
        whole = call(matrix, "To Pitch")
        whole.ceiling = ceiling
        return whole, _energy_from_sums(sum_lo, sum_hi, count)


def _release_heap() -> None:
    """Hand the memory Praat freed back to the system (glibc keeps it otherwise; a no-op elsewhere).

    Smoothing the whole file's contour allocates and frees some 60 MB in
    small blocks; without this the synthesis that follows starts from that
    much more resident memory.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim(0)
    except (OSError, AttributeError):
        pass
