"""Emotion labels and their aliases."""
from __future__ import annotations

from bayeshead._errors import InputError

EMOTIONS = ("neutral", "sadness", "happiness", "anger")
"""The four emotion categories of the paper, in the package's fixed order."""

_ALIASES = {
    "neutral": "neutral", "neu": "neutral", "neutrality": "neutral", "n": "neutral",
    "sadness": "sadness", "sad": "sadness", "s": "sadness",
    "happiness": "happiness", "happy": "happiness", "hap": "happiness", "joy": "happiness", "h": "happiness",
    "anger": "anger", "angry": "anger", "ang": "anger", "a": "anger",
}


def normalize_emotion(label, *, where: str = "emotion") -> str:
    """Canonical emotion name for ``label`` (case-insensitive, common aliases).

    Parameters
    ----------
    label : str
        e.g. ``"Happy"``, ``"ang"``, ``"neutral"``.
    where : str
        Where the label came from, used in the error message
        (e.g. ``"manifest.csv row 3, column emotion"``).

    Raises
    ------
    InputError
        If the label is not one of the four emotions or their aliases.
    """
    key = str(label).strip().lower()
    try:
        return _ALIASES[key]
    except KeyError:
        raise InputError(
            f"{where}: unknown emotion {label!r}; expected one of {', '.join(EMOTIONS)} "
            "(or neu/sad/hap/ang, happy, angry)"
        ) from None
