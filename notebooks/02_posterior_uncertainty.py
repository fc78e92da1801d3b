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
# # 2. Posterior uncertainty: what the model does not know, and where it shows
#
# The paper's synthesizer gives one deterministic trajectory per sentence
# with a hand-set noise attenuation `alpha`. bayeshead puts posteriors on
# the unknowns:
#
# 1. **theta = (alpha, gains) per emotion**, calibrated with emcee against
#    the corpus statistics of the emotion's training sentences (Bayesian
#    synthetic likelihood; `bayeshead.bayes.calibration`);
# 2. **the cluster transitions** (bigram) per emotion, a Dirichlet posterior
#    (`bayeshead.bayes.transitions`), checked with posterior predictive
#    checks (`bayeshead.bayes.ppc`);
# 3. **the cluster path** given the speech, drawn by forward filtering,
#    backward sampling instead of the single Viterbi path.
#
# This notebook fits a model, looks at each posterior with arviz (traces,
# pair plots, R-hat and ESS, Bayesian p-values), and then follows the
# uncertainty to the output: pointwise credible bands of a synthesized
# trajectory with and without each source.
#
# **Short settings for the notebook.** The model is fitted with at most 20
# Baum-Welch iterations, and the calibration runs short chains (16 walkers x
# 400 steps, 12 replicates per likelihood), so that the notebook runs in
# well under a minute. The diagnostics below duly complain. For real work
# use the defaults: `bayeshead fit` and `bayeshead calibrate` (32 walkers x
# 2000 steps, 20 replicates), or `calibrate(model, corpus)` in Python.

# %%
from pathlib import Path

CORPUS = Path("../data_synthetic/corpus.nc")
EMOTION = "anger"  # the emotion followed in the detailed plots
SEED = 2007

# %%
# %matplotlib inline
import warnings

import arviz as az
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from bayeshead import load_corpus
from bayeshead.bayes import (
    TransitionPosterior,
    decoded_label_sequences,
    log_bayes_factor_by_row,
    posterior_predictive_check,
    shared_vs_separate_log_bayes_factor,
)
from bayeshead.bayes.calibration import CalibrationWarning, calibrate
from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

rng = np.random.default_rng(SEED)  # every random step below draws from this one stream

corpus = load_corpus(CORPUS)
train, test = corpus.split(test_fraction=0.25, rng=SEED)  # by sentence: all renditions on one side
print(f"{len(train)} training and {len(test)} held-out utterances")

# %% [markdown]
# ## Fit the synthesizer
#
# The paper's model: an LBG codebook of head poses (K = 16 clusters), one
# left-to-right HMM per emotion and cluster on the prosody, a bigram between
# clusters per emotion; with the default `method="regression"` also the
# decoder's insertion term and the pose regression on the prosody.
# `max_iter=20` keeps the notebook quick (the default is 100).

# %%
model = HeadMotionSynthesizer(max_iter=20, rng=SEED).fit(train)
print(f"emotions: {model.emotions_}, clusters: {model.n_clusters}, default alpha: {model.alpha}")

# %% [markdown]
# ## 1. Calibration of theta = (alpha, gains) with emcee
#
# For each emotion, `calibrate` decodes the training sentences once (MAP
# cluster paths), then samples the posterior of
# `alpha` (noise attenuation, eq. 6), one amplitude gain per angle (the
# trajectory is scaled about its sentence mean), and a model-discrepancy
# scale, against the emotion's corpus statistics (motion coefficient and
# range per angle, velocity mean and std). The result is a `Calibration`
# whose `idata` is an `arviz.InferenceData`: `posterior`, `sample_stats`,
# `posterior_predictive` and `observed_data`. Each walker is a chain.
#
# With short chains the convergence checks fail (R-hat above 1.01, ESS
# below 400, a kept chain shorter than 50 autocorrelation times); that is
# the point of the checks. `calibrate` raises them as one `CalibrationWarning`;
# here we print them from `cal.warnings` instead.

# %%
with warnings.catch_warnings():
    warnings.simplefilter("ignore", CalibrationWarning)  # the same messages are in cal.warnings, shown below
    cal = calibrate(model, train, n_walkers=16, n_steps=400, n_replicates=12, rng=rng)
print(f"calibrated {', '.join(cal.emotions)} in {cal.seconds:.1f} s "
      f"({cal.seconds_per_likelihood * 1e6:.0f} us per likelihood evaluation)")
print(f"{len(cal.warnings)} diagnostic warnings with these short chains, e.g.:")
for w in cal.warnings[:4]:
    print("  -", w)
