"""HMM training: bayeshead's batched Baum-Welch against hmmlearn's GMMHMM on the same segment sets.

bayeshead: ``ClusterHMMSet().fit(groups, n_clusters=16)`` on the segment sets
of a corpus of the paper's size, timed end to end (time split,
single-Gaussian stage, mixing up, full-mixture stage, for all models).

hmmlearn: one ``GMMHMM`` per model that bayeshead trained (own and pooled
models, the same usable segments of at least S frames), fitted with
``fit(X, lengths)`` from *bayeshead's* full-mixture starting point (the
result of its single-Gaussian stage and mix-up, computed once and handed to
hmmlearn for free, so the comparison is conservative for bayeshead). The
model is the same:

- bayeshead's HMMs must leave through the last state with a learned exit
  probability. hmmlearn has no exit, so each segment gets one dummy frame
  appended (far from the data) and an absorbing state E (entered only from
  the last real state) emits it; E's parameters are reset after every
  M-step, so the transition into E *is* the exit probability and the
  log-likelihood differs from bayeshead's by the constant ``log b_E(dummy)``
  per segment, which is subtracted;
- left-to-right topology: ``init_params=""``, zeros in ``startprob_`` and
  ``transmat_`` stay zero under Baum-Welch;
- bayeshead adds ``reg_covar * I`` to every covariance at every M-step;
  the subclass does the same after hmmlearn's maximum-likelihood update;
- stopping rule: bayeshead stops when the total log-likelihood improves by
  less than ``tol`` per frame, hmmlearn's ConvergenceMonitor when the
  *total* log-likelihood improves by less than its ``tol``: so
  ``tol_hmmlearn = tol * n_frames`` per model, and ``n_iter = max_iter``.

hmmlearn runs a Python loop over segments (the median segment has a few
frames) and takes minutes to hours at this size, so in the full run it fits
a random subset of the models within a time budget and the rest of its time
is extrapolated at its measured cost per (segment x EM iteration), using
bayeshead's iteration count of each remaining model (both stop by the same
rule from the same start). The log-likelihood comparison uses only models
fitted by both.
"""
from __future__ import annotations

import logging
import time
import warnings

import numpy as np

from _common import Context, Section, at_most
from _corpus import PAPER_SENTENCES_PER_EMOTION, paper_corpus, segment_groups

from bayeshead.models import _baum_welch as bw
from bayeshead.models.cluster_hmm import ClusterHMMSet

FAR = 1.0e3
"""Position of the dummy exit frame in every feature (the data are z-scores)."""


def _hmmlearn_class():
    from hmmlearn.hmm import GMMHMM

    class ExitGMMHMM(GMMHMM):
        """GMMHMM with a given start, bayeshead's covariance floor and a frozen absorbing exit state.

        Set ``_reg`` (reg_covar) and ``_n_real`` (S) after construction.
        """

        def _init(self, X, lengths=None):
            # GMMHMM._init runs k-means unconditionally in 0.3.x, even with init_params="".
            self._check_and_set_n_features(X)
            self._init_covar_priors()
            self._fix_priors_shape()

        def _do_mstep(self, stats):
            super()._do_mstep(stats)
            s, d = self._n_real, self.n_features
            self.covars_[:s] += self._reg * np.eye(d)
            self.weights_[s] = 1.0 / self.n_mix
            self.means_[s] = FAR
            self.covars_[s] = np.eye(d)
            self.transmat_[s] = 0.0
            self.transmat_[s, s] = 1.0

    return ExitGMMHMM


def _exit_frame_log_density(n_features: int) -> float:
    # E's M components are identical N(FAR, I) with weights 1/M: density of FAR is N(0; 0, I)
    return -0.5 * n_features * np.log(2.0 * np.pi)


