"""Synthetic expressive-speech corpus with known ground truth.

The generating process (Fujisaki-style prosody; head rotation from damped
second-order systems driven by accents, loudness and phrases, plus gestures
and drift) is deliberately *not* the model bayeshead fits, so the analysis
and the models can be checked against it without circularity. See
``data_synthetic/README.md`` for the process, its parameters and its
statistics.
"""
from bayeshead.synthetic.audio import frame_rms_db, synthesize_waveform, write_corpus_wavs
from bayeshead.synthetic.generator import (
    Rendition,
    SentenceSkeleton,
    SpeakerStyle,
    SyntheticCorpus,
    draw_skeleton,
    draw_speaker,
    generate_corpus,
    generate_sentence,
    render,
)
from bayeshead.synthetic.markers import FACE_TEMPLATE, MARKER_NAMES, NOSE_INDEX, head_translation, render_markers
from bayeshead.synthetic.parameters import (
    DESIGN_TARGETS,
    EMOTION_PARAMETERS,
    GENERATOR_TARGETS,
    PAPER_NEUTRAL,
    TARGET_SENTENCES,
    DesignTargets,
    EmotionParameters,
    EmotionTargets,
    emotion_parameters,
)

__all__ = [
    "DESIGN_TARGETS",
    "EMOTION_PARAMETERS",
    "FACE_TEMPLATE",
    "GENERATOR_TARGETS",
    "MARKER_NAMES",
    "NOSE_INDEX",
    "PAPER_NEUTRAL",
    "TARGET_SENTENCES",
    "DesignTargets",
    "EmotionParameters",
    "EmotionTargets",
    "Rendition",
    "SentenceSkeleton",
    "SpeakerStyle",
    "SyntheticCorpus",
    "draw_skeleton",
    "draw_speaker",
    "emotion_parameters",
    "frame_rms_db",
    "generate_corpus",
    "generate_sentence",
    "head_translation",
    "render",
    "render_markers",
    "synthesize_waveform",
    "write_corpus_wavs",
]
