"""Prosody from audio: F0 (Praat) and RMS energy on the 60 Hz grid.

Pipeline (docs/method/data.md):

1. F0 with Praat through parselmouth: *To Pitch (ac)* with the standard
   settings, time step 1/120 s (twice the grid rate), then *Smooth*
   (bandwidth :data:`SMOOTH_BANDWIDTH_HZ`) and *Interpolate*, so unvoiced
   frames inside the utterance carry linearly interpolated F0. Praat leaves
   leading and trailing unvoiced frames at 0; they hold the nearest voiced
   value. The contour is resampled linearly onto the grid (held at the ends).
2. Energy: RMS of the waveform in a window of exactly
   :data:`ENERGY_WINDOW_S` (``round(0.025 * sample_rate)`` samples) centred
   on each grid time, in dB re full scale, floored at
   :data:`ENERGY_FLOOR_DB`. Computed here (cumulative sums, O(N)), not with
   Praat's intensity, whose window depends on the pitch floor.
3. The derivatives with :func:`bayeshead.features.derivatives.prosody_features`.

The grid is aligned to t = 0: frame i is at ``t_i = i / 60`` s, with
``T = ceil(duration * 60)`` frames unless ``n_frames`` is given (to match
head motion, ``n_frames = n_prosody_frames(T_motion)``). Time follows
Praat's convention (sample k is centred at ``(k + 0.5) / sample_rate``).

Edges of the energy window: a window that sticks out of the signal is the
RMS of the samples it covers (not zero-padded, which would put an artificial
3 dB dip at both ends, and not reflected, which invents signal). Frames past
the end of the audio (``n_frames`` larger than the audio) hold the last
frame's energy, as F0 holds its last value.
"""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.corpus import PROSODY_FEATURES, PROSODY_RATE
from bayeshead.features.audio import Audio, load_audio
from bayeshead.features.derivatives import prosody_features

PITCH_RANGES = {"female": (100.0, 500.0), "male": (60.0, 300.0)}
"""Default (pitch floor, pitch ceiling) in Hz per speaker sex."""
FIRST_PASS_RANGE = (60.0, 700.0)
"""Pitch range (Hz) of the first pass of the automatic range estimate."""
AUTO_QUANTILES = (0.25, 0.75)
"""Quantiles of first-pass voiced F0 that set the automatic range."""
AUTO_FACTORS = (0.75, 1.5)
"""Automatic range: floor = 0.75 q25, ceiling = 1.5 q75 (see :func:`auto_pitch_range`)."""
AUTO_FLOOR_BOUNDS = (50.0, 200.0)
AUTO_CEILING_BOUNDS = (300.0, 800.0)
SMOOTH_BANDWIDTH_HZ = 10.0
"""Bandwidth of Praat's Pitch: Smooth."""
ENERGY_WINDOW_S = 0.025
"""RMS window length in seconds."""
ENERGY_FLOOR_DB = -100.0
"""Lowest energy reported (dB re full scale), about the quantisation noise of
16-bit audio, so digital silence does not produce -inf (or -200 dB outliers
that would dominate the derivatives and the per-speaker statistics)."""
PERIODS_PER_WINDOW = 3
"""Praat's autocorrelation window is 3 periods of the pitch floor long."""
_PITCH_TIME_STEP = 1.0 / (2 * PROSODY_RATE)


@dataclasses.dataclass(frozen=True, eq=False)
class Prosody:
    """Prosodic features of one utterance on the 60 Hz grid.

    Attributes
    ----------
    features : ndarray, shape (T, 6)
        Columns :data:`~bayeshead.data.corpus.PROSODY_FEATURES` in the units
        :data:`~bayeshead.data.corpus.PROSODY_UNITS` (Hz, dB re full scale,
        per second and per second squared).
    voiced : ndarray of bool, shape (T,)
        Praat found the frame voiced (else its F0 is interpolated or held).
    times : ndarray, shape (T,)
        Frame times ``i / 60`` in seconds.
    pitch_floor, pitch_ceiling : float
        The pitch range used (Hz).
    sample_rate : int
        Sample rate of the audio (Hz).
    source : str
        The audio file, or ``"<array>"``.
    """

    features: np.ndarray
    voiced: np.ndarray
    times: np.ndarray
    pitch_floor: float
    pitch_ceiling: float
    sample_rate: int
    source: str

    def __post_init__(self):
        for name in ("features", "voiced", "times"):
            getattr(self, name).setflags(write=False)

    @property
    def n_frames(self) -> int:
        return int(self.features.shape[0])

    @property
    def f0(self) -> np.ndarray:
        """F0 in Hz, shape (T,) (interpolated through unvoiced frames)."""
        return self.features[:, PROSODY_FEATURES.index("f0")]

    @property
    def energy(self) -> np.ndarray:
        """RMS energy in dB re full scale, shape (T,)."""
        return self.features[:, PROSODY_FEATURES.index("energy")]

    @property
    def voiced_fraction(self) -> float:
        return float(self.voiced.mean())

    def __repr__(self) -> str:
        return (
            f"Prosody({os.path.basename(self.source)!r}, {self.n_frames} frames, "
            f"{100 * self.voiced_fraction:.0f}% voiced, pitch range "
            f"{self.pitch_floor:.0f}-{self.pitch_ceiling:.0f} Hz)"
        )


