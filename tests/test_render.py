"""bayeshead render: MP4 of the preview head, decoded back with PyAV to check frames, timing and sync.

The clips are short (1-2 s) and small (64-96 px panels) so that the whole file runs in a few seconds.
"""
from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

av = pytest.importorskip("av", reason="the video extra (pip install bayeshead[video]) is not installed")

from scipy.io import wavfile

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.cli import main
from bayeshead.data.motion_io import format_motion_csv
from bayeshead.features.audio import Audio
from bayeshead.video import render as R
from bayeshead.video.render import render_takes, take_at_times

RATE = 120


def _step_take(seconds: float, at: float, *, axis: int = 1, degrees: float = 30.0) -> np.ndarray:
    """A still head that turns by ``degrees`` about ``axis`` at sample ``at * 120`` (exactly at ``at`` s)."""
    a = np.zeros((round(seconds * RATE), 3))
    a[round(at * RATE):, axis] = degrees
    return a


def _click(seconds: float, at: float, sr: int) -> np.ndarray:
    x = np.zeros(round(seconds * sr))
    x[round(at * sr)] = 0.9
    return x


def _write_wav(path, x, sr, *, channels: int = 1):
    data = (np.clip(x, -1, 1) * 32767).astype(np.int16)
    if channels > 1:
        data = np.repeat(data[:, None], channels, axis=1)
    wavfile.write(path, sr, data)
    return path


def _decode(path):
    """Video frames (pts as exact seconds, RGB int arrays) and the audio track (stream facts, samples, times)."""
    with av.open(str(getattr(path, "path", path))) as c:
        vs = c.streams.video[0]
        info = {"v_start": vs.start_time * vs.time_base, "width": vs.codec_context.width,
                "height": vs.codec_context.height, "codec": vs.codec_context.name, "has_audio": bool(c.streams.audio)}
        frames = [(f.pts * f.time_base, f.to_ndarray(format="rgb24").astype(np.int16)) for f in c.decode(vs)]
    audio = None
    if info["has_audio"]:
        with av.open(str(getattr(path, "path", path))) as c:
            s = c.streams.audio[0]
            info.update(a_start=s.start_time * s.time_base, a_duration=s.duration * s.time_base,
                        a_rate=s.sample_rate, a_codec=s.codec_context.name)
            chunks, first_pts = [], None
            for f in c.decode(s):
                if first_pts is None:
                    first_pts = f.pts * f.time_base
                chunks.append(f.to_ndarray().mean(axis=0))
            audio = (first_pts, np.concatenate(chunks))
    return info, frames, audio


def _changes(frames, cols=slice(None)) -> np.ndarray:
    """Mean absolute pixel change from frame k-1 to frame k (entry 0 is 0), in a column range."""
    d = [0.0] + [float(np.abs(b[:, cols] - a[:, cols]).mean()) for (_, a), (_, b) in itertools.pairwise(frames)]
    return np.array(d)


def _event_frame(frames, cols=slice(None)) -> int:
    """The frame at which the picture changes most; the change must stand far above the codec noise."""
    d = _changes(frames, cols)
    k = int(np.argmax(d))
    rest = np.delete(d, k)
    # a 30-degree turn changes several % of the pixels by ~100 levels (mean change > 1 level);
    # re-encoding a still head changes a few pixels by a level or two (measured means < 0.05)
    assert d[k] > 1.0 and d[k] > 20 * rest.max(), (k, d[k], rest.max())
    return k


# ----------------------------------------------------------------------------- sync, decoded back


