# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.7
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 3. Sampling takes: several plausible head motions for one sentence
#
# An animator rarely wants *the* head motion of a sentence; they want a few
# good takes to choose from. bayeshead draws takes from the posterior
# predictive of head motion given the speech and the emotion
# (`model.sample`): a cluster path by forward filtering, backward sampling on
# the composite HMM, fresh colored noise, key-points and SQUAD smoothing.
#
# This notebook
#
# 1. draws several takes of one held-out sentence in each emotion;
# 2. checks that each take still looks like the emotion (its statistics
#    against the corpus spread of those statistics across sentences);
# 3. trades diversity against fidelity with the sampling temperature, and
#    compares with the paper's MAP output;
# 4. renders one sentence with every emotion's model (the paper's mismatch
#    experiment, Sec. VII, with dynamic time warping);
# 5. previews a take on a 3-D head and exports takes to BVH and CSV.
#
# The model is fitted with at most 20 Baum-Welch iterations to keep the
# notebook quick (`bayeshead fit` uses 100). All randomness comes from one
# seeded generator, so the notebook gives the same takes every time.

# %%
from pathlib import Path

CORPUS = Path("../data_synthetic/corpus.nc")
SEED = 2007

# %%
# %matplotlib inline
import shutil
import tempfile

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Image, display

from bayeshead import load_corpus
from bayeshead.analysis import motion_coefficient, per_sentence_statistics
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE
from bayeshead.data.motion_io import read_motion
from bayeshead.evaluation.dtw import dtw_align, warp_motion
from bayeshead.evaluation.plots import plot_takes
from bayeshead.evaluation.preview import render_preview, render_strip
from bayeshead.synthesis.export import write_takes
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

COLOURS = {"neutral": "#999999", "sadness": "#0072B2", "happiness": "#E69F00", "anger": "#D55E00"}
rng = np.random.default_rng(SEED)  # every random step below draws from this one stream

corpus = load_corpus(CORPUS)
train, test = corpus.split(test_fraction=0.25, rng=SEED)  # by sentence: all renditions on one side
model = HeadMotionSynthesizer(max_iter=20, rng=SEED).fit(train)
emotions = model.emotions_

# one held-out sentence spoken in every emotion
renditions = {}
for u in test:
    renditions.setdefault(u.sentence, {})[u.emotion] = u
sentence = next(s for s, d in renditions.items() if len(d) == len(emotions))
utt = renditions[sentence]
print(f"sentence {sentence!r}: " + ", ".join(f"{e} {utt[e].duration:.2f} s" for e in emotions))

# %% [markdown]
# ## 1. Several takes per emotion
#
# Eight takes of the sentence in each emotion, each from that emotion's own
# recording (its prosody). `speaker=` selects the training speaker's
# normalisation of the prosody; `n_frames=` makes the take exactly as long
# as the recording.

# %%
N_TAKES = 8


def takes_of(u, emotion=None, n=N_TAKES, **options):
    return model.sample(u.prosody, emotion or u.emotion, n, rng=rng, speaker=u.speaker,
                        n_frames=u.motion.shape[0], **options)


takes = {e: takes_of(utt[e]) for e in emotions}
display(plot_takes(takes["anger"], original=utt["anger"].motion,
                   title=f"{N_TAKES} takes of {utt['anger'].utterance_id} with their 90 % pointwise band"))

# %%
fig, axes = plt.subplots(len(emotions), 1, figsize=(9, 8), sharey=True, layout="constrained")
for ax, e in zip(axes, emotions):
    t = np.arange(takes[e].angles.shape[1]) / MOTION_RATE
    ax.plot(t, takes[e].angles[..., 0].T, color=COLOURS.get(e), lw=0.8, alpha=0.7)
    ax.plot(t, utt[e].motion[:, 0], color="k", lw=1, ls="--")
    ax.set_title(f"{e}: diversity {takes[e].diversity():.2f} deg (mean pairwise RMS distance)", fontsize=10, loc="left")
    ax.set_ylabel("pitch (deg)")
axes[-1].set_xlabel("time (s)")
fig.suptitle("Pitch of every take (dashed: the recording)")
plt.show()

# %% [markdown]
# ## 2. Does each take look like the emotion?
#
# A take should not copy the recording (it is one rendition among many);
# it should have the *statistics* of the emotion: amplitude (per-sentence
# std of each angle), range and speed within what the corpus shows from
# sentence to sentence. Boxes: the per-sentence values of the training
# sentences of each emotion; dots: the takes.

# %%
STATS = ["std_pitch", "std_yaw", "std_roll", "range_pitch", "range_yaw", "range_roll", "velocity_mean", "velocity_std"]
corpus_stats = {e: per_sentence_statistics([u.motion for u in train.select(emotion=e)]) for e in emotions}
take_stats = {e: per_sentence_statistics(list(takes[e].angles)) for e in emotions}

