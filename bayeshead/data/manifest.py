"""Import a corpus from a folder with ``manifest.csv`` ("bring your own data").

``manifest.csv`` (UTF-8) has the columns ``utterance_id,emotion,audio,motion``
and optionally ``speaker,sentence`` (no others). One row per utterance:

- ``utterance_id``: unique, non-empty;
- ``emotion``: neutral, sadness, happiness, anger or an alias
  (neu/sad/hap/ang, happy, angry; any case);
- ``audio``: a WAV file, or empty for none (then the utterance has no prosody);
- ``motion``: a head-motion file: ``time,pitch,yaw,roll`` CSV, OpenFace 2 CSV
  or BVH (see :mod:`bayeshead.data.motion_io`); may be empty when
  ``markers`` is given;
- ``markers`` (optional column): a 3-D facial-marker CSV
  (:func:`bayeshead.features.markers.read_marker_csv`; first marker = nose
  tip). The markers are stored with the utterance, and when ``motion`` is
  empty the head pose is computed from them (Kabsch against the first frame,
  paper Sec. III);
- ``video`` (optional column): a talking-head video (any container and codec
  FFmpeg decodes; needs ``pip install bayeshead[video]``). When ``motion``
  and ``markers`` are empty, the head pose comes from the video
  (:func:`bayeshead.video.estimate_head_pose`, angles relative to the clip's
  median pose), and when ``audio`` is empty, the prosody comes from its
  audio track (decoded, mixed to mono and resampled to 16 kHz, aligned to
  the first video frame; the utterance then stores no audio path, since the
  video is not a WAV file). A video without an audio track gives motion
  only, with a warning;
- ``speaker`` (default ``"unknown"``) and ``sentence`` (default: the id).

Paths are resolved relative to the folder of the manifest; absolute paths and
paths leading outside that folder are accepted as written (the file must still
be of the right kind: a text file given as audio is an error). Head motion is
resampled to 120 Hz on the rotation group; the first motion time stamp is
taken as the start of the utterance and of its audio. Prosody is extracted from
the audio with Praat (:mod:`bayeshead.features.prosody`) on the 60 Hz grid
spanning the head motion.
"""
from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path

from bayeshead._errors import InputError
from bayeshead.data.corpus import MOTION_RATE, Corpus, Utterance
from bayeshead.data.emotions import normalize_emotion
from bayeshead.data.motion_io import _read_text, read_motion
from bayeshead.data.resample import resample_rotations, warn_if_implausible_degrees, warn_if_radians
from bayeshead.features.markers import head_pose_from_markers, read_marker_csv

REQUIRED_COLUMNS = ("utterance_id", "emotion", "audio", "motion")
OPTIONAL_COLUMNS = ("speaker", "sentence", "markers", "video")


