"""Motion importers (CSV, OpenFace, BVH), resampling, manifest import and export."""
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bayeshead import BayesheadWarning, InputError
from bayeshead.data.bvh import format_bvh, parse_bvh, read_bvh_head
from bayeshead.data.export import export_corpus
from bayeshead.data.manifest import import_corpus
from bayeshead.data.motion_io import read_motion, read_openface_csv, read_plain_csv
from bayeshead.data.resample import resample_rotations
from bayeshead.geometry import euler_to_rotation, rotation_to_euler


def _constant_spin(times, axis=(0.3, 0.9, 0.2), rate_deg=25.0, start=(5.0, -3.0, 2.0)):
    """A rotation track with constant angular velocity: slerp between any two samples is exact."""
    axis = np.asarray(axis) / np.linalg.norm(axis)
    r0 = euler_to_rotation(np.array(start))[0]
    return Rotation.from_rotvec(np.outer(np.radians(rate_deg) * times, axis)) * r0


def _write_csv(path, times, angles, header="time,pitch,yaw,roll"):
    rows = [header] + [",".join(repr(float(v)) for v in (t, *a)) for t, a in zip(times, angles)]
    path.write_text("\n".join(rows) + "\n")


def test_resample_irregular_times_is_exact_for_constant_spin(rng):
    t = np.sort(rng.uniform(0, 2.0, size=90))
    t[0] = 0.0
    t = np.unique(t)
    angles = rotation_to_euler(_constant_spin(t))
    out = resample_rotations(t, angles, rate=120)
    grid = np.arange(out.shape[0]) / 120
    assert out.shape[0] == int(np.floor(t[-1] * 120)) + 1
    np.testing.assert_allclose(out, rotation_to_euler(_constant_spin(grid)), atol=1e-9)


def test_resample_handles_360_wraps():
    t = np.arange(10) / 30
    angles = np.zeros((10, 3))
    angles[:, 0] = [170, 175, 179, -178, -175, -170, -165, -160, -155, -150]
    out = resample_rotations(t, angles)
    assert np.all(np.abs(np.diff(out[:, 0])) < 10.0)  # no 360-degree jump
    assert out[-1, 0] == pytest.approx(210.0)


def test_plain_csv_round_trip(tmp_path, rng):
    t = np.cumsum(rng.uniform(0.005, 0.02, size=50))
    a = rng.normal(size=(50, 3))
    _write_csv(tmp_path / "m.csv", t, a)
    t2, a2 = read_plain_csv(tmp_path / "m.csv")
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(a2, a)


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,pitch,yaw\n0,1,2\n", "missing column"),
        ("time,pitch,yaw,roll,extra\n0,1,2,3,4\n", "unexpected column"),
        ("time,pitch,yaw,roll\n0,1,2,nan\n0.1,1,2,3\n", "row 1, column roll"),
        ("time,pitch,yaw,roll\n0,1,2,3\n0.1,1,inf,3\n", "row 2, column yaw"),
        ("time,pitch,yaw,roll\n0,1,2,3\n0.1,x,2,3\n", "'x' is not a number"),
        ("time,pitch,yaw,roll\n0,1,2,3\n0,1,2,3\n", "duplicated"),
        ("time,pitch,yaw,roll\n0,1,2,3\n0.2,1,2,3\n0.1,1,2,3\n", "decreasing"),
        ("time,pitch,yaw,roll\n0,1,2,3\n", "at least 2 frames"),
        ("", "empty"),
        ("a,b\n1,2\n", "unknown motion format"),
    ],
)
def test_bad_motion_csv(tmp_path, text, match):
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        t, a = read_motion(p)
        resample_rotations(t, a, where=str(p))
    assert "m.csv" in str(info.value)


def test_non_utf8_motion_csv(tmp_path):
    p = tmp_path / "m.csv"
    p.write_bytes(b"time,pitch,yaw,roll\n0,1,2,\xff\n")
    with pytest.raises(InputError, match="UTF-8"):
        read_motion(p)