def min_duration(pitch_floor: float) -> float:
    """Shortest audio (s) Praat can analyse with ``pitch_floor`` (3 periods)."""
    return PERIODS_PER_WINDOW / float(pitch_floor)


def _positive_hz(value, name: str) -> float | None:
    if value is None:
        return None
    try:
        hz = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a frequency in Hz, got {value!r}") from None
    if not math.isfinite(hz) or hz <= 0:
        raise InputError(f"{name}: expected a positive, finite frequency in Hz, got {value!r}")
    return hz


def _sex_range(sex) -> tuple[float, float]:
    key = str(sex).strip().lower()
    key = {"f": "female", "m": "male"}.get(key, key)
    if key not in PITCH_RANGES:
        raise InputError(f"sex: expected 'female' or 'male' (or None for automatic), got {sex!r}")
    return PITCH_RANGES[key]


def _check_range(floor: float, ceiling: float, audio: Audio, where: str) -> None:
    if ceiling <= floor:
        raise InputError(f"{where}: pitch_ceiling ({ceiling:g} Hz) must be above pitch_floor ({floor:g} Hz)")
    nyquist = audio.sample_rate / 2
    if ceiling > nyquist:
        raise InputError(
            f"{where}: pitch_ceiling {ceiling:g} Hz is above the Nyquist frequency "
            f"{nyquist:g} Hz of audio sampled at {audio.sample_rate} Hz"
        )
    need = min_duration(floor)
    if audio.duration < need:
        raise InputError(
            f"{where}: audio is {audio.duration * 1000:.1f} ms long, shorter than one pitch analysis "
            f"window ({need * 1000:.1f} ms = {PERIODS_PER_WINDOW} periods of the pitch floor {floor:g} Hz)"
        )


def _praat_pitch(sound, floor: float, ceiling: float, *, time_step: float | None):
    import parselmouth

    try:
        return sound.to_pitch_ac(time_step=time_step, pitch_floor=floor, pitch_ceiling=ceiling)
    except parselmouth.PraatError as exc:  # pre-checked; kept so Praat's own limits read as one line
        raise InputError(f"Praat pitch analysis failed: {str(exc).splitlines()[0]}") from None


def _voiced_f0(pitch) -> np.ndarray:
    f = pitch.selected_array["frequency"]
    return f[f > 0]


def auto_pitch_range(audio: Audio, *, first_pass=FIRST_PASS_RANGE, sound=None) -> tuple[float, float]:
    """Speaker-adapted pitch range by the two-pass method of De Looze & Hirst.

    A first Praat pass over ``first_pass`` (default :data:`FIRST_PASS_RANGE`,
    Hz) gives the voiced F0 distribution; then ``floor = 0.75 q25`` and
    ``ceiling = 1.5 q75``, clipped to :data:`AUTO_FLOOR_BOUNDS` and
    :data:`AUTO_CEILING_BOUNDS` (and to the Nyquist frequency).

    Parameters
    ----------
    audio : Audio
    first_pass : (float, float)
        Pitch floor and ceiling of the first pass, Hz.
    sound : parselmouth.Sound, optional
        ``audio`` already converted (saves a copy).

    Returns
    -------
    (float, float)
        Pitch floor and ceiling in Hz.

    Notes
    -----
    The quartiles are the published rule. Wider quantiles (q15/q85) were
    tried and rejected: a 60 Hz first pass finds creak and sub-harmonics in
    15-25 % of the voiced frames of some CREMA-D clips of a female speaker
    (1002_DFA_DIS: q15 = 80 Hz, q25 = 179 Hz), so q15 drags the floor to
    60 Hz where q25 gives 134 Hz; the ceilings agree within 2-6 %.

    References
    ----------
    C. De Looze and D. J. Hirst, "Detecting changes in key and range for the
    automatic modelling and coding of intonation", Speech Prosody 2008.
    """
    import parselmouth

    where = audio.path or "<array>"
    floor, ceiling = float(first_pass[0]), min(float(first_pass[1]), audio.sample_rate / 2)
    _check_range(floor, ceiling, audio, where)
    if sound is None:
        sound = parselmouth.Sound(audio.samples, sampling_frequency=audio.sample_rate)
    f0 = _voiced_f0(_praat_pitch(sound, floor, ceiling, time_step=None))
    return _range_from_first_pass(f0, audio, floor, ceiling)


