"""Writing synthesized takes: ``take_<i>.csv`` (time,pitch,yaw,roll at 120 Hz), ``take_<i>.bvh``, ``take_<i>.glb``.

The formats (``formats=``, ``synth --format``):

- ``csv``: header ``time,pitch,yaw,roll``, one row per 120 Hz frame;
- ``bvh``: a single root joint ``Head`` with channels
  ``Xrotation Yrotation Zrotation`` = (pitch, yaw, roll) in degrees, which
  is the package convention R = Rx(pitch) Ry(yaw) Rz(roll); Blender and
  Maya import it as one animated joint. With a ``bvh_template``
  (:mod:`bayeshead.synthesis.bvh_template`) the take goes into a copy of that
  skeleton instead;
- ``glb``: glTF 2.0 binary, an animated ``Head`` node
  (:mod:`bayeshead.synthesis.gltf`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import write_text_chunks
from bayeshead.data.bvh import iter_bvh
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.data.motion_io import iter_motion_csv

FORMATS = ("csv", "bvh", "glb")
"""Take formats, in the order they are written."""
DEFAULT_FORMATS = ("csv", "bvh")


def check_formats(formats) -> tuple[str, ...]:
    """The formats as a tuple in :data:`FORMATS` order; raises :class:`InputError` for an unknown or empty list."""
    given = [formats] if isinstance(formats, str) else list(formats)
    unknown = [f for f in given if f not in FORMATS]
    if unknown or not given:
        raise InputError(f"formats: expected one or more of {', '.join(FORMATS)}, got {', '.join(map(repr, given)) or 'none'}")
    return tuple(f for f in FORMATS if f in given)


def write_takes(
    folder, takes, *, prefix: str = "take", force: bool = True, formats=DEFAULT_FORMATS, bvh_template=None,
    bvh_axes: str = "world", bvh_others: str = "loop",
) -> list[Path]:
    """Write each take (array ``(n_takes, T, 3)`` or ``(T, 3)``, 120 Hz) into ``folder``.

    Parameters
    ----------
    formats : str or sequence of str
        Any of ``"csv"``, ``"bvh"``, ``"glb"`` (default CSV and BVH).
    bvh_template : BVHTemplate, optional
        Write the BVH into a copy of this skeleton
        (:func:`~bayeshead.synthesis.bvh_template.load_bvh_template`), with
        ``bvh_axes`` and ``bvh_others`` as in
        :meth:`~bayeshead.synthesis.bvh_template.BVHTemplate.format`.

    Returns the paths written, in order ``take_0.csv, take_0.bvh, take_0.glb, take_1.csv, ...``.
    """
    formats = check_formats(formats)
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
        for fmt in formats:
            path = folder / f"{prefix}_{i}.{fmt}"
            if fmt == "csv":
                write_text_chunks(path, iter_motion_csv(take, rate=MOTION_RATE), force=force)
            elif fmt == "bvh" and bvh_template is not None:
                bvh_template.write(path, take, rate=MOTION_RATE, axes=bvh_axes, others=bvh_others, force=force)
            elif fmt == "bvh":
                write_text_chunks(path, iter_bvh(take, rate=MOTION_RATE), force=force)
            else:
                from bayeshead.synthesis.gltf import write_glb

                write_glb(path, take, rate=MOTION_RATE, name=f"{prefix}_{i}", force=force)
            written.append(path)
    return written
