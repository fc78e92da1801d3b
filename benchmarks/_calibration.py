"""Calibration: cost of one synthetic-likelihood evaluation, and time to a converged posterior.

``bayeshead.bayes.calibration.calibrate(model, corpus, emotions=[e], ...)``
(DESIGN.md §6b) runs emcee on theta = (alpha, gains) of one emotion of the
demo model, with its default ensemble (32 walkers, 2000 steps, 20
replicates). The target is the wall time until every parameter has bulk
ESS >= 400 and R-hat <= 1.01: when the default run falls short, the run is
repeated with twice the steps (up to 3 tries) and the time of the run that
converged is reported (the note says which). The likelihood cost is the
calibration's own ``seconds_per_likelihood``; DESIGN.md asks for
"milliseconds", read here as <= 10 ms.

When the calibration module is not importable the targets are recorded as
not measured (``measured: null``), with the reason.
"""
from __future__ import annotations

import math
import time
import warnings

from _common import Context, Section, at_most
from _corpus import shared_demo_model

EMOTION = "happiness"
ESS_MIN = 400.0
RHAT_MAX = 1.01
SECONDS_MAX = 60.0
LIKELIHOOD_MS_MAX = 10.0


def _diagnostics(summary, emotion: str) -> dict[str, dict]:
    """``param -> {r_hat, ess_bulk, ...}`` from ``Calibration.summary()`` (dict, or anything with to_dict)."""
    if hasattr(summary, "to_dict") and not isinstance(summary, dict):
        summary = summary.to_dict()
    per = summary.get(emotion, summary) if isinstance(summary, dict) else {}
    return {str(p): dict(v) for p, v in per.items() if isinstance(v, dict)}


def _n_parameters() -> int:
    """Dimension of the default prior (emcee needs at least twice as many walkers)."""
    try:
        from bayeshead.bayes.calibration import Prior

        return int(Prior().ndim)
    except (ImportError, AttributeError, TypeError):
        return 4


def _converged(diag: dict[str, dict]) -> tuple[bool, float, float]:
    rhat = max(float(v.get("r_hat", math.nan)) for v in diag.values())
    ess = min(float(v.get("ess_bulk", math.nan)) for v in diag.values())
    return bool(rhat <= RHAT_MAX and ess >= ESS_MIN), rhat, ess


def run(ctx: Context) -> Section:
    try:
        from bayeshead.bayes.calibration import calibrate
    except Exception as exc:  # noqa: BLE001 - any import failure means "not measurable yet"
        note = f"bayeshead.bayes.calibration not importable ({type(exc).__name__}: {exc})"
        return Section(
            "calibration",
            [
                at_most("Calibration: one synthetic-likelihood evaluation", None, LIKELIHOOD_MS_MAX, "ms", note),
                at_most(f"Calibration of one emotion to ESS >= {ESS_MIN:g}, R-hat <= {RHAT_MAX}", None,
                        SECONDS_MAX, "s", note),
            ],
            {"available": False, "reason": note},
        )

    from bayeshead.bayes.simulator import MIN_REPLICATES

    model, train, _, _ = shared_demo_model(ctx)
    if ctx.quick:
        settings = dict(n_walkers=2 * _n_parameters() + 2, n_steps=20, n_replicates=MIN_REPLICATES)
    else:
        settings = dict(n_walkers=32, n_steps=2000, n_replicates=20)
    tries = []
    for attempt in range(1 if ctx.quick else 3):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the diagnostics are read from the summary below
            cal = calibrate(model, train, emotions=[EMOTION], rng=ctx.seed, **settings)
        wall = time.perf_counter() - t0
        diag = _diagnostics(cal.summary(), EMOTION)
        ok, rhat, ess = _converged(diag) if diag else (False, math.nan, math.nan)
        tries.append(dict(settings, wall_s=wall, seconds=float(getattr(cal, "seconds", wall)),
                          seconds_per_likelihood=float(getattr(cal, "seconds_per_likelihood", math.nan)),
                          max_r_hat=rhat, min_ess_bulk=ess, converged=ok, parameters=diag))
        ctx.log(f"  calibrate({settings}): {wall:.1f} s, max R-hat {rhat:.4f}, min bulk ESS {ess:.0f}")
        if ok:
            break
        settings = dict(settings, n_steps=2 * settings["n_steps"])
    last = tries[-1]
    failed = not (last["converged"] or ctx.quick)
    measured = sum(t["wall_s"] for t in tries) if failed else last["wall_s"]
    if ctx.quick:
        note = f"quick mode: {last['n_steps']} steps in {last['wall_s']:.1f} s, convergence not checked"
        measured = None
    elif last["converged"]:
        note = f"converged with n_steps={last['n_steps']}"
    else:
        note = f"not converged after {len(tries)} runs (up to n_steps={last['n_steps']}); time of all runs"
    targets = [
        at_most("Calibration: one synthetic-likelihood evaluation", 1e3 * last["seconds_per_likelihood"],
                LIKELIHOOD_MS_MAX, "ms"),
        at_most(f"Calibration of one emotion to ESS >= {ESS_MIN:g}, R-hat <= {RHAT_MAX}",
                measured, SECONDS_MAX, "s", note, failed=failed),
    ]
    return Section("calibration", targets, {"available": True, "emotion": EMOTION, "runs": tries})