cal.idata

# %% [markdown]
# ### R-hat, ESS and intervals: `az.summary`
#
# Rank-normalised split R-hat and bulk/tail effective sample sizes, with the
# walkers as chains. `cal.format()` prints the same with the integrated
# autocorrelation times.

# %%
summary = az.summary(cal.idata, var_names=list(cal.parameters), hdi_prob=0.9)
display(summary)

# %% [markdown]
# ### Traces
#
# One line per walker for the emotion followed here (left: the marginal
# density of each walker; right: the trace after burn-in).

# %%
az.plot_trace(cal.idata, var_names=list(cal.parameters), coords={"emotion": [EMOTION]}, figsize=(10, 8))
plt.tight_layout()
plt.show()

# %% [markdown]
# ### Pair plot
#
# The joint posterior of the parameters of one emotion. `alpha` is piled
# against 0 on this corpus: a little noise or none fits the statistics, the
# smoothing does the rest; the gains trade off against the noise (more
# noise, smaller gains).

# %%
az.plot_pair(
    cal.idata,
    var_names=list(cal.parameters),
    coords={"emotion": [EMOTION]},
    kind="scatter",
    marginals=True,
    scatter_kwargs={"alpha": 0.3, "s": 4},
    figsize=(9, 9),
)
plt.show()

# %% [markdown]
# ### The emotions side by side
#
# 90 % intervals (thin) and interquartile ranges (thick) of every parameter
# per emotion.

# %%
az.plot_forest(cal.idata, var_names=list(cal.parameters), combined=True, hdi_prob=0.9, figsize=(8, 7))
plt.show()

# %% [markdown]
# ### Posterior predictive check of the statistics
#
# For each posterior draw, the calibration stored one synthesized replicate
# of the statistics (with the discrepancy). `az.plot_bpv` shows their
# distribution against the observed value (the dot); the legend is arviz's
# Bayesian p-value `P(T_rep <= T_obs)`. Values near 0 or 1 would say the
# calibrated model cannot reproduce that statistic.

# %%
fig, axes = plt.subplots(2, 4, figsize=(12, 5), layout="constrained")
az.plot_bpv(cal.idata, kind="t_stat", t_stat="mean", flatten=[], coords={"emotion": [EMOTION]}, ax=axes, textsize=9)
plt.show()

# %% [markdown]
# ## 2. The transition posterior and its checks
#
# Each row of an emotion's bigram (probabilities of the next cluster given
# the current one) gets a Dirichlet(0.5) prior and hence a Dirichlet
# posterior. The posterior means, per emotion:

# %%
post = TransitionPosterior.from_model(model)
fig, axes = plt.subplots(1, len(post.emotions_), figsize=(3.2 * len(post.emotions_), 3.4), layout="constrained")
for ax, e in zip(np.atleast_1d(axes), post.emotions_):
    im = ax.imshow(post.mean(e), vmin=0, vmax=1, cmap="magma_r")
    ax.set_title(e)
    ax.set_xlabel("next cluster")
    ax.set_ylabel("cluster")
fig.colorbar(im, ax=axes, shrink=0.8, label="posterior mean P(next | current)")
plt.show()

# %% [markdown]
# How uncertain is one row? The busiest row of the followed emotion: the
# posterior draws of each entry (most clusters are rarely or never entered
# from it).

# %%
i = post.emotions_.index(EMOTION)
row = int(np.argmax(post.counts_[i].sum(axis=1)))
draws = post.sample(EMOTION, 2000, rng=rng)[:, row, :]
allowed = np.flatnonzero(post.concentration_[i, row] > 0)
fig, ax = plt.subplots(figsize=(9, 3.2), layout="constrained")
ax.violinplot([draws[:, k] for k in allowed], positions=allowed, widths=0.8, showextrema=False)
ax.scatter(allowed, post.counts_[i, row, allowed] / post.counts_[i, row].sum(), color="k", s=12, zorder=3,
           label="observed fraction")
ax.set_xlabel("next cluster")
ax.set_ylabel("P(next | current)")
ax.set_title(f"{EMOTION}: row of cluster {row} ({post.counts_[i, row].sum()} transitions)")
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ### Posterior predictive checks
#
# Draw a transition matrix from the posterior, simulate sequences with the
# observed number of segments, and compare test statistics of the simulated
# and the observed sequences: distinct clusters per sentence, entropy of the
# transition counts, rate of immediate returns `k -> l -> k` (nods), and a
# chi-square discrepancy. First the training sequences (the ones the bigram
# counted), then the sequences the decoder produces on held-out sentences.
# `p_values` are `P(T_rep >= T_obs)`; the plots show arviz's lower tail.

