"""Sub-commands of the ``bayeshead`` CLI. Heavy imports happen inside each command."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from bayeshead.cli import _types as T

DEFAULT_CORPUS = Path(__file__).resolve().parents[2] / "data_synthetic" / "corpus.nc"


def _say(*parts) -> None:
    print(*parts, file=sys.stderr, flush=True)


def _write_json(path, obj, *, force: bool) -> None:
    from bayeshead._io import write_text

    write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", force=force)


def _check_new(path, force: bool) -> None:
    """Refuse to overwrite an existing output before any work is done."""
    from bayeshead._errors import InputError

    if path is not None and Path(path).exists() and not force:
        raise InputError(f"{path}: output exists; use --force to overwrite")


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

        args.wav_dir.mkdir(parents=True, exist_ok=True)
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
    _check_new(args.plot, args.force)
    corpus = load_corpus(args.corpus)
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
# demo
# ----------------------------------------------------------------------------
def cmd_demo(args) -> int:
    from bayeshead.demo import run_demo

    run_demo(args.output, corpus_path=args.corpus, seed=args.seed, force=args.force)
    return 0


# ----------------------------------------------------------------------------
def register(sub) -> None:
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

    p = sub.add_parser("analyze", help="the paper's Table I statistics per emotion")
    p.add_argument("corpus", type=Path)
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the statistics as JSON")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="write a figure of the statistics")
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("demo", help="run the main job on the shipped synthetic corpus")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"), help="output folder (default demo_output)")
    p.add_argument("--corpus", type=Path, default=None, help="corpus file (default: the shipped synthetic corpus)")
    p.add_argument("--seed", type=T.seed, default=0, help="random seed (default 0)")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=cmd_demo)
