"""Property-based fuzzing of the importers and the file readers, and of the geometry.

Importers (CSV, OpenFace, BVH, markers, manifest, WAV, corpus and model
files) fed arbitrary bytes, arbitrary text or mutated valid files must either
return a valid result or raise :class:`InputError` / :class:`FileFormatError`
-- never another exception (which the CLI would show as a traceback), never a
NaN in the result, never a RuntimeWarning (errors under the pyproject filter).

Geometry: the properties tests/test_rotations.py and tests/test_squad.py do
not already check -- Euler/quaternion round trips from *arbitrary* unit
quaternions (any yaw, including gimbal lock), quaternion log/exp and slerp on
arbitrary inputs, unwrap and sign continuity.

Every test has a fixed example budget (``max_examples``) and no deadline, so
CI time is bounded; the whole file runs in ~20 s on one core.
"""
from __future__ import annotations

import io
import json
import shutil
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.io import wavfile
from scipy.spatial.transform import Rotation

from bayeshead import FileFormatError, InputError
from bayeshead.data.bvh import format_bvh, read_bvh_head
from bayeshead.data.manifest import import_corpus, read_manifest
from bayeshead.data.motion_io import read_motion, read_openface_csv, read_plain_csv
from bayeshead.data.resample import resample_rotations
from bayeshead.features.audio import load_audio
from bayeshead.features.markers import read_marker_csv
from bayeshead.geometry import euler_to_quat, quat_to_euler, sign_continuous, unwrap_degrees
from bayeshead.synthesis.quaternion import quat_angle, quat_exp, quat_log, slerp

EXPECTED = (InputError, FileFormatError)
# fuzzed input is often suspicious (radians? clipped?): those warnings are the point, not noise
pytestmark = pytest.mark.filterwarnings("ignore::bayeshead.BayesheadWarning")
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def work():
    """One scratch folder for all examples (hypothesis forbids function-scoped fixtures)."""
    d = Path(tempfile.mkdtemp(prefix="bayeshead-fuzz-"))
    yield d
    shutil.rmtree(d, ignore_errors=True)


def _write(folder: Path, name: str, content) -> Path:
    p = folder / name
    if isinstance(content, str):
        p.write_text(content, encoding="utf-8")
    else:
        p.write_bytes(content)
    return p


def _valid_motion(times, angles) -> None:
    assert times.ndim == 1 and angles.shape == (times.size, 3)
    assert np.all(np.isfinite(times)) and np.all(np.isfinite(angles))


def _motion_or_error(path: Path, **kw) -> None:
    """Read and resample like the importer; anything but a valid track or our errors fails."""
    try:
        t, a = read_motion(path, **kw)
        _valid_motion(t, a)
        out = resample_rotations(t, a, where=str(path))
    except EXPECTED:
        return
    assert out.ndim == 2 and out.shape[1] == 3 and out.shape[0] >= 2
    assert np.all(np.isfinite(out))


# ----------------------------------------------------------------------------
# strategies
# ----------------------------------------------------------------------------
cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "1e309", "0x10", "1,5", '"2"', "NaN", "--1", "1e-320"]),
    st.text(alphabet=string.printable, max_size=6),
)
csv_text = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=300)


@st.composite
def table(draw, columns, extra=("x", "time", "pose_Rx", "success", "")):
    """CSV text: a header drawn around ``columns`` (maybe shuffled, maybe missing/extra) and rows of cells."""
    header = list(columns)
    if draw(st.booleans()):
        header = draw(st.permutations(header))
    if draw(st.integers(0, 4)) == 0 and header:
        header.pop(draw(st.integers(0, len(header) - 1)))
    if draw(st.integers(0, 4)) == 0:
        header.append(draw(st.sampled_from(extra)))
    n_rows = draw(st.integers(0, 12))
    monotone = draw(st.booleans())
    rows = []
    for i in range(n_rows):
        width = len(header) + (draw(st.integers(-1, 1)) if draw(st.integers(0, 5)) == 0 else 0)
        row = [draw(cells) for _ in range(max(width, 0))]
        if monotone and row and header and header[0] in ("time", "timestamp"):
            row[0] = repr(i / 30)
        rows.append(",".join(row))
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return sep.join([",".join(header), *rows]) + sep


# ----------------------------------------------------------------------------
# motion files
# ----------------------------------------------------------------------------
@FUZZ
@given(data=st.binary(max_size=600), name=st.sampled_from(["m.csv", "m.bvh", "m.txt"]))
def test_motion_reader_on_arbitrary_bytes(work, data, name):
    _motion_or_error(_write(work, name, data))


@FUZZ
@given(text=csv_text)
def test_motion_reader_on_arbitrary_text(work, text):
    _motion_or_error(_write(work, "t.csv", text))