fig, axes = plt.subplots(2, 4, figsize=(12, 5.5), layout="constrained")
for ax, s in zip(axes.flat, STATS):
    pos = np.arange(len(emotions))
    box = ax.boxplot([corpus_stats[e][s] for e in emotions], positions=pos, widths=0.6, patch_artist=True,
                     showfliers=False)
    for patch, e in zip(box["boxes"], emotions):
        patch.set_facecolor(COLOURS.get(e, "C0"))
        patch.set_alpha(0.35)
    for k, e in enumerate(emotions):
        jitter = np.linspace(-0.15, 0.15, N_TAKES)
        ax.scatter(k + jitter, take_stats[e][s], color=COLOURS.get(e), edgecolor="k", s=16, zorder=3)
    ax.set_xticks(pos, emotions, rotation=25, fontsize=8)
    ax.set_title(s, fontsize=10)
fig.suptitle("Statistics of the takes (dots) against the corpus spread across sentences (boxes)")
plt.show()

# %% [markdown]
# A number for it, *fidelity*: the fraction of (take, statistic) pairs that
# fall inside the central 90 % of the corpus's per-sentence values for the
# emotion. Recorded sentences the model has never seen give a reference:
# real renditions, which score 0.9 on average when held-out sentences are
# like the training ones (with few held-out sentences per emotion, ten here,
# expect some scatter; a few strong renditions pull an emotion down).

# %%
def fidelity(motions, emotion):
    """Fraction of the statistics of ``motions`` inside the corpus's central 90 % for ``emotion``."""
    st = per_sentence_statistics(list(motions))
    inside = [
        (st[s] >= np.quantile(corpus_stats[emotion][s], 0.05)) & (st[s] <= np.quantile(corpus_stats[emotion][s], 0.95))
        for s in STATS
    ]
    return float(np.mean(inside))


display(pd.DataFrame(
    {
        "takes of this sentence": {e: fidelity(takes[e].angles, e) for e in emotions},
        "held-out recordings": {e: fidelity([u.motion for u in test.select(emotion=e)], e) for e in emotions},
    }
).round(2))

# %% [markdown]
# ## 3. Diversity against fidelity: the sampling temperature
#
# `temperature` tempers the speech evidence when the path is drawn:
# paths come from `P(c) p(O | c)^(1 / temperature)`. Above 1 the bigram and
# the durations weigh more and the takes spread out; below 1 the paths
# concentrate on those that fit the prosody best. `mode="map"` is the
# deterministic output: the Viterbi path (and the base pose of
# `model.synthesize`) for every take, which then differ only by the colored
# noise.
#
# For a few held-out sentences per emotion, 8 takes at each temperature:
# diversity (mean pairwise RMS distance between the takes of a sentence) and
# fidelity (as above).

# %%
TEMPERATURES = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0]
N_SENTENCES = 3
rows = []
for e in emotions:
    for u in list(test.select(emotion=e))[:N_SENTENCES]:
        settings = [("map", 1.0, dict(mode="map"))] + [("posterior", T, dict(temperature=T)) for T in TEMPERATURES]
        for mode, T, options in settings:
            tk = takes_of(u, **options)
            rows.append(dict(emotion=e, utterance=u.utterance_id, mode=mode, temperature=T,
                             diversity=tk.diversity(), fidelity=fidelity(tk.angles, e)))
sweep = pd.DataFrame(rows)
summary = sweep.groupby(["mode", "temperature"])[["diversity", "fidelity"]].mean()
display(summary.round(2))

# %%
fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
for e in emotions:
    sub = sweep[(sweep.emotion == e) & (sweep["mode"] == "posterior")].groupby("temperature")[["diversity", "fidelity"]].mean()
    ax0.plot(sub.index, sub.diversity, "o-", color=COLOURS.get(e), label=e)
    ax1.plot(sub.index, sub.fidelity, "o-", color=COLOURS.get(e), label=e)
    ax2.plot(sub.diversity, sub.fidelity, "o-", color=COLOURS.get(e), label=e)
    ref = sweep[(sweep.emotion == e) & (sweep["mode"] == "map")][["diversity", "fidelity"]].mean()
    ax0.axhline(ref.diversity, color=COLOURS.get(e), ls=":", lw=1)
    ax2.scatter(ref.diversity, ref.fidelity, marker="s", color=COLOURS.get(e), edgecolor="k", zorder=3)
for ax in (ax0, ax1):
    ax.set_xscale("log", base=2)
    ax.set_xlabel("temperature")
ax0.set_ylabel("diversity (deg)")
ax0.set_title("Diversity (dotted: MAP takes)", fontsize=10)
ax1.set_ylabel("fidelity")
ax1.set_title("Fidelity", fontsize=10)
ax2.set_xlabel("diversity (deg)")
ax2.set_ylabel("fidelity")
ax2.set_title("The trade-off (squares: MAP takes)", fontsize=10)
ax0.legend(fontsize=8)
plt.show()

