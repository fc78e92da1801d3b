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
# # 1. Corpus analysis: the paper's Table I
#
# How does rigid head motion (pitch = nod, yaw = turn, roll = tilt) change
# with the emotion of the speech? Busso et al. (2007, Sec. IV) answer with a
# table of statistics per emotion:
#
# - the **first canonical correlation** between head motion and prosody
#   (F0, energy and their derivatives), per sentence;
# - the **motion coefficient** of each angle: the standard deviation of the
#   sentence-mean-removed angle, pooled over all frames of all sentences
#   (paper eq. 3);
# - the **range** of each angle (max - min, mean over sentences);
# - the **velocity** magnitude `|x_t - x_{t-1}| * 120` in deg/s;
# - how well the emotions can be **told apart** from head motion alone
#   (Fisher LDA on 15 sentence-level features, leave-one-out);
# - a one-way **ANOVA** (and Tukey HSD pairs) of each per-sentence statistic.
#
# This notebook computes all of it with `bayeshead.analysis.table_one` on the
# shipped synthetic corpus. To analyse **your own corpus**, import it once
# (`bayeshead corpus import manifest.csv -o my_corpus.nc`, see the README)
# and change the one path below. Nothing in this notebook is random.

# %%
from pathlib import Path

CORPUS = Path("../data_synthetic/corpus.nc")  # <- the only line to change for your own corpus

# %%
# %matplotlib inline
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from bayeshead import load_corpus
from bayeshead.analysis import plot_table_one, table_one, velocity_magnitude
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES

# One colour per emotion (Okabe-Ito, colour-blind safe), as in bayeshead's own figures.
COLOURS = {"neutral": "#999999", "sadness": "#0072B2", "happiness": "#E69F00", "anger": "#D55E00"}

corpus = load_corpus(CORPUS)
print(corpus.format_summary())

# %% [markdown]
# ## The table
#
# `table_one` returns a `TableOne`: one `EmotionRow` per emotion, the
# discriminant analysis, the ANOVAs, and every per-sentence value as an
# `xarray.Dataset` (`table.sentences`). `format()` lays it out like the paper.

# %%
table = table_one(corpus)
print(table.format())

# %% [markdown]
# The same numbers as a data frame (rows: statistics, columns: emotions),
# handy for further work or export (`table.to_json_dict()` gives the
# documented JSON that `bayeshead analyze --json` writes).

# %%
def emotion_column(row):
    col = {
        "sentences": row.n_sentences,
        "CCA head-prosody, mean": row.cca_mean,
        "CCA head-prosody, std": row.cca_std,
    }
    for stat, values in (("motion coefficient (deg)", row.motion_coefficient), ("range (deg)", row.range)):
        for angle, v in zip(ANGLE_NAMES, values):
            col[f"{stat}, {angle}"] = v
    col["velocity mean (deg/s)"] = row.velocity_mean
    col["velocity std (deg/s)"] = row.velocity_std
    col["LDA recognition (%)"] = 100 * row.lda_recognition
    return col


frame = pd.DataFrame({e: emotion_column(table[e]) for e in table.emotions})
display(frame.round(2))

# %% [markdown]
# ### Against the published values
#
# The paper's corpus (one actress, VICON markers) gave, for neutral speech,
# motion coefficients of about 3.3, 0.9 and 0.8 degrees and mean ranges of
# about 9.5, 2.3 and 2.3 degrees (pitch, yaw, roll), a first canonical
# correlation of about 0.7 in every emotion, happy and angry velocities about
# twice neutral, and 65.5 % LDA recognition (chance 25 %). These are
# second-hand values (the extracted text lost the table); the synthetic
# corpus was generated to resemble them, by a process that is *not*
# bayeshead's model (see `data_synthetic/README.md`).

# %%
neutral = table["neutral"] if "neutral" in table.emotions else None
if neutral is not None:
    velocity_ratio = {e: table[e].velocity_mean / neutral.velocity_mean for e in table.emotions}
    comparison = pd.DataFrame(
        {
            "paper (approx.)": [3.3, 0.9, 0.8, 9.5, 2.3, 2.3, 0.7, 65.5],
            "this corpus": [
                *neutral.motion_coefficient,
                *neutral.range,
                neutral.cca_mean,
                100 * table.discriminant.average,
            ],
        },
        index=[
            *(f"neutral motion coefficient, {a}" for a in ANGLE_NAMES),
            *(f"neutral range, {a}" for a in ANGLE_NAMES),
            "neutral CCA mean",
            "LDA average recognition (%)",
        ],
    )
    display(comparison.round(2))
    print("velocity relative to neutral:", {e: round(v, 2) for e, v in velocity_ratio.items()})

