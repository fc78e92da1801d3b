"""Local prominence: F0 and energy relative to their recent level, at several time scales.

A syllable is prominent by how far its pitch and loudness rise above what
came just before, not by their absolute level: the level drifts along the
phrase (declination, phrase resets) and between speakers. For each time
constant ``tau`` the feature is the signal minus its causal exponential
moving average,

``p_tau[t] = x[t] - m[t]``,  ``m[t] = (1 - phi) x[t] + phi m[t - 1]``,
``m[-1] = x[0]``,  ``phi = exp(-1 / (tau * rate))``,

for the normalised F0 and energy (columns ``f0`` and ``energy`` of
:data:`~bayeshead.data.corpus.PROSODY_FEATURES`). It is causal (frame ``t``
uses frames up to ``t``) and zero on a constant signal. The pose regression
takes them beside the prosody window (``HeadMotionSynthesizer(prominence=...)``,
``bayeshead fit --prominence``; on by default for the regression method), and
the live stream computes them frame by frame (:class:`RunningProminence`).
"""
from __future__ import annotations

import numbers

import numpy as np
from scipy import signal

from bayeshead._errors import InputError
from bayeshead.data.corpus import PROSODY_FEATURES, PROSODY_RATE

__all__ = ["DEFAULT_TIME_CONSTANTS", "RunningProminence", "check_time_constants", "prominence_features", "with_prominence"]

DEFAULT_TIME_CONSTANTS = (0.25, 0.5, 1.0)
"""Time constants (s) of the regression method's default (``bayeshead fit --prominence``): a syllable, a foot, a short phrase."""

_COLUMNS = (PROSODY_FEATURES.index("f0"), PROSODY_FEATURES.index("energy"))


def check_time_constants(value, name: str = "prominence") -> tuple[float, ...]:
    """A tuple of finite time constants > 0 in seconds (InputError naming ``name`` otherwise)."""
    try:
        taus = tuple(value)
    except TypeError:
        raise InputError(f"{name}: expected a sequence of time constants in seconds, got {value!r}") from None
    for t in taus:
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not np.isfinite(t) or t <= 0:
            raise InputError(f"{name}: expected time constants > 0 in seconds, got {value!r}")
    return tuple(float(t) for t in taus)


def prominence_features(z, time_constants=DEFAULT_TIME_CONSTANTS, *, rate: float = PROSODY_RATE) -> np.ndarray:
    """``x - EMA_tau(x)`` of the F0 and energy columns of ``z`` for every time constant.

    Parameters
    ----------
    z : array_like, shape (T, 6)
        Prosody frames (normalised or not) in the order of ``PROSODY_FEATURES``.
    time_constants : sequence of float
        Seconds.
    rate : float
        Frame rate (Hz).

    Returns
    -------
    ndarray, shape (T, 2 * len(time_constants))
        Columns ``f0, energy`` for the first time constant, then the next.
    """
    x = np.asarray(z, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != len(PROSODY_FEATURES) or x.shape[0] == 0:
        raise InputError(f"prosody: expected shape (T, {len(PROSODY_FEATURES)}) with T >= 1, got {x.shape}")
    taus = check_time_constants(time_constants, "time_constants")
    out = np.empty((x.shape[0], 2 * len(taus)))
    for i, tau in enumerate(taus):
        phi = float(np.exp(-1.0 / (tau * rate)))
        for k, col in enumerate(_COLUMNS):
            v = x[:, col]
            mean = signal.lfilter([1.0 - phi], [1.0, -phi], v, zi=[phi * v[0]])[0]
            out[:, 2 * i + k] = v - mean
    return out


def with_prominence(z, time_constants) -> np.ndarray:
    """``z`` with :func:`prominence_features` appended (``z`` itself when there are no time constants)."""
    taus = check_time_constants(time_constants)
    x = np.asarray(z, dtype=np.float64)
    if not taus:
        return x
    return np.column_stack([x, prominence_features(x, taus)])


class RunningProminence:
    """:func:`with_prominence` frame by frame, for a stream: the moving averages are carried between calls.

    The recursion is the one :func:`scipy.signal.lfilter` evaluates for
    :func:`prominence_features` (``m = (1 - phi) x + phi m``, started at the
    first frame), so the frames of one utterance fed in any pieces give the
    offline features.

    Parameters
    ----------
    time_constants : sequence of float
        Seconds; empty: frames pass through unchanged.
    rate : float
        Frame rate (Hz).
    """

    def __init__(self, time_constants, *, rate: float = PROSODY_RATE):
        self.time_constants = check_time_constants(time_constants, "time_constants")
        phi = np.repeat([np.exp(-1.0 / (tau * rate)) for tau in self.time_constants], len(_COLUMNS))
        self.phi, self.gain = phi.tolist(), (1.0 - phi).tolist()  # per feature, as floats (see update)
        self.reset()

    def reset(self) -> None:
        """Forget the moving averages (a new utterance)."""
        self.mean = None

    @property
    def n_features(self) -> int:
        return len(PROSODY_FEATURES) + 2 * len(self.time_constants)

    def update(self, z) -> np.ndarray:
        """The frames ``z`` (n, 6) with their prominence features appended: (n, 6 + 2 len(time_constants))."""
        x = np.asarray(z, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(PROSODY_FEATURES):
            raise InputError(f"prosody: expected shape (n, {len(PROSODY_FEATURES)}), got {x.shape}")
        if not self.time_constants:
            return x.copy()
        if x.shape[0] == 0:
            return np.empty((0, self.n_features))
        # in Python floats: numpy's elementwise operations on a few values, the same bits, without its call cost
        gain, phi, n_tau = self.gain, self.phi, len(self.time_constants)
        rows = x.tolist()
        m = self.mean
        if m is None:
            m = [rows[0][c] for c in _COLUMNS] * n_tau
        for row in rows:
            v = [row[c] for c in _COLUMNS] * n_tau
            for k, x_k in enumerate(v):
                m[k] = gain[k] * x_k + phi[k] * m[k]
                row.append(x_k - m[k])
        self.mean = m
        return np.array(rows)
