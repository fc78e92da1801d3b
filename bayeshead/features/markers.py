"""Head pose from 3-D facial markers (paper Sec. III; docs/method/data.md).

Per frame, the markers and the neutral reference are translated so that the
nose marker is the origin, and the rotation ``R_t`` that best maps the
reference onto the frame (``frame ~ R_t @ reference``, least squares) is the
Kabsch / orthogonal Procrustes solution: ``H = sum_i a_i b_i^T = U S V^T``,
``R = U diag(1, 1, det(U V^T)) V^T``. This is the problem scipy's
``Rotation.align_vectors(frame, reference)`` solves; here it is batched over
frames with one numpy SVD call (cross-checked against ``align_vectors`` in
the tests). The Euler angles of ``R_t`` follow the package convention
(:mod:`bayeshead.geometry.rotations`) and are relative to the reference pose.

Missing data
------------
- A marker is missing in a frame when any of its coordinates is NaN (or
  not finite); it is left out of that frame's fit. A marker missing in the
  reference is never used.
- A frame whose nose marker is missing is centred on the centroid of its
  valid markers instead (and the reference on the centroid of the same
  markers): this is the full Procrustes fit, whose rotation is the same for a
  rigid head, so the frame keeps a measured pose. ``nose_missing`` flags it.
  (``centre="centroid"`` centres every frame this way; with equally noisy
  markers that fit has the smaller rotation error, because nose-centring
  passes the nose marker's noise to every vector.)
- A frame with fewer than ``min_markers`` valid markers (the nose counts
  when present), or whose markers are (nearly) collinear so that the
  rotation is not determined, has no pose: it is interpolated on the
  rotation group (slerp between the neighbouring measured frames, held
  constant before the first and after the last), flagged in
  ``interpolated`` and counted in a :class:`MarkerWarning`.

Marker CSV layout (:func:`read_marker_csv`, :func:`write_marker_csv`)
---------------------------------------------------------------------
One header row, then one row per frame::

    time,nose_x,nose_y,nose_z,chin_x,chin_y,chin_z,...

``time`` in seconds, strictly increasing; then for every marker three
columns ``<name>_x, <name>_y, <name>_z`` in that order (positions in any
unit, millimetres suggested). An empty cell or ``NaN`` is a missing
coordinate, and a marker with any missing coordinate is missing in that
frame. Blank lines are ignored; a UTF-8 byte order mark is accepted.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import warnings
from typing import NamedTuple

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import write_text
from bayeshead.geometry.rotations import rotation_to_euler, sign_continuous, unwrap_degrees


class MarkerWarning(UserWarning):
    """Some marker frames had no measurable pose and were interpolated."""


@dataclasses.dataclass(frozen=True, eq=False)
class MarkerPose:
    """Head pose recovered from markers.

    Attributes
    ----------
    angles : ndarray, shape (T, 3)
        (pitch, yaw, roll) in degrees relative to the reference pose,
        unwrapped in time (no 360-degree jumps).
    quaternions : ndarray, shape (T, 4)
        The same rotations as unit quaternions, scalar first, sign-continuous.
    interpolated : ndarray, shape (T,), bool
        True where the frame had no pose of its own.
    n_markers_used : ndarray, shape (T,), int
        Markers valid in both the frame and the reference (nose included).
    nose_missing : ndarray, shape (T,), bool
        True where the nose marker is missing (the frame was centred on the
        centroid of its valid markers).
    """

    angles: np.ndarray
    quaternions: np.ndarray
    interpolated: np.ndarray
    n_markers_used: np.ndarray
    nose_missing: np.ndarray

    @property
    def n_interpolated(self) -> int:
        return int(self.interpolated.sum())


def kabsch_rotations(frames, reference, weights) -> tuple[np.ndarray, np.ndarray]:
    """Batched least-squares rotations with ``frames[t] ~ R[t] @ reference[t]``.

    Parameters
    ----------
    frames : ndarray, shape (T, n, 3)
        Centred frame vectors (any value where the weight is 0).
    reference : ndarray, shape (T, n, 3) or (n, 3)
        Centred reference vectors.
    weights : ndarray, shape (T, n)
        Non-negative weights (0 leaves a vector out).

    Returns
    -------
    R : ndarray, shape (T, 3, 3)
        Proper rotations (det +1).
    singular : ndarray, shape (T, 3)
        Singular values of ``H`` in decreasing order; the rotation is
        determined only when the second is well above zero.
    """
    w = np.asarray(weights, dtype=float)
    a = np.where(w[..., None] > 0, frames, 0.0) * w[..., None]
    b = np.where(w[..., None] > 0, np.broadcast_to(reference, a.shape), 0.0)
    return _rotation_from_cross_covariance(np.einsum("tni,tnj->tij", a, b))


def _rotation_from_cross_covariance(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proper rotations maximising ``trace(R^T H)`` for ``H (T, 3, 3)``, and H's singular values."""
    u, s, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    u[..., :, 2] *= d[:, None]
    return u @ vt, s


