"""Synthesis and sampling over many sentences, in this process or in joblib workers.

:func:`synthesize_batch` runs :meth:`HeadMotionSynthesizer.synthesize
<bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.synthesize>` and
:func:`sample_batch` runs :func:`bayeshead.bayes.sampler.sample_takes` on
every sentence of a batch, returning one result per sentence, in order.

Seeds
-----
Every sentence has an index (by default its position, ``0 .. n - 1``) and
is computed with its own generator, seeded by the child of that index of
one :class:`numpy.random.SeedSequence` whose entropy is a single draw from
``rng`` (as in :func:`bayeshead.bayes.calibration.calibrate`); see
:func:`sentence_seeds`. Its output therefore depends only on ``rng``, its
index and its own inputs: not on ``n_jobs``, on the joblib backend, on the
order in which workers finish, nor on the other sentences of the batch. A
batch cut into pieces, or reordered, gives the same output as one run when
each sentence keeps its index (``indices=``): this is how to spread a
large batch over several cluster jobs.

Parallelism
-----------
``n_jobs`` follows joblib: None means one process unless
``joblib.parallel_config`` says otherwise (which also chooses the backend,
e.g. ``"dask"`` for a ``dask.distributed`` cluster; see docs/parallel.md);
-1 means all cores. The sentences are sent in contiguous chunks, several
per worker, each with a copy of the model. Every sentence runs with one
BLAS thread: its matrix products are small, so BLAS threads only compete
with the workers (and the results do not depend on the thread count).
"""
from __future__ import annotations

import math
import numbers
from collections import Counter
from collections.abc import Sequence

import numpy as np

from bayeshead._errors import InputError
from bayeshead._parallel import check_n_jobs, n_workers, single_thread_blas
from bayeshead._random import as_generator
from bayeshead.data.corpus import PROSODY_FEATURES

__all__ = ["sample_batch", "sentence_seeds", "synthesize_batch"]

_CHUNKS_PER_WORKER = 4
"""Several chunks per worker even out sentences of unequal length and let a progress bar move."""


def sentence_seeds(indices, *, rng=None) -> list[np.random.SeedSequence]:
    """The seeds of the sentences with these indices: children of one root seed.

    Parameters
    ----------
    indices : sequence of int
        Distinct non-negative indices of the sentences in the whole batch
        (e.g. ``range(n)``).
    rng : Generator, int, SeedSequence or None
        One integer is drawn from it for the root's entropy (None: fresh OS
        entropy, not reproducible).

    Returns
    -------
    list of SeedSequence
        Element ``j`` equals ``root.spawn(max(indices) + 1)[indices[j]]``.
    """
    idx = _check_indices(indices)
    root = np.random.SeedSequence(int(as_generator(rng).integers(2**63)))
    return [
        np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key + (i,), pool_size=root.pool_size) for i in idx
    ]


def synthesize_batch(
    model,
    prosodies,
    emotions,
    *,
    speakers=None,
    n_frames=None,
    alpha: float | None = None,
    rng=None,
    indices=None,
    n_jobs: int | None = None,
    progress: bool = False,
) -> list:
    """:meth:`HeadMotionSynthesizer.synthesize` on every sentence of a batch.

    Parameters
    ----------
    model : HeadMotionSynthesizer
        Fitted.
    prosodies : sequence of array_like (T'_i, 6)
        Prosody of each sentence at 60 Hz, in the units of
        :data:`~bayeshead.data.corpus.PROSODY_FEATURES` (not normalised).
    emotions : str or sequence of str
        One emotion for all sentences, or one per sentence.
    speakers : str, sequence of (str or None), or None
        Training speaker of each sentence (its normalisation statistics),
        one for all, or None (each sentence normalised with its own).
    n_frames : sequence of (int or None), optional
        Output length of each sentence at 120 Hz (default ``2 T'_i``).
    alpha : float, optional
        Noise attenuation for all sentences (default: the model's).
    rng : Generator, int, SeedSequence or None
        Root of the per-sentence seeds (see :func:`sentence_seeds`).
    indices : sequence of int, optional
        Index of each sentence in the whole batch, which picks its seed
        (default ``range(n)``); distinct, >= 0. For a batch run in pieces or
        in another order.
    n_jobs : int or None
        joblib workers (None: serial unless ``joblib.parallel_config`` sets
        it; -1: all cores). The output does not depend on it.
    progress : bool
        Show a tqdm progress bar (sentences) on stderr.

    Returns
    -------
    list of Synthesis
        One per sentence, in input order. Sentence ``i`` equals
        ``model.synthesize(prosodies[i], emotions[i], speaker=..., n_frames=...,
        alpha=alpha, rng=np.random.default_rng(seeds[i]))`` with
        ``seeds = sentence_seeds(indices, rng=rng)``.

    Raises
    ------
    InputError
        Before any work for a malformed batch (naming ``prosodies[i]`` or
        ``emotions[i]``) or a bad ``n_jobs``; a sentence that fails later
        is named as ``sentence i``.
    """
    items = _items(model, prosodies, emotions, speakers, n_frames)
    return _run(model, "synthesize", items, {"alpha": alpha}, rng, indices, n_jobs, progress)