# %%
checks = {
    "training sequences": posterior_predictive_check(post, model.label_sequences(train), n_draws=500, rng=rng),
    "decoder on held-out sentences": posterior_predictive_check(
        post, decoded_label_sequences(model, test), n_draws=500, rng=rng
    ),
}
for label, check in checks.items():
    print(f"{label}:\n{check.table()}\n")

extreme = [
    f"{label}: {e} {s} (p = {p:.3f})"
    for label, check in checks.items()
    for e, row_p in check.p_values.items()
    for s, p in row_p.items()
    if p < 0.025 or p > 0.975
]
print("statistics the transition model does not reproduce (p outside [0.025, 0.975]):")
print("\n".join("  " + x for x in extreme) or "  none")

# %%
for label, check in checks.items():
    fig, axes = plt.subplots(3, len(check.emotions), figsize=(12, 7), layout="constrained")
    az.plot_bpv(check.idata, kind="t_stat", t_stat="mean", flatten=[],
                var_names=["n_distinct", "entropy", "return_rate"], ax=axes, textsize=9)
    fig.suptitle(label)
    plt.show()

# %% [markdown]
# Reading the checks: a p-value near 1 for `n_distinct` says the simulated
# sequences visit *more* distinct clusters per sentence than the observed
# ones. A first-order bigram forgets where the head came from, so it wanders;
# recorded head motion keeps returning to a few poses. Checks on the decoder
# output say whether what the synthesizer produces from speech is still
# plausible under the transition model it was trained with.
#
# ### Do the emotions need separate transition models?
#
# The log Bayes factor of one bigram per emotion against one shared bigram,
# from the Dirichlet-multinomial marginal likelihoods (positive: separate).
# We use `support=None`, so that neither prior looks at the data.

# %%
counts = model.bigram_.counts_
log_bf = shared_vs_separate_log_bayes_factor(counts)
print(f"log Bayes factor, separate vs shared: {log_bf:.1f} nats: the sequences favour "
      + ("one bigram per emotion" if log_bf > 0 else "one shared bigram"))
by_row = log_bayes_factor_by_row(counts)
fig, ax = plt.subplots(figsize=(8, 2.8), layout="constrained")
ax.bar(np.arange(by_row.size), by_row, color=np.where(by_row > 0, "C0", "C3"))
ax.axhline(0, color="k", lw=0.8)
ax.set_xlabel("cluster (row of the bigram)")
ax.set_ylabel("log BF (nats)")
ax.set_title("Per-row contributions (positive: the emotions transition differently from this cluster)")
plt.show()

# %% [markdown]
# A negative total means that, with this much data, one shared bigram
# explains the sequences better than four separate ones: the emotions'
# transition patterns differ by less than the extra parameters cost. The
# per-row contributions show from which clusters they do differ. (The
# decoder uses one bigram per emotion, as in the paper.)
#
# ## 3. From parameter uncertainty to the trajectory
#
# A take of head motion is a draw from the posterior predictive given the
# speech and the emotion (`model.sample`, i.e.
# `bayeshead.bayes.sampler.sample_takes`). Its sources of variation can be
# switched on one at a time:
#
# | configuration | cluster path | transition matrix | theta |
# |---|---|---|---|
# | noise only | MAP (Viterbi) | bigram estimate | fixed (posterior median) |
# | + theta | MAP | bigram estimate | emcee posterior |
# | + path | FFBS draw | bigram estimate | fixed |
# | + path + transitions | FFBS draw | Dirichlet posterior | fixed |
# | everything | FFBS draw | Dirichlet posterior | emcee posterior |
#
# The colored noise is fresh in every take. With `calibration=` the sampler
# draws theta per take from the posterior; for "fixed theta" we pass the
# posterior-median `alpha` and `gains` instead.

# %%
u = next(v for v in test if v.emotion == EMOTION)
n_frames = u.motion.shape[0]
theta = np.median(cal.draws(EMOTION), axis=0)  # alpha, gain_pitch, gain_yaw, gain_roll
print(f"held-out utterance {u.utterance_id} ({u.duration:.2f} s); posterior median theta: "
      + ", ".join(f"{p} = {v:.2f}" for p, v in zip(("alpha", *(f"gain_{a}" for a in ANGLE_NAMES)), theta)))

