"""glTF 2.0 binary takes (bayeshead.synthesis.gltf), read back with a GLB parser of our own (not pygltflib).

The container (glTF 2.0 spec, "GLB File Format Specification"): a 12-byte
header (magic ``glTF``, version 2, total length), then chunks of (length,
type, data): first ``JSON``, then ``BIN\\0``; all little-endian, every chunk
4-byte aligned.
"""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead.geometry.rotations import euler_to_matrix
from bayeshead.synthesis.gltf import glb_bytes, write_glb

_COMPONENTS = {5126: ("<f4", 4), 5123: ("<u2", 2), 5125: ("<u4", 4)}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read_glb(data: bytes) -> tuple[dict, bytes]:
    """(JSON document, BIN chunk) of a GLB file, checking the container as the spec defines it."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON" and json_len % 4 == 0
    doc = json.loads(data[20:20 + json_len].decode("utf-8"))
    at = 20 + json_len
    bin_len, bin_type = struct.unpack_from("<I4s", data, at)
    assert bin_type == b"BIN\0" and bin_len % 4 == 0 and at + 8 + bin_len == len(data)
    binary = data[at + 8:at + 8 + bin_len]
    assert doc["buffers"][0]["byteLength"] <= bin_len
    return doc, binary


def accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype, size = _COMPONENTS[acc["componentType"]]
    width = _WIDTH[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    assert "byteStride" not in view  # tightly packed
    assert start % size == 0 and start + acc["count"] * width * size <= view.get("byteOffset", 0) + view["byteLength"]
    arr = np.frombuffer(binary, dtype=dtype, count=acc["count"] * width, offset=start)
    return arr.reshape(acc["count"], width) if width > 1 else arr


def head_track(data: bytes):
    """(times, quaternions x,y,z,w, sampler, document) of the rotation channel of node "Head"."""
    doc, binary = read_glb(data)
    head = [i for i, n in enumerate(doc["nodes"]) if n.get("name") == "Head"]
    assert len(head) == 1
    (anim,) = doc["animations"]
    (chan,) = [c for c in anim["channels"] if c["target"]["node"] == head[0]]
    assert chan["target"]["path"] == "rotation"
    sampler = anim["samplers"][chan["sampler"]]
    return accessor(doc, binary, sampler["input"]), accessor(doc, binary, sampler["output"]), sampler, doc


def _take(n: int, rng) -> np.ndarray:
    t = np.arange(n) / 120
    return np.column_stack([8 * np.sin(2 * np.pi * 0.7 * t), 15 * np.sin(2 * np.pi * 0.4 * t + 1), 5 * np.cos(3 * t)]) + rng.normal(0, 0.3, (n, 3))


def test_container_times_sampler_and_quaternions(tmp_path, rng):
    angles = _take(241, rng)
    path = write_glb(tmp_path / "take_0.glb", angles)
    times, quats, sampler, doc = head_track(path.read_bytes())
    assert doc["asset"]["version"] == "2.0"
    assert sampler["interpolation"] == "LINEAR"
    np.testing.assert_allclose(times, np.arange(241) / 120, rtol=0, atol=1e-6)
    acc = doc["accessors"][sampler["input"]]
    assert acc["min"] == [0.0] and acc["max"][0] == pytest.approx(2.0, abs=1e-6)
    assert np.all(np.diff(times) > 0)
    assert quats.shape == (241, 4)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-6)
    assert np.all(np.sum(quats[1:] * quats[:-1], axis=1) > 0)  # short arcs between keys
    # every key is the take's rotation, R = Rx(pitch) Ry(yaw) Rz(roll), as scipy reads (x, y, z, w)
    mats = Rotation.from_quat(quats.astype(float)).as_matrix()
    np.testing.assert_allclose(mats, euler_to_matrix(angles), atol=2e-6)
    # the scene shows the animated node, and its mesh is a child of it
    scene = doc["scenes"][doc.get("scene", 0)]
    head = next(i for i, n in enumerate(doc["nodes"]) if n["name"] == "Head")
    assert head in scene["nodes"]
    shape = doc["nodes"][doc["nodes"][head]["children"][0]]
    assert "mesh" in shape and "rotation" not in shape


def _face_and_top(angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rotation vector, where the face +Z points, where the top of the head +Y points) in the glTF frame."""
    _, quats, _, _ = head_track(glb_bytes(np.array([angles], dtype=float)))
    rot = Rotation.from_quat(quats[0].astype(float))
    return rot.as_rotvec(degrees=True), rot.apply([0.0, 0.0, 1.0]), rot.apply([0.0, 1.0, 0.0])


def test_a_nod_down_pitches_about_gltf_x_and_lowers_the_face():
    # bayeshead: a positive pitch nods the head down (right-hand rule about x, the head's left ear)
    rotvec, face, top = _face_and_top([20.0, 0.0, 0.0])
    np.testing.assert_allclose(rotvec, [20.0, 0.0, 0.0], atol=1e-4)  # about +X, the asset's left
    np.testing.assert_allclose(face, [0.0, -np.sin(np.radians(20)), np.cos(np.radians(20))], atol=1e-6)
    assert face[1] < -0.3  # the face moves down (-Y) ...
    assert top[2] > 0.3  # ... and the top of the head forward
    rotvec, face, _ = _face_and_top([-20.0, 0.0, 0.0])
    assert face[1] > 0.3 and rotvec[0] < 0  # a negative pitch raises the chin