@FUZZ
@given(text=table(["time", "pitch", "yaw", "roll"]))
def test_plain_csv_structured(work, text):
    p = _write(work, "p.csv", text)
    try:
        t, a = read_plain_csv(p)
    except EXPECTED:
        return
    _valid_motion(t, a)
    _motion_or_error(p)


@FUZZ
@given(text=table(["frame", "timestamp", "success", "pose_Rx", "pose_Ry", "pose_Rz"]))
def test_openface_csv_structured(work, text):
    p = _write(work, "of.csv", text)
    try:
        t, a = read_openface_csv(p)
    except EXPECTED:
        return
    _valid_motion(t, a)
    _motion_or_error(p)


BVH_TOKENS = ["{", "}", "JOINT", "End", "Site", "ROOT", "OFFSET", "CHANNELS", "3", "6", "0", "-1", "99999999",
              "nan", "1e308", "Xrotation", "Zposition", "Wrotation", "MOTION", "Frames:", "Frame", "Time:", "Head", "x"]


@st.composite
def mutated_bvh(draw):
    """A valid two-joint BVH with a few tokens deleted, duplicated or replaced."""
    n = draw(st.integers(2, 5))
    rows = draw(st.lists(st.lists(st.floats(-720, 720), min_size=9, max_size=9), min_size=n, max_size=n))
    lines = [
        "HIERARCHY", "ROOT Hips", "{", "OFFSET 0 0 0", "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "JOINT Head", "{", "OFFSET 0 10 0", "CHANNELS 3 Zrotation Xrotation Yrotation", "End Site", "{", "OFFSET 0 5 0",
        "}", "}", "}", "MOTION", f"Frames: {n}", f"Frame Time: {draw(st.sampled_from(['0.0333333', '0', '-1', '1e300', 'nan']))}",
    ] + [" ".join(repr(v) for v in r) for r in rows]
    toks = [line.split() for line in lines]
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(toks) - 1))
        if not toks[i]:
            continue
        j = draw(st.integers(0, len(toks[i]) - 1))
        op = draw(st.sampled_from(["delete", "duplicate", "replace"]))
        if op == "delete":
            del toks[i][j]
        elif op == "duplicate":
            toks[i].insert(j, toks[i][j])
        else:
            toks[i][j] = draw(st.sampled_from(BVH_TOKENS))
    return "\n".join(" ".join(t) for t in toks) + "\n"


@FUZZ
@given(text=mutated_bvh(), reference=st.sampled_from(["parent", "root", "world", "Hips", "Nope"]))
def test_bvh_reader_on_mutated_files(work, text, reference):
    _motion_or_error(_write(work, "m.bvh", text), bvh_reference=reference)


@FEW
@given(angles=st.lists(st.tuples(*[st.floats(-1e4, 1e4)] * 3), min_size=2, max_size=20))
def test_bvh_written_by_us_reads_back(work, angles):
    a = np.array(angles)
    t, back = read_bvh_head(_write(work, "w.bvh", format_bvh(a)), reference="world")
    # equal as rotations (the file has 6 decimals; angles are re-derived from the rotation)
    want = Rotation.from_euler("XYZ", np.round(a, 6), degrees=True)
    got = Rotation.from_euler("XYZ", back, degrees=True)
    assert np.max((want.inv() * got).magnitude()) < 1e-6


# ----------------------------------------------------------------------------
# markers and manifests
# ----------------------------------------------------------------------------
@FUZZ
@given(text=st.one_of(csv_text, table(["time", "nose_x", "nose_y", "nose_z", "chin_x", "chin_y", "chin_z"])))
def test_marker_csv(work, text):
    try:
        track = read_marker_csv(_write(work, "mk.csv", text))
    except EXPECTED:
        return
    assert np.all(np.isfinite(track.times))
    assert track.markers.ndim == 3 and track.markers.shape[0] == track.times.size


@st.composite
def manifest_text(draw):
    header = ["utterance_id", "emotion", "audio", "motion", "speaker", "sentence"]
    rows = []
    for _ in range(draw(st.integers(0, 4))):
        rows.append([
            draw(st.sampled_from(["u0", "u1", "u0", "", " u2 ", "a,b", '"q"'])),
            draw(st.sampled_from(["neutral", "SAD", "hap", "bored", "", "Anger"])),
            draw(st.sampled_from(["", "a.wav", "/etc/hostname", "../x.wav", "motion.csv"])),
            draw(st.sampled_from(["motion.csv", "", "none.csv", "../motion.csv", "motion.csv/"])),
            draw(st.text(alphabet=string.ascii_letters, max_size=3)),
            draw(st.text(alphabet=string.printable, max_size=3)),
        ])
    text = draw(table(header)) if draw(st.booleans()) else "\n".join(",".join(r) for r in [header, *rows]) + "\n"
    return text