# %% [markdown]
# ## The overview figure
#
# `plot_table_one` draws the table as one figure (it can also save it: pass a
# path such as `"table1.png"`). Error bars: jackknife standard error of the
# motion coefficient over sentences, the standard deviation over sentences
# for the range and the CCA, over frames for the velocity.

# %%
display(plot_table_one(table))

# %% [markdown]
# ## One sentence in every emotion
#
# The corpus holds the same sentence spoken in each emotion, so the
# renditions can be laid side by side. Their lengths differ (sad speech is
# slower), and so do amplitude and speed of the head.

# %%
by_sentence = {}
for u in corpus:
    by_sentence.setdefault(u.sentence, {})[u.emotion] = u
sentence = max(by_sentence, key=lambda s: len(by_sentence[s]))  # the sentence spoken in most emotions

fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True, layout="constrained")
for e, u in by_sentence[sentence].items():
    t = np.arange(u.motion.shape[0]) / MOTION_RATE
    for d, ax in enumerate(axes):
        ax.plot(t, u.motion[:, d] - u.motion[:, d].mean(), color=COLOURS.get(e), lw=1.2, label=e)
for d, ax in enumerate(axes):
    ax.set_ylabel(f"{ANGLE_NAMES[d]} (deg)")
    ax.grid(alpha=0.3)
axes[0].legend(ncols=4, fontsize=8, loc="upper right")
axes[0].set_title(f"Sentence {sentence!r}, mean removed")
axes[-1].set_xlabel("time (s)")
plt.show()

# %% [markdown]
# ## Per-sentence distributions
#
# Table I reports means over sentences; the per-sentence values behind them
# (`table.sentences`) show how much the emotions overlap. These are the
# values the ANOVA compares.