def sample_batch(
    model,
    prosodies,
    emotions,
    n_takes: int = 1,
    *,
    mode: str = "posterior",
    speakers=None,
    n_frames=None,
    temperature: float = 1.0,
    transitions=None,
    calibration=None,
    alpha: float | None = None,
    gains=None,
    rng=None,
    indices=None,
    n_jobs: int | None = None,
    progress: bool = False,
    engine: str = "auto",
) -> list:
    """:func:`~bayeshead.bayes.sampler.sample_takes` on every sentence of a batch.

    Parameters
    ----------
    model : HeadMotionSynthesizer
        Fitted.
    prosodies, emotions, speakers, n_frames
        As in :func:`synthesize_batch`.
    n_takes : int
        Takes per sentence.
    mode, temperature, transitions, calibration, alpha, gains, engine
        As in :func:`~bayeshead.bayes.sampler.sample_takes`, for every sentence.
    rng, indices, n_jobs, progress
        As in :func:`synthesize_batch`.

    Returns
    -------
    list of Takes
        One per sentence, in input order; sentence ``i`` equals
        ``sample_takes(model, prosodies[i], emotions[i], n_takes, rng=np.random.default_rng(seeds[i]), ...)``
        with ``seeds = sentence_seeds(indices, rng=rng)``.
    """
    items = _items(model, prosodies, emotions, speakers, n_frames)
    options = dict(
        n_takes=n_takes, mode=mode, temperature=temperature, transitions=transitions, calibration=calibration,
        alpha=alpha, gains=gains, engine=engine,
    )
    return _run(model, "sample", items, options, rng, indices, n_jobs, progress)


# ---------------------------------------------------------------------------
# the engine


def _run(model, kind: str, items: list, options: dict, rng, indices, n_jobs, progress: bool) -> list:
    n_jobs = check_n_jobs(n_jobs)
    idx = range(len(items)) if indices is None else _check_indices(indices)
    if len(idx) != len(items):
        raise InputError(f"indices: expected one index per sentence ({len(items)}), got {len(idx)}")
    seeds = sentence_seeds(idx, rng=rng)
    jobs = [(i, item, seed) for i, (item, seed) in enumerate(zip(items, seeds))]
    workers = n_workers(n_jobs) if len(jobs) > 1 else 1
    bar = _progress_bar(len(jobs), kind) if progress else None
    try:
        if workers == 1:
            return _run_chunk(model, kind, jobs, options, bar)
        from joblib import Parallel, delayed

        size = math.ceil(len(jobs) / (_CHUNKS_PER_WORKER * workers))
        chunks = [jobs[lo : lo + size] for lo in range(0, len(jobs), size)]
        parallel = Parallel(n_jobs=n_jobs, return_as="generator" if _backend_streams() else "list")
        results: list = []
        for part in parallel(delayed(_run_chunk)(model, kind, chunk, options) for chunk in chunks):
            results.extend(part)
            if bar is not None:
                bar.update(len(part))
        return results
    finally:
        if bar is not None:
            bar.close()


