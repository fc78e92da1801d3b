"""The command line: exit codes, one-line errors, no partial outputs."""
import json
import subprocess
import sys

import numpy as np
import pytest

from bayeshead import Corpus, Utterance, load_corpus, save_corpus
from bayeshead.cli import main


def _small_corpus(tmp_path, rng):
    utts = [
        Utterance(f"u{i}", e, rng.normal(size=(240, 3)), rng.normal(size=(120, 6)), sentence=f"s{i // 4}")
        for i, e in enumerate(["neutral", "sadness", "happiness", "anger"] * 2)
    ]
    p = tmp_path / "c.nc"
    save_corpus(Corpus(utts, name="small"), p)
    return p


def run_cli(*args):
    """Run the installed CLI as a user would (subprocess)."""
    return subprocess.run(
        [sys.executable, "-m", "bayeshead", *map(str, args)], capture_output=True, text=True, timeout=120
    )


def test_help_everywhere():
    for args in [[], ["corpus"], ["corpus", "synth"], ["corpus", "import"], ["corpus", "info"],
                 ["corpus", "export"], ["analyze"], ["fit"], ["synth"], ["evaluate"], ["calibrate"], ["check"], ["demo"]]:
        with pytest.raises(SystemExit) as info:
            main([*args, "--help"])
        assert info.value.code == 0


