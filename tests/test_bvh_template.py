"""Takes written into a user's BVH skeleton (bayeshead.synthesis.bvh_template), read back with bayeshead's BVH reader."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bayeshead._errors import InputError
from bayeshead.data.bvh import parse_bvh, read_bvh_head
from bayeshead.geometry.rotations import rotation_to_euler
from bayeshead.synthesis.bvh_template import load_bvh_template

PRINTED = 2e-5
"""Degrees: what six printed decimals per channel (5e-7 deg each) can do to the angles, with margin."""


def _template(path, frames: np.ndarray, *, frame_time: str = "0.0333333333", head_channels="Zrotation Xrotation Yrotation"):
    """A 3-joint chain Hips (6 channels) -> Neck -> Head, rotations in Z X Y order, written with odd number formats."""
    text = (
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 90 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  JOINT Neck\n  {\n    OFFSET 0 50 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "    JOINT Head\n    {\n      OFFSET 0 10 2\n"
        f"      CHANNELS {len(head_channels.split())} {head_channels}\n"
        "      End Site\n      {\n        OFFSET 0 15 0\n      }\n    }\n  }\n}\n"
        f"MOTION\nFrames: {len(frames)}\nFrame Time: {frame_time}\n"
    )
    rows = [" ".join(f"{v:.5g}" if i % 2 else repr(float(v)) for i, v in enumerate(r)) for r in frames]
    path.write_text(text + "\n".join(rows) + "\n")
    return path


def _frames(n: int, rng, *, rest=True) -> np.ndarray:
    """Template motion (n, 12): Hips position + ZXY rotation, Neck ZXY, Head ZXY; moving body, rest head pose."""
    t = np.arange(n)[:, None]
    f = np.zeros((n, 12))
    f[:, 0:3] = [1.0, 90.0, -2.0] + 0.5 * np.sin(0.3 * t)
    if rest:
        f[:, 3:6] = [4.0, -6.0, 25.0] + rng.normal(0, 2, (n, 3))  # the body turned, leaning and moving
        f[:, 6:9] = [3.0, 12.0, -5.0] + rng.normal(0, 1, (n, 3))
        f[:, 9:12] = [-8.0, 15.0, 7.0] + rng.normal(0, 1, (n, 3))
    return f


def _take(n: int) -> np.ndarray:
    t = np.arange(n) / 120
    return np.column_stack([10 * np.sin(2 * np.pi * 0.5 * t) - 3, 25 * np.sin(2 * np.pi * 0.3 * t), 6 * np.cos(2 * np.pi * 0.8 * t)])


def _at_output_frames(take: np.ndarray, n: int, frame_time: float) -> np.ndarray:
    """The take at k * frame_time by linear interpolation of the angles (slerp agrees to << PRINTED for these small steps)."""
    t = np.arange(len(take)) / 120
    return np.column_stack([np.interp(np.arange(n) * frame_time, t, take[:, i]) for i in range(3)])


def test_identity_rest_reads_back_as_the_take(tmp_path, rng):
    """An unrotated skeleton: the existing reader gives the take's angles on the joint, resampled to 30 fps."""
    tpl = load_bvh_template(_template(tmp_path / "t.bvh", _frames(1, rng, rest=False)))
    take = _take(360)  # 3 s at 120 Hz
    out = tpl.write(tmp_path / "take_0.bvh", take)
    times, angles = read_bvh_head(out)
    assert len(times) == 90  # 3 s at the template's frame time
    np.testing.assert_allclose(times[1], 1 / 30, rtol=1e-8)  # Frame Time: 0.0333333333
    np.testing.assert_allclose(angles, take[::4][:90], atol=PRINTED)  # 1/30 s = every 4th take frame
    bvh = parse_bvh(out)
    assert [j.channels for j in bvh.joints] == [j.channels for j in tpl.bvh.joints]
    np.testing.assert_array_equal(bvh.motion[:, :9], np.repeat(tpl.bvh.motion[:, :9], 90, axis=0))  # held


