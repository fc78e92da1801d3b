"""Delay, agreement with the offline synthesis, and cost of the live stream (bayeshead.live).

usage::

    python benchmarks/bench_live.py                        # all measurements (~6 min on one core)
    python benchmarks/bench_live.py --quick                # fewer sentences, 3 min of audio for memory
    python benchmarks/bench_live.py --model DIR --output benchmarks
    python benchmarks/bench_live.py --praat-frames 1          # one 60 Hz frame per Praat run

Without ``--model`` the default synthesizer is fitted on the training split of
the shipped corpus (seed 0, about 40 s) and saved in a temporary folder.

Quality: held-out sentences of the shipped synthetic corpus rendered as speech
(:func:`bayeshead.synthetic.audio.write_corpus_wavs`) plus the shipped CREMA-D
clips, alpha = 0 on both sides; first canonical correlation of the live output
with the offline ``model.synthesize_wav`` output per sentence (median), and the
relative deviation of the Table I statistics (per-sentence means), for
lookaheads 0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0 s; and at the default lookahead
on all 40 held-out sentences (``--quick``: 4), without and with the stream
compensation (:mod:`bayeshead.live.compensation`) measured on 30 training
sentences per emotion rendered the same way (``--quick``: 2). Delay: the declared
``stream.delay`` and the largest measured lag (audio pushed so far minus the
time of a pose output) over 10 ms blocks. Cost: the compute time of every
10 ms block (160 samples at 16 kHz) on one core, median and p99; memory: peak
RSS of a child process streaming 30 minutes (``--quick``: 3) of audio.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
LOOKAHEADS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
STREAM_OPTIONS: dict = {}
"""Options of every stream the benchmark runs (``--praat-frames``)."""


def _pin():
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _split_speech(part: str, pick, folder: Path) -> list[tuple[Path, str]]:
    """Utterances of the shipped corpus's "train" or "test" split rendered as speech: ``pick(split)`` gives their ids."""
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthetic.audio import write_corpus_wavs

    train, test = load_demo_corpus()[0].split(test_fraction=0.25, rng=0)
    split = train if part == "train" else test
    out = write_corpus_wavs(split.select(ids=pick(split)), folder, rng=0, force=True)
    return [(Path(u.audio), u.emotion) for u in out]


def _wavs(n_synth: int, folder: Path) -> list[tuple[Path, str]]:
    """The first ``n_synth`` held-out sentences rendered as speech, and the shipped CREMA-D clips."""
    items = _split_speech("test", lambda test: [u.utterance_id for u in list(test)[:n_synth]], folder)
    emo = {"ANG": "anger", "HAP": "happiness", "NEU": "neutral", "SAD": "sadness"}
    for wav in sorted((REPO / "tests" / "data" / "crema_d" / "speech").glob("*.wav")):
        e = emo.get(wav.stem.split("_")[2])
        if e:
            items.append((wav, e))
    return items


def _train_wavs(n_per_emotion: int, folder: Path) -> list[tuple[Path, str]]:
    """Training sentences of the shipped corpus rendered as speech, ``n_per_emotion`` per emotion."""
    return _split_speech(
        "train", lambda train: [u.utterance_id for e in train.emotions for u in list(train.select(emotion=e))[:n_per_emotion]],
        folder,
    )


def _live(model, wav, emotion, lookahead, compensation=None):
    from bayeshead.features.audio import load_audio
    from bayeshead.live import HeadMotionStream, Poses

    a = load_audio(wav)
    s = HeadMotionStream(model, emotion, sample_rate=a.sample_rate, lookahead=lookahead, alpha=0.0, rng=0, **STREAM_OPTIONS,
                         compensation=compensation)
    hop = a.sample_rate // 100
    parts = [s.push(a.samples[i : i + hop]) for i in range(0, a.n_samples, hop)]
    parts.append(s.flush())
    return Poses.concatenate(parts).angles


GROUPS = ("held_out", "crema_d")
"""Held-out sentences of the shipped corpus (the speaker the model was trained on), CREMA-D clips (unseen speakers)."""


def _group(wav: Path) -> str:
    return "crema_d" if "crema_d" in Path(wav).parts else "held_out"


