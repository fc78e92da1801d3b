"""Fixed-lag decoding on the composite HMM for the live stream (DESIGN §11).

For output frame ``t`` with lag ``L`` (60 Hz frames):

- ``gamma_t`` is the fixed-lag smoothed cluster posterior
  ``P(c_t | o_1 .. o_{t+L})``: the filtered forward message at ``t`` times a
  backward pass over ``t + 1 .. t + L`` (the offline kernels, on that window);
- the cluster path (noise colouring, and the paper method's base pose) is the
  fixed-lag Viterbi decision: the state at ``t`` of the best path over
  ``1 .. t + L`` (Viterbi on the window, started from the max-product message
  at ``t``), or with ``mode="posterior"`` a draw from
  ``P(x_t | x_{t-1}, o_1 .. o_{t+L})`` chained on the previous draw;
- the regression's base pose is ``sum_k gamma_tk E[y | x_t, k]`` with the
  prosody window ``t - w .. t + w`` whose frames after ``t + L`` hold frame
  ``t + L`` (as :func:`~bayeshead.models.pose_regression.stack_window` holds
  the last frame at the end of an utterance). At ``L < w`` the pooled part
  of that pose is the regression's map fitted on the window cut after
  ``t + L`` (:meth:`~bayeshead.models.pose_regression.PoseRegression.lookahead_map`),
  which gives zero weight to the held frames; the cluster terms are the
  offline ones. Models stored without those maps use the full map.

At the end of the utterance the lag is cut at the last frame, as offline.
With ``L`` at least the utterance's length every decision equals the offline
one (forward-backward posteriors, Viterbi path).
"""
from __future__ import annotations

import math

import numpy as np

from bayeshead.models import _composite_kernels as ck
from bayeshead.models._baum_welch import _mixture_log_likelihood


def _lse(a: np.ndarray) -> float:
    m = float(a.max())
    return m + math.log(float(np.exp(a - m).sum())) if m > -math.inf else -math.inf


