"""Head pose from video (bayeshead.video): signs and invariances proved with transformed copies of a
real CREMA-D clip, time stamps, the jitter filter's measured effect, bad inputs and the CLI.

The transformed clips are built here with PyAV from ``tests/data/crema_d/video`` and encoded
losslessly (FFV1), so a transformed copy differs from the re-encoded original by the transformation
alone. Tolerances: MediaPipe's landmark model is not exactly equivariant to mirroring or rotation
of the picture; on this clip the per-frame scatter between a transformed and the original copy is
0.15-0.65 degrees RMS (measured when these tests were written), so 1 degree RMS is the bound the
issue asks for, with margin; an error in a sign or an axis gives several degrees (the clip's
yaw/roll range is 2-5 degrees, and the rotation is 10).
"""
from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from _video_clips import (
    CLIP,
    decode_rgb,
    mirror_frames,
    rms,
    rotate_frames,
    write_video,
)

from bayeshead._errors import BayesheadWarning, InputError

av = pytest.importorskip("av", reason="the video extra (pip install bayeshead[video]) is not installed")
pytest.importorskip("mediapipe", reason="the video extra (pip install bayeshead[video]) is not installed")

from bayeshead.geometry.rotations import euler_to_rotation, rotation_to_euler
from bayeshead.video import estimate_head_pose, iter_frames, read_audio
from bayeshead.video.smoothing import smooth_angles

TOL_DEG = 1.0


@pytest.fixture(scope="module")
def clip_frames():
    return decode_rgb(CLIP)


@pytest.fixture(scope="module")
def clips(tmp_path_factory, clip_frames):
    """The re-encoded original, a mirrored copy, a copy turned 10 degrees and a 25 fps copy."""
    d = tmp_path_factory.mktemp("clips")
    _, frames = clip_frames
    return {
        "base": write_video(d / "base.mkv", frames),
        "mirror": write_video(d / "mirror.mkv", mirror_frames(frames)),
        "rot10": write_video(d / "rot10.mkv", rotate_frames(frames, 10.0)),
        "mirror_rot10": write_video(d / "mirror_rot10.mkv", mirror_frames(rotate_frames(frames, 10.0))),
        "fps25": write_video(d / "fps25.mkv", frames, rate=25),
    }


@pytest.fixture(scope="module")
def base_camera(clips):
    return estimate_head_pose(clips["base"], reference="camera")


@pytest.fixture(scope="module")
def base_median(clips):
    return estimate_head_pose(clips["base"])


@pytest.fixture(scope="module")
def rot10_camera(clips):
    return estimate_head_pose(clips["rot10"], reference="camera")


# ----------------------------------------------------------------------------
# Signs and invariances
# ----------------------------------------------------------------------------
def test_real_clip_is_tracked_in_every_frame(base_camera):
    assert base_camera.n_frames == 61 and base_camera.n_missing == 0
    # the actor faces the camera: a few degrees, not tens (a wrong axis order or unit would be far off)
    assert np.all(np.abs(base_camera.angles) < 15)
    assert np.ptp(base_camera.angles[:, 0]) > 2  # and he nods: pitch moves by more than the noise
    # translation: the face is in front of the camera (z < 0), at a plausible distance in cm
    assert np.all(base_camera.translation[:, 2] < -20) and np.all(base_camera.translation[:, 2] > -150)


