"""Sub-commands of the ``bayeshead`` CLI. Heavy imports happen inside each command."""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from bayeshead.cli import _synth_outputs as O
from bayeshead.cli import _types as T

DEFAULT_CORPUS = Path(__file__).resolve().parents[2] / "data_synthetic" / "corpus.nc"


def _say(*parts) -> None:
    print(*parts, file=sys.stderr, flush=True)


def _write_json(path, obj, *, force: bool) -> None:
    from bayeshead._io import write_text

    write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", force=force)


def _check_new(path, force: bool) -> None:
    """Refuse, before any work is done, an output file that exists (without --force) or cannot be written."""
    from bayeshead._io import check_output_file

    if path is not None:
        check_output_file(path, force=force)


def _check_new_dir(path, force: bool) -> None:
    """The same for an output folder: a file, a non-empty folder without --force, or an unwritable place."""
    from bayeshead._io import check_output_dir

    check_output_dir(path, force=force)


def _check_plot(path, force: bool) -> None:
    """An output figure: writable, and of a format matplotlib can write."""
    from bayeshead._errors import InputError

    if path is None:
        return
    _check_new(path, force)
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    fmt = Path(path).suffix.lstrip(".").lower()
    if fmt not in formats:
        raise InputError(f"{path}: unknown image format {fmt!r}; expected one of {', '.join(sorted(formats))}")


@contextlib.contextmanager
def _naming(path, what: str = "corpus", options: dict | None = None):
    """Library errors say ``corpus: ...`` or ``n_clusters: ...``; the user should see
    which file, and the option by its command-line name."""
    from bayeshead._errors import InputError

    try:
        yield
    except InputError as exc:
        msg = str(exc)
        if msg.startswith(f"{what}:"):
            raise InputError(f"{path}:{msg[len(what) + 1:]}") from exc
        for name, option in (options or {}).items():
            if msg.startswith(f"{name}:"):
                raise InputError(f"{option}:{msg[len(name) + 1:]} (corpus {path})") from exc
        raise


def _emotion_option(value, option: str) -> str:
    from bayeshead.data.emotions import normalize_emotion

    return normalize_emotion(value, where=option)


# ----------------------------------------------------------------------------
# corpus
# ----------------------------------------------------------------------------
def cmd_corpus_synth(args) -> int:
    from bayeshead.data.corpus import save_corpus
    from bayeshead.synthetic import generate_corpus

    _check_new(args.output, args.force)
    result = generate_corpus(
        n_sentences=args.sentences,
        n_speakers=args.speakers,
        with_markers=args.markers,
        marker_noise_mm=args.marker_noise,
        rng=args.seed,
        return_truth=args.wav_dir is not None,
    )
    if args.wav_dir is not None:
        from bayeshead.synthetic.audio import write_corpus_wavs

        corpus = write_corpus_wavs(result, args.wav_dir, force=args.force, rng=args.seed)
    else:
        corpus = result
    save_corpus(corpus, args.output, force=args.force)
    _say(f"wrote {args.output}: {len(corpus)} utterances (seed {args.seed})")
    return 0


def cmd_corpus_import(args) -> int:
    from bayeshead.data.corpus import save_corpus
    from bayeshead.data.manifest import import_corpus

    _check_new(args.output, args.force)
    if args.pitch_floor is not None and args.pitch_ceiling is not None and args.pitch_ceiling <= args.pitch_floor:
        from bayeshead._errors import InputError

        raise InputError(
            f"--pitch-ceiling ({args.pitch_ceiling:g} Hz) must be above --pitch-floor ({args.pitch_floor:g} Hz)"
        )
    corpus = import_corpus(
        args.manifest,
        bvh_joint=args.bvh_joint,
        bvh_reference=args.bvh_reference,
        prosody=not args.no_prosody,
        pitch_floor=args.pitch_floor,
        pitch_ceiling=args.pitch_ceiling,
        progress=sys.stderr.isatty(),
    )
    save_corpus(corpus, args.output, force=args.force)
    _say(f"wrote {args.output}")
    print(corpus.format_summary())
    return 0


def cmd_corpus_info(args) -> int:
    from bayeshead.data.corpus import load_corpus

    corpus = load_corpus(args.corpus)
    if args.json:
        print(json.dumps(corpus.summary(), indent=2))
    else:
        print(corpus.format_summary())
    return 0


