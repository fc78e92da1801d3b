"""Decoding: MAP path on the composite HMM, bayeshead's structured Viterbi against hmmlearn's.

bayeshead: :meth:`bayeshead.models.composite.CompositeHMM.viterbi` (numba,
O(K S^2 + K^2) per frame). hmmlearn: its compiled ``_hmmc.viterbi`` on the
equivalent dense HMM (:meth:`CompositeHMM.dense`, O((K S)^2) per frame), with
the same emission log-likelihoods, so only the recursion is timed. The
composite is the demo model's (K = 16, S = 2) and the emissions those of 10
minutes of corpus prosody (T = 36000 frames at 60 Hz).
"""
from __future__ import annotations

import numpy as np

from _common import Context, Section, at_least, best_of
from _corpus import long_prosody, shared_demo_model

EMOTION = "happiness"


def run(ctx: Context) -> Section:
    from hmmlearn import _hmmc

    model, train, _, _ = shared_demo_model(ctx)
    seconds = 60.0 if ctx.quick else 600.0
    prosody = long_prosody(train, seconds, emotion=EMOTION)
    em = model.emission_log_likelihood(prosody, EMOTION)
    comp = model.composite(EMOTION)
    T, K, S = em.shape
    log_start, log_trans = comp.dense()
    start, trans = np.exp(log_start), np.exp(log_trans)  # _hmmc.viterbi takes probabilities, logs them itself
    frames = np.ascontiguousarray(em.reshape(T, K * S))

    repeats = 3 if ctx.quick else 7
    ours = best_of(lambda: comp.viterbi(em), repeats=repeats, warmup=1)
    theirs = best_of(lambda: _hmmc.viterbi(start, trans, frames), repeats=repeats, warmup=1)
    dec = comp.viterbi(em)
    h_logprob, h_states = _hmmc.viterbi(start, trans, frames)
    differ = int(np.count_nonzero(dec.states != h_states))
    speed = theirs.best / ours.best
    targets = [
        at_least(f"Decoding (T={T}, K={K}, S={S}): speed vs hmmlearn Viterbi", speed, 1.0, "x"),
        at_least(
            "Decoding: path identical to hmmlearn's (1 = yes)", float(differ == 0), 1.0, "",
            "" if differ == 0 else f"{differ} of {T} frames differ",
        ),
    ]
    details = {
        "frames": T,
        "clusters": K,
        "sub_states": S,
        "emotion": EMOTION,
        "bayeshead": ours.to_json(),
        "hmmlearn": theirs.to_json(),
        "frames_per_second_bayeshead": T / ours.best,
        "paths_identical": differ == 0,
        "frames_differing": differ,
        "log_prob_bayeshead": dec.log_prob,
        "log_prob_hmmlearn": float(h_logprob),
        "note": "warm-up call (numba compilation or cache load) excluded: see warmup_s",
    }
    return Section("decoding", targets, details)