def test_mirrored_frames_negate_yaw_and_roll(clips, base_median, base_camera, rot10_camera):
    m = estimate_head_pose(clips["mirror"])
    b = base_median.angles
    assert rms(m.angles[:, 0], b[:, 0]) < TOL_DEG
    assert rms(m.angles[:, 1], -b[:, 1]) < TOL_DEG
    assert rms(m.angles[:, 2], -b[:, 2]) < TOL_DEG
    assert np.corrcoef(m.angles[:, 0], b[:, 0])[0, 1] > 0.9  # the nods (7 degrees) are the same
    # This actor's yaw and roll relative to his median pose stay within 1-2 degrees, so the RMS alone
    # would hardly see a wrong sign; the absolute angles do. Yaw: he looks 3-4 degrees to one side.
    mc = estimate_head_pose(clips["mirror"], reference="camera")
    yaw = np.median(base_camera.angles[:, 1])
    assert abs(yaw) > 2 and np.median(mc.angles[:, 1]) == pytest.approx(-yaw, abs=TOL_DEG)
    # Roll: the copy turned by 10 degrees, mirrored, has its roll of about 11 degrees negated.
    mirrored_rot = estimate_head_pose(clips["mirror_rot10"], reference="camera")
    roll = np.median(rot10_camera.angles[:, 2])
    assert roll > 9 and np.median(mirrored_rot.angles[:, 2]) == pytest.approx(-roll, abs=TOL_DEG)
    # and in the camera frame the head's position is mirrored as well (x to the image's right)
    assert rms(mc.translation[:, 0], -base_camera.translation[:, 0]) < 0.5  # cm; the face is 3.5 cm off the axis
    assert rms(mc.translation[:, 1], base_camera.translation[:, 1]) < 0.5


def test_in_plane_rotation_changes_roll_by_the_angle(clips, base_camera, base_median, rot10_camera):
    r = rot10_camera
    # the picture turned counter-clockwise by 10 degrees = the head turned by +10 degrees about the
    # camera's z axis (toward the viewer): R' = Rz(10) R
    expected = rotation_to_euler(euler_to_rotation([0.0, 0.0, 10.0]) * euler_to_rotation(base_camera.angles))
    for k in range(3):
        assert rms(r.angles[:, k], expected[:, k]) < TOL_DEG
    assert np.mean(r.angles[:, 2] - base_camera.angles[:, 2]) == pytest.approx(10.0, abs=0.5)
    # relative to the clip's own median pose the motion is unchanged: a tilted camera changes nothing
    rm = estimate_head_pose(clips["rot10"])
    for k in range(3):
        assert rms(rm.angles[:, k], base_median.angles[:, k]) < TOL_DEG


def test_retimed_copy_gives_the_same_motion_at_the_new_times(clips, base_median):
    q = estimate_head_pose(clips["fps25"])
    np.testing.assert_allclose(q.times, np.arange(61) / 25, atol=1e-9)
    # the filter's window is 0.2 s: 7 frames at 30 fps, 5 at 25, hence a little more than lossless-equal
    for k in range(3):
        assert rms(q.angles[:, k], base_median.angles[:, k]) < 0.3


def test_references(base_camera, base_median, clips):
    # median: the per-angle median of the motion relative to it is (close to) zero
    assert np.all(np.abs(np.median(base_median.angles, axis=0)) < 0.3)
    first = estimate_head_pose(clips["base"], reference="first", smooth="none")
    np.testing.assert_allclose(first.angles[0], 0.0, atol=1e-9)
    # the same motion up to a constant rotation: frame-to-frame changes agree
    for k in range(3):
        assert rms(np.diff(first.angles[:, k]), np.diff(base_median.angles[:, k])) < 0.3
    with pytest.raises(InputError, match="reference"):
        estimate_head_pose(clips["base"], reference="world")


# ----------------------------------------------------------------------------
# Time stamps
# ----------------------------------------------------------------------------
def test_flv_times_start_at_zero_and_follow_the_pts():
    times = np.array([t for t, _ in iter_frames(CLIP)])
    with av.open(str(CLIP)) as c:
        pts = np.array([float(f.pts * f.time_base) for f in c.decode(video=0)])
    assert pts[0] > 0  # the shipped clip's first pts is not 0
    np.testing.assert_allclose(times, pts - pts[0], atol=1e-12)


