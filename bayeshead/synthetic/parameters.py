"""Ground truth of the synthetic corpus: generating parameters and target statistics.

The generator (:mod:`bayeshead.synthetic.generator`) is deliberately a
different process from the model bayeshead fits (VQ clusters, per-cluster
HMMs on prosody, bigram, colored noise, SQUAD): prosody comes from a
Fujisaki-style command model and head rotation from damped second-order
systems driven by the pitch accents, the loudness and the phrase structure,
plus smaller prosody-independent gestures and a smooth random drift. Nothing here
is estimated from data; it is the truth the analysis and the models are
checked against.

:data:`EMOTION_PARAMETERS` holds the process parameters per emotion,
:data:`DESIGN_TARGETS` the corpus statistics (docs/method/analysis.md) they were
calibrated to and :data:`GENERATOR_TARGETS` the statistics the process
actually produces in the long run (the ground truth to test against). The
neutral motion coefficient and range come from the published corpus
(second-hand); the emotional values and the velocities are design choices
that respect the published orderings (emotional activity above neutral on
every angle, sadness below happiness and anger, happy and angry velocities
about twice neutral, sad velocities in between).
"""
from __future__ import annotations

import dataclasses
from types import MappingProxyType

import numpy as np

from bayeshead._errors import InputError
from bayeshead.data.emotions import EMOTIONS, normalize_emotion

Triple = tuple[float, float, float]

NOISE_SD_DEG = 0.005
"""Standard deviation of the white measurement noise on each angle (degrees)."""
BASE_SYLLABLE_S = 0.2
"""Mean syllable duration at tempo 1 (seconds)."""
SYLLABLES_PER_SENTENCE = (9, 16)
"""Inclusive range of the number of syllables of a sentence skeleton."""
ENERGY_FLOOR_DB = -52.0
"""Energy of the silence before, between and after phrases (dB re full scale)."""


