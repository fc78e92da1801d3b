"""Videos the video tests build from the shipped CREMA-D clips with PyAV (written to tmp_path only)."""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
from conftest import CREMA_D

VIDEO_DIR = CREMA_D / "video"
CLIP = VIDEO_DIR / "1001_DFA_NEU_XX.flv"


def decode_rgb(path) -> tuple[np.ndarray, list[np.ndarray]]:
    """Times (s from the first frame) and RGB frames of a video."""
    from bayeshead.video.decode import iter_frames

    times, frames = [], []
    for t, rgb in iter_frames(path, max_side=None):
        times.append(t)
        frames.append(rgb)
    return np.array(times), frames


def write_video(path, frames, *, times=None, rate: int = 30, codec: str = "ffv1", audio=None, audio_rate: int = 16000):
    """Encode RGB frames; ``times`` (s) gives each frame's pts (ms time base), else ``i / rate``.

    ``codec="ffv1"`` is lossless (in .mkv), so a transformed copy differs from
    the re-encoded original by the transformation alone. ``audio``: mono float
    samples in [-1, 1] to add as a PCM track.
    """
    import av

    path = Path(path)
    h, w = frames[0].shape[:2]
    with av.open(str(path), mode="w") as out:
        stream = out.add_stream(codec, rate=rate)
        stream.width, stream.height = w, h
        stream.pix_fmt = "yuv420p"
        if codec == "mpeg4":
            stream.options = {"qscale": "2"}
        if times is not None:  # the encoder must not put the frames back on a 1/rate grid
            stream.time_base = Fraction(1, 1000)
            stream.codec_context.time_base = Fraction(1, 1000)
        a_stream = None
        if audio is not None:
            a_stream = out.add_stream("pcm_s16le", rate=audio_rate, layout="mono")
        for i, rgb in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            if times is not None:
                frame.pts = int(round(times[i] * 1000))
                frame.time_base = Fraction(1, 1000)
            else:
                frame.pts = i
                frame.time_base = Fraction(1, rate)
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
        if a_stream is not None:
            pcm = (np.clip(audio, -1, 1) * 32767).astype("<i2").reshape(1, -1)
            aframe = av.AudioFrame.from_ndarray(pcm, format="s16", layout="mono")
            aframe.sample_rate = audio_rate
            aframe.pts = 0
            for packet in a_stream.encode(aframe):
                out.mux(packet)
            for packet in a_stream.encode():
                out.mux(packet)
    return path


def rotate_frames(frames, degrees: float):
    """Frames turned counter-clockwise (as seen on screen) by ``degrees`` about the image centre."""
    from PIL import Image

    return [np.asarray(Image.fromarray(f).rotate(degrees, resample=Image.BICUBIC)) for f in frames]


def mirror_frames(frames):
    return [np.ascontiguousarray(f[:, ::-1]) for f in frames]


def rms(a, b) -> float:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt(np.mean(d**2)))