def _slerp_missing(quat: np.ndarray, valid_idx: np.ndarray, missing_idx: np.ndarray) -> np.ndarray:
    """Slerp quaternions (scalar first) at ``missing_idx`` between measured frames; hold at the ends."""
    from scipy.spatial.transform import Rotation, Slerp

    if valid_idx.size == 1:
        return np.repeat(quat[valid_idx], missing_idx.size, axis=0)
    key = Rotation.from_quat(quat[valid_idx], scalar_first=True)
    times = np.clip(missing_idx, valid_idx[0], valid_idx[-1]).astype(float)
    return Slerp(valid_idx.astype(float), key)(times).as_quat(scalar_first=True)


def head_pose_from_markers(
    markers,
    *,
    nose_index: int = 0,
    reference=None,
    min_markers: int = 3,
    centre: str = "nose",
    collinear_tol: float = 1e-8,
) -> MarkerPose:
    """Rigid head rotation per frame from 3-D facial markers.

    Parameters
    ----------
    markers : array_like, shape (T, n, 3)
        Marker positions; NaN marks a missing marker.
    nose_index : int
        Index of the nose marker (the centre of rotation).
    reference : array_like, shape (n, 3), optional
        Neutral reference pose; default: frame 0 (which must then have its
        nose and at least ``min_markers`` markers).
    min_markers : int
        Fewest valid markers (nose included) for a frame to get a pose; at
        least 3, the fewest that determine a rotation.
    centre : {"nose", "centroid"}
        Centre of each frame's fit. ``"nose"`` is the paper's choice (frames
        without a nose fall back to the centroid). ``"centroid"`` centres
        every frame, and the reference, on the centroid of the markers valid
        in that frame: the least-squares rigid fit, which does not treat the
        nose marker as noise-free and so has a smaller rotation error when
        every marker is equally noisy.
    collinear_tol : float
        A frame whose second singular value of ``H`` is below
        ``collinear_tol`` times the first has (nearly) collinear markers and
        gets no pose.

    Returns
    -------
    MarkerPose

    Raises
    ------
    InputError
        Bad shapes or options, a reference without nose, or no frame with a pose.

    Warns
    -----
    MarkerWarning
        When frames were interpolated (with their count).
    """
    from scipy.spatial.transform import Rotation

    m = np.asarray(markers, dtype=float)
    if m.ndim != 3 or m.shape[2] != 3 or m.shape[0] < 1:
        raise InputError(f"markers: expected shape (T, n_markers, 3) with T >= 1, got {m.shape}")
    t, n, _ = m.shape
    if isinstance(min_markers, bool) or int(min_markers) != min_markers or min_markers < 3:
        raise InputError(f"min_markers: expected an integer >= 3 (fewer markers do not determine a rotation), got {min_markers}")
    if isinstance(nose_index, bool) or int(nose_index) != nose_index or not -n <= nose_index < n:
        raise InputError(f"nose_index: expected an integer in [0, {n}), got {nose_index}")
    nose = int(nose_index) % n
    if centre not in ("nose", "centroid"):
        raise InputError(f"centre: expected 'nose' or 'centroid', got {centre!r}")
    if reference is None:
        ref = m[0]
        where = "reference (frame 0)"
    else:
        ref = np.asarray(reference, dtype=float)
        where = "reference"
        if ref.shape != (n, 3):
            raise InputError(f"reference: expected shape ({n}, 3) like one frame of markers, got {ref.shape}")
    ref_valid = np.all(np.isfinite(ref), axis=1)
    if not ref_valid[nose]:
        raise InputError(f"{where}: the nose marker (index {nose}) is missing; pass a reference with a nose position")
    if ref_valid.sum() < min_markers:
        raise InputError(f"{where}: only {int(ref_valid.sum())} valid markers, expected at least {min_markers}")

    valid = np.all(np.isfinite(m), axis=2) & ref_valid[None, :]
    nose_ok = valid[:, nose]
    on_nose = nose_ok if centre == "nose" else np.zeros(t, dtype=bool)
    w = valid.astype(float)
    mz = np.where(valid[..., None], m, 0.0)
    refz = np.where(ref_valid[:, None], ref, 0.0)
    count = w.sum(axis=1)
    safe = np.maximum(count, 1.0)[:, None]
    origin = np.where(on_nose[:, None], mz[:, nose], np.einsum("tn,tni->ti", w, mz) / safe)
    ref_origin = np.where(on_nose[:, None], refz[nose][None, :], w @ refz / safe)
    # H_t = sum_i w_ti a_ti (r_i - o_t)^T = (w a)^T r - (sum_i w_ti a_ti) o_t^T with a = m - origin:
    # one (3, n) @ (n, 3) product per frame instead of a (T, n, 3) reference copy.
    wa = (mz - origin[:, None, :]) * w[..., None]
    h = np.swapaxes(wa, 1, 2) @ refz - wa.sum(axis=1)[:, :, None] * ref_origin[:, None, :]
    rot, s = _rotation_from_cross_covariance(h)

    n_used = count.astype(int)
    determined = s[:, 1] > collinear_tol * s[:, 0]
    has_pose = (n_used >= min_markers) & determined
    if not np.any(has_pose):
        raise InputError(
            f"markers: no frame has {min_markers} or more valid, non-collinear markers; no pose can be measured"
        )
    valid_idx = np.flatnonzero(has_pose)
    quat = np.empty((t, 4))
    quat[valid_idx] = Rotation.from_matrix(rot[valid_idx]).as_quat(scalar_first=True)
    interpolated = ~has_pose
    if interpolated.any():
        missing_idx = np.flatnonzero(interpolated)
        quat[missing_idx] = _slerp_missing(quat, valid_idx, missing_idx)
        warnings.warn(
            f"markers: {missing_idx.size} of {t} frame(s) had fewer than {min_markers} valid markers "
            "or collinear markers; their pose is interpolated (see MarkerPose.interpolated)",
            MarkerWarning,
            stacklevel=2,
        )
    quat = sign_continuous(quat, axis=0)
    angles = unwrap_degrees(rotation_to_euler(Rotation.from_quat(quat, scalar_first=True)), axis=0)
    return MarkerPose(
        angles=angles,
        quaternions=quat,
        interpolated=interpolated,
        n_markers_used=n_used,
        nose_missing=~nose_ok,
    )


