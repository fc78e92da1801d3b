"""Shared pieces of the benchmark suite: targets, timing, machine description, output files.

Every benchmark module exposes ``run(ctx) -> Section``: the targets it
measured and a JSON-ready ``details`` dict (sizes, raw timings, warm-up
times, equality checks). :func:`write_results` turns the collected sections
into ``results.json`` and ``results.md``.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

import numpy as np

from bayeshead._io import write_text

RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
SCHEMA_VERSION = 1


# ----------------------------------------------------------------------------
# targets


@dataclasses.dataclass(frozen=True)
class Target:
    """One measured quantity against its goal.

    Attributes
    ----------
    name : str
        What was measured (one line).
    measured : float or None
        The value, None when it could not be measured (see ``note``).
    unit : str
        Unit of ``measured`` and ``threshold``.
    comparison : {"<=", ">="}
        How ``measured`` must compare with ``threshold`` to meet the target.
    threshold : float
    note : str
        Why a value is missing, or how it was obtained (e.g. extrapolated).
    failed : bool
        The measurement itself shows the goal was not reached whatever the
        number says (e.g. a sampler that never converged).
    """

    name: str
    measured: float | None
    unit: str
    comparison: str
    threshold: float
    note: str = ""
    failed: bool = False

    @property
    def met(self) -> bool | None:
        if self.failed:
            return False
        if self.measured is None or not math.isfinite(self.measured):
            return None
        if self.comparison == "<=":
            return bool(self.measured <= self.threshold)
        return bool(self.measured >= self.threshold)

    def to_json(self) -> dict:
        measured = None if self.measured is None or not math.isfinite(self.measured) else float(self.measured)
        return {
            "name": self.name,
            "measured": measured,
            "unit": self.unit,
            "target": f"{self.comparison} {self.threshold:g}",
            "comparison": self.comparison,
            "threshold": float(self.threshold),
            "met": self.met,
            "note": self.note,
        }


def at_most(name: str, measured, threshold: float, unit: str, note: str = "", *, failed: bool = False) -> Target:
    return Target(name, None if measured is None else float(measured), unit, "<=", float(threshold), note, failed)


def at_least(name: str, measured, threshold: float, unit: str, note: str = "", *, failed: bool = False) -> Target:
    return Target(name, None if measured is None else float(measured), unit, ">=", float(threshold), note, failed)


@dataclasses.dataclass(frozen=True)
class Section:
    """What one benchmark module returns."""

    name: str
    targets: list[Target]
    details: dict
    seconds: float = 0.0


@dataclasses.dataclass(frozen=True)
class Context:
    """Run-wide settings handed to every benchmark."""

    quick: bool
    seed: int
    workdir: Path  # scratch space (WAV files etc.), removed at the end of the run
    log: Callable[[str], None]
    cache: dict = dataclasses.field(default_factory=dict)  # things several benchmarks share (the fitted demo model)


# ----------------------------------------------------------------------------
# timing


@dataclasses.dataclass(frozen=True)
class Timing:
    """Best-of-N wall time of a call, with the warm-up call(s) kept apart."""

    best: float  # seconds
    times: tuple[float, ...]
    warmup: tuple[float, ...]

    def to_json(self) -> dict:
        return {
            "best_s": self.best,
            "median_s": float(np.median(self.times)),
            "repeats": len(self.times),
            "times_s": list(self.times),
            "warmup_s": list(self.warmup),
        }


def best_of(fn: Callable[[], object], *, repeats: int, warmup: int = 1, budget: float | None = None) -> Timing:
    """Call ``fn`` ``warmup`` times untimed-as-result, then ``repeats`` times; keep the fastest.

    The minimum is the least noisy estimate of the cost on a shared machine
    (other processes only ever add time). ``budget`` (seconds) stops the
    repeats early once at least one timed call has been made and the total
    exceeds it.
    """
    warm = []
    for _ in range(warmup):
        t0 = time.perf_counter()
        fn()
        warm.append(time.perf_counter() - t0)
    times = []
    start = time.perf_counter()
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if budget is not None and time.perf_counter() - start > budget:
            break
    return Timing(min(times), tuple(times), tuple(warm))


def power_law_exponent(sizes, seconds) -> float:
    """Least-squares slope ``p`` of ``log t = p log n + c``."""
    x, y = np.log(np.asarray(sizes, float)), np.log(np.asarray(seconds, float))
    return float(np.polyfit(x, y, 1)[0])


# ----------------------------------------------------------------------------
# machine


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def peak_rss_bytes() -> int | None:
    """Peak resident memory of this process so far (``VmHWM``), None where /proc is missing."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def machine_info() -> dict:
    """CPU, cores, load and the versions of everything the benchmarks compare."""
    import torch

    try:
        load = list(os.getloadavg())
    except OSError:
        load = None
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": affinity,
        "load_average_1_5_15": load,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "numba": _version("numba"),
        "pomegranate": _version("pomegranate"),
        "hmmlearn": _version("hmmlearn"),
        "numpy-quaternion": _version("numpy-quaternion"),
        "praat-parselmouth": _version("praat-parselmouth"),
        "emcee": _version("emcee"),
        "bayeshead": _version("bayeshead"),
    }


# ----------------------------------------------------------------------------
# output


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _fmt(v: float | None) -> str:
    if v is None:
        return "n/a"
    a = abs(v)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{v:.3g}"
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    return f"{v:.3g}"


def markdown_table(targets: list[dict]) -> str:
    """The targets as a markdown table (one row each)."""
    lines = ["| target | measured | goal | status |", "|---|---:|---|---|"]
    for t in targets:
        status = {True: "met", False: "**missed**", None: "not measured"}[t["met"]]
        unit = f" {t['unit']}" if t["unit"] else ""
        note = f" ({t['note']})" if t.get("note") else ""
        lines.append(f"| {t['name']} | {_fmt(t['measured'])}{unit} | {t['target']}{unit} | {status}{note} |")
    return "\n".join(lines)


def build_results(machine: dict, quick: bool, sections: list[Section], seconds: float) -> dict:
    return _jsonable(
        {
            "schema_version": SCHEMA_VERSION,
            "machine": machine,
            "quick": quick,
            "total_seconds": seconds,
            "targets": [dict(t.to_json(), section=s.name) for s in sections for t in s.targets],
            "details": {s.name: dict(s.details, section_seconds=s.seconds) for s in sections},
        }
    )


def write_results(folder: Path, results: dict) -> tuple[Path, Path]:
    """Write ``results.json`` and ``results.md`` into ``folder`` (atomically, each)."""
    folder.mkdir(parents=True, exist_ok=True)
    js, md = folder / RESULTS_JSON, folder / RESULTS_MD
    write_text(js, json.dumps(results, indent=2, allow_nan=False) + "\n")
    m = results["machine"]
    mode = "quick (small sizes: checks that the code runs, the numbers are not the targets' sizes)" if results["quick"] else "full"
    head = [
        "# bayeshead benchmarks",
        "",
        f"Mode: {mode}. Total {results['total_seconds']:.0f} s.",
        f"Machine: {m['cpu']}, {m['cores']} cores, load average {m['load_average_1_5_15']} at the start; "
        f"Python {m['python']}, numpy {m['numpy']}, torch {m['torch']}, pomegranate {m['pomegranate']}, "
        f"hmmlearn {m['hmmlearn']}, numpy-quaternion {m['numpy-quaternion']}.",
        "",
    ]
    write_text(md, "\n".join(head) + markdown_table(results["targets"]) + "\n")
    return js, md