def fit_hmmlearn(segments, start: "bw._HMMParams", *, max_iter: int, tol: float, reg_covar: float, implementation: str):
    """Fit one hmmlearn model from ``start``; (seconds, log-likelihood with exit, iterations, converged)."""
    cls = _hmmlearn_class()
    s, m = start.weights.shape
    d = start.means.shape[-1]
    n_frames = sum(a.shape[0] for a in segments)
    h = cls(
        n_components=s + 1,
        n_mix=m,
        covariance_type="full",
        n_iter=max_iter,
        tol=tol * n_frames,
        init_params="",
        params="stmcw",
        implementation=implementation,
    )
    h._reg, h._n_real = reg_covar, s
    A = np.zeros((s + 1, s + 1))
    A[:s, :s] = np.exp(start.log_trans)
    A[:s, s] = np.exp(start.log_exit)
    A[s, s] = 1.0
    h.startprob_ = np.append(np.exp(start.log_start), 0.0)
    h.transmat_ = A
    h.weights_ = np.vstack([start.weights, np.full(m, 1.0 / m)])
    h.means_ = np.concatenate([start.means, np.full((1, m, d), FAR)])
    h.covars_ = np.concatenate([start.covs, np.broadcast_to(np.eye(d), (1, m, d, d))])
    X = np.concatenate([np.vstack([a, np.full((1, d), FAR)]) for a in segments])
    lengths = [a.shape[0] + 1 for a in segments]
    t0 = time.perf_counter()
    h.fit(X, lengths)
    seconds = time.perf_counter() - t0
    ll = h.score(X, lengths) - len(segments) * _exit_frame_log_density(d)
    return seconds, float(ll), int(h.monitor_.iter), bool(h.monitor_.converged and h.monitor_.iter < max_iter)


def _jobs(model: ClusterHMMSet, groups: dict):
    """The models bayeshead trained, from its fitted ``fallback_``: (name, usable segments, cell served)."""
    s = int(model.n_states)
    usable = {key: [a for a in segs if a.shape[0] >= s] for key, segs in groups.items()}
    jobs = []
    for k in range(model.n_clusters_):
        for i, e in enumerate(model.emotions_):
            if model.fallback_[i, k] == 0:
                jobs.append((f"({e}, {k})", usable[(e, k)], (i, k)))
        served = np.flatnonzero(model.fallback_[:, k] == 1)
        if served.size:
            pooled = [a for e in model.emotions_ for a in usable.get((e, k), [])]
            jobs.append((f"(pooled, {k})", pooled, (int(served[0]), k)))
    return jobs


def _starts(model: ClusterHMMSet, datasets, names):
    """bayeshead's starting point of the full-mixture stage: time split, single-Gaussian EM, mix-up."""
    s, m, ct, reg = int(model.n_states), int(model.n_mixtures), model.covariance_type, float(model.reg_covar)
    em = dict(covariance_type=ct, tol=float(model.tol), reg_covar=reg)
    with bw._torch_single_thread():
        single = [bw._time_split_init(d, n_states=s, n_mixtures=1, covariance_type=ct, reg_covar=reg) for d in datasets]
        first = bw._baum_welch(datasets, single, names, max_iter=int(model.init_iter), **em)
        mixed = [bw._mix_up(d, f.params, n_mixtures=m, covariance_type=ct, reg_covar=reg) for d, f in zip(datasets, first)]
    return first, mixed


def run(ctx: Context, *, budget: float | None = None, implementation: str = "scaling") -> Section:
    from threadpoolctl import threadpool_limits

    # One BLAS thread for both contenders: hmmlearn's per-segment 6 x 6 triangular solves
    # were measured 20-200x slower with OpenBLAS's 2 threads on a busy 2-core machine,
    # bayeshead's fit is indifferent (its torch part runs on one thread anyway).
    with threadpool_limits(limits=1, user_api="blas"):
        section = _run(ctx, budget=budget, implementation=implementation)
    section.details["blas_threads"] = 1
    return section