# %% [markdown]
# Diversity grows with the temperature, and MAP takes (dotted, squares) are
# the least diverse of all. Fidelity need not fall as diversity rises: at
# low temperatures every take follows the same few best-fitting paths, whose
# statistics can sit at the edge of the corpus spread, while a moderate
# temperature mixes in paths with the emotion's typical transitions. Pick
# the temperature whose takes are as diverse as wanted while their fidelity
# stays near that of the held-out recordings; `bayeshead synth --mode
# posterior --temperature T` uses the same setting.

# %% [markdown]
# ### MAP against posterior sampling, path by path
#
# The cluster paths behind the takes (one row per take, colour = cluster).
# MAP takes share one path; posterior takes agree where the speech is
# unambiguous and differ elsewhere. The MAP take with one draw is exactly
# the deterministic synthesizer (`model.synthesize`), bit for bit for the
# same seed.

# %%
u = utt["anger"]
map_takes = takes_of(u, mode="map")
posterior_takes = takes_of(u, n=24)
fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(9, 4.5), sharex=True, layout="constrained",
                               gridspec_kw={"height_ratios": [N_TAKES, 24]})
extent = [0, map_takes.clusters_60.shape[1] / PROSODY_RATE]
for ax, tk, label in ((ax0, map_takes, "MAP"), (ax1, posterior_takes, "posterior (temperature 1)")):
    ax.imshow(tk.clusters_60, aspect="auto", interpolation="nearest", cmap="tab20", vmin=0, vmax=19,
              extent=[*extent, tk.n_takes, 0])
    ax.set_ylabel("take")
    ax.set_title(f"{label}: diversity {tk.diversity():.2f} deg", fontsize=10, loc="left")
ax1.set_xlabel("time (s)")
plt.show()

one = model.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=SEED)
same = model.sample(u.prosody, u.emotion, 1, rng=SEED, mode="map", speaker=u.speaker, n_frames=u.motion.shape[0])
print("sample(n_takes=1, mode='map') equals synthesize() bit for bit:", np.array_equal(one.angles, same.angles[0]))

# %% [markdown]
# ## 4. One sentence, every emotion's head motion (paper Sec. VII)
#
# The paper tested whether head motion changes the perceived emotion by
# pairing the speech of one emotion with the head motion of another. The
# renditions of a sentence differ in timing (sad speech is slower), so the
# head motion of rendition B is re-timed to the speech of rendition A by
# dynamic time warping of their prosody (`dtw_align`), and the warp is
# applied to the motion on the rotation group (`warp_motion`). Paper Fig. 8:
# the alignment path and a warped signal.

# %%
speech = "neutral"
a = utt[speech]
b = utt["sadness"] if "sadness" in utt else utt[emotions[-1]]
alignment = dtw_align(a.prosody, b.prosody)
warped = warp_motion(b.motion, alignment, n_frames=a.motion.shape[0])

fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4), layout="constrained", gridspec_kw={"width_ratios": [1, 2]})
ax0.plot(alignment.index_b / PROSODY_RATE, alignment.index_a / PROSODY_RATE, color="k")
ax0.plot([0, b.duration], [0, a.duration], color="0.6", ls=":", label="uniform stretch")
ax0.set_xlabel(f"{b.emotion} rendition (s)")
ax0.set_ylabel(f"{a.emotion} rendition (s)")
ax0.set_title(f"DTW path on the prosody (cost {alignment.distance:.0f})", fontsize=10)
ax0.legend(fontsize=8)
ax1.plot(np.arange(b.motion.shape[0]) / MOTION_RATE, b.motion[:, 0], color=COLOURS.get(b.emotion), lw=1,
         alpha=0.6, label=f"{b.emotion}, original timing")
ax1.plot(np.arange(warped.shape[0]) / MOTION_RATE, warped[:, 0], color=COLOURS.get(b.emotion), lw=1.6,
         label=f"{b.emotion}, warped to the {a.emotion} speech")
ax1.plot(np.arange(a.motion.shape[0]) / MOTION_RATE, a.motion[:, 0], color="k", lw=1, ls="--",
         label=f"{a.emotion} (matched)")
ax1.set_xlabel("time (s)")
ax1.set_ylabel("pitch (deg)")
ax1.legend(fontsize=8)
plt.show()

# %% [markdown]
# The full set for the neutral speech, two ways:
#
# - **recorded** head motion of every emotion's rendition, warped to the
#   neutral speech (the paper's stimuli);
# - **synthesized**: the neutral speech rendered directly with each
#   emotion's model (same timing, no warping needed): what bayeshead offers
#   when only the speech exists. Each is the MAP take.
#
# Warping changes the timing, not the poses visited, so the amplitude
# (motion coefficient) survives it while the speed changes with the stretch
# (the paper notes that DTW can remove some of the character of slow, sad
# speech).

