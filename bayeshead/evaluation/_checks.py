"""Argument checks shared by the evaluation modules (one message style: parameter, value, expectation)."""
from __future__ import annotations

import numbers

import numpy as np

from bayeshead._errors import InputError


def positive_number(value, name: str) -> float:
    """A finite number > 0 (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
        raise InputError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


def nonneg_number(value, name: str) -> float:
    """A finite number >= 0 (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0:
        raise InputError(f"{name}: expected a finite number >= 0, got {value!r}")
    return float(value)


def integer(value, name: str, *, minimum: int) -> int:
    """An integer >= ``minimum`` (bools and non-integral floats refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise InputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def signal(value, name: str, *, ndim: int, columns: int | None = None, min_rows: int = 0) -> np.ndarray:
    """A finite float array of ``ndim`` dimensions (a (T,) array is accepted as (T, 1) when ndim = 2)."""
    a = np.asarray(value, dtype=float)
    if ndim == 2 and a.ndim == 1 and columns in (None, 1):
        a = a[:, None]
    if a.ndim != ndim or (columns is not None and a.shape[-1] != columns) or a.shape[0] < min_rows:
        want = "(T,)" if ndim == 1 else "(T, d)" if columns is None else f"(T, {columns})"
        raise InputError(f"{name}: expected an array of shape {want} with T >= {min_rows}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: has NaN or inf values")
    return a


def rate(value, name: str = "rate") -> float:
    """A frame rate in Hz."""
    return positive_number(value, name)
