"""Sentence skeletons and speakers: the emotion-independent draws of the synthetic corpus.

A *sentence skeleton* is drawn once per sentence id: syllables grouped in
words and phrases, relative syllable durations, onset/coda fractions (the
voiced nucleus), stressed syllables, pitch accents with their strengths,
phrase command amplitudes, and the head directions attached to accents and
phrases. Every emotion renders the same skeleton, as in the paper's corpus
(the same sentences spoken in each emotion), so renditions can be aligned
by DTW.

A *speaker* (:class:`SpeakerStyle`) departs from the reference speaker
``spk00`` in voice, tempo, head-motion gains and posture, again for every
emotion alike.

:mod:`bayeshead.synthetic.generator` renders them per emotion and
re-exports these names.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from bayeshead._random import as_generator
from bayeshead.synthetic.parameters import SYLLABLES_PER_SENTENCE

_ACCENT_PROBABILITY = 0.7  # share of words carrying a pitch accent
_SIDE_JITTER = 0.05  # relative spread of the yaw/roll size of an accent's movement


# ----------------------------------------------------------------------------
# Skeletons
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SentenceSkeleton:
    """The emotion-independent text structure of one sentence.

    Attributes
    ----------
    sentence : str
        Sentence id (``s012``).
    weights : ndarray, shape (n,)
        Relative syllable durations (phrase-final lengthening included).
    onset_fraction, coda_fraction : ndarray, shape (n,)
        Fractions of each syllable before and after its voiced nucleus.
    stressed : ndarray of bool, shape (n,)
        Lexically stressed syllable of each word.
    accent : ndarray, shape (n,)
        Pitch-accent strength in [0.4, 1] on accented syllables, 0 elsewhere.
    accent_direction : ndarray, shape (n, 3)
        Head drive direction of each syllable's accent (pitch component 1,
        a nod; yaw and roll one side per sentence, magnitude in [0.95, 1.05]).
    phrase_start : ndarray of bool, shape (n,)
        True at the first syllable of each phrase (always at syllable 0).
    phrase_amplitude : ndarray, shape (n_phrases,)
        Fujisaki phrase command amplitudes (ln F0 units).
    phrase_direction : ndarray, shape (n_phrases, 3)
        Head target direction held during each phrase (per angle the side
        alternates between phrases, magnitude in [0.6, 1.4]).
    """

    sentence: str
    weights: np.ndarray
    onset_fraction: np.ndarray
    coda_fraction: np.ndarray
    stressed: np.ndarray
    accent: np.ndarray
    accent_direction: np.ndarray
    phrase_start: np.ndarray
    phrase_amplitude: np.ndarray
    phrase_direction: np.ndarray

    @property
    def n_syllables(self) -> int:
        return int(self.weights.size)

    @property
    def n_phrases(self) -> int:
        return int(self.phrase_amplitude.size)


def draw_skeleton(sentence: str, *, rng=None) -> SentenceSkeleton:
    """Draw the text structure of one sentence.

    Parameters
    ----------
    sentence : str
        Sentence id stored in the skeleton.
    rng : Generator, int or None
    """
    rng = as_generator(rng)
    lo, hi = SYLLABLES_PER_SENTENCE
    n = int(rng.integers(lo, hi + 1))
    sizes = []
    while sum(sizes) < n:
        sizes.append(int(rng.choice([1, 2, 3], p=[0.35, 0.45, 0.2])))
    sizes[-1] -= sum(sizes) - n
    sizes = [s for s in sizes if s > 0]
    word_start = np.cumsum([0] + sizes[:-1])
    n_words = len(sizes)

    stressed = np.zeros(n, dtype=bool)
    accent = np.zeros(n)
    stress_index = word_start + np.array([rng.integers(0, s) for s in sizes])
    stressed[stress_index] = True
    accented = rng.random(n_words) < _ACCENT_PROBABILITY
    strength = rng.uniform(0.4, 1.0, n_words)

    n_phrases = 1 if n_words < 4 else (2 if n_words < 8 else int(rng.integers(2, 4)))
    # Phrase boundaries at word boundaries, near even spacing.
    cuts = np.linspace(0, n_words, n_phrases + 1)[1:-1] + rng.uniform(-0.5, 0.5, n_phrases - 1)
    first_word = np.concatenate([[0], np.clip(np.round(cuts).astype(int), 1, n_words - 1)])
    first_word = np.unique(first_word)
    n_phrases = first_word.size
    phrase_of_word = np.searchsorted(first_word, np.arange(n_words), side="right") - 1
    for p in range(n_phrases):  # every phrase carries at least one accent
        words = np.flatnonzero(phrase_of_word == p)
        if not accented[words].any():
            accented[words[np.argmax(strength[words])]] = True
    accent[stress_index[accented]] = strength[accented]

    phrase_start = np.zeros(n, dtype=bool)
    phrase_start[word_start[first_word]] = True
    phrase_final = np.roll(phrase_start, -1)
    phrase_final[-1] = True
    weights = rng.lognormal(0.0, 0.2, n) * np.where(phrase_final, 1.35, 1.0) * np.where(stressed, 1.15, 1.0)
    weights /= weights.mean()

    amplitude = rng.uniform(0.1, 0.2, n_phrases)
    amplitude[0] = rng.uniform(0.17, 0.28)
    # Nods go one way (pitch 1); yaw and roll lean to one side per sentence
    # (the same side at every accent), with bounded per-accent sizes, so the
    # whole head movement stays a consistent function of the accents.
    side = rng.choice([-1.0, 1.0], size=3)
    direction = side * rng.uniform(1.0 - _SIDE_JITTER, 1.0 + _SIDE_JITTER, (n, 3))
    direction[:, 0] = 1.0
    return SentenceSkeleton(
        sentence=str(sentence),
        weights=_frozen(weights),
        onset_fraction=_frozen(rng.uniform(0.15, 0.35, n)),
        coda_fraction=_frozen(rng.uniform(0.05, 0.2, n)),
        stressed=_frozen(stressed),
        accent=_frozen(accent),
        accent_direction=_frozen(direction),
        phrase_start=_frozen(phrase_start),
        phrase_amplitude=_frozen(amplitude),
        phrase_direction=_frozen(_alternating(n_phrases, rng)),
    )


def _alternating(n: int, rng) -> np.ndarray:
    """Phrase head targets (n, 3): per angle alternating signs, magnitudes U(0.6, 1.4).

    The head moves to the other side at each phrase boundary; the bounded
    magnitudes keep the sentence-to-sentence spread of head activity moderate.
    """
    first = rng.choice([-1.0, 1.0], size=3)
    signs = first * (-1.0) ** np.arange(n)[:, None]
    return signs * rng.uniform(0.6, 1.4, (n, 3))


# ----------------------------------------------------------------------------
# Speakers
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SpeakerStyle:
    """How a speaker departs from the reference speaker ``spk00``.

    Attributes
    ----------
    speaker : str
    f0_factor, tempo_factor : float
        Multipliers of the base F0 and of the durations.
    motion_gain : ndarray, shape (3,)
        Multiplier of every head drive and drift per angle.
    posture_offset : ndarray, shape (3,)
        Added to the emotion's posture (deg).
    """

    speaker: str
    f0_factor: float = 1.0
    tempo_factor: float = 1.0
    motion_gain: np.ndarray = dataclasses.field(default_factory=lambda: _frozen(np.ones(3)))
    posture_offset: np.ndarray = dataclasses.field(default_factory=lambda: _frozen(np.zeros(3)))


def speaker_id(index: int) -> str:
    """Id of speaker ``index`` (``spk00``, ``spk01``, ...)."""
    return f"spk{int(index):02d}"


def draw_speaker(index: int, *, rng=None) -> SpeakerStyle:
    """Speaker ``index``: the reference style for 0, a random departure otherwise.

    Other speakers differ in voice (F0 factor, log-sd 0.2), tempo (log-sd
    0.06), head-motion gains (log-sd 0.15 per angle) and posture (sd 2 deg).
    """
    if index == 0:
        return SpeakerStyle(speaker_id(0))
    rng = as_generator(rng)
    return SpeakerStyle(
        speaker_id(index),
        f0_factor=float(np.exp(0.2 * rng.standard_normal())),
        tempo_factor=float(np.exp(0.06 * rng.standard_normal())),
        motion_gain=_frozen(np.exp(0.15 * rng.standard_normal(3))),
        posture_offset=_frozen(2.0 * rng.standard_normal(3)),
    )


def _frozen(a) -> np.ndarray:
    arr = np.array(a, copy=True)
    arr.setflags(write=False)
    return arr
