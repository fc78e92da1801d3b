"""Synthesis speed: real-time factors of the MAP synthesizer and the cost of posterior takes.

The model is the demo model (fitted once per run on the shipped corpus,
split like the CLI). Long inputs are corpus utterances concatenated:

- from features: ``model.synthesize(prosody, emotion)`` on 10 minutes of
  60 Hz prosody (normalised with its own statistics, the unknown-speaker
  path), real-time factor = seconds of head motion / seconds of compute;
- from a WAV: ``model.synthesize_wav(path, emotion)`` on a 10-minute WAV
  written from the same prosody with :mod:`bayeshead.synthetic.audio`
  (Praat pitch, energy, then the same synthesis);
- takes: ``model.sample(prosody, emotion, 100, rng=0)`` (posterior paths by
  forward filtering, backward sampling) for one ~3 s sentence.

The stage breakdown (emissions, Viterbi, trajectory; Praat prosody for the
WAV) says where the time goes.
"""
from __future__ import annotations

import time

from _common import Context, Section, at_least, at_most, best_of
from _corpus import long_prosody, long_wav, shared_demo_model

from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE

EMOTION = "happiness"
N_TAKES = 100


def _breakdown(model, prosody) -> dict:
    """Seconds of each stage of one MAP synthesis of ``prosody`` (single calls, warm)."""
    from bayeshead.models.composite import upsample_path
    from bayeshead.synthesis.trajectory import synthesize_trajectory

    t0 = time.perf_counter()
    em = model.emission_log_likelihood(prosody, EMOTION)
    t1 = time.perf_counter()
    dec = model.composite(EMOTION).viterbi(em)
    t2 = time.perf_counter()
    path = upsample_path(dec.clusters, 2 * dec.clusters.shape[0])
    synthesize_trajectory(path, model.means_, model.covariances_, alpha=model.alpha, step=model.key_step_, rng=0)
    t3 = time.perf_counter()
    return {"emissions_s": t1 - t0, "viterbi_s": t2 - t1, "trajectory_s": t3 - t2}


def run(ctx: Context) -> Section:
    from bayeshead.features.prosody import extract_prosody

    model, train, test, fit_seconds = shared_demo_model(ctx)
    minutes = 1.0 if ctx.quick else 10.0
    seconds = 60.0 * minutes
    prosody = long_prosody(train, seconds, emotion=EMOTION)
    reps = 3 if ctx.quick else 5

    feat = best_of(lambda: model.synthesize(prosody, EMOTION, rng=0), repeats=reps, warmup=1)
    rtf_feat = seconds / feat.best
    stages = _breakdown(model, prosody)

    wav_seconds = 20.0 if ctx.quick else seconds
    wav = ctx.workdir / "long.wav"
    short = ctx.workdir / "short.wav"
    t0 = time.perf_counter()
    wav_len = long_wav(train, wav_seconds, wav, emotion=EMOTION, seed=ctx.seed)
    long_wav(train, 3.0, short, emotion=EMOTION, seed=ctx.seed)
    t_write = time.perf_counter() - t0
    wav_t = best_of(lambda: model.synthesize_wav(wav, EMOTION, rng=0), repeats=1 if ctx.quick else 2, warmup=0)
    warm = best_of(lambda: model.synthesize_wav(short, EMOTION, rng=0), repeats=1, warmup=0)
    t0 = time.perf_counter()
    extract_prosody(wav)
    t_praat = time.perf_counter() - t0
    rtf_wav = wav_len / wav_t.best

    utt = min((u for u in test if u.emotion == EMOTION), key=lambda u: abs(u.duration - 3.0))
    takes = best_of(lambda: model.sample(utt.prosody, EMOTION, N_TAKES, rng=0), repeats=reps, warmup=1)

    quick_note = "quick mode: shorter input than the target's" if ctx.quick else ""
    targets = [
        at_least(f"Synthesis from features ({minutes:g} min, MAP): real-time factor", rtf_feat, 1000.0, "x", quick_note),
        at_least(f"Synthesis from WAV incl. Praat ({wav_len / 60:.3g} min): real-time factor", rtf_wav, 100.0, "x",
                 quick_note),
        at_most(f"{N_TAKES} posterior takes of a {utt.duration:.1f} s sentence", takes.best, 1.0, "s"),
    ]
    details = {
        "emotion": EMOTION,
        "demo_model_fit_seconds": fit_seconds,
        "demo_model_training_utterances": len(train),
        "features": dict(feat.to_json(), seconds_of_speech=seconds, prosody_frames=int(prosody.shape[0]),
                         stages_s=stages),
        "wav": dict(wav_t.to_json(), seconds_of_speech=wav_len, praat_prosody_s=t_praat,
                    warmup_3s_wav_s=warm.best, write_seconds=t_write),
        "takes": dict(takes.to_json(), sentence=utt.utterance_id, sentence_seconds=utt.duration,
                      motion_frames=int(round(utt.prosody.shape[0] * MOTION_RATE / PROSODY_RATE))),
    }
    return Section("synthesis", targets, details)