def _range_from_first_pass(f0: np.ndarray, audio, floor: float, ceiling: float) -> tuple[float, float]:
    """:func:`auto_pitch_range` from the first pass's voiced F0 (Hz)."""
    if f0.size == 0:
        raise _no_voiced(audio, floor, ceiling)
    q_lo, q_hi = np.quantile(f0, AUTO_QUANTILES)
    floor = float(np.clip(AUTO_FACTORS[0] * q_lo, *AUTO_FLOOR_BOUNDS))
    ceiling = float(np.clip(AUTO_FACTORS[1] * q_hi, *AUTO_CEILING_BOUNDS))
    return floor, min(ceiling, audio.sample_rate / 2)


def _no_voiced(audio: Audio, floor: float, ceiling: float) -> InputError:
    return InputError(
        f"{audio.path or '<array>'}: no voiced frame found in {audio.duration:.3f} s of audio "
        f"with pitch floor {floor:g} Hz and ceiling {ceiling:g} Hz; expected voiced speech"
    )


def rms_energy_db(samples, sample_rate: int, times, *, window: float = ENERGY_WINDOW_S) -> np.ndarray:
    """RMS energy (dB re full scale) in windows centred on ``times``.

    Parameters
    ----------
    samples : array_like, shape (N,)
        Waveform, full scale 1.0; sample k is centred at ``(k + 0.5) / sample_rate``.
    sample_rate : int
        Hz.
    times : array_like, shape (T,)
        Window centres in seconds.
    window : float
        Window length in seconds (``round(window * sample_rate)`` samples, at least 1).

    Returns
    -------
    ndarray, shape (T,)
        ``20 log10(max(rms, 10**(ENERGY_FLOOR_DB / 20)))``. Windows partly
        outside the signal average over the samples they cover; windows
        wholly outside hold the nearest covered frame (all floor if none).
    """
    x = np.asarray(samples, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if x.ndim != 1 or t.ndim != 1:
        raise InputError(f"rms_energy_db: samples and times must be 1-D, got {x.shape} and {t.shape}")
    lo, hi, count = _energy_windows(x.shape[0], sample_rate, t, window)
    csum = np.concatenate(([0.0], np.cumsum(x * x)))
    return _energy_from_sums(csum[lo], csum[hi], count)


def _energy_windows(n: int, sample_rate: int, t: np.ndarray, window: float):
    """Sample ranges ``[lo, hi)`` (clipped to the signal) and their lengths of the windows centred on ``t``."""
    width = max(1, int(round(window * sample_rate)))
    # Window [s, s + width) has its centre at (s + width / 2) / sample_rate.
    start = np.rint(t * sample_rate - width / 2).astype(np.int64)
    lo = np.clip(start, 0, n)
    hi = np.clip(start + width, 0, n)
    return lo, hi, hi - lo


def _energy_from_sums(sum_lo: np.ndarray, sum_hi: np.ndarray, count: np.ndarray) -> np.ndarray:
    """dB energy from the running sum of squares at the window ends (see :func:`rms_energy_db`)."""
    floor_power = 10.0 ** (ENERGY_FLOOR_DB / 10.0)
    covered = np.flatnonzero(count > 0)
    if covered.size == 0:
        return np.full(count.shape, ENERGY_FLOOR_DB)
    # Rounding of the running sum is ~eps * sum(x**2): for 60 s at 48 kHz full scale that is
    # ~1e-12 in power per window, far below the floor (1e-10). It can still dip a difference
    # a hair below 0 after loud passages, hence the clamp.
    power = np.maximum(sum_hi[covered] - sum_lo[covered], 0.0) / count[covered]
    power = np.maximum(power, floor_power)
    if covered.size < count.size:  # windows wholly outside the signal hold the nearest covered one
        power = np.interp(np.arange(count.size), covered, power)
    return 10.0 * np.log10(power)


def extract_prosody(
    audio_or_path,
    *,
    pitch_floor: float | None = None,
    pitch_ceiling: float | None = None,
    sex: str | None = None,
    n_frames: int | None = None,
) -> Prosody:
    """F0, energy and their derivatives at 60 Hz from a WAV file or :class:`Audio`.

    Parameters
    ----------
    audio_or_path : Audio or path-like
        The speech (WAV paths are read with :func:`load_audio`).
    pitch_floor, pitch_ceiling : float, optional
        Pitch range in Hz. Values given always win; the rest come from
        ``sex`` or, when ``sex`` is None, from :func:`auto_pitch_range`.
    sex : {'female', 'male'}, optional
        Default range: female 100-500 Hz, male 60-300 Hz.
    n_frames : int, optional
        Number of 60 Hz frames (default ``ceil(duration * 60)``).

    Returns
    -------
    Prosody
        ``features`` (T, 6), ``voiced`` (T,), ``times`` (T,) = i / 60.

    Raises
    ------
    InputError
        Unreadable audio, an invalid pitch range, audio shorter than one
        pitch analysis window (``3 / pitch_floor`` s), or no voiced frame.
    """
    import parselmouth

    audio = audio_or_path if isinstance(audio_or_path, Audio) else load_audio(audio_or_path)
    where = audio.path or "<array>"
    sex_range, floor, ceiling, n_frames = _options(audio, where, pitch_floor, pitch_ceiling, sex, n_frames)

    sound = parselmouth.Sound(audio.samples, sampling_frequency=audio.sample_rate)
    if floor is None or ceiling is None:
        if sex_range is not None:
            default = sex_range
        else:
            default = auto_pitch_range(audio, first_pass=_first_pass_range(floor, ceiling), sound=sound)
        floor = default[0] if floor is None else floor
        ceiling = default[1] if ceiling is None else ceiling
    _check_range(floor, ceiling, audio, where)

    pitch = _praat_pitch(sound, floor, ceiling, time_step=_PITCH_TIME_STEP)
    times = np.arange(n_frames) / PROSODY_RATE
    return _from_pitch(pitch, times, rms_energy_db(audio.samples, audio.sample_rate, times), audio, floor, ceiling, where)


def _from_pitch(pitch, times, energy, audio, floor: float, ceiling: float, where: str) -> Prosody:
    """The Prosody of Praat's raw pitch on the whole signal: Smooth, Interpolate, the 60 Hz ``times``.

    ``energy`` is the energy contour on ``times``; ``audio`` (an Audio or a WavStream) names the
    signal in errors and gives its rate.
    """
    smoothed = pitch.smooth(SMOOTH_BANDWIDTH_HZ)
    is_voiced = smoothed.selected_array["frequency"] > 0  # Smooth keeps Praat's voicing decisions
    if not is_voiced.any():
        raise _no_voiced(audio, floor, ceiling)
    f0, voiced = _on_grid(
        np.asarray(smoothed.xs()), is_voiced, smoothed.interpolate().selected_array["frequency"], smoothed.dt, times
    )
    del smoothed
    return Prosody(
        features=prosody_features(f0, energy, rate=PROSODY_RATE),
        voiced=voiced,
        times=times,
        pitch_floor=float(floor),
        pitch_ceiling=float(ceiling),
        sample_rate=audio.sample_rate,
        source=where,
    )


def _on_grid(frame_times, is_voiced, f0_frames, dt: float, times):
    """Praat's smoothed, interpolated pitch frames onto the 60 Hz ``times``: (f0, voiced)."""
    known = f0_frames > 0
    # Interior gaps are already filled by Praat; np.interp holds the ends at the nearest voiced value.
    f0_frames = np.interp(frame_times, frame_times[known], f0_frames[known])
    f0 = np.interp(times, frame_times, f0_frames)
    nearest = np.rint((times - frame_times[0]) / dt).astype(np.int64)
    inside = (nearest >= 0) & (nearest < frame_times.size)
    voiced = np.zeros(times.size, dtype=bool)
    voiced[inside] = is_voiced[nearest[inside]]
    return f0, voiced


def _options(audio, where: str, pitch_floor, pitch_ceiling, sex, n_frames):
    """:func:`extract_prosody`'s options checked: (sex range or None, floor or None, ceiling or None, n_frames)."""
    sex_range = None if sex is None else _sex_range(sex)
    floor = _positive_hz(pitch_floor, "pitch_floor")
    ceiling = _positive_hz(pitch_ceiling, "pitch_ceiling")
    if floor is not None and ceiling is not None and ceiling <= floor:
        raise InputError(f"{where}: pitch_ceiling ({ceiling:g} Hz) must be above pitch_floor ({floor:g} Hz)")
    if n_frames is None:
        # Integer arithmetic: 2.0 s * 60 must give 120 frames, not ceil(120.00000000000001).
        n_frames = -(-audio.n_samples * PROSODY_RATE // audio.sample_rate)
    elif isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise InputError(f"n_frames: expected a positive integer, got {n_frames!r}")
    return sex_range, floor, ceiling, int(n_frames)


def _first_pass_range(floor: float | None, ceiling: float | None) -> tuple[float, float]:
    """A given bound also bounds the first pass (a given floor sets the minimum duration)."""
    return (floor or FIRST_PASS_RANGE[0], ceiling or max(FIRST_PASS_RANGE[1], 2 * (floor or 0)))
