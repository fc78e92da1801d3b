"""The one place where user-supplied seeds become random generators."""
from __future__ import annotations

import numbers

import numpy as np

RNGLike = "np.random.Generator | np.random.SeedSequence | int | None"


def as_generator(rng=None) -> np.random.Generator:
    """Return a :class:`numpy.random.Generator` for ``rng``.

    Parameters
    ----------
    rng : Generator, SeedSequence, int or None
        A Generator is returned as is (so draws continue its stream); an int or
        SeedSequence seeds a new PCG64 generator; None gives fresh OS entropy.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, np.random.SeedSequence):
        return np.random.default_rng(rng)
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"rng: seed must be a non-negative integer, got {rng}")
        return np.random.default_rng(int(rng))
    raise TypeError(
        f"rng: expected a numpy Generator, SeedSequence, int or None, got {type(rng).__name__}"
    )


def spawn(rng, n: int) -> list[np.random.Generator]:
    """Split ``rng`` into ``n`` independent generators (for workers or replicates).

    The children depend only on the parent's state, never on how many workers
    later consume them, so parallel results do not depend on ``n_jobs``.
    """
    if n < 0:
        raise ValueError(f"n: expected a non-negative number of generators, got {n}")
    return as_generator(rng).spawn(n)
