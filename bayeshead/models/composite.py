"""Decoding on the composite HMM: cluster models joined by a bigram (paper eq. 4-5).

The decoder of Busso et al. (2007) is a connected-word recogniser. Each of the
K head-pose clusters has a small HMM with S states (left-to-right, S = 2 by
default); the composite HMM has the K * S states ``(k, s)``, flat index
``k * S + s``. A path moves within model ``k`` with the model's own
transitions, and on leaving model ``k`` from state ``s`` (probability
``exp(log_exit[k, s])``; left-to-right: only from the last state) it enters
model ``l != k`` with the bigram probability ``P(l | k)`` and starts in state
``s'`` of ``l`` with ``exp(log_start[l, s'])``. The first frame is in state
``(k, s)`` with probability ``P_0(k) * start[k, s]``. The path may end in any
state (no end-of-utterance constraint, as in hmmlearn): a segment may be cut
off by the end of the sentence.

Only the emission log-likelihoods enter here, as a plain ``(T, K, S)`` array
computed elsewhere from the cluster HMMs' mixtures. Everything works on plain
arrays; the cluster models and the bigram are fitted in their own modules.

One step of a recursion costs O(K S^2 + K^2) instead of the O((K S)^2) of
the equivalent dense HMM (:meth:`CompositeHMM.dense`). The time loops
(:mod:`bayeshead.models._composite_kernels`) run in numba when it is
installed; a dense pure-numpy recursion is the reference (tests) and the
fallback (``engine="numpy"``).
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.models import _composite_kernels as _ck
from bayeshead.models._composite_kernels import (
    HAVE_NUMBA,
    _backward_dense,
    _entry_log_mass,
    _ffbs_numpy,
    _forward_dense,
    _logsumexp,
    _viterbi_dense,
    use_numba,
)

__all__ = ["CompositeHMM", "DecodeResult", "Posterior", "upsample_path", "HAVE_NUMBA"]

Engine = Literal["auto", "numba", "numpy"]

_SUM_TOL = 1e-6
"""Tolerance on probability rows summing to one."""
POSTERIOR_BLOCK = 4096
"""Frames normalised at a time in :meth:`CompositeHMM.forward_backward` (bounds its temporaries)."""


# ---------------------------------------------------------------------------
# results


@dataclass(frozen=True, eq=False)
class DecodeResult:
    """The most likely composite-state path (Viterbi).

    Attributes
    ----------
    states : ndarray of int64, shape (T,)
        Flat composite state ``k * S + s`` of each frame.
    clusters : ndarray of int64, shape (T,)
        Cluster ``k`` of each frame (``states // S``).
    sub_states : ndarray of int64, shape (T,)
        State ``s`` within the cluster model (``states % S``).
    log_prob : float
        Log weight of the best path: ``log P(O, path)`` when
        ``grammar_scale == 1`` and ``insertion == 0``, otherwise the same sum
        with the bigram terms multiplied by the grammar scale and the
        insertion added once per cluster change (nats).
    """

    states: np.ndarray
    clusters: np.ndarray
    sub_states: np.ndarray
    log_prob: float


@dataclass(frozen=True, eq=False)
class Posterior:
    """Marginal posteriors from forward-backward.

    Attributes
    ----------
    log_likelihood : float
        ``log p(O)`` summed over all composite paths (nats). With
        ``grammar_scale != 1`` it is the log normaliser of the scaled path
        weights, not a probability (see :meth:`CompositeHMM.forward_backward`).
    state_posteriors : ndarray, shape (T, K, S)
        ``P(state_t = (k, s) | O)``; ``.reshape(T, -1)`` gives flat indices.
        Each frame sums to one.
    cluster_posteriors : ndarray, shape (T, K)
        ``P(cluster_t = k | O)``, the sum of ``state_posteriors`` over ``s``.
    """

    log_likelihood: float
    state_posteriors: np.ndarray
    cluster_posteriors: np.ndarray


# ---------------------------------------------------------------------------
# the model


@dataclass(frozen=True, eq=False)
class CompositeHMM:
    """K cluster HMMs joined by a bigram into one HMM over the states (k, s).

    All parameters are natural logarithms of probabilities; ``-inf`` marks an
    impossible move. They are copied to read-only float64 arrays.

    Parameters
    ----------
    log_initial : array, shape (K,)
        Log probability of the first cluster, ``log P_0(k)``; sums to one.
    log_start : array, shape (K, S)
        Log probability of entering model ``k`` in state ``s``; each row sums
        to one (left-to-right: ``[0, -inf, ...]``).
    log_transmat : array, shape (K, S, S)
        Within-model transitions of each cluster model.
    log_exit : array, shape (K, S)
        Log probability of leaving model ``k`` from state ``s``. For every
        ``(k, s)``, ``exp(log_transmat[k, s]).sum() + exp(log_exit[k, s])``
        must be one.
    log_bigram : array, shape (K, K)
        ``log P(c_{j+1} = l | c_j = k)`` between consecutive segments; the
        diagonal must be ``-inf`` (consecutive segments have different
        clusters). Each row sums to one, except that a model which cannot
        exit (all ``log_exit[k] == -inf``) may have an empty row.
    grammar_scale : float, default 1
        Weight ``g >= 0`` multiplying ``log_bigram`` (the bigram weight of
        speech recognition). With ``g != 1`` the composite "transition
        matrix" is no longer normalised; see :meth:`forward_backward`.
    insertion : float, default 0
        Log weight ``p`` added at every cluster change (the word insertion
        penalty of connected-word recognition, here usually a bonus, ``p >
        0``: more, shorter segments). With ``p != 0`` the composite
        transitions are not normalised either; every decoder (Viterbi,
        forward-backward, sampling, both engines) uses the same weights.
        :func:`bayeshead.models.insertion.fit_insertion` fits it to a
        segment rate.

    Notes
    -----
    The composite transition from ``(k, s)`` to ``(l, s')`` is
    ``transmat[k, s, s']`` when ``l == k`` and
    ``exit[k, s] * bigram[k, l] ** g * exp(p) * start[l, s']`` when ``l != k``; the
    initial probability of ``(k, s)`` is ``initial[k] * start[k, s]``.
    Because the bigram diagonal is zero each dense entry comes from exactly one
    route, so a path's log weight is the plain sum of the terms it uses, and
    Viterbi on the structure equals Viterbi on :meth:`dense`.
    """

    log_initial: np.ndarray
    log_start: np.ndarray
    log_transmat: np.ndarray
    log_exit: np.ndarray
    log_bigram: np.ndarray
    grammar_scale: float = 1.0
    insertion: float = 0.0

    def __post_init__(self):
        init = _as_log_array("log_initial", self.log_initial, ndim=1)
        K = init.shape[0]
        if K < 1:
            raise InputError("log_initial: expected at least one cluster, got shape (0,)")
        start = _as_log_array("log_start", self.log_start, ndim=2)
        if start.shape[0] != K or start.shape[1] < 1:
            raise InputError(f"log_start: expected shape ({K}, S) with S >= 1, got {start.shape}")
        S = start.shape[1]
        trans = _as_log_array("log_transmat", self.log_transmat, ndim=3)
        if trans.shape != (K, S, S):
            raise InputError(f"log_transmat: expected shape ({K}, {S}, {S}), got {trans.shape}")
        exit_ = _as_log_array("log_exit", self.log_exit, ndim=2)
        if exit_.shape != (K, S):
            raise InputError(f"log_exit: expected shape ({K}, {S}), got {exit_.shape}")
        bigram = _as_log_array("log_bigram", self.log_bigram, ndim=2)
        if bigram.shape != (K, K):
            raise InputError(f"log_bigram: expected shape ({K}, {K}), got {bigram.shape}")
        g = self.grammar_scale
        if isinstance(g, bool) or not isinstance(g, numbers.Real) or not np.isfinite(g) or g < 0:
            raise InputError(f"grammar_scale: expected a finite number >= 0, got {g!r}")
        p = self.insertion
        if isinstance(p, bool) or not isinstance(p, numbers.Real) or not np.isfinite(p):
            raise InputError(f"insertion: expected a finite log weight per cluster change (nats), got {p!r}")

        _check_sums("log_initial", np.exp(init).sum(), "the probabilities")
        _check_sums("log_start", np.exp(start).sum(axis=1), "row k={}")
        _check_sums(
            "log_transmat + log_exit",
            np.exp(trans).sum(axis=2) + np.exp(exit_),
            "row (k, s)={}",
        )
        diag = np.diagonal(bigram)
        if np.any(diag != -np.inf):
            k = int(np.flatnonzero(diag != -np.inf)[0])
            raise InputError(
                f"log_bigram: the diagonal must be -inf (consecutive segments have different "
                f"clusters), got log_bigram[{k}, {k}] = {diag[k]}"
            )
        can_exit = np.any(exit_ > -np.inf, axis=1)
        row_sums = np.exp(bigram).sum(axis=1)
        _check_sums("log_bigram", np.where(can_exit, row_sums, 1.0), "row k={} (a model that can exit)")

        object.__setattr__(self, "log_initial", init)
        object.__setattr__(self, "log_start", start)
        object.__setattr__(self, "log_transmat", trans)
        object.__setattr__(self, "log_exit", exit_)
        object.__setattr__(self, "log_bigram", bigram)
        object.__setattr__(self, "grammar_scale", float(g))
        object.__setattr__(self, "insertion", float(p))

    # -- sizes -------------------------------------------------------------

    @property
    def n_clusters(self) -> int:
        """Number of cluster models K."""
        return self.log_start.shape[0]

    @property
    def n_sub_states(self) -> int:
        """States per cluster model S."""
        return self.log_start.shape[1]

    @property
    def n_states(self) -> int:
        """Composite states K * S."""
        return self.n_clusters * self.n_sub_states

    # -- equivalent flat HMM -------------------------------------------------

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """The equivalent flat HMM over the K * S states ``k * S + s``.

        Returns
        -------
        log_startprob : ndarray, shape (K * S,)
        log_transmat : ndarray, shape (K * S, K * S)
            Rows sum to one only when ``grammar_scale == 1`` and ``insertion == 0``.
        """
        K, S = self.n_clusters, self.n_sub_states
        gb = self._scaled_bigram()
        # block (k, l): exit[k, s] + g * bigram[k, l] + start[l, s']
        blocks = (
            self.log_exit[:, None, :, None]
            + gb[:, :, None, None]
            + self.log_start[None, :, None, :]
        )
        idx = np.arange(K)
        blocks[idx, idx] = self.log_transmat
        log_transmat = blocks.transpose(0, 2, 1, 3).reshape(K * S, K * S)
        log_startprob = (self.log_initial[:, None] + self.log_start).reshape(K * S)
        return log_startprob, log_transmat

    def _scaled_bigram(self) -> np.ndarray:
        """The log weight of entering model l from model k: ``g log P(l | k) + p`` (-inf where forbidden).

        Every decoder and both engines take the cluster-change weights from
        here, so the grammar scale and the insertion act identically in all.
        """
        # g * (-inf) must stay -inf, also for g = 0 (0 * -inf would be nan).
        b = self.log_bigram
        scaled = self.grammar_scale * np.where(b == -np.inf, 0.0, b)
        if self.insertion != 0.0:  # adding 0.0 would only flip the sign of zeros; skip it
            scaled = scaled + self.insertion
        return np.where(b == -np.inf, -np.inf, scaled)

    def _kernel_args(self):
        log_init_flat = np.ascontiguousarray(self.log_initial[:, None] + self.log_start)
        return (
            log_init_flat,
            np.ascontiguousarray(self.log_start),
            np.ascontiguousarray(self.log_transmat),
            np.ascontiguousarray(self.log_exit),
            np.ascontiguousarray(self._scaled_bigram()),
        )

    # -- inference -----------------------------------------------------------

    def viterbi(self, log_emissions, *, engine: Engine = "auto") -> DecodeResult:
        """Most likely composite-state path, argmax over paths of P(O | path) P(path).

        Parameters
        ----------
        log_emissions : array, shape (T, K, S)
            ``log p(o_t | state (k, s))`` per frame (nats), T >= 1.
        engine : {"auto", "numba", "numpy"}
            ``"numba"``: the structured O(K S^2 + K^2) recursion compiled with
            numba; ``"numpy"``: the dense O((K S)^2) recursion in numpy (the
            reference). ``"auto"`` takes numba when it is installed.

        Returns
        -------
        DecodeResult

        Raises
        ------
        InputError
            Wrong shape, NaN or +inf emissions, a frame that is impossible in
            every state, or an observation sequence no path can produce.
        """
        em = self._check_emissions(log_emissions)
        if use_numba(engine):
            log_prob, states = _ck._viterbi_numba(*self._kernel_args(), em)
        else:
            log_prob, states = _viterbi_dense(*self.dense(), em.reshape(em.shape[0], -1))
        if log_prob == -np.inf:
            raise InputError(
                "log_emissions: no composite path has non-zero probability (every path meets "
                "a state that is impossible at its frame or a forbidden transition)"
            )
        S = self.n_sub_states
        states = _readonly(states.astype(np.int64))
        return DecodeResult(
            states=states,
            clusters=_readonly(states // S),
            sub_states=_readonly(states % S),
            log_prob=float(log_prob),
        )

    def forward_backward(self, log_emissions, *, engine: Engine = "auto") -> Posterior:
        """Marginal posteriors of the composite states and clusters, in log space.

        Parameters
        ----------
        log_emissions : array, shape (T, K, S)
            ``log p(o_t | state (k, s))`` per frame (nats), T >= 1.
        engine : {"auto", "numba", "numpy"}
            As in :meth:`viterbi`.

        Returns
        -------
        Posterior

        Notes
        -----
        With ``grammar_scale = g != 1`` (or ``insertion = p != 0``) the
        composite transitions do not sum to one. They are *not* renormalised:
        forward-backward gives the exact marginals of the distribution over
        paths proportional to the weights Viterbi maximises,
        ``q(c | O) ∝ p(O | c) P_0 prod(transitions) prod(bigram ** g) exp(p n(c))``
        with ``n(c)`` the number of cluster changes,
        so the Viterbi path is the mode of the distribution that
        :meth:`sample` draws from. ``log_likelihood`` is then ``log`` of the
        normaliser of ``q``, not ``log p(O)``. (Renormalising each bigram row
        after scaling would change the prior and move the MAP path.)

        The recursions stay in log space (no scaling), so long sequences
        (36 000 frames) neither underflow nor lose states whose emissions are
        far below the frame's best.
        """
        em = self._check_emissions(log_emissions)
        T, K, S = em.shape
        if use_numba(engine):
            args = self._kernel_args()
            log_alpha, _ = _ck._forward_numba(*args, em)
            log_beta = _ck._backward_numba(*args, em)
        else:
            log_start, log_trans = self.dense()
            flat = em.reshape(T, -1)
            log_alpha = _forward_dense(log_start, log_trans, flat).reshape(T, K, S)
            log_beta = _backward_dense(log_trans, flat).reshape(T, K, S)
        log_lik = _logsumexp(log_alpha[-1].ravel(), axis=0)
        self._raise_if_impossible(log_lik, log_alpha)
        # in place (same numbers): a long utterance holds (T, K, S) floats twice, not four times
        log_alpha += log_beta
        del log_beta
        log_gamma = log_alpha.reshape(T, -1)
        # Normalise each frame by its own sum (equal to log_lik up to rounding),
        # in blocks of frames: the row-wise arithmetic is the same, and the
        # temporaries are a block, not two more (T, K, S) arrays.
        for a in range(0, T, POSTERIOR_BLOCK):
            block = log_gamma[a : a + POSTERIOR_BLOCK]
            block -= _logsumexp(block, axis=1)[:, None]
            np.exp(block, out=block)
        gamma = log_gamma.reshape(T, K, S)
        return Posterior(
            log_likelihood=float(log_lik),
            state_posteriors=_readonly(gamma),
            cluster_posteriors=_readonly(gamma.sum(axis=2)),
        )

    def sample(
        self,
        log_emissions,
        n_samples: int,
        *,
        temperature: float = 1.0,
        rng=None,
        engine: Engine = "auto",
    ) -> np.ndarray:
        """Composite-state paths drawn from the posterior by forward filtering, backward sampling.

        One forward pass, then all ``n_samples`` backward draws together.

        Parameters
        ----------
        log_emissions : array, shape (T, K, S)
            ``log p(o_t | state (k, s))`` per frame (nats), T >= 1.
        n_samples : int
            Number of paths (>= 0).
        temperature : float, default 1
            ``tau > 0``. The emissions are tempered by ``1 / tau``: the paths
            are exact draws from ``q_tau(c | O) ∝ P(c) p(O | c) ** (1 / tau)``,
            where ``P(c)`` is the composite prior over state paths (bigram
            scaled by ``grammar_scale``, times ``exp(insertion)`` per cluster
            change). ``tau = 1`` is the posterior
            ``P(c | O)``; ``tau > 1`` flattens the likelihood (a "power
            likelihood", e.g. to discount evidence from strongly
            autocorrelated 60 Hz frames counted as independent), and
            ``tau -> inf`` gives the prior. This is *not* ``P(c | O) ** (1/tau)``:
            the prior is not tempered, so ``tau -> 0`` concentrates on the
            paths of highest ``p(O | c)`` among those with ``P(c) > 0``, not on
            the Viterbi path. ``sample(E, n, temperature=tau)`` equals
            ``sample(E / tau, n)``.
        rng : Generator, int, SeedSequence or None
            Source of randomness (one uniform per sample and frame, drawn as
            ``rng.random((n_samples, T))``).
        engine : {"auto", "numba", "numpy"}
            As in :meth:`viterbi`. Both engines turn the same uniforms into
            the same paths (up to last-bit differences between numpy's and
            numba's ``exp``).

        Returns
        -------
        ndarray of int64, shape (n_samples, T)
            Flat states ``k * S + s``; clusters are ``paths // S``.
        """
        if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or n_samples < 0:
            raise InputError(f"n_samples: expected a non-negative integer, got {n_samples!r}")
        t = temperature
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not np.isfinite(t) or t <= 0:
            raise InputError(f"temperature: expected a finite number > 0, got {t!r}")
        em = self._check_emissions(log_emissions)
        if t != 1:
            em = em / float(t)
        T, K, S = em.shape
        uniforms = as_generator(rng).random((int(n_samples), T))
        log_init, start, trans, exit_, gb = self._kernel_args()
        numba_engine = use_numba(engine)
        if numba_engine:
            log_alpha, log_entry = _ck._forward_numba(log_init, start, trans, exit_, gb, em)
        else:
            log_start, log_trans = self.dense()
            log_alpha = _forward_dense(log_start, log_trans, em.reshape(T, -1)).reshape(T, K, S)
            log_entry = _entry_log_mass(log_alpha, exit_, gb)
        self._raise_if_impossible(_logsumexp(log_alpha[-1].ravel(), axis=0), log_alpha)
        if numba_engine:
            return _ck._ffbs_numba(log_alpha, log_entry, start, trans, exit_, gb, uniforms)
        return _ffbs_numpy(log_alpha, log_entry, start, trans, exit_, gb, uniforms)

    # -- checks ----------------------------------------------------------------

    def _check_emissions(self, log_emissions) -> np.ndarray:
        try:
            em = np.asarray(log_emissions, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"log_emissions: expected a numeric array, got {type(log_emissions).__name__}") from exc
        K, S = self.n_clusters, self.n_sub_states
        if em.ndim != 3 or em.shape[1:] != (K, S):
            raise InputError(f"log_emissions: expected shape (T, {K}, {S}), got {em.shape}")
        if em.shape[0] == 0:
            raise InputError(f"log_emissions: expected at least one frame, got shape {em.shape}")
        bad = np.isnan(em) | (em == np.inf)
        if bad.any():
            t, k, s = (int(i) for i in np.argwhere(bad)[0])
            raise InputError(
                f"log_emissions: expected finite log-likelihoods or -inf, got {em[t, k, s]} "
                f"at frame {t}, state ({k}, {s})"
            )
        dead = ~np.any(em.reshape(em.shape[0], -1) > -np.inf, axis=1)
        if dead.any():
            t = int(np.flatnonzero(dead)[0])
            raise InputError(
                f"log_emissions: frame {t} is impossible in every state (all -inf); "
                "the observation cannot be explained by the model"
            )
        return np.ascontiguousarray(em)

    @staticmethod
    def _raise_if_impossible(log_lik: float, log_alpha: np.ndarray) -> None:
        if log_lik > -np.inf:
            return
        alive = np.any(log_alpha.reshape(log_alpha.shape[0], -1) > -np.inf, axis=1)
        t = int(np.argmin(alive))
        raise InputError(
            f"log_emissions: no composite path reaches frame {t} with non-zero probability "
            "(the states possible there cannot be reached from the earlier frames)"
        )


# ---------------------------------------------------------------------------
# 60 Hz -> 120 Hz


def upsample_path(path, n_frames: int, *, factor: int = 2) -> np.ndarray:
    """Bring a decoded label path from the prosody rate to the motion rate.

    Frame ``i`` of ``path`` covers frames ``factor * i`` ... ``factor * i +
    factor - 1`` of the output (60 Hz -> 120 Hz with ``factor = 2``); the
    result is cut to ``n_frames``, or extended by holding the last label.

    Parameters
    ----------
    path : array of int, shape (T',)
        Labels (clusters or states) at the low rate.
    n_frames : int
        Length of the output (>= 0).
    factor : int, default 2
        Ratio of the two frame rates.

    Returns
    -------
    ndarray of int64, shape (n_frames,)
    """
    p = np.asarray(path)
    if p.ndim != 1 or (p.size and not np.issubdtype(p.dtype, np.integer)):
        raise InputError(f"path: expected a 1-D integer array, got dtype {p.dtype} and shape {p.shape}")
    for name, v, low in (("n_frames", n_frames, 0), ("factor", factor, 1)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low:
            raise InputError(f"{name}: expected an integer >= {low}, got {v!r}")
    if n_frames == 0:
        return np.zeros(0, dtype=np.int64)
    if p.size == 0:
        raise InputError(f"path: expected at least one label to fill {n_frames} frames, got an empty path")
    out = np.repeat(p.astype(np.int64), factor)[:n_frames]
    if out.size < n_frames:
        out = np.concatenate([out, np.full(n_frames - out.size, out[-1], dtype=np.int64)])
    return out


# ---------------------------------------------------------------------------
# helpers


def _as_log_array(name: str, value, *, ndim: int) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a numeric array, got {type(value).__name__}") from exc
    if a.ndim != ndim:
        raise InputError(f"{name}: expected a {ndim}-D array, got shape {a.shape}")
    bad = np.isnan(a) | (a == np.inf)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{name}: expected log probabilities (finite or -inf), got {a[where]} at {where}")
    a.setflags(write=False)
    return a


def _check_sums(name: str, sums: np.ndarray, label: str) -> None:
    """Raise unless every entry of ``sums`` is within _SUM_TOL of one."""
    sums = np.atleast_1d(np.asarray(sums, dtype=np.float64))
    err = np.abs(sums - 1.0)
    if np.any(err > _SUM_TOL):
        where = np.unravel_index(int(np.argmax(err)), sums.shape)
        where = int(where[0]) if len(where) == 1 else tuple(int(i) for i in where)
        raise InputError(f"{name}: {label.format(where)} must sum to 1, got {float(sums[where])!r}")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