@FUZZ
@given(text=st.one_of(manifest_text(), csv_text))
def test_manifest_import(work, text):
    d = work / "manifest"
    d.mkdir(exist_ok=True)
    t = np.arange(0, 0.5, 1 / 50)
    (d / "motion.csv").write_text("time,pitch,yaw,roll\n" + "\n".join(f"{x},{np.sin(x)},1,2" for x in t) + "\n")
    _write(d, "manifest.csv", text)
    try:
        rows = read_manifest(d)
        assert rows and all(r["utterance_id"] for r in rows)
        corpus = import_corpus(d, prosody=False)
    except EXPECTED:
        return
    assert len(corpus) == len(rows)


# ----------------------------------------------------------------------------
# WAV, corpus and model files
# ----------------------------------------------------------------------------
def _wav_bytes(n=400, sr=8000, dtype=np.int16, channels=1) -> bytes:
    x = (np.sin(np.arange(n) / 5) * 1000).astype(dtype)
    if channels > 1:
        x = np.column_stack([x] * channels)
    buf = io.BytesIO()
    wavfile.write(buf, sr, x)
    return buf.getvalue()


@st.composite
def mutated_wav(draw):
    data = bytearray(_wav_bytes(dtype=draw(st.sampled_from([np.int16, np.uint8, np.float32, np.int32])),
                                channels=draw(st.integers(1, 3))))
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, min(len(data) - 1, 80)))  # mostly the header: the layout code
        data[i] = draw(st.integers(0, 255))
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


@FUZZ
@given(data=st.one_of(st.binary(max_size=200), st.binary(max_size=200).map(lambda b: b"RIFF" + b), mutated_wav()))
def test_wav_reader(work, data):
    try:
        audio = load_audio(_write(work, "a.wav", data))
    except EXPECTED:
        return
    assert audio.n_samples > 0 and np.all(np.isfinite(audio.samples))


@pytest.fixture(scope="module")
def corpus_bytes(work):
    from bayeshead.data.corpus import Corpus, Utterance, save_corpus

    rng = np.random.default_rng(0)
    c = Corpus([Utterance(f"u{i}", "neutral", rng.normal(size=(30, 3)), rng.normal(size=(15, 6))) for i in range(2)])
    return save_corpus(c, work / "good.nc").read_bytes()


@FEW
@given(data=st.binary(max_size=300), cut=st.floats(0, 1))
def test_corpus_reader_on_garbage_and_truncation(work, corpus_bytes, data, cut):
    from bayeshead.data.corpus import load_corpus

    for content in (data, corpus_bytes[: int(cut * len(corpus_bytes))]):
        p = _write(work, "x.nc", content)
        try:
            load_corpus(p)
        except EXPECTED:
            continue
        assert content == corpus_bytes  # only the whole file loads


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10, 10**20), st.floats(allow_nan=False), st.text(max_size=5)),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3),
    max_leaves=8,
)


@pytest.fixture(scope="module")
def model_dir(work):
    from bayeshead.models.store import write_model_dir

    d = work / "model_src"
    d.mkdir()
    write_model_dir(d, {"settings": {"k": 3}, "model": "X"}, {"a": np.arange(4.0)})
    return d


@FUZZ
@given(key=st.sampled_from(["bayeshead_file", "format_version", "model_id", "settings", None]), value=json_values)
def test_model_reader_on_edited_json(work, model_dir, key, value):
    from bayeshead.models.store import READABLE_FORMAT_VERSIONS, arrays_digest, read_model_dir

    d = work / "model_edit"
    shutil.rmtree(d, ignore_errors=True)
    shutil.copytree(model_dir, d)
    meta = json.loads((d / "model.json").read_text())
    if key is None:
        meta = value  # the whole file replaced by any JSON value
    else:
        meta[key] = value
    (d / "model.json").write_text(json.dumps(meta))
    try:
        got, arrays = read_model_dir(d)
    except EXPECTED:
        return
    # only a file that still says what it is, in a version this bayeshead reads, with its own arrays, loads
    assert got["bayeshead_file"] == "model" and type(got["format_version"]) is int
    assert got["format_version"] in READABLE_FORMAT_VERSIONS
    assert got["model_id"] == arrays_digest(arrays)


# ----------------------------------------------------------------------------
# geometry (what tests/test_rotations.py and tests/test_squad.py do not cover)
# ----------------------------------------------------------------------------
# Near gimbal lock pitch and roll come from atan2 of matrix elements of size cos(yaw) that carry
# rounding errors ~eps, so each is off by up to ~eps / cos(yaw); the closed form switches to its
# lock branch below cos(yaw) = 1e-9 (rotations._GIMBAL_EPS), so a round trip is off by at most a
# few eps / 1e-9 (~2e-7; measured worst 8.6e-8 over 4000 yaws within 1e-2 deg of 90): 4 eps / 1e-9.
GIMBAL_TOL = 4 * np.finfo(float).eps / 1e-9