# ----------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------
class MarkerTrack(NamedTuple):
    """Markers read from a file: ``times (T,)`` seconds, ``markers (T, n, 3)``, ``names`` (n)."""

    times: np.ndarray
    markers: np.ndarray
    names: tuple[str, ...]


_MISSING = {"", "nan", "NaN", "NAN"}


def _parse_header(header: list[str], path) -> tuple[str, ...]:
    cells = [c.strip() for c in header]
    if not cells or cells[0].lower() != "time":
        got = cells[0] if cells else ""
        raise InputError(f"{path}: header column 1 must be 'time', got {got!r}")
    rest = cells[1:]
    if not rest or len(rest) % 3:
        raise InputError(
            f"{path}: header has {len(rest)} columns after 'time'; expected <name>_x,<name>_y,<name>_z triples"
        )
    names = []
    for k in range(0, len(rest), 3):
        triple = rest[k : k + 3]
        stem = triple[0][:-2]
        want = [f"{stem}_{ax}" for ax in "xyz"]
        if not triple[0].endswith("_x") or not stem or [c.lower() for c in triple] != [c.lower() for c in want]:
            raise InputError(
                f"{path}: header columns {k + 2}-{k + 4} are {triple}; expected <name>_x, <name>_y, <name>_z"
            )
        if stem in names:
            raise InputError(f"{path}: marker {stem!r} appears twice in the header")
        names.append(stem)
    return tuple(names)