def cmd_corpus_export(args) -> int:
    from bayeshead.data.corpus import load_corpus
    from bayeshead.data.export import export_corpus

    corpus = load_corpus(args.corpus)
    export_corpus(corpus, args.output, force=args.force)
    _say(f"wrote {len(corpus)} utterances to {args.output}/ (manifest.csv, *.motion.csv, *.prosody.csv)")
    return 0


# ----------------------------------------------------------------------------
# analysis
# ----------------------------------------------------------------------------
def cmd_analyze(args) -> int:
    from bayeshead.analysis import table_one
    from bayeshead.data.corpus import load_corpus

    _check_new(args.json, args.force)
    _check_plot(args.plot, args.force)
    corpus = load_corpus(args.corpus)
    with _naming(args.corpus):
        table = table_one(corpus)
    print(table.format())
    if args.json:
        _write_json(args.json, table.to_json_dict(), force=args.force)
        _say(f"wrote {args.json}")
    if args.plot:
        from bayeshead.analysis.plots import plot_table_one

        plot_table_one(table, args.plot)
        _say(f"wrote {args.plot}")
    return 0


# ----------------------------------------------------------------------------
# models
# ----------------------------------------------------------------------------
def cmd_fit(args) -> int:
    import time

    from bayeshead.data.corpus import load_corpus
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer, model_summary

    from bayeshead._errors import InputError
    from bayeshead.models.pose_map import monotone_angles

    if args.lateral_side and args.monotone is not None and any(d > 0 for d in monotone_angles(args.monotone)):
        args.parser.error(f"--monotone: {args.monotone} maps yaw or roll, which --lateral-side gives a per-sentence side; expected none or pitch with it")
    _check_new_dir(args.output, args.force)
    corpus = load_corpus(args.corpus)
    if args.test_fraction > 0 and len(corpus.sentences) < 2:
        raise InputError(
            f"{args.corpus}: cannot hold sentences out: need at least 2 distinct sentences, got "
            f"{len(corpus.sentences)} (use --test-fraction 0 to train on everything)"
        )
    if args.test_fraction > 0:
        train, test = corpus.split(test_fraction=args.test_fraction, rng=args.seed)
        _say(f"split by sentence (seed {args.seed}): {len(train)} training, {len(test)} held-out utterances")
    else:
        train = corpus
    t0 = time.perf_counter()
    model = HeadMotionSynthesizer(
        args.clusters,
        method=args.method,
        n_states=args.states,
        n_mixtures=args.mixtures,
        covariance_type=args.covariance,
        alpha=args.alpha,
        cluster_shrink=args.cluster_shrink,
        cluster_window=args.cluster_window,
        prominence=args.prominence,
        lateral_side=args.lateral_side,
        monotone=args.monotone,
        rng=args.seed,
    )
    options = {"n_clusters": "--clusters", "n_states": "--states", "n_mixtures": "--mixtures", "alpha": "--alpha"}
    with _naming(args.corpus, options=options):
        model.fit(train, progress=lambda m: _say(f"[fit] {m}"), n_jobs=args.n_jobs)
    model.save(args.output, force=args.force)
    _say(f"[fit] done in {time.perf_counter() - t0:.1f} s; wrote {args.output}/")
    print(model_summary(model))
    return 0


def _load_model(path):
    from bayeshead._errors import FileFormatError
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer

    try:
        return HeadMotionSynthesizer.load(path)
    except FileFormatError as exc:
        if str(path) in str(exc):
            raise
        raise FileFormatError(f"{path}: {exc}") from exc  # e.g. "model: codebook shapes ..."


