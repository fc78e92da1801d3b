"""Posterior predictive checks of the cluster-transition model (docs/method/bayes.md).

For each emotion, draw ``(theta, pi)`` (transition matrix, first-cluster
distribution) from the :class:`~bayeshead.bayes.transitions.TransitionPosterior`,
simulate one replicated data set per draw with the *observed* number of
segments of every sentence, and compare test statistics of the replicated
and the observed segment-label sequences:

``n_distinct``
    Distinct clusters visited per sentence, averaged over the sentences.
``entropy``
    Entropy (nats) of the pooled transition counts ``C / sum(C)`` (all
    sentences of the emotion, all ``K x K`` entries); 0 without transitions.
``return_rate``
    Fraction of segment triples ``(s_j, s_{j+1}, s_{j+2})`` with
    ``s_{j+2} == s_j`` (immediate returns ``k -> l -> k``, e.g. nods),
    pooled over sentences; 0 when no sentence has three segments.
``chi2``
    Pearson discrepancy of the pooled counts against the drawn matrix,
    ``sum_{k,l} (C_kl - n_k theta_kl)^2 / (n_k theta_kl)`` over entries with
    ``n_k theta_kl > 0``, with ``n_k`` the row totals of the same data set.
    It depends on ``theta``: a realised discrepancy ``T(y, theta)``, computed
    for the observed and the replicated data with the same draw (Gelman,
    Meng & Stern 1996).

The Bayesian p-value of a statistic is ``P(T(y_rep) >= T(y) | y)``,
estimated by the fraction of draws (paired per draw for ``chi2``). Small
values: the observed data have more of the statistic than the model
predicts; values near 1: less. The count statistics are discrete, so ties
count as "at least as large" and the p-values lean slightly towards 1.

The same check applies to the sequences the decoder produces on held-out
sentences (:func:`decoded_label_sequences`): are they plausible under the
transition posterior of the training data?

References
----------
Gelman, Meng & Stern (1996), "Posterior predictive assessment of model
fitness via realized discrepancies", Statistica Sinica 6, 733-807.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from bayeshead._errors import InputError
from bayeshead._random import as_generator
from bayeshead.data.emotions import EMOTIONS, normalize_emotion
from bayeshead.models.segments import segment_labels

if TYPE_CHECKING:  # arviz takes seconds to import; only the check itself needs it
    import arviz

__all__ = [
    "STATISTICS",
    "PPCResult",
    "posterior_predictive_check",
    "simulate_label_sequences",
    "sequence_statistics",
    "decoded_label_sequences",
    "codebook_label_sequences",
]

STATISTICS = ("n_distinct", "entropy", "return_rate", "chi2")
"""Names of the test statistics, in table order."""


# -------------------------------------------------------------- simulation
def _check_n_segments(n_segments) -> np.ndarray:
    arr = np.asarray(n_segments)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)) or np.any(arr < 0):
        raise InputError(
            f"n_segments: expected a 1-D array of non-negative integers, got {arr.dtype} of shape {arr.shape}"
        )
    return arr.astype(np.int64)


def _categorical(cdf: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Index drawn from each row of cumulative weights ``cdf`` (..., K) by uniforms ``u`` (...).

    Scaling ``u`` by the row total keeps the draw inside the row even when
    the cumulative sum ends a rounding error below 1, and entries of zero
    weight are never chosen (their cdf equals the previous one).
    """
    v = u * cdf[..., -1]
    idx = (cdf <= v[..., None]).sum(axis=-1)
    return np.minimum(idx, cdf.shape[-1] - 1)