# %%
n = a.motion.shape[0]
recorded = {e: warp_motion(utt[e].motion, dtw_align(a.prosody, utt[e].prosody), n_frames=n) for e in emotions}
synthesized = {e: model.synthesize(a.prosody, e, speaker=a.speaker, n_frames=n, rng=rng).angles for e in emotions}

t = np.arange(n) / MOTION_RATE
fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, sharey=True, layout="constrained")
for ax, (label, motions) in zip(axes, (("recorded, DTW-warped", recorded), ("synthesized by each model", synthesized))):
    for e in emotions:
        ax.plot(t, motions[e][:, 0] - motions[e][:, 0].mean(), color=COLOURS.get(e), lw=1.2, label=e)
    ax.set_title(f"{speech} speech, head motion {label} (mean removed)", fontsize=10, loc="left")
    ax.set_ylabel("pitch (deg)")
axes[0].legend(ncols=4, fontsize=8)
axes[-1].set_xlabel("time (s)")
plt.show()



def velocity(m):
    return per_sentence_statistics([m])["velocity_mean"][0]


display(pd.DataFrame(
    {
        e: {
            "motion coef. pitch, original": motion_coefficient([utt[e].motion])[0],
            "motion coef. pitch, warped": motion_coefficient([recorded[e]])[0],
            "velocity, original (deg/s)": velocity(utt[e].motion),
            "velocity, warped (deg/s)": velocity(recorded[e]),
            "motion coef. pitch, synthesized": motion_coefficient([synthesized[e]])[0],
            "velocity, synthesized (deg/s)": velocity(synthesized[e]),
        }
        for e in emotions
    }
).round(2))

# %% [markdown]
# ## 5. Look at a take, and take it elsewhere
#
# `render_preview` animates a stylised head (GIF, or MP4 with ffmpeg);
# `render_strip` draws a few evenly spaced frames. Positive pitch nods the
# head down, positive yaw turns the nose to the right of the image. Files go
# to a temporary folder here; pass any path in your own work.

# %%
workdir = Path(tempfile.mkdtemp(prefix="bayeshead_takes_"))
take = takes["anger"].angles[0]
gif = render_preview(take, workdir / "anger_take0.gif", fps=12, size_px=220, title=f"{utt['anger'].utterance_id}, take 0")
print(f"{gif.name}: {gif.stat().st_size / 1024:.0f} KiB")
display(Image(filename=str(gif)))

# %%
display(render_strip(take, n_frames=6, panel_px=160))

# %% [markdown]
# `write_takes` writes each take as `take_<i>.csv` (`time,pitch,yaw,roll` at
# 120 Hz, degrees) and `take_<i>.bvh` (one root joint `Head`, channels
# `Xrotation Yrotation Zrotation` = pitch, yaw, roll, 120 fps; Blender and
# Maya import it as one animated joint). Reading them back with
# bayeshead's own importer closes the loop.

# %%
written = write_takes(workdir / "anger", takes["anger"].angles)
print("\n".join(f"{p.relative_to(workdir)}  {p.stat().st_size / 1024:.0f} KiB" for p in written[:4]), "\n...")
print("".join(written[0].read_text().splitlines(keepends=True)[:4]))
print("".join(written[1].read_text().splitlines(keepends=True)[:14]))

for p in written[:2]:
    times, back = read_motion(p)
    print(f"{p.name}: {back.shape[0]} frames at {1 / np.diff(times).mean():.0f} Hz, "
          f"largest difference from the take {np.abs(back - takes['anger'].angles[0]).max():.1e} deg")

# %%
shutil.rmtree(workdir)  # remove the temporary folder

# %% [markdown]
# ## Does the motion follow the speech?
#
# `evaluate` scores the model on the held-out sentences against systems
# that ignore *this* sentence's speech (the model driven by another
# sentence's prosody, a random walk on the bigram, a still head, another
# sentence's recording) and against a plain learned map, a ridge regression
# from a window of prosody to the angles. Every metric of the protocol is
# reported as mean ± SE over the sentences, with paired differences; the
# figure shows them per emotion (see *Evaluation* in the method pages).

# %%
from bayeshead.evaluation.evaluate import evaluate
from bayeshead.evaluation.plots import plot_protocol

ev = evaluate(model, corpus, rng=SEED, n_bootstrap=100)
print(ev.protocol.format(metrics=["cca", "segments_per_second", "velocity_sd_ratio"]))
display(plot_protocol(ev.protocol, metrics=["cca", "pearson", "bas", "fd", "segments_per_second", "velocity_sd_ratio"]))
