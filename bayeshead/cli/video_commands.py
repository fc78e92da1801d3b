"""Video sub-commands: ``bayeshead pose VIDEO`` and ``bayeshead corpus manifest DIR``.

Registered by :func:`bayeshead.cli.commands.register` through :func:`register`
and :func:`register_corpus`. Heavy imports (PyAV, MediaPipe) happen inside the
commands, so ``bayeshead --help`` works without the video extra.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from bayeshead.cli import _types as T
from bayeshead.cli.commands import _say


def cmd_pose(args) -> int:
    from bayeshead._io import write_text
    from bayeshead.cli.commands import _check_new, _check_plot
    from bayeshead.video.pose import estimate_head_pose

    _check_new(args.output, args.force)
    _check_plot(args.plot, args.force)
    if args.plot is not None and Path(args.plot).resolve() == Path(args.output).resolve():
        from bayeshead._errors import InputError

        raise InputError(f"--plot: {args.plot} is also the CSV output; expected another file")
    track = estimate_head_pose(
        args.video,
        reference=args.reference,
        smooth=args.smooth,
        smooth_window=args.smooth_window,
        keep_gaps=args.keep_gaps,
        face_model=args.face_model,
        confidence=args.confidence,
        max_faces=args.max_faces,
        progress=None,
    )
    write_text(args.output, track.to_csv(translation=args.translation, confidence=args.confidence), force=args.force)
    if args.plot is not None:
        _plot(track, args.plot, force=args.force)
    gaps = f", {track.n_missing} without a face" if track.n_missing else ""
    _say(f"wrote {args.output}: {track.n_frames} frames, {track.times[-1]:.2f} s{gaps}")
    return 0


def _plot(track, path, *, force: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bayeshead._io import atomic_path

    fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
    for k, name in enumerate(("pitch", "yaw", "roll")):
        ax.plot(track.times, track.angles[:, k], label=name, lw=1.2)
    missing = ~track.detected
    if missing.any():
        ax.plot(track.times[missing], [0.0] * int(missing.sum()), "k|", ms=8, label="no face")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"degrees (reference: {track.reference})")
    ax.set_title(Path(track.source).name, fontsize=9)
    ax.legend(loc="upper right", fontsize=8, ncols=4)
    try:
        with atomic_path(path, force=force, suffix=Path(path).suffix) as tmp:
            fig.savefig(tmp, format=Path(path).suffix.lstrip(".").lower(), dpi=120)
    finally:
        plt.close(fig)


def cmd_corpus_manifest(args) -> int:
    from bayeshead._errors import InputError
    from bayeshead._io import write_text
    from bayeshead.cli.commands import _check_new
    from bayeshead.data.manifest_builder import (
        PRESETS,
        find_recordings,
        parse_emotion_map,
    )

    _check_new(args.output, args.force)
    preset = PRESETS.get(args.preset) if args.preset else None
    pattern = args.pattern or (preset.pattern if preset else None)
    if pattern is None:
        raise InputError("--pattern: needed without --preset (e.g. --pattern '{speaker}_{sentence}_{emotion}_{_}')")
    emotion_map = parse_emotion_map(args.emotion_map)
    if emotion_map is None and preset is not None:
        emotion_map = preset.emotion_map
    found = find_recordings(args.folder, pattern=pattern, emotion_map=emotion_map, relative_to=Path(args.output).parent)
    write_text(args.output, found.to_csv(), force=args.force)
    notes = []
    if found.unmatched:
        notes.append(f"{len(found.unmatched)} not matching the pattern (e.g. {Path(found.unmatched[0]).name})")
    if found.skipped:
        codes = ", ".join(f"{c} ({n})" for c, n in sorted(found.skipped.items()))
        notes.append(f"emotion codes without an emotion left out: {codes}")
    _say(f"wrote {args.output}: {len(found.rows)} videos" + ("; " + "; ".join(notes) if notes else ""))
    return 0


def register(sub) -> None:
    """Add ``pose`` to the top-level sub-commands."""
    p = sub.add_parser(
        "pose", help="head pose (pitch, yaw, roll) per frame of a talking-head video (needs bayeshead[video])"
    )
    p.add_argument("video", type=Path, help="video file (any format FFmpeg reads)")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.csv", help="CSV to write: time,pitch,yaw,roll (+ options)")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="also write a figure of the angles")
    p.add_argument(
        "--reference", choices=("median", "first", "camera"), default="median",
        help="zero of the angles: the clip's median pose (default), the first frame with a face, or facing the camera",
    )
    p.add_argument(
        "--smooth", choices=("savgol", "none"), default="savgol",
        help="jitter filter: centred Savitzky-Golay, degree 2, no lag (default), or none",
    )
    p.add_argument("--smooth-window", type=T.positive_float, default=0.2, metavar="S", help="filter window in seconds (default 0.2)")
    p.add_argument("--keep-gaps", action="store_true", help="leave frames without a face empty (NaN) instead of interpolating")
    p.add_argument("--face-model", type=Path, default=None, metavar="PATH", help="a face_landmarker.task bundle (default: the shipped one)")
    p.add_argument("--translation", action="store_true", help="add tx,ty,tz columns: head position in cm, camera frame (x right, y up, z toward the viewer)")
    p.add_argument("--confidence", action="store_true", help="add a confidence column: the face detector's score per frame (slower)")
    p.add_argument(
        "--max-faces", type=T.bounded_int(1, 16), default=1, metavar="N",
        help="track up to N faces and use the largest (default 1: the face the detector scores highest; N > 1 is slower)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=cmd_pose)


def register_corpus(csub) -> None:
    """Add ``manifest`` to the ``corpus`` actions."""
    from bayeshead.data.manifest_builder import PRESETS

    p = csub.add_parser(
        "manifest", help="write manifest.csv for a folder of videos named by a pattern (CREMA-D, RAVDESS presets)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fields of --pattern: {emotion} (required), {speaker}, {sentence}, {_} (ignored); "
        "matched against file names without extension.\nPresets: "
        + "; ".join(f"{k}: {v.pattern}" for k, v in PRESETS.items()),
    )
    p.add_argument("folder", type=Path, help="folder searched (recursively) for videos")
    p.add_argument("-o", "--output", required=True, type=Path, help="manifest.csv to write")
    p.add_argument("--preset", choices=sorted(PRESETS), default=None, help="file-name convention of a known corpus")
    p.add_argument("--pattern", default=None, help="file-name pattern, e.g. '{speaker}_{sentence}_{emotion}_{_}'")
    p.add_argument(
        "--emotion-map", default=None, metavar="CODE=EMOTION,...",
        help="emotion codes in the names, e.g. ANG=anger,HAP=happiness,NEU=neutral,SAD=sadness; others are left out",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_corpus_manifest)
