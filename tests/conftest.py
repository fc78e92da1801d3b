"""Shared fixtures."""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_DATA = Path(__file__).resolve().parent / "data"
CREMA_D = TEST_DATA / "crema_d"  # shipped with the repository (ODbL, see its README and LICENSE)


def shared_data_dir() -> Path | None:
    """../shared/data beside the repo (or $BAYESHEAD_SHARED_DATA), None if absent.

    Only the Bandai-Namco BVH (non-commercial licence) is read from there; the
    CREMA-D clips ship in ``tests/data/crema_d`` so their tests run in every clone.
    """
    env = os.environ.get("BAYESHEAD_SHARED_DATA")
    for cand in ([Path(env)] if env else []) + [REPO.parent / "shared" / "data"]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture
def rng():
    """A seeded Generator; tests must not depend on its particular draws."""
    return np.random.default_rng(20070301)


@pytest.fixture(scope="session")
def crema_d() -> Path:
    """The shipped CREMA-D clips: ``crema_d / "speech"`` (WAV) and ``crema_d / "video"`` (FLV)."""
    for sub in ("speech", "video"):
        if not any((CREMA_D / sub).iterdir()):
            raise FileNotFoundError(f"{CREMA_D / sub}: the shipped CREMA-D clips are missing")
    return CREMA_D


@pytest.fixture
def shared_data():
    d = shared_data_dir()
    if d is None:
        pytest.skip("../shared/data is not present (a user's clone does not have it)")
    return d


@pytest.fixture(autouse=True)
def _quiet_arviz_future_warning():
    # arviz 0.23 warns about its 1.x migration on import; that one warning only.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=FutureWarning, module="arviz")
        warnings.filterwarnings("ignore", message=".*arviz.*", category=FutureWarning)
        yield


# Fitted synthesizers on the shipped corpus (the held-out split every test uses), fitted once per
# session: each fit takes several seconds and nothing a test does changes a fitted model.
@pytest.fixture(scope="session")
def demo_split():
    """(corpus, train, test) of the shipped synthetic corpus, split by sentence (0.25, rng 0)."""
    from bayeshead.demo import load_demo_corpus

    corpus = load_demo_corpus()[0]
    train, test = corpus.split(test_fraction=0.25, rng=0)
    return corpus, train, test


@pytest.fixture(scope="session")
def demo_model(demo_split):
    """The default synthesizer (method="regression") fitted on the training split."""
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    return HeadMotionSynthesizer(rng=0).fit(demo_split[1])


@pytest.fixture(scope="session")
def demo_paper_model(demo_split):
    """The paper's method (method="paper") fitted on the training split."""
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    return HeadMotionSynthesizer(method="paper", rng=0).fit(demo_split[1])
