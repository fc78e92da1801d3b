"""Peak memory and time of ``bayeshead synth --wav`` on long audio (bayeshead.features.long_audio).

usage::

    python benchmarks/bench_long_wav.py MODEL                 # 30 min of audio (~40 s on 2 cores)
    python benchmarks/bench_long_wav.py MODEL --minutes 5
    python benchmarks/bench_long_wav.py MODEL --engine numba  # synth --engine (default: synth's own)

The WAV is the shipped CREMA-D clip 1002_DFA_NEU_XX.wav tiled to the length, in a temporary
folder. The command runs in a fresh process (``bayeshead.cli.main`` with ``synth MODEL --wav ...
--emotion neutral --no-plot``) whose peak resident memory (``ru_maxrss`` of the child) is its own.
The target: 400 MB for 30 minutes (the imports alone are about 200 MB).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CLIP = REPO / "tests" / "data" / "crema_d" / "speech" / "1002_DFA_NEU_XX.wav"
TARGET_MB = 400.0


def _make_wav(path: Path, minutes: float) -> None:
    import numpy as np
    from scipy.io import wavfile

    sr, x = wavfile.read(CLIP)
    n = int(round(minutes * 60 * sr))
    wavfile.write(path, sr, np.tile(x, n // x.size + 1)[:n])


def _child(argv: list[str]) -> None:
    """Run the CLI in this fresh process; print one JSON line."""
    import resource

    from bayeshead.cli import main

    t0 = time.perf_counter()
    code = main(argv)
    print(json.dumps({
        "code": code, "total_s": time.perf_counter() - t0,
        "max_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="benchmarks/bench_long_wav.py", description=__doc__.split("\n\n")[0])
    p.add_argument("model", type=Path, help="a fitted model folder (bayeshead fit ...)")
    p.add_argument("--minutes", type=float, default=30.0, help="length of the audio (default 30)")
    p.add_argument("--engine", choices=("auto", "numba", "numpy"), default=None, help="synth --engine (default: synth's default for --wav, numpy)")
    p.add_argument("--child", nargs=argparse.REMAINDER, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child is not None:
        _child(args.child)
        return 0
    with tempfile.TemporaryDirectory(prefix="bayeshead-bench-long-") as tmp:
        wav = Path(tmp) / f"long_{args.minutes:g}min.wav"
        _make_wav(wav, args.minutes)
        cli = ["synth", str(args.model), "--wav", str(wav), "--emotion", "neutral", "-o", str(Path(tmp) / "out"), "--no-plot"]
        if args.engine is not None:
            cli += ["--engine", args.engine]
        proc = subprocess.run([sys.executable, __file__, str(args.model), "--child", *cli], capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            print(proc.stderr[-2000:], file=sys.stderr)
            return 1
        r = json.loads(proc.stdout.strip().splitlines()[-1])
    mib, mb = r["max_rss_bytes"] / 2**20, r["max_rss_bytes"] / 1e6
    verdict = ("met" if mb <= TARGET_MB else "missed") if args.minutes == 30 else "applies to 30 min"
    engine = "" if args.engine is None else f" --engine {args.engine}"
    print(f"{args.minutes:g} min of audio: synth --wav{engine} in {r['total_s']:.1f} s, peak RSS {mib:.0f} MiB = {mb:.0f} MB "
          f"(target {TARGET_MB:g} MB for 30 min: {verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