def cmd_synth(args) -> int:
    from bayeshead._errors import InputError
    from bayeshead._io import atomic_dir
    from bayeshead.synthesis.export import write_takes

    _check_new_dir(args.output, args.force)
    if args.emotion is not None:
        args.emotion = _emotion_option(args.emotion, "--emotion")
    if args.n_jobs is not None and not args.all:
        raise InputError("--n-jobs works with --all (one utterance runs in one process)")
    template = O.prepare(args)
    if args.all:
        return _synth_all(args, template)
    if args.wav is not None and args.emotion is None:
        raise InputError("--emotion is required with --wav")
    model = _load_model(args.model)
    original, speaker = None, None
    if args.wav is not None:
        from bayeshead.features.long_audio import wav_motion_frames, wav_prosody

        n_frames, n60 = wav_motion_frames(args.wav)
        prosody = wav_prosody(args.wav, n_frames=n60).features  # long files chunk by chunk, in bounded memory
        emotion, source = args.emotion, str(args.wav)
    else:
        from bayeshead.data.corpus import load_corpus

        if args.utterance is None:
            raise InputError("--utterance is required with --corpus")
        corpus = load_corpus(args.corpus)
        if args.utterance not in corpus:
            raise InputError(f"--utterance: no utterance {args.utterance!r} in {args.corpus}")
        u = corpus[args.utterance]
        if not u.has_prosody:
            raise InputError(f"{args.corpus}: utterance {u.utterance_id} has no prosody")
        prosody, n_frames, speaker = u.prosody, u.motion.shape[0], u.speaker
        emotion, original, source = args.emotion or u.emotion, u.motion, f"{args.corpus}:{u.utterance_id}"
    mode, transitions, calibration = _sampling_sources(args, model)
    takes = model.sample(
        prosody, emotion, args.takes, rng=args.seed, mode=mode, speaker=speaker, n_frames=n_frames,
        temperature=args.temperature, alpha=args.alpha, transitions=transitions, calibration=calibration,
        engine=_synth_engine(args),
    )
    takes = O.apply_user_gains(takes, O.user_gains(args))
    with atomic_dir(args.output, force=args.force) as tmp:
        write_takes(tmp, takes.angles, **O.write_options(args, template))
        if not args.no_plot:
            from bayeshead.evaluation.plots import plot_synthesis, plot_takes

            plot_takes(takes, tmp / "takes.png", original=original)
        if args.preview:
            from bayeshead.evaluation.preview import render_preview, render_strip

            render_preview(takes.angles[0], tmp / "take_0.gif", title=f"{takes.emotion}, take 0")
            render_strip(takes.angles[0], tmp / "take_0_strip.png")
            if takes.n_takes == 1 and mode == "map":
                syn = model.synthesize(
                    prosody, emotion, speaker=speaker, alpha=args.alpha, n_frames=n_frames, rng=args.seed,
                    engine=_synth_engine(args),
                )
                plot_synthesis(syn, tmp / "synthesis.png", original=original)
    seconds = takes.angles.shape[1] / 120
    _say(
        f"synthesized {takes.n_takes} take(s) of {seconds:.2f} s of {takes.emotion} head motion from {source} "
        f"(mode {mode}, seed {args.seed})"
    )
    extra = ("" if args.no_plot else ", takes.png") + (", take_0.gif, take_0_strip.png" if args.preview else "")
    _say(f"wrote {args.output}/take_0..{takes.n_takes - 1} ({O.describe(args)}){extra}")
    return 0


def _synth_engine(args) -> str:
    """synth's decoder engine: --engine, else numpy for --wav (one recording per process) and auto for --corpus."""
    if args.engine is not None:
        return args.engine
    return "numpy" if args.wav is not None else "auto"


def _sampling_sources(args, model):
    """synth's mode, and the transition and calibration posteriors its options ask for."""
    from bayeshead._errors import InputError

    mode = args.mode or ("map" if args.takes == 1 else "posterior")
    transitions = None
    if args.transition_uncertainty:
        if mode != "posterior":
            raise InputError("--transition-uncertainty needs --mode posterior")
        from bayeshead.bayes.transitions import TransitionPosterior

        transitions = TransitionPosterior.from_model(model)
    calibration = None
    if not args.uncalibrated and args.alpha is None:
        calibration = load_model_calibration(args.model, model)
    return mode, transitions, calibration


