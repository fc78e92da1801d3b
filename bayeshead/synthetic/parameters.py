"""Ground truth of the synthetic corpus: generating parameters and target statistics.

The generator (:mod:`bayeshead.synthetic.generator`) is deliberately a
different process from the model bayeshead fits (VQ clusters, per-cluster
HMMs on prosody, bigram, colored noise, SQUAD): prosody comes from a
Fujisaki-style command model and head rotation from damped second-order
systems driven by the pitch accents, the loudness and the phrase structure,
plus prosody-independent gestures and a smooth random drift. Nothing here
is estimated from data; it is the truth the analysis and the models are
checked against.

:data:`EMOTION_PARAMETERS` holds the process parameters per emotion,
:data:`DESIGN_TARGETS` the corpus statistics (DESIGN.md section 4) they were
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
    activity_sd : float
        Log-standard deviation of a per-rendition factor multiplying all head
        drives and the drift (some sentences are more animated than others).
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
    accent_gain: Triple
    energy_gain: Triple
    phrase_gain: Triple
    gesture_gain: Triple
    gesture_rate_hz: float
    drift_sd: Triple
    drift_time_s: Triple
    posture_deg: Triple
    posture_sd: Triple
    activity_sd: float

    def __post_init__(self):
        positive = {
            "tempo": (self.tempo,),
            "f0_base_hz": (self.f0_base_hz,),
            "natural_hz": self.natural_hz,
            "damping": self.damping,
            "drift_time_s": self.drift_time_s,
        }
        nonnegative = {
            "f0_phrase_scale": (self.f0_phrase_scale,),
            "f0_accent_scale": (self.f0_accent_scale,),
            "energy_dip_db": (self.energy_dip_db,),
            "gesture_rate_hz": (self.gesture_rate_hz,),
            "drift_sd": self.drift_sd,
            "posture_sd": self.posture_sd,
            "activity_sd": (self.activity_sd,),
        }
        for name in ("natural_hz", "damping", "accent_gain", "energy_gain", "phrase_gain", "gesture_gain",
                     "drift_sd", "drift_time_s", "posture_deg", "posture_sd"):
            value = getattr(self, name)
            if len(tuple(value)) != 3:
                raise InputError(f"EmotionParameters.{name}: expected (pitch, yaw, roll), got {value!r}")
        for name, values in positive.items():
            if not all(np.isfinite(v) and v > 0 for v in values):
                raise InputError(f"EmotionParameters.{name}: expected positive values, got {getattr(self, name)!r}")
        for name, values in nonnegative.items():
            if not all(np.isfinite(v) and v >= 0 for v in values):
                raise InputError(f"EmotionParameters.{name}: expected non-negative values, got {getattr(self, name)!r}")


@dataclasses.dataclass(frozen=True)
class DesignTargets:
    """What the calibration of one emotion aimed at (DESIGN.md section 4).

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
    """

    cca_mean: float
    motion_coefficient: Triple
    range: Triple | None
    velocity_ratio: float


@dataclasses.dataclass(frozen=True)
class EmotionTargets:
    """Long-run corpus statistics of one emotion: the ground truth of the generator.

    Expectations of the process with the reference speaker, measured once on
    :data:`TARGET_SENTENCES` sentences (three corpora of 2500 sentences,
    seeds 424242, 7 and 8); their standard errors are about
    ``sqrt(n / TARGET_SENTENCES)`` times those of an ``n``-sentence corpus.

    Attributes
    ----------
    cca_mean, cca_sd : float
        Mean and standard deviation over sentences of the first canonical
        correlation between head motion (3-D, every second 120 Hz frame) and
        prosody (6-D, 60 Hz); a per-sentence sample CCA of about 180 frames,
        upward small-sample bias included.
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
            natural_hz=(0.6, 0.5, 0.5),
            damping=(0.6, 0.7, 0.7),
            accent_lag_s=0.05,
            accent_gain=(10.144, 1.405, 2.467),
            energy_gain=(2.955, 0.842, 0.752),
            phrase_gain=(2.534, 0.873, 0.613),
            gesture_gain=(4.872, 1.111, 1.734),
            gesture_rate_hz=1.0,
            drift_sd=(1.561, 0.456, 0.547),
            drift_time_s=(1.5, 1.5, 1.5),
            posture_deg=(0.0, 0.0, 0.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=0.35,
        ),
        "sadness": EmotionParameters(
            tempo=1.15,
            f0_base_hz=155.0,
            f0_phrase_scale=0.65,
            f0_accent_scale=0.55,
            energy_level_db=-34.0,
            energy_accent_db=2.5,
            energy_dip_db=9.0,
            natural_hz=(0.72, 0.6, 0.6),
            damping=(0.65, 0.75, 0.75),
            accent_lag_s=0.12,
            accent_gain=(11.819, 1.594, 2.728),
            energy_gain=(4.894, 1.451, 1.279),
            phrase_gain=(3.25, 1.075, 0.795),
            gesture_gain=(6.695, 1.606, 1.993),
            gesture_rate_hz=0.8,
            drift_sd=(4.067, 1.144, 1.01),
            drift_time_s=(2.0, 2.0, 2.0),
            posture_deg=(4.0, 0.0, 1.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=0.35,
        ),
        "happiness": EmotionParameters(
            tempo=0.95,
            f0_base_hz=195.0,
            f0_phrase_scale=0.75,
            f0_accent_scale=1.5,
            energy_level_db=-26.0,
            energy_accent_db=5.0,
            energy_dip_db=14.0,
            natural_hz=(0.66, 0.52, 0.57),
            damping=(0.55, 0.6, 0.6),
            accent_lag_s=0.0,
            accent_gain=(19.971, 2.39, 4.544),
            energy_gain=(4.624, 1.323, 1.225),
            phrase_gain=(4.158, 1.445, 0.999),
            gesture_gain=(6.617, 2.188, 2.749),
            gesture_rate_hz=1.4,
            drift_sd=(2.6, 0.722, 0.654),
            drift_time_s=(1.2, 1.2, 1.2),
            posture_deg=(-2.0, 0.0, -1.5),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=0.35,
        ),
        "anger": EmotionParameters(
            tempo=0.92,
            f0_base_hz=190.0,
            f0_phrase_scale=0.8,
            f0_accent_scale=1.4,
            energy_level_db=-24.0,
            energy_accent_db=6.0,
            energy_dip_db=15.0,
            natural_hz=(0.62, 0.52, 0.48),
            damping=(0.5, 0.55, 0.6),
            accent_lag_s=-0.05,
            accent_gain=(22.097, 4.397, 4.713),
            energy_gain=(5.775, 1.34, 1.081),
            phrase_gain=(3.584, 1.421, 1.067),
            gesture_gain=(6.61, 2.439, 2.071),
            gesture_rate_hz=1.2,
            drift_sd=(2.483, 0.801, 0.88),
            drift_time_s=(1.2, 1.2, 1.2),
            posture_deg=(2.0, -1.0, 0.0),
            posture_sd=(1.5, 1.0, 1.0),
            activity_sd=0.35,
        ),
    }
)
"""Generating parameters per emotion (reference speaker ``spk00``)."""