def test_info_and_export(tmp_path, rng, capsys):
    p = _small_corpus(tmp_path, rng)
    assert main(["corpus", "info", str(p), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["utterances"] == 8 and summary["emotions"]["anger"]["utterances"] == 2
    assert main(["corpus", "export", str(p), "-o", str(tmp_path / "exp")]) == 0
    assert (tmp_path / "exp" / "manifest.csv").is_file()
    assert len(list((tmp_path / "exp").glob("*.prosody.csv"))) == 8
    # re-import without audio: same motion
    assert main(["corpus", "import", str(tmp_path / "exp"), "-o", str(tmp_path / "re.nc")]) == 0
    back = load_corpus(tmp_path / "re.nc")
    orig = load_corpus(p)
    for a, b in zip(orig, back):
        np.testing.assert_allclose(a.motion, b.motion, atol=1e-9)


def test_runtime_error_is_one_line_exit_1(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n")
    r = run_cli("corpus", "info", bad)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "bad.nc" in r.stderr and "Traceback" not in r.stderr


def test_usage_error_exit_2():
    r = run_cli("corpus", "synth", "-o", "x.nc", "--sentences", "0")
    assert r.returncode == 2 and "expected an integer in [1" in r.stderr
    r = run_cli("corpus", "frobnicate")
    assert r.returncode == 2


def test_no_overwrite_without_force(tmp_path, rng):
    p = _small_corpus(tmp_path, rng)
    out = tmp_path / "exp"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run_cli("corpus", "export", p, "-o", out)
    assert r.returncode == 1 and "--force" in r.stderr
    assert sorted(x.name for x in out.iterdir()) == ["keep.txt"]


def test_debug_shows_traceback(tmp_path):
    r = run_cli("--debug", "corpus", "info", tmp_path / "missing.nc")
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_failed_import_leaves_no_output(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "manifest.csv").write_text("utterance_id,emotion,audio,motion\nu0,bored,,m.csv\n")
    r = run_cli("corpus", "import", d, "-o", tmp_path / "out.nc")
    assert r.returncode == 1 and "row 1, column emotion" in r.stderr
    assert not (tmp_path / "out.nc").exists()
    assert [x.name for x in tmp_path.iterdir()] == ["d"]


def test_corpus_synth_is_deterministic(tmp_path):
    a, b, c = tmp_path / "a.nc", tmp_path / "b.nc", tmp_path / "c.nc"
    assert main(["corpus", "synth", "-o", str(a), "--sentences", "3", "--seed", "5"]) == 0
    assert main(["corpus", "synth", "-o", str(b), "--sentences", "3", "--seed", "5"]) == 0
    assert main(["corpus", "synth", "-o", str(c), "--sentences", "3", "--seed", "6"]) == 0
    assert load_corpus(a) == load_corpus(b)
    assert load_corpus(a) != load_corpus(c)
    assert main(["corpus", "synth", "-o", str(a), "--sentences", "3"]) == 1  # exists, no --force


def test_corpus_synth_with_wavs(tmp_path):
    out = tmp_path / "c.nc"
    assert main(["corpus", "synth", "-o", str(out), "--sentences", "1", "--wav-dir", str(tmp_path / "wav")]) == 0
    corpus = load_corpus(out)
    assert all(u.audio is not None and u.audio.endswith(".wav") for u in corpus)
    assert len(list((tmp_path / "wav").glob("*.wav"))) == 4


def test_analyze_writes_json_and_plot(tmp_path, capsys):
    from bayeshead.demo import SHIPPED_CORPUS

    js, png = tmp_path / "t.json", tmp_path / "t.png"
    assert main(["analyze", str(SHIPPED_CORPUS), "--json", str(js), "--plot", str(png)]) == 0
    assert "Table I" in capsys.readouterr().out
    data = json.loads(js.read_text())
    for e in ("neutral", "sadness", "happiness", "anger"):
        row = data["emotions"][e]
        assert {"n_sentences", "cca_mean", "cca_std", "motion_coefficient", "range", "velocity_mean",
                "velocity_std", "lda_recognition"} <= set(row)
        assert len(row["motion_coefficient"]) == 3 and len(row["range"]) == 3
    assert {"lda_average", "lda_confusion", "anova"} <= set(data)
    assert png.stat().st_size > 10_000


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    from bayeshead.demo import SHIPPED_CORPUS

    d = tmp_path_factory.mktemp("model") / "m"
    assert main(["fit", str(SHIPPED_CORPUS), "-o", str(d), "--seed", "0"]) == 0
    return d


def test_fit_synth_evaluate_check(model_dir, tmp_path, capsys):
    from bayeshead.demo import SHIPPED_CORPUS

    corpus = load_corpus(SHIPPED_CORPUS)
    meta = json.loads((model_dir / "model.json").read_text())
    held = [u for u in corpus if u.utterance_id not in set(meta["train_ids"])]
    u = held[0]
    out = tmp_path / "takes"
    assert main(["synth", str(model_dir), "--corpus", str(SHIPPED_CORPUS), "--utterance", u.utterance_id,
                 "--takes", "3", "--transition-uncertainty", "-o", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["take_0.bvh", "take_0.csv", "take_1.bvh", "take_1.csv", "take_2.bvh", "take_2.csv", "takes.png"]
    rows = (out / "take_0.csv").read_text().strip().splitlines()
    assert rows[0] == "time,pitch,yaw,roll" and abs(len(rows) - 1 - u.motion.shape[0]) <= 1
    assert main(["evaluate", str(model_dir), str(SHIPPED_CORPUS), "--json", str(tmp_path / "e.json")]) == 0
    ev = json.loads((tmp_path / "e.json").read_text())
    assert set(ev["emotions"]) == {"neutral", "sadness", "happiness", "anger"}
    assert all("cca_synth_mean" in r and "cca_synth_std" in r for r in ev["emotions"].values())
    assert len(ev["kldr"]["clusters"]) == 16
    assert main(["check", str(model_dir), str(SHIPPED_CORPUS), "--draws", "200", "--json", str(tmp_path / "c.json")]) == 0
    chk = json.loads((tmp_path / "c.json").read_text())
    assert set(chk["training"]["neutral"]) == {"n_distinct", "entropy", "return_rate", "chi2"}
    assert "log Bayes factor" in capsys.readouterr().out


def test_fit_method_is_stored_and_synth_uses_it(model_dir, tmp_path):
    """fit --method paper|regression lands in model.json; synth follows the model's method (one MAP take is
    the model's synthesize() at the same seed, to the CSV's precision)."""
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    assert json.loads((model_dir / "model.json").read_text())["settings"]["method"] == "regression"  # the default
    corpus_path = tmp_path / "c.nc"
    save_corpus(generate_corpus(n_sentences=3, rng=5), corpus_path)
    u = load_corpus(corpus_path)[2]
    outputs = {}
    for method in ("paper", "regression"):
        d = tmp_path / method
        assert main(["fit", str(corpus_path), "-o", str(d), "--method", method, "--clusters", "4", "--test-fraction", "0"]) == 0
        assert json.loads((d / "model.json").read_text())["settings"]["method"] == method
        out = tmp_path / f"out_{method}"
        assert main(["synth", str(d), "--corpus", str(corpus_path), "--utterance", u.utterance_id, "--no-plot", "-o", str(out)]) == 0
        got = np.loadtxt(out / "take_0.csv", delimiter=",", skiprows=1)[:, 1:]
        model = HeadMotionSynthesizer.load(d)
        assert model.method == method
        ref = model.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=0).angles
        np.testing.assert_allclose(got, ref, atol=1e-5)
        outputs[method] = got
    assert np.abs(outputs["paper"] - outputs["regression"]).max() > 0.1
    r = run_cli("fit", corpus_path, "-o", tmp_path / "bad", "--method", "speech")
    assert r.returncode == 2 and "--method" in r.stderr


def test_synth_from_wav(model_dir, tmp_path):
    from scipy.io import wavfile

    sr = 16000
    t = np.arange(int(1.5 * sr)) / sr
    f0 = 180 + 40 * np.sin(2 * np.pi * 1.5 * t)
    x = 0.2 * np.sin(2 * np.pi * np.cumsum(f0) / sr)
    wavfile.write(tmp_path / "s.wav", sr, (x * 32767).astype(np.int16))
    assert main(["synth", str(model_dir), "--wav", str(tmp_path / "s.wav"), "--emotion", "happy",
                 "-o", str(tmp_path / "o")]) == 0
    rows = (tmp_path / "o" / "take_0.csv").read_text().strip().splitlines()
    assert abs(len(rows) - 1 - 180) <= 1  # 1.5 s at 120 Hz
    r = run_cli("synth", model_dir, "--wav", tmp_path / "s.wav", "-o", tmp_path / "o2")
    assert r.returncode == 1 and "--emotion is required" in r.stderr


def test_synth_wav_engines(model_dir, tmp_path):
    """synth --wav runs numpy's loops by default and never imports numba (its compiler is about 100 MB of a
    long file's 400 MB); --engine numba gives the same takes to the CSV's precision, MAP and sampled."""
    from scipy.io import wavfile

    sr = 16000
    t = np.arange(3 * sr) / sr
    f0 = 160 + 50 * np.sin(2 * np.pi * 0.9 * t)
    voiced = (np.sin(2 * np.pi * 1.3 * t) > -0.3).astype(float)
    x = 0.25 * voiced * np.sin(2 * np.pi * np.cumsum(f0) / sr) * (1 + 0.5 * np.sin(2 * np.pi * 3.1 * t))
    wav = tmp_path / "s.wav"
    wavfile.write(wav, sr, (x * 32767).astype(np.int16))
    code = (
        "import sys\n"
        "from bayeshead.cli import main\n"
        "code = main(sys.argv[1:])\n"
        "print(code, 'numba' in sys.modules, 'llvmlite' in sys.modules)\n"
    )
    for takes in ("1", "2"):
        got = {}
        for engine in ("default", "numba"):
            out = tmp_path / f"o_{engine}_{takes}"
            argv = ["synth", str(model_dir), "--wav", str(wav), "--emotion", "anger", "--takes", takes, "--no-plot",
                    "-o", str(out)] + ([] if engine == "default" else ["--engine", engine])
            r = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=300)
            assert r.returncode == 0, r.stderr
            status, numba_loaded, llvm_loaded = r.stdout.split()[-3:]
            assert status == "0" and (numba_loaded, llvm_loaded) == (("False", "False") if engine == "default" else ("True", "True"))
            got[engine] = [np.loadtxt(out / f"take_{i}.csv", delimiter=",", skiprows=1) for i in range(int(takes))]
        for a, b in zip(got["default"], got["numba"]):
            np.testing.assert_allclose(a, b, atol=1e-5)
        if takes == "2":
            assert np.abs(got["numba"][0] - got["numba"][1]).max() > 0.01  # sampled takes differ
    r = run_cli("synth", model_dir, "--wav", wav, "--emotion", "anger", "--engine", "cuda", "-o", tmp_path / "bad")
    assert r.returncode == 2 and "--engine" in r.stderr


def test_synth_preview(model_dir, tmp_path):
    from bayeshead.demo import SHIPPED_CORPUS

    out = tmp_path / "p"
    assert main(["synth", str(model_dir), "--corpus", str(SHIPPED_CORPUS), "--utterance", "s000_neutral",
                 "--preview", "-o", str(out)]) == 0
    assert (out / "take_0.gif").stat().st_size > 1000 and (out / "take_0_strip.png").is_file()


def test_main_restores_the_warning_format(capsys):
    """The CLI's one-line warning format is for the command's duration only (main() can run in-process)."""
    import warnings

    from bayeshead.cli import main

    before = warnings.formatwarning
    assert main(["corpus", "info", "/nonexistent/corpus.nc"]) == 1
    assert warnings.formatwarning is before
    assert "bayeshead: error:" in capsys.readouterr().err
