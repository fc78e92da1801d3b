"""Video out: an MP4 of the preview head moving with one or more takes, with the speech as its sound.

:func:`render_takes` draws every frame with the head of
:mod:`bayeshead.evaluation.preview` (one panel per take, side by side, each
labelled) and encodes it with PyAV as soon as it is drawn, so memory does not
grow with the length of the video. It is meant for watching takes and for
perceptual tests (recorded against synthesized motion, as in Busso et al.
2007, Sec. VII).

Timing (the rules the tests check by decoding the file back):

- **Video**: frame ``k`` is shown from ``k / fps`` s (its pts, exactly: the
  stream's time base is a multiple of ``1 / fps``). A take of ``T`` samples
  at ``rate`` Hz lasts ``T / rate`` s (sample ``j`` covers
  ``[j / rate, (j + 1) / rate)``, as a WAV sample does); the video has one
  frame per frame time inside the longest take,
  ``n = ceil(T_max * fps / rate)`` frames, so it lasts ``n / fps`` s, less
  than one frame longer than the take. Frame ``k`` shows each take at
  ``t = k / fps``, spherically interpolated (slerp) between its two
  neighbouring samples; after its last sample a take holds its last pose.
- **Audio**: the WAV (channels averaged to mono) starts at ``t = 0`` with
  the first video frame and is kept whole, however long the video is. It is
  encoded as AAC (FFmpeg's native encoder, mono, at the WAV's rate when AAC
  supports it, else resampled to 48 kHz by FFmpeg's resampler). AAC puts
  1024 priming samples before the first sample; the MP4 muxer writes an edit
  list that hides them, so the audio stream starts at 0 and the stream
  duration is the WAV's. A decoder returns the last 1024-sample AAC frame
  whole, so decoding yields up to 1023 samples of padding after the WAV's
  end.
- **Codecs**: H.264 (libx264, ``yuv420p``, CRF 18) in MP4 with the index at
  the front (``+faststart``), which browsers and most players play;
  ``mpeg4`` (MPEG-4 part 2) if the PyAV build has no libx264. Frame sizes
  are rounded up to even numbers (``yuv420p`` needs them).

The MP4 is written to a temporary file beside the output and moved into
place when complete (:func:`bayeshead._io.atomic_path`): an interrupted or
failed render leaves nothing behind.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import os
import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadError, BayesheadWarning, InputError
from bayeshead._io import atomic_path, check_output_file
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.evaluation import preview
from bayeshead.video._deps import import_av

__all__ = ["MAX_FPS", "MAX_PANELS", "RenderedVideo", "audio_track_rate", "n_video_frames", "render_takes", "take_at_times"]

MAX_FPS = 120.0
"""Highest frame rate accepted (the takes' own rate; more frames show nothing new)."""
MIN_FPS = 1.0
MIN_SIZE, MAX_SIZE = 64, 2048
"""Panel side in pixels: below 64 the head is a blot; 2048 is far beyond what a preview needs."""
MAX_PANELS = 16
MAX_WIDTH = 8192
"""Widest frame (pixels) written: H.264 levels and most players stop well before."""
AUDIO_BIT_RATE = 96_000
"""AAC bit rate for the mono speech track (bits/s), lowered where the sample rate caps it."""
DURATION_MISMATCH = 0.1
"""Warn when the WAV and the longest take differ by more than this (s): likely not the same utterance."""
_VIDEO_CODECS = ("libx264", "mpeg4")
_FALLBACK_AUDIO_RATE = 48_000
_CHUNK = 32
"""Frames posed at once: bounds the (chunk, faces, 4, 3) arrays whatever the length."""


@dataclasses.dataclass(frozen=True)
class RenderedVideo:
    """What :func:`render_takes` wrote.

    Attributes
    ----------
    path : pathlib.Path
        The MP4 file.
    n_frames : int
        Video frames; frame ``k`` is at ``k / fps`` s.
    fps : fractions.Fraction
        Frame rate, exactly as stored in the file.
    width, height : int
        Frame size in pixels.
    video_codec : str
        ``"libx264"`` (H.264) or ``"mpeg4"``.
    audio_rate : int or None
        Sample rate of the AAC track (Hz), None without audio.
    audio_duration : float or None
        Duration of the audio track (s): the WAV's.
    """

    path: Path
    n_frames: int
    fps: Fraction
    width: int
    height: int
    video_codec: str
    audio_rate: int | None = None
    audio_duration: float | None = None

    @property
    def duration(self) -> float:
        """Duration of the video stream, ``n_frames / fps`` (s)."""
        return float(self.n_frames / self.fps)


# ----------------------------------------------------------------------------- inputs


def _check_takes(takes) -> list[np.ndarray]:
    if not isinstance(takes, np.ndarray):
        try:  # one take given as nested lists of (pitch, yaw, roll) rows
            as_array = np.asarray(takes, dtype=float)
        except (TypeError, ValueError):  # ragged: several takes of different lengths
            as_array = None
        if as_array is not None and as_array.ndim == 2:
            takes = as_array
    if isinstance(takes, np.ndarray) and takes.ndim == 2:
        takes = [takes]
    elif isinstance(takes, np.ndarray) and takes.ndim == 3:
        takes = list(takes)
    try:
        takes = list(takes)
    except TypeError:
        raise InputError(
            f"takes: expected a (T, 3) array or a list of them (degrees), got {type(takes).__name__}"
        ) from None
    if not 1 <= len(takes) <= MAX_PANELS:
        raise InputError(f"takes: expected 1 to {MAX_PANELS} takes (one panel each), got {len(takes)}")
    return [preview._check_angles(a, f"takes[{i}]") for i, a in enumerate(takes)]


def _check_fps(fps) -> Fraction:
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (MIN_FPS <= float(fps) <= MAX_FPS):
        raise InputError(f"fps: expected a number in [{MIN_FPS:g}, {MAX_FPS:g}] frames per second, got {fps!r}")
    exact = Fraction(fps).limit_denominator(1001)  # 29.97 -> 2997/100, 30000/1001 kept
    if abs(float(exact) - float(fps)) > 1e-9 * float(fps):
        raise InputError(f"fps: expected a rational frame rate with a denominator up to 1001 (e.g. 30, 29.97), got {fps!r}")
    return exact


def _check_rate(rate) -> float:
    if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not (0 < float(rate) <= 10_000):
        raise InputError(f"rate: expected the takes' sample rate in (0, 10000] Hz, got {rate!r}")
    return float(rate)


def _check_labels(labels, n: int) -> list[str]:
    if labels is None:
        return [] if n == 1 else [f"take {i}" for i in range(n)]
    if isinstance(labels, str):
        labels = [labels]
    labels = [str(x) for x in labels]
    if len(labels) != n:
        raise InputError(f"labels: expected {n} label(s), one per take, got {len(labels)} ({', '.join(labels)})")
    return labels


def _check_audio(audio):
    from bayeshead.features.audio import Audio, load_audio

    if audio is None or isinstance(audio, Audio):
        return audio
    if isinstance(audio, (str, os.PathLike)):
        return load_audio(audio)
    raise InputError(f"audio: expected a WAV path or an Audio, got {type(audio).__name__}")


def take_at_times(angles, times, *, rate: float = MOTION_RATE) -> np.ndarray:
    """A take's pose at arbitrary times, by slerp between its neighbouring samples.

    Parameters
    ----------
    angles : array_like, shape (T, 3)
        (pitch, yaw, roll) in degrees, sample ``j`` at ``j / rate`` s.
    times : array_like, shape (N,)
        Seconds; before 0 the first pose, after ``(T - 1) / rate`` the last.
    rate : float
        Sample rate of ``angles`` (Hz).

    Returns
    -------
    ndarray, shape (N, 3)
        Degrees: at a sample time (and outside the take) the given sample's
        numbers; between samples the Euler angles of the slerped rotation,
        which may be wrapped differently (e.g. -170 for 190), the same pose.
    """
    from bayeshead.data.resample import rotations_at
    from bayeshead.geometry.rotations import rotation_to_euler

    a = preview._check_angles(angles, "take_at_times")
    t = np.asarray(times, dtype=float).reshape(-1)
    if a.shape[0] == 1:
        return np.repeat(a, t.size, axis=0)
    out = rotation_to_euler(rotations_at(a, t, rate=rate))
    # at the samples themselves keep the given numbers (Euler round trips lose ~1e-13 degrees)
    pos = t * float(rate)
    exact = (np.abs(pos - np.rint(pos)) < 1e-9) | (pos >= a.shape[0] - 1) | (pos <= 0)
    idx = np.clip(np.rint(pos), 0, a.shape[0] - 1).astype(int)
    out[exact] = a[idx[exact]]
    return out


def n_video_frames(n_samples: int, rate: float, fps) -> int:
    """Frames of a video of a take of ``n_samples`` at ``rate`` Hz: the frame times ``k / fps`` before ``n_samples / rate``.

    That is ``ceil(n_samples * fps / rate)`` (at least 1), computed in exact fractions.
    """
    return max(1, math.ceil(Fraction(int(n_samples)) * Fraction(fps) / Fraction(rate)))


# ----------------------------------------------------------------------------- drawing


class _Canvas:
    """One figure with a head per take; :meth:`rgba` draws a frame of given poses."""

    def __init__(self, n_panels: int, size: int, labels: list[str]):
        self.width, self.height = n_panels * size, size
        self.fig = preview._figure(self.width, self.height)
        scale = size / 320
        top = 0.91 if labels else 0.98
        faces, rgba = preview._posed(np.zeros((1, 3)))
        self.colls = []
        for k in range(n_panels):
            ax = preview._head_axes(self.fig, (k / n_panels, 0.01, 1.0 / n_panels, top - 0.01))
            self.colls.append(preview._head_collection(ax, faces[0], rgba[0]))
        for k, label in enumerate(labels):
            self.fig.text((k + 0.5) / n_panels, 0.985, label, ha="center", va="top", fontsize=11 * scale)
        if n_panels > 1:
            from matplotlib.lines import Line2D

            for k in range(1, n_panels):
                x = k / n_panels
                self.fig.add_artist(Line2D([x, x], [0, 1], color="0.8", lw=1, transform=self.fig.transFigure))

    def rgba(self, faces, colors) -> np.ndarray:
        for coll, f, c in zip(self.colls, faces, colors):
            coll.set_verts(f)
            coll.set_facecolor(c)
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        if buf.shape[:2] != (self.height, self.width):  # pragma: no cover - guarded by preview._figure
            raise BayesheadError(f"render: canvas is {buf.shape[1]}x{buf.shape[0]}, expected {self.width}x{self.height}")
        return buf


# ----------------------------------------------------------------------------- encoding


def _video_codec(av) -> str:
    for name in _VIDEO_CODECS:
        try:
            av.Codec(name, "w")
        except Exception:  # noqa: BLE001, S112 - UnknownCodecError and friends differ between PyAV versions
            continue
        return name
    raise InputError(f"render: this PyAV build has none of the video encoders {', '.join(_VIDEO_CODECS)}")  # pragma: no cover


def audio_track_rate(sample_rate: int) -> int:
    """Sample rate of the AAC track for a WAV at ``sample_rate``: the same if AAC supports it, else 48 kHz."""
    av = import_av("render")
    rates = av.Codec("aac", "w").audio_rates or ()
    return int(sample_rate) if int(sample_rate) in rates else _FALLBACK_AUDIO_RATE


class _AudioFeed:
    """Feeds the WAV to the AAC encoder in pieces, so audio and video packets interleave."""

    def __init__(self, container, audio, av):
        self.av = av
        self.container = container
        self.rate_in = int(audio.sample_rate)
        self.samples = np.clip(audio.samples, -1.0, 1.0).astype(np.float32)
        self.rate = audio_track_rate(self.rate_in)
        self.stream = container.add_stream("aac", rate=self.rate, layout="mono")
        self.stream.bit_rate = min(AUDIO_BIT_RATE, 5 * self.rate)  # AAC caps bits per frame at 6144 per channel
        self.done = 0

    def until(self, seconds: float) -> None:
        """Encode the samples before ``seconds``."""
        end = self.samples.size if math.isinf(seconds) else min(self.samples.size, math.ceil(seconds * self.rate_in - 1e-9))
        if end <= self.done:
            return
        frame = self.av.AudioFrame.from_ndarray(self.samples[self.done:end].reshape(1, -1), format="flt", layout="mono")
        frame.sample_rate = self.rate_in
        frame.pts = self.done
        frame.time_base = Fraction(1, self.rate_in)
        self.done = end
        for packet in self.stream.encode(frame):
            self.container.mux(packet)

    def finish(self) -> None:
        self.until(math.inf)
        for packet in self.stream.encode(None):
            self.container.mux(packet)


def render_takes(takes, path, *, audio=None, rate: float = MOTION_RATE, fps: float = 30, size: int = 320,
                 labels=None, force: bool = True) -> RenderedVideo:
    """Write an MP4 of the preview head moving with one or more takes, with the speech as its audio.

    Parameters
    ----------
    takes : array_like (T, 3), or a sequence of them, or (K, T, 3)
        (pitch, yaw, roll) in degrees at ``rate`` Hz, sample 0 at t = 0. One
        panel per take, side by side; takes may differ in length (a shorter
        one holds its last pose).
    path : path-like
        The ``.mp4`` file to write (atomically).
    audio : path-like or Audio, optional
        The speech: a WAV file or a :class:`~bayeshead.features.audio.Audio`;
        its sample 0 is at t = 0. Without it the file has no audio stream.
    rate : float
        Sample rate of the takes (Hz), 120 for bayeshead's takes.
    fps : float
        Video frame rate in [1, 120] (e.g. 30, 25, 29.97).
    size : int
        Side of one panel in pixels, [64, 2048], rounded up to even.
    labels : sequence of str, optional
        One per take, shown above its panel; default none for one take,
        ``take 0``, ``take 1``, ... for several.
    force : bool
        Overwrite an existing ``path``.

    Returns
    -------
    RenderedVideo
        The file and its frame count, rate and size.

    Raises
    ------
    InputError
        Bad takes, fps, size or labels, a path that is not ``.mp4`` or cannot
        be written, an unreadable WAV. Checked before anything is drawn.
    """
    av = import_av("render")
    angles = _check_takes(takes)
    rate = _check_rate(rate)
    fps_q = _check_fps(fps)
    size = preview._check_int(size, "size", MIN_SIZE, MAX_SIZE)
    size += size % 2
    labels = _check_labels(labels, len(angles))
    if len(angles) * size > MAX_WIDTH:
        raise InputError(f"size: {len(angles)} panels of {size} px are {len(angles) * size} px wide; expected at most {MAX_WIDTH}")
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise InputError(f"{path}: expected an .mp4 file, got suffix {path.suffix!r}")
    check_output_file(path, force=force)
    audio = _check_audio(audio)

    n_samples = max(a.shape[0] for a in angles)
    longest = n_samples / rate
    n_frames = n_video_frames(n_samples, rate, fps_q)
    if audio is not None and abs(audio.duration - longest) > DURATION_MISMATCH:
        warnings.warn(
            f"audio: {audio.name} lasts {audio.duration:.3f} s but the longest take {longest:.3f} s; "
            "is it the take's speech?",
            BayesheadWarning,
            stacklevel=2,
        )
    frame_times = np.array([float(Fraction(k) / fps_q) for k in range(n_frames)])
    poses = [take_at_times(a, frame_times, rate=rate) for a in angles]
    codec = _video_codec(av)
    canvas = _Canvas(len(angles), size, labels)
    try:
        with atomic_path(path, force=force) as tmp:
            _encode(av, tmp, canvas, poses, n_frames, fps_q, codec, audio)
    finally:
        canvas.fig.clear()
    return RenderedVideo(
        path=path, n_frames=n_frames, fps=fps_q, width=canvas.width, height=canvas.height, video_codec=codec,
        audio_rate=None if audio is None else audio_track_rate(audio.sample_rate),
        audio_duration=None if audio is None else audio.duration,
    )


def _video_frame(av, rgba: np.ndarray, k: int, time_base: Fraction):
    """Frame ``k`` for the encoder: pts ``k`` in units of ``1 / fps`` (converted to yuv420p by PyAV)."""
    frame = av.VideoFrame.from_ndarray(rgba, format="rgba")
    frame.pts = k
    frame.time_base = time_base
    return frame


def _encode(av, tmp: Path, canvas: _Canvas, poses, n_frames: int, fps: Fraction, codec: str, audio) -> None:
    try:
        with av.open(str(tmp), mode="w", format="mp4", options={"movflags": "+faststart"}) as container:
            stream = container.add_stream(codec, rate=fps)
            stream.width, stream.height = canvas.width, canvas.height
            stream.pix_fmt = "yuv420p"
            stream.options = {"crf": "18", "preset": "fast"} if codec == "libx264" else {"qscale": "3"}
            feed = _AudioFeed(container, audio, av) if audio is not None else None
            frame_tb = Fraction(1) / fps
            for start in range(0, n_frames, _CHUNK):
                stop = min(start + _CHUNK, n_frames)
                posed = [preview._posed(p[start:stop]) for p in poses]
                for k in range(start, stop):
                    if feed is not None:
                        feed.until(float((k + 1) * frame_tb))
                    rgba = canvas.rgba([f[k - start] for f, _ in posed], [c[k - start] for _, c in posed])
                    for packet in stream.encode(_video_frame(av, rgba, k, frame_tb)):
                        container.mux(packet)
            for packet in stream.encode(None):
                container.mux(packet)
            if feed is not None:
                feed.finish()
    except av.FFmpegError as exc:
        if isinstance(exc, OSError):
            raise
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BayesheadError(f"render: encoding failed ({reason})") from None
