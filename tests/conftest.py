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
