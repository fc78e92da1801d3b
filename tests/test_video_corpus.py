"""Corpus import with a manifest ``video`` column, and ``bayeshead corpus manifest`` for named
video folders (CREMA-D and RAVDESS presets), on the shipped CREMA-D clips."""
from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest
from _video_clips import VIDEO_DIR, decode_rgb, write_video

from bayeshead._errors import BayesheadWarning, InputError
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.data.manifest import import_corpus, read_manifest
from bayeshead.data.manifest_builder import (
    PRESETS,
    compile_pattern,
    find_recordings,
    parse_emotion_map,
)

HEADER = "utterance_id,emotion,audio,motion,video"


def _needs_video():
    pytest.importorskip("av", reason="the video extra (pip install bayeshead[video]) is not installed")
    pytest.importorskip("mediapipe", reason="the video extra (pip install bayeshead[video]) is not installed")


# ----------------------------------------------------------------------------
# manifest builder (no video decoding)
# ----------------------------------------------------------------------------
def test_crema_d_preset_on_the_shipped_clips(tmp_path):
    preset = PRESETS["crema-d"]
    found = find_recordings(VIDEO_DIR, pattern=preset.pattern, emotion_map=preset.emotion_map, relative_to=tmp_path)
    assert [r["utterance_id"] for r in found.rows] == [f"1001_DFA_{e}_XX" for e in ("ANG", "HAP", "NEU", "SAD")]
    assert [r["emotion"] for r in found.rows] == ["anger", "happiness", "neutral", "sadness"]
    assert {r["speaker"] for r in found.rows} == {"1001"} and {r["sentence"] for r in found.rows} == {"DFA"}
    assert found.skipped == {"DIS": 1, "FEA": 1} and found.unmatched == []
    (tmp_path / "manifest.csv").write_text(found.to_csv())
    rows = read_manifest(tmp_path / "manifest.csv")  # what the builder writes, the importer reads
    assert all((tmp_path / r["video"]).resolve() == (VIDEO_DIR / f"{r['utterance_id']}.flv").resolve() for r in rows)


def test_ravdess_preset_and_patterns(tmp_path):
    src = VIDEO_DIR / "1001_DFA_NEU_XX.flv"
    for name in ("02-01-05-01-02-01-12.mp4", "02-01-03-02-01-02-12.mp4", "02-01-07-01-01-01-12.mp4", "README.mp4"):
        shutil.copy(src, tmp_path / name)
    preset = PRESETS["ravdess"]
    found = find_recordings(tmp_path, pattern=preset.pattern, emotion_map=preset.emotion_map)
    assert [(r["utterance_id"], r["emotion"], r["speaker"], r["sentence"]) for r in found.rows] == [
        ("02-01-03-02-01-02-12", "happiness", "12", "01"),
        ("02-01-05-01-02-01-12", "anger", "12", "02"),
    ]
    assert found.skipped == {"07": 1} and [p.endswith("README.mp4") for p in found.unmatched] == [True]
    # without a map the code itself must be an emotion (CREMA-D's ANG, HAP, NEU, SAD are aliases)
    no_map = find_recordings(VIDEO_DIR, pattern="{speaker}_{sentence}_{emotion}_{_}")
    assert len(no_map.rows) == 4
    assert parse_emotion_map("ANG=angry, HAP=happy") == {"ANG": "anger", "HAP": "happiness"}
    for bad, match in [("ANG", "CODE=emotion"), ("ANG=rage", "unknown emotion")]:
        with pytest.raises(InputError, match=match):
            parse_emotion_map(bad)
    for bad, match in [("{speaker}_{x}", "unknown field"), ("{speaker}_{sentence}", "exactly one")]:
        with pytest.raises(InputError, match=match):
            compile_pattern(bad)
    with pytest.raises(InputError, match="none of the"):
        find_recordings(VIDEO_DIR, pattern="{emotion}-{speaker}", emotion_map={"X": "anger"})