N_TAKES = 200
configurations = {
    "noise only": dict(mode="map"),
    "+ theta": dict(mode="map", calibration=cal),
    "+ path": dict(mode="posterior"),
    "+ path + transitions": dict(mode="posterior", transitions=post),
    "everything": dict(mode="posterior", transitions=post, calibration=cal),
}
angles = {}
for label, options in configurations.items():
    fixed_theta = "calibration" not in options
    fixed = dict(alpha=theta[0], gains=theta[1:]) if fixed_theta else {}
    takes = model.sample(u.prosody, EMOTION, N_TAKES, rng=rng, speaker=u.speaker, n_frames=n_frames, **fixed, **options)
    angles[label] = takes.angles

# %% [markdown]
# The 90 % pointwise credible band of each configuration (pitch, the angle
# that moves most), with the recorded motion of this held-out sentence
# dashed for scale: it is one plausible rendition, not a target.

# %%
t = np.arange(n_frames) / MOTION_RATE
fig, axes = plt.subplots(len(angles), 1, figsize=(9, 9), sharex=True, sharey=True, layout="constrained")
for ax, (label, a) in zip(axes, angles.items()):
    lo, mid, hi = np.quantile(a[..., 0], [0.05, 0.5, 0.95], axis=0)
    ax.fill_between(t, lo, hi, color="C0", alpha=0.3, lw=0, label="90 % band")
    ax.plot(t, mid, color="C0", lw=1.2, label="pointwise median")
    ax.plot(t, a[0, :, 0], color="C1", lw=0.8, label="one take")
    ax.plot(t, u.motion[:, 0], color="k", lw=1, ls="--", label="recorded")
    ax.set_title(label, fontsize=10, loc="left")
    ax.set_ylabel("pitch (deg)")
handles, labels = axes[0].get_legend_handles_labels()
fig.legend(handles, labels, ncols=4, fontsize=8, loc="outside lower center", frameon=False)
axes[-1].set_xlabel("time (s)")
plt.show()

# %% [markdown]
# How much each source adds: the mean pointwise standard deviation over takes
# and the mean width of the 90 % band, per angle.

# %%
spread = pd.DataFrame(
    {
        label: {
            **{f"sd {ang} (deg)": a[..., d].std(axis=0).mean() for d, ang in enumerate(ANGLE_NAMES)},
            **{f"90% band {ang} (deg)": np.diff(np.quantile(a[..., d], [0.05, 0.95], axis=0), axis=0).mean()
               for d, ang in enumerate(ANGLE_NAMES)},
        }
        for label, a in angles.items()
    }
).T
display(spread.round(2))

fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
width = 0.8 / len(angles)
for k, (label, a) in enumerate(angles.items()):
    ax.bar(np.arange(3) + (k - (len(angles) - 1) / 2) * width, a.std(axis=0).mean(axis=0), width, label=label)
ax.set_xticks(range(3), ANGLE_NAMES)
ax.set_ylabel("mean pointwise sd (deg)")
ax.legend(fontsize=8, ncols=2)
plt.show()

# %% [markdown]
# What each source adds on top of the others (mean pointwise sd, degrees):

# %%
sd = {label: a.std(axis=0).mean(axis=0) for label, a in angles.items()}
steps = [
    ("theta, on the MAP path", "+ theta", "noise only"),
    ("path, with fixed theta", "+ path", "noise only"),
    ("transition matrix, on top of the path", "+ path + transitions", "+ path"),
    ("theta, on top of path and transitions", "everything", "+ path + transitions"),
]
display(pd.DataFrame({what: sd[a] - sd[b] for what, a, b in steps}, index=ANGLE_NAMES).T.round(2))

# %% [markdown]
# The noise alone moves a take by well under a degree: after key-point
# sampling and SQUAD smoothing little of it is left. What makes takes
# differ is the uncertainty about *which* head poses go with the speech (the
# cluster path: the prosody does not pin down the pose of each syllable) and
# about the amplitude (theta). Which of the two dominates depends on the
# sentence, the emotion and how well the calibration is determined. Here
# the transition posterior adds the least: some thirty training sentences per
# emotion already pin down the frequent transitions, and the rare ones are
# rarely taken. Notebook 3 looks at the takes
# themselves: how diverse they are, and whether each still looks like the
# emotion.
#
# For the command line: `bayeshead calibrate MODEL CORPUS` stores the
# posterior as `MODEL/calibration.nc` (`Calibration.to_netcdf`), and
# `bayeshead synth ... --mode posterior --takes N` then draws theta from it.