@dataclasses.dataclass(frozen=True)
class EmotionParameters:
    """Parameters of the generating process for one emotion (one reference speaker).

    Angle-valued fields are ``(pitch, yaw, roll)``.

    Attributes
    ----------
    tempo : float
        Scale of syllable and pause durations (1 = neutral; > 1 slower).
    f0_base_hz : float
        Fujisaki base frequency F_b (Hz).
    f0_phrase_scale, f0_accent_scale : float
        Multipliers of the sentence's phrase and accent command amplitudes
        (natural-log F0 units): the F0 range.
    energy_level_db : float
        Nucleus level of an unaccented syllable at phrase onset (dB re full scale).
    energy_accent_db : float
        Extra loudness of a nucleus carrying an accent of strength 1 (dB).
    energy_dip_db : float
        Depth of the consonant dip between nuclei (dB, positive): the
        syllable-rate modulation.
    natural_hz, damping : triple
        Natural frequency (Hz) and damping ratio of the second-order head
        system per angle.
    accent_lag_s : float
        Lag of the nods behind the accent commands (s), after compensating
        the head system's low-frequency group delay ``2 z / w``; negative
        values mean the head leads the voice.
    return_time_s : float
        Time constant (s) with which the head returns to its posture under a
        sustained accent or loudness drive: nods and emphasis are excursions
        (the drives are high-passed by ``1 - first-order low-pass``).
    nod_limit : float
        Soft limit of the head's excursion, in units of accent strength: the
        response of angle d passes through ``L tanh(x / L)`` with ``L =
        nod_limit * accent_gain[d]``, so strong accents take the head to
        about the same nod pose (0 disables the limit).
    nod_jitter : float
        Log-standard deviation of a per-accent factor on the nod size (the
        same accent is not always marked by the same movement); it sets how
        far below 1 the true coupling is.
    accent_gain, energy_gain, phrase_gain, gesture_gain : triple
        Gains of the drives (degrees of static response per unit drive):
        accent commands (per unit accent strength), loudness (per 10 dB
        about the emotion's level), phrase targets (per unit phrase
        direction) and prosody-independent gestures (per unit gesture
        amplitude).
    gesture_rate_hz : float
        Mean rate of the prosody-independent gestures (per second; gamma
        renewal process with shape 4, 0 for none).
    drift_sd, drift_time_s : triple
        Stationary standard deviation (deg) and time constant of each of the
        two AR(1) stages (s) of the smooth drift per angle.
    posture_deg, posture_sd : triple
        Mean head pose of the emotion and its spread between renditions (deg).
    activity_sd : triple
        Log-standard deviations of per-rendition factors (one per angle,
        correlated 0.7 across angles on the log scale) multiplying all head
        drives and the drift: some sentences are more animated than others.
        CCA is blind to it; it sets the range / motion-coefficient ratio.
    """

    tempo: float
    f0_base_hz: float
    f0_phrase_scale: float
    f0_accent_scale: float
    energy_level_db: float
    energy_accent_db: float
    energy_dip_db: float
    natural_hz: Triple
    damping: Triple
    accent_lag_s: float
    return_time_s: float
    nod_limit: float
    nod_jitter: float
    accent_gain: Triple
    energy_gain: Triple
    phrase_gain: Triple
    gesture_gain: Triple
    gesture_rate_hz: float
    drift_sd: Triple
    drift_time_s: Triple
    posture_deg: Triple
    posture_sd: Triple
    activity_sd: Triple

    def __post_init__(self):
        positive = {
            "tempo": (self.tempo,),
            "f0_base_hz": (self.f0_base_hz,),
            "natural_hz": self.natural_hz,
            "damping": self.damping,
            "drift_time_s": self.drift_time_s,
            "return_time_s": (self.return_time_s,),
        }
        nonnegative = {
            "f0_phrase_scale": (self.f0_phrase_scale,),
            "f0_accent_scale": (self.f0_accent_scale,),
            "energy_dip_db": (self.energy_dip_db,),
            "gesture_rate_hz": (self.gesture_rate_hz,),
            "drift_sd": self.drift_sd,
            "posture_sd": self.posture_sd,
            "activity_sd": self.activity_sd,
            "nod_limit": (self.nod_limit,),
            "nod_jitter": (self.nod_jitter,),
        }
        for name in ("natural_hz", "damping", "accent_gain", "energy_gain", "phrase_gain", "gesture_gain",
                     "drift_sd", "drift_time_s", "posture_deg", "posture_sd", "activity_sd"):
            value = getattr(self, name)
            if np.shape(value) != (3,):
                raise InputError(f"EmotionParameters.{name}: expected (pitch, yaw, roll), got {value!r}")
        for name, values in positive.items():
            if not all(np.isfinite(v) and v > 0 for v in values):
                raise InputError(f"EmotionParameters.{name}: expected positive values, got {getattr(self, name)!r}")
        for name, values in nonnegative.items():
            if not all(np.isfinite(v) and v >= 0 for v in values):
                raise InputError(f"EmotionParameters.{name}: expected non-negative values, got {getattr(self, name)!r}")


@dataclasses.dataclass(frozen=True)
class DesignTargets:
    """What the calibration of one emotion aimed at (docs/method/analysis.md).

    Attributes
    ----------
    cca_mean : float
        Mean over sentences of the first canonical correlation between head
        motion (3-D, 60 Hz) and prosody (6-D).
    motion_coefficient : triple
        Pooled standard deviation of the sentence-mean-removed angles (deg).
    range : triple or None
        Mean over sentences of max - min per angle (deg); given for neutral
        only (the published value), otherwise whatever the process gives.
    velocity_ratio : float
        Mean velocity magnitude relative to neutral.
    cca_gap : float
        Least mean gap between the matched CCA and the mismatched one
        (another sentence's prosody): the part of ``cca_mean`` the coupling
        must explain (0 for the published values, which do not report it).
    """

    cca_mean: float
    motion_coefficient: Triple
    range: Triple | None
    velocity_ratio: float
    cca_gap: float = 0.0


