"""Speech-like audio from a synthetic utterance's own F0, voicing and energy.

The waveform is a source-filter sketch of a sustained female /a/:

- voiced frames: a Rosenberg glottal pulse train whose instantaneous
  frequency follows F0 (phase accumulation, so no period rounding), its time
  derivative (lip radiation), through a cascade of four formant resonators
  (850, 1220, 2810, 3800 Hz);
- unvoiced frames: Gaussian noise, high-passed at 1 kHz;
- the carrier is normalised to unit RMS in sliding 25 ms windows, then
  multiplied by the amplitude ``10 ** (energy_db / 20)``; three
  multiplicative corrections in the frame domain make the RMS of the waveform
  in 25 ms windows centred on the frame times (:func:`frame_rms_db`) match the
  given energy, i.e. the stored energy feature *is* the waveform's RMS in dB
  re full scale (see ``data_synthetic/README.md`` for the measured error).

Frame ``j`` of the prosody (60 Hz) is centred at ``j / 60`` s.
"""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.io import wavfile

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead._io import atomic_path
from bayeshead._random import as_generator
from bayeshead.data.corpus import PROSODY_RATE, Corpus

WINDOW_S = 0.025
"""RMS analysis window (s), as for the stored energy feature."""
FORMANTS_HZ = ((850.0, 80.0), (1220.0, 100.0), (2810.0, 150.0), (3800.0, 200.0))
"""(frequency, bandwidth) of the formant resonators (Hz)."""
_OPEN = 0.4  # Rosenberg pulse: opening phase, fraction of the period
_CLOSE = 0.16  # closing phase
_VOICING_RAMP_S = 0.005
_CORRECTIONS = 3
_TINY = 1e-12


def synthesize_waveform(
    f0_hz,
    energy_db,
    voiced,
    *,
    sample_rate: int = 16000,
    duration: float | None = None,
    frame_rate: float = PROSODY_RATE,
    rng=None,
) -> np.ndarray:
    """A speech-like waveform following an F0 contour and an energy contour.

    Parameters
    ----------
    f0_hz : array_like, shape (T',)
        F0 in Hz per frame (used where voiced; interpolated values elsewhere
        keep the pulse phase continuous).
    energy_db : array_like, shape (T',)
        Target RMS per frame in dB re full scale (25 ms windows).
    voiced : array_like of bool, shape (T',)
        Voicing per frame.
    sample_rate : int
        Samples per second (at least 8000, so the formants fit).
    duration : float, optional
        Length in seconds; default ``T' / frame_rate``.
    frame_rate : float
        Frame rate of the contours (Hz); frame ``j`` is at ``j / frame_rate``.
    rng : Generator, int or None
        For the noise source.

    Returns
    -------
    ndarray, shape (round(duration * sample_rate),)
        Float samples in [-1, 1]. Samples beyond full scale are clipped with a
        :class:`~bayeshead._errors.BayesheadWarning` (the RMS match then fails
        there).
    """
    f0 = np.asarray(f0_hz, dtype=float)
    energy = np.asarray(energy_db, dtype=float)
    voiced = np.asarray(voiced, dtype=bool)
    if f0.ndim != 1 or f0.size == 0 or energy.shape != f0.shape or voiced.shape != f0.shape:
        raise InputError(
            f"f0_hz, energy_db, voiced: expected 1-D arrays of one length, got {f0.shape}, {energy.shape}, {voiced.shape}"
        )
    if not (np.all(np.isfinite(f0)) and np.all(np.isfinite(energy))):
        raise InputError("f0_hz, energy_db: expected finite values")
    if np.any(f0[voiced] <= 0):
        raise InputError(f"f0_hz: expected positive F0 on voiced frames, got minimum {f0[voiced].min()}")
    sample_rate = int(sample_rate)
    if sample_rate < 8000:
        raise InputError(f"sample_rate: expected at least 8000 Hz, got {sample_rate}")
    duration = f0.size / frame_rate if duration is None else float(duration)
    if not duration > 0:
        raise InputError(f"duration: expected a positive number of seconds, got {duration}")
    rng = as_generator(rng)

    n = max(int(round(duration * sample_rate)), 1)
    ts = np.arange(n) / sample_rate
    tf = np.arange(f0.size) / frame_rate
    f0_fill = f0 if voiced.all() or not voiced.any() else np.interp(tf, tf[voiced], f0[voiced])
    f0_s = np.interp(ts, tf, np.where(f0_fill > 0, f0_fill, 100.0))
    frame_of_sample = np.clip(np.round(ts * frame_rate).astype(int), 0, f0.size - 1)
    ramp = max(int(round(_VOICING_RAMP_S * sample_rate)), 1)
    v = np.convolve(voiced[frame_of_sample].astype(float), np.ones(ramp) / ramp, mode="same")

    phase = np.cumsum(f0_s) / sample_rate
    flow = _rosenberg(phase - np.floor(phase))
    source_v = _formants(np.diff(flow, prepend=flow[0]), sample_rate)
    b, a = signal.butter(2, 1000.0, btype="highpass", fs=sample_rate)
    source_u = signal.lfilter(b, a, rng.standard_normal(n))
    carrier = v * _unit_rms(source_v, v > 0.5) + (1.0 - v) * _unit_rms(source_u, v < 0.5)
    half = max(int(round(WINDOW_S * sample_rate / 2)), 1)
    carrier = carrier / np.sqrt(_moving_mean(carrier**2, half) + _TINY)

    log_gain = np.interp(ts, tf, energy) / 20.0 * np.log(10.0)
    for _ in range(_CORRECTIONS):
        y = carrier * np.exp(log_gain)
        err_db = energy - frame_rms_db(y, sample_rate=sample_rate, frame_rate=frame_rate, n_frames=f0.size)
        log_gain = log_gain + np.interp(ts, tf, err_db) / 20.0 * np.log(10.0)
    y = carrier * np.exp(log_gain)
    peak = float(np.max(np.abs(y)))
    if peak > 1.0:
        warnings.warn(
            f"synthesize_waveform: peak {peak:.2f} exceeds full scale; clipped (lower energy_db to avoid this)",
            BayesheadWarning,
            stacklevel=2,
        )
        y = np.clip(y, -1.0, 1.0)
    return y