def test_a_turn_yaws_about_gltf_y_toward_the_subjects_left():
    # bayeshead: a positive yaw turns the face toward +x, the subject's left; glTF's +X is the asset's left
    rotvec, face, top = _face_and_top([0.0, 30.0, 0.0])
    np.testing.assert_allclose(rotvec, [0.0, 30.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(face, [np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))], atol=1e-6)
    np.testing.assert_allclose(top, [0.0, 1.0, 0.0], atol=1e-6)  # a turn keeps the head upright


def test_a_tilt_rolls_about_gltf_z_toward_the_right_shoulder():
    rotvec, face, top = _face_and_top([0.0, 0.0, 10.0])
    np.testing.assert_allclose(rotvec, [0.0, 0.0, 10.0], atol=1e-4)
    np.testing.assert_allclose(face, [0.0, 0.0, 1.0], atol=1e-6)  # the face keeps looking ahead
    assert top[0] < -0.1  # the top of the head goes to -X: the subject's right


def test_mesh_and_animation_data_are_consistent(rng):
    doc, binary = read_glb(glb_bytes(_take(10, rng)))
    prim = doc["meshes"][0]["primitives"][0]
    pos = accessor(doc, binary, prim["attributes"]["POSITION"])
    idx = accessor(doc, binary, prim["indices"])
    acc = doc["accessors"][prim["attributes"]["POSITION"]]
    np.testing.assert_allclose(pos.min(axis=0), acc["min"], rtol=1e-6)
    np.testing.assert_allclose(pos.max(axis=0), acc["max"], rtol=1e-6)
    assert idx.size % 3 == 0 and idx.max() < len(pos)
    assert pos[:, 2].max() > abs(pos[:, 2].min())  # the nose sticks out on the +Z side


def test_single_frame_and_errors(tmp_path):
    times, quats, _, _ = head_track(glb_bytes(np.zeros((1, 3))))
    assert times.tolist() == [0.0] and quats.tolist() == [[0.0, 0.0, 0.0, 1.0]]
    for bad in (np.zeros((0, 3)), np.zeros((4, 2)), np.array([[0.0, np.nan, 0.0]])):
        with pytest.raises(InputError, match="angles"):
            glb_bytes(bad)
    target = tmp_path / "t.glb"
    target.write_bytes(b"old")
    with pytest.raises(InputError, match="exists"):
        write_glb(target, np.zeros((3, 3)), force=False)
    assert target.read_bytes() == b"old"


def test_synth_format_glb(tmp_path):
    """synth --format glb,csv: one .glb per take, its keys the CSV's angles."""
    from bayeshead.cli import main
    from bayeshead.data.corpus import save_corpus
    from bayeshead.data.motion_io import read_plain_csv
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    corpus = generate_corpus(n_sentences=2, rng=1)
    save_corpus(corpus, tmp_path / "c.nc")
    model = HeadMotionSynthesizer(4, n_states=1, n_mixtures=1, covariance_type="diag", max_iter=5, method="paper", rng=0)
    model.fit(corpus).save(tmp_path / "m")
    out = tmp_path / "o"
    uid = next(iter(corpus)).utterance_id
    assert main(["synth", str(tmp_path / "m"), "--corpus", str(tmp_path / "c.nc"), "--utterance", uid, "--takes", "2",
                 "--no-plot", "--format", "glb,csv", "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["take_0.csv", "take_0.glb", "take_1.csv", "take_1.glb"]
    for i in range(2):
        times, angles = read_plain_csv(out / f"take_{i}.csv")
        t, quats, sampler, _ = head_track((out / f"take_{i}.glb").read_bytes())
        assert len(t) == len(times) and sampler["interpolation"] == "LINEAR"
        np.testing.assert_allclose(t, times, atol=1e-5)
        np.testing.assert_allclose(Rotation.from_quat(quats.astype(float)).as_matrix(), euler_to_matrix(angles), atol=1e-5)
    with pytest.raises(SystemExit) as info:
        main(["synth", str(tmp_path / "m"), "--wav", "x.wav", "-o", str(tmp_path / "p"), "--format", "fbx"])
    assert info.value.code == 2


def test_format_lists():
    import argparse

    from bayeshead.cli._synth_outputs import formats
    from bayeshead.synthesis.export import check_formats

    assert formats("GLB, csv") == ("csv", "glb") and formats("all") == ("csv", "bvh", "glb")
    for bad in ("", "fbx", "csv,,glb"):
        with pytest.raises(argparse.ArgumentTypeError):
            formats(bad)
    assert check_formats("glb") == ("glb",)
    with pytest.raises(InputError, match="formats"):
        check_formats(["obj"])