@pytest.mark.parametrize("fps, wav_rate, channels", [(30, 16000, 1), (25, 10000, 2)])
def test_head_turn_and_click_line_up_when_decoded_back(tmp_path, fps, wav_rate, channels):
    """A yaw step at t = 1.0 s and a click at t = 1.0 s: decoded, the picture changes at the click's frame.

    10 kHz is not an AAC rate, so the second case also goes through FFmpeg's resampler (to 48 kHz);
    a stereo WAV is mixed down to mono.
    """
    seconds, event = 1.6, 1.0
    wav = _write_wav(tmp_path / "speech.wav", _click(seconds, event, wav_rate), wav_rate, channels=channels)
    out = render_takes(_step_take(seconds, event), tmp_path / "head.mp4", audio=wav, fps=fps, size=64)
    info, frames, (a_first, samples) = _decode(out)

    # video: ceil(duration * fps) frames, frame k at exactly k / fps, from 0
    n = math.ceil(seconds * fps)
    assert out.n_frames == len(frames) == n
    assert [t for t, _ in frames] == [Fraction(k, fps) for k in range(n)]
    assert info["v_start"] == 0 and info["codec"] == "h264"
    assert (info["width"], info["height"]) == (64, 64) == frames[0][1].shape[1::-1]

    # audio: AAC from t = 0; the stream lasts as long as the WAV (the muxer's edit list hides the
    # 1024 priming samples and trims the padding); decoding returns whole 1024-sample AAC frames
    rate = 16000 if wav_rate == 16000 else 48000
    assert info["a_codec"] == "aac" and info["a_rate"] == rate == out.audio_rate
    assert info["a_start"] == 0 and a_first == 0
    assert abs(float(info["a_duration"]) - seconds) <= 1 / rate
    assert seconds * rate <= samples.size < seconds * rate + 1024

    # the click: AAC smears it over a frame but its peak stays put; a missed priming offset would be
    # 1024 samples (21-64 ms), far outside 1 ms
    click_time = np.argmax(np.abs(samples)) / rate
    assert abs(click_time - event) < 1e-3, click_time

    # the head turns in the frame that shows t = 1.0 s, the frame of the click: exactly, since
    # 1.0 s is a frame time (1 s * fps) and the take's sample at 1.0 s is already turned
    k = _event_frame(frames)
    assert k == round(event * fps)
    assert abs(float(frames[k][0]) - click_time) < 1 / fps


def test_panels_side_by_side_each_with_its_own_take(tmp_path):
    """Two takes of different lengths: one frame twice as wide, each half turns at its own step time."""
    left, right = _step_take(1.0, 0.5), _step_take(1.4, 1.0, axis=0, degrees=25.0)
    out = render_takes([left, right], tmp_path / "pair.mp4", fps=20, size=64, labels=["recorded", "synthesized"])
    info, frames, audio = _decode(out)
    assert audio is None and not info["has_audio"]
    assert len(frames) == out.n_frames == 28  # the longest take: ceil(1.4 * 20)
    assert frames[0][1].shape == (64, 128, 3) and (out.width, out.height) == (128, 64)
    assert _event_frame(frames, slice(0, 60)) == 10  # left panel: 0.5 s
    assert _event_frame(frames, slice(68, 128)) == 20  # right panel: 1.0 s
    # the shorter take holds its last pose: nothing moves on the left after its step
    assert _changes(frames, slice(0, 60))[11:].max() < 0.1


def test_fractional_frame_rate_is_exact_and_odd_sizes_are_rounded_up(tmp_path):
    out = render_takes(np.zeros((60, 3)).tolist(), tmp_path / "ntsc.mp4", fps=29.97, size=65)
    info, frames, _ = _decode(out)
    assert out.fps == Fraction(2997, 100)
    assert (info["width"], info["height"]) == (66, 66) == (out.width, out.height)  # yuv420p: even sizes
    assert len(frames) == math.ceil(0.5 * 29.97) == 15
    assert [t for t, _ in frames] == [k / Fraction(2997, 100) for k in range(15)]


def test_frames_are_posed_in_bounded_chunks_and_encoded_as_drawn(tmp_path, monkeypatch):
    """Memory: the head is posed a chunk of frames at a time, and each frame goes to the encoder
    right after it is drawn (before the next is drawn), so no list of frames builds up."""
    sizes, events = [], []
    posed, rgba, video_frame = R.preview._posed, R._Canvas.rgba, R._video_frame

    def spy_posed(angles):
        sizes.append(len(angles))
        return posed(angles)

    def spy_rgba(self, faces, colors):
        events.append("draw")
        return rgba(self, faces, colors)

    def spy_frame(av_, image, k, time_base):
        events.append(k)
        return video_frame(av_, image, k, time_base)

    monkeypatch.setattr(R.preview, "_posed", spy_posed)
    monkeypatch.setattr(R._Canvas, "rgba", spy_rgba)
    monkeypatch.setattr(R, "_video_frame", spy_frame)
    out = render_takes(np.zeros((100, 3)), tmp_path / "long.mp4", fps=100, size=64)
    assert out.n_frames == 84
    assert max(sizes) <= R._CHUNK and sum(sizes) == 84 + 1  # + the rest pose the canvas starts from
    assert events == [e for k in range(84) for e in ("draw", k)]


