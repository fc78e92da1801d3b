"""A figure of the Table I statistics: emotions side by side, and the LDA confusion matrix.

The figure is built on :class:`matplotlib.figure.Figure` directly (no pyplot,
no global backend change), so importing or calling this never touches the
user's interactive matplotlib state; saving renders through Agg.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from bayeshead._io import atomic_path
from bayeshead.geometry.rotations import ANGLE_NAMES

# Colour-blind safe (Okabe-Ito), one per emotion in EMOTIONS order.
_EMOTION_COLOURS = {
    "neutral": "#999999",
    "sadness": "#0072B2",
    "happiness": "#E69F00",
    "anger": "#D55E00",
}


def _grouped_bars(ax, table, attr: str, err_attr: str, ylabel: str, title: str) -> None:
    emos = table.emotions
    width = 0.8 / max(len(emos), 1)
    x = np.arange(len(ANGLE_NAMES))
    for k, e in enumerate(emos):
        row = table.rows[e]
        ax.bar(
            x + (k - (len(emos) - 1) / 2) * width,
            np.nan_to_num(np.asarray(getattr(row, attr), dtype=float)),
            width,
            yerr=np.nan_to_num(np.asarray(getattr(row, err_attr), dtype=float)),
            capsize=2,
            color=_EMOTION_COLOURS.get(e, "C0"),
            label=e,
        )
    ax.set_xticks(x, ANGLE_NAMES)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)


def _emotion_bars(ax, table, values, errors, ylabel: str, title: str) -> None:
    emos = table.emotions
    ax.bar(
        np.arange(len(emos)),
        np.nan_to_num(np.asarray(values, dtype=float)),
        yerr=None if errors is None else np.nan_to_num(np.asarray(errors, dtype=float)),
        capsize=3,
        color=[_EMOTION_COLOURS.get(e, "C0") for e in emos],
    )
    for k, v in enumerate(np.asarray(values, dtype=float)):
        if not np.isfinite(v):
            ax.text(k, 0, "n/a", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(np.arange(len(emos)), emos, rotation=20)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)


def plot_table_one(table, path=None, *, dpi: int = 150):
    """Plot the per-emotion statistics of a :class:`~bayeshead.analysis.table.TableOne`.

    Panels: motion coefficient per angle (error bars: jackknife standard
    error over sentences), mean range per angle (+- std over sentences),
    velocity magnitude (mean +- std over frames), first canonical
    correlation head-prosody (mean +- std over sentences), LDA recognition
    per emotion (with chance level), and the LDA confusion matrix (row
    fractions).

    Parameters
    ----------
    table : TableOne
    path : path-like, optional
        Where to save the figure (format from the suffix, e.g. ``.png``,
        ``.pdf``, ``.svg``); written atomically.
    dpi : int
        Resolution of raster output.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 7.5), layout="constrained")
    axs = fig.subplots(2, 3)
    emos = table.emotions
    rows = [table.rows[e] for e in emos]

    _grouped_bars(axs[0, 0], table, "motion_coefficient", "motion_coefficient_se", "degrees",
                  "Motion coefficient (\u00b1 jackknife SE)")
    _grouped_bars(axs[0, 1], table, "range", "range_std", "degrees", "Mean range (\u00b1 std over sentences)")
    handles, labels = axs[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=max(len(labels), 1), frameon=False, fontsize=9)
    _emotion_bars(axs[0, 2], table, [r.velocity_mean for r in rows], [r.velocity_std for r in rows],
                  "deg/s", "Velocity magnitude (mean \u00b1 std over frames)")
    _emotion_bars(axs[1, 0], table, [r.cca_mean for r in rows], [r.cca_std for r in rows],
                  "first canonical correlation", "Head motion vs prosody (\u00b1 std over sentences)")
    if not any(np.isfinite(r.cca_mean) for r in rows):
        axs[1, 0].text(0.5, 0.5, "no prosody", ha="center", va="center", transform=axs[1, 0].transAxes)
    axs[1, 0].set_ylim(0, 1)

    d = table.discriminant
    rec = [100 * float(d.recognition[d.labels.index(e)]) for e in emos]
    _emotion_bars(axs[1, 1], table, rec, None, "% recognised",
                  f"LDA leave-one-out (average {100 * d.average:.1f} %)" if np.isfinite(d.average)
                  else "LDA leave-one-out (undefined)")
    if d.labels:
        chance = 100 / len(d.labels)
        axs[1, 1].axhline(chance, color="k", lw=0.8, ls="--")
        axs[1, 1].annotate("chance", (1.0, chance), xycoords=("axes fraction", "data"), xytext=(-2, 2),
                           textcoords="offset points", ha="right", va="bottom", fontsize=8)
    axs[1, 1].set_ylim(0, 100)

    ax = axs[1, 2]
    conf = np.asarray(d.confusion, dtype=float)
    totals = conf.sum(axis=1, keepdims=True)
    frac = np.full_like(conf, np.nan)
    np.divide(conf, totals, out=frac, where=np.isfinite(totals) & (totals > 0))
    im = ax.imshow(np.ma.masked_invalid(frac), vmin=0, vmax=1, cmap="Blues")
    for i in range(conf.shape[0]):
        for j in range(conf.shape[1]):
            if np.isfinite(conf[i, j]):
                ax.text(j, i, f"{conf[i, j]:.0f}", ha="center", va="center",
                        color="white" if frac[i, j] > 0.6 else "black", fontsize=9)
    ax.set_xticks(np.arange(len(d.labels)), d.labels, rotation=20)
    ax.set_yticks(np.arange(len(d.labels)), d.labels)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title("LDA confusion (counts; colour: row fraction)", fontsize=10)
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"Rigid head motion per emotion: {table.corpus_name}")

    if path is not None:
        path = Path(path)
        fmt = path.suffix.lstrip(".").lower() or "png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi)
    return fig
