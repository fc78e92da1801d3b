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

import numpy as np

from bayeshead.models import _composite_kernels as ck

_LOG_TINY = -700.0


def _lse(a: np.ndarray) -> float:
    m = float(np.max(a))
    return m + float(np.log(np.sum(np.exp(a - m)))) if m > -np.inf else -np.inf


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
        if not self.numba or mode == "posterior":
            self.log_start_flat, self.log_trans = self.comp.dense()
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
        self.start = self.next_out = self.n_in = int(start)
        self.em: list[np.ndarray] = []  # emissions of frames next_out .. n_in - 1
        self.alpha: list[np.ndarray] = []  # normalised filtered log messages, same frames
        self.delta: list[np.ndarray] = []
        self.prev_state = None

    # ------------------------------------------------------------ messages
    def _forward(self, prev, em):
        if prev is None:
            if self.numba:
                a = ck._forward_numba(*self.args, em[None])[0][0]
            else:
                a = (self.log_start_flat + em.ravel()).reshape(self.K, self.S)
        elif self.numba:
            a = ck._forward_numba(prev, *self.args[1:], np.stack([np.zeros_like(em), em]))[0][1]
        else:
            flat = ck._logsumexp(prev.ravel()[:, None] + self.log_trans, axis=0) + em.ravel()
            a = flat.reshape(self.K, self.S)
        return a - _lse(a)

    def _max_product(self, prev, em):
        _, start, trans, exit_, gb = self.args
        if prev is None:
            d = self.args[0] + em
        else:
            exit_best = np.max(prev + exit_, axis=1)
            enter = np.max(exit_best[:, None] + gb, axis=0)
            within = np.max(prev[:, :, None] + trans, axis=1)
            d = np.maximum(within, enter[:, None] + start) + em
        return d - np.max(d)

    def feed(self, em: np.ndarray) -> None:
        """Add the emissions (K, S) of the next frame."""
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
        if em_window.shape[0] == 1:
            return np.zeros((self.K, self.S))
        if self.numba:
            return ck._backward_numba(*self.args, em_window)[0]
        return ck._backward_dense(self.log_trans, em_window.reshape(em_window.shape[0], -1))[0].reshape(self.K, self.S)

    def step(self, z_window) -> tuple[np.ndarray, int]:
        """Output the next frame: (base pose (3,) in degrees, cluster).

        ``z_window(t, hi)`` returns the pose regression's rows (z-normalised
        prosody, and its prominence features if the model has them) of the
        window of frame ``t`` with frames after ``hi`` held.
        """
        t = self.next_out
        hi = min(t + self.lag, self.n_in - 1)
        em_win = np.stack(self.em[: hi - t + 1])
        beta = self._backward(em_win)
        lg = self.alpha[0] + beta
        gamma = np.exp(lg - _lse(lg)).sum(axis=1)
        if self.mode == "map":
            if hi == t:
                state = int(np.argmax(self.delta[0].ravel()))
            else:
                win = em_win.copy()
                win[0] = 0.0
                if self.numba:
                    state = int(ck._viterbi_numba(self.delta[0], *self.args[1:], win)[1][0])
                else:
                    flat_t = self.log_trans
                    st = ck._viterbi_dense(self.delta[0].ravel(), flat_t, win.reshape(win.shape[0], -1))[1]
                    state = int(st[0])
        else:
            lw = (beta + self.em[0]).ravel()
            if self.prev_state is None:
                lw = lw + self.log_start_flat
            else:
                lw = lw + self.log_trans[self.prev_state]
            u = self.rng.random()
            w = np.exp(lw - np.max(lw))
            cum = np.cumsum(w)
            state = int(min(np.searchsorted(cum, u * cum[-1], side="right"), w.size - 1))
            self.prev_state = state
        cluster = state // self.S
        if self.regression:
            x = z_window(t, hi).ravel()
            per = (x @ self.coef.T)[None, :] + self.ci + (self.cc @ x[self.cols]).reshape(self.ci.shape)
            pose = gamma @ per if self.mode == "map" else per[cluster].copy()
            for d, kx, ky in self.knots:
                pose[d] = np.interp(pose[d], kx, ky)
        else:
            pose = self.model.means_[cluster]
        # drop frame t, keeping its messages as the carry for a decoder emptied to zero frames
        self._alpha_carry = self.alpha.pop(0)
        if self.mode == "map":
            self._delta_carry = self.delta.pop(0)
        self.em.pop(0)
        self.next_out += 1
        return np.asarray(pose, dtype=float), cluster, gamma