def test_cli_corpus_manifest(tmp_path, capsys):
    from bayeshead.cli import main

    out = tmp_path / "m" / "manifest.csv"
    assert main(["corpus", "manifest", str(VIDEO_DIR), "--preset", "crema-d", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "4 videos" in err and "left out: DIS (1), FEA (1)" in err
    assert out.read_text().splitlines()[0] == "utterance_id,emotion,audio,motion,speaker,sentence,video"
    assert main(["corpus", "manifest", str(VIDEO_DIR), "--preset", "crema-d", "-o", str(out)]) == 1  # exists
    code = main(["corpus", "manifest", str(VIDEO_DIR), "--pattern", "{speaker}_{sentence}_{emotion}_{_}",
                 "--emotion-map", "ANG=anger", "-o", str(tmp_path / "ang.csv")])
    assert code == 0 and len((tmp_path / "ang.csv").read_text().splitlines()) == 2


# ----------------------------------------------------------------------------
# import with a video column
# ----------------------------------------------------------------------------
def test_import_takes_motion_and_prosody_from_the_video(tmp_path):
    _needs_video()
    rel = lambda name: str((VIDEO_DIR / name).resolve())
    (tmp_path / "manifest.csv").write_text(
        f"{HEADER}\n"
        f"ang,anger,,,{rel('1001_DFA_ANG_XX.flv')}\n"
        f"neu,neutral,,,{rel('1001_DFA_NEU_XX.flv')}\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", BayesheadWarning)  # a clean real clip: no warning
        corpus = import_corpus(tmp_path)
    assert len(corpus) == 2 and corpus.has_prosody
    neu = corpus["neu"]
    # 61 frames from 0 to 2.002 s, resampled to 120 Hz on the rotation group
    assert neu.motion.shape == (int(np.floor(2.002 * MOTION_RATE + 1e-9)) + 1, 3)
    assert neu.prosody.shape[0] == (neu.motion.shape[0] + 1) // 2
    assert neu.audio is None  # the video is not a WAV file: no audio path is stored
    f0 = neu.prosody[:, 0]
    assert 70 < np.median(f0) < 250  # a man's voice, from the clip's MP3 track via Praat
    # the motion is the video's head pose, resampled: compare with the pose at the frame times
    from bayeshead.video import estimate_head_pose

    track = estimate_head_pose(VIDEO_DIR / "1001_DFA_NEU_XX.flv")
    frames_at = np.round(track.times * MOTION_RATE).astype(int)
    np.testing.assert_allclose(neu.motion[frames_at], track.angles, atol=0.05)


def test_video_gives_audio_only_or_motion_only(tmp_path, crema_d):
    _needs_video()
    _, frames = decode_rgb(VIDEO_DIR / "1001_DFA_SAD_XX.flv")
    silent = write_video(tmp_path / "silent.mkv", frames)  # no audio track
    motion = tmp_path / "sad.csv"
    from bayeshead.video import estimate_head_pose

    motion.write_text(estimate_head_pose(silent).to_csv())
    video = (VIDEO_DIR / "1001_DFA_HAP_XX.flv").resolve()
    (tmp_path / "manifest.csv").write_text(
        f"{HEADER}\n"
        "silent,sad,,,silent.mkv\n"  # motion from the video, no audio track: motion only, warned
        f"hap,happy,,sad.csv,{video}\n"  # motion from the CSV, prosody from the video's audio
    )
    with pytest.warns(BayesheadWarning, match=r"silent\.mkv: no audio track"):
        corpus = import_corpus(tmp_path)
    assert not corpus["silent"].has_prosody and corpus["silent"].motion.shape[0] > 200
    assert corpus["hap"].has_prosody


def test_bad_video_cell_names_row_and_column(tmp_path):
    _needs_video()
    (tmp_path / "notes.mp4").write_text("not a video")
    (tmp_path / "manifest.csv").write_text(f"{HEADER}\nx,anger,,,notes.mp4\n")
    with pytest.raises(InputError, match=r"row 1, column video: .*notes\.mp4: not a readable video file"):
        import_corpus(tmp_path)
    (tmp_path / "manifest.csv").write_text(f"{HEADER}\nx,anger,,,missing.mp4\n")
    with pytest.raises(InputError, match=r"row 1, column video: no such file"):
        import_corpus(tmp_path)


def test_manifest_without_motion_markers_or_video_is_still_an_error(tmp_path):
    (tmp_path / "manifest.csv").write_text(f"{HEADER}\nx,anger,,,\n")
    with pytest.raises(InputError, match="column motion: empty"):
        read_manifest(tmp_path)


def test_video_column_without_the_extra_says_what_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "av", None)
    (tmp_path / "manifest.csv").write_text(f"{HEADER}\nx,anger,,,{(VIDEO_DIR / '1001_DFA_ANG_XX.flv').resolve()}\n")
    with pytest.raises(InputError, match=r"row 1, column video: .*pip install bayeshead\[video\]") as info:
        import_corpus(tmp_path)
    assert "\n" not in str(info.value)