def _run_chunk(model, kind: str, jobs: list, options: dict, bar=None) -> list:
    """Sentences ``jobs`` one after the other, each with its own seed (also a joblib task)."""
    if kind == "synthesize":
        def one(prosody, emotion, speaker, n_frames, gen):
            return model.synthesize(prosody, emotion, speaker=speaker, n_frames=n_frames, rng=gen, **options)
    else:
        from bayeshead.bayes.sampler import sample_takes

        opts = dict(options)
        n_takes = opts.pop("n_takes")

        def one(prosody, emotion, speaker, n_frames, gen):
            return sample_takes(model, prosody, emotion, n_takes, rng=gen, speaker=speaker, n_frames=n_frames, **opts)

    out = []
    with single_thread_blas():
        for i, item, seed in jobs:
            try:
                out.append(one(*item, np.random.default_rng(seed)))
            except InputError as exc:
                raise InputError(f"sentence {i}: {exc}") from None
            if bar is not None:
                bar.update(1)
    return out


def _backend_streams() -> bool:
    """Whether the active joblib backend can hand results back as they come (return_as="generator")."""
    from joblib.parallel import get_active_backend

    backend, _ = get_active_backend()
    return bool(getattr(backend, "supports_return_generator", False))


def _progress_bar(total: int, kind: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="synthesis" if kind == "synthesize" else "sampling", unit="utt")


# ---------------------------------------------------------------------------
# checking the batch before any work


def _check_indices(indices) -> list[int]:
    if isinstance(indices, str) or not isinstance(indices, Sequence | np.ndarray):
        raise InputError(f"indices: expected a sequence of distinct integers >= 0, got {type(indices).__name__}")
    out = []
    for i in indices:
        if isinstance(i, bool) or not isinstance(i, numbers.Integral) or i < 0:
            raise InputError(f"indices: expected integers >= 0, got {i!r}")
        out.append(int(i))
    if len(set(out)) != len(out):
        twice = next(i for i, c in Counter(out).items() if c > 1)
        raise InputError(f"indices: each sentence needs its own index (its seed); {twice} appears more than once")
    return out


def _per_sentence(value, n: int, name: str) -> list:
    """``value`` repeated (None or a single string) or checked to hold one entry per sentence."""
    if value is None or isinstance(value, str):
        return [value] * n
    if not isinstance(value, Sequence | np.ndarray):
        raise InputError(f"{name}: expected one value or a sequence of {n}, got {type(value).__name__}")
    if len(value) != n:
        raise InputError(f"{name}: expected one entry per sentence ({n}), got {len(value)}")
    return list(value)


def _items(model, prosodies, emotions, speakers, n_frames) -> list[tuple]:
    """(prosody, emotion, speaker, n_frames) per sentence; cheap checks so a bad batch fails at once."""
    if isinstance(prosodies, np.ndarray) and prosodies.ndim == 2:
        raise InputError(
            f"prosodies: got one array of shape {prosodies.shape}; pass a sequence of (T, 6) arrays "
            "(model.synthesize takes a single sentence)"
        )
    if isinstance(prosodies, str) or not isinstance(prosodies, Sequence | np.ndarray):
        raise InputError(f"prosodies: expected a sequence of (T, 6) arrays, got {type(prosodies).__name__}")
    n = len(prosodies)
    emos = _per_sentence(emotions, n, "emotions")
    spks = _per_sentence(speakers, n, "speakers")
    if n_frames is not None and isinstance(n_frames, numbers.Integral):
        raise InputError(f"n_frames: expected one entry per sentence ({n}) or None, got the single value {n_frames!r}")
    frames = _per_sentence(n_frames, n, "n_frames")
    checked = {}
    for i, e in enumerate(emos):
        if e not in checked:
            try:
                checked[e] = model._emotion(e)
            except InputError as exc:
                raise InputError(f"emotions[{i}]: {exc}") from None
    items = []
    d = len(PROSODY_FEATURES)
    for i, p in enumerate(prosodies):
        try:
            arr = np.asarray(p, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"prosodies[{i}]: expected a (T, {d}) array of numbers") from None
        if arr.ndim != 2 or arr.shape[1] != d or arr.shape[0] == 0:
            raise InputError(f"prosodies[{i}]: expected shape (T, {d}) with T >= 1, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InputError(f"prosodies[{i}]: contains NaN or inf values")
        items.append((arr, checked[emos[i]], spks[i], frames[i]))
    return items
