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
# # 4. From a folder of talking-head videos to head-motion takes
#
# Most emotional speech corpora are video (CREMA-D, RAVDESS, MEAD), not
# motion capture. bayeshead reads them directly: PyAV decodes the frames
# and the sound, MediaPipe's face landmarker finds the face, and the head
# rotation per frame comes from its facial transformation matrix, in
# bayeshead's pitch, yaw, roll. Nothing is downloaded: the face model ships
# with the package (`pip install bayeshead[video]` brings PyAV and MediaPipe).
#
# This notebook runs the whole path on the four CREMA-D clips that ship with
# bayeshead's tests (actor 1001, "Don't forget a jacket", neutral, sad, happy,
# angry):
#
# 1. a manifest from the file names (the CREMA-D naming scheme);
# 2. the head pose of one clip, frame by frame;
# 3. the corpus: head motion and Praat prosody from every video;
# 4. the paper's Table I statistics per emotion;
# 5. a model fitted on the clips and three takes for one of them.
#
# Four two-second clips are far too little data for a useful model: the point
# is the path, which is the same for a folder of a thousand clips. Point
# `VIDEOS` at your own folder (and change the preset or pattern) to run it
# on your corpus.

# %%
from pathlib import Path

VIDEOS = Path("../tests/data/crema_d/video")
SEED = 2007

# %%
# %matplotlib inline
import tempfile

import matplotlib.pyplot as plt
import numpy as np

from bayeshead.analysis import table_one
from bayeshead.data.manifest import import_corpus
from bayeshead.data.manifest_builder import PRESETS, find_recordings
from bayeshead.evaluation.plots import plot_takes
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
from bayeshead.video.pose import estimate_head_pose

work = Path(tempfile.mkdtemp(prefix="bayeshead-video-"))  # the manifest goes here, not into the repository

# %% [markdown]
# ## 1. A manifest from the file names
#
# CREMA-D names its clips `ACTOR_SENTENCE_EMOTION_LEVEL`, e.g.
# `1001_DFA_ANG_XX.flv`. The preset maps the emotion codes to bayeshead's four
# emotions and leaves the others (disgust, fear) out. The same is
# `bayeshead corpus manifest DIR --preset crema-d -o DIR/manifest.csv` on the
# command line.

# %%
preset = PRESETS["crema-d"]
found = find_recordings(VIDEOS, pattern=preset.pattern, emotion_map=preset.emotion_map, relative_to=work)
manifest = work / "manifest.csv"
manifest.write_text(found.to_csv())
print(manifest.read_text())
print("left out:", found.skipped)

# %% [markdown]
# ## 2. The head pose of one clip
#
# Angles are relative to the clip's median pose, at the video's own frame
# times (29.97 frames per second here), after a light Savitzky-Golay filter
# against tracker jitter. `bayeshead pose VIDEO -o pose.csv --plot pose.png`
# does the same from the shell.

# %%
track = estimate_head_pose(VIDEOS / "1001_DFA_HAP_XX.flv")
print(f"{track.n_frames} frames, {track.n_missing} without a face, {track.times[-1]:.2f} s")
fig, ax = plt.subplots(figsize=(8, 3))
for d, name in enumerate(("pitch", "yaw", "roll")):
    ax.plot(track.times, track.angles[:, d], label=name)
ax.set(xlabel="time (s)", ylabel="degrees (median pose = 0)", title="1001_DFA_HAP_XX: head rotation")
ax.legend(ncol=3)
plt.show()

# %% [markdown]
# ## 3. The corpus
#
# With an empty `motion` and `audio`, the importer takes both from the
# video: the head pose resampled to 120 Hz, and the sound track decoded,
# resampled and passed to Praat for the F0 and energy, exactly as for a WAV.

# %%
corpus = import_corpus(manifest)
print(corpus)
for u in corpus:
    print(f"{u.utterance_id}: {u.emotion:<9} motion {u.motion.shape[0]} frames at 120 Hz, prosody {u.prosody.shape[0]} frames at 60 Hz")

# %% [markdown]
# ## 4. Table I per emotion
#
# The paper's statistics of head motion per emotion: motion coefficient and
# range of each angle, and the speed. With one clip per emotion they describe
# those clips, nothing more; the head moves most in pitch here, as in the
# paper's actress.

# %%
print(table_one(corpus).format())

# %% [markdown]
# ## 5. A model and three takes
#
# A codebook of four head poses (four clips cannot support the default 16),
# the cluster HMMs on the prosody, the bigram and the pose regression, then
# three posterior takes for the happy clip's speech, against its recorded
# motion.

# %%
model = HeadMotionSynthesizer(n_clusters=4, rng=SEED).fit(corpus)
u = next(u for u in corpus if u.emotion == "happiness")
takes = model.sample(u.prosody, u.emotion, 3, rng=np.random.default_rng(SEED), speaker=u.speaker, n_frames=u.motion.shape[0])
fig = plot_takes(takes, original=u.motion, title=f"{u.utterance_id}: three takes from its speech")
plt.show()