def test_variable_frame_rate_and_late_start(tmp_path, clip_frames):
    _, frames = clip_frames
    rng = np.random.default_rng(11)
    gaps = rng.choice([0.030, 0.045, 0.060], size=len(frames) - 1)
    t = 1.5 + np.concatenate([[0.0], np.cumsum(gaps)])
    p = write_video(tmp_path / "vfr.mkv", frames, times=t)
    got = np.array([s for s, _ in iter_frames(p)])
    np.testing.assert_allclose(got, np.round(t * 1000) / 1000 - 1.5, atol=1e-9)
    track = estimate_head_pose(p, smooth="none")
    np.testing.assert_allclose(track.times, got)
    assert track.n_missing == 0


# ----------------------------------------------------------------------------
# The jitter filter: measured
# ----------------------------------------------------------------------------
def _noisy_still(tmp_path, frame, n, rng):
    f = frame.astype(float)
    frames = [np.clip(f + rng.normal(0, 3, f.shape), 0, 255).astype(np.uint8) for _ in range(n)]
    return write_video(tmp_path / "still.mkv", frames)


def test_tracker_settles_when_a_face_is_acquired(tmp_path, clip_frames):
    # One frame repeated: MediaPipe's crop starts from the detector's box and follows the landmarks
    # over about ten frames, the pose drifting by 1.2 degrees meanwhile (measured without the
    # re-runs of bayeshead.video.pose._Landmarker). With them the pose is steady from the first frame.
    _, frames = clip_frames
    still = write_video(tmp_path / "still.mkv", [frames[30]] * 30)
    track = estimate_head_pose(still, reference="camera", smooth="none")
    assert np.all(np.ptp(track.angles, axis=0) < 0.15), np.ptp(track.angles, axis=0)


def test_jitter_on_a_still_clip_before_and_after_smoothing(tmp_path, clip_frames, rng):
    # one frame repeated, with fresh camera-like noise (sd 3 of 255) in every copy
    _, frames = clip_frames
    still = _noisy_still(tmp_path, frames[30], 60, rng)
    raw = estimate_head_pose(still, reference="camera", smooth="none")
    a, t = raw.angles, raw.times
    before = np.std(np.diff(a, axis=0), axis=0)
    after = np.std(np.diff(smooth_angles(a, t), axis=0), axis=0)
    print(f"\nstill clip frame-to-frame sd (deg, pitch yaw roll): raw {np.round(before, 4)}, smoothed {np.round(after, 4)}")
    assert np.all(before < 0.15)  # MediaPipe's own noise: a few hundredths of a degree here
    assert np.all(after < 0.75 * before)  # the filter removes a good part of it (measured: about half)


def test_filter_adds_no_lag(tmp_path, clip_frames):
    # a still face whose picture turns by 10 degrees at frame 40: the roll step is at 40/30 s
    _, frames = clip_frames
    turned = rotate_frames([frames[30]], 10.0)[0]
    video = write_video(tmp_path / "step.mkv", [frames[30]] * 40 + [turned] * 40)
    raw = estimate_head_pose(video, reference="camera", smooth="none")
    smoothed = smooth_angles(raw.angles, raw.times)

    def half_way(roll):
        lo, hi = np.median(roll[20:38]), np.median(roll[60:])
        return float(np.interp(0.5, (roll[30:50] - lo) / (hi - lo), raw.times[30:50]))

    t_raw, t_smooth = half_way(raw.angles[:, 2]), half_way(smoothed[:, 2])
    print(f"\nroll step half-way: raw {t_raw:.4f} s, smoothed {t_smooth:.4f} s (true step between 1.300 and 1.333 s)")
    assert abs(t_smooth - t_raw) < 0.5 / 30  # less than half a frame
    assert 1.29 < t_raw < 1.345  # MediaPipe itself follows the step within the frame it happens