@dataclasses.dataclass(frozen=True)
class EmotionTargets:
    """Long-run corpus statistics of one emotion: the ground truth of the generator.

    Expectations of the process with the reference speaker, measured once on
    :data:`TARGET_SENTENCES` sentences (three corpora of 1000 sentences,
    seeds 424242, 7 and 8); their standard errors are about
    ``sqrt(n / TARGET_SENTENCES)`` times those of an ``n``-sentence corpus.

    Attributes
    ----------
    cca_mean, cca_sd : float
        Mean and standard deviation over sentences of the first canonical
        correlation between head motion (3-D, every second 120 Hz frame) and
        prosody (6-D, 60 Hz); a per-sentence sample CCA of about 180 frames,
        upward small-sample bias included.
    cca_mismatched_mean : float
        The same with the prosody of another sentence of the same emotion
        (the next sentence id, both cut to the shorter length): the chance
        level of the per-sentence CCA. ``cca_mean - cca_mismatched_mean`` is
        the part of the correlation that the coupling explains.
    motion_coefficient : triple
        ``sqrt(sum_u sum_t (x_utd - mean_t x_utd)^2 / sum_u T_u)`` per angle (deg).
    range : triple
        Mean over sentences of ``max_t x_utd - min_t x_utd`` (deg).
    velocity_mean, velocity_sd : float
        Mean and standard deviation over all frames of ``|x_t - x_{t-1}| * 120``
        (3-D norm, deg/s).
    duration_s : tuple of float
        Sentence duration: 2.5th percentile, mean and 97.5th percentile (s).
    """

    cca_mean: float
    cca_sd: float
    cca_mismatched_mean: float
    motion_coefficient: Triple
    range: Triple
    velocity_mean: float
    velocity_sd: float
    duration_s: tuple[float, float, float]


