"""Write a ``manifest.csv`` for a folder of recordings named by a pattern (CREMA-D, RAVDESS, ...).

A pattern is a file-name stem with fields in braces, e.g.
``{speaker}_{sentence}_{emotion}_{_}``; ``{_}`` matches a part that is not
used. ``emotion`` is required, ``speaker`` and ``sentence`` are optional.
Each field matches at least one character and as few as possible, so the
literal separators between them decide where a field ends. The emotion
code is translated by the emotion map (``ANG=anger,...``; without a map the
code itself must be an emotion or an alias such as ``ang``); files whose code
has no entry, or that do not match the pattern, are left out and counted.

Presets (:data:`PRESETS`):

- ``crema-d``: ``1001_DFA_ANG_XX.flv``: actor, sentence, emotion, intensity.
  ANG, HAP, NEU and SAD are kept; DIS and FEA have no bayeshead emotion.
- ``ravdess``: ``03-01-05-01-02-01-12.mp4``: modality, vocal channel,
  emotion, intensity, statement, repetition, actor. Emotions 01 neutral,
  03 happy, 04 sad and 05 angry are kept (02 calm, 06 fearful, 07 disgust,
  08 surprised are not); the sentence is the statement.

Every matching video becomes a row with an empty ``audio`` and ``motion`` and
its path (relative to the manifest's folder) in the ``video`` column, so
``bayeshead corpus import`` takes both from the video.
"""
from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

from bayeshead._errors import InputError
from bayeshead.data.emotions import normalize_emotion

VIDEO_SUFFIXES = (".avi", ".flv", ".m4v", ".mkv", ".mov", ".mp4", ".mpg", ".webm")
"""File endings taken as videos (any case)."""


@dataclasses.dataclass(frozen=True)
class Preset:
    pattern: str
    emotion_map: dict


PRESETS = {
    "crema-d": Preset("{speaker}_{sentence}_{emotion}_{_}", {"ANG": "anger", "HAP": "happiness", "NEU": "neutral", "SAD": "sadness"}),
    "ravdess": Preset(
        "{_}-{_}-{emotion}-{_}-{sentence}-{_}-{speaker}",
        {"01": "neutral", "03": "happiness", "04": "sadness", "05": "anger"},
    ),
}

_FIELD = re.compile(r"\{([A-Za-z_]*)\}")
_FIELDS = ("emotion", "speaker", "sentence", "_")


def compile_pattern(pattern: str) -> re.Pattern:
    """The regular expression of a ``{field}`` pattern (matched against whole file stems)."""
    names = _FIELD.findall(pattern)
    bad = [n for n in names if n not in _FIELDS]
    if bad:
        raise InputError(f"--pattern: unknown field {{{bad[0]}}} in {pattern!r}; expected {{emotion}}, {{speaker}}, {{sentence}} or {{_}}")
    if names.count("emotion") != 1:
        raise InputError(f"--pattern: {pattern!r} must have exactly one {{emotion}} field")
    for n in ("speaker", "sentence"):
        if names.count(n) > 1:
            raise InputError(f"--pattern: {pattern!r} has {{{n}}} more than once")
    parts, pos = [], 0
    for m in _FIELD.finditer(pattern):
        parts.append(re.escape(pattern[pos : m.start()]))
        name = m.group(1)
        parts.append("(.+?)" if name == "_" else f"(?P<{name}>.+?)")
        pos = m.end()
    parts.append(re.escape(pattern[pos:]))
    return re.compile("".join(parts) + r"\Z")


def parse_emotion_map(text: str | None) -> dict | None:
    """``"ANG=anger,HAP=happy"`` as ``{"ANG": "anger", "HAP": "happiness"}`` (values checked)."""
    if text is None:
        return None
    out = {}
    for item in text.split(","):
        if not item.strip():
            continue
        code, sep, emotion = item.partition("=")
        if not sep or not code.strip():
            raise InputError(f"--emotion-map: {item.strip()!r} is not CODE=emotion; expected e.g. ANG=anger,HAP=happiness")
        out[code.strip()] = normalize_emotion(emotion, where=f"--emotion-map {code.strip()}")
    if not out:
        raise InputError("--emotion-map: empty; expected e.g. ANG=anger,HAP=happiness")
    return out


@dataclasses.dataclass(frozen=True)
class ManifestRows:
    """The rows found and what was left out.

    Attributes
    ----------
    rows : list of dict
        ``utterance_id, emotion, audio, motion, speaker, sentence, video`` per video.
    unmatched : list of str
        Video files whose name does not fit the pattern.
    skipped : dict
        Emotion code -> number of files left out because the code has no emotion.
    """

    rows: list
    unmatched: list
    skipped: dict

    def to_csv(self) -> str:
        import csv
        import io

        buf = io.StringIO(newline="")
        w = csv.writer(buf, lineterminator="\n")
        cols = ("utterance_id", "emotion", "audio", "motion", "speaker", "sentence", "video")
        w.writerow(cols)
        for r in self.rows:
            w.writerow([r[c] for c in cols])
        return buf.getvalue()


def find_recordings(folder, *, pattern: str, emotion_map: dict | None = None, relative_to=None) -> ManifestRows:
    """Rows of a manifest for the videos under ``folder`` (recursively, sorted by path).

    Parameters
    ----------
    folder : path
    pattern : str
        ``{field}`` pattern of the file stems (see the module docstring).
    emotion_map : dict, optional
        Emotion code -> emotion; codes not in it are skipped. Without a map
        the code must itself be an emotion or an alias.
    relative_to : path, optional
        Folder the ``video`` paths are written relative to (the manifest's);
        default ``folder``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder; expected a folder of videos")
    regex = compile_pattern(pattern)
    base = Path(relative_to) if relative_to is not None else folder
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES)
    if not files:
        raise InputError(f"{folder}: no video files ({', '.join(VIDEO_SUFFIXES)}) in this folder")
    rows, unmatched, skipped, ids = [], [], {}, {}
    for f in files:
        m = regex.match(f.stem)
        if m is None:
            unmatched.append(str(f))
            continue
        code = m.group("emotion")
        if emotion_map is not None:
            emotion = emotion_map.get(code)
        else:
            try:
                emotion = normalize_emotion(code)
            except InputError:
                emotion = None
        if emotion is None:
            skipped[code] = skipped.get(code, 0) + 1
            continue
        groups = m.groupdict()
        if f.stem in ids:
            raise InputError(f"{f}: file name {f.stem!r} also used by {ids[f.stem]}; utterance ids must be unique")
        ids[f.stem] = f
        rel = os.path.relpath(f.resolve(), base.resolve())
        rows.append(
            {
                "utterance_id": f.stem,
                "emotion": emotion,
                "audio": "",
                "motion": "",
                "speaker": groups.get("speaker") or "",
                "sentence": groups.get("sentence") or "",
                "video": Path(rel).as_posix() if not rel.startswith("..") else str(f.resolve()),
            }
        )
    if not rows:
        raise InputError(
            f"{folder}: none of the {len(files)} videos fits the pattern {pattern!r} with a known emotion "
            f"({len(unmatched)} do not match, {sum(skipped.values())} have an unmapped emotion code)"
        )
    return ManifestRows(rows=rows, unmatched=unmatched, skipped=skipped)
