"""argparse value types: bad values become usage errors (exit code 2)."""
from __future__ import annotations

import argparse
import math


def _number(text: str, kind):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a{'n integer' if kind is int else ' number'}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def bounded_int(lo: int, hi: int):
    def check(text: str) -> int:
        value = _number(text, int)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in [{lo}, {hi}], got {text}")
        return value

    check.__name__ = f"int in [{lo}, {hi}]"
    return check


def float_in(lo: float, hi: float, *, number: str, quantity: str, unit: str = "", lo_open: bool = False):
    """A float in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``); NaN and infinity are out of range.

    Messages: ``expected <number>, got 'x'`` for text that is not a number,
    ``expected <quantity> in [lo, hi]<unit>, got v`` for a value out of range.
    """

    def check(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {number}, got {text!r}") from None
        if not ((lo < value) if lo_open else (lo <= value)) or not value <= hi:  # also refuses nan
            bracket = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"expected {quantity} in {bracket}{lo:g}, {hi:g}]{unit}, got {text}")
        return value

    check.__name__ = quantity
    return check


unit_interval = float_in(0.0, 1.0, number="a number", quantity="a number")
"""A number in [0, 1]."""


def shrink(text: str) -> float | tuple[float, float, float]:
    """--cluster-shrink: a number in [0, 1], or three (``PITCH,YAW,ROLL``)."""
    parts = text.split(",")
    if len(parts) not in (1, 3):
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1] or three of them as P,Y,R, got {text!r}")
    values = tuple(unit_interval(p) for p in parts)
    return values[0] if len(values) == 1 else values


def monotone(text: str) -> str:
    """--monotone: none, all, or comma-separated angle names (pitch, yaw, roll)."""
    from bayeshead._errors import InputError
    from bayeshead.models.pose_map import monotone_angles

    try:
        monotone_angles(text)
    except InputError:
        raise argparse.ArgumentTypeError(f"expected none, all or comma-separated angles from pitch, yaw, roll, got {text!r}") from None
    return text.strip().lower()


monotone.__name__ = "none, all or angle names"


def seed(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer seed, got {text}")
    return value


def nonneg_float(text: str) -> float:
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text}")
    return value


def positive_float(text: str) -> float:
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text}")
    return value


def time_constants(text: str) -> tuple[float, ...]:
    """--prominence: comma-separated time constants > 0 in seconds, or ``none`` (no features)."""
    if text.strip().lower() == "none":
        return ()
    parts = [t.strip() for t in text.split(",")]
    if any(not t for t in parts):
        raise argparse.ArgumentTypeError(f"expected comma-separated seconds > 0 (e.g. 0.25,0.5,1) or none, got {text!r}")
    return tuple(positive_float(t) for t in parts)


time_constants.__name__ = "seconds > 0 (comma-separated) or none"


def fraction(text: str) -> float:
    value = _number(text, float)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text}")
    return value


def unit_interval_open_right(text: str) -> float:
    value = _number(text, float)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text}")
    return value


def n_jobs(text: str) -> int:
    """--n-jobs: joblib's count of workers (1 serial, -1 all cores, -2 all but one, ...)."""
    value = _number(text, int) if text.strip().lstrip("+-").isdigit() else 0
    if value == 0:
        raise argparse.ArgumentTypeError(f"expected a non-zero integer (1: serial, -1: all cores), got {text!r}")
    return value
