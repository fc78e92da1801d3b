"""Build MediaPipe's ``face_landmarker.task`` from files on PyPI, byte for byte reproducibly.

The Tasks ``FaceLandmarker`` of mediapipe 0.10.30+ / 1.x needs a ``.task``
bundle that no wheel ships. This module assembles one from Apache-2.0 files:

- ``face_detector.tflite``: ``mediapipe/modules/face_detection/face_detection_short_range.tflite``
  from the PyPI wheel of mediapipe 0.10.21, unchanged;
- ``face_landmarks_detector.tflite``: ``mediapipe/modules/face_landmark/face_landmark.tflite``
  from the same wheel (the 468-landmark FaceMesh model), with its landmark
  output padded to 478 points (:func:`pad_landmark_model`);
- ``geometry_pipeline_metadata_landmarks.binarypb``: MediaPipe's canonical
  face model, which the wheel does not contain; encoded here from its text
  form (``geometry_pipeline_metadata_landmarks.pbtxt``) by
  :func:`encode_geometry_metadata`.

Why the padding: the Tasks graph decodes the landmark tensor as 478
landmarks (468 mesh + 10 iris points). Fed 1404 numbers it reads them as 478
two-dimensional points, and the region it tracks into the next frame is
computed from those. Two operators are appended to the model's graph: a
``GATHER`` of 10 existing landmarks and a ``CONCATENATION`` behind the 468,
so the output has 1434 numbers. The 10 extra points are copies of eyelid
and eye-corner landmarks (:data:`IRIS_STAND_INS`), not iris estimates: they
lie inside the face, so the tracked region is unchanged, and the face
geometry (the transformation matrix) uses only the 468 mesh points.

The bundle is a ZIP with the three members stored (MediaPipe reads them in
place, uncompressed), in a fixed order, with fixed time stamps and
permissions, and each member's data aligned to 64 bytes; the same inputs
give the same bytes.
"""
from __future__ import annotations

import io
import re
import struct
import zipfile
from pathlib import Path

import numpy as np

from bayeshead._errors import InputError

SOURCE_WHEEL_VERSION = "0.10.21"
"""The mediapipe release whose wheel holds the two ``.tflite`` models."""
DETECTOR_MEMBER = "mediapipe/modules/face_detection/face_detection_short_range.tflite"
LANDMARKER_MEMBER = "mediapipe/modules/face_landmark/face_landmark.tflite"
LICENSE_MEMBER = f"mediapipe-{SOURCE_WHEEL_VERSION}.dist-info/LICENSE"
BUNDLE_NAMES = (
    "face_detector.tflite",
    "face_landmarks_detector.tflite",
    "geometry_pipeline_metadata_landmarks.binarypb",
)
"""Member names of the bundle, in their order in the ZIP."""

N_MESH = 468
N_WITH_IRIS = 478
IRIS_STAND_INS = (145, 133, 159, 33, 145, 374, 263, 386, 362, 374)
"""Mesh landmarks copied into the iris slots 468-477 (centre, right, top, left,
bottom edge of each iris in MediaPipe's order): lower-lid middle, the two eye
corners and the upper-lid middle of the same eye."""

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_ALIGN = 64
_ALIGN_EXTRA_ID = 0xD935  # the extra-field id Android's zipalign uses for padding


