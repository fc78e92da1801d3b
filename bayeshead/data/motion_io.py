"""Head-motion files: plain CSV, OpenFace 2 CSV and BVH.

=================  ==========================================================
format             layout
=================  ==========================================================
plain CSV          header ``time,pitch,yaw,roll``; seconds and degrees in the
                   package convention; any, possibly irregular, frame rate
OpenFace 2 CSV     columns ``timestamp``, ``pose_Rx``, ``pose_Ry``,
                   ``pose_Rz`` (radians, camera frame: x right, y down,
                   z away from the camera, R = Rx Ry Rz); rows with
                   ``success`` = 0 are dropped. Mapped to bayeshead as
                   pitch = Rx, yaw = -Ry, roll = -Rz (the camera frame turned
                   180 degrees about x so that y points up and z out of the face)
BVH                rotation of a named joint (default ``Head``) relative to
                   its parent (see :mod:`bayeshead.data.bvh`)
=================  ==========================================================
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.bvh import read_bvh_head


def _read_text(path: Path, what: str) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what} file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a {what} file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} file ({exc.strerror})") from None
    if not data.strip():
        raise InputError(f"{path}: {what} file is empty")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start}); expected a {what} CSV") from None


def _parse_csv(path: Path, text: str) -> tuple[list[str], list[list[str]]]:
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"{path}: malformed CSV ({exc})") from None
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputError(f"{path}: CSV has no header")
    header = [c.strip() for c in rows[0]]
    return header, rows[1:]


def _columns(path: Path, header, rows, names, *, what: str) -> np.ndarray:
    missing = [n for n in names if n not in header]
    if missing:
        raise InputError(
            f"{path}: missing column(s) {', '.join(missing)}; header is {','.join(header)}; "
            f"expected {','.join(names)} for {what}"
        )
    idx = [header.index(n) for n in names]
    out = np.empty((len(rows), len(names)))
    for r, row in enumerate(rows):
        if len(row) != len(header):
            raise InputError(f"{path}: row {r + 1} has {len(row)} fields, header has {len(header)}")
        for c, i in enumerate(idx):
            cell = row[i].strip()
            try:
                out[r, c] = float(cell)
            except ValueError:
                raise InputError(f"{path}: row {r + 1}, column {names[c]}: {cell!r} is not a number") from None
            if not np.isfinite(out[r, c]):
                raise InputError(f"{path}: row {r + 1}, column {names[c]}: {cell} is not a finite number")
    return out


def read_plain_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and angles (N, 3) from a ``time,pitch,yaw,roll`` CSV."""
    path = Path(path)
    header, rows = _parse_csv(path, _read_text(path, "motion"))
    extra = [h for h in header if h not in ("time", "pitch", "yaw", "roll")]
    if extra:
        raise InputError(f"{path}: unexpected column(s) {', '.join(extra)}; expected exactly time,pitch,yaw,roll")
    data = _columns(path, header, rows, ["time", "pitch", "yaw", "roll"], what="a motion CSV")
    return data[:, 0], data[:, 1:]


def read_openface_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and angles (N, 3) in degrees (package convention) from an OpenFace 2 CSV."""
    path = Path(path)
    header, rows = _parse_csv(path, _read_text(path, "OpenFace"))
    data = _columns(path, header, rows, ["timestamp", "pose_Rx", "pose_Ry", "pose_Rz"], what="an OpenFace 2 CSV")
    if "success" in header:
        ok = _columns(path, header, rows, ["success"], what="an OpenFace 2 CSV")[:, 0] > 0.5
        data = data[ok]
        if data.shape[0] == 0:
            raise InputError(f"{path}: OpenFace tracked no frame (success = 0 everywhere)")
    angles = np.degrees(data[:, 1:]) * np.array([1.0, -1.0, -1.0])
    return data[:, 0], angles


def detect_motion_format(path) -> str:
    """``"bvh"``, ``"openface"`` or ``"csv"`` from the extension and the header."""
    path = Path(path)
    if path.suffix.lower() == ".bvh":
        return "bvh"
    text = _read_text(path, "motion")
    first = text.splitlines()[0] if text else ""
    cols = {c.strip() for c in first.split(",")}
    if {"timestamp", "pose_Rx", "pose_Ry", "pose_Rz"} <= cols:
        return "openface"
    if "time" in cols:
        return "csv"
    if first.lstrip().startswith("HIERARCHY"):
        return "bvh"
    raise InputError(
        f"{path}: unknown motion format (header {first[:60]!r}); expected a time,pitch,yaw,roll CSV, "
        "an OpenFace 2 CSV or a .bvh file"
    )


def read_motion(path, *, bvh_joint: str = "Head", bvh_reference: str = "parent") -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) in seconds and head angles (N, 3) in degrees from any supported motion file."""
    fmt = detect_motion_format(path)
    if fmt == "bvh":
        return read_bvh_head(path, joint=bvh_joint, reference=bvh_reference)
    if fmt == "openface":
        return read_openface_csv(path)
    return read_plain_csv(path)


CHUNK_ROWS = 8192
"""Rows formatted at a time by the chunked writers (the text of a long table is never held whole)."""


def iter_table_csv(header, columns, *, chunk_rows: int = CHUNK_ROWS):
    """:func:`format_table_csv` as successive pieces of text (joined, the same string)."""
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns])
    yield ",".join(header) + "\n"
    for a in range(0, data.shape[0], chunk_rows):
        yield "".join(",".join(repr(v) for v in row) + "\n" for row in data[a : a + chunk_rows].tolist())


def format_table_csv(header, columns) -> str:
    """CSV text with shortest round-trip float formatting (``repr``), so values read back exactly."""
    return "".join(iter_table_csv(header, columns))


def _motion_columns(angles, rate: float):
    a = np.asarray(angles, dtype=float).reshape(-1, 3)
    return [np.arange(a.shape[0]) / rate, a[:, 0], a[:, 1], a[:, 2]]


def iter_motion_csv(angles, *, rate: float):
    """:func:`format_motion_csv` as successive pieces of text."""
    return iter_table_csv(["time", "pitch", "yaw", "roll"], _motion_columns(angles, rate))


def format_motion_csv(angles, *, rate: float) -> str:
    """``time,pitch,yaw,roll`` CSV text for angles (T, 3) sampled at ``rate`` Hz."""
    return "".join(iter_motion_csv(angles, rate=rate))
