"""Writing a take into a copy of a user's BVH skeleton (``synth --bvh-template``).

One joint of the template (default ``Head``) gets the synthesized rotation;
every other channel, the hierarchy and the frame time are the template's.

**Rest rotation.** The template's **first frame** is the rest pose: the
joint's local rotation there, ``L0``, and the global rotation of its parent
there, ``P0`` (the product of the parent chain's local rotations at frame 0).
A frame (rather than the mean of the channels) because it is a pose the
skeleton really takes, and a file holding only a rest pose (one frame) works.

**Axes** (``axes=``):

- ``"world"`` (default): the take's rotation ``R(t)`` is about the
  template's world axes, read as bayeshead's head axes (x the character's
  left, y up, z forward: the usual BVH character, Y up and facing +Z). The
  joint's global rotation becomes ``R(t) G0`` with ``G0 = P0 L0`` while the
  parent stays at its rest pose, i.e. the joint's local rotation is
  ``L(t) = P0^-1 R(t) P0 L0``. This is independent of how the skeleton
  orients its joint frames (many rigs, e.g. the Bandai-Namco captures, align
  a joint's x axis with the bone), and for a skeleton whose parent chain is
  unrotated at frame 0 it is ``L(t) = R(t) L0``.
- ``"joint"``: ``R(t)`` is about the joint's own axes at rest,
  ``L(t) = L0 R(t)``: for rigs whose joint frames already are x left, y up,
  z forward.

With an identity rest pose both give ``L(t) = R(t)``, so reading the joint
back (:func:`~bayeshead.data.bvh.read_bvh_head`) returns the take's angles.

**Resampling.** The take (120 Hz) is resampled to the template's frame time
``dt``: the output has ``max(1, round(T / 120 / dt))`` frames, frame ``k``
at ``k dt`` seconds, the rotation interpolated by slerp between the take's
frames (held at the last frame beyond it).

**Other channels** (``others=``): ``"loop"`` (default) takes output frame
``k`` from template frame ``k mod N``, so a template as long as the take is
copied as it is and a one-frame rest pose is held; ``"hold"`` repeats
template frame 0. Their values are copied as the template's text, unchanged
to the digit; the joint's rotation channels are written in the joint's own
channel order (e.g. ``Zrotation Xrotation Yrotation``: ``L = Rz Rx Ry``) with
six decimals, unwrapped over time (no 360-degree jumps); its position
channels, if any, are kept.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead._io import write_text
from bayeshead.data.bvh import BVH, parse_bvh
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.data.resample import rotations_at
from bayeshead.geometry.rotations import unwrap_degrees

AXES = ("world", "joint")
OTHERS = ("loop", "hold")
_AXIS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}


@dataclasses.dataclass(frozen=True, eq=False)
class BVHTemplate:
    """A user's BVH file prepared to receive takes on one joint (see the module notes).

    Build it with :func:`load_bvh_template`.

    Attributes
    ----------
    bvh : BVH
        The parsed template.
    joint : str
        The joint that receives the take.
    rotation_columns : tuple of int
        Columns of the motion block holding the joint's rotation, in the file's order.
    sequence : str
        Their scipy Euler sequence (upper case, intrinsic), e.g. ``"ZXY"``.
    """

    bvh: BVH
    joint: str
    rotation_columns: tuple[int, ...]
    sequence: str
    _header: str = dataclasses.field(repr=False)
    _frame_time_text: str = dataclasses.field(repr=False)
    _rows: tuple = dataclasses.field(repr=False)  # the motion block as the file's text tokens

    @property
    def frame_time(self) -> float:
        """Seconds per frame of the template (and of the output)."""
        return self.bvh.frame_time

    def n_frames(self, n_take_frames: int, *, rate: float = MOTION_RATE) -> int:
        """Frames of the output for a take of ``n_take_frames`` at ``rate``: its duration at the template's frame time."""
        return max(1, round(n_take_frames / rate / self.frame_time))

    def rest(self) -> tuple[Rotation, Rotation]:
        """``(P0, L0)``: the parent's global and the joint's local rotation at frame 0."""
        idx = self.bvh.joint_index(self.joint)
        p0 = Rotation.identity()
        for j in self.bvh.chain(idx)[:-1]:
            p0 = p0 * self.bvh.local_rotation(j)[0]
        return p0, self.bvh.local_rotation(idx)[0]

    def joint_angles(self, angles, *, rate: float = MOTION_RATE, axes: str = "world") -> np.ndarray:
        """The joint's rotation channels ``(n, 3)`` in degrees, in the file's channel order.

        ``angles`` is the take ``(T, 3)``: (pitch, yaw, roll) in degrees at ``rate``.
        """
        a = np.asarray(angles, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
            raise InputError(f"angles: expected shape (T, 3) (pitch, yaw, roll in degrees) with T >= 1, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InputError("angles: expected finite values, got NaN or infinity")
        if axes not in AXES:
            raise InputError(f"axes: expected one of {', '.join(AXES)}, got {axes!r}")
        rot = rotations_at(a, np.arange(self.n_frames(a.shape[0], rate=rate)) * self.frame_time, rate=rate)
        p0, l0 = self.rest()
        local = p0.inv() * rot * p0 * l0 if axes == "world" else l0 * rot
        return unwrap_degrees(local.as_euler(self.sequence, degrees=True), axis=0)

    def format(self, angles, *, rate: float = MOTION_RATE, axes: str = "world", others: str = "loop") -> str:
        """The output BVH text for one take (see the module notes)."""
        if others not in OTHERS:
            raise InputError(f"others: expected one of {', '.join(OTHERS)}, got {others!r}")
        values = self.joint_angles(angles, rate=rate, axes=axes)
        n_template = len(self._rows)
        lines = []
        for k, row in enumerate(values):
            tokens = list(self._rows[k % n_template if others == "loop" else 0])
            for col, v in zip(self.rotation_columns, row):
                tokens[col] = f"{v + 0.0:.6f}"  # + 0.0: no "-0.000000"
            lines.append(" ".join(tokens))
        return (
            f"{self._header}MOTION\nFrames: {len(lines)}\nFrame Time: {self._frame_time_text}\n"
            + "\n".join(lines) + "\n"
        )

    def write(self, path, angles, *, rate: float = MOTION_RATE, axes: str = "world", others: str = "loop",
              force: bool = True) -> Path:
        """Write one take into a copy of the template, atomically; returns the path."""
        write_text(path, self.format(angles, rate=rate, axes=axes, others=others), force=force)
        return Path(path)


def load_bvh_template(path, *, joint: str = "Head") -> BVHTemplate:
    """Read a BVH file to write takes into, onto ``joint``.

    Raises
    ------
    InputError
        The file cannot be read or is not a BVH file; it has no joint
        ``joint``; the joint lacks one of ``Xrotation``, ``Yrotation``,
        ``Zrotation`` (or lists one twice); the file has no motion frame.
        Each is one line naming the file.
    """
    path = Path(path)
    bvh = parse_bvh(path)
    idx = bvh.joint_index(joint)
    j = bvh.joints[idx]
    rot = [(i, c) for i, c in enumerate(j.channels) if c in _AXIS]
    if sorted(c for _, c in rot) != ["Xrotation", "Yrotation", "Zrotation"]:
        have = " ".join(j.channels) or "none"
        raise InputError(
            f"{path}: joint {joint!r} needs the rotation channels Xrotation, Yrotation and Zrotation, has {have}"
        )
    if bvh.motion.shape[0] < 1:
        raise InputError(f"{path}: the template has no motion frame (need at least the rest pose)")
    # parse_bvh accepted the file, so its MOTION block is "Frames:", "Frame Time:", then one row per frame
    text = path.read_text(encoding="utf-8")
    head, _, motion_text = text.partition("MOTION")
    lines = [ln for ln in motion_text.splitlines() if ln.strip()]
    header = "\n".join(head.rstrip().splitlines()) + "\n"
    return BVHTemplate(
        bvh=bvh,
        joint=joint,
        rotation_columns=tuple(j.channel_start + i for i, _ in rot),
        sequence="".join(_AXIS[c] for _, c in rot),
        _header=header,
        _frame_time_text=lines[1].split(":", 1)[1].strip(),
        _rows=tuple(tuple(ln.split()) for ln in lines[2:]),
    )
