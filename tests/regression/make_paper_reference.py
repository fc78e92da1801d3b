"""Regenerate tests/regression/paper_reference.npz: outputs of the paper's method (method="paper").

    .venv/bin/python tests/regression/make_paper_reference.py

For held-out sentences of the shipped corpus (split 0.25, rng 0; model fitted
with rng 0): the MAP synthesis at seed 3 (angles, decoded path) and three
posterior takes at seed 5. ``tests/test_synthesizer.py`` checks that the
paper's method still gives them. When ``method=`` was introduced (the
regression method became the default), these outputs were checked bit for
bit against the code before it, on the machine that wrote this file;
regenerate only after a deliberate change of the paper's method.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bayeshead.demo import load_demo_corpus
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

HERE = Path(__file__).resolve().parent
SENTENCES = (0, 11, 23, 31)


def main() -> int:
    corpus = load_demo_corpus()[0]
    train, test = corpus.split(test_fraction=0.25, rng=0)
    model = HeadMotionSynthesizer(method="paper", rng=0).fit(train)
    out = {"sentences": np.array(SENTENCES, dtype=np.int64)}
    for j in SENTENCES:
        u = test[j]
        syn = model.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=3)
        takes = model.sample(u.prosody, u.emotion, 3, rng=5, speaker=u.speaker)
        out.update({f"angles_{j}": syn.angles, f"clusters_{j}": syn.clusters_60,
                    f"takes_{j}": takes.angles, f"takes_clusters_{j}": takes.clusters_60})
    np.savez_compressed(HERE / "paper_reference.npz", **out)
    print(f"wrote {HERE / 'paper_reference.npz'} ({len(SENTENCES)} sentences)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