def quality(model, items, *, lookaheads=None, compensation=None) -> dict:
    from bayeshead.analysis.cca import first_canonical_correlation
    from bayeshead.analysis.statistics import per_sentence_statistics

    offline = [model.synthesize_wav(w, e, alpha=0.0, rng=0).angles for w, e in items]
    ref = {k: np.nanmean(v) for k, v in per_sentence_statistics(offline).items() if k != "n_frames"}
    groups = np.array([_group(w) for w, _ in items])
    rows = []
    for la in LOOKAHEADS if lookaheads is None else lookaheads:
        live = [_live(model, w, e, la, compensation) for w, e in items]
        cca = np.array([first_canonical_correlation(a, b) for a, b in zip(live, offline)])
        st = {k: np.nanmean(v) for k, v in per_sentence_statistics(live).items() if k != "n_frames"}
        dev = {k: float((st[k] - ref[k]) / ref[k]) for k in ref}
        row = {"lookahead_s": la, "cca_median": float(np.median(cca)), "cca_min": float(np.min(cca)),
               "table1_rel_dev": dev, "table1_max_abs_dev": float(max(abs(v) for v in dev.values()))}
        for g in GROUPS:
            v = cca[groups == g]
            if v.size:
                pick = np.flatnonzero(groups == g)
                gref = {k: np.nanmean(x) for k, x in per_sentence_statistics([offline[i] for i in pick]).items() if k != "n_frames"}
                gst = {k: np.nanmean(x) for k, x in per_sentence_statistics([live[i] for i in pick]).items() if k != "n_frames"}
                gdev = {k: float((gst[k] - gref[k]) / gref[k]) for k in gref}
                row[g] = {"n": int(v.size), "cca_median": float(np.median(v)), "cca_mean": float(np.mean(v)),
                          "cca_min": float(np.min(v)), "table1_rel_dev": gdev,
                          "table1_max_abs_dev": float(max(abs(x) for x in gdev.values()))}
        rows.append(row)
        per_group = "  ".join(f"{g} median {row[g]['cca_median']:.3f} mean {row[g]['cca_mean']:.3f} "
                              f"Table I {100 * row[g]['table1_max_abs_dev']:.0f} %" for g in GROUPS if g in row)
        print(f"  lookahead {la:4.2f} s  CCA median {row['cca_median']:.3f}  min {row['cca_min']:.3f}  ({per_group})  "
              f"Table I max |dev| {100 * row['table1_max_abs_dev']:.1f} %", flush=True)
    return {"n_sentences": len(items), "rows": rows}


def cost(model, seconds: float, segments: int = 5) -> dict:
    """Compute time of every 10 ms block of ``seconds`` of audio; the means of ``segments`` equal stretches too.

    The machines these run on slow down and speed up by tens of percent over minutes (other guests on the
    host); the stretches show how much, and the best one what the code costs when nothing else runs.
    """
    from bayeshead.features.audio import load_audio
    from bayeshead.live import HeadMotionStream

    a = load_audio(REPO / "tests" / "data" / "crema_d" / "speech" / "1002_DFA_NEU_XX.wav")
    x = np.tile(a.samples, int(np.ceil(seconds / a.duration)))[: int(seconds * a.sample_rate)]
    s = HeadMotionStream(model, "neutral", sample_rate=a.sample_rate, rng=0, **STREAM_OPTIONS)
    s.push(x[:1600])  # warm up (numba, Praat)
    times, lag = [], 0.0
    for i in range(1600, x.size, 160):
        t0 = time.perf_counter()
        p = s.push(x[i : i + 160])
        times.append(time.perf_counter() - t0)
        if len(p):
            lag = max(lag, float((min(i + 160, x.size) / a.sample_rate - p.times).max()))
    s.flush()
    ms = np.array(times) * 1e3
    seg = np.array([float(np.mean(c)) for c in np.array_split(ms, max(1, min(segments, ms.size)))])
    return {"blocks": int(ms.size), "mean_ms": float(np.mean(ms)), "median_ms": float(np.median(ms)),
            "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()), "delay_s": s.delay,
            "measured_max_lag_s": lag, "lookahead_s": s.lookahead, "streams_per_core": float(10.0 / np.mean(ms)),
            "segment_mean_ms": seg.tolist(), "streams_per_core_segments": (10.0 / seg).tolist()}


def _peak_rss() -> int:
    """Peak RSS of this process image (VmHWM): ru_maxrss would carry the forking parent's peak over exec."""
    from _common import peak_rss_bytes

    peak = peak_rss_bytes()
    return peak if peak is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _memory_child(model_dir: str, seconds: float) -> None:
    _pin()
    from bayeshead.features.audio import load_audio
    from bayeshead.live import HeadMotionStream
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    model = HeadMotionSynthesizer.load(model_dir)
    a = load_audio(REPO / "tests" / "data" / "crema_d" / "speech" / "1002_DFA_NEU_XX.wav")
    s = HeadMotionStream(model, "neutral", sample_rate=a.sample_rate, rng=0, **STREAM_OPTIONS)
    n, block, pos, frames = int(seconds * a.sample_rate), 1600, 0, 0
    rss_early = None
    while pos < n:
        i = pos % a.n_samples
        chunk = a.samples[i : i + block]
        frames += len(s.push(chunk))
        pos += chunk.size
        if rss_early is None and pos > 60 * a.sample_rate:
            rss_early = _peak_rss()
    frames += len(s.flush())
    print(json.dumps({"seconds": seconds, "frames": frames, "rss_after_60s_bytes": rss_early,
                      "max_rss_bytes": _peak_rss()}))


