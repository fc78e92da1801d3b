"""One fit of the scaling benchmark, in its own process so that its peak memory is its own.

usage: python _scaling_child.py N_PER_EMOTION SEED MAX_ITER

Generates a synthetic corpus of 4 x N_PER_EMOTION sentences, fits a
:class:`HeadMotionSynthesizer` on all of it and prints one JSON line:
fit seconds, resident memory after the imports and after generating the
corpus, and the process's peak resident memory (``VmHWM``), in bytes.
"""
from __future__ import annotations

import json
import resource
import sys
import time
import warnings


def _status_bytes(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024  # kB
    return -1


def _rss_bytes() -> int:
    return _status_bytes("VmRSS")


def main(argv: list[str]) -> int:
    n_per, seed, max_iter = int(argv[1]), int(argv[2]), int(argv[3])
    from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
    from bayeshead.synthetic import generate_corpus

    rss_imports = _rss_bytes()
    corpus = generate_corpus(n_sentences=n_per, rng=seed)
    rss_corpus = _rss_bytes()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        HeadMotionSynthesizer(rng=seed, max_iter=max_iter).fit(corpus)
    seconds = time.perf_counter() - t0
    # VmHWM is the peak of this process image; ru_maxrss is not: Linux carries the forking
    # parent's peak over fork + exec, so it reported the benchmark runner's peak (measured).
    peak = _status_bytes("VmHWM")
    if peak < 0:  # not Linux: ru_maxrss (kilobytes on Linux, bytes on macOS)
        ru = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        peak = ru if sys.platform == "darwin" else ru * 1024
    print(json.dumps({
        "sentences": len(corpus),
        "seconds_of_speech": float(sum(u.duration for u in corpus)),
        "fit_seconds": seconds,
        "rss_after_imports_bytes": rss_imports,
        "rss_after_corpus_bytes": rss_corpus,
        "peak_rss_bytes": peak,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