def simulate_label_sequences(transmat, initial, n_segments, *, rng=None) -> np.ndarray:
    """Simulate segment-label sequences, one data set per parameter draw.

    Parameters
    ----------
    transmat : array_like, shape (D, K, K)
        Transition matrices (rows that can be visited sum to 1).
    initial : array_like, shape (D, K)
        First-cluster distributions.
    n_segments : array_like of int, shape (S,)
        Segments of each sentence (the same for every draw).
    rng : Generator, int or None

    Returns
    -------
    ndarray of int64, shape (D, S, max(n_segments))
        ``out[d, s, :n_segments[s]]`` are the labels of sentence ``s`` in data
        set ``d``; the rest is -1.
    """
    theta = np.asarray(transmat, dtype=np.float64)
    pi = np.asarray(initial, dtype=np.float64)
    if theta.ndim != 3 or theta.shape[1] != theta.shape[2] or pi.shape != theta.shape[:2]:
        raise InputError(
            f"transmat, initial: expected shapes (D, K, K) and (D, K), got {theta.shape} and {pi.shape}"
        )
    lengths = _check_n_segments(n_segments)
    gen = as_generator(rng)
    d, s = theta.shape[0], lengths.shape[0]
    width = int(lengths.max()) if s else 0
    out = np.full((d, s, width), -1, dtype=np.int64)
    if width == 0 or d == 0:
        return out
    u = gen.random((d, s, width))
    active = np.flatnonzero(lengths > 0)
    out[:, active, 0] = _categorical(np.cumsum(pi, axis=-1)[:, None, :], u[:, active, 0])
    cdf = np.cumsum(theta, axis=-1)
    draw = np.arange(d)[:, None]
    # one vectorised step per segment position, over all draws and the sentences still running
    for j in range(1, width):
        active = np.flatnonzero(lengths > j)
        prev = out[:, active, j - 1]
        out[:, active, j] = _categorical(cdf[draw, prev], u[:, active, j])
    return out


# -------------------------------------------------------------- statistics
def _statistics(seq: np.ndarray, n_clusters: int, theta: np.ndarray | None) -> dict[str, np.ndarray]:
    """Test statistics of padded label arrays ``seq`` (D, S, L) -> dict of (D,) arrays.

    ``theta`` (D', K, K), broadcastable against D, is needed for ``chi2``.
    """
    k = n_clusters
    d, s, width = seq.shape
    valid = seq >= 0
    visited = np.zeros((d, s, k + 1), dtype=bool)
    np.put_along_axis(visited, np.where(valid, seq, k), True, axis=-1)
    n_distinct = visited[..., :k].sum(axis=-1).sum(axis=-1) / max(s, 1)

    prev, nxt = seq[..., :-1], seq[..., 1:]
    pair = nxt >= 0
    owner = np.broadcast_to(np.arange(d)[:, None, None], prev.shape)
    flat = (owner[pair] * k + prev[pair]) * k + nxt[pair]
    counts = np.bincount(flat, minlength=d * k * k).reshape(d, k, k)

    # entropy from the sorted counts, so data sets with the same multiset of
    # counts get bit-identical values (ties in the p-value stay ties)
    c = np.sort(counts.reshape(d, -1), axis=-1).astype(np.float64)
    total = c.sum(axis=-1)
    clogc = np.zeros_like(c)
    np.multiply(c, np.log(c, out=np.zeros_like(c), where=c > 0), out=clogc)
    safe_total = np.where(total > 0, total, 1.0)
    entropy = np.where(total > 0, np.log(safe_total) - clogc.sum(axis=-1) / safe_total, 0.0)

    n_triples = int(np.maximum(valid.sum(axis=-1) - 2, 0).sum(axis=-1).max()) if d else 0
    returns = ((seq[..., 2:] == seq[..., :-2]) & (seq[..., 2:] >= 0)).sum(axis=(1, 2))
    stats = {
        "n_distinct": n_distinct,
        "entropy": entropy,
        "return_rate": returns / max(n_triples, 1),
    }
    if theta is not None:
        stats["chi2"] = _chi2(counts, theta)
    return stats