# Calibrated by simulation of many sentences (see data_synthetic/README.md);
# the values are the truth, not estimates.
EMOTION_PARAMETERS = MappingProxyType(
    {
        "neutral": EmotionParameters(
            tempo=1.0,
            f0_base_hz=165.0,
            f0_phrase_scale=0.8,
            f0_accent_scale=1.0,
            energy_level_db=-30.0,
            energy_accent_db=4.0,
            energy_dip_db=12.0,
            natural_hz=(1.8, 1.45, 1.6),
            damping=(0.7, 0.7, 0.7),
            accent_lag_s=0.05,
            return_time_s=0.6,
            nod_limit=0.2,
            nod_jitter=0.8,
            accent_gain=(24.5, 5.633, 5.886),
            energy_gain=(2.45, 1.207, 0.706),
            phrase_gain=(0.735, 0.201, 0.118),
            gesture_gain=(0.98, 0.322, 0.283),
            gesture_rate_hz=0.3,
            drift_sd=(0.294, 0.12, 0.071),
            drift_time_s=(1.5, 1.5, 1.5),
            posture_deg=(0.0, 0.0, 0.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=(0.33, 0.55, 0.4),
        ),
        "sadness": EmotionParameters(
            tempo=1.15,
            f0_base_hz=155.0,
            f0_phrase_scale=0.65,
            f0_accent_scale=0.85,
            energy_level_db=-34.0,
            energy_accent_db=3.5,
            energy_dip_db=9.0,
            natural_hz=(2.9, 2.3, 2.5),
            damping=(0.7, 0.7, 0.7),
            accent_lag_s=0.1,
            return_time_s=0.8,
            nod_limit=0.2,
            nod_jitter=0.7,
            accent_gain=(30.974, 7.363, 7.718),
            energy_gain=(4.646, 2.103, 1.235),
            phrase_gain=(1.549, 0.42, 0.247),
            gesture_gain=(1.549, 0.526, 0.463),
            gesture_rate_hz=0.3,
            drift_sd=(0.774, 0.263, 0.155),
            drift_time_s=(2.0, 2.0, 2.0),
            posture_deg=(4.0, 0.0, 1.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=(0.33, 0.55, 0.4),
        ),
        "happiness": EmotionParameters(
            tempo=0.95,
            f0_base_hz=195.0,
            f0_phrase_scale=0.75,
            f0_accent_scale=1.5,
            energy_level_db=-26.0,
            energy_accent_db=5.0,
            energy_dip_db=14.0,
            natural_hz=(2.1, 1.7, 1.9),
            damping=(0.6, 0.65, 0.65),
            accent_lag_s=0.0,
            return_time_s=0.5,
            nod_limit=0.2,
            nod_jitter=1.2,
            accent_gain=(40.027, 9.191, 9.689),
            energy_gain=(4.003, 1.969, 1.163),
            phrase_gain=(1.601, 0.394, 0.232),
            gesture_gain=(2.001, 0.656, 0.581),
            gesture_rate_hz=0.6,
            drift_sd=(0.8, 0.263, 0.155),
            drift_time_s=(1.2, 1.2, 1.2),
            posture_deg=(-2.0, 0.0, -1.5),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=(0.33, 0.55, 0.4),
        ),
        "anger": EmotionParameters(
            tempo=0.92,
            f0_base_hz=190.0,
            f0_phrase_scale=0.8,
            f0_accent_scale=1.4,
            energy_level_db=-24.0,
            energy_accent_db=6.0,
            energy_dip_db=15.0,
            natural_hz=(2.5, 2.0, 2.0),
            damping=(0.55, 0.6, 0.65),
            accent_lag_s=-0.03,
            return_time_s=0.5,
            nod_limit=0.2,
            nod_jitter=1.0,
            accent_gain=(38.459, 10.193, 9.734),
            energy_gain=(4.615, 1.529, 1.168),
            phrase_gain=(1.538, 0.408, 0.234),
            gesture_gain=(1.923, 0.51, 0.584),
            gesture_rate_hz=0.5,
            drift_sd=(0.769, 0.204, 0.156),
            drift_time_s=(1.2, 1.2, 1.2),
            posture_deg=(2.0, -1.0, 0.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=(0.33, 0.55, 0.4),
        ),
    }
)
"""Generating parameters per emotion (reference speaker ``spk00``)."""

PAPER_NEUTRAL = DesignTargets(0.7, (3.3, 0.9, 0.8), (9.5, 2.3, 2.3), 1.0)
"""Published neutral statistics (second-hand, docs/method/analysis.md)."""

DESIGN_TARGETS = MappingProxyType(
    {
        "neutral": dataclasses.replace(PAPER_NEUTRAL, cca_mean=0.75, cca_gap=0.15),
        "sadness": DesignTargets(0.75, (4.4, 1.25, 1.1), None, 1.5, 0.15),
        "happiness": DesignTargets(0.75, (6.0, 1.65, 1.5), None, 2.0, 0.15),
        "anger": DesignTargets(0.75, (5.8, 1.8, 1.45), None, 2.2, 0.15),
    }
)
"""What :data:`EMOTION_PARAMETERS` were calibrated to, per emotion.

The CCA aims a little above the published ~0.7 (0.65-0.8 accepted) so that
at least 0.15 of it is real coupling above the chance level of a per-sentence
3 x 6 CCA (about 0.57-0.61 here).
"""

TARGET_SENTENCES = 3000
"""Sentences per emotion behind :data:`GENERATOR_TARGETS`."""

GENERATOR_TARGETS = MappingProxyType(
    {
        "neutral": EmotionTargets(0.769, 0.093, 0.611, (3.306, 0.9, 0.805), (9.611, 2.388, 2.293), 18.963, 25.953, (2.21, 2.98, 3.84)),
        "sadness": EmotionTargets(0.752, 0.079, 0.571, (4.4, 1.25, 1.1), (12.628, 3.329, 3.135), 28.751, 40.844, (2.50, 3.39, 4.38)),
        "happiness": EmotionTargets(0.735, 0.113, 0.585, (6.0, 1.65, 1.5), (16.651, 4.192, 4.055), 36.421, 68.109, (2.12, 2.85, 3.67)),
        "anger": EmotionTargets(0.755, 0.097, 0.580, (5.8, 1.8, 1.45), (16.202, 4.615, 4.053), 42.203, 68.788, (2.06, 2.77, 3.55)),
    }
)
"""Long-run statistics per emotion (see :class:`EmotionTargets`)."""


def emotion_parameters(emotion: str) -> EmotionParameters:
    """Generating parameters of ``emotion`` (aliases accepted)."""
    return EMOTION_PARAMETERS[normalize_emotion(emotion, where="emotion")]


def _check_complete() -> None:
    tables = (EMOTION_PARAMETERS, DESIGN_TARGETS, GENERATOR_TARGETS)
    missing = [e for e in EMOTIONS if any(e not in t for t in tables)]
    if missing:  # a programming error in this file, not user input
        raise InputError(f"synthetic parameters: missing emotions {missing}")


_check_complete()