def test_smoothing_is_centred():
    t = np.arange(200) / 30
    x = np.column_stack([np.sin(2 * np.pi * 1.0 * t), 0.5 * t**2, np.zeros_like(t)])
    y = smooth_angles(x, t)
    np.testing.assert_allclose(y[:, 1], x[:, 1], atol=1e-9)  # a quadratic passes unchanged
    lags = np.arange(-5, 6)
    xc = [np.dot(x[20:-20, 0], np.roll(y[:, 0], -k)[20:-20]) for k in lags]
    assert lags[int(np.argmax(xc))] == 0
    np.testing.assert_array_equal(smooth_angles(x, t, smooth="none"), x)
    with pytest.raises(InputError, match="smooth"):
        smooth_angles(x, t, smooth="kalman")


# ----------------------------------------------------------------------------
# Gaps, faces, memory
# ----------------------------------------------------------------------------
def test_frames_without_a_face_are_interpolated_or_kept_as_nan(tmp_path, clip_frames):
    _, frames = clip_frames
    frames = list(frames[:30])
    for i in (10, 11, 12):
        frames[i] = np.zeros_like(frames[i])
    p = write_video(tmp_path / "gaps.mkv", frames)
    with pytest.warns(BayesheadWarning, match="no face in 3 of 30 frames"):
        filled = estimate_head_pose(p, smooth="none")
    assert filled.n_missing == 3 and not filled.detected[10:13].any()
    assert np.all(np.isfinite(filled.angles))
    # interpolated between the neighbours
    lo, hi = np.minimum(filled.angles[9], filled.angles[13]), np.maximum(filled.angles[9], filled.angles[13])
    assert np.all((filled.angles[10:13] >= lo - 1e-6) & (filled.angles[10:13] <= hi + 1e-6))
    with pytest.warns(BayesheadWarning, match="left as NaN"):
        gappy = estimate_head_pose(p, keep_gaps=True, smooth="none")
    assert np.isnan(gappy.angles[10:13]).all() and np.isfinite(gappy.angles[:10]).all()
    assert ",,," in gappy.to_csv()  # empty cells, not "nan"


def test_no_face_in_any_frame(tmp_path, rng):
    black = write_video(tmp_path / "black.mkv", [np.zeros((240, 320, 3), np.uint8)] * 6)
    with pytest.raises(InputError, match=r"black\.mkv: no face found in any of its 6 frames"):
        estimate_head_pose(black)
    noise = write_video(tmp_path / "noise.mkv", [rng.integers(0, 256, (240, 320, 3), dtype=np.uint8) for _ in range(6)])
    with pytest.raises(InputError, match="noise.mkv: no face"):
        estimate_head_pose(noise)


@pytest.mark.slow  # 4 s: beyond the 60 s the video tests may take on 2 busy cores
def test_two_faces_the_largest_is_used(tmp_path, clip_frames):
    # the clip (top) above a copy of itself at 0.9 times the size (bottom); stacked, not side by side,
    # so that the detector (which sees the frame at 128 pixels) still finds both
    from PIL import Image

    _, frames = clip_frames
    big, small = [], []
    for f in frames[:20]:
        b = np.zeros((684, 480, 3), np.uint8)
        b[:360] = f
        s = np.zeros_like(b)
        s[360:684, 24:456] = np.asarray(Image.fromarray(f).resize((432, 324)))
        big.append(b)
        small.append(s)
    both = write_video(tmp_path / "two.mkv", [b + s for b, s in zip(big, small)])
    only_big = estimate_head_pose(write_video(tmp_path / "big.mkv", big), reference="camera", smooth="none")
    only_small = estimate_head_pose(write_video(tmp_path / "small.mkv", small), reference="camera", smooth="none")
    assert only_big.n_missing == 0 and only_small.n_missing == 0  # each face alone is found
    track = estimate_head_pose(both, reference="camera", max_faces=2, smooth="none")
    assert track.n_missing == 0
    # the big face is above the image centre (y up), the small one below it
    assert np.all(only_big.translation[:, 1] > 0) and np.all(only_small.translation[:, 1] < 0)
    assert rms(track.translation[:, 1], only_big.translation[:, 1]) < 0.5
    for k in range(3):
        assert rms(track.angles[:, k], only_big.angles[:, k]) < 0.5
    with pytest.raises(InputError, match="max_faces"):
        estimate_head_pose(both, max_faces=0)