PAPER_NEUTRAL = DesignTargets(0.7, (3.3, 0.9, 0.8), (9.5, 2.3, 2.3), 1.0)
"""Published neutral statistics (second-hand, DESIGN.md section 4)."""

DESIGN_TARGETS = MappingProxyType(
    {
        "neutral": PAPER_NEUTRAL,
        "sadness": DesignTargets(0.7, (4.4, 1.25, 1.1), None, 1.4),
        "happiness": DesignTargets(0.7, (6.0, 1.65, 1.5), None, 2.0),
        "anger": DesignTargets(0.7, (5.8, 1.8, 1.45), None, 2.0),
    }
)
"""What :data:`EMOTION_PARAMETERS` were calibrated to, per emotion."""

TARGET_SENTENCES = 7500
"""Sentences per emotion behind :data:`GENERATOR_TARGETS`."""

GENERATOR_TARGETS = MappingProxyType(
    {
        "neutral": EmotionTargets(0.710, 0.137, (3.3, 0.9, 0.8), (9.534, 2.46, 2.241), 6.479, 5.127, (2.21, 2.99, 3.84)),
        "sadness": EmotionTargets(0.716, 0.136, (4.4, 1.25, 1.101), (12.829, 3.411, 3.15), 8.934, 7.444, (2.5, 3.4, 4.38)),
        "happiness": EmotionTargets(0.692, 0.135, (6.0, 1.65, 1.5), (17.523, 4.521, 4.304), 13.055, 10.584, (2.12, 2.86, 3.67)),
        "anger": EmotionTargets(0.699, 0.130, (5.8, 1.8, 1.45), (17.076, 4.96, 3.943), 13.04, 10.363, (2.06, 2.77, 3.56)),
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
