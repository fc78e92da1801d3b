"""Writing a take as glTF 2.0 binary (``.glb``): an animated ``Head`` node.

The asset has one scene with two nodes:

- ``Head`` (the root, at the origin = the pivot at the top of the neck) with
  one animation channel on its ``rotation``: unit quaternions stored
  ``(x, y, z, w)`` as glTF requires, one key per 120 Hz frame, key times
  ``frame / rate`` seconds from 0, ``LINEAR`` interpolation (spherical
  linear for rotations);
- ``HeadShape``, a child of ``Head`` with a small static mesh (a box of
  head size in metres with a wedge for the nose pointing to +Z), only so that
  a viewer shows something that moves. Delete it to drive your own model
  from ``Head``.

**Axes.** glTF is right-handed with +Y up and the asset's front facing +Z,
so +X is the asset's left. These are exactly bayeshead's head axes
(:mod:`bayeshead.geometry.rotations`: x toward the head's left ear, y up,
z out of the face), so the rotation is carried over unchanged:
``q = qx(pitch) qy(yaw) qz(roll)`` with only the storage order changed from
bayeshead's scalar-first ``(w, x, y, z)`` to glTF's ``(x, y, z, w)``. A
positive pitch turns the face (+Z) down toward -Y (a nod down), a positive
yaw turns it toward +X (the subject's left), a positive roll tilts the top of
the head (+Y) toward -X (the right shoulder). ``tests/test_gltf.py`` reads
the file back with its own GLB parser and checks these directions.

The quaternions are made sign-continuous (``q`` and ``-q`` are the same
rotation; interpolation between keys must take the short arc).
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from bayeshead._errors import InputError
from bayeshead._io import write_bytes
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import euler_to_quat, sign_continuous

NODE_NAME = "Head"
"""Name of the animated node."""

_HALF = (0.075, 0.11, 0.095)  # half width, half height, half depth of the head box (m)


def _head_shape() -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` float32 (m, head coordinates) and triangle indices ``(F*3,)`` uint16.

    A box standing on the neck pivot (y from 0.02 to 0.24) and a nose wedge on
    its front face (+Z), so the facing direction is visible. Counter-clockwise
    seen from outside, as glTF expects.
    """
    hx, hy, hz = _HALF
    y0, y1 = 0.02, 0.02 + 2 * hy
    box = np.array(
        [[x, y, z] for x in (-hx, hx) for y in (y0, y1) for z in (-hz, hz)], dtype=np.float32
    )  # vertex 4*ix + 2*iy + iz
    faces = [
        (0, 1, 3), (0, 3, 2),  # -x
        (4, 6, 7), (4, 7, 5),  # +x
        (0, 4, 5), (0, 5, 1),  # -y
        (2, 3, 7), (2, 7, 6),  # +y
        (0, 2, 6), (0, 6, 4),  # -z
        (1, 5, 7), (1, 7, 3),  # +z
    ]
    yn = 0.5 * (y0 + y1)
    nose = np.array(
        [[-0.02, yn - 0.03, hz], [0.02, yn - 0.03, hz], [0.0, yn + 0.02, hz], [0.0, yn - 0.02, hz + 0.045]],
        dtype=np.float32,
    )
    faces += [(8, 9, 11), (9, 10, 11), (10, 8, 11)]
    return np.vstack([box, nose]), np.array(faces, dtype=np.uint16).ravel()


def glb_bytes(angles, *, rate: float = MOTION_RATE, name: str = "take") -> bytes:
    """The ``.glb`` file of one take, as bytes (see the module notes for the layout and axes).

    Parameters
    ----------
    angles : array_like, shape (T, 3)
        (pitch, yaw, roll) in degrees at ``rate``; ``T >= 1``.
    rate : float
        Frames per second (default 120 Hz); key ``j`` is at ``j / rate`` s.
    name : str
        Name of the animation.
    """
    import pygltflib as g

    a = np.asarray(angles, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 1:
        raise InputError(f"angles: expected shape (T, 3) (pitch, yaw, roll in degrees) with T >= 1, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("angles: expected finite values, got NaN or infinity")
    if not (np.isfinite(rate) and rate > 0):
        raise InputError(f"rate: expected a frame rate > 0 in Hz, got {rate!r}")
    times = (np.arange(a.shape[0]) / float(rate)).astype(np.float32)
    q_wxyz = sign_continuous(euler_to_quat(a))
    q_wxyz /= np.linalg.norm(q_wxyz, axis=-1, keepdims=True)
    quats = np.ascontiguousarray(q_wxyz[:, [1, 2, 3, 0]], dtype=np.float32)  # glTF: (x, y, z, w)
    verts, idx = _head_shape()

    blocks = [times.tobytes(), quats.tobytes(), verts.tobytes(), idx.tobytes()]
    offsets, blob = [], b""
    for block in blocks:
        offsets.append(len(blob))
        blob += block + b"\0" * (-len(block) % 4)  # every view starts 4-byte aligned
    views = [
        g.BufferView(buffer=0, byteOffset=offsets[0], byteLength=len(blocks[0])),
        g.BufferView(buffer=0, byteOffset=offsets[1], byteLength=len(blocks[1])),
        g.BufferView(buffer=0, byteOffset=offsets[2], byteLength=len(blocks[2]), target=g.ARRAY_BUFFER),
        g.BufferView(buffer=0, byteOffset=offsets[3], byteLength=len(blocks[3]), target=g.ELEMENT_ARRAY_BUFFER),
    ]
    accessors = [
        g.Accessor(bufferView=0, componentType=g.FLOAT, count=len(times), type=g.SCALAR,
                   min=[float(times[0])], max=[float(times[-1])]),
        g.Accessor(bufferView=1, componentType=g.FLOAT, count=len(quats), type=g.VEC4),
        g.Accessor(bufferView=2, componentType=g.FLOAT, count=len(verts), type=g.VEC3,
                   min=verts.min(axis=0).tolist(), max=verts.max(axis=0).tolist()),
        g.Accessor(bufferView=3, componentType=g.UNSIGNED_SHORT, count=len(idx), type=g.SCALAR),
    ]
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator="bayeshead"),
        scene=0,
        scenes=[g.Scene(name="bayeshead", nodes=[0])],
        nodes=[g.Node(name=NODE_NAME, children=[1]), g.Node(name="HeadShape", mesh=0)],
        meshes=[g.Mesh(name="HeadShape", primitives=[
            g.Primitive(attributes=g.Attributes(POSITION=2), indices=3, mode=g.TRIANGLES, material=0)])],
        materials=[g.Material(name="skin", pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorFactor=[0.85, 0.7, 0.6, 1.0], metallicFactor=0.0, roughnessFactor=0.8))],
        animations=[g.Animation(
            name=name,
            samplers=[g.AnimationSampler(input=0, output=1, interpolation=g.ANIM_LINEAR)],
            channels=[g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=0, path=g.ROTATION))],
        )],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(blob)
    data = b"".join(gltf.save_to_bytes())
    magic, version, length = struct.unpack_from("<4sII", data)
    if magic != b"glTF" or version != 2 or length != len(data):  # pragma: no cover - a pygltflib regression
        raise RuntimeError("pygltflib wrote an inconsistent GLB header")
    return data


def write_glb(path, angles, *, rate: float = MOTION_RATE, name: str = "take", force: bool = True) -> Path:
    """Write one take as ``.glb`` atomically (see :func:`glb_bytes`); returns the path."""
    write_bytes(path, glb_bytes(angles, rate=rate, name=name), force=force)
    return Path(path)