# ----------------------------------------------------------------------------
# The landmark model
# ----------------------------------------------------------------------------
def pad_landmark_model(model: bytes) -> bytes:
    """The 468-landmark FaceMesh ``.tflite`` with its landmark output extended to 478 points.

    Parameters
    ----------
    model : bytes
        ``face_landmark.tflite`` (one subgraph; outputs: landmarks
        ``(1, 1, 1, 1404)`` float32, then the face flag).

    Returns
    -------
    bytes
        A TFLite flatbuffer with the landmark output ``(1, 1, 1, 1434)``; the
        extra 30 numbers are the (x, y, z) of :data:`IRIS_STAND_INS`. The rest
        of the model (weights, metadata, the face-flag output) is unchanged.
    """
    import flatbuffers
    from mediapipe.tasks.metadata import schema_py_generated as fb

    m = fb.ModelT.InitFromPackedBuf(model, 0)
    if len(m.subgraphs) != 1:
        raise InputError(f"landmark model: expected 1 subgraph, got {len(m.subgraphs)}")
    g = m.subgraphs[0]
    out = int(g.outputs[0])
    shape = [int(s) for s in g.tensors[out].shape]
    if shape != [1, 1, 1, 3 * N_MESH] or g.tensors[out].type != fb.TensorType.FLOAT32:
        raise InputError(f"landmark model: first output has shape {shape}; expected [1, 1, 1, {3 * N_MESH}] float32")

    def opcode(code: int) -> int:
        for i, c in enumerate(m.operatorCodes):
            if max(c.builtinCode, c.deprecatedBuiltinCode) == code:
                return i
        c = fb.OperatorCodeT()
        c.builtinCode = code
        c.deprecatedBuiltinCode = code  # int8 field, read by older runtimes; both codes are < 127
        c.version = 1
        m.operatorCodes.append(c)
        return len(m.operatorCodes) - 1

    def tensor(name: bytes, shape, ttype, buffer: int = 0) -> int:
        t = fb.TensorT()
        t.name, t.shape, t.type, t.buffer = name, np.array(shape, dtype=np.int32), ttype, buffer
        g.tensors.append(t)
        return len(g.tensors) - 1

    n_extra = N_WITH_IRIS - N_MESH
    idx = np.array([3 * k + j for k in IRIS_STAND_INS for j in range(3)], dtype="<i4")
    buf = fb.BufferT()
    buf.data = np.frombuffer(idx.tobytes(), dtype=np.uint8)
    m.buffers.append(buf)
    t_idx = tensor(b"iris_stand_in_indices", [3 * n_extra], fb.TensorType.INT32, len(m.buffers) - 1)
    t_iris = tensor(b"iris_stand_ins", [1, 1, 1, 3 * n_extra], fb.TensorType.FLOAT32)
    t_all = tensor(b"landmarks_478", [1, 1, 1, 3 * N_WITH_IRIS], fb.TensorType.FLOAT32)

    gather = fb.OperatorT()
    gather.opcodeIndex = opcode(fb.BuiltinOperator.GATHER)
    gather.inputs, gather.outputs = [out, t_idx], [t_iris]
    gather.builtinOptionsType = fb.BuiltinOptions.GatherOptions
    gather.builtinOptions = fb.GatherOptionsT()
    gather.builtinOptions.axis, gather.builtinOptions.batchDims = 3, 0
    concat = fb.OperatorT()
    concat.opcodeIndex = opcode(fb.BuiltinOperator.CONCATENATION)
    concat.inputs, concat.outputs = [out, t_iris], [t_all]
    concat.builtinOptionsType = fb.BuiltinOptions.ConcatenationOptions
    concat.builtinOptions = fb.ConcatenationOptionsT()
    concat.builtinOptions.axis = 3
    concat.builtinOptions.fusedActivationFunction = fb.ActivationFunctionType.NONE
    g.operators.extend([gather, concat])
    g.outputs = [t_all, *[int(o) for o in g.outputs[1:]]]

    builder = flatbuffers.Builder(len(model) + 4096)
    builder.Finish(m.Pack(builder), file_identifier=b"TFL3")
    return bytes(builder.Output())


# ----------------------------------------------------------------------------
# The canonical face model: text protobuf -> binary protobuf
# ----------------------------------------------------------------------------
# mediapipe.face_geometry.GeometryPipelineMetadata (proto2; field numbers from
# geometry_pipeline_metadata.proto and mesh_3d.proto):
#   canonical_mesh = 1 (Mesh3d), procrustes_landmark_basis = 2 (repeated
#   WeightedLandmarkRef), input_source = 3 (enum InputSource)
#   Mesh3d: vertex_type = 1 (enum), primitive_type = 2 (enum),
#           vertex_buffer = 3 (repeated float), index_buffer = 4 (repeated uint32)
#   WeightedLandmarkRef: landmark_id = 1 (uint32), weight = 2 (float)
_ENUMS = {
    "input_source": {"DEFAULT": 0, "FACE_LANDMARK_PIPELINE": 1, "FACE_DETECTION_PIPELINE": 2},
    "vertex_type": {"VERTEX_PT": 0},
    "primitive_type": {"TRIANGLE": 0},
}
_COMMENT = re.compile(r"#[^\n]*")
_TOKEN = re.compile(r"[{}:]|[^\s{}:]+")


def _tokens(text: str) -> list[str]:
    return _TOKEN.findall(_COMMENT.sub("", text))


def _parse(tokens: list[str], i: int = 0, *, nested: bool = False) -> tuple[list, int]:
    """(name, value) pairs of a text-protobuf message; a value is a str or a nested list."""
    fields = []
    while i < len(tokens):
        name = tokens[i]
        if name == "}":
            if not nested:
                raise InputError("geometry metadata: unbalanced '}' in text protobuf")
            return fields, i + 1
        i += 1
        if i < len(tokens) and tokens[i] == ":":
            i += 1
        if i >= len(tokens):
            raise InputError(f"geometry metadata: field {name} has no value")
        if tokens[i] == "{":
            sub, i = _parse(tokens, i + 1, nested=True)
            fields.append((name, sub))
        else:
            fields.append((name, tokens[i]))
            i += 1
    if nested:
        raise InputError("geometry metadata: unclosed '{' in text protobuf")
    return fields, i


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _key(number: int, wire: int) -> bytes:
    return _varint((number << 3) | wire)


def _enum(name: str, value: str) -> int:
    try:
        return _ENUMS[name][value]
    except KeyError:
        raise InputError(f"geometry metadata: {name}: unknown value {value!r}") from None


def _only(fields, allowed: dict, where: str):
    for name, _ in fields:
        if name not in allowed:
            raise InputError(f"geometry metadata: unknown field {name!r} in {where}; expected {', '.join(allowed)}")