def test_rest_pose_world_axes_channel_order_and_other_channels(tmp_path, rng):
    """A posed, moving body: every other channel is copied, and the head's global rotation is the take about
    the world axes composed with the rest pose (frame 0), written in the Z X Y order of the file."""
    frames = _frames(40, rng)
    path = _template(tmp_path / "t.bvh", frames)
    tpl = load_bvh_template(path)
    assert tpl.sequence == "ZXY" and tpl.rotation_columns == (9, 10, 11)
    take = _take(600)  # 5 s: 150 output frames, the 40 template frames looped
    out = parse_bvh(tpl.write(tmp_path / "o.bvh", take))
    assert out.motion.shape == (150, 12) and out.frame_time == tpl.bvh.frame_time
    src = parse_bvh(path)
    loop = np.arange(150) % 40
    np.testing.assert_array_equal(out.motion[:, :9], src.motion[loop, :9])
    assert "Frame Time: 0.0333333333" in (tmp_path / "o.bvh").read_text()
    # rest pose from the template's frame 0, recomputed here with scipy from the numbers in the file
    f0 = src.motion[0]
    p0 = Rotation.from_euler("ZXY", f0[3:6], degrees=True) * Rotation.from_euler("ZXY", f0[6:9], degrees=True)
    l0 = Rotation.from_euler("ZXY", f0[9:12], degrees=True)
    head = Rotation.from_euler("ZXY", out.motion[:, 9:12], degrees=True)  # the file's channel order
    delta = p0 * head * (p0 * l0).inv()  # the head's global rotation relative to rest, parent held at rest
    expected = _at_output_frames(take, 150, tpl.frame_time)
    np.testing.assert_allclose(rotation_to_euler(delta), expected, atol=PRINTED)
    # the same through bayeshead's reader: head relative to the world, with the body at its frame-0 pose
    held = parse_bvh(tpl.write(tmp_path / "h.bvh", take, others="hold"))
    np.testing.assert_array_equal(held.motion[:, :9], np.repeat(src.motion[:1, :9], 150, axis=0))
    world = held.relative_rotation("Head", reference="world")
    np.testing.assert_allclose(rotation_to_euler(world * (p0 * l0).inv()), expected, atol=PRINTED)
    # the channels really are in Z X Y order: read as X Y Z they give another rotation
    wrong = Rotation.from_euler("XYZ", out.motion[:, 9:12], degrees=True)
    assert np.max((wrong * head.inv()).magnitude()) > np.radians(5)


def test_joint_axes(tmp_path, rng):
    frames = _frames(3, rng)
    tpl = load_bvh_template(_template(tmp_path / "t.bvh", frames))
    take = _take(120)
    out = parse_bvh(tpl.write(tmp_path / "o.bvh", take, axes="joint"))
    l0 = Rotation.from_euler("ZXY", parse_bvh(tmp_path / "t.bvh").motion[0, 9:12], degrees=True)
    local = out.local_rotation(out.joint_index("Head"))
    np.testing.assert_allclose(rotation_to_euler(l0.inv() * local), take[::4][:30], atol=PRINTED)
    world = parse_bvh(tpl.write(tmp_path / "w.bvh", take))  # world axes differ for this posed body
    assert np.max(np.abs(world.motion[:, 9:12] - out.motion[:, 9:12])) > 1.0


def test_frame_counts_and_an_upsampling_template(tmp_path, rng):
    tpl = load_bvh_template(_template(tmp_path / "t.bvh", _frames(2, rng, rest=False), frame_time="0.005"))
    take = _take(50)
    assert tpl.n_frames(50) == round(50 / 120 / 0.005) == 83
    _, angles = read_bvh_head(tpl.write(tmp_path / "o.bvh", take))
    assert len(angles) == 83
    # output frame k is at 0.005 k s = take frame 0.6 k; past the take's last frame (49) it is held
    np.testing.assert_allclose(angles[[0, 5, 10, 80, 82]], take[[0, 3, 6, 48, 49]], atol=PRINTED)


def test_a_one_frame_take(tmp_path, rng):
    tpl = load_bvh_template(_template(tmp_path / "t.bvh", _frames(1, rng, rest=False)))
    out = parse_bvh(tpl.write(tmp_path / "o.bvh", np.array([[5.0, -7.0, 2.0]])))
    assert out.motion.shape[0] == 1
    np.testing.assert_allclose(rotation_to_euler(out.local_rotation(2)), [[5.0, -7.0, 2.0]], atol=PRINTED)


@pytest.mark.parametrize(
    "make, joint, message",
    [
        (lambda p, f: _template(p, f), "Jaw", r"t\.bvh: no joint named 'Jaw'; joints are Hips, Neck, Head"),
        (lambda p, f: _template(p, f[:, :9], head_channels=""), "Head", r"t\.bvh: joint 'Head' needs the rotation channels .* has none"),
        (lambda p, f: _template(p, f[:, :11], head_channels="Zrotation Xrotation"), "Head", r"needs the rotation channels .* has Zrotation Xrotation"),
        (lambda p, f: _template(p, f[:, :0][:0]), "Head", r"t\.bvh: (the template has no motion frame|.*frame)"),
        (lambda p, f: (p.write_bytes(b"\xff\xfe not text"), p)[1], "Head", r"t\.bvh: not a text BVH file"),
        (lambda p, f: p.parent / "missing.bvh", "Head", r"missing\.bvh: no such BVH file"),
    ],
)
def test_errors_are_one_line_naming_the_file(tmp_path, rng, make, joint, message):
    path = make(tmp_path / "t.bvh", _frames(2, rng))
    with pytest.raises(InputError, match=message) as info:
        load_bvh_template(path, joint=joint)
    assert "\n" not in str(info.value)


def test_bad_takes_and_options(tmp_path, rng):
    tpl = load_bvh_template(_template(tmp_path / "t.bvh", _frames(2, rng)))
    for bad in (np.zeros((0, 3)), np.zeros((5, 2)), np.full((3, 3), np.inf)):
        with pytest.raises(InputError, match="angles"):
            tpl.format(bad)
    with pytest.raises(InputError, match="axes"):
        tpl.format(np.zeros((3, 3)), axes="camera")
    with pytest.raises(InputError, match="others"):
        tpl.format(np.zeros((3, 3)), others="mirror")


