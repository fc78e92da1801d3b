"""Local-prominence features (bayeshead.features.prominence).

Oracle: the exponential moving average written out as a Python loop,
``m_t = (1 - phi) x_t + phi m_{t-1}`` from ``m_{-1} = x_0``, against
scipy's ``lfilter`` in the package; the running version against the batch one.
"""
from __future__ import annotations

import numpy as np
import pytest

from bayeshead import InputError
from bayeshead.data.corpus import PROSODY_FEATURES, PROSODY_RATE
from bayeshead.features.prominence import (
    DEFAULT_TIME_CONSTANTS,
    RunningProminence,
    check_time_constants,
    prominence_features,
    with_prominence,
)

F0, ENERGY = PROSODY_FEATURES.index("f0"), PROSODY_FEATURES.index("energy")


def _ema(x, tau):
    phi = np.exp(-1.0 / (tau * PROSODY_RATE))
    m, out = x[0], np.empty_like(x)
    for i, v in enumerate(x):
        m = (1.0 - phi) * v + phi * m
        out[i] = m
    return out


@pytest.fixture(scope="module")
def z():
    return np.random.default_rng(5).standard_normal((300, len(PROSODY_FEATURES)))


def test_features_are_the_signal_minus_its_moving_average(z):
    p = prominence_features(z, (0.25, 1.0))
    assert p.shape == (300, 4)
    for i, tau in enumerate((0.25, 1.0)):
        for k, col in enumerate((F0, ENERGY)):
            np.testing.assert_allclose(p[:, 2 * i + k], z[:, col] - _ema(z[:, col], tau), rtol=1e-12, atol=1e-12)


def test_features_are_causal_and_zero_on_a_constant(z):
    later = z.copy()
    later[200:] += 5.0
    a, b = prominence_features(z), prominence_features(later)
    assert np.array_equal(a[:200], b[:200]) and not np.allclose(a[200:], b[200:])
    flat = np.tile(z[:1], (50, 1))
    np.testing.assert_allclose(prominence_features(flat), 0.0, atol=1e-12)


def test_with_prominence_appends_the_columns(z):
    x = with_prominence(z, DEFAULT_TIME_CONSTANTS)
    assert x.shape == (300, 6 + 2 * len(DEFAULT_TIME_CONSTANTS))
    assert np.array_equal(x[:, :6], z)
    assert np.array_equal(with_prominence(z, ()), z)


def test_running_features_in_any_pieces_are_the_batch_ones(z):
    """Fed in random pieces (including empty ones), the running features equal the batch features bit for
    bit (the same recursion in the same order); reset starts a new utterance."""
    rng = np.random.default_rng(1)
    run = RunningProminence(DEFAULT_TIME_CONSTANTS)
    for _ in range(2):
        parts, i = [], 0
        while i < z.shape[0]:
            n = int(rng.integers(0, 9))
            parts.append(run.update(z[i : i + n]))
            i += n
        assert np.array_equal(np.concatenate(parts), with_prominence(z, DEFAULT_TIME_CONSTANTS))
        run.reset()
    plain = RunningProminence(())
    assert plain.n_features == 6 and np.array_equal(plain.update(z[:5]), z[:5])


@pytest.mark.parametrize("bad", [(0.0,), (-1.0,), (np.inf,), (True,), ("0.5",), 0.5])
def test_bad_time_constants(bad):
    with pytest.raises(InputError, match="prominence"):
        check_time_constants(bad)


def test_bad_frames(z):
    with pytest.raises(InputError, match=r"prosody: expected shape \(T, 6\)"):
        prominence_features(z[:, :4])
    with pytest.raises(InputError, match=r"prosody: expected shape \(n, 6\)"):
        RunningProminence((0.5,)).update(z[:, :4])
