"""Decoding video files with PyAV: frames with their real time stamps, and the audio track.

Times come from each frame's presentation time stamp (pts) in its stream's
time base, so variable-frame-rate files and files whose first pts is not 0
are timed as they will be played; the first video frame is t = 0, and the
audio is aligned to it (samples before it are dropped, a late-starting audio
track is preceded by silence). Frames are decoded one at a time (a generator),
so memory does not grow with the length of the video; frames larger than
``max_side`` pixels on their longer side are scaled down by FFmpeg before
they are converted to RGB.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.video._deps import import_av

MAX_SIDE = 1280
"""Default longest side (pixels) of the frames handed to the landmarker; larger
frames (4K) are scaled down first. MediaPipe works on 128- and 192-pixel
crops, so this loses nothing for a face that fills a fair part of the frame."""


@dataclasses.dataclass(frozen=True)
class VideoInfo:
    """What the container says about its first video stream.

    Attributes
    ----------
    width, height : int
        Coded frame size in pixels.
    codec : str
        FFmpeg decoder name.
    average_rate : float or None
        Average frame rate (Hz) if the container gives one.
    duration : float or None
        Duration in seconds if known.
    has_audio : bool
        Whether the file has an audio stream.
    """

    width: int
    height: int
    codec: str
    average_rate: float | None
    duration: float | None
    has_audio: bool


def _check_path(path) -> Path:
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a video file")
    if not path.is_file():
        raise InputError(f"{path}: no such video file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (0 bytes); expected a video file")
    return path


def _reason(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text.replace("[Errno", "[errno")


def _open(path: Path):
    av = import_av()
    try:
        return av.open(str(path), mode="r")
    except (av.FFmpegError, OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable video file ({_reason(exc)})") from None


def _video_stream(container, path: Path):
    if not container.streams.video:
        kinds = sorted({s.type for s in container.streams}) or ["none"]
        raise InputError(f"{path}: has no video stream (streams: {', '.join(kinds)}); expected a video file")
    return container.streams.video[0]


def probe(path) -> VideoInfo:
    """The :class:`VideoInfo` of a video file (no frame is decoded)."""
    path = _check_path(path)
    with _open(path) as container:
        stream = _video_stream(container, path)
        rate = float(stream.average_rate) if stream.average_rate else None
        if stream.duration is not None and stream.time_base is not None:
            duration = float(stream.duration * stream.time_base)
        elif container.duration is not None:
            duration = container.duration / 1_000_000
        else:
            duration = None
        cc = stream.codec_context
        return VideoInfo(
            width=int(cc.width), height=int(cc.height), codec=str(cc.name), average_rate=rate,
            duration=duration, has_audio=bool(container.streams.audio),
        )


def scaled_size(width: int, height: int, max_side: int | None) -> tuple[int, int]:
    """Frame size after scaling the longer side down to ``max_side`` (even numbers; never up)."""
    if max_side is None or max(width, height) <= max_side:
        return width, height
    s = max_side / max(width, height)
    return max(2, int(round(width * s / 2)) * 2), max(2, int(round(height * s / 2)) * 2)


def iter_frames(path, *, max_side: int | None = MAX_SIDE) -> Iterator[tuple[float, np.ndarray]]:
    """Yield ``(time, rgb)`` for each frame of the first video stream, in presentation order.

    Parameters
    ----------
    path : path
        Any container and codec FFmpeg decodes.
    max_side : int or None
        Frames whose longer side exceeds this are scaled down (aspect kept).

    Yields
    ------
    time : float
        Seconds since the first frame's presentation time stamp.
    rgb : ndarray, shape (H, W, 3), uint8
        The frame, RGB.

    Raises
    ------
    InputError
        The file is missing, not a video, has no video stream, or no frame
        can be decoded. A file that breaks off mid-way (truncated) yields the
        frames before the break and warns.
    """
    av = import_av()
    path = _check_path(path)
    with _open(path) as container:
        stream = _video_stream(container, path)
        stream.thread_type = "AUTO"
        fallback_dt = 1.0 / float(stream.average_rate) if stream.average_rate else 1.0 / 30.0
        first = last = None
        n = dropped = 0
        size = None
        try:
            for frame in container.decode(stream):
                if frame.pts is not None and frame.time_base is not None:
                    t = float(frame.pts * frame.time_base)
                elif last is not None:  # no pts: keep the nominal rate
                    t = last + fallback_dt + (first or 0.0)
                else:
                    t = 0.0
                if first is None:
                    first = t
                t -= first
                if last is not None and t <= last:
                    dropped += 1  # a repeated or out-of-order stamp: the frame cannot be placed in time
                    continue
                if size is None:
                    size = scaled_size(frame.width, frame.height, max_side)
                if (frame.width, frame.height) == size:
                    rgb = frame.to_ndarray(format="rgb24")
                else:
                    rgb = frame.reformat(width=size[0], height=size[1], format="rgb24").to_ndarray()
                last = t
                n += 1
                yield t, rgb
        except av.FFmpegError as exc:
            if n == 0:
                raise InputError(f"{path}: cannot decode the video stream ({_reason(exc)})") from None
            warnings.warn(
                f"{path}: decoding stopped after {n} frames at {last:.3f} s ({_reason(exc)}); "
                "the file may be truncated or corrupt",
                BayesheadWarning,
                stacklevel=2,
            )
            return
        if n == 0:
            raise InputError(f"{path}: the video stream has no decodable frame")
        if dropped:
            warnings.warn(
                f"{path}: {dropped} frame(s) with a time stamp not after the previous frame's were skipped",
                BayesheadWarning,
                stacklevel=2,
            )
        _warn_if_short(path, container, stream, first + last + fallback_dt, fallback_dt)


def _warn_if_short(path: Path, container, stream, end: float, dt: float) -> None:
    """Warn when the frames decoded end clearly before the duration the container declares.

    ``end`` is the presentation time at which the last decoded frame ends. It is
    compared with the declared duration, which some containers count from 0 and
    others from the first time stamp; the first reading is the one that never
    warns wrongly for a stream that starts late.
    """
    declared = None
    if stream.duration is not None and stream.time_base is not None:
        declared = float(stream.duration * stream.time_base)
    elif container.duration is not None:
        declared = container.duration / 1_000_000
    if declared is not None and math.isfinite(declared) and end + 2 * dt < 0.9 * declared:
        warnings.warn(
            f"{path}: decoded video up to {end:.3f} s but the file declares {declared:.3f} s; "
            "it may be truncated",
            BayesheadWarning,
            stacklevel=3,
        )


def read_audio(path, *, sample_rate: int = 16000):
    """The audio track of a video, mono, resampled, aligned to the first video frame.

    Parameters
    ----------
    path : path
        A video file (or any file FFmpeg reads with an audio stream).
    sample_rate : int
        Output rate in Hz.

    Returns
    -------
    Audio or None
        :class:`~bayeshead.features.audio.Audio` (float64, full scale 1.0,
        channels mixed down by FFmpeg's resampler); sample 0 is at the first
        video frame (or the audio's own start without a video stream). None
        when the file has no audio stream.
    """
    from bayeshead.features.audio import Audio

    av = import_av()
    path = _check_path(path)
    rate = int(sample_rate)
    if rate != sample_rate or rate <= 0:
        raise InputError(f"sample_rate: expected a positive integer in Hz, got {sample_rate!r}")
    with _open(path) as container:
        if not container.streams.audio:
            return None
        stream = container.streams.audio[0]
        n_channels = int(stream.codec_context.channels or 1)
        origin = _video_origin(container)
        resampler = av.AudioResampler(format="flt", layout="mono", rate=rate)
        chunks, start = [], None
        try:
            for frame in container.decode(stream):
                if start is None and frame.pts is not None and frame.time_base is not None:
                    start = float(frame.pts * frame.time_base)
                for out in resampler.resample(frame):
                    chunks.append(out.to_ndarray().reshape(-1))
            for out in resampler.resample(None):
                chunks.append(out.to_ndarray().reshape(-1))
        except av.FFmpegError as exc:
            if not chunks:
                raise InputError(f"{path}: cannot decode the audio stream ({_reason(exc)})") from None
            warnings.warn(f"{path}: audio decoding stopped early ({_reason(exc)})", BayesheadWarning, stacklevel=2)
    samples = np.concatenate(chunks).astype(np.float64) if chunks else np.zeros(0)
    shift = int(round(((start or 0.0) - (origin if origin is not None else (start or 0.0))) * rate))
    if shift > 0:
        samples = np.concatenate([np.zeros(shift), samples])
    elif shift < 0:
        samples = samples[-shift:]
    if samples.size == 0:
        raise InputError(f"{path}: the audio stream has no samples")
    return Audio(samples, rate, n_channels, str(path.resolve()))


def _video_origin(container) -> float | None:
    """Presentation time (s) of the first video frame, as the container declares it."""
    if not container.streams.video:
        return None
    stream = container.streams.video[0]
    if stream.start_time is None or stream.time_base is None:
        return None
    return float(stream.start_time * stream.time_base)