def test_openface_mapping(tmp_path):
    # A pure rotation about the camera's y axis (down) by +b is a yaw of -b in bayeshead.
    lines = ["frame, timestamp, confidence, success, pose_Tx, pose_Rx, pose_Ry, pose_Rz"]
    for i in range(5):
        lines.append(f"{i + 1}, {i / 30:.6f}, 0.98, {0 if i == 2 else 1}, 1.0, 0.1, {0.2 + 0.01 * i}, -0.05")
    (tmp_path / "of.csv").write_text("\n".join(lines) + "\n")
    t, a = read_openface_csv(tmp_path / "of.csv")
    assert t.size == 4  # the failed frame is dropped
    np.testing.assert_allclose(a[0], np.degrees([0.1, -0.2, 0.05]))
    # as rotations: C R_openface C with C = diag(1, -1, -1)
    c = np.diag([1.0, -1.0, -1.0])
    r_of = Rotation.from_euler("XYZ", [0.1, 0.2, -0.05]).as_matrix()
    np.testing.assert_allclose(euler_to_rotation(a[0]).as_matrix()[0], c @ r_of @ c, atol=1e-12)


def _bvh_with_order(path, rotations, order="ZXY", rate=30.0):
    """A two-joint BVH (Hips -> Head) with the Head's local rotations in ``order``."""
    eul = rotations.as_euler(order, degrees=True)
    chans = " ".join(f"{ax}rotation" for ax in order)
    text = (
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        f" JOINT Head\n {{\n  OFFSET 0 10 0\n  CHANNELS 3 {chans}\n  End Site\n  {{\n   OFFSET 0 5 0\n  }}\n }}\n}}\n"
        f"MOTION\nFrames: {len(rotations)}\nFrame Time: {1 / rate}\n"
    )
    rows = [" ".join(["0", "0", "0", "90", "0", "0"] + [repr(float(v)) for v in e]) for e in eul]
    path.write_text(text + "\n".join(rows) + "\n")


def test_bvh_channel_order_is_respected(tmp_path, rng):
    rots = Rotation.from_rotvec(rng.normal(scale=0.3, size=(12, 3)))
    _bvh_with_order(tmp_path / "h.bvh", rots, order="ZXY")
    t, a = read_bvh_head(tmp_path / "h.bvh")
    np.testing.assert_allclose(t, np.arange(12) / 30.0)
    back = euler_to_rotation(a)
    assert np.max((back.inv() * rots).magnitude()) < 1e-9
    # relative to the world, the root's 90-degree roll is included
    t, a = read_bvh_head(tmp_path / "h.bvh", reference="world")
    want = Rotation.from_euler("Z", 90, degrees=True) * rots
    assert np.max((euler_to_rotation(a).inv() * want).magnitude()) < 1e-9


def test_bvh_write_read_round_trip(tmp_path, rng):
    a = np.cumsum(rng.normal(scale=0.5, size=(40, 3)), axis=0)
    (tmp_path / "w.bvh").write_text(format_bvh(a))
    t, back = read_bvh_head(tmp_path / "w.bvh", joint="Head", reference="world")
    np.testing.assert_allclose(back, a, atol=1e-5)  # 6 decimals in the file
    np.testing.assert_allclose(np.diff(t), 1 / 120, rtol=1e-6)


@pytest.mark.parametrize(
    "text, match",
    [
        ("time,pitch,yaw,roll\n0,1,2,3\n", "not a BVH"),
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n", "unknown channel"),
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n", "not a BVH"),
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n", "expected a number for OFFSET"),
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n", "header says 2 frames"),
        ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n2 3\n", "frame 2 has 2 values"),
    ],
)
def test_bad_bvh(tmp_path, text, match):
    p = tmp_path / "b.bvh"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_bvh_head(p, joint="Hips")
    assert "b.bvh" in str(info.value)


def test_bvh_without_named_joint(tmp_path, rng):
    _bvh_with_order(tmp_path / "h.bvh", Rotation.identity(3))
    with pytest.raises(InputError, match="no joint named 'Neck'.*Hips, Head"):
        read_bvh_head(tmp_path / "h.bvh", joint="Neck")