@pytest.mark.parametrize("fps", [Fraction(30), Fraction(25), Fraction(2997, 100), Fraction(120), Fraction(7)])
def test_frame_count_is_every_frame_time_inside_the_take(fps):
    for n_samples in (1, 2, 119, 120, 121, 240, 313):
        inside = sum(1 for k in range(2000) if Fraction(k) / fps < Fraction(n_samples, RATE))
        assert R.n_video_frames(n_samples, RATE, fps) == inside, n_samples


def test_take_at_times_slerps_and_holds():
    a = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 10.0, 4.0]])
    got = take_at_times(a, [0.0, 0.5 / RATE, 1 / RATE, 1.5 / RATE, 10.0, -1.0])
    np.testing.assert_allclose(got[[0, 2, 4, 5]], a[[0, 1, 2, 0]], atol=0)
    np.testing.assert_allclose(got[1], [0.0, 5.0, 0.0], atol=1e-9)  # half way about one axis
    assert abs(got[3, 2] - 2.0) < 0.05 and abs(got[3, 1] - 10.0) < 0.05  # roll half way (slerp, not per-angle lerp exactly)
    np.testing.assert_array_equal(take_at_times(a[:1], [0.0, 3.0]), a[[0, 0]])


def test_mismatched_audio_length_warns(tmp_path):
    with pytest.warns(BayesheadWarning, match="lasts 1.000 s but the longest take 0.500 s"):
        render_takes(np.zeros((60, 3)), tmp_path / "w.mp4", audio=Audio(np.zeros(8000), 8000), fps=10, size=64)


# ----------------------------------------------------------------------------- bad input, nothing left behind


@pytest.mark.parametrize("kwargs, match", [
    ({"fps": 0}, "fps: expected a number in \\[1, 120\\]"),
    ({"fps": 121}, "fps: expected"),
    ({"fps": True}, "fps: expected"),
    ({"size": 63}, "size: expected an integer in \\[64, 2048\\]"),
    ({"size": 320.0}, "size: expected an integer"),
    ({"labels": ["a", "b"]}, "labels: expected 1 label"),
    ({"rate": -1}, "rate: expected"),
])
def test_bad_options_are_one_line_errors(tmp_path, kwargs, match):
    with pytest.raises(InputError, match=match) as info:
        render_takes(np.zeros((30, 3)), tmp_path / "x.mp4", **kwargs)
    assert "\n" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_bad_takes_and_paths(tmp_path):
    with pytest.raises(InputError, match=r"takes\[1\]: angles must have shape"):
        render_takes([np.zeros((30, 3)), np.zeros((30, 2))], tmp_path / "x.mp4")
    with pytest.raises(InputError, match="expected an .mp4 file"):
        render_takes(np.zeros((30, 3)), tmp_path / "x.avi")
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="is a file, not a folder"):
        render_takes(np.zeros((30, 3)), tmp_path / "file" / "x.mp4")
    (tmp_path / "old.mp4").write_bytes(b"old")
    with pytest.raises(InputError, match="output exists; use --force"):
        render_takes(np.zeros((30, 3)), tmp_path / "old.mp4", force=False)
    with pytest.raises(InputError, match="missing.wav: audio file not found"):
        render_takes(np.zeros((30, 3)), tmp_path / "x.mp4", audio=tmp_path / "missing.wav")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "old.mp4"]


def test_failed_render_leaves_nothing_and_keeps_the_old_file(tmp_path, monkeypatch):
    (tmp_path / "out.mp4").write_bytes(b"previous")
    calls = {"n": 0}
    rgba = R._Canvas.rgba

    def failing(self, faces, colors):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt
        return rgba(self, faces, colors)

    monkeypatch.setattr(R._Canvas, "rgba", failing)
    with pytest.raises(KeyboardInterrupt):
        render_takes(np.zeros((120, 3)), tmp_path / "out.mp4", fps=30, size=64, force=True)
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]
    assert (tmp_path / "out.mp4").read_bytes() == b"previous"


