"""Dirichlet posteriors of the per-emotion cluster transitions (docs/method/bayes.md).

Row ``k`` of the bigram of emotion ``e`` is a categorical distribution over
the next cluster ``l != k``. With a symmetric Dirichlet(beta) prior on every
allowed entry its posterior is, by conjugacy,

    P(. | k) ~ Dirichlet(beta + counts[e, k, l] for allowed l),

and the initial-cluster distribution likewise is Dirichlet(beta + initial[e]).

*Allowed* entries follow the decoder (:meth:`HeadMotionSynthesizer.support
<bayeshead.synthesis.synthesizer.HeadMotionSynthesizer.support>`): with a
support ``S_e`` (clusters the emotion visited in training) entry ``(k, l)``
is allowed iff ``k in S_e``, ``l in S_e`` and ``l != k``; the initial
distribution lives on ``S_e``. Without a support every off-diagonal entry
is allowed. Entries that are not allowed get concentration 0 and
probability exactly 0. A row with no allowed entry (a cluster outside the
support, or the only cluster of a one-cluster support) is stored as all
zeros: the chain can never be in that row and leave it, so the row is not a
distribution and draws and means return zeros there.

The marginal likelihood of the observed segment sequences is the product
over rows of Dirichlet-multinomial terms *without* the multinomial
coefficient, i.e. the probability of the ordered sequence (Polya urn)::

    log p(seq) = sum_rows [ lnG(a0) - lnG(a0 + n) + sum_l lnG(a_l + c_l) - lnG(a_l) ]

with ``a`` the prior concentrations and ``c`` the counts of the row. The
shared-vs-separate Bayes factor compares these marginal likelihoods for one
bigram per emotion against a single bigram for all emotions.

References
----------
Gelman, Carlin, Stern, Dunson, Vehtari & Rubin (2013), *Bayesian Data
Analysis*, 3rd ed., section 5.3 (Dirichlet-multinomial) and 6.3 (checks).
"""
from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.special import gammaln

from bayeshead._errors import BayesheadError, FileFormatError, InputError
from bayeshead._random import as_generator
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.models.bigram import BigramModel

__all__ = [
    "TransitionPosterior",
    "shared_vs_separate_log_bayes_factor",
    "log_bayes_factor_by_row",
]


# ---------------------------------------------------------------- helpers
def _check_concentration(beta, *, name: str = "prior_concentration") -> float:
    if isinstance(beta, bool) or not isinstance(beta, numbers.Real) or not np.isfinite(beta) or beta <= 0:
        raise InputError(f"{name}: expected a finite number > 0, got {beta!r}")
    return float(beta)


def _allowed(support: np.ndarray) -> np.ndarray:
    """Allowed transitions (..., K, K) of supports (..., K): both ends in the support, off-diagonal."""
    k = support.shape[-1]
    return support[..., :, None] & support[..., None, :] & ~np.eye(k, dtype=bool)


def _log_marginal_rows(counts: np.ndarray, concentration: np.ndarray) -> np.ndarray:
    """log probability of ordered outcomes with the given counts under Dirichlet(concentration).

    Reduces the last axis. Entries with concentration 0 must have count 0
    (callers check); a row with no allowed entry and no count contributes 0.
    """
    a = np.asarray(concentration, dtype=np.float64)
    c = np.asarray(counts, dtype=np.float64)
    pos = a > 0
    safe_a = np.where(pos, a, 1.0)
    per_entry = np.where(pos, gammaln(safe_a + c) - gammaln(safe_a), 0.0).sum(axis=-1)
    a0 = a.sum(axis=-1)
    n = c.sum(axis=-1)
    safe_a0 = np.where(a0 > 0, a0, 1.0)
    return np.where(a0 > 0, gammaln(safe_a0) - gammaln(safe_a0 + n), 0.0) + per_entry


