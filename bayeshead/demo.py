"""The demo: the main job on the shipped synthetic corpus, end to end.

``bayeshead demo -o DIR`` (and ``make demo``) writes everything into one
folder and prints where it went. Each stage that exists in this version of
bayeshead runs; the report lists them.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from bayeshead._errors import InputError
from bayeshead._io import atomic_dir

SHIPPED_CORPUS = Path(__file__).resolve().parents[1] / "data_synthetic" / "corpus.nc"
SHIPPED_SEED = 2007


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def load_demo_corpus(corpus_path=None):
    """The shipped synthetic corpus, or the same corpus regenerated if it is not on disk."""
    from bayeshead.data.corpus import load_corpus

    if corpus_path is not None:
        return load_corpus(corpus_path), str(corpus_path)
    if SHIPPED_CORPUS.is_file():
        return load_corpus(SHIPPED_CORPUS), str(SHIPPED_CORPUS)
    from bayeshead.synthetic import generate_corpus

    return generate_corpus(n_sentences=40, rng=SHIPPED_SEED), f"generated (seed {SHIPPED_SEED})"


def run_demo(output, *, corpus_path=None, seed: int = 0, force: bool = False) -> Path:
    """Run every stage on the demo corpus and write the results into ``output``.

    The folder is written atomically: on failure the previous folder is kept.
    """
    output = Path(output)
    if output.exists() and not output.is_dir():
        raise InputError(f"{output}: exists and is not a folder")
    if output.exists() and any(output.iterdir()) and not force:
        raise InputError(f"{output}: output folder exists and is not empty; use --force to overwrite")
    t0 = time.perf_counter()
    corpus, source = load_demo_corpus(corpus_path)
    _say(f"[demo] corpus: {source}")
    print(corpus.format_summary())
    sections = [f"# bayeshead demo\n\nCorpus: `{source}`\n\n```\n{corpus.format_summary()}\n```\n"]
    with atomic_dir(output, force=True) as tmp:
        (tmp / "corpus_summary.json").write_text(json.dumps(corpus.summary(), indent=2) + "\n")
        sections.append(_analysis_stage(corpus, tmp))
        model, text = _fit_stage(corpus, tmp, seed)
        sections.append(text)
        calibration, text = _calibrate_stage(model, corpus, tmp, seed)
        sections.append(text)
        sections.append(_evaluate_stage(model, corpus, tmp, seed, calibration=calibration))
        sections.append(_synth_stage(model, corpus, tmp, seed, calibration=calibration))
        sections.append(_check_stage(model, corpus, tmp, seed))
        elapsed = time.perf_counter() - t0
        sections.append(f"\nTotal wall time: {elapsed:.1f} s\n")
        (tmp / "report.md").write_text("\n".join(s for s in sections if s))
    _say(f"[demo] wrote {output}/ (report.md and the files it lists) in {time.perf_counter() - t0:.1f} s")
    return output


def _analysis_stage(corpus, folder: Path) -> str:
    from bayeshead.analysis import table_one
    from bayeshead.analysis.plots import plot_table_one

    _say("[demo] Table I statistics per emotion")
    table = table_one(corpus)
    text = table.format()
    print(text)
    (folder / "table1.json").write_text(json.dumps(table.to_json_dict(), indent=2, allow_nan=False) + "\n")
    plot_table_one(table, folder / "table1.png")
    return f"## Corpus statistics (paper Table I)\n\n```\n{text}\n```\n\n![Table I](table1.png)\n\nJSON: `table1.json`\n"


def _fit_stage(corpus, folder: Path, seed: int):
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer, model_summary

    train, test = corpus.split(test_fraction=0.25, rng=seed)
    _say(f"[demo] fit on {len(train)} utterances ({len(test)} held out, split by sentence, seed {seed})")
    t0 = time.perf_counter()
    model = HeadMotionSynthesizer(rng=seed).fit(train, progress=lambda m: _say(f"[demo]   {m}"))
    seconds = time.perf_counter() - t0
    model.save(folder / "model", force=True)
    summary = model_summary(model)
    print(summary)
    return model, (
        f"## Model\n\nFitted in {seconds:.1f} s on {len(train)} utterances; saved in `model/`.\n\n"
        f"```\n{summary}\n```\n"
    )


def _calibrate_stage(model, corpus, folder: Path, seed: int):
    import warnings

    from bayeshead.bayes.calibration import CalibrationWarning, calibrate
    from bayeshead.bayes.plots import plot_calibration

    # The command's default chains (32 walkers x 2000 steps): shorter ones saved ~40 s but
    # failed R-hat <= 1.01 for most parameters, which is not what a first report should show.
    _say("[demo] calibrate alpha and the gains per emotion with emcee (the defaults of `bayeshead calibrate`)")
    with warnings.catch_warnings(record=True) as caught:  # diagnostics: one line in the report, below
        warnings.simplefilter("always", CalibrationWarning)
        cal = calibrate(model, corpus, rng=seed)
    for c in caught:
        if not issubclass(c.category, CalibrationWarning):
            warnings.warn_explicit(c.message, c.category, c.filename, c.lineno)
    cal.to_netcdf(folder / "model" / "calibration.nc", model_id=model.model_id_)
    (folder / "calibration.json").write_text(json.dumps(cal.to_json_dict(), indent=2, allow_nan=False) + "\n")
    plot_calibration(cal, folder / "calibration.png")
    text = "\n".join(ln for ln in cal.format().splitlines() if not ln.startswith("warning: "))
    print(text)
    diagnostics = _diagnostics_line(cal)
    if cal.warnings:
        _say(f"bayeshead: warning: {diagnostics}")
    w, n = cal.idata.posterior.sizes["chain"], cal.n_steps
    return cal, (
        f"## Calibration posterior (emcee, Bayesian synthetic likelihood)\n\n"
        f"{w} walkers x {n} steps ({cal.n_burn} burn-in). {diagnostics}\n\n```\n{text}\n```\n\n"
        f"![calibration](calibration.png)\n\nStored with the model as `model/calibration.nc` (arviz InferenceData); "
        f"JSON: `calibration.json`\n"
    )


def _diagnostics_line(cal) -> str:
    """The chains' convergence in one line: passed, or how far off and what to run instead."""
    from bayeshead.bayes.calibration import ESS_MIN, RHAT_MAX

    rows = [r for e in cal.summary().values() for r in e.values()]
    rhat, ess = max(r["r_hat"] for r in rows), min(r["ess_bulk"] for r in rows)
    if not cal.warnings:
        return f"Diagnostics pass: every R-hat <= {RHAT_MAX} (max {rhat:.3f}), bulk ESS >= {ESS_MIN} (min {ess:.0f})."
    return (
        f"{len(cal.warnings)} convergence checks fail (max R-hat {rhat:.3f}, min bulk ESS {ess:.0f}; "
        f"wanted <= {RHAT_MAX} and >= {ESS_MIN}): run `bayeshead calibrate` with more --steps."
    )


