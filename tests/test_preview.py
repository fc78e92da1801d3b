"""Head preview: animation files, the strip, the head's geometry and the camera, bad input."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import quaternion  # numpy-quaternion: an independent rotation implementation (test-only)
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from bayeshead._errors import InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.evaluation import preview
from bayeshead.evaluation.preview import LANDMARKS, head_geometry, render_preview, render_strip


def _take(seconds: float, rng) -> np.ndarray:
    """Smooth head motion (T, 3) in degrees at 120 Hz with random phases."""
    t = np.arange(int(round(seconds * MOTION_RATE)) + 1) / MOTION_RATE
    phase = rng.uniform(0, 2 * np.pi, 3)
    amp, freq = np.array([15.0, 35.0, 10.0]), np.array([0.5, 0.33, 0.7])
    return amp * np.sin(2 * np.pi * freq * t[:, None] + phase)


def _n_gif_frames(path) -> tuple[int, tuple[int, int], list[int]]:
    with Image.open(path) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
        return im.n_frames, im.size, delays


# ----------------------------------------------------------------------------- files


def test_gif_has_one_frame_per_frame_time_and_the_requested_size(tmp_path, rng):
    angles = _take(1.0, rng)  # 121 samples: frames at 0, 1/30, ..., 30/30 s
    out = render_preview(angles, tmp_path / "take.gif", fps=30, size_px=128, title="take 1")
    assert out == tmp_path / "take.gif"
    n, size, delays = _n_gif_frames(out)
    assert n == 31
    assert size == (128, 128)
    # whole centiseconds whose running sum follows k / fps: 31 frames of 1/30 s = 103.3 cs
    assert sum(delays) == 10 * round(31 * 100 / 30)
    assert set(delays) <= {30, 40}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.gif"]


def test_frame_count_follows_fps_and_take_length(tmp_path, rng):
    angles = _take(0.5, rng)  # 61 samples, 0.5 s
    out = render_preview(angles, tmp_path / "a.GIF", fps=12, size_px=64)
    assert _n_gif_frames(out)[0] == 7  # 0, 1/12, ..., 6/12 s


@pytest.mark.parametrize("n_samples, fps", [(1, 30), (2, 30), (361, 30), (361, 25), (500, 7.5), (240, 120)])
def test_frame_indices_sample_the_take_at_the_frame_times(n_samples, fps):
    idx = preview._frame_indices(n_samples, fps)
    t = np.arange(idx.size) / fps
    assert idx[0] == 0 and np.all(np.diff(idx) > 0) and idx[-1] <= n_samples - 1
    # the nearest 120 Hz sample is at most half a sample from the frame time
    assert np.all(np.abs(idx / MOTION_RATE - t) <= 0.5 / MOTION_RATE + 1e-12)
    # every frame time inside the take is used, and no later one
    duration = (n_samples - 1) / MOTION_RATE
    assert t[-1] <= duration + 1e-12 and (idx.size) / fps > duration


def test_strip_png_has_one_titled_panel_per_time(tmp_path, rng):
    angles = _take(2.0, rng)
    fig = render_strip(angles, tmp_path / "strip.png", n_frames=4, panel_px=96)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["strip.png"]
    with Image.open(tmp_path / "strip.png") as im:
        assert im.format == "PNG" and im.size == (4 * 96, round(96 * 1.2))
    assert len(fig.axes) == 4
    idx = np.rint(np.linspace(0, angles.shape[0] - 1, 4)).astype(int)
    for ax, i in zip(fig.axes, idx):
        title = ax.get_title()
        assert f"t = {i / MOTION_RATE:.2f} s" in title
        assert f"yaw {angles[i, 1]:+.1f}" in title and f"pitch {angles[i, 0]:+.1f}" in title


def test_strip_without_path_writes_nothing(tmp_path, monkeypatch, rng):
    monkeypatch.chdir(tmp_path)
    fig = render_strip(_take(0.5, rng), n_frames=2, panel_px=64)
    assert len(fig.axes) == 2 and not any(tmp_path.iterdir())


def test_existing_file_is_replaced_with_force(tmp_path, rng):
    out = tmp_path / "take.gif"
    out.write_bytes(b"old")
    render_preview(_take(0.1, rng), out, size_px=64)
    assert _n_gif_frames(out)[0] == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.gif"]


def test_interrupted_render_leaves_no_file(tmp_path, monkeypatch, rng):
    calls = []

    def failing_label(t, a):
        calls.append(t)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return "frame"

    monkeypatch.setattr(preview, "_pose_label", failing_label)
    with pytest.raises(KeyboardInterrupt):
        render_preview(_take(0.5, rng), tmp_path / "take.gif", size_px=64)
    assert len(calls) == 3  # the failure really happened mid-render
    assert not any(tmp_path.iterdir())


def test_import_and_render_leave_pyplot_and_the_backend_alone(tmp_path):
    code = (
        "import sys, numpy as np, matplotlib\n"
        # raw dict access: matplotlib.get_backend() would itself import pyplot to resolve "auto"
        "before = dict.__getitem__(matplotlib.rcParams, 'backend')\n"
        "from bayeshead.evaluation.preview import render_preview\n"
        f"render_preview(np.zeros((5, 3)), {str(tmp_path / 'x.gif')!r}, size_px=64)\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
        "assert dict.__getitem__(matplotlib.rcParams, 'backend') == before\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


# ----------------------------------------------------------------------------- geometry


def _quat_xyz(p, y, r):
    """q = qx(p) qy(y) qz(r) built from axis rotations with numpy-quaternion (not our code)."""
    qx = quaternion.from_rotation_vector([np.radians(p), 0, 0])
    qy = quaternion.from_rotation_vector([0, np.radians(y), 0])
    qz = quaternion.from_rotation_vector([0, 0, np.radians(r)])
    return qx * qy * qz


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-180, 180, allow_nan=False)] * 3))
def test_landmarks_are_rotated_by_the_package_convention(angles):
    got = head_geometry(np.array(angles))
    q = _quat_xyz(*angles)
    for name, v in LANDMARKS.items():
        np.testing.assert_allclose(got[name], quaternion.rotate_vectors(q, np.asarray(v)), atol=1e-12)
    # rigid: the nose stays a unit-direction offset along R e_z
    nose = got["nose_tip"] - got["nose_base"]
    np.testing.assert_allclose(nose / np.linalg.norm(nose), quaternion.rotate_vectors(q, [0.0, 0.0, 1.0]), atol=1e-12)


@pytest.mark.parametrize(
    "angles, nose_dir, ear_axis",
    [
        # hand-derived from R = Rx(pitch) Ry(yaw) Rz(roll) applied to e_z (nose) and e_x (left ear)
        ((0, 30, 0), (np.sin(np.radians(30)), 0, np.cos(np.radians(30))), (np.cos(np.radians(30)), 0, -np.sin(np.radians(30)))),
        ((20, 0, 0), (0, -np.sin(np.radians(20)), np.cos(np.radians(20))), (1, 0, 0)),
        ((0, 0, 25), (0, 0, 1), (np.cos(np.radians(25)), np.sin(np.radians(25)), 0)),
    ],
)
def test_single_axis_poses_move_nose_and_ears_as_derived_by_hand(angles, nose_dir, ear_axis):
    g = head_geometry(angles)
    nose = g["nose_tip"] - g["nose_base"]
    ears = g["ear_left"] - g["ear_right"]
    np.testing.assert_allclose(nose / np.linalg.norm(nose), nose_dir, atol=1e-12)
    np.testing.assert_allclose(ears / np.linalg.norm(ears), ear_axis, atol=1e-12)


def test_head_geometry_keeps_leading_shape():
    g = head_geometry(np.zeros((4, 2, 3)))
    assert all(v.shape == (4, 2, 3) for v in g.values())
    np.testing.assert_allclose(g["crown"][1, 1], LANDMARKS["crown"])


def test_drawn_mesh_is_posed_like_the_landmarks(rng):
    angles = rng.uniform(-90, 90, size=(5, 3))
    faces, rgba = preview._posed(angles)
    assert faces.shape[:2] == rgba.shape[:2] and faces.shape[2:] == (4, 3)
    geo = head_geometry(angles)
    for k in range(len(angles)):
        verts = faces[k].reshape(-1, 3)
        # the nose cone's apex is a mesh vertex and must sit exactly on the landmark
        gap = np.min(np.linalg.norm(verts - preview._to_plot(geo["nose_tip"][k]), axis=1))
        assert gap < 1e-12


def _screen_xy(ax, world):
    """Display pixel position of world points (..., 3) in a drawn 3-D axes."""
    from mpl_toolkits.mplot3d import proj3d

    p = preview._to_plot(np.atleast_2d(world))
    x, y, _ = proj3d.proj_transform(p[:, 0], p[:, 1], p[:, 2], ax.get_proj())
    return ax.transData.transform(np.column_stack([x, y]))


def test_camera_shows_the_face_upright_and_not_mirrored():
    poses = np.array([[0, 0, 0], [0, 30, 0], [20, 0, 0], [0, 0, 20]], dtype=float)
    fig = render_strip(poses, n_frames=4, panel_px=96)
    fig.canvas.draw()
    geo = head_geometry(poses)
    screen = {k: np.array([_screen_xy(ax, geo[k][j])[0] for j, ax in enumerate(fig.axes)]) for k in geo}
    rest = {k: v[0] - _screen_xy(fig.axes[0], np.zeros(3))[0] for k, v in screen.items()}
    # world y up: the crown is above the neck pivot; the head's left (+x) is the viewer's right
    assert rest["crown"][1] > 0
    assert rest["eye_left"][0] > rest["eye_right"][0]
    # the face is toward the camera: the nose tip projects between the eyes and below them
    assert rest["eye_right"][0] < rest["nose_tip"][0] < rest["eye_left"][0]
    assert rest["nose_tip"][1] < min(rest["eye_left"][1], rest["eye_right"][1])
    # each panel has its own axes; compare positions relative to each panel's pivot
    rel = {k: v - np.array([_screen_xy(ax, np.zeros(3))[0] for ax in fig.axes]) for k, v in screen.items()}
    assert rel["nose_tip"][1, 0] > rel["nose_tip"][0, 0] + 2  # positive yaw: nose to the right
    assert rel["nose_tip"][2, 1] < rel["nose_tip"][0, 1] - 2  # positive pitch: nose down
    assert rel["ear_left"][3, 1] > rel["ear_left"][0, 1] + 2  # positive roll: the left ear rises


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "angles",
    [np.zeros((10, 2)), np.zeros(3), np.zeros((0, 3)), np.zeros((2, 3, 3)), [["a", "b", "c"]],
     np.array([[0.0, 0.0, 0.0], [0.0, np.nan, 0.0]]), np.array([[0.0, np.inf, 0.0]])],
)
def test_bad_angles_raise_before_writing(tmp_path, angles):
    with pytest.raises(InputError, match="angles"):
        render_preview(angles, tmp_path / "x.gif")
    with pytest.raises(InputError, match="angles"):
        render_strip(angles, tmp_path / "x.png")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("angles", [np.zeros((4, 2)), [0.0, np.nan, 0.0], [["a", "b", "c"]]])
def test_head_geometry_rejects_bad_angles(angles):
    with pytest.raises(InputError, match="angles"):
        head_geometry(angles)


@pytest.mark.parametrize(
    "name, kwargs, match",
    [
        ("x.avi", {}, "suffix"),
        ("x.png", {}, "suffix"),
        ("x", {}, "suffix"),
        ("x.gif", {"fps": 0}, "fps"),
        ("x.gif", {"fps": -5}, "fps"),
        ("x.gif", {"fps": 121}, "fps"),
        ("x.gif", {"fps": 60}, "GIF"),
        ("x.gif", {"fps": True}, "fps"),
        ("x.gif", {"size_px": 10}, "size_px"),
        ("x.gif", {"size_px": 100.5}, "size_px"),
        ("file.txt/x.gif", {}, "is a file, not a folder"),
    ],
)
def test_bad_options_raise_and_leave_no_file(tmp_path, rng, name, kwargs, match):
    if name.startswith("file.txt/"):
        (tmp_path / "file.txt").write_text("x")
    before = sorted(tmp_path.iterdir())
    with pytest.raises(InputError, match=match):
        render_preview(_take(0.1, rng), tmp_path / name, **kwargs)
    assert sorted(tmp_path.iterdir()) == before


def test_existing_file_without_force_is_kept(tmp_path, rng):
    out = tmp_path / "take.gif"
    out.write_bytes(b"old")
    with pytest.raises(InputError, match="exists"):
        render_preview(_take(0.1, rng), out, force=False)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.gif"]


def test_mp4_without_ffmpeg_says_to_use_gif(tmp_path, monkeypatch, rng):
    from matplotlib import animation

    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    with pytest.raises(InputError, match=r"ffmpeg.*\.gif"):
        render_preview(_take(0.1, rng), tmp_path / "take.mp4")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("n_frames", [0, 200, 2.0, True])
def test_strip_rejects_bad_frame_counts(tmp_path, rng, n_frames):
    with pytest.raises(InputError, match="n_frames"):
        render_strip(_take(1.0, rng), tmp_path / "s.png", n_frames=n_frames)
    assert not any(tmp_path.iterdir())
