"""Bad inputs for every command, as a user meets them (issue 8).

The catalogue :data:`CASES` is table-driven: each case is an id
(``command/what``), a builder that lays out the bad input in the case's own
folder and returns the argv, the expected exit code and a regex that the error
line must match (it names the file, the row/field or option, and what was
expected). Common assertions (:func:`_check`):

- the exit code is the expected one: 2 for usage errors (argparse), 1 for bad
  files and values found at run time, 0 for unusual but valid input (then the
  regex, if any, must match a warning);
- stderr has no traceback and exactly one error line, the last one; before it
  only progress lines, warnings, or (exit 2) argparse's usage block;
- a failed command leaves nothing behind: the case folder and the shared
  fixtures are unchanged, byte for byte in name, size and mtime (no partial
  output, no temp files, no calibration written into a model folder).

How cases run
-------------
A subprocess ``python -m bayeshead ...`` costs 1-2 s of imports here, and
the catalogue has well over a hundred cases, so running all of them that way
would blow the 150 s budget. Cases with ``sub=True`` run as a user runs the
CLI (a subprocess): at least one per command (two or more for most), every case that needs
process-level control (``limit``: a file-size limit simulating a full disk,
which only a separate process can have), and the crafted pickles, whose
harmlessness must hold in a real process. The others run in-process through
:func:`bayeshead.cli.main`, the console-script entry point (``python -m
bayeshead`` only adds ``sys.exit``), with stdout/stderr redirected and
warnings recorded; there an exception escaping ``main`` is a failure (it
would be a traceback for the user).

Fixtures are built once per module: a synthetic corpus of 4 sentences per
emotion, a model fitted on it with K = 4 (one state, one Gaussian, diagonal),
and a voiced 1.5 s WAV. The atomic-write tests at the end SIGKILL a writer
mid-write and check the previous file is intact.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from scipy.io import wavfile

from bayeshead.cli import main

SR = 16000
HEADER = "utterance_id,emotion,audio,motion,speaker,sentence"
PNG = b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR" + bytes(range(64))


# ----------------------------------------------------------------------------
# input builders
# ----------------------------------------------------------------------------
def voiced(seconds=1.5, sr=SR, f0=140.0, amp=0.1) -> np.ndarray:
    """A harmonic 'voice' with a slow F0 glide, full scale 1.0."""
    t = np.arange(int(round(seconds * sr))) / sr
    f = f0 * (1 + 0.1 * np.sin(2 * np.pi * 1.3 * t))
    phase = 2 * np.pi * np.cumsum(f) / sr
    return amp * sum(np.sin(k * phase) / k for k in range(1, 8))


def write_wav(path, x, sr=SR, dtype=np.int16) -> Path:
    x = np.asarray(x, dtype=float)
    if np.dtype(dtype) == np.int16:
        data = np.clip(np.round(x * 32767), -32768, 32767).astype(np.int16)
    else:
        data = x.astype(dtype)
    wavfile.write(path, sr, data)
    return Path(path)


def motion_text(seconds=1.5, rate=100.0, *, scale=1.0, offset=(0.0, 0.0, 0.0), rows=None) -> str:
    """A ``time,pitch,yaw,roll`` CSV of a gently moving head (degrees)."""
    t = np.arange(0, seconds + 1e-9, 1 / rate)
    a = np.column_stack([4 * np.sin(2.1 * t), 3 * np.sin(1.3 * t + 1), 1.5 * np.sin(3.1 * t + 2)]) * scale
    a = a + np.asarray(offset)
    lines = [",".join(repr(float(v)) for v in (ti, *ai)) for ti, ai in zip(t, a)]
    if rows is not None:
        lines = rows(lines)
    return "time,pitch,yaw,roll\n" + "\n".join(lines) + "\n"


def bvh_text(joint="Head", n=30, frame_time=1 / 30) -> str:
    rows = "\n".join(f"0 0 0 0 0 0 {2 * np.sin(i / 5):.4f} {np.sin(i / 7):.4f} 0.5" for i in range(n))
    return (
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        f" JOINT {joint}\n {{\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n  End Site\n  {{\n   OFFSET 0 5 0\n  }}\n }}\n}}\n"
        f"MOTION\nFrames: {n}\nFrame Time: {frame_time}\n{rows}\n"
    )


def put(path: Path, content) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def one_row(d: Path, *, audio="u0.wav", motion="u0.csv", emotion="neutral", files=None, manifest=None) -> Path:
    """A manifest folder ``d/data`` with one utterance; ``files`` overrides/adds files."""
    data = d / "data"
    data.mkdir(exist_ok=True)
    put(data / "u0.csv", motion_text())
    write_wav(data / "u0.wav", voiced())
    for name, content in (files or {}).items():
        if callable(content):
            content(data / name)
        else:
            put(data / name, content)
    text = manifest if manifest is not None else f"{HEADER}\nu0,{emotion},{audio},{motion},spk,s0\n"
    put(data / "manifest.csv", text)
    return data


def four_rows(d: Path, rows=None) -> Path:
    data = d / "data"
    data.mkdir(exist_ok=True)
    for i in range(4):
        put(data / f"u{i}.csv", motion_text(scale=1 + 0.2 * i))
    lines = rows or [f"u{i},{e},,u{i}.csv,spk,s{i // 2}" for i, e in enumerate(["neu", "sad", "hap", "ang"])]
    put(data / "manifest.csv", "\n".join([HEADER, *lines]) + "\n")
    return data


class _Payload:
    """Unpickling this creates ``marker``: proof that a loader executed code."""

    def __init__(self, marker):
        self.marker = Path(marker)

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def evil_pickle(marker) -> bytes:
    return pickle.dumps(_Payload(marker))


def evil_npz(marker) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, codebook_means=np.array([_Payload(marker)], dtype=object), allow_pickle=True)
    return buf.getvalue()


def truncated(src: Path, dst: Path, fraction=0.5) -> Path:
    data = src.read_bytes()
    return put(dst, data[: int(len(data) * fraction)])


def copy_model(fx, d: Path, name="m") -> Path:
    dst = d / name
    shutil.copytree(fx.model, dst)
    return dst


def edit_model_json(fx, d, edit) -> Path:
    m = copy_model(fx, d)
    meta = json.loads((m / "model.json").read_text())
    edit(meta)
    (m / "model.json").write_text(json.dumps(meta))
    return m


def corpus_dataset_file(fx, d: Path, name: str, edit) -> Path:
    from bayeshead.data.corpus import corpus_to_dataset, load_corpus

    ds = corpus_to_dataset(load_corpus(fx.corpus)[:4])
    ds = edit(ds) or ds
    ds.to_netcdf(d / name, engine="h5netcdf")
    return d / name


def small_corpus_file(d: Path, name: str, utts) -> Path:
    from bayeshead.data.corpus import Corpus, save_corpus

    return save_corpus(Corpus(utts, name="small"), d / name)


def unwritable(d: Path) -> Path:
    """A folder in which creating a file fails (permission bits; root: /sys)."""

    def cannot_create(folder: Path) -> bool:
        probe = folder / ".probe"
        try:
            probe.touch()
        except OSError:
            return True
        probe.unlink()
        return False

    ro = d / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if cannot_create(ro):
        return ro
    ro.chmod(0o755)  # root ignores permission bits
    ro.rmdir()
    if Path("/sys").is_dir() and cannot_create(Path("/sys")):
        return Path("/sys")
    pytest.skip("no unwritable folder available (running as root without /sys)")


# ----------------------------------------------------------------------------
# fixtures
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Fixtures:
    root: Path
    corpus: Path
    model: Path
    wav: Path
    held_out: str
    passwd: Path


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> Fixtures:
    from bayeshead.data.corpus import save_corpus
    from bayeshead.synthetic import generate_corpus

    root = tmp_path_factory.mktemp("robust")
    corpus = save_corpus(generate_corpus(n_sentences=4, rng=7, name="tiny"), root / "corpus.nc")
    model = root / "model"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        code = main(["fit", str(corpus), "-o", str(model), "--clusters", "4", "--states", "1", "--mixtures", "1",
                     "--covariance", "diag", "--seed", "0"])
    assert code == 0
    train = set(json.loads((model / "model.json").read_text())["train_ids"])
    from bayeshead.data.corpus import load_corpus

    held = next(u.utterance_id for u in load_corpus(corpus) if u.utterance_id not in train)
    wav = write_wav(root / "voice.wav", voiced())
    passwd = Path("/etc/passwd") if Path("/etc/passwd").is_file() else put(root / "system.txt", "root:x:0:0\n")
    return Fixtures(root, corpus, model, wav, held, passwd)


# ----------------------------------------------------------------------------
# the catalogue
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    argv: Callable[[Fixtures, Path], list]
    code: int
    match: str | None
    sub: bool = False
    limit: int | None = None  # RLIMIT_FSIZE in bytes: writes beyond it fail (a full disk)
    quiet: bool = False  # code 0: no BayesheadWarning allowed
    marker: bool = False  # a crafted pickle must not have run (d/"pwned" absent)


C = Case
V = "--force"


def _s(fx, d, *extra):
    """synth from the fixture WAV into d/out."""
    return ["synth", fx.model, "--wav", fx.wav, "--emotion", "happy", "-o", d / "out", *extra]


def _wav_synth(make, *extra):
    def argv(fx, d):
        w = make(d / "in.wav")
        return ["synth", fx.model, "--wav", w, "--emotion", "neutral", "-o", d / "out", "--no-plot", *extra]

    return argv


def _wav_import(make):
    def argv(fx, d):
        data = one_row(d, audio="a.wav", files={"a.wav": make})
        return ["corpus", "import", data, "-o", d / "out.nc"]

    return argv


def _motion_import(name, content, *extra):
    def argv(fx, d):
        data = one_row(d, motion=name, audio="", files={name: content})
        return ["corpus", "import", data, "-o", d / "out.nc", *extra]

    return argv


def _manifest(text):
    def argv(fx, d):
        data = one_row(d, manifest=text)
        return ["corpus", "import", data, "-o", d / "out.nc", "--no-prosody"]

    return argv


def _corpus_arg(cmd, make, *extra):
    """``cmd`` with a corpus file built by ``make(fx, d)`` (model first where needed)."""

    def argv(fx, d):
        c = make(fx, d)
        head = {"corpus info": ["corpus", "info"], "corpus export": ["corpus", "export"]}.get(cmd, [cmd])
        model = [fx.model] if cmd in ("evaluate", "calibrate", "check") else []
        tail = {"corpus export": ["-o", d / "exp"], "fit": ["-o", d / "m"], "demo": []}.get(cmd, [])
        if cmd == "demo":
            return ["demo", "-o", d / "demo", "--corpus", c, *extra]
        return [*head, *model, c, *tail, *extra]

    return argv


def _model_arg(cmd, make, *extra):
    def argv(fx, d):
        m = make(fx, d)
        if cmd == "synth":
            return ["synth", m, "--wav", fx.wav, "--emotion", "neutral", "-o", d / "out", *extra]
        return [cmd, m, fx.corpus, *extra]

    return argv


# bad corpus files, shared by every command that reads one
BAD_CORPORA = {
    "missing": (lambda fx, d: d / "nope.nc", r"nope\.nc: no such corpus file"),
    "zero_bytes": (lambda fx, d: put(d / "empty.nc", b""), r"empty\.nc: file is empty; expected a bayeshead corpus"),
    "png": (lambda fx, d: put(d / "image.nc", PNG), r"image\.nc: not a readable netCDF corpus file"),
    "truncated": (lambda fx, d: truncated(fx.corpus, d / "cut.nc"), r"cut\.nc: not a readable netCDF corpus file"),
    "folder": (lambda fx, d: fx.model, r"model: is a folder; expected a corpus file"),
}


def _corpus_cases(cmd, keys, subs=(), *extra):
    out = []
    for key in keys:
        make, rx = BAD_CORPORA[key]
        out.append(C(f"{cmd.replace(' ', '_')}/corpus_{key}", _corpus_arg(cmd, make, *extra), 1, rx, sub=key in subs))
    return out


BAD_MODELS = {
    "missing": (lambda fx, d: d / "nomodel", r"nomodel: no such model folder"),
    "file": (lambda fx, d: put(d / "model.bin", b"x" * 10), r"model\.bin: not a model folder"),
    "empty_folder": (lambda fx, d: (d / "em").mkdir() or d / "em", r"em: not a bayeshead model folder \(model\.json and arrays\.npz expected\)"),
    "truncated_npz": (
        lambda fx, d: (lambda m: truncated(m / "arrays.npz", m / "arrays.npz") and m)(copy_model(fx, d)),
        r"m/arrays\.npz: not a readable npz archive",
    ),
    "pickle_npz": (
        lambda fx, d: (lambda m: put(m / "arrays.npz", evil_npz(d / "pwned")) and m)(copy_model(fx, d)),
        r"m/arrays\.npz: contains non-numeric \(pickled\) data; refusing to load",
    ),
    "raw_pickle": (
        lambda fx, d: (lambda m: put(m / "arrays.npz", evil_pickle(d / "pwned")) and m)(copy_model(fx, d)),
        r"m/arrays\.npz: (not a readable npz archive|contains non-numeric)",
    ),
    "version": (
        lambda fx, d: edit_model_json(fx, d, lambda m: m.update(format_version=99)),
        r"m/model\.json: model format version 99; this bayeshead reads versions 1, 2",
    ),
    "json_not_utf8": (
        lambda fx, d: (lambda m: put(m / "model.json", b'{"a": "\xff"}') and m)(copy_model(fx, d)),
        r"m/model\.json: not valid JSON",
    ),
    "tampered_arrays": (
        lambda fx, d: edit_model_json(fx, d, lambda m: m.update(model_id="0" * 64)),
        r"m: arrays\.npz does not match model\.json",
    ),
    "bad_setting": (
        lambda fx, d: edit_model_json(fx, d, lambda m: m["settings"].update(n_clusters="many")),
        r"m: model: codebook shapes .* do not match K=many",
    ),
    "corpus_as_model": (lambda fx, d: fx.corpus, r"corpus\.nc: not a model folder"),
}


def _model_cases(cmd, keys, subs=(), *extra):
    return [
        C(f"{cmd}/model_{k}", _model_arg(cmd, BAD_MODELS[k][0], *extra), 1, BAD_MODELS[k][1],
          sub=k in subs, marker=k.endswith("pickle") or k == "pickle_npz")
        for k in keys
    ]


def _cal_corrupt(fx, d):
    m = copy_model(fx, d)
    put(m / "calibration.nc", PNG)
    return m


def _with_calibration(fx, d):
    m = copy_model(fx, d)
    put(m / "calibration.nc", b"an old calibration")
    return m


def _one_emotion(fx, d):
    from bayeshead.data.corpus import load_corpus

    c = load_corpus(fx.corpus)
    return small_corpus_file(d, "neutral.nc", list(c.select(emotion="neutral")))


def _no_prosody(fx, d):
    from bayeshead.data.corpus import load_corpus

    return small_corpus_file(d, "np.nc", [u.replace(prosody=None) for u in load_corpus(fx.corpus)])


def _one_sentence(fx, d):
    from bayeshead.data.corpus import load_corpus

    c = load_corpus(fx.corpus)
    return small_corpus_file(d, "one.nc", list(c.select(sentence=c.sentences[0])))


def _short(fx, d):
    """One sentence in four emotions, 100 frames each."""
    from bayeshead.data.corpus import load_corpus

    c = load_corpus(fx.corpus)
    utts = [u.replace(motion=u.motion[:100], prosody=u.prosody[:50]) for u in c.select(sentence=c.sentences[0])]
    return small_corpus_file(d, "short.nc", utts)


def _foreign(fx, d):
    """Utterances the model has never seen, without prosody."""
    from bayeshead.data.corpus import Utterance

    return small_corpus_file(d, "foreign.nc", [Utterance(f"x{i}", "neutral", np.zeros((240, 3))) for i in range(2)])


def _trained_only(fx, d):
    from bayeshead.data.corpus import load_corpus

    train = set(json.loads((fx.model / "model.json").read_text())["train_ids"])
    return small_corpus_file(d, "train.nc", [u for u in load_corpus(fx.corpus) if u.utterance_id in train])


def _unexpected_var(fx, d):
    return corpus_dataset_file(fx, d, "extra.nc", lambda ds: ds.assign(payload=("x", np.arange(3))))


def _wrong_version(fx, d):
    return corpus_dataset_file(fx, d, "v9.nc", lambda ds: ds.assign_attrs(format_version=9))


def _foreign_netcdf(fx, d):
    import xarray as xr

    xr.Dataset({"t": ("x", np.arange(4.0))}).to_netcdf(d / "plain.nc", engine="h5netcdf")
    return d / "plain.nc"


def _clipped(p):
    return write_wav(p, np.clip(8 * voiced(), -1, 1))


def _noise(p):
    return write_wav(p, 0.3 * np.random.default_rng(3).uniform(-1, 1, int(1.5 * SR)))


def _multichannel(p):
    x = voiced()
    return write_wav(p, np.column_stack([x, 0.5 * x, -x, 0.2 * x]))


def _rate(sr):
    return lambda p: write_wav(p, voiced(sr=sr), sr=sr)


def _full_disk_fit(fx, d):
    return ["fit", fx.corpus, "-o", d / "m", "--clusters", "2", "--states", "1", "--mixtures", "1", "--covariance", "diag"]


FIT_SMALL = ("--clusters", "2", "--states", "1", "--mixtures", "1", "--covariance", "diag")

CASES: list[Case] = [
    # ---------------------------------------------------------------- corpus synth
    C("corpus_synth/sentences_0", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--sentences", "0"], 2, r"--sentences: expected an integer in \[1, 100000\], got 0"),
    C("corpus_synth/sentences_1e9", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--sentences", "1000000000"], 2, r"--sentences: expected an integer in \[1, 100000\]"),
    C("corpus_synth/speakers_0", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--speakers", "0"], 2, r"--speakers: expected an integer in \[1, 1000\]"),
    C("corpus_synth/marker_noise_negative", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--marker-noise", "-1"], 2, r"--marker-noise: expected a number >= 0, got -1"),
    C("corpus_synth/seed_negative", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--seed", "-3"], 2, r"--seed: expected a non-negative integer seed"),
    C("corpus_synth/seed_not_a_number", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--seed", "abc"], 2, r"--seed: expected an integer, got 'abc'"),
    C("corpus_synth/output_exists", lambda fx, d: ["corpus", "synth", "-o", put(d / "c.nc", "mine"), "--sentences", "1"], 1, r"c\.nc: output exists; use --force to overwrite", sub=True),
    C("corpus_synth/output_folder_under_a_file", lambda fx, d: ["corpus", "synth", "-o", put(d / "f.txt", "x") / "no" / "c.nc", "--sentences", "1"], 1, r"f\.txt/no/c\.nc: output folder .*f\.txt is a file, not a folder"),
    C("corpus_synth/output_parent_is_file", lambda fx, d: ["corpus", "synth", "-o", put(d / "f.txt", "x") / "c.nc", "--sentences", "1"], 1, r"f\.txt/c\.nc: output folder .*f\.txt is a file, not a folder"),
    C("corpus_synth/output_is_folder", lambda fx, d: ["corpus", "synth", "-o", d, "--sentences", "1", V], 1, r": is a folder; expected a file"),
    C("corpus_synth/unwritable", lambda fx, d: ["corpus", "synth", "-o", unwritable(d) / "c.nc", "--sentences", "1"], 1, r"c\.nc: cannot write in .*(Permission denied|Read-only)", sub=True),
    C("corpus_synth/full_disk", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--sentences", "2"], 1, r"c\.nc: .*(File too large|No space left)", sub=True, limit=20_000),
    C("corpus_synth/wav_dir_is_file", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--sentences", "1", "--wav-dir", put(d / "w", "x")], 1, r"w: output exists and is not a folder"),
    C("corpus_synth/wavs_then_folder_under_a_file", lambda fx, d: ["corpus", "synth", "-o", put(d / "f.txt", "x") / "no" / "c.nc", "--sentences", "1", "--wav-dir", d / "wav"], 1, r"f\.txt/no/c\.nc: output folder .*f\.txt is a file, not a folder"),
    C("corpus_synth/wav_exists", lambda fx, d: ["corpus", "synth", "-o", d / "c.nc", "--sentences", "1", "--wav-dir", (put(d / "wav" / "s000_neutral.wav", b"mine"), d / "wav")[1]], 1, r"s000_neutral\.wav: output exists .* use --force"),
    # ---------------------------------------------------------------- corpus import: the manifest
    C("corpus_import/manifest_missing", lambda fx, d: ["corpus", "import", d / "none.csv", "-o", d / "out.nc"], 1, r"none\.csv: no such manifest file", sub=True),
    C("corpus_import/manifest_folder_without_manifest", lambda fx, d: ["corpus", "import", d, "-o", d / "out.nc"], 1, r"manifest\.csv: no such manifest file"),
    C("corpus_import/manifest_zero_bytes", _manifest(""), 1, r"manifest\.csv: manifest file is empty"),
    C("corpus_import/manifest_png", lambda fx, d: ["corpus", "import", put(d / "manifest.csv", PNG), "-o", d / "out.nc"], 1, r"manifest\.csv: not UTF-8 text \(byte \d+\); expected a manifest CSV"),
    C("corpus_import/manifest_not_utf8", lambda fx, d: ["corpus", "import", put(d / "data" / "manifest.csv", f"{HEADER}\nu0,neutral,,u0.csv,Ren\xe9,s0\n".encode("latin-1")), "-o", d / "out.nc"], 1, r"manifest\.csv: not UTF-8 text \(byte \d+\)", sub=True),
    C("corpus_import/manifest_missing_column", _manifest("utterance_id,emotion,motion\nu0,neutral,u0.csv\n"), 1, r"manifest\.csv: missing column\(s\) audio; expected utterance_id,emotion,audio,motion"),
    C("corpus_import/manifest_unknown_column", _manifest("utterance_id,emotion,audio,motion,mood\nu0,neutral,,u0.csv,x\n"), 1, r"manifest\.csv: unknown column\(s\) mood"),
    C("corpus_import/manifest_duplicate_column", _manifest("utterance_id,emotion,audio,motion,motion\nu0,neutral,,u0.csv,u0.csv\n"), 1, r"manifest\.csv: duplicated column names"),
    C("corpus_import/manifest_duplicate_id", _manifest(f"{HEADER}\nu0,neutral,,u0.csv,s,s0\nu0,sad,,u0.csv,s,s1\n"), 1, r"manifest\.csv: row 2, column utterance_id: 'u0' already used in row 1", sub=True),
    C("corpus_import/manifest_empty_id", _manifest(f"{HEADER}\n,neutral,,u0.csv,s,s0\n"), 1, r"manifest\.csv: row 1, column utterance_id: empty id"),
    C("corpus_import/manifest_ragged_row", _manifest(f"{HEADER}\nu0,neutral,,u0.csv\n"), 1, r"manifest\.csv: row 1 has 4 fields, the header has 6"),
    C("corpus_import/manifest_header_only", _manifest(HEADER + "\n"), 1, r"manifest\.csv: manifest has a header but no rows"),
    C("corpus_import/manifest_unknown_emotion", _manifest(f"{HEADER}\nu0,bored,,u0.csv,s,s0\n"), 1, r"manifest\.csv row 1, column emotion: unknown emotion 'bored'; expected one of neutral"),
    C("corpus_import/manifest_empty_motion", _manifest(f"{HEADER}\nu0,neutral,,,s,s0\n"), 1, r"manifest\.csv: row 1, column motion: empty; expected a motion file path"),
    C("corpus_import/manifest_motion_missing", _manifest(f"{HEADER}\nu0,neutral,,gone.csv,s,s0\n"), 1, r"manifest\.csv row 1, column motion: no such file .*gone\.csv"),
    C("corpus_import/manifest_motion_is_folder", lambda fx, d: ["corpus", "import", one_row(d, motion=".", audio=""), "-o", d / "out.nc"], 1, r"manifest\.csv row 1, column motion: .*data is a folder; expected a file"),
    C("corpus_import/manifest_audio_missing", _manifest(f"{HEADER}\nu0,neutral,gone.wav,u0.csv,s,s0\n"), 1, r"manifest\.csv row 1, column audio: no such file .*gone\.wav"),
    C("corpus_import/manifest_audio_is_system_text_file", lambda fx, d: ["corpus", "import", one_row(d, audio=str(fx.passwd)), "-o", d / "out.nc"], 1, r"manifest\.csv row 1, column audio: .*(passwd|system\.txt): not a WAV file", sub=True),
    C("corpus_import/manifest_audio_outside_is_motion_csv", lambda fx, d: ["corpus", "import", one_row(d, audio="../../x.csv", files={"../../x.csv": motion_text()}), "-o", d / "out.nc"], 1, r"row 1, column audio: .*x\.csv: not a WAV file"),
    C("corpus_import/manifest_absolute_paths", lambda fx, d: ["corpus", "import", one_row(d, audio=str(fx.wav), motion=str(put(d / "elsewhere" / "m.csv", motion_text()))), "-o", d / "out.nc"], 0, None, quiet=True),
    C("corpus_import/manifest_paths_outside_folder", lambda fx, d: ["corpus", "import", one_row(d, audio="../v.wav", motion="../up/m.csv", files={"../v.wav": lambda p: write_wav(p, voiced()), "../up/m.csv": motion_text()}), "-o", d / "out.nc"], 0, None, quiet=True),
    C("corpus_import/manifest_bom_and_crlf", _manifest(f"\ufeff{HEADER}\r\nu0,Neutral,,u0.csv,s,s0\r\n"), 0, None, quiet=True),
    # ---------------------------------------------------------------- corpus import: motion files
    C("corpus_import/motion_zero_bytes", _motion_import("m.csv", b""), 1, r"row 1, column motion: .*m\.csv: motion file is empty"),
    C("corpus_import/motion_png_as_csv", _motion_import("m.csv", PNG), 1, r"row 1, column motion: .*m\.csv: not UTF-8 text"),
    C("corpus_import/motion_csv_as_bvh", _motion_import("m.bvh", motion_text()), 1, r"row 1, column motion: .*m\.bvh: not a BVH file \(expected HIERARCHY \.\.\. MOTION sections\)", sub=True),
    C("corpus_import/motion_png_as_bvh", _motion_import("m.bvh", PNG), 1, r"row 1, column motion: .*m\.bvh: not a text BVH file"),
    C("corpus_import/motion_unknown_format", _motion_import("m.csv", "a,b,c\n1,2,3\n"), 1, r"m\.csv: unknown motion format .* expected a time,pitch,yaw,roll CSV"),
    C("corpus_import/motion_nan_gap", _motion_import("m.csv", motion_text(rows=lambda r: r[:5] + ["0.05,nan,nan,nan"] + r[6:])), 1, r"m\.csv: row 6, column pitch: nan is not a finite number", sub=True),
    C("corpus_import/motion_empty_cells", _motion_import("m.csv", motion_text(rows=lambda r: r[:5] + ["0.05,,,"] + r[6:])), 1, r"m\.csv: row 6, column pitch: '' is not a number"),
    C("corpus_import/motion_duplicated_times", _motion_import("m.csv", motion_text(rows=lambda r: r[:5] + [r[4]] + r[5:])), 1, r"m\.csv: row 6: time stamp 0\.04 is duplicated \(previous 0\.04\); expected strictly increasing"),
    C("corpus_import/motion_decreasing_times", _motion_import("m.csv", motion_text(rows=lambda r: r[:5] + ["0.01,0,0,0"] + r[6:])), 1, r"m\.csv: row 6: time stamp 0\.01 is decreasing"),
    C("corpus_import/motion_one_row", _motion_import("m.csv", "time,pitch,yaw,roll\n0,1,2,3\n"), 1, r"m\.csv: need at least 2 frames of motion, got 1"),
    C("corpus_import/motion_extra_column", _motion_import("m.csv", "time,pitch,yaw,roll,x\n0,1,2,3,4\n"), 1, r"m\.csv: unexpected column\(s\) x"),
    C("corpus_import/motion_radians", _motion_import("m.csv", motion_text(scale=np.pi / 180)), 0, r"m\.csv: head angles span at most .* are they radians\? bayeshead expects degrees", sub=True),
    C("corpus_import/motion_implausible_degrees", _motion_import("m.csv", motion_text(offset=(0.0, 0.0, 2000.0))), 0, r"m\.csv: roll reaches 20\d\d degrees, beyond \+-360 degrees: is the unit right\?", sub=True),
    C("corpus_import/motion_360_wraps", _motion_import("m.csv", motion_text(offset=(0.0, 179.0, 0.0), rows=lambda r: [",".join([*x.split(",")[:2], repr((float(x.split(",")[2]) + 180) % 360 - 180), x.split(",")[3]]) for x in r])), 0, None, quiet=True),
    C("corpus_import/motion_0_to_360", _motion_import("m.csv", motion_text(rows=lambda r: [",".join([x.split(",")[0], *(repr(float(v) % 360) for v in x.split(",")[1:])]) for x in r])), 0, None, quiet=True),
    C("corpus_import/motion_openface_no_success", _motion_import("of.csv", "frame,timestamp,success,pose_Rx,pose_Ry,pose_Rz\n1,0,0,0,0,0\n2,0.03,0,0,0,0\n"), 1, r"of\.csv: OpenFace tracked no frame"),
    C("corpus_import/bvh_without_head", _motion_import("m.bvh", bvh_text(joint="Neck")), 1, r"m\.bvh: no joint named 'Head'; joints are Hips, Neck", sub=True),
    C("corpus_import/bvh_joint_option_unknown", _motion_import("m.bvh", bvh_text(), "--bvh-joint", "Skull"), 1, r"m\.bvh: no joint named 'Skull'"),
    C("corpus_import/bvh_reference_unknown", _motion_import("m.bvh", bvh_text(), "--bvh-reference", "Spine"), 1, r"m\.bvh: no joint named 'Spine'"),
    C("corpus_import/bvh_truncated", _motion_import("m.bvh", bvh_text()[:-200]), 1, r"m\.bvh: header says 30 frames but the file has \d+"),
    C("corpus_import/bvh_hierarchy_only", _motion_import("m.bvh", bvh_text().split("MOTION")[0]), 1, r"m\.bvh: not a BVH file"),
    C("corpus_import/markers_missing", lambda fx, d: ["corpus", "import", one_row(d, manifest="utterance_id,emotion,audio,motion,markers\nu0,neutral,,,mk.csv\n"), "-o", d / "out.nc"], 1, r"row 1, column markers: no such file .*mk\.csv"),
    C("corpus_import/markers_png", lambda fx, d: ["corpus", "import", one_row(d, manifest="utterance_id,emotion,audio,motion,markers\nu0,neutral,,,mk.csv\n", files={"mk.csv": PNG}), "-o", d / "out.nc"], 1, r"row 1, column markers: .*mk\.csv: not UTF-8 text \(byte 0\); expected a marker CSV"),
    # ---------------------------------------------------------------- corpus import: audio files
    C("corpus_import/wav_zero_bytes", _wav_import(lambda p: put(p, b"")), 1, r"row 1, column audio: .*a\.wav: empty file \(0 bytes\); expected a WAV file"),
    C("corpus_import/wav_png", _wav_import(lambda p: put(p, PNG)), 1, r"row 1, column audio: .*a\.wav: not a WAV file \(starts with"),
    C("corpus_import/wav_truncated", _wav_import(lambda p: truncated(write_wav(p, voiced()), p, 0.3)), 1, r"row 1, column audio: .*a\.wav: truncated WAV file: the data chunk declares \d+ bytes but only \d+ are present"),
    C("corpus_import/wav_header_only", _wav_import(lambda p: truncated(write_wav(p, voiced()), p, 0.0003)), 1, r"a\.wav: truncated or not a WAVE file|a\.wav: truncated WAV file"),
    C("corpus_import/wav_silence", _wav_import(lambda p: write_wav(p, np.zeros(int(1.5 * SR)))), 1, r"row 1, column audio: .*a\.wav: no voiced frame found in 1\.500 s of audio", sub=True),
    C("corpus_import/wav_noise", _wav_import(_noise), 1, r"a\.wav: (no voiced frame|only \d+(\.\d+)? % of the frames are voiced)"),
    C("corpus_import/wav_clipped", _wav_import(_clipped), 0, r"a\.wav: \d+(\.\d+)? % of the samples are at full scale: the audio is clipped", sub=True),
    C("corpus_import/wav_1ms", _wav_import(lambda p: write_wav(p, voiced(0.001))), 1, r"row 1: audio a\.wav lasts 0\.001 s but the head motion 1\.5\d+ s"),
    C("corpus_import/wav_8khz", _wav_import(_rate(8000)), 0, None, quiet=True),
    C("corpus_import/wav_96khz", _wav_import(_rate(96000)), 0, None, quiet=True),
    C("corpus_import/wav_multichannel", _wav_import(_multichannel), 0, None, quiet=True),
    C("corpus_import/wav_float_nan", _wav_import(lambda p: write_wav(p, np.where(np.arange(int(1.5 * SR)) == 99, np.nan, voiced()), dtype=np.float32)), 1, r"a\.wav: float WAV contains NaN or inf samples"),
    # ---------------------------------------------------------------- corpus import: options and output
    C("corpus_import/pitch_floor_0", lambda fx, d: ["corpus", "import", d, "-o", d / "o.nc", "--pitch-floor", "0"], 2, r"--pitch-floor: expected a number > 0, got 0"),
    C("corpus_import/pitch_floor_negative", lambda fx, d: ["corpus", "import", d, "-o", d / "o.nc", "--pitch-floor", "-50"], 2, r"--pitch-floor: expected a number > 0"),
    C("corpus_import/pitch_ceiling_nan", lambda fx, d: ["corpus", "import", d, "-o", d / "o.nc", "--pitch-ceiling", "nan"], 2, r"--pitch-ceiling: expected a finite number, got 'nan'"),
    C("corpus_import/pitch_ceiling_below_floor", lambda fx, d: ["corpus", "import", one_row(d), "-o", d / "o.nc", "--pitch-floor", "300", "--pitch-ceiling", "100"], 1, r"--pitch-ceiling \(100 Hz\) must be above --pitch-floor \(300 Hz\)"),
    C("corpus_import/pitch_ceiling_above_nyquist", lambda fx, d: ["corpus", "import", one_row(d, audio="a.wav", files={"a.wav": _rate(8000)}), "-o", d / "o.nc", "--pitch-ceiling", "6000"], 1, r"row 1, column audio: .*a\.wav: pitch_ceiling 6000 Hz is above the Nyquist frequency 4000 Hz"),
    C("corpus_import/output_exists", lambda fx, d: ["corpus", "import", one_row(d), "-o", put(d / "out.nc", "mine")], 1, r"out\.nc: output exists; use --force to overwrite", sub=True),
    C("corpus_import/output_folder_under_a_file", lambda fx, d: ["corpus", "import", one_row(d), "-o", put(d / "f.txt", "x") / "no" / "out.nc"], 1, r"f\.txt/no/out\.nc: output folder .*f\.txt is a file, not a folder"),
    C("corpus_import/output_unwritable", lambda fx, d: ["corpus", "import", one_row(d), "-o", unwritable(d) / "out.nc"], 1, r"out\.nc: cannot write in"),
    # ---------------------------------------------------------------- corpus info
    *_corpus_cases("corpus info", ["missing", "zero_bytes", "png", "truncated", "folder"], subs=("png",)),
    C("corpus_info/pickle_as_nc", lambda fx, d: ["corpus", "info", put(d / "evil.nc", evil_pickle(d / "pwned"))], 1, r"evil\.nc: not a readable netCDF corpus file", sub=True, marker=True),
    C("corpus_info/wav_as_nc", lambda fx, d: ["corpus", "info", put(d / "a.nc", fx.wav.read_bytes())], 1, r"a\.nc: not a readable netCDF corpus file"),
    C("corpus_info/text_not_utf8", lambda fx, d: ["corpus", "info", put(d / "t.nc", b"caf\xe9 \xff\xfe")], 1, r"t\.nc: not a readable netCDF corpus file"),
    C("corpus_info/unexpected_variable", _corpus_arg("corpus info", _unexpected_var), 1, r"extra\.nc: unexpected variable\(s\) \['payload'\] in corpus file", sub=True),
    C("corpus_info/wrong_version", _corpus_arg("corpus info", _wrong_version), 1, r"v9\.nc: corpus format version 9; this bayeshead reads version 1"),
    C("corpus_info/foreign_netcdf", _corpus_arg("corpus info", _foreign_netcdf), 1, r"plain\.nc: not a bayeshead corpus file \(bayeshead_file=None\)"),
    C("corpus_info/model_json_as_corpus", lambda fx, d: ["corpus", "info", fx.model / "model.json"], 1, r"model\.json: not a readable netCDF corpus file"),
    # ---------------------------------------------------------------- corpus export
    *_corpus_cases("corpus export", ["truncated"]),
    C("corpus_export/output_not_empty", lambda fx, d: ["corpus", "export", fx.corpus, "-o", put(d / "exp" / "keep.txt", "mine").parent], 1, r"exp: output folder exists and is not empty; use --force", sub=True),
    C("corpus_export/output_is_file", lambda fx, d: ["corpus", "export", fx.corpus, "-o", put(d / "exp", "mine")], 1, r"exp: output exists and is not a folder"),
    # ---------------------------------------------------------------- analyze
    *_corpus_cases("analyze", ["missing", "zero_bytes", "truncated", "folder"], subs=("truncated",)),
    C("analyze/json_exists", lambda fx, d: ["analyze", fx.corpus, "--json", put(d / "t.json", "{}")], 1, r"t\.json: output exists; use --force to overwrite", sub=True),
    C("analyze/plot_exists", lambda fx, d: ["analyze", fx.corpus, "--json", d / "t.json", "--plot", put(d / "t.png", PNG)], 1, r"t\.png: output exists; use --force"),
    C("analyze/plot_folder_under_a_file", lambda fx, d: ["analyze", fx.corpus, "--json", d / "t.json", "--plot", put(d / "f.txt", "x") / "no" / "t.png"], 1, r"f\.txt/no/t\.png: output folder .*f\.txt is a file, not a folder"),
    C("analyze/plot_unwritable", lambda fx, d: ["analyze", fx.corpus, "--json", d / "t.json", "--plot", unwritable(d) / "t.png"], 1, r"t\.png: cannot write in"),
    C("analyze/plot_unknown_format", lambda fx, d: ["analyze", fx.corpus, "--json", d / "t.json", "--plot", d / "t.xyz"], 1, r"t\.xyz: unknown image format 'xyz'; expected one of .*png", sub=True),
    C("analyze/json_is_folder", lambda fx, d: ["analyze", fx.corpus, "--json", d, V], 1, r": is a folder; expected a file"),
    C("analyze/one_emotion", _corpus_arg("analyze", _one_emotion), 0, None),
    C("analyze/one_sentence", _corpus_arg("analyze", _one_sentence), 0, None),
    C("analyze/no_prosody", _corpus_arg("analyze", _no_prosody), 0, None),
    # ---------------------------------------------------------------- fit
    C("fit/clusters_0", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--clusters", "0"], 2, r"--clusters: expected an integer in \[1, 1024\], got 0", sub=True),
    C("fit/clusters_too_many", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--clusters", "5000"], 2, r"--clusters: expected an integer in \[1, 1024\]"),
    C("fit/cluster_shrink_above_1", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--cluster-shrink", "2"], 2, r"--cluster-shrink: expected a number in \[0, 1\], got 2"),
    C("fit/cluster_shrink_two_numbers", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--cluster-shrink", "0.5,1"], 2, r"--cluster-shrink: expected a number in \[0, 1\] or three of them as P,Y,R, got '0\.5,1'"),
    C("fit/cluster_shrink_roll_above_1", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--cluster-shrink", "0.5,1,3"], 2, r"--cluster-shrink: expected a number in \[0, 1\], got 3"),
    C("fit/cluster_window_above_window", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--cluster-window", "16"], 2, r"--cluster-window: expected an integer in \[0, 15\], got 16"),
    C("fit/prominence_zero", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--prominence", "0.5,0"], 2, r"--prominence: expected a number > 0, got 0"),
    C("fit/prominence_empty_part", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--prominence", "0.5,"], 2, r"--prominence: expected comma-separated seconds > 0 \(e\.g\. 0\.25,0\.5,1\) or none, got '0\.5,'"),
    C("fit/monotone_unknown_angle", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--monotone", "nod"], 2, r"--monotone: expected none, all or comma-separated angles from pitch, yaw, roll, got 'nod'"),
    C("fit/monotone_yaw_with_lateral_side", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--monotone", "pitch,yaw", "--lateral-side"], 2, r"--monotone: pitch,yaw maps yaw or roll, which --lateral-side gives a per-sentence side"),
    C("fit/alpha_negative", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--alpha", "-0.5"], 2, r"--alpha: expected a number >= 0, got -0\.5"),
    C("fit/alpha_inf", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--alpha", "inf"], 2, r"--alpha: expected a finite number"),
    C("fit/states_0", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--states", "0"], 2, r"--states: expected an integer in \[1, 16\]"),
    C("fit/mixtures_17", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--mixtures", "17"], 2, r"--mixtures: expected an integer in \[1, 16\]"),
    C("fit/covariance_unknown", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--covariance", "tied"], 2, r"--covariance: invalid choice: 'tied'"),
    C("fit/test_fraction_1", lambda fx, d: ["fit", fx.corpus, "-o", d / "m", "--test-fraction", "1"], 2, r"--test-fraction: expected a number in \[0, 1\)"),
    C("fit/output_missing_option", lambda fx, d: ["fit", fx.corpus], 2, r"the following arguments are required: -o/--output"),
    *_corpus_cases("fit", ["missing", "zero_bytes", "png", "truncated", "folder"], ("png",)),
    C("fit/output_exists_file", lambda fx, d: ["fit", fx.corpus, "-o", put(d / "m", "mine")], 1, r"m: output exists and is not a folder", sub=True),
    C("fit/output_exists_folder", lambda fx, d: ["fit", fx.corpus, "-o", put(d / "m" / "x", "mine").parent], 1, r"m: output folder exists and is not empty; use --force to overwrite"),
    C("fit/output_file_with_force", lambda fx, d: ["fit", fx.corpus, "-o", put(d / "m", "mine"), V, *FIT_SMALL], 1, r"m: output exists and is not a folder"),
    C("fit/output_folder_under_a_file", lambda fx, d: ["fit", fx.corpus, "-o", put(d / "f.txt", "x") / "no" / "m", *FIT_SMALL], 1, r"f\.txt/no/m: output folder .*f\.txt is a file, not a folder"),
    C("fit/output_unwritable", lambda fx, d: ["fit", fx.corpus, "-o", unwritable(d) / "m", *FIT_SMALL], 1, r"m: cannot write in", sub=True),
    C("fit/full_disk", _full_disk_fit, 1, r"m/arrays\.npz: .*(File too large|No space left)", sub=True, limit=4000),
    C("fit/no_prosody", _corpus_arg("fit", _no_prosody, *FIT_SMALL), 1, r"np\.nc: \d+ utterance\(s\) have no prosody \(first: s\d+_\w+\); import them with audio"),
    C("fit/one_sentence", _corpus_arg("fit", _one_sentence, *FIT_SMALL), 1, r"one\.nc: .*need at least 2 distinct sentences.* --test-fraction 0"),
    C("fit/clusters_more_than_frames", _corpus_arg("fit", _short, "--clusters", "512", "--test-fraction", "0", *FIT_SMALL[2:]), 1, r"--clusters: 512 codewords need at least as many distinct frames, got 400 \(corpus .*short\.nc\)"),
    C("fit/one_emotion", _corpus_arg("fit", _one_emotion, *FIT_SMALL), 0, None),
    # ---------------------------------------------------------------- synth
    C("synth/takes_0", lambda fx, d: _s(fx, d, "--takes", "0"), 2, r"--takes: expected an integer in \[1, 100000\], got 0", sub=True),
    C("synth/alpha_negative", lambda fx, d: _s(fx, d, "--alpha", "-1"), 2, r"--alpha: expected a number >= 0, got -1"),
    C("synth/temperature_0", lambda fx, d: _s(fx, d, "--temperature", "0"), 2, r"--temperature: expected a number > 0"),
    C("synth/mode_unknown", lambda fx, d: _s(fx, d, "--mode", "best"), 2, r"--mode: invalid choice: 'best'"),
    C("synth/wav_and_corpus", lambda fx, d: _s(fx, d, "--corpus", fx.corpus), 2, r"argument --corpus: not allowed with argument --wav"),
    C("synth/emotion_unknown", lambda fx, d: ["synth", fx.model, "--wav", fx.wav, "--emotion", "bored", "-o", d / "out"], 1, r"--emotion: unknown emotion 'bored'; expected one of neutral", sub=True),
    C("synth/utterance_missing_option", lambda fx, d: ["synth", fx.model, "--corpus", fx.corpus, "-o", d / "out"], 1, r"--utterance is required with --corpus"),
    C("synth/utterance_unknown", lambda fx, d: ["synth", fx.model, "--corpus", fx.corpus, "--utterance", "zzz", "-o", d / "out"], 1, r"--utterance: no utterance 'zzz' in .*corpus\.nc"),
    C("synth/utterance_without_prosody", lambda fx, d: ["synth", fx.model, "--corpus", _no_prosody(fx, d), "--utterance", fx.held_out, "-o", d / "out"], 1, r"np\.nc: utterance .* has no prosody"),
    C("synth/transition_uncertainty_map", lambda fx, d: _s(fx, d, "--transition-uncertainty", "--mode", "map"), 1, r"--transition-uncertainty needs --mode posterior"),
    *_model_cases("synth", ["missing", "file", "empty_folder", "truncated_npz", "pickle_npz", "raw_pickle", "version",
                            "json_not_utf8", "tampered_arrays", "bad_setting", "corpus_as_model"], subs=("truncated_npz", "pickle_npz", "version")),
    C("synth/calibration_corrupt", _model_arg("synth", _cal_corrupt), 1, r"m/calibration\.nc: not a readable calibration file"),
    C("synth/wav_missing", _wav_synth(lambda p: p), 1, r"in\.wav: audio file not found"),
    C("synth/wav_zero_bytes", _wav_synth(lambda p: put(p, b"")), 1, r"in\.wav: empty file \(0 bytes\); expected a WAV file"),
    C("synth/wav_png", _wav_synth(lambda p: put(p, PNG)), 1, r"in\.wav: not a WAV file \(starts with b'\\x89PNG", sub=True),
    C("synth/wav_text_file", lambda fx, d: ["synth", fx.model, "--wav", fx.passwd, "--emotion", "sad", "-o", d / "out"], 1, r"(passwd|system\.txt): not a WAV file"),
    C("synth/wav_truncated", _wav_synth(lambda p: truncated(write_wav(p, voiced()), p, 0.5)), 1, r"in\.wav: truncated WAV file"),
    C("synth/wav_silence", _wav_synth(lambda p: write_wav(p, np.zeros(SR))), 1, r"in\.wav: no voiced frame found in 1\.000 s of audio"),
    C("synth/wav_noise", _wav_synth(_noise), 1, r"in\.wav: (no voiced frame|only \d+(\.\d+)? % of the frames are voiced)"),
    C("synth/wav_clipped", _wav_synth(_clipped), 0, r"in\.wav: \d+(\.\d+)? % of the samples are at full scale: the audio is clipped", sub=True),
    C("synth/wav_1ms", _wav_synth(lambda p: write_wav(p, voiced(0.001))), 1, r"in\.wav: audio is 1\.0 ms long, shorter than one pitch analysis window", sub=True),
    C("synth/wav_8khz", _wav_synth(_rate(8000)), 0, None, quiet=True),
    C("synth/wav_96khz", _wav_synth(_rate(96000)), 0, None, quiet=True),
    C("synth/wav_multichannel", _wav_synth(_multichannel), 0, None, quiet=True),
    C("synth/wav_is_folder", lambda fx, d: ["synth", fx.model, "--wav", d, "--emotion", "sad", "-o", d / "out"], 1, r": not a file; expected a WAV file"),
    C("synth/output_not_empty", lambda fx, d: _s(fx, d)[:-1] + [put(d / "out" / "keep.txt", "mine").parent], 1, r"out: output folder exists and is not empty; use --force", sub=True),
    C("synth/output_is_file", lambda fx, d: _s(fx, d)[:-1] + [put(d / "out", "mine"), V], 1, r"out: output exists and is not a folder"),
    C("synth/output_folder_under_a_file", lambda fx, d: _s(fx, d)[:-1] + [put(d / "f.txt", "x") / "no" / "out"], 1, r"f\.txt/no/out: output folder .*f\.txt is a file, not a folder"),
    C("synth/output_unwritable", lambda fx, d: _s(fx, d)[:-1] + [unwritable(d) / "out"], 1, r"out: cannot write in"),
    # ---------------------------------------------------------------- evaluate
    C("evaluate/alpha_negative", lambda fx, d: ["evaluate", fx.model, fx.corpus, "--alpha", "-2"], 2, r"--alpha: expected a number >= 0"),
    C("evaluate/seed_negative", lambda fx, d: ["evaluate", fx.model, fx.corpus, "--seed", "-1"], 2, r"--seed: expected a non-negative integer seed"),
    *_model_cases("evaluate", ["missing", "truncated_npz", "pickle_npz", "version"], subs=("missing",)),
    *_corpus_cases("evaluate", ["missing", "truncated", "png"], ("truncated",)),
    C("evaluate/json_exists", lambda fx, d: ["evaluate", fx.model, fx.corpus, "--json", put(d / "e.json", "{}")], 1, r"e\.json: output exists; use --force"),
    C("evaluate/plot_folder_under_a_file", lambda fx, d: ["evaluate", fx.model, fx.corpus, "--json", d / "e.json", "--plot", put(d / "f.txt", "x") / "no" / "e.png"], 1, r"f\.txt/no/e\.png: output folder .*f\.txt is a file, not a folder"),
    C("evaluate/plot_unknown_format", lambda fx, d: ["evaluate", fx.model, fx.corpus, "--plot", d / "e.bmpx"], 1, r"e\.bmpx: unknown image format 'bmpx'"),
    C("evaluate/no_held_out", _corpus_arg("evaluate", _trained_only), 1, r"train\.nc: no held-out utterance"),
    C("evaluate/foreign_without_prosody", _corpus_arg("evaluate", _foreign), 1, r"foreign\.nc: utterance x0 has no prosody"),
    # ---------------------------------------------------------------- calibrate
    C("calibrate/steps_1e9", lambda fx, d: ["calibrate", fx.model, fx.corpus, "--steps", "1000000000"], 2, r"--steps: expected an integer in \[10, 1000000\], got 1000000000", sub=True),
    C("calibrate/walkers_0", lambda fx, d: ["calibrate", fx.model, fx.corpus, "--walkers", "0"], 2, r"--walkers: expected an integer in \[8, 4096\]"),
    C("calibrate/replicates_0", lambda fx, d: ["calibrate", fx.model, fx.corpus, "--replicates", "0"], 2, r"--replicates: expected an integer in \[10, 10000\]"),
    C("calibrate/emotions_unknown", lambda fx, d: ["calibrate", copy_model(fx, d), fx.corpus, "--emotions", "bored", "--steps", "10"], 1, r"--emotions: unknown emotion 'bored'", sub=True),
    *_model_cases("calibrate", ["missing", "pickle_npz", "truncated_npz", "version"], subs=("pickle_npz",)),
    *_corpus_cases("calibrate", ["missing", "truncated"], (), "--steps", "10"),
    C("calibrate/calibration_exists", lambda fx, d: ["calibrate", _with_calibration(fx, d), fx.corpus, "--steps", "10"], 1, r"m/calibration\.nc: the model already has a calibration; use --force", sub=True),
    C("calibrate/json_exists", lambda fx, d: ["calibrate", copy_model(fx, d), fx.corpus, "--json", put(d / "c.json", "{}")], 1, r"c\.json: output exists; use --force"),
    C("calibrate/model_unwritable", lambda fx, d: ["calibrate", copy_model(fx, d), fx.corpus, "--steps", "10", "--json", unwritable(d) / "c.json"], 1, r"c\.json: cannot write in"),
    C("calibrate/foreign_corpus", lambda fx, d: ["calibrate", copy_model(fx, d), _foreign(fx, d), "--steps", "10"], 1, r"foreign\.nc: holds none of the model.s training sentences"),
    # ---------------------------------------------------------------- check
    C("check/draws_0", lambda fx, d: ["check", fx.model, fx.corpus, "--draws", "0"], 2, r"--draws: expected an integer in \[10, 1000000\], got 0"),
    C("check/prior_0", lambda fx, d: ["check", fx.model, fx.corpus, "--prior", "0"], 2, r"--prior: expected a number > 0, got 0"),
    C("check/prior_negative", lambda fx, d: ["check", fx.model, fx.corpus, "--prior", "-1"], 2, r"--prior: expected a number > 0"),
    *_model_cases("check", ["missing", "raw_pickle", "truncated_npz", "version", "file"], subs=("raw_pickle",)),
    *_corpus_cases("check", ["missing", "zero_bytes", "truncated"], ("zero_bytes",)),
    C("check/json_exists", lambda fx, d: ["check", fx.model, fx.corpus, "--json", put(d / "k.json", "{}")], 1, r"k\.json: output exists; use --force"),
    C("check/json_folder_under_a_file", lambda fx, d: ["check", fx.model, fx.corpus, "--json", put(d / "f.txt", "x") / "no" / "k.json"], 1, r"f\.txt/no/k\.json: output folder .*f\.txt is a file, not a folder"),
    C("check/foreign_corpus", _corpus_arg("check", _foreign), 1, r"foreign\.nc: no utterance of the model's emotions to check"),
    # ---------------------------------------------------------------- demo
    C("demo/seed_negative", lambda fx, d: ["demo", "-o", d / "demo", "--seed", "-1"], 2, r"--seed: expected a non-negative integer seed"),
    C("demo/output_is_file", lambda fx, d: ["demo", "-o", put(d / "demo", "mine")], 1, r"demo: (output )?exists and is not a folder", sub=True),
    C("demo/output_not_empty", lambda fx, d: ["demo", "-o", put(d / "demo" / "keep.txt", "x").parent], 1, r"demo: output folder exists and is not empty; use --force", sub=True),
    C("demo/output_folder_under_a_file", lambda fx, d: ["demo", "-o", put(d / "f.txt", "x") / "no" / "demo", "--corpus", fx.corpus], 1, r"f\.txt/no/demo: output folder .*f\.txt is a file, not a folder"),
    C("demo/output_unwritable", lambda fx, d: ["demo", "-o", unwritable(d) / "demo", "--corpus", fx.corpus], 1, r"demo: cannot write in"),
    *_corpus_cases("demo", ["missing", "png", "truncated", "folder"]),
]


# ----------------------------------------------------------------------------
# running and checking
# ----------------------------------------------------------------------------
@dataclasses.dataclass
class Result:
    code: int
    stdout: str
    stderr: str
    warnings: list[str]


def _run_in_process(argv: list[str]) -> Result:
    out, err = io.StringIO(), io.StringIO()
    saved = warnings.formatwarning
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.simplefilter("always")
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: usage errors and --help
            code = exc.code
        finally:
            warnings.formatwarning = saved
    for w in caught:
        # In a real process these would print as "bayeshead: warning: ..." lines; a
        # RuntimeWarning means an unhandled degenerate case.
        assert not issubclass(w.category, RuntimeWarning), f"RuntimeWarning: {w.message} ({w.filename}:{w.lineno})"
    msgs = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    return Result(int(code or 0), out.getvalue(), err.getvalue(), msgs)


def _run_subprocess(argv: list[str], limit: int | None = None) -> Result:
    def preexec():
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run(
        [sys.executable, "-m", "bayeshead", *argv], capture_output=True, text=True, timeout=300,
        preexec_fn=preexec if limit else None, env={**os.environ, "MPLBACKEND": "Agg"},
    )
    warns = [ln.split("warning:", 1)[1].strip() for ln in r.stderr.splitlines() if ln.startswith("bayeshead: warning:")]
    return Result(r.returncode, r.stdout, r.stderr, warns)


def _snapshot(*folders: Path) -> dict:
    state = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            st = p.lstat()
            # a folder's mtime moves when a temp file comes and goes: only its presence counts
            state[str(p)] = ("dir",) if p.is_dir() else (st.st_size, st.st_mtime_ns)
    return state


def _check(case: Case, res: Result, before: dict, after: dict, d: Path) -> None:
    err = res.stderr
    assert res.code == case.code, f"exit code {res.code}, expected {case.code}; stderr:\n{err}"
    assert "Traceback" not in err and '  File "' not in err, err
    if case.marker:
        assert not (d / "pwned").exists(), "a crafted pickle was executed"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if case.code == 0:
        assert not [ln for ln in lines if ": error:" in ln], err
        if case.match is not None:
            assert any(re.search(case.match, w) for w in res.warnings), f"no warning matching {case.match!r}; got {res.warnings}"
        if case.quiet:
            assert not res.warnings, f"unexpected warnings: {res.warnings}"
        return
    errors = [ln for ln in lines if ": error:" in ln]
    assert len(errors) == 1 and errors[0] == lines[-1], f"expected one error line, last:\n{err}"
    line = errors[0]
    assert re.match(r"^bayeshead( [a-z]+)*: error: ", line), line
    assert re.search(case.match, line), f"{line!r} does not match {case.match!r}"
    if case.code == 2:  # argparse: the usage block, then the error
        assert lines[0].startswith("usage: "), err
    else:
        for ln in lines[:-1]:
            assert ln.startswith(("bayeshead: warning:", "[", "split by sentence", "corpus ", "  ")), f"unexpected line {ln!r}"
    changed = {k for k in set(before) | set(after) if before.get(k) != after.get(k)}
    assert not changed, f"a failed command changed files: {sorted(changed)}"


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, fx: Fixtures, tmp_path: Path):
    d = tmp_path / "case"
    d.mkdir()
    argv = [str(a) for a in case.argv(fx, d)]
    before = _snapshot(d, fx.root)
    if case.sub or case.limit:
        res = _run_subprocess(argv, case.limit)
    else:
        res = _run_in_process(argv)
    after = _snapshot(d, fx.root)
    try:
        _check(case, res, before, after, d)
    finally:
        for p in d.rglob("*"):
            if p.is_dir():
                p.chmod(0o755)


# Outputs whose folders do not exist yet: created, as data tools do (mkdir -p).
MISSING_PARENTS = [
    ("corpus_synth", lambda fx, d: ["corpus", "synth", "-o", d / "a" / "b" / "c.nc", "--sentences", "1"], ["a/b/c.nc"]),
    ("corpus_synth_wavs", lambda fx, d: ["corpus", "synth", "-o", d / "a" / "c.nc", "--sentences", "1", "--wav-dir", d / "w" / "x"],
     ["a/c.nc", "w/x"]),
    ("analyze", lambda fx, d: ["analyze", fx.corpus, "--json", d / "j" / "t.json", "--plot", d / "p" / "q" / "t.png"],
     ["j/t.json", "p/q/t.png"]),
    ("fit", lambda fx, d: ["fit", fx.corpus, "-o", d / "m" / "n" / "model", *FIT_SMALL], ["m/n/model/model.json"]),
    ("synth", lambda fx, d: _s(fx, d)[:-1] + [d / "out" / "run1" / "take"], ["out/run1/take"]),
    ("check", lambda fx, d: ["check", fx.model, fx.corpus, "--json", d / "k" / "k.json"], ["k/k.json"]),
]


@pytest.mark.parametrize("builder, outputs", [c[1:] for c in MISSING_PARENTS], ids=[c[0] for c in MISSING_PARENTS])
def test_missing_output_folders_are_created(builder, outputs, fx, tmp_path):
    d = tmp_path / "case"
    d.mkdir()
    res = _run_in_process([str(a) for a in builder(fx, d)])
    assert res.code == 0, res.stderr
    for rel in outputs:
        assert (d / rel).exists(), f"{rel} was not written: {sorted(str(p.relative_to(d)) for p in d.rglob('*'))}"


def test_a_failed_write_removes_the_folders_it_created(tmp_path):
    from bayeshead._io import atomic_dir, atomic_path

    with pytest.raises(RuntimeError), atomic_path(tmp_path / "a" / "b" / "x.txt") as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer failed")
    with pytest.raises(RuntimeError), atomic_dir(tmp_path / "c" / "d") as tmp:
        (tmp / "f").write_text("half")
        raise RuntimeError("writer failed")
    assert not any(tmp_path.iterdir())
    # a folder that existed before is kept, only the new ones go
    (tmp_path / "a").mkdir()
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "a" / "b" / "x.txt"):
        raise RuntimeError("writer failed")
    assert [p.name for p in tmp_path.rglob("*")] == ["a"]


def test_catalogue_covers_every_command():
    per = {}
    for c in CASES:
        per.setdefault(c.id.split("/")[0], []).append(c)
    assert set(per) >= {"corpus_synth", "corpus_import", "corpus_info", "analyze", "fit", "calibrate",
                        "synth", "evaluate", "check", "demo"}
    for cmd, cases in per.items():
        assert len(cases) >= 3, cmd
        assert any(c.sub for c in cases), f"{cmd}: no case runs as a subprocess"
    assert len({c.id for c in CASES}) == len(CASES)


# ----------------------------------------------------------------------------
# atomic writes: a writer killed mid-way leaves the previous output intact
# ----------------------------------------------------------------------------
_KILLED_WRITER = r'''
import builtins, os, sys, time
from pathlib import Path

import numpy as np

mode, kind, target, source = sys.argv[1], sys.argv[2], Path(sys.argv[3]), sys.argv[4]


def stall():
    print("stalled", flush=True)
    sys.stdin.read()  # blocks until the parent SIGKILLs us (it never writes to or closes our stdin first)


def ours(file) -> bool:
    """The temp file of ``target`` or a file inside its temp folder."""
    if not isinstance(file, (str, os.PathLike)):
        return False
    p = Path(file)
    stem = "." + target.name + "."
    return p.name.startswith(stem) or (p.parent.name.startswith(stem) and p.parent.name.endswith(".tmp"))


if mode == "before_replace":  # everything written, the rename not yet done
    import bayeshead._io as bio

    real_replace = os.replace
    os.replace = lambda a, b, *x, **k: stall() if Path(b) == target else real_replace(a, b, *x, **k)
    bio._exchange = lambda a, b: stall()
elif mode == "mid_write":  # half of the first file written to disk
    real_open = builtins.open

    class Half:
        def __init__(self, fh):
            self.fh = fh

        def write(self, data):
            data = data if isinstance(data, str) else memoryview(data).cast("B")
            self.fh.write(data[: len(data) // 2])
            self.fh.flush()
            os.fsync(self.fh.fileno())
            stall()

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return self.fh.__exit__(*exc)

        def __getattr__(self, name):
            return getattr(self.fh, name)

    def patched_open(file, mode="r", *args, **kwargs):
        fh = real_open(file, mode, *args, **kwargs)
        return Half(fh) if ("w" in mode and ours(file)) else fh

    builtins.open = patched_open

if kind == "corpus":
    from bayeshead.data.corpus import Corpus, Utterance, save_corpus

    rng = np.random.default_rng(1)
    n = int(source)
    corpus = Corpus([Utterance(f"big{i}", "anger", rng.normal(size=(n, 3))) for i in range(8)])
    print("writing", flush=True)
    save_corpus(corpus, target, force=True)
else:
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    model = HeadMotionSynthesizer.load(source)
    model.alpha = 0.123  # a different model.json from the one on disk
    print("writing", flush=True)
    model.save(target, force=True)
print("done", flush=True)
'''


def _files(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _kill_writer(mode: str, kind: str, target: Path, source) -> str:
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, mode, kind, str(target), str(source)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        seen = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line.strip())
            if line.strip() == "stalled" or (mode == "race" and line.strip() == "writing"):
                break
        if mode == "race":  # kill as soon as the temp file exists, wherever the writer then is
            while proc.poll() is None and time.monotonic() < deadline:
                if any(p.name.startswith(f".{target.name}.") for p in target.parent.iterdir()):
                    break
                time.sleep(0.0005)  # polling: no portable way to wait for a file to appear
        else:
            assert seen and seen[-1] == "stalled", f"writer did not reach the stall point: {seen} {proc.stderr.read()}"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stdin.close()
        proc.stdout.close()
        proc.stderr.close()
    return "killed" if proc.returncode == -signal.SIGKILL else "finished"


@pytest.mark.parametrize("mode", ["mid_write", "before_replace"])
def test_killed_corpus_writer_leaves_previous_file_intact(mode, fx, tmp_path):
    from bayeshead.data.corpus import load_corpus

    target = tmp_path / "c.nc"
    shutil.copy(fx.corpus, target)
    before = target.read_bytes()
    assert _kill_writer(mode, "corpus", target, 20_000) == "killed"
    assert target.read_bytes() == before
    assert load_corpus(target) == load_corpus(fx.corpus)
    left = [p.name for p in tmp_path.iterdir() if p.name != "c.nc"]
    assert all(name.startswith(".c.nc.") for name in left), left  # only the killed writer's hidden temp file


@pytest.mark.parametrize("mode", ["mid_write", "before_replace"])
def test_killed_model_writer_leaves_previous_folder_intact(mode, fx, tmp_path):
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    target = tmp_path / "m"
    shutil.copytree(fx.model, target)
    before = _files(target)
    assert _kill_writer(mode, "model", target, fx.model) == "killed"
    assert _files(target) == before
    HeadMotionSynthesizer.load(target)
    left = [p.name for p in tmp_path.iterdir() if p.name != "m"]
    assert all(name.startswith(".m.") for name in left), left


def test_writer_killed_at_a_random_moment_leaves_a_complete_file(fx, tmp_path):
    """No patching: SIGKILL a writer of a ~30 MB corpus as soon as its temp file appears.
    Whether the kill lands mid-write or after the rename, the file is complete: old or new."""
    from bayeshead.data.corpus import load_corpus

    target = tmp_path / "c.nc"
    shutil.copy(fx.corpus, target)
    before = target.read_bytes()
    outcome = _kill_writer("race", "corpus", target, 400_000)
    if target.read_bytes() != before:
        assert outcome == "finished" or len(load_corpus(target)) == 8  # the new corpus, whole
    else:
        assert load_corpus(target) == load_corpus(fx.corpus)