unit_quats = (
    st.tuples(*[st.floats(-1, 1)] * 4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 1e-3)
    .map(lambda q: q / np.linalg.norm(q))
)


@settings(max_examples=200, deadline=None)
@given(q=unit_quats)
def test_any_unit_quaternion_survives_euler_round_trip(q):
    """quat -> Euler -> quat is the same rotation for every quaternion, gimbal lock included."""
    e = quat_to_euler(q)
    assert np.all(np.isfinite(e)) and abs(e[1]) <= 90 + 1e-9
    back = euler_to_quat(e)
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < GIMBAL_TOL
    # scipy, independently, agrees on the matrix
    np.testing.assert_allclose(
        Rotation.from_quat(q, scalar_first=True).as_matrix(), Rotation.from_euler("XYZ", e, degrees=True).as_matrix(),
        atol=2 * GIMBAL_TOL,
    )


@settings(max_examples=100, deadline=None)
@given(pitch=st.floats(-180, 180), roll=st.floats(-180, 180), dyaw=st.floats(0, 1e-3), sign=st.sampled_from([-1, 1]))
def test_near_gimbal_lock_rotations_are_exact(pitch, roll, dyaw, sign):
    a = np.array([pitch, sign * (90.0 - dyaw), roll])
    q = euler_to_quat(a)
    back = euler_to_quat(quat_to_euler(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < GIMBAL_TOL


@settings(max_examples=100, deadline=None)
@given(q=unit_quats)
def test_log_exp_round_trip_any_unit_quaternion(q):
    # excluded here, tested (xfail) below: w = -1 with a non-zero axis so small that the half
    # angle rounds to pi (or the norm underflows to 0)
    assume(not (np.any(q[1:] != 0) and np.arctan2(np.linalg.norm(q[1:]), q[0]) == np.pi))
    lg = quat_log(q)
    assert abs(lg[0]) < 1e-12 and np.linalg.norm(lg[1:]) <= np.pi + 1e-12  # |v| = atan2(|v|, w) in [0, pi]
    np.testing.assert_allclose(quat_exp(lg), q, atol=1e-12)


def test_log_of_a_full_turn_with_a_tiny_axis():
    q = np.array([-1.0, 0.0, 0.0, 1.85e-62])  # found by the fuzzer above
    np.testing.assert_allclose(quat_exp(quat_log(q)), q, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(p=unit_quats, q=unit_quats, u=st.floats(0, 1))
def test_slerp_moves_at_constant_speed_on_the_arc(p, q, u):
    q = q if np.dot(p, q) >= 0 else -q  # the short arc (slerp takes the sign it is given)
    s = slerp(p, q, u)
    theta = quat_angle(p, q)
    assert abs(np.linalg.norm(s) - 1) < 1e-12
    # angle from p grows linearly in u, and the rest is covered to q
    assert abs(quat_angle(p, s) - u * theta) < 1e-7
    assert abs(quat_angle(s, q) - (1 - u) * theta) < 1e-7


@settings(max_examples=100, deadline=None)
@given(a=st.lists(st.floats(-1e5, 1e5), min_size=1, max_size=30))
def test_unwrap_removes_only_whole_turns(a):
    x = np.array(a)
    u = unwrap_degrees(x)
    k = (u - x) / 360.0
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    assert u[0] == x[0]
    assert np.all(np.abs(np.diff(u)) <= 180 + 1e-6)


@settings(max_examples=100, deadline=None)
@given(qs=st.lists(unit_quats, min_size=1, max_size=12), flips=st.lists(st.booleans(), min_size=12, max_size=12))
def test_sign_continuity_keeps_rotations_and_short_arcs(qs, flips):
    q = np.array(qs) * np.where(flips[: len(qs)], -1.0, 1.0)[:, None]
    out = sign_continuous(q)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0)
    np.testing.assert_allclose(np.abs(np.sum(out * q, axis=-1)), 1.0, atol=1e-12)  # same rotations


def test_resample_keeps_a_rotation_sequence_sampled_at_its_own_times(work):
    """Sanity anchor for the fuzzers: a regular 120 Hz track resamples onto itself."""
    rng = np.random.default_rng(5)
    t = np.arange(50) / 120
    a = np.cumsum(rng.normal(scale=2, size=(50, 3)), axis=0)
    out = resample_rotations(t, a)
    diff = Rotation.from_euler("XYZ", out, degrees=True).inv() * Rotation.from_euler("XYZ", a, degrees=True)
    assert np.max(diff.magnitude()) < 1e-9