class FixedLagDecoder:
    """One emotion's decoder from a start frame on; frames are fed in order.

    Parameters
    ----------
    model : fitted HeadMotionSynthesizer
    emotion : str
    lag : int
        ``L`` in 60 Hz frames.
    mode : {"map", "posterior"}
    rng : Generator
        Uniforms of the posterior path draws (one per frame).
    start : int
        Absolute 60 Hz frame of the first frame fed.
    engine : {"numpy", "numba"}
        The recursions: dense numpy, or the offline numba kernels.
    side : (3,) of +-1, optional
        The utterance's lateral side (models fitted with ``lateral_side``);
        None: +1.
    """

    def __init__(self, model, emotion: str, lag: int, mode: str, rng, start: int, *, engine: str = "numpy", side=None):
        self.model, self.emotion, self.lag, self.mode, self.rng = model, emotion, int(lag), mode, rng
        self.comp = model.composite(emotion)
        self.args = self.comp._kernel_args()
        self.K, self.S = self.comp.n_clusters, self.comp.n_sub_states
        self.numba = engine == "numba" and ck.HAVE_NUMBA
        # the dense flat HMM: the numpy engine's recursions, and the max-product of both engines
        self.log_start_flat, self.log_trans = self.comp.dense()
        self.trans = np.exp(self.log_trans)  # the forward's sum over the previous state as one matrix product
        hmms = model.hmms_
        hmms.emission_log_likelihood(np.zeros((1, hmms.n_features_)), emotion)  # builds (and checks) the bank
        self.bank = hmms._banks[hmms.emotion_index(emotion)]
        self.n_mix = int(hmms.weights_.shape[-1])
        self.regression = model.method != "paper"
        if self.regression:
            reg = model.pose_regression_
            j = reg._index(emotion)
            self.w = int(reg.half_width)
            self.coef, intercept = reg.lookahead_map(emotion, self.lag, side=side)
            # b_k carries the full map's intercept a: swap in the visible-window map's
            self.ci = reg.cluster_intercept_[j] + (intercept - reg.intercept_[j])
            self.cols = reg.cluster_columns()  # the corrections D_k are zero outside these columns
            cc = reg.cluster_coef_[j][..., self.cols]  # (K, 3, len(cols))
            self.cc = np.ascontiguousarray(cc.reshape(-1, cc.shape[-1]))  # one matrix-vector product a frame
            pose_map = getattr(model, "pose_map_", None)
            self.knots = [] if pose_map is None else pose_map.knots(emotion)  # the offline monotone map, frame by frame
            self._fold_window(reg)
        self.start = self.next_out = self.n_in = int(start)
        self.em: list[np.ndarray] = []  # emissions of frames next_out .. n_in - 1
        self.alpha: list[np.ndarray] = []  # normalised filtered log messages, same frames
        self.delta: list[np.ndarray] = []
        self.prev_state = None

    def _fold_window(self, reg) -> None:
        """One matrix for the pooled map and the cluster corrections on the rows ``t - w .. t + V`` (V = min(L, w)).

        Frames after ``t + L`` hold frame ``t + L``: once the window has frames ``t - w .. t + V`` (all but the
        utterance's first ``w`` and last ``L`` frames) their columns of the map act on copies of frame ``t + V``'s
        rows, so they are added to its columns. The result is that of the held window to rounding, for one
        matrix-vector product on a slice of the rows.
        """
        w, f = self.w, int(reg.n_features_)
        self.v = min(self.lag, w)
        rel = np.minimum(np.arange(2 * w + 1), w + self.v)  # the window's row of each of its frames
        col = (rel[:, None] * f + np.arange(f)).ravel()  # the visible block's column of each window column
        n_vis = (w + self.v + 1) * f
        full = np.zeros((3 + self.cc.shape[0], 2 * w + 1, f)).reshape(3 + self.cc.shape[0], -1)
        full[:3] = self.coef
        full[3:, self.cols] = self.cc
        folded = np.zeros((full.shape[0], n_vis))
        np.add.at(folded.T, col, full.T)
        self.window_map = folded
        self._window_rows: dict[int, np.ndarray] = {}

    def _cluster_poses(self, y: np.ndarray) -> np.ndarray:
        """(..., K, 3) E[y | x, k] from ``rows @ window_map.T`` (..., 3 + 3 K): the pooled part, the intercepts,
        the corrections."""
        return y[..., None, :3] + self.ci + y[..., 3:].reshape(y.shape[:-1] + self.ci.shape)

    # ------------------------------------------------------------ messages
    # The forward messages are normalised probability vectors over a frame's states ``k * S + s`` (sum 1, the
    # scaled forward recursion of Rabiner's tutorial and hmmlearn's "scaling" implementation), the max-product
    # messages normalised log vectors (max 0). numpy's calls on 32 values cost more than their arithmetic, so the
    # numpy engine's forward is one matrix product and one exponential; it equals the offline log-sum-exp to
    # rounding.
    _UNDERFLOW = 1e-200
    """Below this sum of a scaled forward message the recursion is done again in logs (an extreme frame)."""

    def _forward(self, prev, em):
        if self.numba:
            if prev is None:
                a = ck._forward_numba(*self.args, em.reshape(1, self.K, self.S))[0][0].ravel()
            else:
                with np.errstate(divide="ignore"):  # log 0 = -inf: a state the forward cannot be in
                    log_prev = np.log(prev)
                a = ck._forward_numba(log_prev.reshape(self.K, self.S), *self.args[1:],
                                      np.stack([np.zeros_like(em), em]).reshape(2, self.K, self.S))[0][1].ravel()
            return np.exp(a - _lse(a))
        if prev is None:
            la = self.log_start_flat + em
            a = np.exp(la - la.max())
            return a / float(a.sum())  # at least 1: the largest term is exp(0)
        reach = prev @ self.trans
        a = reach * np.exp(em - em.max())
        total = float(a.sum())
        if not total >= self._UNDERFLOW:  # the states likely under the emissions are (nearly) unreachable
            with np.errstate(divide="ignore"):
                la = np.log(reach) + em
            a = np.exp(la - la.max())
            total = float(a.sum())
        return a / total

    def _max_product(self, prev, em):
        """The dense max-product (the offline numpy Viterbi's recursion), normalised to max 0."""
        if prev is None:
            d = self.log_start_flat + em
        else:
            d = (prev[:, None] + self.log_trans).max(axis=0) + em
        return d - d.max()

    def _emissions(self, x: np.ndarray) -> np.ndarray:
        """``ClusterHMMSet.emission_log_likelihood`` of a few (finite) frames, flat: (n, K S).

        The arithmetic of its kernel (:func:`~bayeshead.models._baum_welch._mixture_log_likelihood`) on
        the emotion's bank, without the argument checks and the chunking, which cost more than the
        arithmetic on two frames; with two components a state, one ``logaddexp`` of the pairs (what
        ``logaddexp.reduce`` does on pairs, the same bits).
        """
        if self.n_mix != 2:
            return _mixture_log_likelihood(x, self.bank, self.n_mix).reshape(x.shape[0], -1)
        b = self.bank
        z = x - b.centre
        comp = np.concatenate([z[:, b.rows] * z[:, b.cols], z], axis=1) @ b.coef + b.const
        return np.logaddexp(comp[:, 0::2], comp[:, 1::2])

    def feed_many(self, x: np.ndarray) -> None:
        """Add the next frames: their prosody rows ``x`` (n, D), the HMMs' columns."""
        for row in self._emissions(x):
            self._feed_flat(row)

    def feed(self, em: np.ndarray) -> None:
        """Add the emissions (K, S) of the next frame."""
        self._feed_flat(np.asarray(em, dtype=float).ravel())

    def _feed_flat(self, em: np.ndarray) -> None:
        self.alpha.append(self._forward(self.alpha[-1] if self.alpha else self._last_alpha(), em))
        if self.mode == "map":
            self.delta.append(self._max_product(self.delta[-1] if self.delta else self._last_delta(), em))
        self.em.append(em)
        self.n_in += 1

    def _last_alpha(self):
        return getattr(self, "_alpha_carry", None)

    def _last_delta(self):
        return getattr(self, "_delta_carry", None)

    # -------------------------------------------------------------- output
    def ready(self, final: bool) -> int:
        """How many frames can be output now."""
        if final:
            return self.n_in - self.next_out
        return max(0, self.n_in - self.lag - self.next_out)

    def _backward(self, em_window: np.ndarray) -> np.ndarray:
        """Log backward message (K S,) at the window's first frame; ``em_window`` (n, K S)."""
        if em_window.shape[0] == 1:
            return np.zeros(self.K * self.S)
        if self.numba:
            return ck._backward_numba(*self.args, em_window.reshape(-1, self.K, self.S))[0].ravel()
        return ck._backward_dense(self.log_trans, em_window)[0]

    def batch_ready(self) -> int:
        """How many frames :meth:`step_many` can output now (0 where :meth:`step` must do it frame by frame).

        The batch is the common case of a stream at the default lookahead: the MAP
        path, the regression's pose, no frame after ``t`` in the decisions (lag 0)
        and the whole window in (``t >= w``).
        """
        if self.lag or self.mode != "map" or not self.regression or self.next_out < self.w:
            return 0
        return self.n_in - self.next_out

    def step_many(self, n: int, z_rows) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` for the next ``n`` frames at once (see :meth:`batch_ready`): (poses (n, 3), clusters (n,)).

        The arithmetic of :meth:`step` with the frames' windows as the rows of one matrix, so equal to it to
        rounding.
        """
        t, K, S = self.next_out, self.K, self.S
        gamma = np.array(self.alpha[:n]).reshape(n, K, S).sum(axis=2)
        clusters = np.array(self.delta[:n]).argmax(axis=1) // S
        idx = self._window_rows.get(n)
        if idx is None:  # frame t + j's window: rows j .. j + w of the slice below
            idx = self._window_rows[n] = (np.arange(n)[:, None] + np.arange(self.w + 1)).ravel()
        y = z_rows(t - self.w, t + n)[idx].reshape(n, -1) @ self.window_map.T  # (n, 3 + 3 K)
        poses = np.matmul(gamma[:, None, :], self._cluster_poses(y))[:, 0]
        for d, kx, ky in self.knots:
            poses[:, d] = np.interp(poses[:, d], kx, ky)
        self._alpha_carry, self._delta_carry = self.alpha[n - 1], self.delta[n - 1]
        del self.alpha[:n], self.delta[:n], self.em[:n]
        self.next_out += n
        return poses, clusters

    def step(self, z_window, z_rows=None) -> tuple[np.ndarray, int, np.ndarray]:
        """Output the next frame: (base pose (3,) in degrees, cluster, cluster posterior (K,)).

        ``z_window(t, hi)`` returns the pose regression's rows (z-normalised
        prosody, and its prominence features if the model has them) of the
        window of frame ``t`` with frames after ``hi`` held; ``z_rows(lo, hi)``,
        if given, the rows ``lo .. hi - 1`` (a slice: see :meth:`_fold_window`).
        """
        t = self.next_out
        hi = min(t + self.lag, self.n_in - 1)
        if hi == t:  # no frame after t: the backward message is 0, gamma the filtered (normalised) message
            beta, em_win = None, None
            gamma = self.alpha[0].reshape(self.K, self.S).sum(axis=1)
        else:
            em_win = np.stack(self.em[: hi - t + 1])
            beta = self._backward(em_win)
            with np.errstate(divide="ignore"):
                lg = np.log(self.alpha[0]) + beta  # log 0 = -inf: a state the forward cannot be in
            gamma = np.exp(lg - _lse(lg)).reshape(self.K, self.S).sum(axis=1)
        if self.mode == "map":
            if hi == t:
                state = int(self.delta[0].argmax())
            else:
                win = em_win.copy()
                win[0] = 0.0
                if self.numba:
                    state = int(ck._viterbi_numba(self.delta[0].reshape(self.K, self.S), *self.args[1:],
                                                  win.reshape(-1, self.K, self.S))[1][0])
                else:
                    state = int(ck._viterbi_dense(self.delta[0], self.log_trans, win)[1][0])
        else:
            lw = self.em[0] if beta is None else beta + self.em[0]
            if self.prev_state is None:
                lw = lw + self.log_start_flat
            else:
                lw = lw + self.log_trans[self.prev_state]
            u = self.rng.random()
            w = np.exp(lw - lw.max())
            cum = np.cumsum(w)
            state = int(min(np.searchsorted(cum, u * cum[-1], side="right"), w.size - 1))
            self.prev_state = state
        cluster = state // self.S
        if self.regression:
            if z_rows is not None and t >= self.w and hi >= t + self.v:
                per = self._cluster_poses(self.window_map @ z_rows(t - self.w, t + self.v + 1).ravel())
            else:
                x = z_window(t, hi).ravel()
                per = (x @ self.coef.T)[None, :] + self.ci + (self.cc @ x[self.cols]).reshape(self.ci.shape)
            pose = gamma @ per if self.mode == "map" else per[cluster].copy()
            for d, kx, ky in self.knots:
                pose[d] = np.interp(float(pose[d]), kx, ky)
        else:
            pose = self.model.means_[cluster]
        # drop frame t, keeping its messages as the carry for a decoder emptied to zero frames
        self._alpha_carry = self.alpha.pop(0)
        if self.mode == "map":
            self._delta_carry = self.delta.pop(0)
        self.em.pop(0)
        self.next_out += 1
        return np.asarray(pose, dtype=float), cluster, gamma
