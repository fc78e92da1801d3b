"""Settings shared by the synthesizer and the sampler of takes.

:mod:`bayeshead.synthesis.synthesizer` and :mod:`bayeshead.bayes.sampler`
both synthesize with these; they live here, below both, so that the sampler
does not import the synthesizer (which imports the sampler lazily for
:meth:`~bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.sample`).
"""
from __future__ import annotations

import numpy as np

from bayeshead._errors import InputError

KEY_STEP = 20
"""Key-point spacing in 120 Hz frames: 6 key-points per second."""

METHODS = ("regression", "paper")
"""The synthesis methods (see :mod:`bayeshead.synthesis.synthesizer`); the first is the default."""


def _check_alpha(alpha) -> float:
    """A model's (or a caller's) noise attenuation as a float; anything ``float()`` takes, finite and >= 0."""
    a = float(alpha)
    if not np.isfinite(a) or a < 0:
        raise InputError(f"alpha: expected a finite number >= 0, got {alpha!r}")
    return a
