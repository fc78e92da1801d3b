"""``bayeshead live``: WAV, stdin and microphone sources, CSV/JSONL output, VMC to a receiver on 127.0.0.1, stopping."""
from __future__ import annotations

import io
import json
import socket
import subprocess
import sys
import threading
import time
import types

import numpy as np
import pytest
from pythonosc.osc_bundle import OscBundle

from bayeshead._errors import BayesheadWarning
from bayeshead.cli import main
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.features.audio import load_audio
from bayeshead.live.vmc import unity_quaternions

CLIP = "1002_DFA_NEU_XX.wav"
RECEIVE_TIMEOUT_S = 2.0


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """A small regression model (4 clusters, 40 training sentences), saved."""
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    corpus = load_demo_corpus()[0]
    train, _ = corpus.split(test_fraction=0.25, rng=0)
    sub = train.select(ids=[u.utterance_id for u in list(train)[:40]])
    model = HeadMotionSynthesizer(n_clusters=4, max_iter=10, min_cluster_frames=20, rng=0).fit(sub)
    path = tmp_path_factory.mktemp("live") / "model"
    model.save(path)
    return path


@pytest.fixture(scope="module")
def wav(crema_d):
    return crema_d / "speech" / CLIP


def _read_csv(path):
    lines = path.read_text().splitlines()
    assert lines[0] == "time,pitch,yaw,roll"
    return np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]]).reshape(-1, 4)


def test_wav_to_csv_file_and_jsonl_to_stdout_agree(model_dir, wav, tmp_path, capsys):
    out = tmp_path / "poses.csv"
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "delay" in err and "stopped (end of input)" in err and f"wrote {out}" in err
    rows = _read_csv(out)
    n = int(round(load_audio(wav).duration * MOTION_RATE))
    assert rows.shape == (n, 4)
    np.testing.assert_allclose(rows[:, 0], np.arange(n) / MOTION_RATE, atol=1e-6)
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "--format", "jsonl", "--block-ms", "37"]) == 0
    got = [json.loads(ln) for ln in capsys.readouterr().out.splitlines()]
    assert len(got) == n and set(got[0]) == {"time", "pitch", "yaw", "roll"}
    # another block length, the same poses (block-size invariance through the CLI), to the printed precision
    np.testing.assert_allclose([[g["pitch"], g["yaw"], g["roll"]] for g in got], rows[:, 1:], atol=2e-6)
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "-o", str(out)]) == 1
    assert "use --force" in capsys.readouterr().err


def test_stdin_pcm_gives_the_wav_poses(model_dir, wav, tmp_path, monkeypatch, capsys):
    from scipy.io import wavfile

    _, pcm = wavfile.read(wav)
    assert pcm.dtype == np.int16
    ref = tmp_path / "ref.csv"
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "-o", str(ref)]) == 0
    data = pcm.astype("<i2").tobytes() + b"\x01"  # an odd trailing byte: stdin ended inside a sample
    monkeypatch.setattr(sys, "stdin", types.SimpleNamespace(buffer=io.BufferedReader(io.BytesIO(data))))
    out = tmp_path / "stdin.csv"
    with pytest.warns(BayesheadWarning, match="odd number of bytes"):
        assert main(["live", str(model_dir), "--emotion", "neutral", "--stdin", "16000", "-o", str(out)]) == 0
    assert out.read_text() == ref.read_text()  # the same samples (int16 / 32768), the same poses
    monkeypatch.setattr(sys, "stdin", types.SimpleNamespace(buffer=io.BufferedReader(io.BytesIO(b""))))
    assert main(["live", str(model_dir), "--emotion", "neutral", "--stdin", "16000", "-o", str(tmp_path / "e.csv")]) == 0
    assert (tmp_path / "e.csv").read_text() == "time,pitch,yaw,roll\n"  # closed at once: a valid, empty file


def test_osc_messages_reach_a_receiver_on_loopback(model_dir, wav, tmp_path, capsys):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(RECEIVE_TIMEOUT_S)
    out = tmp_path / "p.csv"
    try:
        port = sock.getsockname()[1]
        assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "--osc", f"127.0.0.1:{port}",
                     "-o", str(out)]) == 0
        rows = _read_csv(out)
        bundles = [OscBundle(sock.recv(65536)) for _ in range(rows.shape[0])]  # bounded: one per pose, each timed
    finally:
        sock.close()
    assert "VMC to 127.0.0.1" in capsys.readouterr().err
    times = np.array([next(m for m in b if m.address == "/VMC/Ext/T").params[0] for b in bundles])
    np.testing.assert_allclose(times, rows[:, 0], atol=1e-5)
    quats = np.array([next(m for m in b if m.address == "/VMC/Ext/Bone/Pos").params[4:] for b in bundles])
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(quats, unity_quaternions(rows[:, 1:]), atol=2e-5)  # float32 on the wire, CSV to 1e-6 deg
    assert all(next(m for m in b if m.address == "/VMC/Ext/OK").params == [1] for b in bundles)


def test_osc_without_a_receiver_reports_refused_messages(model_dir, wav, capsys):
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "--osc", f"127.0.0.1:{port}"]) == 0
    cap = capsys.readouterr()
    assert cap.out == ""  # with --osc and no -o, nothing on stdout
    assert "refused (no receiver listening?)" in cap.err