def _synth_all(args, template) -> int:
    """synth --all: every utterance of --corpus, one subfolder each (bayeshead.synthesis.batch)."""
    from bayeshead._errors import InputError
    from bayeshead._io import atomic_dir
    from bayeshead.data.corpus import load_corpus
    from bayeshead.synthesis.batch import sample_batch
    from bayeshead.synthesis.export import write_takes

    if args.corpus is None:
        raise InputError("--all needs --corpus")
    if args.utterance is not None:
        raise InputError("--all and --utterance exclude each other")
    if args.preview:
        raise InputError("--preview renders one utterance; it cannot be combined with --all")
    model = _load_model(args.model)
    corpus = load_corpus(args.corpus)
    missing = [u.utterance_id for u in corpus if not u.has_prosody]
    if missing:
        raise InputError(f"{args.corpus}: {len(missing)} utterance(s) have no prosody (first: {missing[0]})")
    for u in corpus:
        if Path(u.utterance_id).name != u.utterance_id or u.utterance_id in (".", ".."):
            raise InputError(f"{args.corpus}: utterance id {u.utterance_id!r} cannot be used as a folder name")
    mode, transitions, calibration = _sampling_sources(args, model)
    emotions = [args.emotion or u.emotion for u in corpus]
    results = sample_batch(
        model, [u.prosody for u in corpus], emotions, args.takes, mode=mode,
        speakers=[u.speaker for u in corpus], n_frames=[u.motion.shape[0] for u in corpus],
        temperature=args.temperature, transitions=transitions, calibration=calibration, alpha=args.alpha,
        rng=args.seed, n_jobs=args.n_jobs, progress=sys.stderr.isatty(), engine=_synth_engine(args),
    )
    gains = O.user_gains(args)
    with atomic_dir(args.output, force=args.force) as tmp:
        for u, takes in zip(corpus, results):
            takes = O.apply_user_gains(takes, gains)
            write_takes(tmp / u.utterance_id, takes.angles, **O.write_options(args, template))
            if not args.no_plot:
                from bayeshead.evaluation.plots import plot_takes

                plot_takes(takes, tmp / u.utterance_id / "takes.png", original=u.motion)
        index = [{"index": i, "utterance_id": u.utterance_id, "emotion": e} for i, (u, e) in enumerate(zip(corpus, emotions))]
        batch = {"corpus": str(args.corpus), "model_id": model.model_id_, "seed": args.seed, "mode": mode,
                 "takes": args.takes, "calibrated": calibration is not None,
                 "user_gains": None if gains is None else [float(g) for g in gains], "utterances": index}
        _write_json(tmp / "batch.json", batch, force=True)
    _say(f"synthesized {args.takes} take(s) for each of {len(corpus)} utterances of {args.corpus} (mode {mode}, seed {args.seed})")
    _say(f"wrote {args.output}/<utterance>/take_0..{args.takes - 1} ({O.describe(args)}){'' if args.no_plot else ', takes.png'}, batch.json")
    return 0


def cmd_evaluate(args) -> int:
    from bayeshead.data.corpus import load_corpus
    from bayeshead.evaluation.evaluate import evaluate

    _check_new(args.json, args.force)
    _check_plot(args.plot, args.force)
    _check_plot(args.plot_metrics, args.force)
    if args.plot_metrics is not None:
        from bayeshead._errors import InputError

        if args.no_protocol:
            raise InputError("--plot-metrics draws the protocol's metrics; it cannot be combined with --no-protocol")
        if args.plot is not None and Path(args.plot).resolve() == Path(args.plot_metrics).resolve():
            raise InputError(f"--plot-metrics: {args.plot_metrics} is also the --plot figure; give two different files")
    model = _load_model(args.model)
    corpus = load_corpus(args.corpus)
    calibration = None
    if not args.uncalibrated and args.alpha is None:
        calibration = load_model_calibration(args.model, model)
    if calibration is not None:
        _say("[evaluate] the model's calibration: posterior mean alpha and gains per emotion (--uncalibrated: without)")
    with _naming(args.corpus):
        ev = evaluate(
            model, corpus, alpha=args.alpha, rng=args.seed, held_out_only=not args.all, protocol=not args.no_protocol,
            n_takes=args.takes, bas_sigma=args.bas_sigma, n_bootstrap=args.bootstrap, calibration=calibration,
        )
    print(ev.format())
    if args.json:
        _write_json(args.json, ev.to_json_dict(), force=args.force)
        _say(f"wrote {args.json}")
    if args.plot_metrics:
        from bayeshead.evaluation.plots import plot_protocol

        plot_protocol(ev.protocol, args.plot_metrics)
        _say(f"wrote {args.plot_metrics}")
    if args.plot:
        from bayeshead.evaluation.plots import plot_evaluation

        u = corpus[ev.held_out[0]]
        syn = model.synthesize(u.prosody, u.emotion, speaker=u.speaker, n_frames=u.motion.shape[0], rng=args.seed)
        plot_evaluation(ev, args.plot, synthesis=syn, original=u.motion)
        _say(f"wrote {args.plot}")
    return 0


