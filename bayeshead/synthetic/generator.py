"""The synthetic expressive-speech corpus: sentence skeletons rendered per emotion.

The process (documented in full in ``data_synthetic/README.md``):

1. A *sentence skeleton* is drawn once per sentence id, and every emotion
   renders the same one (:mod:`bayeshead.synthetic.skeleton` says what it
   holds).
2. A *rendition* (sentence x emotion x speaker) scales the timing by the
   emotion's tempo (with small jitter), builds ``ln F0`` from Fujisaki phrase
   and accent commands, voices the syllable nuclei only, and builds the
   energy in dB at syllable rate with accent emphasis, declination and
   silences; small band-limited F0 jitter and loudness shimmer are added
   (micro-prosody the head does not follow).
3. Head rotation per angle is a damped second-order system (about 2 Hz)
   driven mainly by the accent commands (nods with a consistent direction
   and lag; yaw and roll lean to one side per sentence at every accent; a
   per-nod size factor) and by the loudness, both as excursions that return
   to the posture; the response is soft-limited (strong accents reach about
   the same nod pose). Smaller phrase-level targets that alternate sides,
   rare prosody-independent gestures (a gamma renewal process of Hann
   pulses) and a small smooth drift are added, then per-angle activity
   factors per rendition, the emotion's posture and a small white
   measurement noise. Most of the head movement is a deterministic
   function of the prosodic events, so the per-sentence CCA with the
   sentence's own prosody is clearly above the CCA with another sentence's
   prosody (the chance level of a 3 x 6 CCA on ~180 frames, ~0.6).

Head motion is produced at 120 Hz with ``T`` frames; prosody at 60 Hz with
``ceil(T / 2)`` frames, frame ``j`` at time ``j / 60`` s (the 120 Hz frame
``2 j``). The stored F0 is interpolated linearly through unvoiced frames and
held at the ends, like Praat's *Interpolate*.

Randomness is a tree of spawned generators: one child per sentence (its
skeleton and, below it, one child per speaker and emotion) and one per
speaker. A sentence is therefore identical whatever ``n_sentences`` or the
set of emotions asked for, and markers never change the motion.
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np
from scipy import signal

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.data.corpus import MOTION_RATE, PROSODY_RATE, Corpus, Utterance
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.features.derivatives import prosody_features
from bayeshead.synthetic.markers import head_translation, render_markers
from bayeshead.synthetic.parameters import (
    BASE_SYLLABLE_S,
    EMOTION_PARAMETERS,
    ENERGY_FLOOR_DB,
    NOISE_SD_DEG,
    EmotionParameters,
)
from bayeshead.synthetic.skeleton import (
    SentenceSkeleton,
    SpeakerStyle,
    _frozen,
    draw_skeleton,
    draw_speaker,
    speaker_id,
)

# Fujisaki model constants (Fujisaki & Hirose 1984; common values for speech).
_PHRASE_ALPHA = 3.0  # 1/s, phrase control
_ACCENT_BETA = 20.0  # 1/s, accent control
_ACCENT_CEILING = 0.9
_ACCENT_LN = 0.4  # ln F0 per unit accent strength at f0_accent_scale 1
_STRESS_ONLY_ACCENT = 0.15  # accent strength of a stressed syllable without pitch accent
_PHRASE_LEAD_S = 0.25  # phrase command before the phrase's first syllable
_LEAD_SILENCE_S = 0.12
_TRAIL_SILENCE_S = 0.15
_PAUSE_S = 0.18
_RAMP_S = 0.05  # energy ramp from speech to silence
_DECLINATION_DB = 4.0  # loudness drop across a phrase
_GESTURE_WIDTH_S = 0.3
_GESTURE_SHAPE = 4.0  # gamma shape of the intervals between gestures
_MARKER_TRANSLATION_MM = 2.0
_MARKER_TRANSLATION_TIME_S = 1.5
_DT = 1.0 / MOTION_RATE
_JITTER_LN = 0.015  # sd of the F0 micro-variation (ln units)
_SHIMMER_DB = 1.0  # sd of the loudness micro-variation during speech (dB)
_MICRO_HZ = 8.0  # bandwidth of both micro-variations
_ACTIVITY_RHO = 0.7  # correlation of the per-angle activity factors (log scale)


# ----------------------------------------------------------------------------
# Renditions
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class Rendition:
    """Ground truth of one synthetic utterance.

    Attributes
    ----------
    utterance_id, sentence, emotion, speaker : str
    f0_hz : ndarray, shape (T',)
        True Fujisaki F0 at the 60 Hz prosody frames (defined in unvoiced
        frames too).
    voiced : ndarray of bool, shape (T',)
        Voicing of each prosody frame (syllable nuclei).
    f0_interpolated : ndarray, shape (T',)
        The stored F0 feature: ``f0_hz`` on voiced frames, linear
        interpolation between them, nearest value held at the ends.
    energy_db : ndarray, shape (T',)
        The stored energy feature (dB re full scale).
    motion : ndarray, shape (T, 3)
        Head rotation (pitch, yaw, roll) in degrees at 120 Hz.
    syllables_s : ndarray, shape (n, 2)
        Start and end time of every syllable (s).
    nuclei_s : ndarray, shape (n, 2)
        Start and end time of every voiced nucleus (s).
    accents_s : ndarray, shape (n_accents,)
        Onset times of the accent commands (s).
    phrases_s : ndarray, shape (n_phrases,)
        Start time of the first syllable of every phrase (s).
    """

    utterance_id: str
    sentence: str
    emotion: str
    speaker: str
    f0_hz: np.ndarray
    voiced: np.ndarray
    f0_interpolated: np.ndarray
    energy_db: np.ndarray
    motion: np.ndarray
    syllables_s: np.ndarray
    nuclei_s: np.ndarray
    accents_s: np.ndarray
    phrases_s: np.ndarray

    @property
    def n_frames(self) -> int:
        """Head-motion frames ``T`` at 120 Hz."""
        return int(self.motion.shape[0])

    @property
    def duration(self) -> float:
        """Duration in seconds (``T / 120``)."""
        return self.n_frames / MOTION_RATE

    @property
    def prosody(self) -> np.ndarray:
        """The stored prosody features, shape ``(T', 6)``."""
        return prosody_features(self.f0_interpolated, self.energy_db, rate=PROSODY_RATE)


def render(
    skeleton: SentenceSkeleton,
    emotion: str,
    *,
    speaker: SpeakerStyle | None = None,
    parameters: EmotionParameters | None = None,
    utterance_id: str | None = None,
    rng=None,
    head_rng=None,
) -> Rendition:
    """Render a sentence skeleton in one emotion.

    Parameters
    ----------
    skeleton : SentenceSkeleton
    emotion : str
        Emotion label (aliases accepted).
    speaker : SpeakerStyle, optional
        Default: the reference speaker ``spk00``.
    parameters : EmotionParameters, optional
        Default: :data:`EMOTION_PARAMETERS` of ``emotion`` (pass others to
        explore the process).
    utterance_id : str, optional
        Default ``{sentence}_{emotion}``.
    rng : Generator, int or None
    head_rng : Generator, int or None, optional
        If given, the head motion's own randomness (per-nod sizes, gestures,
        drift, activity factors, posture, measurement noise) is drawn from
        it instead of ``rng``. The speech (timing, F0, energy) is still drawn
        from ``rng`` and comes out the same, so renders of one ``rng`` with
        different ``head_rng`` are independent draws of the head motion given
        the same speech: the process's conditional distribution of motion
        given prosody. Default: everything from ``rng``.
    """
    emotion = normalize_emotion(emotion, where="emotion")
    speaker = SpeakerStyle(speaker_id(0)) if speaker is None else speaker
    par = EMOTION_PARAMETERS[emotion] if parameters is None else parameters
    rng = as_generator(rng)
    head = rng if head_rng is None else as_generator(head_rng)

    syl, nuc, phrase_t = _timing(skeleton, par.tempo * speaker.tempo_factor, rng)
    end_s = syl[-1, 1] + _TRAIL_SILENCE_S * rng.uniform(0.8, 1.2)
    n_frames = max(int(np.ceil(end_s * MOTION_RATE)), 2)
    t = np.arange(n_frames) * _DT

    # Accent commands: pitch accents, and weak ones on stressed syllables without accent.
    strength = np.where(skeleton.accent > 0, skeleton.accent, np.where(skeleton.stressed, _STRESS_ONLY_ACCENT, 0.0))
    acc = np.flatnonzero(strength > 0)
    spoken = strength[acc] * np.exp(0.1 * rng.standard_normal(acc.size))  # as realised in this rendition
    t1, t2 = nuc[acc, 0] - 0.03, nuc[acc, 1] - 0.02
    f0 = _fujisaki_f0(t, par, speaker, skeleton.phrase_amplitude, phrase_t, spoken, t1, t2, rng)
    voiced = np.any((t[:, None] >= nuc[None, :, 0]) & (t[:, None] < nuc[None, :, 1]), axis=1)
    energy, speech_mask, speech_db = _energy_db(t, skeleton, par, syl, rng)
    loudness = speech_mask * (speech_db - par.energy_level_db) / 10.0
    # Micro-prosody the head does not follow: F0 jitter and loudness shimmer.
    f0 = f0 * np.exp(_JITTER_LN * _band_noise(t.size, rng))
    energy = energy + _SHIMMER_DB * speech_mask * _band_noise(t.size, rng)
    motion = _head_motion(
        t, skeleton, par, speaker, spoken, skeleton.accent_direction[acc], t1, t2, phrase_t, loudness, head
    )

    even = slice(None, None, 2)
    t60 = t[even]
    f0_60, voiced_60 = f0[even], voiced[even]
    if voiced_60.any():
        f0_interp = np.interp(t60, t60[voiced_60], f0_60[voiced_60])
    else:  # cannot happen with >= 9 syllables; keeps the contour finite regardless
        f0_interp = np.full(t60.shape, float(np.exp(np.mean(np.log(f0)))))
    uid = f"{skeleton.sentence}_{emotion}" if utterance_id is None else str(utterance_id)
    return Rendition(
        utterance_id=uid,
        sentence=skeleton.sentence,
        emotion=emotion,
        speaker=speaker.speaker,
        f0_hz=_frozen(f0_60),
        voiced=_frozen(voiced_60),
        f0_interpolated=_frozen(f0_interp),
        energy_db=_frozen(energy[even]),
        motion=_frozen(motion),
        syllables_s=_frozen(syl),
        nuclei_s=_frozen(nuc),
        accents_s=_frozen(nuc[skeleton.accent > 0, 0] - 0.03),
        phrases_s=_frozen(phrase_t),
    )


def _timing(skeleton: SentenceSkeleton, tempo: float, rng):
    """Syllable and nucleus spans (s) and phrase start times."""
    n = skeleton.n_syllables
    dur = BASE_SYLLABLE_S * tempo * skeleton.weights * np.exp(0.06 * rng.standard_normal(n))
    pause = np.zeros(n)
    boundary = np.flatnonzero(skeleton.phrase_start[1:])  # syllables ending a non-final phrase
    pause[boundary] = _PAUSE_S * tempo * rng.uniform(0.8, 1.2, boundary.size)
    start = _LEAD_SILENCE_S * rng.uniform(0.8, 1.2) + np.concatenate([[0.0], np.cumsum(dur + pause)[:-1]])
    syl = np.column_stack([start, start + dur])
    nuc = np.column_stack([start + skeleton.onset_fraction * dur, start + (1.0 - skeleton.coda_fraction) * dur])
    return syl, nuc, start[skeleton.phrase_start]


def _fujisaki_f0(t, par, speaker, phrase_amplitude, phrase_t, accent, t1, t2, rng) -> np.ndarray:
    """F0 (Hz) on the grid ``t`` from phrase and accent commands (accent strengths in [0, 1])."""
    log_f0 = np.full(t.shape, np.log(par.f0_base_hz * speaker.f0_factor) + 0.02 * rng.standard_normal())
    amp_p = phrase_amplitude * par.f0_phrase_scale * np.exp(0.1 * rng.standard_normal(phrase_amplitude.size))
    for a, t0 in zip(amp_p, phrase_t - _PHRASE_LEAD_S):
        u = np.maximum(t - t0, 0.0)
        log_f0 += a * _PHRASE_ALPHA**2 * u * np.exp(-_PHRASE_ALPHA * u)
    log_f0 += _accent_shapes(t, t1, t2) @ (accent * _ACCENT_LN * par.f0_accent_scale)
    return np.exp(log_f0)


def _accent_shapes(t, t1, t2) -> np.ndarray:
    """Accent-command responses ``Ga(t - t1) - Ga(t - t2)``, shape (len(t), n_accents)."""
    return _accent_response(t[:, None] - t1[None, :]) - _accent_response(t[:, None] - t2[None, :])


def _accent_response(u: np.ndarray) -> np.ndarray:
    u = np.maximum(u, 0.0)
    return np.minimum(1.0 - (1.0 + _ACCENT_BETA * u) * np.exp(-_ACCENT_BETA * u), _ACCENT_CEILING)


def _energy_db(t, skeleton, par, syl, rng):
    """Energy (dB) on ``t``, the speech mask in [0, 1] and the speech-only contour."""
    mid = syl.mean(axis=1)
    phrase_index = np.cumsum(skeleton.phrase_start) - 1
    first = np.flatnonzero(skeleton.phrase_start)
    last = np.concatenate([first[1:] - 1, [skeleton.n_syllables - 1]])
    span = np.maximum(syl[last[phrase_index], 1] - syl[first[phrase_index], 0], 1e-3)
    position = (mid - syl[first[phrase_index], 0]) / span
    peak = (
        par.energy_level_db
        + par.energy_accent_db * skeleton.accent
        + 1.5 * skeleton.stressed
        - _DECLINATION_DB * position
        + 0.8 * rng.standard_normal(skeleton.n_syllables)
    )
    peak_t = np.interp(t, mid, peak)
    k = np.clip(np.searchsorted(syl[:, 0], t, side="right") - 1, 0, skeleton.n_syllables - 1)
    phase = np.clip((t - syl[k, 0]) / (syl[k, 1] - syl[k, 0]), 0.0, 1.0)
    speech_db = peak_t - par.energy_dip_db * np.cos(np.pi * phase) ** 2
    # Distance outside the nearest syllable (0 inside): smooth ramps into silence.
    outside = np.maximum(syl[None, :, 0] - t[:, None], 0.0) + np.maximum(t[:, None] - syl[None, :, 1], 0.0)
    dist = outside.min(axis=1)
    mask = np.where(dist < _RAMP_S, 0.5 * (1.0 + np.cos(np.pi * np.minimum(dist / _RAMP_S, 1.0))), 0.0)
    energy = ENERGY_FLOOR_DB + mask * (speech_db - ENERGY_FLOOR_DB)
    return energy, mask, speech_db


def _head_motion(t, skeleton, par, speaker, accent, accent_dir, t1, t2, phrase_t, loudness, rng) -> np.ndarray:
    """Head rotation (T, 3) in degrees from the drives (see module doc)."""
    n = t.size
    duration = n * _DT
    # Nods follow the accent commands; the drive is advanced by the head system's
    # low-frequency group delay 2 z / w, so that accent_lag_s is the lag of the
    # head behind the voice.
    natural = 2.0 * np.pi * np.asarray(par.natural_hz)
    lead = 2.0 * np.asarray(par.damping) / natural - par.accent_lag_s
    # Each nod's size follows the accent as spoken, up to a per-nod factor: the
    # same accent is not always marked by the same head movement.
    nod = accent * np.exp(par.nod_jitter * rng.standard_normal(accent.size))
    acc = np.column_stack([_accent_shapes(t + lead[d], t1, t2) @ (nod * accent_dir[:, d]) for d in range(3)])
    # Phrase targets: held from shortly before each phrase until the next.
    which = np.clip(np.searchsorted(phrase_t - 0.1, t, side="right") - 1, 0, phrase_t.size - 1)
    phrase = skeleton.phrase_direction[which]
    # Gestures unrelated to the prosody: a gamma renewal process (more regular
    # than Poisson), random signs and bounded magnitudes per angle.
    gest = np.zeros((n, 3))
    if par.gesture_rate_hz > 0:
        gap = 1.0 / par.gesture_rate_hz
        n_max = int(np.ceil(2.0 * duration / gap)) + 4  # enough to pass the end with certainty in practice
        start = rng.uniform(0.0, gap)
        times = start + np.concatenate([[0.0], np.cumsum(rng.gamma(_GESTURE_SHAPE, gap / _GESTURE_SHAPE, n_max - 1))])
        amp = rng.choice([-1.0, 1.0], size=(n_max, 3)) * rng.uniform(0.5, 1.5, (n_max, 3))
        idx = np.round(times * MOTION_RATE).astype(int)
        keep = idx < n
        np.add.at(gest, idx[keep], amp[keep])
        gest = _shape(gest, _GESTURE_WIDTH_S)

    # Nods and emphasis are excursions from the current posture: the head
    # returns (first-order, return_time_s) however long the speech stays
    # accented or loud, so speech-level offsets (a whole loud phrase) do not
    # become slow head drift.
    acc = _return_to_posture(acc, par.return_time_s)
    loudness = _return_to_posture(loudness[:, None], par.return_time_s)[:, 0]
    drive = (
        np.asarray(par.accent_gain) * acc
        + np.asarray(par.energy_gain) * loudness[:, None]
        + np.asarray(par.phrase_gain) * phrase
        + np.asarray(par.gesture_gain) * gest
    )
    motion = np.empty((n, 3))
    for d in range(3):
        b, a = _second_order(par.natural_hz[d], par.damping[d])
        # Start at rest on the initial drive, so sentences do not open with a transient.
        zi = signal.lfilter_zi(b, a) * drive[0, d]
        motion[:, d] = signal.lfilter(b, a, drive[:, d], zi=zi)[0]
        # Soft limit of the excursion: strong accents drive the head to about
        # the same nod pose rather than ever further (recurrent poses).
        limit = par.nod_limit * abs(par.accent_gain[d])
        if limit > 0:
            motion[:, d] = limit * np.tanh(motion[:, d] / limit)
        motion[:, d] += _smooth_drift(n, par.drift_sd[d], par.drift_time_s[d], rng)
    # Animation of the rendition: a factor per angle, correlated across angles
    # (_ACTIVITY_RHO) so animated sentences move the whole head more.
    z = _ACTIVITY_RHO * rng.standard_normal() + np.sqrt(1.0 - _ACTIVITY_RHO**2) * rng.standard_normal(3)
    motion *= speaker.motion_gain * np.exp(np.asarray(par.activity_sd) * z)
    posture = np.asarray(par.posture_deg) + speaker.posture_offset + np.asarray(par.posture_sd) * rng.standard_normal(3)
    return motion + posture + NOISE_SD_DEG * rng.standard_normal((n, 3))


def _return_to_posture(x: np.ndarray, time_s: float) -> np.ndarray:
    """``x`` (n, k) minus its first-order (exponential, ``time_s``) running mean, started at ``x[0]``."""
    phi = np.exp(-_DT / time_s)
    low = signal.lfilter([1.0 - phi], [1.0, -phi], x, axis=0, zi=phi * x[:1])[0]
    return x - low


def _band_noise(n: int, rng) -> np.ndarray:
    """Unit-variance stationary Gaussian noise low-passed at ``_MICRO_HZ`` (n frames at 120 Hz)."""
    b, a, gain = _micro_filter()
    burn = MOTION_RATE
    return signal.lfilter(b, a, rng.standard_normal(n + burn))[burn:] / gain


@functools.lru_cache(maxsize=1)
def _micro_filter():
    b, a = signal.butter(2, _MICRO_HZ, fs=MOTION_RATE)
    impulse = np.zeros(8 * MOTION_RATE)
    impulse[0] = 1.0
    gain = float(np.sqrt(np.sum(signal.lfilter(b, a, impulse) ** 2)))  # output sd for unit white input
    return b, a, gain


def _shape(impulses: np.ndarray, width_s: float) -> np.ndarray:
    """Convolve impulse trains (n, 3) with a unit-peak Hann pulse centred on each impulse."""
    m = max(int(round(width_s * MOTION_RATE)), 1) | 1  # odd length, so it can be centred
    kernel = np.hanning(m + 2)[1:-1]
    return signal.oaconvolve(impulses, kernel[:, None], mode="same", axes=0)


@functools.lru_cache(maxsize=64)
def _second_order(natural_hz: float, damping: float):
    """Discrete (bilinear) ``w^2 / (s^2 + 2 z w s + w^2)`` at 120 Hz, unit static gain."""
    w = 2.0 * np.pi * natural_hz
    b, a = signal.bilinear([w * w], [1.0, 2.0 * damping * w, w * w], fs=MOTION_RATE)
    return b, a


def _smooth_drift(n: int, sd: float, time_s: float, rng) -> np.ndarray:
    """Stationary smooth drift of ``n`` frames: white noise through two AR(1) stages.

    A plain Ornstein-Uhlenbeck path is nowhere differentiable, so its frame
    differences (velocity) grow with the frame rate and would dominate the
    velocity statistic; a second AR(1) stage (an OU process driven by an OU
    process) keeps the slow wander with a finite velocity. The path starts in
    the stationary distribution after a burn-in of ``5 * time_s``.
    """
    phi = np.exp(-_DT / time_s)
    # Variance of (1 - phi L)^-2 e with unit innovations.
    scale = sd * np.sqrt((1.0 - phi * phi) ** 3 / (1.0 + phi * phi))
    burn = int(np.ceil(5.0 * time_s * MOTION_RATE))
    e = rng.standard_normal(n + burn)
    x = signal.lfilter([scale], [1.0, -2.0 * phi, phi * phi], e)
    return x[burn:]


# ----------------------------------------------------------------------------
# Corpora
# ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SyntheticCorpus:
    """A synthetic corpus with its ground truth.

    Attributes
    ----------
    corpus : Corpus
    renditions : Mapping[str, Rendition]
        Ground truth per utterance id (true F0, voicing, energy, timing).
    skeletons : Mapping[str, SentenceSkeleton]
        The sentence skeletons per sentence id.
    speakers : tuple of SpeakerStyle
    """

    corpus: Corpus
    renditions: Mapping[str, Rendition]
    skeletons: Mapping[str, SentenceSkeleton]
    speakers: tuple[SpeakerStyle, ...]


def sentence_id(index: int) -> str:
    """Id of sentence ``index`` (``s000``, ``s001``, ...)."""
    return f"s{int(index):03d}"


def generate_corpus(
    *,
    n_sentences: int = 40,
    emotions: Sequence[str] = EMOTIONS,
    n_speakers: int = 1,
    with_markers: bool = False,
    marker_noise_mm: float = 0.0,
    rng=None,
    name: str = "synthetic",
    return_truth: bool = False,
) -> Corpus | SyntheticCorpus:
    """Generate a synthetic expressive-speech corpus (see module doc).

    Parameters
    ----------
    n_sentences : int
        Sentences per speaker; every sentence is rendered in every emotion.
    emotions : sequence of str
        Emotions to render (aliases accepted), in output order.
    n_speakers : int
        Speakers ``spk00, spk01, ...``; ``spk00`` has the nominal parameters
        (:data:`EMOTION_PARAMETERS`), the others random departures
        (:func:`~bayeshead.synthetic.skeleton.draw_speaker`). All speakers read the same sentences.
    with_markers : bool
        Also render 3-D facial markers (:mod:`bayeshead.synthetic.markers`)
        moved by the head pose and a slow translation (sd 2 mm).
    marker_noise_mm : float
        Gaussian marker noise (mm), only with ``with_markers``.
    rng : Generator, int or None
        Same seed, bit-identical corpus.
    name : str
        Corpus name.
    return_truth : bool
        Return a :class:`SyntheticCorpus` (corpus plus ground truth) instead
        of the :class:`Corpus`.

    Returns
    -------
    Corpus or SyntheticCorpus
        Utterances ordered by speaker, sentence, then emotion. Ids are
        ``s012_anger`` with one speaker and ``spk01_s012_anger`` with several;
        sentence ids ``s012``; speaker ids ``spk00``.
    """
    n_sentences = _positive_int(n_sentences, "n_sentences")
    n_speakers = _positive_int(n_speakers, "n_speakers")
    if isinstance(emotions, str):
        emotions = [emotions]
    emotions = [normalize_emotion(e, where="emotions") for e in emotions]
    if not emotions or len(set(emotions)) != len(emotions):
        raise InputError(f"emotions: expected distinct emotions from {', '.join(EMOTIONS)}, got {emotions}")
    if not np.isfinite(marker_noise_mm) or marker_noise_mm < 0:
        raise InputError(f"marker_noise_mm: expected a non-negative standard deviation in mm, got {marker_noise_mm}")

    sentence_root, speaker_root = as_generator(rng).spawn(2)
    sentence_rngs = sentence_root.spawn(n_sentences)
    speaker_rngs = speaker_root.spawn(n_speakers)
    speakers = tuple(draw_speaker(k, rng=speaker_rngs[k]) for k in range(n_speakers))
    skeletons, rendition_rngs = {}, {}
    for i, srng in enumerate(sentence_rngs):
        skel_rng, *children = srng.spawn(1 + n_speakers * len(EMOTIONS))
        skeletons[sentence_id(i)] = draw_skeleton(sentence_id(i), rng=skel_rng)
        rendition_rngs[sentence_id(i)] = children

    utterances, truth = [], {}
    for k, spk in enumerate(speakers):
        for sid, skel in skeletons.items():
            for emotion in emotions:
                process_rng, marker_rng = rendition_rngs[sid][k * len(EMOTIONS) + EMOTIONS.index(emotion)].spawn(2)
                uid = f"{sid}_{emotion}" if n_speakers == 1 else f"{spk.speaker}_{sid}_{emotion}"
                r = render(skel, emotion, speaker=spk, utterance_id=uid, rng=process_rng)
                markers = None
                if with_markers:
                    shift = head_translation(
                        r.n_frames, sd_mm=_MARKER_TRANSLATION_MM, time_s=_MARKER_TRANSLATION_TIME_S, rng=marker_rng
                    )
                    markers = render_markers(r.motion, translation=shift, noise_mm=marker_noise_mm, rng=marker_rng)
                utterances.append(
                    Utterance(uid, emotion, r.motion, r.prosody, speaker=spk.speaker, sentence=sid, markers=markers)
                )
                truth[uid] = r
    corpus = Corpus(utterances, name=name)
    if not return_truth:
        return corpus
    return SyntheticCorpus(corpus, MappingProxyType(truth), MappingProxyType(skeletons), speakers)


def generate_sentence(index: int = 0, emotion: str = "neutral", *, speaker: int = 0, rng=None) -> Rendition:
    """Ground truth of one utterance, identical to the one :func:`generate_corpus` makes.

    ``generate_sentence(12, "anger", rng=2007)`` equals the rendition of
    ``s012_anger`` in ``generate_corpus(rng=2007, return_truth=True)`` for
    any ``n_sentences > 12`` (same seed tree; markers aside).

    Parameters
    ----------
    index : int
        Sentence index (``s012`` is 12).
    emotion : str
    speaker : int
        Speaker index (0 is the reference speaker).
    rng : int, SeedSequence or None
        The corpus seed. A Generator also works but its state advances.
    """
    index = _nonnegative_int(index, "index")
    speaker = _nonnegative_int(speaker, "speaker")
    emotion = normalize_emotion(emotion, where="emotion")
    sentence_root, speaker_root = as_generator(rng).spawn(2)
    srng = sentence_root.spawn(index + 1)[index]
    skel_rng, *children = srng.spawn(1 + (speaker + 1) * len(EMOTIONS))
    spk = draw_speaker(speaker, rng=speaker_root.spawn(speaker + 1)[speaker])
    skel = draw_skeleton(sentence_id(index), rng=skel_rng)
    process_rng, _ = children[speaker * len(EMOTIONS) + EMOTIONS.index(emotion)].spawn(2)
    uid = f"{skel.sentence}_{emotion}" if speaker == 0 else f"{spk.speaker}_{skel.sentence}_{emotion}"
    return render(skel, emotion, speaker=spk, utterance_id=uid, rng=process_rng)


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def _nonnegative_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(f"{name}: expected a non-negative integer, got {value!r}")
    return int(value)