# ----------------------------------------------------------------------------- command line


def _csv(path, angles):
    path.write_text(format_motion_csv(angles, rate=RATE))
    return path


def test_cli_help():
    with pytest.raises(SystemExit) as info:
        main(["render", "--help"])
    assert info.value.code == 0


def test_cli_renders_two_takes_with_speech(tmp_path, capsys):
    rec = _csv(tmp_path / "recorded.csv", _step_take(1.0, 0.5))
    syn = _csv(tmp_path / "take_0.csv", _step_take(1.0, 0.5, axis=0))
    wav = _write_wav(tmp_path / "s.wav", _click(1.0, 0.5, 16000), 16000)
    out = tmp_path / "v" / "cmp.mp4"
    assert main(["render", str(rec), str(syn), "--wav", str(wav), "-o", str(out), "--fps", "20", "--size", "64",
                 "--labels", "recorded,synthesized"]) == 0
    err = capsys.readouterr().err
    assert "wrote" in err and "20 frames at 20 fps" in err and "128x64" in err and "AAC 16000 Hz" in err
    info, frames, (_, samples) = _decode(out)
    assert len(frames) == 20 and info["has_audio"]
    assert _event_frame(frames) == 10
    assert abs(np.argmax(np.abs(samples)) / 16000 - 0.5) < 1e-3
    # again without --force: refused, the file kept
    before = out.read_bytes()
    assert main(["render", str(rec), "-o", str(out)]) == 1
    assert "output exists; use --force" in capsys.readouterr().err
    assert out.read_bytes() == before


@pytest.mark.parametrize("args, code, message", [
    (["--fps", "0"], 2, "--fps: expected frames per second in [1, 120]"),
    (["--fps", "200"], 2, "--fps"),
    (["--fps", "nan"], 2, "--fps: expected frames per second"),
    (["--fps", "x"], 2, "--fps: expected a number of frames per second, got 'x'"),
    (["--size", "10"], 2, "--size: expected an integer in [64, 2048], got 10"),
    (["--labels", "a,b"], 2, "--labels: expected 1 label(s), one per take, got 2"),
    (["--labels", "a,"], 2, "expected comma-separated non-empty labels"),
    (["--wav", "{tmp}/missing.wav"], 1, "missing.wav: audio file not found"),
    (["--wav", "{tmp}/t.csv"], 1, "t.csv: not a WAV file"),
])
def test_cli_bad_input(tmp_path, capsys, args, code, message):
    take = _csv(tmp_path / "t.csv", np.zeros((24, 3)))
    argv = ["render", str(take), "-o", str(tmp_path / "o.mp4"), *[a.format(tmp=tmp_path) for a in args]]
    if code == 2:
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
    else:
        assert main(argv) == 1
    err = capsys.readouterr().err
    assert message in err
    if code == 1:
        assert err.count("\n") == 1, err  # one line, no traceback
    assert err.strip().splitlines()[-1].startswith(("bayeshead: error:", "usage:", "bayeshead render: error:"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv"]


def test_cli_missing_or_bad_take_and_unwritable_output(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "o.mp4")]) == 1
    assert "nope.csv: no such motion file" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("time,pitch,yaw,roll\n0,1,2,x\n")
    assert main(["render", str(tmp_path / "bad.csv"), "-o", str(tmp_path / "o.mp4")]) == 1
    assert "bad.csv: row 1, column roll: 'x' is not a number" in capsys.readouterr().err
    (tmp_path / "afile").write_text("")
    take = _csv(tmp_path / "t.csv", np.zeros((24, 3)))
    assert main(["render", str(take), "-o", str(tmp_path / "afile" / "o.mp4")]) == 1
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as info:
        main(["render", str(take), "-o", str(tmp_path / "o.gif")])
    assert info.value.code == 2 and "expected an .mp4 file" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "bad.csv", "t.csv"]