def _encode_mesh(fields) -> bytes:
    _only(fields, {"vertex_type": 1, "primitive_type": 2, "vertex_buffer": 3, "index_buffer": 4}, "canonical_mesh")
    out = bytearray()
    for name, number in (("vertex_type", 1), ("primitive_type", 2)):
        for n, v in fields:
            if n == name:
                out += _key(number, 0) + _varint(_enum(name, v))
    for n, v in fields:  # proto2 repeated scalars are not packed: one key per value
        if n == "vertex_buffer":
            out += _key(3, 5) + struct.pack("<f", float(v))
    for n, v in fields:
        if n == "index_buffer":
            out += _key(4, 0) + _varint(int(v))
    return bytes(out)


def _encode_ref(fields) -> bytes:
    _only(fields, {"landmark_id": 1, "weight": 2}, "procrustes_landmark_basis")
    out = bytearray()
    for n, v in fields:
        if n == "landmark_id":
            out += _key(1, 0) + _varint(int(v))
    for n, v in fields:
        if n == "weight":
            out += _key(2, 5) + struct.pack("<f", float(v))
    return bytes(out)


def encode_geometry_metadata(text: str) -> bytes:
    """Binary protobuf of MediaPipe's ``GeometryPipelineMetadata`` from its text form.

    Fields are written in field-number order, repeated scalars unpacked (as
    protobuf's own serializer writes a proto2 message), so the bytes are a
    pure function of the text.
    """
    fields, _ = _parse(_tokens(text))
    _only(fields, {"canonical_mesh": 1, "procrustes_landmark_basis": 2, "input_source": 3}, "GeometryPipelineMetadata")
    out = bytearray()
    meshes = [v for n, v in fields if n == "canonical_mesh"]
    if len(meshes) != 1 or not isinstance(meshes[0], list):
        raise InputError(f"geometry metadata: expected one canonical_mesh message, got {len(meshes)}")
    mesh = _encode_mesh(meshes[0])
    out += _key(1, 2) + _varint(len(mesh)) + mesh
    for n, v in fields:
        if n == "procrustes_landmark_basis":
            ref = _encode_ref(v)
            out += _key(2, 2) + _varint(len(ref)) + ref
    for n, v in fields:
        if n == "input_source":
            out += _key(3, 0) + _varint(_enum(n, v))
    n_vertex = sum(n == "vertex_buffer" for n, _ in meshes[0])
    if n_vertex != 5 * N_MESH:
        raise InputError(
            f"geometry metadata: canonical_mesh has {n_vertex} vertex_buffer values; "
            f"expected {5 * N_MESH} (468 vertices x (x, y, z, u, v))"
        )
    return bytes(out)


# ----------------------------------------------------------------------------
# The bundle
# ----------------------------------------------------------------------------
def _stored_zip(members: list[tuple[str, bytes]]) -> bytes:
    """An uncompressed ZIP with fixed metadata; each member's data starts on a 64-byte boundary."""
    raw = io.BytesIO()
    with zipfile.ZipFile(raw, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, data in members:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_STORED
            info.create_system = 3
            info.external_attr = 0o100644 << 16
            header_end = raw.tell() + 30 + len(name.encode()) + 4  # + the padding field's own header
            pad = (-header_end) % _ALIGN
            info.extra = struct.pack("<HH", _ALIGN_EXTRA_ID, pad) + b"\0" * pad
            zf.writestr(info, data)
    return raw.getvalue()


def read_wheel_members(wheel) -> dict[str, bytes]:
    """The two models and the licence from the mediapipe 0.10.21 wheel (a path)."""
    wheel = Path(wheel)
    try:
        with zipfile.ZipFile(wheel) as zf:
            return {name: zf.read(name) for name in (DETECTOR_MEMBER, LANDMARKER_MEMBER, LICENSE_MEMBER)}
    except FileNotFoundError:
        raise InputError(f"{wheel}: no such file; expected the mediapipe {SOURCE_WHEEL_VERSION} wheel") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{wheel}: not a readable wheel ({exc})") from None
    except KeyError as exc:
        raise InputError(
            f"{wheel}: lacks {exc.args[0]}; expected the PyPI wheel of mediapipe {SOURCE_WHEEL_VERSION}"
        ) from None


def build_bundle(wheel, geometry_pbtxt) -> bytes:
    """The bytes of ``face_landmarker.task`` (see the module docstring).

    Parameters
    ----------
    wheel : path
        ``mediapipe-0.10.21-*.whl`` (``pip download mediapipe==0.10.21 --no-deps``).
    geometry_pbtxt : path
        ``geometry_pipeline_metadata_landmarks.pbtxt``.
    """
    files = read_wheel_members(wheel)
    geometry_pbtxt = Path(geometry_pbtxt)
    try:
        text = geometry_pbtxt.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{geometry_pbtxt}: cannot read the geometry metadata ({exc.strerror or exc})") from None
    members = [
        (BUNDLE_NAMES[0], files[DETECTOR_MEMBER]),
        (BUNDLE_NAMES[1], pad_landmark_model(files[LANDMARKER_MEMBER])),
        (BUNDLE_NAMES[2], encode_geometry_metadata(text)),
    ]
    return _stored_zip(members)