@pytest.mark.shared_data
def test_real_bandai_bvh(shared_data):
    files = sorted((shared_data / "bandai_namco_bvh").glob("*.bvh"))
    assert len(files) == 13
    for f in files:
        bvh = parse_bvh(f)
        assert {"Neck", "Head"} <= set(bvh.names)
        assert bvh.frame_time == pytest.approx(1 / 30, rel=1e-4)
        t, a = read_bvh_head(f)
        # independent reading of the Head's local channels (Z X Y, intrinsic)
        j = bvh.joints[bvh.joint_index("Head")]
        cols = [j.channel_start + j.channels.index(c) for c in ("Zrotation", "Xrotation", "Yrotation")]
        want = Rotation.from_euler("ZXY", bvh.motion[:, cols], degrees=True)
        assert np.max((euler_to_rotation(a).inv() * want).magnitude()) < 1e-9
        assert np.all(np.abs(a) < 60)  # a head on its neck
        assert np.all(np.abs(np.diff(a, axis=0)) < 30)  # unwrapped, no jumps


def _manifest_folder(tmp_path, rng, rows=None):
    d = tmp_path / "data"
    (d / "motion").mkdir(parents=True)
    t = np.arange(0, 1.5, 1 / 100)
    for i, emo in enumerate(["neutral", "SAD", "hap", "angry"]):
        _write_csv(d / "motion" / f"u{i}.csv", t, rotation_to_euler(_constant_spin(t, rate_deg=5 + i)))
    lines = rows or [
        "utterance_id,emotion,audio,motion,speaker,sentence",
        "u0,neutral,,motion/u0.csv,spk,s0",
        "u1,SAD,,motion/u1.csv,spk,s0",
        "u2,hap,,motion/u2.csv,spk,s1",
        "u3,angry,,motion/u3.csv,spk,s1",
    ]
    (d / "manifest.csv").write_text("\n".join(lines) + "\n")
    return d


def test_import_and_export_round_trip(tmp_path, rng):
    d = _manifest_folder(tmp_path, rng)
    c = import_corpus(d)
    assert [u.emotion for u in c] == ["neutral", "sadness", "happiness", "anger"]
    assert all(u.motion.shape == (int(np.floor(1.49 * 120 + 1e-9)) + 1, 3) for u in c)
    out = export_corpus(c, tmp_path / "exp")
    again = import_corpus(out)
    assert again.ids == c.ids
    for a, b in zip(c, again):
        np.testing.assert_allclose(a.motion, b.motion, atol=1e-9)
        assert (a.emotion, a.speaker, a.sentence) == (b.emotion, b.speaker, b.sentence)
    with pytest.raises(InputError, match="not empty"):
        export_corpus(c, out)


@pytest.mark.parametrize(
    "rows, match",
    [
        (["utterance_id,emotion,motion", "u0,neutral,motion/u0.csv"], "missing column.*audio"),
        (["utterance_id,emotion,audio,motion,mood", "u0,neutral,,motion/u0.csv,x"], "unknown column.*mood"),
        (["utterance_id,emotion,audio,motion", "u0,neutral,,motion/u0.csv", "u0,sad,,motion/u1.csv"], "row 2.*already used in row 1"),
        (["utterance_id,emotion,audio,motion", "u0,bored,,motion/u0.csv"], "row 1, column emotion: unknown emotion 'bored'"),
        (["utterance_id,emotion,audio,motion", "u0,neutral,,motion/none.csv"], "row 1, column motion: no such file"),
        (["utterance_id,emotion,audio,motion", "u0,neutral,nope.wav,motion/u0.csv"], "row 1, column audio: no such file"),
        (["utterance_id,emotion,audio,motion", "u0,neutral,"], "row 1 has 3 fields"),
        (["utterance_id,emotion,audio,motion"], "no rows"),
    ],
)
def test_bad_manifests(tmp_path, rng, rows, match):
    d = _manifest_folder(tmp_path, rng, rows=rows)
    with pytest.raises(InputError, match=match) as info:
        import_corpus(d, prosody=False)
    assert "manifest.csv" in str(info.value)


def test_radians_warning(tmp_path, rng):
    d = _manifest_folder(tmp_path, rng)
    t = np.arange(0, 1, 1 / 60)
    _write_csv(d / "motion" / "u0.csv", t, 0.05 * np.sin(np.outer(t, [3, 4, 5])))
    with pytest.warns(BayesheadWarning, match="radians"):
        import_corpus(d, prosody=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _manifest_folder(tmp_path / "x", rng)
        import_corpus(tmp_path / "x" / "data", prosody=False)


def _voiced_wav(path, seconds=1.5, sr=16000, f0=140.0):
    from scipy.io import wavfile

    t = np.arange(int(seconds * sr)) / sr
    x = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in range(1, 8)) * 0.1
    wavfile.write(path, sr, (x * 32767).astype(np.int16))


