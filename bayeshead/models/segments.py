"""Segmentation of utterances by head-pose cluster (docs/method/model.md).

The per-frame cluster labels of the head motion (120 Hz) are brought to the
prosody rate (60 Hz) and cut each utterance into runs of constant label. Each
run is one segment: its prosody trains the HMM of its cluster, and the
sequence of segment labels of an utterance feeds the bigram. This replaces
forced alignment (paper Sec. V-A).

Rate conversion: prosody frame ``i`` (time ``i / 60`` s) takes the label of
motion frame ``2 i`` (time ``2 i / 120`` s, the same instant). With two motion
frames per prosody frame a majority vote has no majority when they disagree,
so "majority, ties to the first" is exactly "the first"; this keeps
``n_prosody_frames(T) = ceil(T / 2)`` frames (the package convention, see
:func:`bayeshead.features.derivatives.n_prosody_frames`).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.emotions import normalize_emotion

__all__ = [
    "Segments",
    "labels_to_prosody_rate",
    "segment_labels",
    "cut_segments",
    "group_segments",
    "group_label_sequences",
]


def _check_labels(labels, *, name: str) -> np.ndarray:
    arr = np.asarray(labels)
    if arr.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array of cluster labels, got shape {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise InputError(f"{name}: expected integer cluster labels, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    if arr.size and arr.min() < 0:
        raise InputError(f"{name}: cluster labels must be non-negative, got minimum {arr.min()}")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Segments:
    """Runs of constant cluster label in one utterance (60 Hz frames).

    Attributes
    ----------
    starts : ndarray of int64, shape (n,)
        First frame of each segment.
    lengths : ndarray of int64, shape (n,)
        Frames per segment (>= 1); ``starts[j + 1] == starts[j] + lengths[j]``.
    labels : ndarray of int64, shape (n,)
        Cluster of each segment; consecutive labels differ.
    """

    starts: np.ndarray
    lengths: np.ndarray
    labels: np.ndarray

    def __post_init__(self):
        for name in ("starts", "lengths", "labels"):
            arr = np.array(getattr(self, name), dtype=np.int64, copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n = self.labels.shape
        if self.starts.shape != n or self.lengths.shape != n or self.labels.ndim != 1:
            raise InputError(
                f"Segments: starts, lengths and labels must be 1-D of equal length, got "
                f"{self.starts.shape}, {self.lengths.shape}, {self.labels.shape}"
            )
        if n[0]:
            if self.starts[0] != 0 or np.any(self.lengths < 1) or np.any(
                self.starts[1:] != self.starts[:-1] + self.lengths[:-1]
            ):
                raise InputError("Segments: segments must start at frame 0, be contiguous and non-empty")
            if np.any(self.labels[1:] == self.labels[:-1]):
                raise InputError("Segments: consecutive segments must have different labels")

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @property
    def n_frames(self) -> int:
        """Total frames covered (the utterance length at 60 Hz)."""
        return int(self.lengths.sum())

    def frame_labels(self) -> np.ndarray:
        """The per-frame labels these segments were cut from, shape (n_frames,)."""
        return np.repeat(self.labels, self.lengths)


def labels_to_prosody_rate(labels) -> np.ndarray:
    """Cluster labels at 120 Hz -> 60 Hz (prosody frame ``i`` from motion frame ``2 i``).

    Parameters
    ----------
    labels : array_like of int, shape (T,)
        Per-frame cluster labels of the head motion at 120 Hz.

    Returns
    -------
    ndarray of int64, shape (ceil(T / 2),)
    """
    return _check_labels(labels, name="labels")[::2].copy()


def segment_labels(labels) -> Segments:
    """Cut a label sequence into runs of constant label.

    Parameters
    ----------
    labels : array_like of int, shape (T',)
        Per-frame cluster labels at the prosody rate (60 Hz).

    Returns
    -------
    Segments
    """
    arr = _check_labels(labels, name="labels")
    if arr.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return Segments(empty, empty, empty)
    change = np.flatnonzero(arr[1:] != arr[:-1]) + 1
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [arr.size]]))
    return Segments(starts, lengths, arr[starts])


def cut_segments(prosody, segments: Segments) -> list[np.ndarray]:
    """The prosody frames of every segment.

    Parameters
    ----------
    prosody : array_like, shape (T', F)
        Prosodic features of the utterance at 60 Hz (usually z-normalised).
    segments : Segments
        Segmentation of the same utterance (``segments.n_frames == T'``).

    Returns
    -------
    list of ndarray, shape (lengths[j], F)
        One array per segment, in order (read-only views of one float64 copy).
    """
    arr = np.array(prosody, dtype=np.float64, copy=True)
    if arr.ndim != 2:
        raise InputError(f"prosody: expected a 2-D array (frames, features), got shape {arr.shape}")
    if arr.shape[0] != segments.n_frames:
        raise InputError(
            f"prosody: has {arr.shape[0]} frames but the segments cover {segments.n_frames}; "
            "labels and prosody must be at the same (60 Hz) rate"
        )
    arr.setflags(write=False)
    return [arr[s : s + n] for s, n in zip(segments.starts.tolist(), segments.lengths.tolist())]


def group_segments(
    prosody: Sequence, segments: Sequence[Segments], emotions: Sequence[str]
) -> dict[tuple[str, int], list[np.ndarray]]:
    """Collect the segments of many utterances by (emotion, cluster).

    Parameters
    ----------
    prosody : sequence of array_like, shape (T'_u, F)
        Prosody of each utterance (60 Hz).
    segments : sequence of Segments
        Segmentation of each utterance.
    emotions : sequence of str
        Emotion of each utterance (aliases accepted).

    Returns
    -------
    dict
        ``(emotion, cluster) -> list of (L, F) arrays`` in utterance order, the
        input of :meth:`bayeshead.models.cluster_hmm.ClusterHMMSet.fit`.
        Segments of every length are kept; the HMM fit decides which are too
        short.
    """
    if not (len(prosody) == len(segments) == len(emotions)):
        raise InputError(
            f"group_segments: prosody, segments and emotions must have equal lengths, got "
            f"{len(prosody)}, {len(segments)}, {len(emotions)}"
        )
    out: dict[tuple[str, int], list[np.ndarray]] = {}
    for u, (feat, segs, emo) in enumerate(zip(prosody, segments, emotions)):
        emotion = normalize_emotion(emo, where=f"emotions[{u}]")
        for label, piece in zip(segs.labels.tolist(), cut_segments(feat, segs)):
            out.setdefault((emotion, int(label)), []).append(piece)
    return out


def group_label_sequences(segments: Sequence[Segments], emotions: Sequence[str]) -> dict[str, list[np.ndarray]]:
    """Segment-label sequences of many utterances by emotion (input of the bigram).

    Parameters
    ----------
    segments : sequence of Segments
        Segmentation of each utterance.
    emotions : sequence of str
        Emotion of each utterance (aliases accepted).

    Returns
    -------
    dict
        ``emotion -> list of int64 arrays`` (one per utterance, in order), as
        :meth:`bayeshead.models.bigram.BigramModel.fit` takes them. Segments
        of every length count, including those too short for an HMM.
    """
    if len(segments) != len(emotions):
        raise InputError(
            f"group_label_sequences: segments and emotions must have equal lengths, got "
            f"{len(segments)} and {len(emotions)}"
        )
    out: dict[str, list[np.ndarray]] = {}
    for u, (segs, emo) in enumerate(zip(segments, emotions)):
        out.setdefault(normalize_emotion(emo, where=f"emotions[{u}]"), []).append(segs.labels.copy())
    return out