def _evaluate_stage(model, corpus, folder: Path, seed: int, calibration=None) -> str:
    from bayeshead.evaluation.evaluate import evaluate
    from bayeshead.evaluation.plots import plot_evaluation, plot_protocol

    _say("[demo] evaluate on the held-out sentences" + (" (calibrated, as synth uses the model)" if calibration is not None else ""))
    ev = evaluate(model, corpus, rng=seed, calibration=calibration)
    text = ev.format()
    print(text)
    (folder / "evaluation.json").write_text(json.dumps(ev.to_json_dict(), indent=2, allow_nan=False) + "\n")
    u = corpus[ev.held_out[0]]
    syn = model.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=seed)
    plot_evaluation(ev, folder / "evaluation.png", synthesis=syn, original=u.motion)
    plot_protocol(ev.protocol, folder / "metrics.png")
    return (
        "## Evaluation (held-out sentences)\n\nThe model against the baselines on every metric of the protocol "
        "(`docs/method/evaluation.md`): mean ± SE over the held-out sentences"
        + (", with the calibration's posterior mean alpha and gains per emotion (the takes draw them)" if calibration is not None else "")
        + ".\n\n![metrics](metrics.png)\n\n"
        f"```\n{text}\n```\n\n![evaluation](evaluation.png)\n\nJSON: `evaluation.json`\n"
    )


