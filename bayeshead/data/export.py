"""Write a corpus back to the import layout, readable by any tool without bayeshead.

The output folder holds ``manifest.csv`` (``utterance_id,emotion,audio,motion,
speaker,sentence``), one ``<utterance_id>.motion.csv`` per utterance
(``time,pitch,yaw,roll`` at 120 Hz, degrees) and, when the utterance has
prosody, ``<utterance_id>.prosody.csv`` (``time,f0,energy,df0,denergy,ddf0,
ddenergy`` at 60 Hz, units in :data:`bayeshead.data.corpus.PROSODY_UNITS`).
Audio is not copied: the manifest points at the original file (relative to
the output folder). Floats are written with shortest round-trip precision.
"""
from __future__ import annotations

import csv
import io
import os
import re
from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import atomic_dir
from bayeshead.data.corpus import MOTION_RATE, PROSODY_FEATURES, PROSODY_RATE, Corpus
from bayeshead.data.motion_io import format_motion_csv, format_table_csv

_SAFE = re.compile(r"^[A-Za-z0-9._-]+$")


def _file_stem(uid: str) -> str:
    if not _SAFE.match(uid) or uid.startswith("."):
        raise InputError(
            f"utterance_id {uid!r}: cannot be used as a file name (letters, digits, '.', '_', '-' only)"
        )
    return uid


def export_corpus(corpus: Corpus, out_dir, *, force: bool = False) -> Path:
    """Write ``corpus`` in the import layout into ``out_dir`` (atomically, as a whole folder)."""
    out_dir = Path(out_dir)
    stems = [_file_stem(u.utterance_id) for u in corpus]
    final = out_dir.resolve()
    with atomic_dir(out_dir, force=force) as tmp:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["utterance_id", "emotion", "audio", "motion", "speaker", "sentence"])
        for u, stem in zip(corpus, stems):
            motion_name = f"{stem}.motion.csv"
            (tmp / motion_name).write_text(format_motion_csv(u.motion, rate=MOTION_RATE), encoding="utf-8")
            if u.has_prosody:
                t = np.arange(u.prosody.shape[0]) / PROSODY_RATE
                cols = [t] + [u.prosody[:, i] for i in range(len(PROSODY_FEATURES))]
                (tmp / f"{stem}.prosody.csv").write_text(
                    format_table_csv(["time", *PROSODY_FEATURES], cols), encoding="utf-8"
                )
            audio = "" if u.audio is None else Path(os.path.relpath(u.audio, final)).as_posix()
            w.writerow([u.utterance_id, u.emotion, audio, motion_name, u.speaker, u.sentence])
        (tmp / "manifest.csv").write_text(buf.getvalue(), encoding="utf-8")
    return out_dir
