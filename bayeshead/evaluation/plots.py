"""Figures of the synthesis and its evaluation (paper Fig. 3, Fig. 4, Table II).

Matplotlib is imported inside the functions and figures are drawn on the
Agg canvas, so importing bayeshead never touches the user's backend.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bayeshead.data.corpus import MOTION_RATE
from bayeshead.geometry.rotations import ANGLE_NAMES

_COLORS = {"pitch": "#1f77b4", "yaw": "#d62728", "roll": "#2ca02c"}
_EMO_COLORS = {"neutral": "#999999", "sadness": "#0072b2", "happiness": "#e69f00", "anger": "#d55e00"}


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path, dpi):
    if path is None:
        return
    from bayeshead._io import atomic_path

    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, dpi=dpi, format=Path(path).suffix.lstrip(".") or "png")


def draw_synthesis(axes, synthesis, *, original=None, title=None) -> None:
    """Fig. 3 on three axes (one per angle): noisy Z, key-points, SQUAD output X."""
    traj = synthesis.trajectory
    t = np.arange(synthesis.angles.shape[0]) / MOTION_RATE
    keys = np.asarray(traj.key_frames)
    for d, ax in enumerate(axes):
        name = ANGLE_NAMES[d]
        c = _COLORS[name]
        if traj.noisy is not None:
            ax.plot(t, traj.noisy[:, d], color=c, lw=0.6, alpha=0.45, label="Z (means + colored noise)")
            ax.plot(t[keys], traj.noisy[keys, d], "o", ms=3.5, mfc="white", mec=c, label="key-points")
        ax.plot(t, synthesis.angles[:, d], color=c, lw=1.8, label="X (SQUAD)")
        if original is not None:
            ax.plot(t[: original.shape[0]], original[: t.size, d], color="k", lw=1.0, ls="--", label="original")
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.25)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=4, frameon=False)
    if title:
        axes[0].set_title(title)


def plot_synthesis(synthesis, path=None, *, original=None, title=None, dpi: int = 130):
    """Paper Fig. 3 for one synthesized sentence; returns the Figure (saved if ``path``)."""
    fig = _figure((8.5, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    draw_synthesis(axes, synthesis, original=original, title=title or f"synthesized head motion ({synthesis.emotion}, alpha={synthesis.alpha:g})")
    _save(fig, path, dpi)
    return fig


def plot_evaluation(evaluation, path=None, *, synthesis=None, original=None, n_clusters_shown: int = 8, dpi: int = 130):
    """Table II bars (model vs baselines), KLDR matrices (Fig. 4) and optionally Fig. 3."""
    rows = 3 if synthesis is not None else 2
    fig = _figure((12, 4.0 * rows))
    gs = fig.add_gridspec(rows, 4)
    ax = fig.add_subplot(gs[0, :2])
    emotions = list(evaluation.emotions)
    x = np.arange(len(emotions))
    series = [("model", "cca_synth", "#333333"), ("mismatched prosody", "cca_baseline", "#9ecae1"), ("bigram walk", "cca_walk", "#fdd0a2")]
    for i, (label, attr, color) in enumerate(series):
        vals = [getattr(evaluation.emotions[e], attr) for e in emotions]
        means = [np.mean(v) for v in vals]
        ses = [np.std(v, ddof=1) / np.sqrt(v.size) if v.size > 1 else 0 for v in vals]
        ax.bar(x + (i - 1) * 0.27, means, 0.27, yerr=ses, color=color, label=label, capsize=3)
    ax.set_xticks(x, emotions)
    ax.set_ylim(0, 1)
    ax.set_ylabel("first canonical correlation\noriginal vs synthesized (± SE)")
    ax.set_title("Held-out sentences (paper Table II)")
    ax.legend(fontsize=8, loc="lower right")
    ax = fig.add_subplot(gs[0, 2:])
    mc_o = np.array([evaluation.emotions[e].stats_original["motion_coefficient"] for e in emotions])
    mc_s = np.array([evaluation.emotions[e].stats_synth["motion_coefficient"] for e in emotions])
    for d, name in enumerate(ANGLE_NAMES):
        ax.plot(x, mc_o[:, d], "o-", color=_COLORS[name], label=f"{name} original")
        ax.plot(x, mc_s[:, d], "s--", color=_COLORS[name], mfc="white", label=f"{name} synthesized")
    ax.set_xticks(x, emotions)
    ax.set_ylabel("motion coefficient (deg)")
    ax.set_title("Activity of original and synthesized motion")
    ax.legend(fontsize=7, ncol=2)
    k_total = evaluation.kldr.shape[0]
    shown = min(n_clusters_shown, k_total)
    sub = gs[1, :].subgridspec(1, shown)
    vmax = np.nanpercentile(evaluation.kldr[:shown], 95) if shown else 1.0
    labels = [e[:3] for e in evaluation.kldr_emotions]
    for k in range(shown):
        ax = fig.add_subplot(sub[0, k])
        im = ax.imshow(evaluation.kldr[k], cmap="gray", vmin=0, vmax=vmax)
        ax.set_title(f"cluster {k}", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, fontsize=7, rotation=90)
        ax.set_yticks(range(len(labels)), labels if k == 0 else [""] * len(labels), fontsize=7)
    fig.colorbar(im, ax=fig.axes[-shown:], shrink=0.8, label="KLDR (nats/frame)")
    if synthesis is not None:
        sub = gs[2, :].subgridspec(3, 1)
        axes = [fig.add_subplot(sub[i, 0]) for i in range(3)]
        draw_synthesis(axes, synthesis, original=original, title=f"One held-out sentence ({synthesis.emotion}): paper Fig. 3")
    _save(fig, path, dpi)
    return fig


def plot_takes(takes, path=None, *, original=None, level: float = 0.9, title=None, dpi: int = 130):
    """All takes of one sentence with their pointwise credible band, one panel per angle."""
    fig = _figure((8.5, 6.0))
    axes = fig.subplots(3, 1, sharex=True)
    t = np.arange(takes.angles.shape[1]) / MOTION_RATE
    lo, hi = takes.band(level) if takes.n_takes > 1 else (takes.angles[0], takes.angles[0])
    for d, ax in enumerate(axes):
        name = ANGLE_NAMES[d]
        c = _COLORS[name]
        ax.fill_between(t, lo[:, d], hi[:, d], color=c, alpha=0.18, lw=0, label=f"{int(level * 100)} % pointwise band")
        for j in range(takes.n_takes):
            ax.plot(t, takes.angles[j, :, d], color=c, lw=0.7, alpha=0.6, label="takes" if j == 0 else None)
        if original is not None:
            ax.plot(t[: original.shape[0]], original[: t.size, d], color="k", lw=1.2, ls="--", label="original")
        ax.set_ylabel(f"{name} (deg)")
        ax.grid(alpha=0.25)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3, frameon=False)
    axes[0].set_title(title or f"{takes.n_takes} takes, {takes.emotion}, mode={takes.mode}")
    _save(fig, path, dpi)
    return fig


def plot_pose_map(pose_map, path=None, *, dpi: int = 130):
    """The monotone map of a model's base pose: recorded against predicted angle, per emotion.

    Parameters
    ----------
    pose_map : MonotonePoseMap or HeadMotionSynthesizer
        A map (:class:`~bayeshead.models.pose_map.MonotonePoseMap`) or a
        fitted synthesizer that has one (``pose_map_``).
    path : path-like, optional
        Written atomically; format from the suffix.
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
        One panel per mapped angle: each emotion's map between its outermost
        knots (it is constant beyond them), and the identity, dashed.
    """
    from bayeshead._errors import InputError

    m = getattr(pose_map, "pose_map_", pose_map)
    if m is None or not hasattr(m, "knots_"):
        raise InputError(f"pose_map: expected a fitted MonotonePoseMap or a synthesizer with one, got {type(pose_map).__name__} without a map")
    fig = _figure((3.2 * len(m.angles), 3.2))
    axes = np.atleast_1d(fig.subplots(1, len(m.angles)))
    for ax, d in zip(axes, m.angles):
        lo, hi = np.inf, -np.inf
        for e in m.emotions_:
            kx, ky = m.knots_[e][d]
            ax.plot(kx, ky, color=_EMO_COLORS.get(e, "C0"), lw=1.4, label=e)
            lo, hi = min(lo, kx[0], ky[0]), max(hi, kx[-1], ky[-1])
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8, ls="--", label="identity")
        ax.set_xlabel(f"predicted {ANGLE_NAMES[d]} (deg)")
        ax.set_ylabel(f"mapped {ANGLE_NAMES[d]} (deg)")
        ax.grid(alpha=0.25)
    axes[0].legend(fontsize=7, frameon=False)
    axes[0].set_title("monotone map of the base pose", fontsize=9)
    _save(fig, path, dpi)
    return fig


_SYSTEM_COLORS = {
    "model": "#222222", "takes": "#7f7f7f", "mismatched_prosody": "#9ecae1", "random_walk": "#fdd0a2",
    "still": "#c7e9c0", "other_recording": "#dadaeb", "ridge": "#fc9272", "recorded": "#3182bd",
}


def plot_protocol(protocol, path=None, *, metrics=None, dpi: int = 130):
    """The evaluation protocol's metrics per emotion, model against the baselines.

    One panel per metric; per emotion a bar per system (mean over sentences,
    or the pooled value) with its standard error (bootstrap for pooled
    metrics). Systems a metric does not apply to are absent.

    Parameters
    ----------
    protocol : ProtocolResult
        ``Evaluation.protocol`` (``evaluate(..., protocol=True)``).
    path : str or Path, optional
        Where to save the figure (format from the suffix; written atomically).
    metrics : sequence of str, optional
        Metrics to draw (default: all of :data:`bayeshead.evaluation.protocol.METRICS`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from bayeshead._errors import InputError
    from bayeshead.evaluation.protocol import METRICS, SYSTEMS, UNITS

    if protocol is None:
        raise InputError("protocol: no protocol results; run evaluate(..., protocol=True)")
    names = list(METRICS if metrics is None else metrics)
    unknown = [m for m in names if m not in METRICS]
    if unknown or not names:
        raise InputError(f"metrics: expected names among {', '.join(METRICS)}, got {names!r}")
    emotions = list(protocol.emotions)
    ncol = min(len(names), 4)
    nrow = -(-len(names) // ncol)
    fig = _figure((3.6 * ncol, 2.9 * nrow + 0.6))
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    x = np.arange(len(emotions))
    for ax, m in zip(axes, names):
        shown = [s for s in SYSTEMS if any(s in protocol.emotions[e].metrics.get(m, {}) for e in emotions)]
        width = 0.8 / max(len(shown), 1)
        for i, s in enumerate(shown):
            ests = [protocol.emotions[e].metrics.get(m, {}).get(s) for e in emotions]
            means = [est.mean if est is not None else np.nan for est in ests]
            ses = [est.se if est is not None and est.se is not None else 0.0 for est in ests]
            ax.bar(x + (i - (len(shown) - 1) / 2) * width, means, width, yerr=ses, color=_SYSTEM_COLORS[s],
                   edgecolor="white", lw=0.4, capsize=1.5, error_kw={"lw": 0.7}, label=s)
        ax.set_xticks(x, [e[:3] for e in emotions])
        ax.set_title(m.replace("_", " ") + (f" ({UNITS[m]})" if UNITS[m] else ""), fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(axis="y", alpha=0.25)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    from matplotlib.patches import Patch

    handles = [Patch(color=_SYSTEM_COLORS[s], label=s) for s in SYSTEMS]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(SYSTEMS), fontsize=8, frameon=False)
    fig.suptitle("Held-out sentences: mean ± SE per emotion (pooled metrics: bootstrap SE)", fontsize=10)
    _save(fig, path, dpi)
    return fig