def figure(q: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    la = [r["lookahead_s"] for r in q["rows"]]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(la, [r["cca_median"] for r in q["rows"]], "o-", label="median, all")
    ax.plot(la, [r["cca_min"] for r in q["rows"]], "s--", label="min, all")
    for g, style, name in zip(GROUPS, ("^-", "v-"), ("held-out sentences", "CREMA-D (unseen speakers)")):
        if all(g in r for r in q["rows"]):
            ax.plot(la, [r[g]["cca_median"] for r in q["rows"]], style, label=f"median, {name}")
    ax.axhline(0.9, color="grey", lw=0.8)
    ax.set_xlabel("lookahead (s)")
    ax.set_ylabel("1st canonical correlation\nlive vs offline (alpha = 0)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/bench_live.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default=None, help="a model folder (bayeshead fit); default: fit the default model")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--output", type=Path, default=HERE, help="folder of live_results.json and live_quality.png (default benchmarks/)")
    p.add_argument("--praat-frames", type=int, choices=(1, 2), default=None,
                   help="the streams' 60 Hz frames per Praat run (default: the stream's default)")
    p.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.praat_frames is not None:
        STREAM_OPTIONS["praat_frames"] = args.praat_frames
    if args.child:
        _memory_child(args.child[0], float(args.child[1]))
        return 0
    _pin()
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    keep = tempfile.TemporaryDirectory()
    if args.model is None:
        from bayeshead.demo import load_demo_corpus

        train, _ = load_demo_corpus()[0].split(test_fraction=0.25, rng=0)
        print(f"fitting the default model on {len(train)} training utterances of the shipped corpus", flush=True)
        args.model = str(Path(keep.name) / "model")
        HeadMotionSynthesizer(rng=0).fit(train).save(args.model)
    model = HeadMotionSynthesizer.load(args.model)
    out = {"model": args.model, "stream_options": dict(STREAM_OPTIONS)}
    with tempfile.TemporaryDirectory() as tmp:
        items = _wavs(4 if args.quick else 12, Path(tmp))
        print(f"quality on {len(items)} sentences")
        out["quality"] = quality(model, items)
        # the amplitude compensation (bayeshead compensate), measured on training sentences at the default lookahead
        from bayeshead.live import fit_compensation
        from bayeshead.live.stream import stream_lag

        n_train = 2 if args.quick else 30
        comp = fit_compensation(model, _train_wavs(n_train, Path(tmp) / "train"), **STREAM_OPTIONS)
        la = stream_lag(model, 16000)[0] / 60.0
        every = _wavs(4 if args.quick else 40, Path(tmp) / "all")  # all 40 held-out sentences: 12 say too little
        print(f"default lookahead on {len(every)} sentences, without and with the stream compensation measured on "
              f"{n_train} training sentences per emotion:")
        out["compensated"] = {"n_train_per_emotion": n_train, "gains": {e: g.tolist() for e, g in comp.gains.items()},
                              "plain": quality(model, every, lookaheads=(la,)),
                              "compensated": quality(model, every, lookaheads=(la,), compensation=comp)}
    out["cost"] = cost(model, 20.0 if args.quick else 120.0)
    c = out["cost"]
    per = c["streams_per_core_segments"]
    print(f"cost per 10 ms block: mean {c['mean_ms']:.3f} ms  median {c['median_ms']:.3f} ms  p99 {c['p99_ms']:.3f} ms  "
          f"max {c['max_ms']:.2f} ms (about {c['streams_per_core']:.0f} streams per core; over {len(per)} stretches "
          f"{min(per):.0f}-{max(per):.0f}; target p99 <= 2 ms, >= 50 streams)")
    print(f"delay: declared {c['delay_s'] * 1e3:.1f} ms, measured max lag {c['measured_max_lag_s'] * 1e3:.1f} ms "
          f"(lookahead {c['lookahead_s']:.3f} s; target <= 250 ms)")
    secs = 180.0 if args.quick else 1800.0
    frames = [] if args.praat_frames is None else ["--praat-frames", str(args.praat_frames)]
    res = subprocess.run([sys.executable, __file__, "--model", args.model, *frames, "--child", args.model, str(secs)],
                         capture_output=True, text=True, check=True)
    out["memory"] = json.loads(res.stdout.strip().splitlines()[-1])
    m = out["memory"]
    print(f"memory: {secs / 60:.0f} min of audio, {m['frames']} frames, peak RSS {m['max_rss_bytes'] / 1e6:.0f} MB "
          f"(after 60 s: {m['rss_after_60s_bytes'] / 1e6:.0f} MB; target 200 MB)")
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "live_results.json").write_text(json.dumps(out, indent=2))
    figure(out["quality"], args.output / "live_quality.png")
    print(f"wrote {args.output / 'live_results.json'} and live_quality.png")
    keep.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