def _synth_stage(model, corpus, folder: Path, seed: int, n_takes: int = 5, calibration=None) -> str:
    from bayeshead.evaluation.plots import plot_synthesis, plot_takes
    from bayeshead.synthesis.export import write_takes

    held = [u for u in corpus if u.utterance_id not in set(model.train_ids_)]
    lines = [
        "## Synthesized takes",
        "",
        f"For one held-out sentence per emotion: the model's MAP output (`synthesis.png`, laid out as the paper's "
        f"Fig. 3) and {n_takes} posterior takes (FFBS cluster paths, "
        + ("alpha and gains drawn from the calibration posterior, " if calibration is not None else "")
        + "fresh noise) with their 90 % pointwise band.",
        "",
    ]
    figures, rows = [], ["| utterance | emotion | seconds | diversity (deg) | files |", "|---|---|---|---|---|"]
    for e in model.emotions_:
        for u in [v for v in held if v.emotion == e][:1]:
            n = u.motion.shape[0]
            syn = model.synthesize(u.prosody, e, speaker=u.speaker, n_frames=n, rng=seed)
            takes = model.sample(u.prosody, e, n_takes, rng=seed, speaker=u.speaker, n_frames=n, calibration=calibration)
            out = folder / "takes" / u.utterance_id
            write_takes(out, takes.angles)
            write_takes(out, syn.angles[None], prefix="map")
            plot_synthesis(syn, out / "synthesis.png", original=u.motion)
            plot_takes(takes, out / "takes.png", original=u.motion)
            rel = out.relative_to(folder).as_posix()
            rows.append(
                f"| {u.utterance_id} | {e} | {syn.duration:.2f} | {takes.diversity():.2f} | "
                f"`{rel}/` take_0..{n_takes - 1}.csv/.bvh, map_0.csv/.bvh, synthesis.png, takes.png |"
            )
            if e == model.emotions_[0]:
                from bayeshead.evaluation.preview import render_preview, render_strip

                render_preview(syn.angles, out / "preview.gif", title=f"{u.utterance_id} ({e})")
                render_strip(syn.angles, out / "preview_strip.png")
                figures += [f"![takes]({rel}/takes.png)", "", f"![preview]({rel}/preview.gif)", ""]
    _say(f"[demo] synthesized the MAP take and {n_takes} posterior takes of one held-out sentence per emotion into takes/")
    # the pictures before the table: a Markdown table is only a table when its rows follow its header
    return "\n".join(lines + figures + rows) + "\n"


def _check_stage(model, corpus, folder: Path, seed: int) -> str:
    from bayeshead.bayes.ppc import decoded_label_sequences, posterior_predictive_check
    from bayeshead.bayes.transitions import TransitionPosterior, shared_vs_separate_log_bayes_factor

    _say("[demo] posterior predictive checks of the cluster transitions")
    post = TransitionPosterior.from_model(model)
    train = [u for u in corpus if u.utterance_id in set(model.train_ids_)]
    held = [u for u in corpus if u.utterance_id not in set(model.train_ids_)]
    r_train = posterior_predictive_check(post, model.label_sequences(train), n_draws=500, rng=seed)
    r_held = posterior_predictive_check(post, decoded_label_sequences(model, held), n_draws=500, rng=seed)
    log_bf = shared_vs_separate_log_bayes_factor(model.bigram_.counts_)
    text = (
        f"training sequences:\n{r_train.table()}\n\ndecoder output on held-out sentences:\n{r_held.table()}\n\n"
        f"log Bayes factor separate vs shared bigram: {log_bf:.1f} nats"
    )
    print(text)
    return f"## Posterior predictive checks of the cluster transitions\n\n```\n{text}\n```\n"
