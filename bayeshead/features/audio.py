"""Reading and validating WAV audio: :class:`Audio` and :func:`load_audio`.

Any sample rate and channel count is accepted; channels are mixed down to
mono by averaging. Supported encodings are those of
:func:`scipy.io.wavfile.read`: 8-bit unsigned, 16/24/32/64-bit signed integer
and 32/64-bit float PCM, including ``WAVE_FORMAT_EXTENSIBLE``. Integer
samples are scaled to full scale 1.0 (``int16 / 32768``, ``(uint8 - 128) /
128``, 24-bit by its 32-bit left-justified container, ...), so they lie in
``[-1, 1)``. Float samples are taken as written, full scale 1.0: values
beyond +-1 are kept, not clipped (clipping would distort the energy).

Before decoding, the RIFF chunk layout is walked (a few header reads) so that
an empty, foreign or truncated file gets a one-line :class:`InputError`
naming the file, rather than a decoder traceback.
"""
from __future__ import annotations

import dataclasses
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadWarning, InputError

CLIPPING_LEVEL = 0.999
"""Samples at or above this magnitude (full scale 1.0) count as clipped."""
CLIPPED_FRACTION = 0.001
"""Warn when more than this fraction of the samples of a channel is clipped
(clean speech normalised to full scale has a handful of such samples, far below 0.1 %)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Audio:
    """A mono waveform.

    Parameters
    ----------
    samples : array_like, shape (N,)
        Waveform, full scale 1.0 (float64, finite; stored read-only).
    sample_rate : int
        Samples per second (Hz).
    n_channels_in : int
        Number of channels in the source before the mix-down.
    path : str, optional
        The file the audio was read from (absolute), or None.
    """

    samples: np.ndarray
    sample_rate: int
    n_channels_in: int = 1
    path: str | None = None

    def __post_init__(self):
        where = self.path or "audio"
        samples = np.array(self.samples, dtype=np.float64, copy=True)
        if samples.ndim != 1:
            raise InputError(f"{where}: samples must be 1-D (mono), got shape {samples.shape}")
        if not np.all(np.isfinite(samples)):
            raise InputError(f"{where}: samples contain NaN or inf; expected finite values")
        samples.setflags(write=False)
        rate = int(self.sample_rate)
        if rate != self.sample_rate or rate <= 0:
            raise InputError(f"{where}: sample_rate must be a positive integer in Hz, got {self.sample_rate!r}")
        if int(self.n_channels_in) < 1:
            raise InputError(f"{where}: n_channels_in must be >= 1, got {self.n_channels_in!r}")
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "sample_rate", rate)
        object.__setattr__(self, "n_channels_in", int(self.n_channels_in))
        object.__setattr__(self, "path", None if self.path is None else str(self.path))

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def duration(self) -> float:
        """Duration in seconds (``n_samples / sample_rate``)."""
        return self.n_samples / self.sample_rate

    @property
    def name(self) -> str:
        """The file name, or ``"<array>"`` for audio built in memory."""
        return Path(self.path).name if self.path else "<array>"

    def __repr__(self) -> str:
        return (
            f"Audio({self.name!r}, {self.duration:.3f} s, {self.sample_rate} Hz, "
            f"{self.n_channels_in} channel(s) in)"
        )


def _check_riff(path: Path) -> None:
    """Raise :class:`InputError` unless ``path`` looks like a complete RIFF/WAVE file."""
    size = path.stat().st_size
    if size == 0:
        raise InputError(f"{path}: empty file (0 bytes); expected a WAV file")
    with path.open("rb") as f:
        head = f.read(12)
        if head[:4] in (b"RIFX", b"RF64"):
            return  # big-endian / 64-bit variants: left to the decoder
        if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
            if len(head) >= 4 and head[:4] == b"RIFF":
                raise InputError(f"{path}: truncated or not a WAVE file (RIFF header of {size} bytes)")
            raise InputError(f"{path}: not a WAV file (starts with {head[:8]!r}); expected a RIFF/WAVE header")
        offset, seen_fmt = 12, False
        while True:
            f.seek(offset)
            header = f.read(8)
            if len(header) < 8:
                what = "no data chunk" if seen_fmt else "no fmt chunk"
                raise InputError(f"{path}: truncated WAV file ({what} in {size} bytes)")
            chunk_id, chunk_size = header[:4], struct.unpack("<I", header[4:])[0]
            available = size - offset - 8
            if chunk_id == b"fmt ":
                seen_fmt = True
            elif chunk_id == b"data":
                if not seen_fmt:
                    raise InputError(f"{path}: malformed WAV file (data chunk before the fmt chunk)")
                if chunk_size > available:
                    raise InputError(
                        f"{path}: truncated WAV file: the data chunk declares {chunk_size} bytes "
                        f"but only {available} are present"
                    )
                return
            if chunk_size > available:
                raise InputError(f"{path}: truncated WAV file (chunk {chunk_id!r} runs past the end)")
            if chunk_id == b"fmt ":
                _check_fmt(f.read(min(chunk_size, 16)), path)
            offset += 8 + chunk_size + (chunk_size & 1)  # chunks are word-aligned


def _check_fmt(fmt: bytes, path: Path) -> None:
    """The fields of a fmt chunk that the decoder divides by must be sensible."""
    if len(fmt) < 16:
        raise InputError(f"{path}: malformed WAV file (fmt chunk of {len(fmt)} bytes, expected at least 16)")
    _tag, channels, rate, _byte_rate, block_align, bits = struct.unpack("<HHIIHH", fmt)
    if channels < 1 or rate < 1 or block_align < 1 or bits < 1:
        raise InputError(
            f"{path}: malformed WAV header ({channels} channel(s), {rate} Hz, block align {block_align}, "
            f"{bits} bits per sample); expected positive values"
        )


def _to_float(data: np.ndarray, path: Path) -> np.ndarray:
    """Integer or float PCM to float64 with full scale 1.0."""
    if data.dtype == np.uint8:
        return (data.astype(np.float64) - 128.0) / 128.0
    if np.issubdtype(data.dtype, np.signedinteger):
        # 24-bit arrives left-justified in int32, so one divisor per container fits all depths.
        return data.astype(np.float64) / float(2 ** (8 * data.dtype.itemsize - 1))
    if np.issubdtype(data.dtype, np.floating):
        out = data.astype(np.float64)
        if not np.all(np.isfinite(out)):
            raise InputError(f"{path}: float WAV contains NaN or inf samples")
        return out
    raise InputError(f"{path}: unsupported WAV sample type {data.dtype}")


def _warn_if_clipped(samples: np.ndarray, path: Path) -> None:
    clipped = (np.abs(samples) >= CLIPPING_LEVEL).mean(axis=0)
    worst = float(np.max(clipped))
    if worst > CLIPPED_FRACTION:
        warnings.warn(
            f"{path}: {100 * worst:.1f} % of the samples are at full scale: the audio is clipped, "
            "so its energy and F0 may be distorted",
            BayesheadWarning,
            stacklevel=3,
        )


def load_audio(path, *, expected_sample_rate: int | None = None) -> Audio:
    """Read a WAV file as mono float64 audio.

    Parameters
    ----------
    path : str or path-like
        The WAV file.
    expected_sample_rate : int, optional
        If given, the file's sample rate must equal it (Hz).

    Returns
    -------
    Audio
        ``samples`` (N,) float64 mono (channels averaged), full scale 1.0.

    Raises
    ------
    InputError
        Missing, empty, non-WAV, truncated or sample-less file, unsupported
        encoding, or a sample rate other than ``expected_sample_rate``. The
        message names the file.
    """
    path, rate, data = _read_wav(path, expected_sample_rate, mmap=False)
    samples = _to_float(data, path)
    _warn_if_clipped(samples, path)
    n_channels = 1 if samples.ndim == 1 else samples.shape[1]
    if samples.ndim == 2:
        samples = samples.mean(axis=1)
    return Audio(samples, int(rate), n_channels, str(path.resolve()))


def _read_wav(path, expected_sample_rate: int | None, *, mmap: bool) -> tuple[Path, int, np.ndarray]:
    """Checked ``scipy.io.wavfile.read``: (path, sample rate, data as stored); InputError naming the file."""
    from scipy.io import wavfile

    path = Path(os.fspath(path))
    if not path.exists():
        raise InputError(f"{path}: audio file not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file; expected a WAV file")
    try:
        _check_riff(path)
    except OSError as exc:
        raise InputError(f"{path}: cannot read file: {exc.strerror or exc}") from None
    try:
        with warnings.catch_warnings():
            # scipy warns for every non-audio chunk (LIST, cue, ...); those are harmless.
            warnings.simplefilter("ignore", wavfile.WavFileWarning)
            try:
                rate, data = wavfile.read(path, mmap=mmap)
            except ValueError as exc:
                if not (mmap and "mmap" in str(exc)):  # 24-bit and other odd containers cannot be mapped
                    raise
                rate, data = wavfile.read(path, mmap=False)
    except (ValueError, TypeError, struct.error, EOFError, OSError, ZeroDivisionError, IndexError) as exc:
        # scipy's decoder trusts the header; whatever a corrupt one makes it raise is one line here
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: cannot read WAV file: {reason}") from None
    if data.size == 0:
        raise InputError(f"{path}: WAV file has no samples")
    if expected_sample_rate is not None and int(rate) != int(expected_sample_rate):
        raise InputError(
            f"{path}: sample rate is {int(rate)} Hz, expected {int(expected_sample_rate)} Hz"
        )
    return path, int(rate), data


class WavStream:
    """A WAV file read a block of samples at a time (for audio too long to hold as float64).

    The header is parsed and checked as by :func:`load_audio`; the samples
    stay on disk and :meth:`read` decodes a range of frames to mono float64
    with the same arithmetic, so ``read(0, n_samples)`` equals
    ``load_audio(path).samples`` bit for bit. Encodings that cannot be
    memory-mapped (24-bit) are held in memory as stored (4 bytes a sample).

    Parameters
    ----------
    path : str or path-like
    expected_sample_rate : int, optional
        As in :func:`load_audio`.

    Attributes
    ----------
    path : str
        The file (absolute).
    sample_rate, n_samples, n_channels_in : int
    """

    def __init__(self, path, *, expected_sample_rate: int | None = None):
        path, rate, data = _read_wav(path, expected_sample_rate, mmap=True)
        self._file = path
        self.path = str(path.resolve())
        self.sample_rate = rate
        self.n_samples = int(data.shape[0])
        self.n_channels_in = 1 if data.ndim == 1 else int(data.shape[1])
        self._dtype = data.dtype
        if isinstance(data, np.memmap):
            self._offset, self._data = int(data.offset), None
            del data  # unmap: pages read later are not kept resident
        else:
            self._offset, self._data = 0, data

    @property
    def duration(self) -> float:
        """Duration in seconds (``n_samples / sample_rate``)."""
        return self.n_samples / self.sample_rate

    def read(self, start: int, stop: int) -> np.ndarray:
        """Samples ``start ... stop - 1`` as mono float64, full scale 1.0 (channels averaged).

        Raises
        ------
        InputError
            A float file with NaN or inf samples in the range, or a read error; the message names the file.
        """
        raw = self.read_raw(start, stop)
        samples = _to_float(raw, self._file)
        return samples if samples.ndim == 1 else samples.mean(axis=1)

    def read_raw(self, start: int, stop: int) -> np.ndarray:
        """Samples ``start ... stop - 1`` as stored, shape (n,) or (n, channels)."""
        start, stop = max(0, int(start)), min(self.n_samples, int(stop))
        if stop <= start:
            return np.zeros((0,) if self.n_channels_in == 1 else (0, self.n_channels_in), dtype=self._dtype)
        if self._data is not None:
            return self._data[start:stop]
        width = self.n_channels_in * self._dtype.itemsize
        try:
            raw = np.fromfile(self._file, dtype=self._dtype, count=(stop - start) * self.n_channels_in,
                              offset=self._offset + start * width)
        except OSError as exc:
            raise InputError(f"{self._file}: cannot read file: {exc.strerror or exc}") from None
        if raw.size != (stop - start) * self.n_channels_in:
            raise InputError(f"{self._file}: truncated WAV file (the samples changed while reading)")
        return raw if self.n_channels_in == 1 else raw.reshape(-1, self.n_channels_in)

    def scan(self, block: int = 1 << 20) -> tuple[float, float]:
        """One pass over the file: (mean, peak) of the mono samples, ``peak = max |x - mean|``.

        Warns as :func:`load_audio` does when the audio is clipped (the
        fraction per channel counted block by block). The peak is what Praat
        scales its silence threshold by (its "global peak").
        """
        clipped = np.zeros(self.n_channels_in, dtype=np.int64)
        total, lo, hi = 0.0, np.inf, -np.inf
        for start in range(0, self.n_samples, block):
            x = _to_float(self.read_raw(start, start + block), self._file)
            clipped += (np.abs(x) >= CLIPPING_LEVEL).reshape(x.shape[0], -1).sum(axis=0)
            mono = x if x.ndim == 1 else x.mean(axis=1)
            total += float(mono.sum())
            lo, hi = min(lo, float(mono.min())), max(hi, float(mono.max()))
        worst = float(np.max(clipped)) / self.n_samples
        if worst > CLIPPED_FRACTION:
            warnings.warn(
                f"{self._file}: {100 * worst:.1f} % of the samples are at full scale: the audio is clipped, "
                "so its energy and F0 may be distorted",
                BayesheadWarning,
                stacklevel=2,
            )
        mean = total / self.n_samples
        return mean, max(hi - mean, mean - lo)

    def __repr__(self) -> str:
        return (
            f"WavStream({Path(self.path).name!r}, {self.duration:.3f} s, {self.sample_rate} Hz, "
            f"{self.n_channels_in} channel(s) in)"
        )
