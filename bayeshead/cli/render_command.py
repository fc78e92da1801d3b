"""``bayeshead render TAKE.csv [TAKE2.csv ...] [--wav SPEECH.wav] -o OUT.mp4``: the head moving, as a video.

Registered by :func:`bayeshead.cli.commands.register` through :func:`register`.
PyAV and matplotlib are imported inside the command, so ``bayeshead --help``
works without the video extra.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from bayeshead.cli import _types as T
from bayeshead.cli.commands import _say

MIN_FPS, MAX_FPS = 1.0, 120.0
MIN_SIZE, MAX_SIZE = 64, 2048


_fps = T.float_in(MIN_FPS, MAX_FPS, number="a number of frames per second", quantity="frames per second")


def _labels(text: str) -> list[str]:
    labels = [x.strip() for x in text.split(",")]
    if any(not x for x in labels):
        raise argparse.ArgumentTypeError(f"expected comma-separated non-empty labels, got {text!r}")
    return labels


def read_take(path: Path):
    """A motion file (time,pitch,yaw,roll CSV, OpenFace 2 CSV or BVH) as angles (T, 3) at 120 Hz, its first row at t = 0."""
    from bayeshead.data.corpus import MOTION_RATE
    from bayeshead.data.motion_io import read_motion
    from bayeshead.data.resample import resample_rotations

    times, angles = read_motion(path)
    return resample_rotations(times, angles, rate=MOTION_RATE, where=str(path))


def cmd_render(args) -> int:
    from bayeshead.cli.commands import _check_new
    from bayeshead.features.audio import load_audio
    from bayeshead.video.render import render_takes

    labels = args.labels if args.labels is not None else [p.stem for p in args.takes]
    if len(labels) != len(args.takes):
        args.parser.error(f"--labels: expected {len(args.takes)} label(s), one per take, got {len(labels)} ({','.join(labels)})")
    if args.output.suffix.lower() != ".mp4":
        args.parser.error(f"-o/--output: expected an .mp4 file, got {args.output}")
    _check_new(args.output, args.force)
    takes = [read_take(p) for p in args.takes]
    audio = load_audio(args.wav) if args.wav is not None else None
    out = render_takes(takes, args.output, audio=audio, fps=args.fps, size=args.size, labels=labels, force=args.force)
    sound = f", audio {out.audio_duration:.2f} s AAC {out.audio_rate} Hz" if out.audio_rate else ", no audio"
    _say(
        f"wrote {args.output}: {out.n_frames} frames at {float(out.fps):g} fps ({out.duration:.2f} s), "
        f"{out.width}x{out.height} {out.video_codec}{sound}"
    )
    return 0


def register(sub) -> None:
    """Add ``render`` to the top-level sub-commands."""
    p = sub.add_parser(
        "render", help="MP4 of the head moving with one or more takes, side by side, with the speech (needs bayeshead[video])"
    )
    p.add_argument("takes", nargs="+", type=Path, metavar="TAKE.csv",
                   help="take files (time,pitch,yaw,roll CSV, OpenFace CSV or BVH); several are shown side by side")
    p.add_argument("--wav", type=Path, default=None, metavar="SPEECH.wav", help="the speech: the audio track, from t = 0 (default: no audio)")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.mp4", help="video to write (H.264 + AAC in MP4)")
    p.add_argument("--fps", type=_fps, default=30.0, help=f"frame rate in [{MIN_FPS:g}, {MAX_FPS:g}] (default 30)")
    p.add_argument("--size", type=T.bounded_int(MIN_SIZE, MAX_SIZE), default=320, metavar="PX",
                   help=f"side of each panel in pixels, [{MIN_SIZE}, {MAX_SIZE}] (default 320)")
    p.add_argument("--labels", type=_labels, default=None, metavar="A,B,...",
                   help="one label per take, comma-separated (default: the file names)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_render, parser=p)