@pytest.mark.slow  # 4 s: beyond the 60 s the video tests may take on 2 busy cores
def test_4k_frames_are_scaled_down_before_landmarking(tmp_path, clip_frames):
    import tracemalloc

    from PIL import Image

    _, frames = clip_frames
    big = [np.asarray(Image.fromarray(f).resize((3840, 2880))) for f in frames[:4]]
    p = write_video(tmp_path / "4k.mp4", big, codec="mpeg4")
    del big
    shapes = [rgb.shape for _, rgb in iter_frames(p)]
    assert shapes == [(960, 1280, 3)] * 4
    tracemalloc.start()
    try:
        track = estimate_head_pose(p, smooth="none")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert track.n_missing == 0
    # one RGB frame at 4K is 33 MB; at 1280 x 960, 3.7 MB: nothing holds full-size frames
    assert peak < 25e6, f"peak traced memory {peak / 1e6:.1f} MB"


# ----------------------------------------------------------------------------
# Bad inputs: one-line errors naming the file
# ----------------------------------------------------------------------------
def test_not_a_video(tmp_path):
    p = tmp_path / "notes.mp4"
    p.write_text("these are not frames\n")
    with pytest.raises(InputError, match=r"notes\.mp4: not a readable video file"):
        estimate_head_pose(p)
    with pytest.raises(InputError, match="no such video file"):
        estimate_head_pose(tmp_path / "missing.mp4")
    with pytest.raises(InputError, match="empty file"):
        (tmp_path / "empty.mkv").write_bytes(b"")
        estimate_head_pose(tmp_path / "empty.mkv")


def test_audio_only_file(tmp_path, crema_d):
    wav = crema_d / "speech" / "1002_DFA_ANG_XX.wav"
    with pytest.raises(InputError, match=r"1002_DFA_ANG_XX\.wav: has no video stream \(streams: audio\)"):
        estimate_head_pose(wav)


def test_truncated_file(tmp_path):
    data = CLIP.read_bytes()
    cut = tmp_path / "cut.flv"
    cut.write_bytes(data[: len(data) // 2])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        track = estimate_head_pose(cut)
    assert any("truncated" in str(w.message) and "cut.flv" in str(w.message) for w in caught)
    assert 20 < track.n_frames < 50
    tiny = tmp_path / "tiny.flv"
    tiny.write_bytes(data[:400])
    with pytest.raises(InputError, match="tiny.flv"):
        estimate_head_pose(tiny)


def test_bad_face_model(tmp_path):
    bad = tmp_path / "model.task"
    bad.write_bytes(b"PK\x03\x04 not a bundle")
    with pytest.raises(InputError, match=r"model\.task: not a usable face landmarker model"):
        estimate_head_pose(CLIP, face_model=bad)
    with pytest.raises(InputError, match="no such face model file"):
        estimate_head_pose(CLIP, face_model=tmp_path / "none.task")


def test_missing_extra_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "av", None)
    with pytest.raises(InputError, match=r"pip install bayeshead\[video\]"):
        list(iter_frames(CLIP))
    monkeypatch.setitem(sys.modules, "av", av)
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(InputError, match=r"pip install bayeshead\[video\]"):
        estimate_head_pose(CLIP)


def test_audio_track_is_decoded_and_aligned():
    sound = read_audio(CLIP, sample_rate=16000)
    assert sound.sample_rate == 16000 and sound.n_channels_in == 1
    with av.open(str(CLIP)) as c:
        v0 = float(c.streams.video[0].start_time * c.streams.video[0].time_base)
        a0 = float(c.streams.audio[0].start_time * c.streams.audio[0].time_base)
        n_audio = sum(f.samples for f in c.decode(audio=0))
        rate_in = c.streams.audio[0].rate
    # the audio starts before the first video frame: that part is dropped
    assert v0 > a0
    assert sound.duration == pytest.approx(n_audio / rate_in - (v0 - a0), abs=0.005)
    assert 0.01 < np.sqrt(np.mean(sound.samples**2)) < 0.5  # speech, not silence, not clipped


# ----------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------
def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "bayeshead", *map(str, args)], capture_output=True, text=True, timeout=120, check=False
    )


