"""Per-speaker z-normalisation of prosodic features (docs/method/data.md).

Features are z-normalised per speaker before modelling; the statistics are
stored in the model (:meth:`ProsodyStats.to_dict`). Speech from a speaker the
model has not seen is normalised with its own statistics
(``prosody_stats([features])`` of that utterance when nothing else is known).

Constant features: a feature whose standard deviation is zero (or within
rounding of zero, :data:`CONSTANT_RTOL` relative to its mean) is scaled by
1 instead, as scikit-learn's ``StandardScaler`` does: it is only centred, so
it normalises to exactly 0 rather than to a division by zero, and a later
deviation keeps its own units instead of exploding. ``std`` itself is stored
as measured; the guard lives in :attr:`ProsodyStats.scale`.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.corpus import PROSODY_FEATURES

CONSTANT_RTOL = 1e-10
"""A std below ``CONSTANT_RTOL * max(1, |mean|)`` counts as a constant feature."""
_N = len(PROSODY_FEATURES)


@dataclasses.dataclass(frozen=True, eq=False)
class ProsodyStats:
    """Mean and standard deviation of each prosodic feature.

    Attributes
    ----------
    mean, std : ndarray, shape (6,)
        Per feature, in the units of :data:`~bayeshead.data.corpus.PROSODY_UNITS`
        (std with ``ddof=0``).
    n_frames : int
        Frames the statistics were computed from.
    """

    mean: np.ndarray
    std: np.ndarray
    n_frames: int

    def __post_init__(self):
        for name in ("mean", "std"):
            arr = np.array(getattr(self, name), dtype=np.float64, copy=True)
            if arr.shape != (_N,) or not np.all(np.isfinite(arr)):
                raise InputError(f"ProsodyStats.{name}: expected {_N} finite values, got {getattr(self, name)!r}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if np.any(self.std < 0):
            raise InputError(f"ProsodyStats.std: expected non-negative values, got {self.std.tolist()}")
        if int(self.n_frames) != self.n_frames or int(self.n_frames) < 1:
            raise InputError(f"ProsodyStats.n_frames: expected a positive integer, got {self.n_frames!r}")
        object.__setattr__(self, "n_frames", int(self.n_frames))

    @property
    def constant(self) -> np.ndarray:
        """Boolean mask (6,) of features treated as constant."""
        return self.std < CONSTANT_RTOL * np.maximum(1.0, np.abs(self.mean))

    @property
    def scale(self) -> np.ndarray:
        """Divisor used by :func:`normalize`: ``std``, or 1 for constant features."""
        return np.where(self.constant, 1.0, self.std)

    def to_dict(self) -> dict:
        """JSON-ready dict (lists of floats, feature names for checking)."""
        return {
            "features": list(PROSODY_FEATURES),
            "mean": [float(v) for v in self.mean],
            "std": [float(v) for v in self.std],
            "n_frames": self.n_frames,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "ProsodyStats":
        """Inverse of :meth:`to_dict`; rejects another feature layout."""
        missing = {"mean", "std", "n_frames"} - set(d)
        if missing:
            raise InputError(f"ProsodyStats.from_dict: missing keys {sorted(missing)}")
        names = list(d.get("features", PROSODY_FEATURES))
        if names != list(PROSODY_FEATURES):
            raise InputError(f"ProsodyStats.from_dict: features {names} do not match {list(PROSODY_FEATURES)}")
        return cls(mean=np.asarray(d["mean"], dtype=float), std=np.asarray(d["std"], dtype=float), n_frames=d["n_frames"])

    def __eq__(self, other) -> bool:
        if not isinstance(other, ProsodyStats):
            return NotImplemented
        return (
            self.n_frames == other.n_frames
            and np.array_equal(self.mean, other.mean)
            and np.array_equal(self.std, other.std)
        )

    __hash__ = None


def _features(x, where: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != _N:
        raise InputError(f"{where}: expected prosody of shape (..., {_N}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{where}: prosody has NaN or inf values")
    return arr


def prosody_stats(features: Iterable) -> ProsodyStats:
    """Pooled mean and std over all frames of several prosody arrays.

    Parameters
    ----------
    features : iterable of array_like, each shape (T_i, 6)
        Prosody of one speaker's utterances (empty arrays are skipped).

    Returns
    -------
    ProsodyStats
    """
    arrays = [_features(f, f"features[{i}]").reshape(-1, _N) for i, f in enumerate(features)]
    arrays = [a for a in arrays if a.shape[0] > 0]
    if not arrays:
        raise InputError("prosody_stats: no frames given; expected at least one non-empty (T, 6) array")
    frames = np.concatenate(arrays)
    mean = frames.mean(axis=0)
    # Two-pass (centred) variance: no cancellation.
    std = np.sqrt(np.mean((frames - mean) ** 2, axis=0))
    # A summed mean of identical values can miss them by an ulp; pin exactly constant
    # columns so they normalise to exactly 0.
    flat = np.ptp(frames, axis=0) == 0
    mean = np.where(flat, frames[0], mean)
    std = np.where(flat, 0.0, std)
    return ProsodyStats(mean=mean, std=std, n_frames=frames.shape[0])


def speaker_stats(corpus) -> dict[str, ProsodyStats]:
    """:func:`prosody_stats` per speaker over the utterances that have prosody.

    Parameters
    ----------
    corpus : Corpus or iterable of Utterance

    Returns
    -------
    dict
        Speaker id -> ProsodyStats, sorted by speaker; speakers without any
        prosody are left out.
    """
    by_speaker: dict[str, list[np.ndarray]] = {}
    for u in corpus:
        if u.has_prosody:
            by_speaker.setdefault(u.speaker, []).append(u.prosody)
    if not by_speaker:
        name = getattr(corpus, "name", "corpus")
        raise InputError(f"speaker_stats: no utterance in {name} has prosody; extract prosody first")
    return {spk: prosody_stats(by_speaker[spk]) for spk in sorted(by_speaker)}


def normalize(features, stats: ProsodyStats) -> np.ndarray:
    """z-scores ``(features - mean) / scale``; shape (..., 6) kept."""
    return (_features(features, "normalize") - stats.mean) / stats.scale


def denormalize(z, stats: ProsodyStats) -> np.ndarray:
    """Inverse of :func:`normalize`: ``z * scale + mean``."""
    return _features(z, "denormalize") * stats.scale + stats.mean
