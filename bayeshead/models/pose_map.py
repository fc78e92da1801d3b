"""A monotone map of the regression's base pose onto the recorded pose, per emotion and angle.

The pose regression gives the conditional mean of the pose given a *linear*
function of the prosody window. Recorded head motion is not linear in it: a
strong accent drives the head to about the same nod, whatever its size, and a
weak one hardly moves it, so the recordings hold postures where the linear
prediction rises and falls with the size of each accent. Among all functions
of the prediction ``p``, the conditional mean ``E[y | p]`` is the one closest
to the recording in mean square, and it is also the one most correlated with
it (``cov(f(p), y) = cov(f(p), E[y | p])`` for any ``f``, so by Cauchy-Schwarz
the correlation is largest for ``f(p) = E[y | p]``). Where the recorded angle
rises on average with the prediction, that conditional mean is a
non-decreasing function of ``p``: the isotonic regression of ``y`` on ``p``,
fitted here on the training sentences by scikit-learn's
:class:`~sklearn.isotonic.IsotonicRegression` (the pool-adjacent-violators
algorithm). The result is piecewise linear between its knots and constant
beyond the outermost ones, and is stored as those knots.

The synthesizer (``monotone``, default: pitch) applies it to the noise-free
base pose before the key-points and SQUAD.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from bayeshead._errors import FileFormatError, InputError
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.geometry.rotations import ANGLE_NAMES

__all__ = ["MonotonePoseMap", "monotone_angles"]


def monotone_angles(value) -> tuple[int, ...]:
    """The angles a ``monotone`` setting names, as sorted indices into (pitch, yaw, roll).

    Accepts ``"none"``, ``"all"``, one angle name, a comma-separated list of
    them, or a sequence of names; InputError otherwise.
    """
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "none":
            return ()
        if text == "all":
            return (0, 1, 2)
        names = [t.strip() for t in text.split(",")]
    elif isinstance(value, Sequence):
        names = list(value)
    else:
        names = None
    if names is None or any(not isinstance(n, str) or n.strip().lower() not in ANGLE_NAMES for n in names) or (
        len({n.strip().lower() for n in names}) != len(names)
    ):
        raise InputError(
            f"monotone: expected 'none', 'all' or distinct angle names from {', '.join(ANGLE_NAMES)} "
            f"(e.g. 'pitch' or 'pitch,yaw'), got {value!r}"
        )
    return tuple(sorted(ANGLE_NAMES.index(n.strip().lower()) for n in names))


class MonotonePoseMap:
    """Non-decreasing maps of predicted onto recorded angles, per emotion, fitted by isotonic regression.

    Parameters
    ----------
    angles : sequence of int
        Indices into (pitch, yaw, roll) of the angles to map; the others pass
        through unchanged.

    Attributes
    ----------
    emotions_ : tuple of str
    knots_ : dict
        ``knots_[emotion][angle] = (x, y)``: strictly increasing ``x`` and
        non-decreasing ``y`` (degrees), the map's knots.
    """

    def __init__(self, angles=(0,)):
        self.angles = tuple(int(a) for a in angles)

    def fit(self, predicted: Sequence, recorded: Sequence, emotions: Sequence) -> MonotonePoseMap:
        """Fit on pairs of sentences: predicted and recorded poses (T_i, 3), with their emotions."""
        from sklearn.isotonic import IsotonicRegression

        if not (len(predicted) == len(recorded) == len(emotions)) or not len(predicted):
            raise InputError(
                f"monotone map: expected as many predicted as recorded sentences and emotions (at least one), "
                f"got {len(predicted)}, {len(recorded)} and {len(emotions)}"
            )
        by_emotion: dict[str, list[int]] = {}
        for i, e in enumerate(emotions):
            p, r = np.shape(predicted[i]), np.shape(recorded[i])
            if len(p) != 2 or p[1] != 3 or p != r:
                raise InputError(f"monotone map: sentence {i}: predicted {p} and recorded {r} poses must both be (T, 3)")
            by_emotion.setdefault(normalize_emotion(e, where="emotions"), []).append(i)
        self.emotions_ = tuple(e for e in EMOTIONS if e in by_emotion)
        self.knots_ = {}
        for e in self.emotions_:
            x = np.concatenate([np.asarray(predicted[i], dtype=np.float64) for i in by_emotion[e]])
            y = np.concatenate([np.asarray(recorded[i], dtype=np.float64) for i in by_emotion[e]])
            keep = np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(y), axis=1)
            self.knots_[e] = {}
            for d in self.angles:
                iso = IsotonicRegression(increasing=True, out_of_bounds="clip").fit(x[keep, d], y[keep, d])
                self.knots_[e][d] = (np.asarray(iso.X_thresholds_, dtype=np.float64), np.asarray(iso.y_thresholds_, dtype=np.float64))
        return self

    def apply(self, poses, emotion: str) -> np.ndarray:
        """The poses (..., 3) with the mapped angles replaced by their maps (a new array)."""
        out = np.array(poses, dtype=np.float64)
        for d, (kx, ky) in self.knots_.get(emotion, {}).items():
            out[..., d] = np.interp(out[..., d], kx, ky)
        return out

    def knots(self, emotion: str) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """``[(angle, x, y), ...]`` of ``emotion`` (the live stream applies them frame by frame)."""
        return [(d, kx, ky) for d, (kx, ky) in self.knots_.get(emotion, {}).items()]

    # ------------------------------------------------------------ storage
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays: the knots of every (emotion, angle) concatenated, and where each starts."""
        xs, ys, starts = [], [], []
        n = 0
        for e in self.emotions_:
            for d in self.angles:
                kx, ky = self.knots_[e][d]
                starts.append(n)
                xs.append(kx)
                ys.append(ky)
                n += kx.size
        starts.append(n)
        return {
            "angles": np.array(self.angles, dtype=np.int64),
            "emotion_codes": np.array([EMOTIONS.index(e) for e in self.emotions_], dtype=np.int64),
            "x": np.concatenate(xs) if xs else np.zeros(0),
            "y": np.concatenate(ys) if ys else np.zeros(0),
            "starts": np.array(starts, dtype=np.int64),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> MonotonePoseMap:
        """Rebuild from :meth:`to_arrays` output; FileFormatError if the arrays are not a valid map."""
        try:
            angles = np.asarray(arrays["angles"])
            codes = np.asarray(arrays["emotion_codes"])
            x, y = np.asarray(arrays["x"], dtype=np.float64), np.asarray(arrays["y"], dtype=np.float64)
            starts = np.asarray(arrays["starts"])
        except KeyError as exc:
            raise FileFormatError(f"model: monotone map: missing array {exc}") from None
        ok_int = all(np.issubdtype(a.dtype, np.integer) and a.ndim == 1 for a in (angles, codes, starts))
        if not ok_int or len(set(angles.tolist())) != angles.size or np.any((angles < 0) | (angles > 2)):
            raise FileFormatError(f"model: monotone map: angles must be distinct indices in 0..2, got {angles!r}")
        if np.any((codes < 0) | (codes >= len(EMOTIONS))) or len(set(codes.tolist())) != codes.size:
            raise FileFormatError(f"model: monotone map: emotion codes must be distinct indices of {EMOTIONS}, got {codes!r}")
        n_maps = codes.size * angles.size
        if starts.shape != (n_maps + 1,) or x.shape != y.shape or x.ndim != 1 or starts[0] != 0 or starts[-1] != x.size or (
            np.any(np.diff(starts) < 1)
        ):
            raise FileFormatError(
                f"model: monotone map: knot offsets {starts.tolist()} do not describe {n_maps} maps of {x.size} knots"
            )
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise FileFormatError("model: monotone map: knots must be finite")
        self = cls(angles.tolist())
        self.emotions_ = tuple(EMOTIONS[int(c)] for c in codes)
        self.knots_ = {}
        k = 0
        for e in self.emotions_:
            self.knots_[e] = {}
            for d in self.angles:
                kx, ky = x[starts[k] : starts[k + 1]], y[starts[k] : starts[k + 1]]
                if np.any(np.diff(kx) <= 0) or np.any(np.diff(ky) < 0):
                    raise FileFormatError(
                        f"model: monotone map of {e} {ANGLE_NAMES[d]}: knots must increase strictly in x and not decrease in y"
                    )
                self.knots_[e][d] = (kx.copy(), ky.copy())
                k += 1
        return self
