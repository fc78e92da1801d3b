"""bayeshead benchmark suite: one entry point, every target measured side by side.

usage::

    python benchmarks/run.py            # full suite (make bench), about 7-10 minutes on 2 cores
    python benchmarks/run.py --quick    # small sizes, seconds: checks that the code still runs
    python benchmarks/run.py --only squad decoding --output /tmp/bench

Writes ``results.json`` (machine, targets, details) and ``results.md`` (the
targets as a table) into ``--output`` (default: this folder) and prints the
table. See README.md beside this file for what each target means.
Exit status: 0 when every section ran (targets may be missed), 1 when a
section raised.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import shutil
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import _common  # noqa: E402

SECTIONS = ("hmm_training", "decoding", "squad", "synthesis", "calibration", "scaling")


def _module(name: str):
    import importlib

    return importlib.import_module(f"_{name}")


def _parse(argv):
    p = argparse.ArgumentParser(prog="benchmarks/run.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="small sizes (a few seconds; used by the tests)")
    p.add_argument("--output", type=Path, default=HERE, metavar="DIR",
                   help="folder for results.json and results.md (default: benchmarks/)")
    p.add_argument("--only", nargs="+", choices=SECTIONS, metavar="SECTION",
                   help=f"run only these sections ({', '.join(SECTIONS)})")
    p.add_argument("--seed", type=int, default=2007, help="seed of the synthetic corpora and inputs (default 2007)")
    p.add_argument("--hmmlearn-budget", type=float, default=None, metavar="S",
                   help="seconds hmmlearn may spend fitting before the rest is extrapolated (default 240; quick 1)")
    p.add_argument("--profile", action="store_true",
                   help="cProfile each section; top functions go to DIR/profiles/SECTION.txt")
    return p.parse_args(argv)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _profile_text(prof: cProfile.Profile, n: int = 30) -> str:
    buf = io.StringIO()
    st = pstats.Stats(prof, stream=buf)
    st.sort_stats("tottime").print_stats(n)
    st.sort_stats("cumulative").print_stats(n)
    return buf.getvalue()


def main(argv=None) -> int:
    args = _parse(argv)
    if args.hmmlearn_budget is not None and args.hmmlearn_budget < 0:
        raise SystemExit("--hmmlearn-budget: expected seconds >= 0")
    from bayeshead._io import write_text

    t_start = time.perf_counter()
    machine = _common.machine_info()
    workdir = Path(tempfile.mkdtemp(prefix="bayeshead-bench-"))
    ctx = _common.Context(quick=args.quick, seed=args.seed, workdir=workdir, log=_log)
    sections, failed = [], []
    try:
        for name in args.only or SECTIONS:
            _log(f"[bench] {name}{' (quick)' if args.quick else ''}")
            kwargs = {"budget": args.hmmlearn_budget} if name == "hmm_training" else {}
            prof = cProfile.Profile() if args.profile else None
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", FutureWarning)  # arviz's 1.x migration notice
                    if prof:
                        prof.enable()
                    try:
                        section = _module(name).run(ctx, **kwargs)
                    finally:
                        if prof:
                            prof.disable()
            except Exception as exc:  # noqa: BLE001 - report the section and go on with the others
                traceback.print_exc()
                failed.append(name)
                section = _common.Section(name, [], {"error": f"{type(exc).__name__}: {exc}"})
            seconds = time.perf_counter() - t0
            # peak memory of the runner so far: a jump after a section is that section's
            section.details["runner_peak_rss_bytes_after"] = _common.peak_rss_bytes()
            sections.append(_common.Section(section.name, section.targets, section.details, seconds))
            _log(f"[bench] {name}: {seconds:.1f} s")
            if prof:
                (args.output / "profiles").mkdir(parents=True, exist_ok=True)
                write_text(args.output / "profiles" / f"{name}.txt", _profile_text(prof))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)

    results = _common.build_results(machine, args.quick, sections, time.perf_counter() - t_start)
    results["failed_sections"] = failed
    js, md = _common.write_results(args.output, results)
    print(_common.markdown_table(results["targets"]))
    _log(f"[bench] wrote {js} and {md} in {results['total_seconds']:.0f} s")
    if failed:
        _log(f"[bench] sections that raised: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