CALIBRATION_FILE = "calibration.nc"


def cmd_calibrate(args) -> int:
    from bayeshead.bayes.calibration import calibrate
    from bayeshead.data.corpus import load_corpus

    _check_new(args.json, args.force)
    if args.emotions is not None:
        args.emotions = [_emotion_option(e, "--emotions") for e in args.emotions]
    model = _load_model(args.model)
    target = args.model / CALIBRATION_FILE
    if target.exists() and not args.force:
        from bayeshead._errors import InputError

        raise InputError(f"{target}: the model already has a calibration; use --force to replace it")
    _check_new(target, True)  # the model folder must be writable before emcee runs
    corpus = load_corpus(args.corpus)
    train_ids = set(model.train_ids_)
    if not any(u.utterance_id in train_ids for u in corpus):
        from bayeshead._errors import InputError

        raise InputError(
            f"{args.corpus}: holds none of the model's training sentences; "
            "calibrate against the corpus the model was fitted on"
        )
    _say(f"[calibrate] emcee: {args.walkers} walkers x {args.steps} steps, {args.replicates} replicates per theta")
    with _naming(args.corpus):
        cal = calibrate(
            model, corpus, emotions=args.emotions, n_walkers=args.walkers, n_steps=args.steps,
            n_replicates=args.replicates, rng=args.seed, progress=sys.stderr.isatty(), exact=args.exact,
            n_jobs=args.n_jobs,
        )
    print(cal.format())
    cal.to_netcdf(target, model_id=model.model_id_)
    _say(f"[calibrate] stored the posterior in {target}")
    if args.json:
        _write_json(args.json, cal.to_json_dict(), force=args.force)
        _say(f"wrote {args.json}")
    return 0


def load_model_calibration(model_dir, model):
    """The posterior draws of the calibration stored in a model folder, or None.

    A :class:`~bayeshead.bayes.calibration.CalibrationDraws`: what synth,
    evaluate and live use, read without arviz's imports.
    """
    path = Path(model_dir) / CALIBRATION_FILE
    if not path.exists():
        return None
    from bayeshead.bayes.calibration import load_calibration_draws

    return load_calibration_draws(path, model_id=model.model_id_)


def cmd_check(args) -> int:
    from bayeshead._errors import InputError
    from bayeshead.bayes.ppc import decoded_label_sequences, posterior_predictive_check
    from bayeshead.bayes.transitions import TransitionPosterior, shared_vs_separate_log_bayes_factor
    from bayeshead.data.corpus import load_corpus

    _check_new(args.json, args.force)
    model = _load_model(args.model)
    corpus = load_corpus(args.corpus)
    train_ids = set(model.train_ids_)
    train = [u for u in corpus if u.utterance_id in train_ids and u.emotion in model.emotions_]
    held = [u for u in corpus if u.utterance_id not in train_ids and u.emotion in model.emotions_ and u.has_prosody]
    if not train and not held:
        raise InputError(f"{args.corpus}: no utterance of the model's emotions to check")
    posterior = TransitionPosterior.from_model(model, prior_concentration=args.prior)
    out = {"prior_concentration": args.prior, "n_draws": args.draws, "seed": args.seed}
    if train:
        res = posterior_predictive_check(posterior, model.label_sequences(train), n_draws=args.draws, rng=args.seed)
        print("Posterior predictive checks, training sequences (p = P(T(y_rep) >= T(y))):")
        print(res.table())
        out["training"] = res.p_values
    if held:
        res = posterior_predictive_check(
            posterior, decoded_label_sequences(model, held), n_draws=args.draws, rng=args.seed
        )
        print("\nPosterior predictive checks, decoder output on held-out sentences:")
        print(res.table())
        out["decoded_held_out"] = res.p_values
    log_bf = shared_vs_separate_log_bayes_factor(model.bigram_.counts_, prior_concentration=args.prior)
    verdict = "separate transition models per emotion" if log_bf > 0 else "one shared transition model"
    print(f"\nlog Bayes factor, separate vs shared bigram across emotions: {log_bf:.1f} nats (favours {verdict})")
    out["log_bayes_factor_separate_vs_shared"] = float(log_bf)
    if args.json:
        _write_json(args.json, out, force=args.force)
        _say(f"wrote {args.json}")
    return 0