def read_marker_csv(path) -> MarkerTrack:
    """Read facial markers from a CSV file (layout in the module docstring).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    MarkerTrack
        ``(times, markers, names)``; a marker with any missing coordinate in a
        row is NaN in all three.

    Raises
    ------
    InputError
        Naming the file, row (line number) and column of the problem.
    """
    try:
        fh = open(path, newline="", encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"{path}: cannot read marker file ({exc.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        header = None
        rows, lines = [], []
        try:
            for cells in reader:
                if not any(c.strip() for c in cells):
                    continue
                if header is None:
                    header = cells
                    names = _parse_header(header, path)
                    columns = ["time"] + [f"{nm}_{ax}" for nm in names for ax in "xyz"]
                    continue
                rows.append(cells)
                lines.append(reader.line_num)
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: not UTF-8 text (byte {exc.start}); expected a marker CSV") from None
        except csv.Error as exc:
            raise InputError(f"{path}: not a readable CSV file near line {reader.line_num} ({exc})") from None
    if header is None:
        raise InputError(f"{path}: empty marker file; expected a header 'time,<name>_x,<name>_y,<name>_z,...'")
    if not rows:
        raise InputError(f"{path}: no data rows after the header")
    ncol = len(columns)
    values = np.empty((len(rows), ncol))
    for r, (cells, line) in enumerate(zip(rows, lines)):
        if len(cells) != ncol:
            raise InputError(f"{path}: row {line}: expected {ncol} cells (as in the header), got {len(cells)}")
        for c, cell in enumerate(cells):
            text = cell.strip()
            if text in _MISSING:
                if c == 0:
                    raise InputError(f"{path}: row {line}, column 'time': expected a time in seconds, got {cell!r}")
                values[r, c] = np.nan
                continue
            try:
                v = float(text)
            except ValueError:
                raise InputError(
                    f"{path}: row {line}, column {columns[c]!r}: expected a number or an empty cell, got {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise InputError(f"{path}: row {line}, column {columns[c]!r}: expected a finite number, got {cell!r}")
            values[r, c] = v
    times = values[:, 0]
    bad = np.flatnonzero(np.diff(times) <= 0)
    if bad.size:
        i = bad[0] + 1
        raise InputError(
            f"{path}: row {lines[i]}, column 'time': times must increase strictly, got {times[i]!r} after {times[i - 1]!r}"
        )
    markers = values[:, 1:].reshape(len(rows), len(names), 3)
    markers[~np.all(np.isfinite(markers), axis=2)] = np.nan
    return MarkerTrack(times=times, markers=markers, names=names)


def write_marker_csv(path, times, markers, names, *, force: bool = True) -> None:
    """Write markers in the layout :func:`read_marker_csv` reads (atomically).

    Values are written with the shortest representation that reads back
    exactly; missing markers (NaN) are empty cells.

    Parameters
    ----------
    path : path-like
    times : array_like, shape (T,)
        Seconds, strictly increasing.
    markers : array_like, shape (T, n, 3)
    names : sequence of str, length n
        Marker names (unique, no commas).
    force : bool
        Overwrite an existing file.
    """
    t = np.asarray(times, dtype=float)
    m = np.asarray(markers, dtype=float)
    names = [str(x) for x in names]
    if m.ndim != 3 or m.shape[2] != 3 or m.shape[0] != t.shape[0] or t.ndim != 1:
        raise InputError(f"markers: expected shape (T, n, 3) with T = len(times) = {t.shape[0]}, got {m.shape}")
    if len(names) != m.shape[1] or len(set(names)) != len(names):
        raise InputError(f"names: expected {m.shape[1]} unique marker names, got {names}")
    bad = [x for x in names if not x or any(ch in x for ch in ',"\n\r') or x != x.strip()]
    if bad:
        raise InputError(f"names: marker names must be non-empty without commas, quotes or surrounding spaces, got {bad[0]!r}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("times: expected finite, strictly increasing seconds")
    header = ",".join(["time"] + [f"{x}_{ax}" for x in names for ax in "xyz"])
    flat = m.reshape(m.shape[0], -1)
    lines = [header]
    for ti, row in zip(t, flat):
        lines.append(",".join([repr(float(ti))] + ["" if not math.isfinite(v) else repr(float(v)) for v in row]))
    write_text(path, "\n".join(lines) + "\n", force=force)