def read_manifest(path) -> list[dict]:
    """Rows of a manifest as dicts with validated columns (values stripped).

    Each dict also has ``"_row"``, the 1-based data row number used in errors.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "manifest.csv"
    text = _read_text(path, "manifest")
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        rows = [r for r in reader if any(c.strip() for c in r)]
    except csv.Error as exc:
        raise InputError(f"{path}: malformed CSV ({exc})") from None
    if not rows:
        raise InputError(f"{path}: manifest has no header; expected {','.join(REQUIRED_COLUMNS)}")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; expected {','.join(REQUIRED_COLUMNS)}"
            f"[,{','.join(OPTIONAL_COLUMNS)}]"
        )
    unknown = [c for c in header if c not in REQUIRED_COLUMNS + OPTIONAL_COLUMNS]
    if unknown:
        raise InputError(
            f"{path}: unknown column(s) {', '.join(unknown)}; allowed are "
            f"{','.join(REQUIRED_COLUMNS + OPTIONAL_COLUMNS)}"
        )
    if len(set(header)) != len(header):
        raise InputError(f"{path}: duplicated column names in header {','.join(header)}")
    out, seen = [], {}
    for n, r in enumerate(rows[1:], start=1):
        if len(r) != len(header):
            raise InputError(f"{path}: row {n} has {len(r)} fields, the header has {len(header)}")
        row = {h: v.strip() for h, v in zip(header, r)}
        row["_row"] = n
        uid = row["utterance_id"]
        if not uid:
            raise InputError(f"{path}: row {n}, column utterance_id: empty id")
        if uid in seen:
            raise InputError(f"{path}: row {n}, column utterance_id: {uid!r} already used in row {seen[uid]}")
        seen[uid] = n
        if not row["motion"] and not row.get("markers") and not row.get("video"):
            raise InputError(
                f"{path}: row {n}, column motion: empty; expected a motion file path (or a markers file or a video)"
            )
        out.append(row)
    if not out:
        raise InputError(f"{path}: manifest has a header but no rows")
    return out


def _resolve(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p)


def _check_file(path: Path, where: str, column: str) -> None:
    if path.is_dir():
        raise InputError(f"{where}, column {column}: {path} is a folder; expected a file")
    if not path.is_file():
        raise InputError(f"{where}, column {column}: no such file {path}")


@contextlib.contextmanager
def _cell(where: str, column: str):
    """Prefix errors about a file with the manifest row and column that named it."""
    try:
        yield
    except InputError as exc:
        raise InputError(f"{where}, column {column}: {exc}") from None


def import_corpus(
    manifest,
    *,
    bvh_joint: str = "Head",
    bvh_reference: str = "parent",
    prosody: bool = True,
    pitch_floor: float | None = None,
    pitch_ceiling: float | None = None,
    progress: bool = False,
    name: str | None = None,
) -> Corpus:
    """Build a :class:`Corpus` from a manifest (see the module docstring).

    Parameters
    ----------
    manifest : path
        ``manifest.csv`` or the folder holding it.
    bvh_joint, bvh_reference : str
        Joint read from BVH motion files and the frame it is expressed in.
    prosody : bool
        Extract prosody from the audio (needs audio paths); False stores only
        the audio paths.
    pitch_floor, pitch_ceiling : float, optional
        Praat pitch range in Hz (default: automatic per utterance).
    progress : bool
        Show a progress bar on stderr.

    Raises
    ------
    InputError
        Naming the manifest row and column, or the file, of the first problem.
    """
    manifest = Path(manifest)
    mpath = manifest / "manifest.csv" if manifest.is_dir() else manifest
    base = mpath.parent
    rows = read_manifest(mpath)
    it = rows
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(rows, desc="import", unit="utt")
    utts = []
    for row in it:
        where = f"{mpath} row {row['_row']}"
        emotion = normalize_emotion(row["emotion"], where=f"{where}, column emotion")
        markers = None
        if row.get("markers"):
            markers_path = _resolve(base, row["markers"])
            _check_file(markers_path, where, "markers")
            with _cell(where, "markers"):
                track = read_marker_csv(markers_path)
            markers = track.markers
        video_path = None
        if row.get("video"):
            video_path = _resolve(base, row["video"])
            _check_file(video_path, where, "video")
        if row["motion"]:
            motion_path = _resolve(base, row["motion"])
            _check_file(motion_path, where, "motion")
            with _cell(where, "motion"):
                times, angles = read_motion(motion_path, bvh_joint=bvh_joint, bvh_reference=bvh_reference)
            warn_if_radians(angles, where=str(motion_path))
            warn_if_implausible_degrees(angles, where=str(motion_path))
            column = "motion"
        elif markers is None:
            motion_path, column = video_path, "video"
            with _cell(where, column):
                times, angles = _video_motion(video_path)
        else:
            motion_path, column = markers_path, "markers"
            with _cell(where, column):
                times, angles = track.times, head_pose_from_markers(track.markers).angles
        with _cell(where, column):
            motion = resample_rotations(times, angles, rate=MOTION_RATE, where=str(motion_path))
        audio = None
        feats = None
        if row["audio"]:
            audio_path = _resolve(base, row["audio"])
            _check_file(audio_path, where, "audio")
            audio = str(audio_path)
            if prosody:
                feats = _extract(audio_path, motion.shape[0], pitch_floor, pitch_ceiling, where)
        elif video_path is not None and prosody:
            with _cell(where, "video"):
                sound = _video_audio(video_path)
            if sound is not None:
                feats = _extract(sound, motion.shape[0], pitch_floor, pitch_ceiling, where)
        try:
            utts.append(
                Utterance(
                    utterance_id=row["utterance_id"],
                    emotion=emotion,
                    motion=motion,
                    prosody=feats,
                    speaker=row.get("speaker") or "unknown",
                    sentence=row.get("sentence") or None,
                    audio=audio,
                    markers=markers,
                )
            )
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    return Corpus(utts, name=name or base.resolve().name or "corpus")


MAX_DURATION_MISMATCH_S = 0.25
"""Audio and head motion may differ in duration by this much plus 5 %."""


VIDEO_AUDIO_RATE = 16000
"""Sample rate (Hz) the audio track of a ``video`` is resampled to for prosody."""


def _video_motion(video_path: Path):
    """Times and angles (median-pose reference) from a video (imported only when a row has one)."""
    from bayeshead.video.pose import estimate_head_pose

    track = estimate_head_pose(video_path, progress=False)
    return track.times, track.angles


def _video_audio(video_path: Path):
    """The video's audio track as :class:`~bayeshead.features.audio.Audio`, or None (with a warning)."""
    import warnings

    from bayeshead._errors import BayesheadWarning
    from bayeshead.video.decode import read_audio

    sound = read_audio(video_path, sample_rate=VIDEO_AUDIO_RATE)
    if sound is None:
        warnings.warn(
            f"{video_path}: no audio track; the utterance gets head motion only (no prosody)",
            BayesheadWarning,
            stacklevel=3,
        )
    return sound


def _extract(audio_path, n_motion: int, floor, ceiling, where: str):
    """Prosody on the motion's 60 Hz grid from a WAV path or an :class:`Audio` (a video's track)."""
    from bayeshead.features.audio import Audio, load_audio
    from bayeshead.features.derivatives import n_prosody_frames
    from bayeshead.features.prosody import extract_prosody

    column = "video" if isinstance(audio_path, Audio) else "audio"
    if isinstance(audio_path, Audio):
        audio = audio_path
    else:
        with _cell(where, "audio"):
            audio = load_audio(audio_path)
    motion_s = n_motion / MOTION_RATE
    if abs(audio.duration - motion_s) > MAX_DURATION_MISMATCH_S + 0.05 * motion_s:
        raise InputError(
            f"{where}: audio {audio.name} lasts {audio.duration:.3f} s but the head motion "
            f"{motion_s:.3f} s; expected recordings of the same utterance"
        )
    with _cell(where, column):
        pro = extract_prosody(audio, pitch_floor=floor, pitch_ceiling=ceiling, n_frames=n_prosody_frames(n_motion))
    return pro.features
