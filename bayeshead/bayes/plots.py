"""A figure of the calibration posterior: one panel per parameter, one interval per emotion.

Drawn on the Agg canvas (no pyplot), so it never touches the user's
matplotlib backend. For trace and pair plots use arviz on
``calibration.idata`` (``az.plot_trace``, ``az.plot_pair``).
"""
from __future__ import annotations

import numpy as np

from bayeshead.evaluation.plots import _EMO_COLORS, _figure, _save

_LABELS = {
    "alpha": "alpha (noise attenuation)",
    "gain_pitch": "gain, pitch",
    "gain_yaw": "gain, yaw",
    "gain_roll": "gain, roll",
    "discrepancy": "discrepancy (relative)",
}


def plot_calibration(calibration, path=None, *, level: float = 0.9, dpi: int = 130):
    """Posterior mean and central ``level`` interval of every parameter per emotion, against the prior's.

    Parameters
    ----------
    calibration : Calibration
    path : path-like, optional
        Written atomically; format from the suffix.
    level : float in (0, 1)
        Interval probability (default 90 %).
    dpi : int

    Returns
    -------
    matplotlib.figure.Figure
        Grey band: the prior's central interval; bar: the posterior's, dot:
        its mean; the title of each panel gives the largest R-hat.
    """
    from bayeshead._errors import InputError

    level = float(level)
    if not 0 < level < 1:
        raise InputError(f"level: expected a probability in (0, 1), got {level}")
    lo, hi = (1 - level) / 2, (1 + level) / 2
    params = calibration.parameters
    summary = calibration.summary()
    prior_q = calibration.prior.quantile([lo, hi])
    fig = _figure((2.6 * len(params), 3.0))
    axes = fig.subplots(1, len(params), sharey=True)
    emotions = list(calibration.emotions)
    for i, (ax, p) in enumerate(zip(np.atleast_1d(axes), params)):
        ax.axvspan(prior_q[0, i], prior_q[1, i], color="0.9", zorder=0, label=f"prior {100 * level:.0f} %")
        rhat = 0.0
        for k, e in enumerate(emotions):
            x = np.asarray(calibration.idata.posterior[p].sel(emotion=e).values).ravel()
            a, b = np.quantile(x, [lo, hi])
            c = _EMO_COLORS.get(e, "C0")
            ax.plot([a, b], [k, k], color=c, lw=3, solid_capstyle="butt")
            ax.plot(x.mean(), k, "o", color="k", ms=4)
            rhat = max(rhat, summary[e][p]["r_hat"])
        if p.startswith("gain"):
            ax.axvline(1.0, color="k", lw=0.6, ls=":")
        ax.set_title(f"{_LABELS.get(p, p)}\nmax R-hat {rhat:.3f}", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    first = np.atleast_1d(axes)[0]
    first.set_yticks(range(len(emotions)), emotions)
    first.set_ylim(-0.7, len(emotions) - 0.3)
    first.legend(loc="lower left", fontsize=7, frameon=False)
    fig.suptitle(
        f"Calibration posterior: mean and {100 * level:.0f} % interval per emotion "
        f"({calibration.n_steps} steps, {calibration.n_burn} burn-in)",
        fontsize=10,
    )
    _save(fig, path, dpi)
    return fig
