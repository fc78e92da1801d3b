"""Scaling: fit time and peak memory against corpus size, synthesis time against speech length.

Fit: a fresh process per size (``_scaling_child.py``) generates a corpus of
160, 320, 640 and 1280 sentences (4 emotions) and fits the whole
:class:`HeadMotionSynthesizer` (codebook, HMMs, bigram); it reports the fit
time and its own peak resident memory (``VmHWM``, which includes the
interpreter, numpy, torch and pomegranate: about the RSS after imports
shown in the details). Synthesis: MAP synthesis from features of 1, 10 and
60 minutes of prosody with the demo model, in this process.

The exponent ``p`` is the least-squares slope of log time on log size;
``p <= 1.1`` means linear in practice. Fit times depend on the EM iteration
counts, which vary with the data, so the fit exponent is noisier than the
synthesis one.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from _common import Context, Section, at_most, best_of, power_law_exponent
from _corpus import long_prosody, shared_demo_model

CHILD = Path(__file__).with_name("_scaling_child.py")
EMOTION = "happiness"
PAPER_SENTENCES = 640
RSS_MAX_GB = 1.5


def _fits_in_children(per_emotion: list[int], seed: int, max_iter: int, *, parallel: bool, timeout: float) -> list[dict]:
    """One child process per size; in parallel only in quick mode, where the times do not matter."""
    def start(n):
        return subprocess.Popen(
            [sys.executable, str(CHILD), str(n), str(seed), str(max_iter)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )

    def finish(n, proc):
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise RuntimeError(f"scaling fit of {4 * n} sentences took more than {timeout:g} s") from None
        if proc.returncode != 0:
            tail = (err or "").strip().splitlines()[-3:]
            raise RuntimeError(f"scaling fit of {4 * n} sentences failed (exit {proc.returncode}): {' | '.join(tail)}")
        return json.loads(out.strip().splitlines()[-1])

    if parallel:
        procs = [(n, start(n)) for n in per_emotion]
        return [finish(n, p) for n, p in procs]
    return [finish(n, start(n)) for n in per_emotion]


def run(ctx: Context) -> Section:
    if ctx.quick:
        per_emotion, max_iter, minutes = [1, 2], 3, [0.25, 0.5, 1.0]
    else:
        per_emotion, max_iter, minutes = [40, 80, 160, 320], 100, [1.0, 10.0, 60.0]
    fits = _fits_in_children(per_emotion, ctx.seed, max_iter, parallel=ctx.quick, timeout=900)
    for r in fits:
        ctx.log(f"  fit {r['sentences']} sentences: {r['fit_seconds']:.1f} s, peak RSS {r['peak_rss_bytes'] / 1e9:.2f} GB")
    p_fit = power_law_exponent([f["sentences"] for f in fits], [f["fit_seconds"] for f in fits])
    ref = next((f for f in fits if f["sentences"] == PAPER_SENTENCES), fits[-1])

    model, train, _, _ = shared_demo_model(ctx)
    synth = []
    for m in minutes:
        prosody = long_prosody(train, 60.0 * m, emotion=EMOTION)
        t = best_of(lambda: model.synthesize(prosody, EMOTION, rng=0), repeats=5 if m < 30 else 2, warmup=1 if m < 30 else 0)
        synth.append(dict(t.to_json(), minutes=m))
        ctx.log(f"  synthesis of {m:g} min: {t.best:.3f} s")
    p_syn = power_law_exponent([s["minutes"] for s in synth], [s["best_s"] for s in synth])

    quick_note = "quick mode: tiny sizes" if ctx.quick else ""
    sizes = "-".join(str(f["sentences"]) for f in fits)
    targets = [
        at_most(f"Fit time scaling exponent ({sizes} sentences)", p_fit, 1.1, "", quick_note),
        at_most(f"Synthesis time scaling exponent ({'-'.join(f'{m:g}' for m in minutes)} min)", p_syn, 1.1, "",
                quick_note),
        at_most(f"Peak RSS of the {ref['sentences']}-sentence fit", ref["peak_rss_bytes"] / 1e9, RSS_MAX_GB, "GB",
                quick_note),
    ]
    details = {
        "fit": fits,
        "fit_exponent": p_fit,
        "fit_max_iter": max_iter,
        "synthesis": synth,
        "synthesis_exponent": p_syn,
        "memory_unit": "bytes; GB in the targets means 1e9 bytes",
    }
    return Section("scaling", targets, details)