def _chi2(counts: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Pearson discrepancy of counts (D, K, K) against matrices theta (D', K, K), per draw."""
    c = counts.astype(np.float64)
    expected = c.sum(axis=-1, keepdims=True) * theta
    c, expected = np.broadcast_arrays(c, expected)
    term = np.where(c > 0, np.inf, 0.0)  # a count where the draw puts (underflowed) zero mass
    np.divide((c - expected) ** 2, expected, out=term, where=expected > 0)
    return term.sum(axis=(-2, -1))


def _pad(sequences: Sequence[np.ndarray]) -> np.ndarray:
    width = max((len(x) for x in sequences), default=0)
    out = np.full((1, len(sequences), width), -1, dtype=np.int64)
    for i, x in enumerate(sequences):
        out[0, i, : len(x)] = x
    return out


def _check_sequences(seqs, *, where: str, n_clusters: int) -> list[np.ndarray]:
    if isinstance(seqs, np.ndarray) or not isinstance(seqs, Iterable):
        raise InputError(
            f"{where}: expected a sequence of 1-D label arrays (one per sentence), got {type(seqs).__name__}"
        )
    out = []
    for i, seq in enumerate(seqs):
        arr = np.asarray(seq)
        name = f"{where}[{i}]"
        if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
            raise InputError(f"{name}: expected a 1-D array of integer labels, got {arr.dtype} of shape {arr.shape}")
        arr = arr.astype(np.int64)
        if arr.size and (arr.min() < 0 or arr.max() >= n_clusters):
            raise InputError(f"{name}: labels must be in [0, {n_clusters}), got range [{arr.min()}, {arr.max()}]")
        if np.any(arr[1:] == arr[:-1]):
            raise InputError(
                f"{name}: consecutive labels repeat; expected segment labels (one per run), not frame labels"
            )
        out.append(arr)
    if not out:
        raise InputError(f"{where}: no sentences; expected at least one label sequence")
    return out


def sequence_statistics(sequences: Sequence, *, n_clusters: int, transmat=None) -> dict[str, float]:
    """The test statistics of one data set of segment-label sequences.

    Parameters
    ----------
    sequences : sequence of int arrays
        Segment labels of each sentence (consecutive labels differ).
    n_clusters : int
        K.
    transmat : array_like, shape (K, K), optional
        Transition matrix for ``chi2`` (omitted without it).

    Returns
    -------
    dict
        ``statistic -> value`` for the names in :data:`STATISTICS`.
    """
    seqs = _check_sequences(sequences, where="sequences", n_clusters=int(n_clusters))
    theta = None
    if transmat is not None:
        theta = np.asarray(transmat, dtype=np.float64)
        if theta.shape != (n_clusters, n_clusters):
            raise InputError(f"transmat: expected shape ({n_clusters}, {n_clusters}), got {theta.shape}")
        theta = theta[None]
    stats = _statistics(_pad(seqs), int(n_clusters), theta)
    return {name: float(v[0]) for name, v in stats.items()}


# ------------------------------------------------------------------ check
@dataclasses.dataclass(frozen=True, eq=False)
class PPCResult:
    """Outcome of :func:`posterior_predictive_check`.

    Attributes
    ----------
    idata : arviz.InferenceData
        ``posterior_predictive``: the statistics of the replicated data,
        dims (chain=1, draw, emotion), one variable per name in
        :data:`STATISTICS`, plus ``chi2_excess = T(y_rep, theta) - T(y, theta)``.
        ``observed_data``: ``n_distinct``, ``entropy``, ``return_rate`` of the
        observed data and ``chi2_excess`` (0), dims (emotion,).
        ``posterior``: ``chi2``, the realised discrepancy ``T(y, theta)`` of
        the observed data for each draw (a posterior quantity, as it depends
        on theta). ``constant_data``: ``n_sentences``, ``n_segments`` per
        emotion. ``az.plot_bpv(idata, kind="t_stat", t_stat="mean",
        flatten=[])`` draws one panel per statistic and emotion (arviz's bpv
        there is the lower tail ``P(T_rep <= T)``).
    p_values : dict
        ``p_values[emotion][statistic] = P(T(y_rep) >= T(y) | y)``.
    n_draws : int
    """

    idata: "arviz.InferenceData"
    p_values: dict
    n_draws: int

    @property
    def emotions(self) -> tuple[str, ...]:
        return tuple(self.p_values)

    def table(self) -> str:
        """The p-values as a compact text table (rows: emotions, columns: statistics)."""
        head = f"{'emotion':<10}" + "".join(f"{name:>12}" for name in STATISTICS)
        lines = [f"posterior predictive p-values P(T(y_rep) >= T(y)), {self.n_draws} draws", head]
        for emotion, row in self.p_values.items():
            lines.append(f"{emotion:<10}" + "".join(f"{row[name]:>12.3f}" for name in STATISTICS))
        return "\n".join(lines)


def _check_n_draws(n_draws) -> int:
    if isinstance(n_draws, bool) or not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
        raise InputError(f"n_draws: expected a positive integer, got {n_draws!r}")
    return int(n_draws)


def _check_against_posterior(seqs, conc: np.ndarray, init_conc: np.ndarray, emotion: str) -> None:
    """Observed sequences must have positive prior probability under the posterior."""
    for i, seq in enumerate(seqs):
        if seq.size and init_conc[seq[0]] == 0:
            raise InputError(
                f"observed[{emotion!r}][{i}]: starts in cluster {seq[0]}, outside the posterior's support; "
                "expected sequences the model can produce"
            )
        bad = np.flatnonzero(conc[seq[:-1], seq[1:]] == 0)
        if bad.size:
            j = bad[0]
            raise InputError(
                f"observed[{emotion!r}][{i}]: transition {seq[j]} -> {seq[j + 1]} has probability 0 under the "
                "posterior (outside the support); expected sequences the model can produce"
            )


def posterior_predictive_check(
    posterior, observed: Mapping[str, Sequence], *, n_draws: int = 1000, rng=None
) -> PPCResult:
    """Bayesian p-values of the transition model for observed segment-label sequences.

    Parameters
    ----------
    posterior : TransitionPosterior
        Fitted (e.g. :meth:`TransitionPosterior.from_model`).
    observed : mapping
        ``emotion -> sequence of int arrays`` of segment labels: the training
        sequences, or the decoder's output on held-out sentences
        (:func:`decoded_label_sequences`). Every emotion must be in the
        posterior, and every sequence must be possible under it.
    n_draws : int
        Posterior draws, each giving one replicated data set.
    rng : Generator, int or None
        Each emotion gets its own child stream, so its result does not depend
        on which other emotions are checked.

    Returns
    -------
    PPCResult
    """
    import xarray as xr

    posterior._check_fitted()
    n = _check_n_draws(n_draws)
    k = posterior.n_clusters_
    by_emotion = {}
    for key, seqs in observed.items():
        emotion = normalize_emotion(key, where="observed")
        if emotion in by_emotion:
            raise InputError(f"observed: emotion {emotion!r} given twice (as {key!r})")
        if emotion not in posterior.emotions_:
            raise InputError(
                f"observed: emotion {emotion!r} is not in the posterior; fitted: {', '.join(posterior.emotions_)}"
            )
        by_emotion[emotion] = _check_sequences(seqs, where=f"observed[{emotion!r}]", n_clusters=k)
    if not by_emotion:
        raise InputError("observed: expected at least one emotion, got an empty mapping")
    emotions = tuple(e for e in EMOTIONS if e in by_emotion)
    streams = as_generator(rng).spawn(len(EMOTIONS))

    rep = {name: np.zeros((n, len(emotions))) for name in STATISTICS}
    obs = {name: np.zeros(len(emotions)) for name in STATISTICS if name != "chi2"}
    realised = np.zeros((n, len(emotions)))
    p_values: dict[str, dict[str, float]] = {}
    n_sentences, n_segments = [], []
    for j, emotion in enumerate(emotions):
        seqs = by_emotion[emotion]
        i = posterior.emotions_.index(emotion)
        _check_against_posterior(seqs, posterior.concentration_[i], posterior.initial_concentration_[i], emotion)
        gen = streams[EMOTIONS.index(emotion)]
        theta = posterior.sample(emotion, n, rng=gen)
        pi = posterior.sample_initial(emotion, n, rng=gen)
        lengths = np.array([len(x) for x in seqs], dtype=np.int64)
        rep_stats = _statistics(simulate_label_sequences(theta, pi, lengths, rng=gen), k, theta)
        obs_stats = _statistics(_pad(seqs), k, theta)
        row = {}
        for name in STATISTICS:
            rep[name][:, j] = rep_stats[name]
            if name == "chi2":
                realised[:, j] = obs_stats[name]
            else:
                obs[name][j] = obs_stats[name][0]
            row[name] = float(np.mean(rep_stats[name] >= obs_stats[name]))
        p_values[emotion] = row
        n_sentences.append(len(seqs))
        n_segments.append(int(lengths.sum()))

    coords = {"chain": [0], "draw": np.arange(n), "emotion": list(emotions)}
    dims = ("chain", "draw", "emotion")
    pp = {name: (dims, rep[name][None]) for name in STATISTICS}
    pp["chi2_excess"] = (dims, (rep["chi2"] - realised)[None])
    od = {name: (("emotion",), v) for name, v in obs.items()}
    od["chi2_excess"] = (("emotion",), np.zeros(len(emotions)))
    import arviz as az

    idata = az.InferenceData(
        posterior=xr.Dataset({"chi2": (dims, realised[None])}, coords=coords),
        posterior_predictive=xr.Dataset(pp, coords=coords),
        observed_data=xr.Dataset(od, coords={"emotion": list(emotions)}),
        constant_data=xr.Dataset(
            {
                "n_sentences": (("emotion",), np.array(n_sentences, dtype=np.int64)),
                "n_segments": (("emotion",), np.array(n_segments, dtype=np.int64)),
            },
            coords={"emotion": list(emotions)},
        ),
    )
    return PPCResult(idata=idata, p_values=p_values, n_draws=n)


# ----------------------------------------------------------------- decoder
def decoded_label_sequences(synthesizer, utterances: Iterable) -> dict[str, list[np.ndarray]]:
    """Segment labels of the decoder's MAP cluster path for each utterance.

    Parameters
    ----------
    synthesizer : HeadMotionSynthesizer
        Fitted.
    utterances : iterable of Utterance
        With prosody (e.g. the held-out part of ``Corpus.split``); each is
        decoded with its own emotion and speaker.

    Returns
    -------
    dict
        ``emotion -> list of int64 arrays`` (run-length-encoded 60 Hz paths),
        emotions in package order, utterances in input order.
    """
    out: dict[str, list[np.ndarray]] = {}
    for u in utterances:
        if not u.has_prosody:
            raise InputError(f"utterance {u.utterance_id}: has no prosody to decode; import it with audio")
        path = synthesizer.decode(u.prosody, u.emotion, speaker=u.speaker).clusters
        out.setdefault(u.emotion, []).append(segment_labels(path).labels)
    return {e: out[e] for e in EMOTIONS if e in out}


def codebook_label_sequences(synthesizer, utterances: Iterable) -> dict[str, list[np.ndarray]]:
    """Segment labels of the recorded head motion under the synthesizer's codebook.

    Every 120 Hz frame gets its nearest codeword (squared Euclidean distance
    in degrees, lowest index on ties, as
    :meth:`~bayeshead.models.vq.LBGQuantizer.predict`), the labels are
    brought to 60 Hz and trimmed to the prosody length as in
    :meth:`HeadMotionSynthesizer.fit`, then run-length encoded. On the
    training utterances these are the sequences the bigram counted.

    Parameters
    ----------
    synthesizer : HeadMotionSynthesizer
        Fitted (``means_`` is the codebook).
    utterances : iterable of Utterance

    Returns
    -------
    dict
        ``emotion -> list of int64 arrays``, emotions in package order.
    """
    return synthesizer.label_sequences(utterances)