def test_cli_pose(tmp_path):
    # as a user runs it (a subprocess): one line on stderr, none of MediaPipe's start-up chatter
    out, fig = tmp_path / "pose.csv", tmp_path / "pose.png"
    r = run_cli("pose", CLIP, "-o", out, "--plot", fig, "--translation")
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines() == [f"wrote {out}: 61 frames, 2.00 s"]
    lines = out.read_text().splitlines()
    assert lines[0] == "time,pitch,yaw,roll,tx,ty,tz" and len(lines) == 62
    assert fig.read_bytes()[:4] == b"\x89PNG"


def test_cli_pose_options(tmp_path, capsys):
    from bayeshead.cli import main
    from bayeshead.data.motion_io import read_motion

    out = tmp_path / "c.csv"
    assert main(["pose", str(CLIP), "-o", str(out), "--confidence", "--reference", "first"]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "time,pitch,yaw,roll,confidence"
    conf = np.array([float(x.split(",")[-1]) for x in lines[1:]])
    assert np.all((conf > 0.5) & (conf <= 1))
    # the plain CSV is bayeshead's motion format
    plain = tmp_path / "plain.csv"
    assert main(["pose", str(CLIP), "-o", str(plain), "--reference", "camera", "--smooth", "none"]) == 0
    times, angles = read_motion(plain)
    assert times.shape == (61,) and angles.shape == (61, 3)


def test_cli_errors(tmp_path, capsys):
    from bayeshead.cli import main

    def error(*args):
        code = main([str(a) for a in args])
        return code, capsys.readouterr().err

    out = tmp_path / "x.csv"
    code, err = error("pose", tmp_path / "missing.mp4", "-o", out)
    assert code == 1 and err.count("\n") == 1 and "missing.mp4: no such video file" in err
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, err = error("pose", CLIP, "-o", blocker / "out.csv")
    assert code == 1 and err.count("\n") == 1 and "is a file, not a folder" in err
    out.write_text("keep")
    code, err = error("pose", CLIP, "-o", out)
    assert code == 1 and "use --force" in err and out.read_text() == "keep"
    with pytest.raises(SystemExit) as info:
        main(["pose", str(CLIP), "-o", str(tmp_path / "y.csv"), "--reference", "world"])
    assert info.value.code == 2
    capsys.readouterr()
    black = write_video(tmp_path / "black.mkv", [np.zeros((120, 160, 3), np.uint8)] * 3)
    code, err = error("pose", black, "-o", tmp_path / "z.csv", "--plot", tmp_path / "z.png")
    assert code == 1 and "black.mkv: no face found" in err and err.count("\n") == 1
    # nothing half-written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["black.mkv", "file", "x.csv"]


NO_LIBGL = """
import sys
class NoLibGL:  # what importing OpenCV raises on a server without libGL
    def find_spec(self, name, path=None, target=None):
        if name == "cv2":
            raise ImportError("libGL.so.1: cannot open shared object file: No such file or directory")
sys.meta_path.insert(0, NoLibGL())
from bayeshead.video._deps import import_face_landmarker
import_face_landmarker("bayeshead pose")
"""


def test_missing_libgl_is_explained():
    r = subprocess.run([sys.executable, "-c", NO_LIBGL], capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 1
    assert "needs the system library libGL.so.1" in r.stderr and "apt-get install libgl1" in r.stderr