# %%
sents = table.sentences
emotion_of = sents["emotion"].values
panels = [
    *((f"std, {a}", sents["std"].sel(angle=a).values, "deg") for a in ANGLE_NAMES),
    *((f"range, {a}", sents["range"].sel(angle=a).values, "deg") for a in ANGLE_NAMES),
    ("velocity mean", sents["velocity_mean"].values, "deg/s"),
    ("CCA head-prosody", sents["cca"].values, ""),
]
fig, axes = plt.subplots(2, 4, figsize=(12, 5.5), layout="constrained")
for ax, (title, values, unit) in zip(axes.flat, panels):
    groups = [values[(emotion_of == e) & np.isfinite(values)] for e in table.emotions]
    box = ax.boxplot(groups, patch_artist=True, widths=0.6)
    for patch, e in zip(box["boxes"], table.emotions):
        patch.set_facecolor(COLOURS.get(e, "C0"))
        patch.set_alpha(0.7)
    ax.set_xticks(np.arange(1, len(table.emotions) + 1), table.emotions, rotation=25, fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(unit)
fig.suptitle("Per-sentence statistics by emotion")
plt.show()

# %% [markdown]
# Velocity is heavy-tailed: most frames are slow, and a few fast movements
# (nods, turns) make up the mean. The per-frame distribution per emotion, on a
# logarithmic axis:

# %%
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
bins = np.logspace(-1, 3, 60)
for e in table.emotions:
    v = np.concatenate([velocity_magnitude(u.motion) for u in corpus.select(emotion=e)])
    ax.hist(v[v > 0], bins=bins, histtype="step", density=True, lw=1.5, color=COLOURS.get(e), label=e)
ax.set_xscale("log")
ax.set_xlabel("velocity magnitude (deg/s)")
ax.set_ylabel("density")
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## Can head motion alone tell the emotions apart?
#
# The discriminant analysis uses the mean, std, range, max and min of each
# angle per sentence (15 features), Fisher LDA, leave-one-out (each sentence
# is classified by a discriminant trained on all the others). The confusion
# matrix (rows: true emotion, columns: predicted):

# %%
disc = table.discriminant
confusion = pd.DataFrame(disc.confusion, index=disc.labels, columns=disc.labels).astype("Int64")  # NaN rows: not analysed
confusion.index.name, confusion.columns.name = "true", "predicted"
display(confusion)
print(f"average recognition {100 * disc.average:.1f} % (chance {100 / len(disc.labels):.1f} %), "
      f"accuracy {100 * disc.accuracy:.1f} %")

# %% [markdown]
# Where do the errors come from? The two leading discriminant directions,
# fitted on all sentences (for the picture only; the rates above are
# leave-one-out), show which emotions overlap.

# %%
features = sents["features"].values
n_directions = min(2, len(table.emotions) - 1)  # LDA has (number of emotions - 1) directions
projected = LinearDiscriminantAnalysis(n_components=n_directions).fit_transform(features, emotion_of)
if n_directions == 1:  # two emotions: spread the points vertically by order, for legibility
    projected = np.column_stack([projected[:, 0], np.linspace(-1, 1, len(projected))])

fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
for e in table.emotions:
    sel = emotion_of == e
    ax0.scatter(projected[sel, 0], projected[sel, 1], s=18, color=COLOURS.get(e), label=e, alpha=0.8)
ax0.set_xlabel("discriminant 1")
ax0.set_ylabel("discriminant 2" if n_directions == 2 else "(sentence order)")
ax0.legend(fontsize=8)
ax0.set_title("Sentences in the discriminant plane")
fractions = disc.confusion / disc.confusion.sum(axis=1, keepdims=True)
im = ax1.imshow(fractions, vmin=0, vmax=1, cmap="Blues")
for i in range(len(disc.labels)):
    for j in range(len(disc.labels)):
        ax1.text(j, i, f"{fractions[i, j]:.2f}", ha="center", va="center",
                 color="white" if fractions[i, j] > 0.6 else "black")
ax1.set_xticks(range(len(disc.labels)), disc.labels, rotation=25)
ax1.set_yticks(range(len(disc.labels)), disc.labels)
ax1.set_xlabel("predicted")
ax1.set_ylabel("true")
ax1.set_title("Leave-one-out confusion (row fractions)")
fig.colorbar(im, ax=ax1, shrink=0.8)
plt.show()

# %% [markdown]
# ## ANOVA across emotions
#
# One-way ANOVA of each per-sentence statistic, and Tukey's HSD for every
# pair of emotions (family-wise 95 % intervals of the difference of means).

# %%
anova = pd.DataFrame.from_dict(
    {
        name: {
            "F": c.F,
            "p": c.p,
            "pairs with p < 0.05": ", ".join(f"{t.a}-{t.b}" for t in c.pairs if np.isfinite(t.p) and t.p < 0.05) or "-",
        }
        for name, c in table.anova.items()
    },
    orient="index",
)
display(anova.style.format({"F": "{:.2f}", "p": "{:.2g}"}))

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), layout="constrained")
for ax, name in zip(axes, ("velocity_mean", "std_pitch")):
    pairs = table.anova[name].pairs
    y = np.arange(len(pairs))
    diff = np.array([t.diff for t in pairs])
    low = np.array([t.ci_low for t in pairs])
    high = np.array([t.ci_high for t in pairs])
    significant = np.array([np.isfinite(t.p) and t.p < 0.05 for t in pairs])
    ax.errorbar(diff, y, xerr=[diff - low, high - diff], fmt="o", color="k", ecolor="0.5", capsize=3)
    ax.scatter(diff[significant], y[significant], color="C3", zorder=3, label="p < 0.05")
    ax.axvline(0, color="k", lw=0.8, ls="--")
    ax.set_yticks(y, [f"{t.a} - {t.b}" for t in pairs], fontsize=8)
    ax.set_title(f"Tukey HSD: {name}", fontsize=10)
    ax.set_xlabel("difference of means")
    ax.legend(fontsize=8, loc="lower right")
plt.show()

# %% [markdown]
# ## What could not be computed
#
# Anything undefined (a statistic without prosody, an emotion with a single
# sentence, ...) is NaN in the table with a note, never an exception. On your
# own corpus, read these first.

# %%
print("\n".join(table.notes) if table.notes else "no notes: every statistic was computed")
