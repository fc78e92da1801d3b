"""Baselines of the evaluation protocol (DESIGN.md §9) that do not come from the model.

- :class:`RidgeReference`: ridge regression from a window of stacked,
  z-normalised prosody (+-0.25 s) to the head angles, fitted on training
  sentences: a plain learned speech-to-motion map, the bar for "the motion
  follows the speech".
- :class:`StillHead`: the training mean pose, held still.
- :func:`partner_indices`: which other sentence serves a sentence as its
  *other recording* (natural motion, not in sync) and as the source of its
  *mismatched prosody*.

The model-driven baselines (mismatched prosody, the bigram random walk) run
through the synthesizer and live in :mod:`bayeshead.evaluation.evaluate`.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bayeshead._errors import BayesheadError, InputError
from bayeshead.analysis.cca import motion_at_prosody_rate
from bayeshead.data.corpus import PROSODY_RATE
from bayeshead.evaluation import _checks as chk

__all__ = ["RidgeReference", "StillHead", "partner_indices", "stack_window", "DEFAULT_RIDGE_ALPHAS"]

DEFAULT_RIDGE_ALPHAS = tuple(float(a) for a in np.logspace(-1, 5, 13))
"""Ridge penalties searched by cross-validation (the features are z-scores)."""


def stack_window(prosody, n_lags: int) -> np.ndarray:
    """Stack each frame with its ``n_lags`` neighbours on either side.

    Parameters
    ----------
    prosody : array_like, (T', F)
    n_lags : int >= 0

    Returns
    -------
    ndarray, (T', (2 n_lags + 1) F)
        Row ``t`` holds frames ``t - n_lags .. t + n_lags`` (lag-major: column
        ``(l + n_lags) F + f`` is feature ``f`` at frame ``t + l``); frames
        beyond either end repeat the end frame.
    """
    p = chk.signal(prosody, "prosody", ndim=2, min_rows=1)
    lags = chk.integer(n_lags, "n_lags", minimum=0)
    padded = np.pad(p, ((lags, lags), (0, 0)), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(padded, 2 * lags + 1, axis=0)  # (T', F, W)
    return np.ascontiguousarray(win.transpose(0, 2, 1)).reshape(p.shape[0], -1)


class RidgeReference:
    """Ridge regression from windowed prosody to head angles (a learned reference).

    Each prosody frame (60 Hz) with its neighbours within ``window`` seconds
    on either side, stacked (:func:`stack_window`), predicts the head pose of
    that frame; the targets are the head motion brought to the prosody rate
    (the mean of the two 120 Hz frames a prosody frame covers), and
    predictions are interpolated back to 120 Hz. The regression is
    :class:`sklearn.linear_model.Ridge`; its ``alpha`` is the one of ``alphas``
    with the least cross-validated mean squared error over folds made of whole
    utterances (``n_folds``-fold :class:`~sklearn.model_selection.GroupKFold`
    on ``groups``): what :class:`~sklearn.linear_model.RidgeCV` with those
    folds and ``scoring="neg_mean_squared_error"`` picks, computed from the
    folds' Gram matrices in milliseconds instead of one fit per (alpha, fold).
    Frame-level leave-one-out (RidgeCV's default) would score frames whose
    neighbours are in the training set. On the synthetic corpus the held-out
    CCA of the reference hardly moves between alpha = 0.1 and 10^4.

    The prosody must be z-normalised by the caller (e.g. with
    :meth:`HeadMotionSynthesizer.normalize_prosody`), so the features share
    one scale and the penalty treats them alike.

    Parameters
    ----------
    window : float >= 0
        Half-width of the prosody window (seconds; default 0.25).
    alphas : sequence of float > 0
        Candidate penalties; one value fixes ``alpha`` without cross-validation.
    n_folds : int >= 2
        Cross-validation folds (at most the number of utterances).
    rate : float
        Prosody frame rate (Hz).

    Attributes
    ----------
    n_lags_ : int
        Frames on either side, ``round(window * rate)``.
    alpha_ : float
        The penalty used.
    cv_mse_ : ndarray (len(alphas),) or None
        Cross-validated mean squared error (deg^2) of each candidate.
    coef_ : ndarray, ``(3, (2 n_lags_ + 1) F)``
        Weights on the stacked features (degrees per z-unit).
    intercept_ : ndarray, (3,)
        Degrees.
    n_features_in_ : int
        F, prosody features per frame.
    """

    def __init__(
        self, *, window: float = 0.25, alphas: Sequence[float] = DEFAULT_RIDGE_ALPHAS, n_folds: int = 5,
        rate: float = PROSODY_RATE,
    ):
        self.window = window
        self.alphas = alphas
        self.n_folds = n_folds
        self.rate = rate

    def _check_settings(self) -> tuple[int, np.ndarray]:
        w = chk.nonneg_number(self.window, "window")
        r = chk.rate(self.rate)
        chk.integer(self.n_folds, "n_folds", minimum=2)
        a = np.asarray(self.alphas, dtype=float).ravel()
        if a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise InputError(f"alphas: expected one or more finite numbers > 0, got {self.alphas!r}")
        return round(w * r), a

    def _design(self, prosody) -> np.ndarray:
        x = chk.signal(prosody, "prosody", ndim=2, min_rows=1)
        if x.shape[1] != self.n_features_in_:
            raise InputError(f"prosody: expected {self.n_features_in_} features per frame as in fit, got {x.shape[1]}")
        return stack_window(x, self.n_lags_)

    def fit(self, prosody, motion, *, groups=None) -> "RidgeReference":
        """Fit on training utterances.

        Parameters
        ----------
        prosody : sequence of array_like, each (T'_u, F)
            z-normalised prosody at ``rate`` Hz.
        motion : sequence of array_like, each (T_u, 3)
            Head motion in degrees at 120 Hz (``T'_u = ceil(T_u / 2)``, within
            one frame; the longer signal is cut).
        groups : sequence, optional
            A label per utterance; cross-validation folds keep a label
            together (e.g. the sentence id). Default: one group per utterance.

        Returns
        -------
        self
        """
        from sklearn.linear_model import Ridge
        from sklearn.model_selection import GroupKFold

        n_lags, alphas = self._check_settings()
        pros, mots = list(prosody), list(motion)
        if len(pros) == 0 or len(pros) != len(mots):
            raise InputError(f"prosody, motion: expected equally many utterances (at least 1), got {len(pros)} and {len(mots)}")
        labels = list(range(len(pros))) if groups is None else list(groups)
        if len(labels) != len(pros):
            raise InputError(f"groups: expected one label per utterance ({len(pros)}), got {len(labels)}")
        xs, ys, gs = [], [], []
        n_feat = None
        for i, (p, m) in enumerate(zip(pros, mots)):
            p = chk.signal(p, f"prosody[{i}]", ndim=2, min_rows=1)
            m60 = motion_at_prosody_rate(chk.signal(m, f"motion[{i}]", ndim=2, columns=3, min_rows=1))
            if n_feat is None:
                n_feat = p.shape[1]
            elif p.shape[1] != n_feat:
                raise InputError(f"prosody[{i}]: expected {n_feat} features like prosody[0], got {p.shape[1]}")
            if abs(p.shape[0] - m60.shape[0]) > 1:
                raise InputError(
                    f"motion[{i}]: {m60.shape[0]} frames at the prosody rate for {p.shape[0]} prosody frames; "
                    "expected them to match within one frame"
                )
            n = min(p.shape[0], m60.shape[0])
            xs.append(stack_window(p[:n], n_lags))
            ys.append(m60[:n])
            gs.append(np.full(n, i))
        x, y, g = np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)
        code: dict = {}
        g = np.array([code.setdefault(labels[i], len(code)) for i in range(len(labels))], dtype=np.int64)[g]
        if alphas.size == 1:
            self.alpha_ = float(alphas[0])
            self.cv_mse_ = None
        else:
            n_groups = int(g.max()) + 1
            if n_groups < 2:
                raise InputError(
                    f"groups: choosing alpha by cross-validation needs at least 2 groups of utterances, got {n_groups}; "
                    "pass a single alpha"
                )
            folds = list(GroupKFold(n_splits=min(int(self.n_folds), n_groups)).split(x, y, groups=g))
            self.cv_mse_ = _grouped_cv_mse(x, y, folds, alphas)
            self.alpha_ = float(alphas[int(np.argmin(self.cv_mse_))])
        est = Ridge(alpha=self.alpha_).fit(x, y)
        self.n_lags_ = n_lags
        self.n_features_in_ = int(n_feat)
        self.coef_ = np.asarray(est.coef_, dtype=float).reshape(3, -1)
        self.intercept_ = np.asarray(est.intercept_, dtype=float).reshape(3)
        return self

    def _check_fitted(self):
        if not hasattr(self, "coef_"):
            raise BayesheadError("RidgeReference: not fitted yet; call fit(prosody, motion)")

    def predict_prosody_rate(self, prosody) -> np.ndarray:
        """Head pose at every prosody frame.

        Parameters
        ----------
        prosody : array_like, (T', F)
            z-normalised, as in :meth:`fit`.

        Returns
        -------
        ndarray, (T', 3)
            Degrees.
        """
        self._check_fitted()
        return self._design(prosody) @ self.coef_.T + self.intercept_

    def predict(self, prosody, *, n_frames: int | None = None) -> np.ndarray:
        """Head motion at 120 Hz: :meth:`predict_prosody_rate` through a cubic spline.

        Prosody frame ``i`` stands for head frames ``2i`` and ``2i + 1`` and is
        placed between them; beyond the first and last centres the end values
        are held. A cubic spline, not linear interpolation: the kinks of a
        piecewise-linear curve at every 60 Hz frame would show up as spurious
        angular acceleration.

        Parameters
        ----------
        prosody : array_like, (T', F)
        n_frames : int, optional
            Output frames at 120 Hz (default ``2 T'``).

        Returns
        -------
        ndarray, (n_frames, 3)
            Degrees.
        """
        from scipy.interpolate import CubicSpline

        p60 = self.predict_prosody_rate(prosody)
        n = 2 * p60.shape[0] if n_frames is None else chk.integer(n_frames, "n_frames", minimum=1)
        if p60.shape[0] == 1:
            return np.repeat(p60, n, axis=0)
        centres = 2.0 * np.arange(p60.shape[0]) + 0.5
        t = np.clip(np.arange(n, dtype=float), centres[0], centres[-1])
        return CubicSpline(centres, p60, axis=0)(t)


def _grouped_cv_mse(x: np.ndarray, y: np.ndarray, folds, alphas: np.ndarray) -> np.ndarray:
    """Mean over folds of the validation MSE of ridge with intercept, for every alpha.

    Each fold's training fit solves ``(Sxx + alpha I) w = Sxy`` on the centred
    Gram matrices of its training rows (the whole data's minus the fold's),
    and its validation error follows from the fold's own sums: the numbers
    ``Ridge(alpha).fit`` + ``mean_squared_error`` would give, fold by fold.
    """

    def sums(rows):
        xr, yr = x[rows], y[rows]
        return rows.size, xr.sum(0), yr.sum(0), xr.T @ xr, xr.T @ yr, float(np.sum(yr * yr))

    total = sums(np.arange(x.shape[0]))
    eye = np.eye(x.shape[1])
    mse = np.zeros((len(folds), alphas.size))
    for f, (_, val) in enumerate(folds):
        nv, sxv, syv, xxv, xyv, yyv = sums(np.asarray(val))
        nt = total[0] - nv
        mx, my = (total[1] - sxv) / nt, (total[2] - syv) / nt
        xx = total[3] - xxv - nt * np.outer(mx, mx)
        xy = total[4] - xyv - nt * np.outer(mx, my)
        for a, alpha in enumerate(alphas):
            w = np.linalg.solve(xx + alpha * eye, xy)
            b = my - mx @ w
            # sum over validation rows of |y - x w - b|^2, expanded in the fold's sums
            sse = (
                yyv - 2 * np.sum(w * xyv) - 2 * b @ syv + np.sum(w * (xxv @ w)) + 2 * b @ (w.T @ sxv) + nv * b @ b
            )
            mse[f, a] = sse / (nv * y.shape[1])
    return mse.mean(axis=0)


class StillHead:
    """The still-head baseline: the mean training pose at every frame.

    Attributes
    ----------
    mean_ : ndarray, (3,)
        Mean pose (degrees) over all training frames.
    """

    def fit(self, motion) -> "StillHead":
        """Pool the frames of ``motion`` (a sequence of (T_u, 3) arrays, degrees)."""
        ms = [chk.signal(m, f"motion[{i}]", ndim=2, columns=3) for i, m in enumerate(motion)]
        n = sum(m.shape[0] for m in ms)
        if n == 0:
            raise InputError("motion: expected at least one frame to average, got none")
        self.mean_ = np.sum([m.sum(axis=0) for m in ms], axis=0) / n
        return self

    @classmethod
    def from_pose(cls, pose) -> "StillHead":
        """A still head at a given pose (3,), degrees (e.g. the codebook means weighted by use)."""
        self = cls()
        p = chk.signal(pose, "pose", ndim=1)
        if p.shape != (3,):
            raise InputError(f"pose: expected (pitch, yaw, roll), got shape {p.shape}")
        self.mean_ = p
        return self

    def predict(self, n_frames: int) -> np.ndarray:
        """``(n_frames, 3)``: the mean pose repeated."""
        if not hasattr(self, "mean_"):
            raise BayesheadError("StillHead: not fitted yet; call fit(motion)")
        n = chk.integer(n_frames, "n_frames", minimum=1)
        return np.repeat(self.mean_[None], n, axis=0)


def partner_indices(keys) -> np.ndarray:
    """For each item, the next item with the same key (cyclically), or -1 when it has no other.

    Used to pair each held-out sentence with another held-out sentence of the
    same emotion (its *other recording*, the source of its *mismatched
    prosody*): the pairing of :func:`bayeshead.evaluation.evaluate.evaluate`.

    Parameters
    ----------
    keys : sequence of hashable, (n,)

    Returns
    -------
    ndarray of int64, (n,)
    """
    keys = list(keys)
    groups: dict = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    out = np.full(len(keys), -1, dtype=np.int64)
    for members in groups.values():
        if len(members) > 1:
            for pos, i in enumerate(members):
                out[i] = members[(pos + 1) % len(members)]
    return out

