"""BVH (Biovision hierarchy) reading and writing.

Reading: the hierarchy and motion of any BVH file; the rotation of one joint
(default ``Head``) relative to its parent chain: by default its own local
rotation, i.e. relative to its parent joint (``reference="parent"``); any
ancestor can be named instead (e.g. ``"Chest"`` to include neck motion), or
``"root"``/``"world"``. Skeletons often carry a rest-pose offset near the
root (a 90-degree pitch for Z-up captures), so references far up the chain
may put the pose near gimbal lock.
Rotation channels are applied in the order listed in the file, intrinsically
(``Zrotation Xrotation Yrotation`` means R = Rz Rx Ry), the usual BVH reading.

Writing: a single ``Head`` root joint with channels
``Xrotation Yrotation Zrotation`` carrying (pitch, yaw, roll) in degrees --
exactly the package convention R = Rx(pitch) Ry(yaw) Rz(roll) -- at 120 Hz.
Blender and Maya import it as one animated joint.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import rotation_to_euler, unwrap_degrees

_ROT_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS_CHANNELS = {"Xposition", "Yposition", "Zposition"}
MAX_DEPTH = 200
"""Deepest joint nesting read (a human skeleton is a few tens deep); deeper files are refused."""


@dataclasses.dataclass(frozen=True)
class BVHJoint:
    name: str
    parent: int  # index into BVH.joints, -1 for the root
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    channel_start: int  # first column of this joint in the motion block


@dataclasses.dataclass(frozen=True)
class BVH:
    """A parsed BVH file: joints and the motion block (frames x channels)."""

    joints: tuple[BVHJoint, ...]
    frame_time: float
    motion: np.ndarray
    path: str = "<bvh>"

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    def joint_index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(
                f"{self.path}: no joint named {name!r}; joints are {', '.join(self.names)}"
            ) from None

    def local_rotation(self, index: int) -> Rotation:
        """Per-frame local rotation of a joint (identity if it has no rotation channels)."""
        j = self.joints[index]
        rot_cols = [(i, _ROT_CHANNELS[c]) for i, c in enumerate(j.channels) if c in _ROT_CHANNELS]
        n = self.motion.shape[0]
        if not rot_cols:
            return Rotation.identity(n)
        seq = "".join(axis for _, axis in rot_cols)
        cols = [j.channel_start + i for i, _ in rot_cols]
        return Rotation.from_euler(seq, self.motion[:, cols], degrees=True)

    def chain(self, index: int) -> list[int]:
        """Joint indices from the root down to ``index``."""
        out = []
        while index >= 0:
            out.append(index)
            index = self.joints[index].parent
        return out[::-1]

    def relative_rotation(self, joint: str, *, reference: str = "parent") -> Rotation:
        """Rotation of ``joint`` expressed in the frame of ``reference``.

        ``reference`` is an ancestor's name, ``"root"`` (the root joint: its own
        rotation is removed), ``"parent"`` (the joint's local rotation only) or
        ``"world"`` (the global orientation).
        """
        idx = self.joint_index(joint)
        chain = self.chain(idx)
        if reference == "world":
            start = 0
        elif reference == "parent":
            start = len(chain) - 1
        elif reference == "root":
            start = 1 if len(chain) > 1 else 0
        else:
            ref = self.joint_index(reference)
            if ref not in chain or ref == idx:
                raise InputError(
                    f"{self.path}: reference joint {reference!r} is not an ancestor of {joint!r}"
                )
            start = chain.index(ref) + 1
        rot = Rotation.identity(self.motion.shape[0])
        for j in chain[start:]:
            rot = rot * self.local_rotation(j)
        return rot


def _tokens(text: str):
    for line_no, line in enumerate(text.splitlines(), start=1):
        for tok in line.split():
            yield line_no, tok


def parse_bvh(path) -> BVH:
    """Parse a BVH file. Raises :class:`InputError` naming the file and line on error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise InputError(f"{path}: no such BVH file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text BVH file (not UTF-8)") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read BVH file ({exc.strerror})") from None
    head, sep, motion_text = text.partition("MOTION")
    if not head.lstrip().startswith("HIERARCHY") or not sep:
        raise InputError(f"{path}: not a BVH file (expected HIERARCHY ... MOTION sections)")
    toks = list(_tokens(head))[1:]  # drop HIERARCHY
    joints: list[BVHJoint] = []
    pos = 0
    n_channels = 0

    def take(what: str) -> tuple[int, str]:
        nonlocal pos
        if pos >= len(toks):
            raise InputError(f"{path}: hierarchy ends unexpectedly (expected {what})")
        pos += 1
        return toks[pos - 1]

    def expect(word: str) -> None:
        line, tok = take(word)
        if tok != word:
            raise InputError(f"{path}: line {line}: expected {word!r}, got {tok!r}")

    def number(what: str) -> float:
        line, tok = take(what)
        try:
            return float(tok)
        except ValueError:
            raise InputError(f"{path}: line {line}: expected a number for {what}, got {tok!r}") from None

    def joint(parent: int, is_end: bool, depth: int) -> None:
        nonlocal n_channels
        if depth > MAX_DEPTH:
            raise InputError(f"{path}: line {toks[pos - 1][0]}: joints nested deeper than {MAX_DEPTH} levels")
        if is_end:
            take("End Site name")  # "Site"
        else:
            name = take("joint name")[1]
        expect("{")
        expect("OFFSET")
        offset = tuple(number("OFFSET") for _ in range(3))
        if is_end:
            expect("}")
            return
        chans: tuple[str, ...] = ()
        index = len(joints)
        if pos < len(toks) and toks[pos][1] == "CHANNELS":
            take("CHANNELS")
            line, tok = take("channel count")
            if not tok.isdigit():
                raise InputError(f"{path}: line {line}: expected a channel count, got {tok!r}")
            chans = tuple(take("channel name")[1] for _ in range(int(tok)))
            for c in chans:
                if c not in _ROT_CHANNELS and c not in _POS_CHANNELS:
                    raise InputError(f"{path}: line {line}: unknown channel {c!r}")
        joints.append(BVHJoint(name, parent, offset, chans, n_channels))
        n_channels += len(chans)
        while True:
            line, tok = take("JOINT, End Site or '}'")
            if tok == "}":
                return
            if tok not in ("JOINT", "End"):
                raise InputError(f"{path}: line {line}: unexpected token {tok!r} in hierarchy")
            joint(index, tok == "End", depth + 1)

    line, tok = take("ROOT")
    if tok != "ROOT":
        raise InputError(f"{path}: line {line}: expected ROOT, got {tok!r}")
    joint(-1, False, 0)
    if pos != len(toks):
        raise InputError(f"{path}: line {toks[pos][0]}: unexpected {toks[pos][1]!r} after the hierarchy")
    lines = [ln for ln in motion_text.splitlines() if ln.strip()]
    try:
        if len(lines) < 2 or not lines[0].strip().startswith("Frames:"):
            raise ValueError("expected 'Frames:' and 'Frame Time:' lines")
        n_frames = int(lines[0].split(":", 1)[1])
        if not lines[1].strip().startswith("Frame Time:"):
            raise ValueError("expected a 'Frame Time:' line")
        frame_time = float(lines[1].split(":", 1)[1])
        rows = [np.array(ln.split(), dtype=float) for ln in lines[2:]]
    except ValueError as exc:
        raise InputError(f"{path}: malformed MOTION section ({exc})") from None
    if not np.isfinite(frame_time) or frame_time <= 0:
        raise InputError(f"{path}: Frame Time must be a positive number of seconds, got {frame_time}")
    if len(rows) != n_frames:
        raise InputError(f"{path}: header says {n_frames} frames but the file has {len(rows)}")
    for k, r in enumerate(rows):
        if r.size != n_channels:
            raise InputError(f"{path}: motion frame {k + 1} has {r.size} values, expected {n_channels}")
    motion = np.vstack(rows) if rows else np.zeros((0, n_channels))
    if not np.all(np.isfinite(motion)):
        raise InputError(f"{path}: motion has NaN or inf values")
    return BVH(tuple(joints), frame_time, motion, str(path))


def read_bvh_head(path, *, joint: str = "Head", reference: str = "parent") -> tuple[np.ndarray, np.ndarray]:
    """Time stamps (N,) in seconds and head angles (N, 3) in degrees from a BVH file."""
    bvh = parse_bvh(path)
    if bvh.motion.shape[0] < 2:
        raise InputError(f"{path}: need at least 2 frames of motion, got {bvh.motion.shape[0]}")
    rot = bvh.relative_rotation(joint, reference=reference)
    angles = unwrap_degrees(rotation_to_euler(rot), axis=0)
    times = np.arange(bvh.motion.shape[0]) * bvh.frame_time
    return times, angles


def format_bvh(angles, *, rate: float = MOTION_RATE, joint: str = "Head") -> str:
    """BVH text for a single rotating joint carrying (pitch, yaw, roll) in degrees."""
    return "".join(iter_bvh(angles, rate=rate, joint=joint))


def iter_bvh(angles, *, rate: float = MOTION_RATE, joint: str = "Head", chunk_rows: int = 8192):
    """:func:`format_bvh` as successive pieces of text (joined, the same string)."""
    a = np.asarray(angles, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"angles: expected shape (T, 3), got {a.shape}")
    header = (
        "HIERARCHY\n"
        f"ROOT {joint}\n"
        "{\n"
        "\tOFFSET 0.000000 0.000000 0.000000\n"
        "\tCHANNELS 3 Xrotation Yrotation Zrotation\n"
        "\tEnd Site\n"
        "\t{\n"
        "\t\tOFFSET 0.000000 10.000000 0.000000\n"
        "\t}\n"
        "}\n"
        "MOTION\n"
        f"Frames: {a.shape[0]}\n"
        f"Frame Time: {1.0 / rate:.8f}\n"
    )
    yield header
    for lo in range(0, a.shape[0], chunk_rows):
        yield "".join(" ".join(f"{v:.6f}" for v in row) + "\n" for row in a[lo : lo + chunk_rows])


def write_bvh(path, angles, *, rate: float = MOTION_RATE, joint: str = "Head", force: bool = True) -> Path:
    """Write a single-joint BVH atomically (see :func:`format_bvh`)."""
    from bayeshead._io import write_text

    write_text(path, format_bvh(angles, rate=rate, joint=joint), force=force)
    return Path(path)