# ----------------------------------------------------------------------------
# demo
# ----------------------------------------------------------------------------
def cmd_demo(args) -> int:
    from bayeshead.demo import run_demo

    _check_new_dir(args.output, args.force)
    run_demo(args.output, corpus_path=args.corpus, seed=args.seed, force=args.force)
    return 0


# ----------------------------------------------------------------------------
def register(sub) -> None:
    from bayeshead.cli import video_commands

    p_corpus = sub.add_parser("corpus", help="create, import, inspect and export corpora")
    csub = p_corpus.add_subparsers(dest="corpus_command", metavar="ACTION")
    csub.required = True

    p = csub.add_parser("synth", help="generate a synthetic corpus with known ground truth")
    p.add_argument("-o", "--output", required=True, type=Path, help="corpus file to write (.nc)")
    p.add_argument("--sentences", type=T.bounded_int(1, 100000), default=40, help="sentences per emotion (default 40)")
    p.add_argument("--speakers", type=T.bounded_int(1, 1000), default=1, help="number of speakers (default 1)")
    p.add_argument("--markers", action="store_true", help="also store 3-D facial markers")
    p.add_argument("--marker-noise", type=T.nonneg_float, default=0.0, metavar="MM", help="marker noise std in mm")
    p.add_argument("--wav-dir", type=Path, default=None, help="also write a speech-like WAV per utterance here")
    p.add_argument("--seed", type=T.seed, default=2007, help="random seed (default 2007)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=cmd_corpus_synth)

    p = csub.add_parser("import", help="import a folder with manifest.csv (see README)")
    p.add_argument("manifest", type=Path, help="manifest.csv or its folder")
    p.add_argument("-o", "--output", required=True, type=Path, help="corpus file to write (.nc)")
    p.add_argument("--bvh-joint", default="Head", help="joint read from BVH files (default Head)")
    p.add_argument(
        "--bvh-reference", default="parent",
        help="frame the BVH joint rotation is expressed in: parent (default), root, world or an ancestor joint name",
    )
    p.add_argument("--no-prosody", action="store_true", help="do not extract prosody from the audio")
    p.add_argument("--pitch-floor", type=T.positive_float, default=None, metavar="HZ", help="Praat pitch floor (default automatic)")
    p.add_argument("--pitch-ceiling", type=T.positive_float, default=None, metavar="HZ", help="Praat pitch ceiling (default automatic)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.set_defaults(func=cmd_corpus_import)

    p = csub.add_parser("info", help="summarise a corpus file")
    p.add_argument("corpus", type=Path)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_corpus_info)

    p = csub.add_parser("export", help="write a corpus back as manifest.csv + CSV files")
    p.add_argument("corpus", type=Path)
    p.add_argument("-o", "--output", required=True, type=Path, help="output folder")
    p.add_argument("--force", action="store_true", help="replace an existing non-empty folder")
    p.set_defaults(func=cmd_corpus_export)
    video_commands.register_corpus(csub)

    p = sub.add_parser("analyze", help="the paper's Table I statistics per emotion")
    p.add_argument("corpus", type=Path)
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the statistics as JSON")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="write a figure of the statistics")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("fit", help="fit the synthesizer (codebook, HMMs, bigram) on a corpus")
    p.add_argument("corpus", type=Path)
    p.add_argument("-o", "--output", required=True, type=Path, help="model folder to write")
    p.add_argument(
        "--method", choices=("regression", "paper"), default="regression",
        help="regression: the cluster posteriors weight a pose regression on the prosody, insertion term fitted "
        "to the recordings' segment rate, 12 key-points/s (default); paper: Busso et al. 2007 as written "
        "(cluster means on the Viterbi path, 6 key-points/s); stored in the model, synth uses it",
    )
    p.add_argument("--clusters", type=T.bounded_int(1, 1024), default=16, metavar="K", help="codebook size (default 16)")
    p.add_argument("--states", type=T.bounded_int(1, 16), default=2, metavar="S", help="HMM states per cluster (default 2)")
    p.add_argument("--mixtures", type=T.bounded_int(1, 16), default=2, metavar="M", help="Gaussians per state (default 2)")
    p.add_argument("--covariance", choices=("full", "diag"), default="full", help="emission covariance (default full)")
    p.add_argument("--alpha", type=T.nonneg_float, default=0.5, help="default noise attenuation (default 0.5)")
    p.add_argument(
        "--cluster-shrink", type=T.shrink, default=None, metavar="S|P,Y,R",
        help="regression method: scale of the per-cluster corrections of the pose regression toward its pooled "
        "map, in [0, 1], one for all angles or pitch,yaw,roll (0: the pooled map alone, 1: as fitted; "
        "default 0.5,1,1: the pitch corrections halved)",
    )
    p.add_argument(
        "--cluster-window", type=T.bounded_int(0, 15), default=None, metavar="C",
        help="regression method: the per-cluster corrections see the prosody frames t-C..t+C (60 Hz; "
        "default 0: the current frame; 15: the pooled map's whole window)",
    )
    p.add_argument(
        "--prominence", type=T.time_constants, default=None, metavar="TAUS",
        help="regression method: time constants in seconds of the local-prominence features (F0 and energy "
        "minus their moving averages) added to the pose regression's prosody window, or none "
        "(default 0.25,0.5,1)",
    )
    p.add_argument(
        "--lateral-side", action=argparse.BooleanOptionalAction, default=None,
        help="regression method: give yaw and roll a per-sentence side (the sign of their accent-driven "
        "motion), fitted by hard EM and drawn per take (default: off; see docs/method/model.md)",
    )
    p.add_argument(
        "--monotone", type=T.monotone, default=None, metavar="ANGLES",
        help="regression method: angles of the base pose mapped onto the recorded ones by a monotone map per "
        "emotion (isotonic regression on the training sentences): none, all, or names such as pitch or "
        "pitch,yaw (default pitch; yaw and roll not with --lateral-side)",
    )
    p.add_argument(
        "--test-fraction", type=T.unit_interval_open_right, default=0.25, metavar="F",
        help="fraction of sentences held out for evaluate (default 0.25; 0 trains on everything)",
    )
    p.add_argument("--seed", type=T.seed, default=0, help="seed of the train/test split (default 0)")
    p.add_argument("--n-jobs", type=T.n_jobs, default=None, metavar="N", help="parallel workers for the HMMs (-1: all cores; the model does not depend on it)")
    p.add_argument("--force", action="store_true", help="replace an existing model folder")
    p.set_defaults(func=cmd_fit, parser=p)

    p = sub.add_parser("synth", help="synthesize head motion for a WAV or a corpus utterance")
    p.add_argument("model", type=Path, help="model folder from 'bayeshead fit'")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--wav", type=Path, help="speech WAV file")
    src.add_argument("--corpus", type=Path, help="corpus file (with --utterance)")
    p.add_argument("--utterance", help="utterance id in --corpus")
    p.add_argument(
        "--all", action="store_true",
        help="every utterance of --corpus, one subfolder per utterance id (sentence i uses seed child i)",
    )
    p.add_argument("--emotion", help="emotion of the head motion (default with --corpus: the utterance's)")
    p.add_argument("--alpha", type=T.nonneg_float, default=None, help="noise attenuation (default: the model's)")
    p.add_argument("--takes", type=T.bounded_int(1, 100000), default=1, metavar="N", help="number of takes (default 1)")
    p.add_argument(
        "--mode", choices=("map", "posterior"), default=None,
        help="map: the paper's Viterbi path; posterior: sampled cluster paths (default: map for 1 take, else posterior)",
    )
    p.add_argument("--temperature", type=T.positive_float, default=1.0, help="emission tempering of sampled paths (default 1)")
    p.add_argument(
        "--transition-uncertainty", action="store_true",
        help="draw each take's bigram from its Dirichlet posterior (mode posterior)",
    )
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--output", required=True, type=Path, help="output folder (take_<i>.csv/.bvh/.glb, takes.png)")
    O.add_arguments(p)
    p.add_argument(
        "--uncalibrated", action="store_true",
        help="ignore the model's calibration posterior (default: use it when present; --alpha also disables it)",
    )
    p.add_argument("--no-plot", action="store_true", help="do not write takes.png / synthesis.png")
    p.add_argument("--preview", action="store_true", help="also render take 0 as an animated head (take_0.gif) and a strip")
    p.add_argument("--n-jobs", type=T.n_jobs, default=None, metavar="N", help="parallel workers with --all (-1: all cores; the output does not depend on it)")
    p.add_argument(
        "--engine", choices=("auto", "numba", "numpy"), default=None,
        help="the decoder's and SQUAD's loops, the same output to rounding (default: numpy with --wav, which spares the "
        "100 MB of numba's compiler; numba, when installed, with --corpus; numba is about 1.5 times faster on 30 min of audio)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("evaluate", help="held-out evaluation: model vs baselines on CCA, BAS, FD, ...; KLDR between emotion HMMs")
    p.add_argument("model", type=Path)
    p.add_argument("corpus", type=Path)
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the results as JSON")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="write a figure (Table II, Fig. 4, Fig. 3)")
    p.add_argument(
        "--alpha", type=T.nonneg_float, default=None,
        help="noise attenuation for every emotion (default: the calibration's per emotion, else the model's)",
    )
    p.add_argument(
        "--uncalibrated", action="store_true",
        help="ignore the model's calibration (default: use it when present, as synth does; --alpha also disables it)",
    )
    p.add_argument("--all", action="store_true", help="evaluate every utterance, not only those held out in fit")
    p.add_argument(
        "--plot-metrics", type=Path, default=None, metavar="OUT.png",
        help="write a figure of the protocol's metrics per emotion, model against the baselines",
    )
    p.add_argument("--takes", type=T.bounded_int(1, 1000), default=5, metavar="N", help="posterior takes per sentence (default 5)")
    p.add_argument("--bas-sigma", type=T.positive_float, default=0.1, metavar="S", help="Beat Align Score kernel width in seconds (default 0.1)")
    p.add_argument(
        "--bootstrap", type=T.bounded_int(0, 100000), default=200, metavar="N",
        help="bootstrap resamples of the sentences for the SEs of pooled metrics (default 200; 0: no SE)",
    )
    p.add_argument("--no-protocol", action="store_true", help="only the CCA table, statistics and KLDR (no metrics, baselines or takes)")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("calibrate", help="emcee posterior of alpha and the amplitude gains per emotion")
    p.add_argument("model", type=Path, help="model folder (the posterior is stored in it)")
    p.add_argument("corpus", type=Path, help="corpus with the model's training sentences")
    p.add_argument("--walkers", type=T.bounded_int(8, 4096), default=32, help="emcee walkers (default 32)")
    p.add_argument("--steps", type=T.bounded_int(10, 1_000_000), default=2000, help="steps per walker (default 2000)")
    p.add_argument("--replicates", type=T.bounded_int(10, 10000), default=20, help="synthetic replicates per theta (default 20)")
    p.add_argument("--emotions", nargs="+", default=None, help="emotions to calibrate (default: all of the model's)")
    p.add_argument("--exact", action="store_true", help="run the full SQUAD pipeline in the likelihood (slower)")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the posterior summary as JSON")
    p.add_argument("--n-jobs", type=T.n_jobs, default=None, metavar="N", help="emotions in parallel (-1: all cores; the posterior does not depend on it)")
    p.add_argument("--force", action="store_true", help="replace an existing calibration / JSON file")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("check", help="posterior predictive checks of the cluster transitions, Bayes factor")
    p.add_argument("model", type=Path)
    p.add_argument("corpus", type=Path)
    p.add_argument("--draws", type=T.bounded_int(10, 1_000_000), default=1000, help="posterior draws (default 1000)")
    p.add_argument("--prior", type=T.positive_float, default=0.5, help="Dirichlet prior concentration (default 0.5)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the p-values as JSON")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="overwrite an existing JSON file")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help="run the main job on the shipped synthetic corpus")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"), help="output folder (default demo_output)")
    p.add_argument("--corpus", type=Path, default=None, help="corpus file (default: the shipped synthetic corpus)")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=cmd_demo)

    video_commands.register(sub)
    from bayeshead.cli import live_command, render_command
    render_command.register(sub)
    live_command.register(sub)
