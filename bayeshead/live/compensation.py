"""Amplitude compensation of the live stream's causal decoding.

At a short lookahead the fixed-lag decoder's cluster posteriors are flatter
than the offline smoothed ones, and the pose regression sees less of the
speech after frame ``t``, so the stream's base pose is a more cautious
estimate: it moves less than :meth:`HeadMotionSynthesizer.synthesize_wav
<bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.synthesize_wav>`
makes the head move for the same audio (on the shipped corpus at the
default lookahead: standard deviations and ranges 12-23 % smaller). A
:class:`StreamCompensation` holds one gain per emotion and angle that scales
the stream's base pose about the emotion's mean pose (the mean of its
cluster means) to the offline amplitude. The canonical correlation with the
offline output does not change (it is invariant to the gain).

:func:`fit_compensation` measures the gains on training audio: for each
sentence the offline output and the stream's, both without noise
(``alpha = 0``), at the stream's lookahead; per emotion and angle the gain
is the geometric mean of two ratios, offline over live, of the mean
per-sentence standard deviation and of the mean per-sentence range (the
filtered output's range is larger for its sd than the offline one's, so no
gain matches both; docs/live.md has the measurements).

A compensation belongs to one model (its ``model_id``) and one lookahead
(in 60 Hz frames); :class:`~bayeshead.live.stream.HeadMotionStream`
refuses any other. It is stored as JSON.
"""
from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from bayeshead._errors import FileFormatError, InputError
from bayeshead.data.emotions import normalize_emotion
from bayeshead.geometry.rotations import ANGLE_NAMES
from bayeshead.live._prosody import PRAAT_FRAMES

FORMAT = "bayeshead.stream_compensation/1"

__all__ = ["StreamCompensation", "fit_compensation", "load_compensation"]


@dataclasses.dataclass(frozen=True)
class StreamCompensation:
    """Gains that scale a stream's base pose to the offline amplitude.

    Attributes
    ----------
    model_id : str
        The model they were measured for.
    lag : int
        The stream's lookahead in 60 Hz frames.
    gains : dict
        emotion -> ndarray (3,) of gains (pitch, yaw, roll), positive.
    n_sentences : dict
        emotion -> sentences they were measured on.
    praat_frames : int or None
        The stream's 60 Hz frames per Praat run (default the stream's
        default); None for a file written by an earlier stream (one frame
        per run at Praat's 1/120 s step), which no stream of today matches.
    """

    model_id: str
    lag: int
    gains: dict
    n_sentences: dict
    praat_frames: int | None = PRAAT_FRAMES

    def describe_praat(self) -> str:
        """How the measuring stream ran Praat, for messages."""
        if self.praat_frames is None:
            return "measured by an earlier version of the stream"
        return f"measured with {self.praat_frames} frame(s) per Praat run"

    def gain(self, emotion: str) -> np.ndarray | None:
        """The emotion's gains, or None when it was not measured (the stream then leaves it unscaled)."""
        g = self.gains.get(emotion)
        return None if g is None else np.asarray(g, dtype=float)

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "model_id": self.model_id,
            "lookahead_frames": int(self.lag),
            "gains": {e: [float(x) for x in g] for e, g in self.gains.items()},
            "n_sentences": {e: int(n) for e, n in self.n_sentences.items()},
            **({} if self.praat_frames is None else {"praat_frames": int(self.praat_frames)}),
        }

    def save(self, path) -> Path:
        """Write the JSON file atomically (a temporary file, then :func:`os.replace`)."""
        path = Path(path)
        with tempfile.NamedTemporaryFile("w", dir=path.parent or ".", suffix=".tmp", delete=False) as f:
            json.dump(self.to_json(), f, indent=1)
        os.replace(f.name, path)
        return path


