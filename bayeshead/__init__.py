"""bayeshead: speech-driven, emotion-dependent rigid head motion with a Bayesian layer.

The method follows Busso et al., "Rigid Head Motion in Expressive Speech
Animation: Analysis and Synthesis", IEEE TASLP 15(3), 2007, and adds
posteriors for the unknowns (transition matrices, noise attenuation and
emotion amplitude) so that several plausible takes can be drawn per sentence.
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("bayeshead")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0+unknown"

from bayeshead._errors import BayesheadError, BayesheadWarning, FileFormatError, InputError
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.data.corpus import Corpus, Utterance, load_corpus, save_corpus

__all__ = [
    "__version__",
    "BayesheadError",
    "BayesheadWarning",
    "FileFormatError",
    "InputError",
    "EMOTIONS",
    "normalize_emotion",
    "Corpus",
    "Utterance",
    "load_corpus",
    "save_corpus",
]