@pytest.mark.shared_data
def test_real_bandai_namco_skeleton(shared_data, tmp_path):
    """A real 22-joint capture (bone-aligned joint frames, 6 channels per joint, Z X Y order, 30 fps)."""
    files = sorted((shared_data / "bandai_namco_bvh").glob("*.bvh"))
    if not files:
        pytest.skip("no Bandai-Namco BVH files in the shared data")
    take = _take(360)
    for path in files[:3]:
        tpl = load_bvh_template(path)
        src = tpl.bvh
        out = parse_bvh(tpl.write(tmp_path / f"{path.stem}.bvh", take))
        n = round(3.0 / src.frame_time)
        assert out.motion.shape == (n, src.motion.shape[1]) and out.names == src.names
        cols = list(tpl.rotation_columns)
        assert tpl.sequence == "ZXY"  # the file's Zrotation Xrotation Yrotation
        others = np.setdiff1d(np.arange(src.motion.shape[1]), cols)
        np.testing.assert_array_equal(out.motion[:, others], src.motion[np.arange(n) % src.motion.shape[0]][:, others])
        p0, l0 = tpl.rest()
        head = out.local_rotation(out.joint_index("Head"))
        expected = _at_output_frames(take, n, src.frame_time)
        np.testing.assert_allclose(rotation_to_euler(p0 * head * (p0 * l0).inv()), expected, atol=PRINTED)
        # world axes: a pure nod of the take lowers where the head's rest "forward" (+Z in the world) points
        nod = parse_bvh(tpl.write(tmp_path / "nod.bvh", np.tile([20.0, 0.0, 0.0], (12, 1)), others="hold"))
        g = nod.relative_rotation("Head", reference="world")[0] * (p0 * l0).inv()
        assert g.apply([0.0, 0.0, 1.0])[1] < -0.3


# ----------------------------------------------------------------------------- synth --bvh-template
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """(model folder, corpus file, utterance id): a tiny model, quick to fit (the time is torch's import)."""
    from bayeshead.data.corpus import save_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    d = tmp_path_factory.mktemp("tpl")
    corpus = generate_corpus(n_sentences=2, rng=1)
    save_corpus(corpus, d / "c.nc")
    HeadMotionSynthesizer(4, n_states=1, n_mixtures=1, covariance_type="diag", max_iter=5, method="paper", rng=0).fit(corpus).save(d / "m")
    return d / "m", d / "c.nc", next(iter(corpus)).utterance_id


def _synth_args(small, out, *options):
    model_dir, corpus, uid = small
    return ["synth", str(model_dir), "--corpus", str(corpus), "--utterance", uid, "--no-plot", "--takes", "2",
            "-o", str(out), *options]


def test_synth_writes_takes_into_the_template(small, tmp_path, rng):
    from bayeshead.cli import main
    from bayeshead.data.motion_io import read_plain_csv

    path = _template(tmp_path / "skel.bvh", _frames(1, rng, rest=False))
    out = tmp_path / "o"
    assert main(_synth_args(small, out, "--bvh-template", str(path), "--format", "csv,bvh")) == 0
    for i in range(2):
        take = read_plain_csv(out / f"take_{i}.csv")[1]
        bvh = parse_bvh(out / f"take_{i}.bvh")
        assert bvh.names == ["Hips", "Neck", "Head"] and bvh.motion.shape[0] == round(len(take) / 4)
        _, angles = read_bvh_head(out / f"take_{i}.bvh")
        # the CSV's six decimals, resampled from 120 Hz to 30 fps
        np.testing.assert_allclose(angles, _at_output_frames(take, len(angles), bvh.frame_time), atol=1e-4)
    # the same through the neck of the skeleton
    assert main(_synth_args(small, tmp_path / "n", "--bvh-template", str(path), "--joint", "Neck")) == 0
    neck = parse_bvh(tmp_path / "n" / "take_0.bvh")
    np.testing.assert_array_equal(neck.motion[:, 9:], 0.0)  # the head keeps the template's (zero) rotation
    assert np.ptp(neck.motion[:, 6:9]) > 0.1


@pytest.mark.parametrize(
    "options, message",
    [
        (["--bvh-template", "{dir}/missing.bvh"], "missing.bvh: no such BVH file"),
        (["--bvh-template", "{tpl}", "--joint", "Jaw"], "skel.bvh: no joint named 'Jaw'"),
        (["--bvh-template", "{tpl}", "--format", "glb"], "--bvh-template writes take_<i>.bvh, but --format glb has no bvh"),
        (["--joint", "Neck"], "--joint needs --bvh-template"),
        (["--bvh-axes", "joint"], "--bvh-axes needs --bvh-template"),
    ],
)
def test_synth_template_errors_before_any_work(small, tmp_path, rng, capsys, options, message):
    from bayeshead.cli import main

    tpl = _template(tmp_path / "skel.bvh", _frames(1, rng))
    options = [o.format(dir=tmp_path, tpl=tpl) for o in options]
    assert main(_synth_args(small, tmp_path / "o", *options)) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()