def test_realtime_paces_the_wav(model_dir, tmp_path):
    import scipy.io.wavfile

    short = tmp_path / "short.wav"
    rng = np.random.default_rng(0)
    t = np.arange(8000) / 16000
    tone = (0.3 * np.sin(2 * np.pi * 150 * t) + 0.01 * rng.standard_normal(t.size)) * 32767
    scipy.io.wavfile.write(short, 16000, tone.astype(np.int16))
    t0 = time.monotonic()
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(short), "--realtime", "-o", str(tmp_path / "r.csv")]) == 0
    assert time.monotonic() - t0 >= 0.5  # half a second of audio is not consumed faster than it is spoken
    assert _read_csv(tmp_path / "r.csv").shape[0] == 60


def test_ctrl_c_keeps_a_valid_file(model_dir, wav, tmp_path, monkeypatch, capsys):
    from bayeshead.cli import live_command

    real = live_command._wav_blocks

    def interrupted(path, block_ms, realtime):
        rate, blocks = real(path, block_ms, realtime)

        def gen():
            for k, b in enumerate(blocks):
                if k == 100:  # one second in
                    raise KeyboardInterrupt
                yield b

        return rate, gen()

    monkeypatch.setattr(live_command, "_wav_blocks", interrupted)
    out = tmp_path / "cut.csv"
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "-o", str(out)]) == 130
    assert "stopped (Ctrl-C)" in capsys.readouterr().err
    rows = _read_csv(out)  # whole lines only
    assert 0 < rows.shape[0] < 120 and np.all(np.diff(rows[:, 0]) > 0)


def test_a_closed_pipe_stops_cleanly(model_dir, wav):
    cmd = f"{sys.executable} -m bayeshead live {model_dir} --emotion neutral --wav {wav} | head -c 100 > /dev/null"
    res = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr and "output closed" in res.stderr


def test_microphone_adapter_with_a_fake_sounddevice(model_dir, wav, tmp_path, monkeypatch, capsys):
    """CI has no microphone: a stand-in sounddevice feeds the clip through the callback from its own thread,
    then finishes the stream (as PortAudio does when the device goes away)."""
    samples = load_audio(wav).samples.astype(np.float32)
    threads = []

    class InputStream:
        def __init__(self, *, device, channels, samplerate, blocksize, dtype, callback, finished_callback):
            assert channels == 1 and samplerate == 16000 and dtype == "float32"
            self.callback, self.finished, self.n = callback, finished_callback, blocksize

        def __enter__(self):
            def feed():
                for i in range(0, samples.size, self.n):
                    self.callback(samples[i:i + self.n, None], self.n, None, None)
                self.finished()

            threads.append(threading.Thread(target=feed, daemon=True))
            threads[-1].start()
            return self

        def __exit__(self, *exc):
            return False

    fake = types.SimpleNamespace(
        InputStream=InputStream, PortAudioError=RuntimeError,
        query_devices=lambda device, kind: {"name": "fake mic", "default_samplerate": 16000.0},
    )
    monkeypatch.setitem(sys.modules, "sounddevice", fake)
    out = tmp_path / "mic.csv"
    assert main(["live", str(model_dir), "--emotion", "neutral", "--mic", "-o", str(out)]) == 0
    threads[0].join(timeout=10)
    err = capsys.readouterr().err
    assert "listening on fake mic" in err and "input stream ended" in err and "stopped (end of input)" in err
    ref = tmp_path / "ref.csv"
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(wav), "-o", str(ref)]) == 0
    # float32 from the microphone, float64 from the WAV: the same int16 samples, so the same values
    assert out.read_text() == ref.read_text()


def test_microphone_without_portaudio_is_one_line(model_dir, monkeypatch, capsys):
    monkeypatch.delitem(sys.modules, "sounddevice", raising=False)
    import builtins

    real_import = builtins.__import__

    def no_portaudio(name, *args, **kwargs):
        if name == "sounddevice":
            raise OSError("PortAudio library not found")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_portaudio)
    assert main(["live", str(model_dir), "--emotion", "neutral", "--mic"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "PortAudio" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--osc", "127.0.0.1:0"], "port in [1, 65535]"),
        (["--block-ms", "0"], "block length"),
        (["--lookahead", "3"], "seconds in [0, 2]"),
        (["--stdin", "12"], ""),
        (["--gain", "-1"], ""),
    ],
)
def test_usage_errors_exit_2(model_dir, wav, extra, message, capsys):
    args = ["live", str(model_dir), "--emotion", "neutral"] + (["--wav", str(wav)] if "--stdin" not in extra else []) + extra
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_runtime_errors_exit_1(model_dir, tmp_path, capsys):
    assert main(["live", str(model_dir), "--emotion", "boredom", "--wav", str(tmp_path / "x.wav")]) == 1
    assert "boredom" in capsys.readouterr().err
    assert main(["live", str(model_dir), "--emotion", "neutral", "--wav", str(tmp_path / "missing.wav")]) == 1
    assert "missing.wav" in capsys.readouterr().err