def load_compensation(path) -> StreamCompensation:
    """Read a compensation file written by :meth:`StreamCompensation.save` (checked, never executed)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such compensation file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{path}: not a JSON compensation file ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise FileFormatError(f"{path}: not a stream compensation (expected format {FORMAT!r})")
    try:
        lag = d["lookahead_frames"]
        if isinstance(lag, bool) or not isinstance(lag, int) or lag < 0:
            raise ValueError(f"lookahead_frames {lag!r} is not an integer >= 0")
        gains, counts = {}, {}
        for e, g in d["gains"].items():
            name = normalize_emotion(e)
            a = np.asarray(g, dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
                raise ValueError(f"gains of {e!r} {g!r} are not three finite positive numbers")
            gains[name] = a
            counts[name] = int(d["n_sentences"][e])
        frames = d.get("praat_frames")  # absent: written before the stream had the option
        if frames is not None and (isinstance(frames, bool) or not isinstance(frames, int) or frames < 1):
            raise ValueError(f"praat_frames {frames!r} is not an integer >= 1")
        return StreamCompensation(str(d["model_id"]), lag, gains, counts, frames)
    except (KeyError, TypeError, ValueError, AttributeError, InputError) as exc:
        raise FileFormatError(f"{path}: bad stream compensation ({exc})") from None


def _amplitude(motions) -> np.ndarray:
    """(2, 3): the mean per-sentence sd and range of each angle (the Table I statistics)."""
    from bayeshead.analysis.statistics import per_sentence_statistics

    st = per_sentence_statistics(motions)
    return np.array([[st[f"{k}_{a}"].mean() for a in ANGLE_NAMES] for k in ("std", "range")])


def fit_compensation(model, items, *, lookahead: float | None = None, praat_frames: int | None = None,
                     progress=None) -> StreamCompensation:
    """Measure the gains on training audio (see the module notes).

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    items : iterable of (path, emotion)
        WAV files of sentences the model was fitted on (or any speech of its
        speakers), at least two per emotion measured.
    lookahead : float, optional
        The stream's lookahead in seconds (default: the stream's default).
    praat_frames : {1, 2}, optional
        The stream's frames per Praat run (default: the stream's default).
    progress : callable(str), optional
        Called once per sentence.
    """
    from bayeshead.features.audio import load_audio
    from bayeshead.live.stream import HeadMotionStream

    model._check_fitted()
    items = [(Path(p), model._emotion(e)) for p, e in items]
    outputs: dict[str, tuple[list, list]] = {}  # emotion -> (offline, live) per sentence, cut to the shorter
    lag = None
    for k, (path, e) in enumerate(items):
        if progress is not None:
            progress(f"[compensation] {k + 1}/{len(items)} {path.name} ({e})")
        audio = load_audio(path)
        kw = {} if praat_frames is None else {"praat_frames": praat_frames}
        stream = HeadMotionStream(model, e, sample_rate=audio.sample_rate, lookahead=lookahead, alpha=0.0, rng=0, **kw)
        lag, frames = stream.lag, stream.praat_frames
        live = np.concatenate([stream.push(audio.samples).angles, stream.flush().angles])
        offline = model.synthesize_wav(path, e, alpha=0.0, rng=0).angles
        n = min(live.shape[0], offline.shape[0])
        off, liv = outputs.setdefault(e, ([], []))
        off.append(offline[:n])
        liv.append(live[:n])
    if lag is None:
        raise InputError("items: no audio given; expected (wav, emotion) pairs of the model's training speech")
    gains, counts = {}, {}
    for e, (off, liv) in outputs.items():
        if len(off) < 2:
            raise InputError(f"items: {len(off)} sentence(s) of {e!r}; the gains need at least 2 per emotion")
        so, sl = _amplitude(off), _amplitude(liv)
        if np.any(sl <= 0) or np.any(so <= 0):
            raise InputError(f"items: the {e!r} sentences do not move an angle (sd or range 0); cannot scale it")
        gains[e] = np.sqrt((so[0] / sl[0]) * (so[1] / sl[1]))
        counts[e] = len(off)
    return StreamCompensation(model_id_of(model), int(lag), gains, counts, int(frames))


def model_id_of(model) -> str:
    """The model's id: the digest of its arrays, as its folder has it (saved or not)."""
    from bayeshead.models.store import arrays_digest

    return arrays_digest(model.to_arrays()[1])