def frame_rms_db(
    waveform,
    *,
    sample_rate: int,
    frame_rate: float = PROSODY_RATE,
    window_s: float = WINDOW_S,
    n_frames: int | None = None,
) -> np.ndarray:
    """RMS in dB re full scale in windows centred on the frame times ``j / frame_rate``.

    Windows are rectangular, ``window_s`` long; at the ends only the samples
    inside the signal count.

    Parameters
    ----------
    waveform : array_like, shape (n,)
        Samples in [-1, 1].
    sample_rate : int
    frame_rate : float
    window_s : float
    n_frames : int, optional
        Default: every frame whose centre lies inside the signal.

    Returns
    -------
    ndarray, shape (n_frames,)
        ``20 log10 RMS`` (a silent window gives -240 dB rather than -inf).
    """
    x = np.asarray(waveform, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise InputError(f"waveform: expected a non-empty 1-D array, got shape {x.shape}")
    if n_frames is None:
        n_frames = int(np.ceil(x.size / sample_rate * frame_rate))
    centre = np.round(np.arange(n_frames) / frame_rate * sample_rate).astype(int)
    half = max(int(round(window_s * sample_rate / 2)), 1)
    lo = np.clip(centre - half, 0, x.size)
    hi = np.clip(centre + half, 0, x.size)
    cs = np.concatenate([[0.0], np.cumsum(x * x)])
    count = np.maximum(hi - lo, 1)
    power = (cs[hi] - cs[lo]) / count
    return 10.0 * np.log10(np.maximum(power, 1e-24))


def write_corpus_wavs(corpus, folder, *, sample_rate: int = 16000, force: bool = False, rng=None) -> Corpus:
    """Write one 16-bit PCM WAV per utterance and return the corpus with audio paths set.

    Parameters
    ----------
    corpus : Corpus or SyntheticCorpus
        With a :class:`~bayeshead.synthetic.generator.SyntheticCorpus` the true
        voicing drives the source; with a plain :class:`Corpus` (prosody
        only) voicing is estimated as the frames within 12 dB of the
        utterance's 90th energy percentile, which only approximates the
        generator's nuclei.
    folder : path-like
        Output folder (created if missing); files are ``{utterance_id}.wav``.
    sample_rate : int
    force : bool
        Overwrite existing files; otherwise an existing file is an error,
        raised before anything is written.
    rng : Generator, int or None
        Noise of the unvoiced source (one spawned stream per utterance).

    Returns
    -------
    Corpus
        The same utterances with ``audio`` set to the written files.
    """
    truth = getattr(corpus, "renditions", None)
    base = getattr(corpus, "corpus", corpus)
    if not isinstance(base, Corpus):
        raise InputError(f"corpus: expected a Corpus or SyntheticCorpus, got {type(corpus).__name__}")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: output exists and is not a folder")
    paths = [folder / f"{u.utterance_id}.wav" for u in base]
    if not force:
        existing = [p for p in paths if p.exists()]
        if existing:
            raise InputError(f"{existing[0]}: output exists ({len(existing)} of {len(paths)} files); use --force to overwrite")
    folder.mkdir(parents=True, exist_ok=True)
    rngs = as_generator(rng).spawn(len(base))
    out = []
    for u, path, r in zip(base, paths, rngs):
        if not u.has_prosody:
            raise InputError(f"utterance {u.utterance_id}: no prosody to synthesise audio from")
        if truth is not None and u.utterance_id in truth:
            t = truth[u.utterance_id]
            f0, energy, voiced = t.f0_hz, t.energy_db, t.voiced
        else:
            f0, energy = u.prosody[:, 0], u.prosody[:, 1]
            voiced = energy >= np.percentile(energy, 90) - 12.0
        y = synthesize_waveform(f0, energy, voiced, sample_rate=sample_rate, duration=u.duration, rng=r)
        pcm = np.round(np.clip(y, -1.0, 1.0) * 32767.0).astype(np.int16)
        with atomic_path(path, force=force) as tmp:
            wavfile.write(tmp, sample_rate, pcm)
        out.append(u.replace(audio=os.fspath(path)))
    return Corpus(out, name=base.name)


def _rosenberg(frac: np.ndarray) -> np.ndarray:
    """Rosenberg glottal flow over one period, ``frac`` in [0, 1)."""
    rise = 0.5 * (1.0 - np.cos(np.pi * frac / _OPEN))
    fall = np.cos(np.pi * (frac - _OPEN) / (2.0 * _CLOSE))
    return np.where(frac < _OPEN, rise, np.where(frac < _OPEN + _CLOSE, fall, 0.0))


def _formants(x: np.ndarray, sample_rate: int) -> np.ndarray:
    """Cascade of two-pole resonators (Klatt 1980), unit gain at 0 Hz each."""
    for freq, bw in FORMANTS_HZ:
        if freq >= sample_rate / 2:
            continue
        c = -np.exp(-2.0 * np.pi * bw / sample_rate)
        b = 2.0 * np.exp(-np.pi * bw / sample_rate) * np.cos(2.0 * np.pi * freq / sample_rate)
        x = signal.lfilter([1.0 - b - c], [1.0, -b, -c], x)
    return x


def _unit_rms(x: np.ndarray, where: np.ndarray) -> np.ndarray:
    power = float(np.mean(x[where] ** 2)) if where.any() else float(np.mean(x**2))
    return x / np.sqrt(power + _TINY)


def _moving_mean(x: np.ndarray, half: int) -> np.ndarray:
    """Mean over ``[i - half, i + half)`` (shorter at the ends)."""
    cs = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(x.size)
    lo = np.clip(i - half, 0, x.size)
    hi = np.clip(i + half, 0, x.size)
    return (cs[hi] - cs[lo]) / np.maximum(hi - lo, 1)