def _run(ctx: Context, *, budget: float | None, implementation: str) -> Section:
    n_per = 4 if ctx.quick else PAPER_SENTENCES_PER_EMOTION
    if budget is None:
        budget = 1.0 if ctx.quick else 240.0
    # quick mode only checks that the code runs: a few EM iterations
    settings = dict(max_iter=4, init_iter=2) if ctx.quick else {}
    t_all = time.perf_counter()
    corpus = paper_corpus(n_per, seed=ctx.seed)
    ts = segment_groups(corpus, rng=ctx.seed)
    ctx.log(f"  {len(corpus)} sentences, {ts.n_segments} segments, {ts.n_frames} frames; LBG {ts.lbg_seconds:.1f} s")

    model = ClusterHMMSet(**settings)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.fit(ts.groups, n_clusters=ts.n_clusters)
    t_ours = time.perf_counter() - t0
    ctx.log(f"  bayeshead ClusterHMMSet.fit: {t_ours:.2f} s")

    jobs = _jobs(model, ts.groups)
    names, datasets, cells = zip(*jobs)
    t0 = time.perf_counter()
    first, mixed = _starts(model, list(datasets), list(names))
    t_start = time.perf_counter() - t0
    ours_iters = np.array([model.n_iter_[c] - f.n_iter for c, f in zip(cells, first)])
    ours_ll = np.array([model.log_likelihood_[c] for c in cells])
    n_frames = np.array([sum(a.shape[0] for a in d) for d in datasets])
    n_segs = np.array([len(d) for d in datasets])

    logging.getLogger("hmmlearn").setLevel(logging.ERROR)  # "not converging" chatter from float noise
    order = np.random.default_rng(ctx.seed).permutation(len(jobs))
    done = []  # (job index, seconds, ll, iterations, converged)
    t_hmm0 = time.perf_counter()
    for j in order:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sec, ll, it, conv = fit_hmmlearn(
                datasets[j], mixed[j], max_iter=int(model.max_iter), tol=float(model.tol),
                reg_covar=float(model.reg_covar), implementation=implementation,
            )
        done.append((int(j), sec, ll, it, conv))
        if time.perf_counter() - t_hmm0 > budget:
            break
    idx = np.array([d[0] for d in done])
    t_done = np.array([d[1] for d in done])
    ll_h = np.array([d[2] for d in done])
    it_h = np.array([d[3] for d in done])
    rest = np.setdiff1d(np.arange(len(jobs)), idx)
    # cost per (segment x EM iteration): hmmlearn's E-step is a Python loop over segments
    rate = t_done.sum() / max(float((it_h * n_segs[idx]).sum()), 1.0)
    t_hmm = float(t_done.sum() + rate * (ours_iters[rest] * n_segs[rest]).sum())
    complete = rest.size == 0

    # bayeshead's full-mixture stage on the same subset from the same start (same-work comparison)
    sub = list(idx)
    t0 = time.perf_counter()
    with bw._torch_single_thread():
        bw._baum_welch(
            [datasets[j] for j in sub], [mixed[j] for j in sub], [names[j] for j in sub],
            covariance_type=model.covariance_type, max_iter=int(model.max_iter), tol=float(model.tol),
            reg_covar=float(model.reg_covar),
        )
    t_ours_sub = time.perf_counter() - t0

    llpf_ours = float(ours_ll[idx].sum() / n_frames[idx].sum())
    llpf_h = float(ll_h.sum() / n_frames[idx].sum())
    rel = abs(llpf_ours - llpf_h) / abs(llpf_h) * 100.0
    note = "" if complete else f"hmmlearn fitted {idx.size} of {len(jobs)} models in the budget; the rest extrapolated"
    targets = [
        at_most(f"HMM training ({len(corpus)} sentences): bayeshead / hmmlearn wall time", t_ours / t_hmm, 1.0, "x", note),
        at_most(
            "HMM training: log-likelihood per frame, |bayeshead - hmmlearn| / |hmmlearn|", rel, 1.0, "%",
            f"on the {idx.size} models both fitted",
        ),
    ]
    details = {
        "sentences": len(corpus),
        "segments": ts.n_segments,
        "frames": ts.n_frames,
        "usable_segments_trained": int(n_segs.sum()),
        "models_trained": len(jobs),
        "fallback_counts": np.bincount(model.fallback_.ravel(), minlength=3).tolist(),
        "lbg_seconds": ts.lbg_seconds,
        "bayeshead_fit_seconds": t_ours,
        "bayeshead_start_seconds": t_start,
        "hmmlearn_implementation": implementation,
        "hmmlearn_budget_seconds": budget,
        "hmmlearn_models_fitted": int(idx.size),
        "hmmlearn_seconds_fitted": float(t_done.sum()),
        "hmmlearn_seconds_total": t_hmm,
        "hmmlearn_total_extrapolated": not complete,
        "hmmlearn_seconds_per_segment_iteration": rate,
        "same_start_subset": {
            "models": int(idx.size),
            "bayeshead_full_mixture_stage_seconds": t_ours_sub,
            "hmmlearn_seconds": float(t_done.sum()),
            "ratio": t_ours_sub / float(t_done.sum()),
        },
        "iterations_subset": {
            "bayeshead_median": float(np.median(ours_iters[idx])),
            "hmmlearn_median": float(np.median(it_h)),
            "bayeshead_max": int(ours_iters[idx].max()),
            "hmmlearn_max": int(it_h.max()),
        },
        "log_likelihood_per_frame": {"bayeshead": llpf_ours, "hmmlearn": llpf_h, "relative_difference_percent": rel},
        "bayeshead_log_likelihood_per_frame_all_models": float(ours_ll.sum() / n_frames.sum()),
        "section_wall_seconds": time.perf_counter() - t_all,
    }
    return Section("hmm_training", targets, details)
