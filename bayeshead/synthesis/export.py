"""Writing synthesized takes: ``take_<i>.csv`` (time,pitch,yaw,roll at 120 Hz) and ``take_<i>.bvh``.

The BVH has a single root joint ``Head`` with channels
``Xrotation Yrotation Zrotation`` = (pitch, yaw, roll) in degrees, which is
the package convention R = Rx(pitch) Ry(yaw) Rz(roll); Blender and Maya
import it as one animated joint.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import write_text
from bayeshead.data.bvh import format_bvh
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.data.motion_io import format_motion_csv


def write_takes(folder, takes, *, prefix: str = "take", force: bool = True) -> list[Path]:
    """Write each take (array ``(n_takes, T, 3)`` or ``(T, 3)``) as CSV and BVH into ``folder``.

    Returns the paths written, in order ``take_0.csv, take_0.bvh, take_1.csv, ...``.
    """
    arr = np.asarray(takes, dtype=float)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[-1] != 3:
        raise InputError(f"takes: expected shape (n_takes, T, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError("takes: synthesized angles are not finite")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for i, take in enumerate(arr):
        csv_path = folder / f"{prefix}_{i}.csv"
        bvh_path = folder / f"{prefix}_{i}.bvh"
        write_text(csv_path, format_motion_csv(take, rate=MOTION_RATE), force=force)
        write_text(bvh_path, format_bvh(take, rate=MOTION_RATE), force=force)
        written += [csv_path, bvh_path]
    return written
