"""The shipped face model bundle (bayeshead/video/data/face_landmarker.task): reproducible, and the
padding of the landmark model to 478 points does what bayeshead/video/data/README.md says."""
from __future__ import annotations

import glob
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from bayeshead._errors import InputError
from bayeshead.video._bundle import (
    BUNDLE_NAMES,
    IRIS_STAND_INS,
    encode_geometry_metadata,
)

BUNDLE = REPO / "bayeshead" / "video" / "data" / "face_landmarker.task"
PBTXT = REPO / "tools" / "face_model" / "geometry_pipeline_metadata_landmarks.pbtxt"
WHEEL_GLOB = "mediapipe-0.10.21-*.whl"


def _cached_wheel() -> Path | None:
    """The mediapipe 0.10.21 wheel from $BAYESHEAD_MEDIAPIPE_WHEEL or ~/.cache/bayeshead/wheels (no download)."""
    env = os.environ.get("BAYESHEAD_MEDIAPIPE_WHEEL")
    places = [Path(env)] if env else []
    places.append(Path.home() / ".cache" / "bayeshead" / "wheels")
    for place in places:
        if place.is_file():
            return place
        found = sorted(glob.glob(str(place / WHEEL_GLOB)))
        if found:
            return Path(found[0])
    return None


def test_bundle_layout():
    with zipfile.ZipFile(BUNDLE) as zf:
        infos = zf.infolist()
        assert [i.filename for i in infos] == list(BUNDLE_NAMES)
        for i in infos:
            assert i.compress_type == zipfile.ZIP_STORED  # MediaPipe reads the members in place
            assert i.date_time == (1980, 1, 1, 0, 0, 0)
            data_offset = i.header_offset + 30 + len(i.filename) + len(i.extra)
            assert data_offset % 64 == 0
        # the geometry member is the shipped text form, encoded
        assert zf.read(BUNDLE_NAMES[2]) == encode_geometry_metadata(PBTXT.read_text())


def test_landmark_model_is_padded_to_478_points():
    pytest.importorskip("mediapipe", reason="the video extra is not installed")
    from mediapipe.tasks.metadata import schema_py_generated as fb

    with zipfile.ZipFile(BUNDLE) as zf:
        model = fb.ModelT.InitFromPackedBuf(zf.read(BUNDLE_NAMES[1]), 0)
    g = model.subgraphs[0]
    assert [int(s) for s in g.tensors[g.outputs[0]].shape] == [1, 1, 1, 1434]
    assert [int(s) for s in g.tensors[g.outputs[1]].shape] == [1, 1, 1, 1]  # the face flag, unchanged
    gather, concat = g.operators[-2:]
    codes = [max(model.operatorCodes[op.opcodeIndex].builtinCode, model.operatorCodes[op.opcodeIndex].deprecatedBuiltinCode) for op in (gather, concat)]
    assert codes == [fb.BuiltinOperator.GATHER, fb.BuiltinOperator.CONCATENATION]
    idx = np.frombuffer(bytes(model.buffers[g.tensors[gather.inputs[1]].buffer].data), dtype="<i4")
    np.testing.assert_array_equal(idx, [3 * k + j for k in IRIS_STAND_INS for j in range(3)])


def test_tasks_landmarker_returns_the_stand_ins(crema_d):
    """Run the bundle: 478 landmarks, the last 10 exact copies of the stand-in mesh points."""
    pytest.importorskip("mediapipe", reason="the video extra is not installed")
    pytest.importorskip("av", reason="the video extra is not installed")
    from bayeshead.video._deps import import_face_landmarker
    from bayeshead.video.decode import iter_frames

    mp, fl, BaseOptions, RunningMode = import_face_landmarker()
    options = fl.FaceLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(BUNDLE)), running_mode=RunningMode.IMAGE,
        output_facial_transformation_matrixes=True,
    )
    _, rgb = next(iter(iter_frames(crema_d / "video" / "1001_DFA_NEU_XX.flv")))
    with fl.FaceLandmarker.create_from_options(options) as task:
        result = task.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(rgb)))
    (landmarks,) = result.face_landmarks
    xyz = np.array([(p.x, p.y, p.z) for p in landmarks])
    assert xyz.shape == (478, 3)
    np.testing.assert_array_equal(xyz[468:], xyz[list(IRIS_STAND_INS)])
    assert len(result.facial_transformation_matrixes) == 1  # the canonical face geometry was read


def test_rebuild_gives_the_same_bytes(tmp_path):
    wheel = _cached_wheel()
    if wheel is None:
        pytest.skip(
            "no mediapipe 0.10.21 wheel in $BAYESHEAD_MEDIAPIPE_WHEEL or ~/.cache/bayeshead/wheels "
            "(pip download mediapipe==0.10.21 --no-deps -d ~/.cache/bayeshead/wheels)"
        )
    pytest.importorskip("mediapipe", reason="the video extra is not installed")
    from bayeshead.video._bundle import build_bundle

    assert build_bundle(wheel, PBTXT) == BUNDLE.read_bytes()


def test_geometry_text_errors():
    with pytest.raises(InputError, match="unknown field"):
        encode_geometry_metadata("canonical_mesh { vertex_type: VERTEX_PT } colour: 3")
    with pytest.raises(InputError, match="unclosed"):
        encode_geometry_metadata("canonical_mesh { vertex_type: VERTEX_PT")
    with pytest.raises(InputError, match="vertex_buffer values"):
        encode_geometry_metadata("canonical_mesh { vertex_buffer: 1.0 }")