def _dirichlet(concentration: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` independent draws of Dirichlets along the last axis of ``concentration``.

    The standard construction (normalised independent Gamma(a_i) draws, as
    :meth:`numpy.random.Generator.dirichlet` does for one vector), vectorised
    over every row at once. Entries with ``a_i = 0`` are exactly 0; a row with
    no positive entry is all zeros. Shapes ``a < 1`` use Gamma(a) = Gamma(a + 1)
    U**(1/a) in logs and each row is scaled by its largest component before
    leaving the logs: with a small ``beta`` every Gamma draw of a row without
    counts can underflow to 0, which would leave 0/0 instead of a
    distribution. A component below ~1e-308 times the row maximum is still 0
    (its true value is that small).

    Returns
    -------
    ndarray, shape (n,) + concentration.shape
    """
    shape = (int(n),) + concentration.shape
    a = np.broadcast_to(concentration, shape)
    small = (a > 0) & (a < 1)
    g = rng.standard_gamma(np.where(small, a + 1.0, a))
    logx = np.full(shape, -np.inf)
    np.log(g, out=logx, where=g > 0)
    u = rng.random(int(np.count_nonzero(small)))
    logx[small] += np.log1p(-u) / a[small]  # 1 - U in (0, 1]: no log(0)
    top = logx.max(axis=-1, keepdims=True)
    x = np.exp(logx - np.where(np.isfinite(top), top, 0.0))
    total = x.sum(axis=-1, keepdims=True)
    return x / np.where(total > 0, total, 1.0)


def _check_counts(counts, *, name: str = "counts") -> np.ndarray:
    arr = np.asarray(counts)
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(f"{name}: expected an array of shape (E, K, K) with E, K >= 1, got {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise InputError(f"{name}: expected integer counts, got dtype {arr.dtype}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.round(arr)):
        raise InputError(f"{name}: expected non-negative integer counts")
    if np.any(np.diagonal(arr, axis1=1, axis2=2) != 0):
        raise InputError(f"{name}: the diagonal must be zero (consecutive segments differ)")
    return arr.astype(np.int64)


def _check_support_array(support, shape: tuple[int, int], *, name: str = "support") -> np.ndarray:
    arr = np.asarray(support)
    if arr.shape != shape or arr.dtype != bool:
        raise InputError(f"{name}: expected a boolean array of shape {shape}, got {arr.dtype} of shape {arr.shape}")
    return arr.copy()


# ------------------------------------------------------------- estimator
class TransitionPosterior:
    """Dirichlet posterior of every emotion's bigram rows and initial distribution.

    Parameters
    ----------
    prior_concentration : float
        Symmetric Dirichlet concentration ``beta > 0`` on every allowed entry
        (default 0.5, the Jeffreys prior, as the bigram estimates use).

    Attributes
    ----------
    emotions_ : tuple of str
        Emotions seen in ``fit``, in package order (:data:`EMOTIONS`).
    n_clusters_ : int
        K.
    counts_ : ndarray of int64, shape (E, K, K)
        Transition counts (zero diagonal).
    initial_counts_ : ndarray of int64, shape (E, K)
        First-segment counts.
    support_ : ndarray of bool, shape (E, K)
        Clusters each emotion may use (all True without a support).
    concentration_ : ndarray, shape (E, K, K)
        Posterior Dirichlet parameters ``beta + counts`` of row ``k`` on the
        allowed entries, 0 elsewhere (diagonal, outside the support, and every
        entry of a row outside the support).
    initial_concentration_ : ndarray, shape (E, K)
        ``beta + initial_counts`` on the support, 0 elsewhere.
    """

    def __init__(self, prior_concentration: float = 0.5):
        self.prior_concentration = prior_concentration

    # ------------------------------------------------------------------ fit
    def fit(
        self,
        label_sequences: Mapping[str, Sequence],
        *,
        n_clusters: int,
        support: Mapping[str, np.ndarray] | None = None,
    ) -> TransitionPosterior:
        """Posterior from segment-label sequences.

        Parameters
        ----------
        label_sequences : mapping
            ``emotion -> sequence of int arrays`` of segment labels (one array
            per utterance, consecutive labels differ), as for
            :class:`~bayeshead.models.bigram.BigramModel`.
        n_clusters : int
            K.
        support : mapping, optional
            ``emotion -> bool mask (K,)`` of the clusters the emotion may use.
            Every emotion of ``label_sequences`` needs a mask (extra emotions
            are ignored); the sequences must stay inside it.

        Returns
        -------
        self
        """
        beta = _check_concentration(self.prior_concentration)
        counter = BigramModel(pseudo_count=beta).fit(label_sequences, n_clusters=n_clusters)
        emotions = counter.emotions_
        k = counter.n_clusters_
        if support is None:
            mask = np.ones((len(emotions), k), dtype=bool)
        else:
            given = {}
            for key, value in support.items():
                name = normalize_emotion(key, where="support")
                if name in given:
                    raise InputError(f"support: emotion {name!r} given twice (as {key!r})")
                given[name] = value
            rows = []
            for e in emotions:
                if e not in given:
                    raise InputError(
                        f"support: no mask for emotion {e!r}; expected one for each of {', '.join(emotions)}"
                    )
                rows.append(_check_support_array(given[e], (k,), name=f"support[{e!r}]"))
            mask = np.stack(rows)
        self._set(emotions, counter.counts_, counter.initial_counts_, mask)
        return self

    @classmethod
    def from_model(cls, synthesizer, *, prior_concentration: float = 0.5) -> TransitionPosterior:
        """Posterior from a fitted synthesizer's bigram counts, on its decoding support.

        Parameters
        ----------
        synthesizer : HeadMotionSynthesizer
            Fitted; its ``bigram_`` counts and ``support(emotion)`` are used.
        prior_concentration : float
            Dirichlet concentration ``beta``.
        """
        bigram = getattr(synthesizer, "bigram_", None)
        if bigram is None:
            raise BayesheadError(f"{type(synthesizer).__name__}: not fitted yet; call fit(corpus) or load(path)")
        _check_concentration(prior_concentration)
        support = np.stack([np.asarray(synthesizer.support(e), dtype=bool) for e in bigram.emotions_])
        self = cls(prior_concentration)
        self._set(tuple(bigram.emotions_), np.asarray(bigram.counts_), np.asarray(bigram.initial_counts_), support)
        return self

    def _set(self, emotions, counts: np.ndarray, initial: np.ndarray, support: np.ndarray) -> None:
        beta = _check_concentration(self.prior_concentration)
        allowed = _allowed(support)
        for i, e in enumerate(emotions):
            if not support[i].any():
                raise InputError(f"support[{e!r}]: no cluster is supported; expected at least one True entry")
            bad = np.argwhere((counts[i] > 0) & ~allowed[i])
            if bad.size:
                k, l = bad[0].tolist()
                raise InputError(
                    f"support[{e!r}]: the data has transitions {k} -> {l} ({counts[i, k, l]} times) "
                    "outside the support; expected sequences that only use supported clusters"
                )
            bad = np.flatnonzero((initial[i] > 0) & ~support[i])
            if bad.size:
                raise InputError(f"support[{e!r}]: the data starts in cluster {bad[0]}, which is outside the support")
        self.emotions_ = tuple(emotions)
        self.n_clusters_ = int(counts.shape[-1])
        self.counts_ = counts.astype(np.int64, copy=True)
        self.initial_counts_ = initial.astype(np.int64, copy=True)
        self.support_ = support.astype(bool, copy=True)
        self.concentration_ = np.where(allowed, beta + self.counts_, 0.0)
        self.initial_concentration_ = np.where(self.support_, beta + self.initial_counts_, 0.0)

    # ------------------------------------------------------------- queries
    def _check_fitted(self) -> None:
        if not hasattr(self, "concentration_"):
            raise BayesheadError("TransitionPosterior: not fitted yet; call fit(...) or from_model(...) first")

    def _index(self, emotion) -> int:
        self._check_fitted()
        name = normalize_emotion(emotion, where="emotion")
        if name not in self.emotions_:
            raise InputError(f"emotion: {name!r} is not in the posterior; fitted: {', '.join(self.emotions_)}")
        return self.emotions_.index(name)

    @staticmethod
    def _check_n(n) -> int:
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 0:
            raise InputError(f"n: expected a non-negative integer number of draws, got {n!r}")
        return int(n)

    def mean(self, emotion) -> np.ndarray:
        """Posterior mean transition matrix of one emotion, shape (K, K).

        Rows with an allowed entry sum to 1; the other rows are zero.
        """
        i = self._index(emotion)
        a = self.concentration_[i]
        total = a.sum(axis=-1, keepdims=True)
        return a / np.where(total > 0, total, 1.0)

    def initial_mean(self, emotion) -> np.ndarray:
        """Posterior mean of the first-cluster distribution, shape (K,)."""
        i = self._index(emotion)
        a = self.initial_concentration_[i]
        return a / a.sum()

    def sample(self, emotion, n: int, *, rng=None) -> np.ndarray:
        """Draws of the transition matrix of one emotion.

        Parameters
        ----------
        emotion : str
        n : int
            Number of draws.
        rng : Generator, int or None

        Returns
        -------
        ndarray, shape (n, K, K)
            Each row of a supported cluster is a Dirichlet draw and sums to 1;
            the diagonal and entries outside the support are exactly 0, and
            rows without an allowed entry are all zeros.
        """
        i = self._index(emotion)
        return _dirichlet(self.concentration_[i], self._check_n(n), as_generator(rng))

    def sample_initial(self, emotion, n: int, *, rng=None) -> np.ndarray:
        """Draws of the first-cluster distribution, shape (n, K); 0 outside the support."""
        i = self._index(emotion)
        return _dirichlet(self.initial_concentration_[i], self._check_n(n), as_generator(rng))

    def log_marginal_likelihood(self, emotion=None, *, initial: bool = True) -> float:
        """log probability of the fitted segment sequences under the prior (evidence).

        Parameters
        ----------
        emotion : str, optional
            One emotion; by default the sum over all emotions (independent models).
        initial : bool
            Include the first-segment term.

        Returns
        -------
        float
            Natural log of the probability of the ordered sequences (no
            multinomial coefficient), given their first segments when
            ``initial=False``.
        """
        self._check_fitted()
        index = slice(None) if emotion is None else self._index(emotion)
        beta = float(self.prior_concentration)
        prior = np.where(self.concentration_[index] > 0, beta, 0.0)
        total = _log_marginal_rows(self.counts_[index], prior).sum()
        if initial:
            prior0 = np.where(self.initial_concentration_[index] > 0, beta, 0.0)
            total += _log_marginal_rows(self.initial_counts_[index], prior0).sum()
        return float(total)

    # ------------------------------------------------------------- storage
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (for ``np.savez``; load with ``allow_pickle=False``)."""
        self._check_fitted()
        return {
            "emotion_codes": np.array([EMOTIONS.index(e) for e in self.emotions_], dtype=np.int64),
            "prior_concentration": np.array(float(self.prior_concentration)),
            "counts": self.counts_.copy(),
            "initial_counts": self.initial_counts_.copy(),
            "support": self.support_.copy(),
        }

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> TransitionPosterior:
        """Rebuild a fitted posterior from :meth:`to_arrays` output."""
        try:
            codes = np.asarray(arrays["emotion_codes"])
            beta = float(np.asarray(arrays["prior_concentration"]))
            counts = np.asarray(arrays["counts"])
            initial = np.asarray(arrays["initial_counts"])
            support = np.asarray(arrays["support"])
        except KeyError as exc:
            raise FileFormatError(f"transition posterior arrays: missing {exc.args[0]!r}") from None
        except (TypeError, ValueError):
            raise FileFormatError("transition posterior arrays: prior_concentration is not a number") from None
        ok = (
            codes.ndim == 1
            and np.issubdtype(codes.dtype, np.integer)
            and np.all((codes >= 0) & (codes < len(EMOTIONS)))
            and len(set(codes.tolist())) == codes.shape[0]
            and counts.ndim == 3
            and counts.shape[0] == codes.shape[0] >= 1
            and counts.shape[1] == counts.shape[2] >= 1
            and initial.shape == counts.shape[:2]
            and support.shape == counts.shape[:2]
            and support.dtype == bool
            and np.issubdtype(counts.dtype, np.integer)
            and np.issubdtype(initial.dtype, np.integer)
            and np.all(counts >= 0)
            and np.all(initial >= 0)
            and np.all(np.diagonal(counts, axis1=1, axis2=2) == 0)
            and np.isfinite(beta)
            and beta > 0
        )
        if not ok:
            raise FileFormatError("transition posterior arrays: inconsistent shapes, dtypes or values")
        self = cls(prior_concentration=beta)
        try:
            self._set(tuple(EMOTIONS[c] for c in codes.tolist()), counts, initial, support)
        except InputError as exc:
            raise FileFormatError(f"transition posterior arrays: {exc}") from None
        return self


# ---------------------------------------------------------- Bayes factor
def log_bayes_factor_by_row(counts, *, prior_concentration: float = 0.5, support=None) -> np.ndarray:
    """Per-row contributions to the shared-vs-separate log Bayes factor.

    Parameters
    ----------
    counts : array_like of int, shape (E, K, K)
        Transition counts per emotion (zero diagonal), e.g.
        ``TransitionPosterior.counts_`` or ``BigramModel.counts_``.
    prior_concentration : float
        Symmetric Dirichlet concentration ``beta`` of every allowed entry in
        both models.
    support : array_like of bool, shape (E, K), optional
        Clusters each emotion may use. The separate model of emotion ``e``
        puts its prior on the entries allowed by its own support ``S_e`` (as
        the decoder does); the shared model must allow every transition any
        emotion makes, so it uses the union of the supports. Without a
        support both models allow every off-diagonal entry.

    Returns
    -------
    ndarray, shape (K,)
        ``sum_e log p(counts[e, k] | separate) - log p(sum_e counts[e, k] | shared)``
        for each row ``k``: positive values favour separate transition models.

    Notes
    -----
    The two models explain the same ordered sequences, so the multinomial
    coefficients cancel and the Bayes factor is exact. A support derived from
    the same counts (as :meth:`HeadMotionSynthesizer.support` is) favours the
    separate models: each emotion's prior then spends no mass on transitions
    it was never seen to make, which the data chose. Roughly
    ``beta (|U| - |S_e|) log n_k`` nats per row in the emotion's favour
    (``n_k`` the row's counts), so use ``support=None`` for a comparison whose
    priors do not look at the data.
    """
    beta = _check_concentration(prior_concentration)
    c = _check_counts(counts)
    e, k, _ = c.shape
    mask = np.ones((e, k), dtype=bool) if support is None else _check_support_array(support, (e, k))
    allowed = _allowed(mask)
    bad = np.argwhere((c > 0) & ~allowed)
    if bad.size:
        i, a, b = bad[0].tolist()
        raise InputError(
            f"counts: emotion index {i} has {c[i, a, b]} transitions {a} -> {b} outside its support; "
            "expected counts only between supported clusters"
        )
    separate = _log_marginal_rows(c, np.where(allowed, beta, 0.0)).sum(axis=0)
    union = mask.any(axis=0)
    shared = _log_marginal_rows(c.sum(axis=0), np.where(_allowed(union), beta, 0.0))
    return separate - shared


def shared_vs_separate_log_bayes_factor(counts, *, prior_concentration: float = 0.5, support=None) -> float:
    """log Bayes factor of one bigram per emotion against one bigram for all.

    ``log BF = log p(counts | separate per emotion) - log p(summed counts | shared)``
    from Dirichlet-multinomial marginal likelihoods; > 0 favours separate
    models. See :func:`log_bayes_factor_by_row` for the parameters and the
    treatment of supports (the sum of its rows is this value).

    Returns
    -------
    float
        In nats.
    """
    return float(log_bayes_factor_by_row(counts, prior_concentration=prior_concentration, support=support).sum())