def test_import_extracts_prosody(tmp_path, rng):
    d = _manifest_folder(tmp_path, rng)
    for i in range(4):
        _voiced_wav(d / f"u{i}.wav")
    lines = ["utterance_id,emotion,audio,motion"] + [f"u{i},neutral,u{i}.wav,motion/u{i}.csv" for i in range(4)]
    (d / "manifest.csv").write_text("\n".join(lines) + "\n")
    c = import_corpus(d)
    assert c.has_prosody
    for u in c:
        assert u.prosody.shape == (-(-u.motion.shape[0] // 2), 6)
        assert np.median(u.prosody[:, 0]) == pytest.approx(140.0, abs=1.0)


def test_import_rejects_duration_mismatch(tmp_path, rng):
    d = _manifest_folder(tmp_path, rng)
    _voiced_wav(d / "long.wav", seconds=4.0)
    (d / "manifest.csv").write_text("utterance_id,emotion,audio,motion\nu0,neutral,long.wav,motion/u0.csv\n")
    with pytest.raises(InputError, match="lasts 4.000 s but the head motion"):
        import_corpus(d)


def test_import_rejects_text_file_as_audio(tmp_path, rng):
    d = _manifest_folder(tmp_path, rng)
    (d / "manifest.csv").write_text(
        "utterance_id,emotion,audio,motion\nu0,neutral,motion/u1.csv,motion/u0.csv\n"
    )
    with pytest.raises(InputError, match="u1.csv"):
        import_corpus(d)


def test_import_real_speech(tmp_path, crema_d):
    """CREMA-D clips with a stand-in head-motion CSV of the same duration."""
    from bayeshead.features.audio import load_audio

    clips = sorted((crema_d / "speech").glob("1002_DFA_*_XX.wav"))
    assert len(clips) == 6
    emo = {"ANG": "anger", "HAP": "happiness", "NEU": "neutral", "SAD": "sadness"}
    lines = ["utterance_id,emotion,audio,motion,speaker,sentence"]
    for clip in clips:
        code = clip.stem.split("_")[2]
        if code not in emo:
            continue
        dur = load_audio(clip).duration
        t = np.arange(0, dur, 1 / 120)
        _write_csv(tmp_path / f"{code}.csv", t, np.zeros((t.size, 3)) + [1.0, 2.0, 3.0])
        lines.append(f"{code},{emo[code]},{clip},{code}.csv,1002,DFA")
    (tmp_path / "manifest.csv").write_text("\n".join(lines) + "\n")
    c = import_corpus(tmp_path)
    assert len(c) == 4 and c.has_prosody
    f0 = {u.emotion: np.median(u.prosody[:, 0]) for u in c}
    energy = {u.emotion: np.mean(u.prosody[:, 1]) for u in c}
    assert all(np.all(np.isfinite(u.prosody)) for u in c)
    assert f0["anger"] > f0["sadness"] and energy["anger"] > energy["sadness"]


def test_import_head_pose_from_marker_files(tmp_path, rng):
    """A manifest row with markers and no motion gets its pose by Kabsch (generator's face template)."""
    from bayeshead.features.markers import write_marker_csv
    from bayeshead.synthetic.markers import FACE_TEMPLATE, MARKER_NAMES, render_markers

    d = tmp_path / "m"
    d.mkdir()
    t = np.arange(0, 1.0, 1 / 120)
    truth = np.column_stack([5 * np.sin(3 * t), 2 * np.sin(5 * t), np.sin(7 * t)])
    truth[0] = 0.0  # the reference frame is the first frame
    mk = render_markers(truth, template=FACE_TEMPLATE, rng=1)
    mk[10, 2:] = np.nan  # an occluded frame (fewer than 3 markers): interpolated
    write_marker_csv(d / "u0.markers.csv", t, mk, MARKER_NAMES)
    (d / "manifest.csv").write_text("utterance_id,emotion,audio,motion,markers\nu0,neutral,,,u0.markers.csv\n")
    with pytest.warns(UserWarning, match="interpolated|fewer"):
        c = import_corpus(d)
    u = c["u0"]
    assert u.markers is not None and u.markers.shape == mk.shape
    err = np.abs(u.motion - truth)
    err[10] = 0.0
    assert err.max() < 1e-8
