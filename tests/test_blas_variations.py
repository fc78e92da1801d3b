"""The reproducibility tests again, under other BLAS kernels and thread counts.

The developers' and users' machines differ (Intel, AMD, ARM; 2 or 64 cores),
and OpenBLAS picks another kernel per CPU family and per thread count, so
the last bits of float sums change from one machine to the next. Every test
marked ``reproducibility`` (results compared across runs, processes, n_jobs
or with the stored regression reference) is run here once more in a fresh
interpreter under each setting below, so that an assertion that only holds
for this machine's kernel fails here rather than on the next machine:

- ``OMP_NUM_THREADS`` = 1 and 2 (OpenBLAS, numba and torch read it; 2 is
  skipped where it is the machine's own default, as on a 2-core machine:
  the main test run is then that variation);
- ``OPENBLAS_CORETYPE`` = Haswell and Prescott (x86-64 only; numpy's wheels
  bundle a DYNAMIC_ARCH OpenBLAS that honours it). Prescott is the oldest
  SSE3 kernel, Haswell the AVX2 one: two different kernels on any current
  x86-64 processor, whatever it picks by itself.

Each child first checks with threadpoolctl that the setting took effect,
so a setting that is silently ignored cannot pass as a variation.

Each variation reruns the reproducibility tests (2.5-3 min here), so
``make test`` runs one that changes both at once, the oldest kernel on one
thread (``Prescott+1-thread``, the setting a bug report from another machine
is first reproduced with); ``BAYESHEAD_BLAS_MATRIX=full`` runs the four
single variations above instead (about 11 min).
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from conftest import REPO

FULL_MATRIX = {
    "1-thread": {"OMP_NUM_THREADS": "1"},
    "2-threads": {"OMP_NUM_THREADS": "2"},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
}
COMBINED = {"Prescott+1-thread": {"OPENBLAS_CORETYPE": "Prescott", "OMP_NUM_THREADS": "1"}}
VARIATIONS = FULL_MATRIX if os.environ.get("BAYESHEAD_BLAS_MATRIX", "").lower() == "full" else COMBINED
# the kernel threadpoolctl reports for each OPENBLAS_CORETYPE: numpy's OpenBLAS build
# has no separate Prescott kernel set and runs its oldest one, reported as "Katmai"
# (measured: its float sums differ from both the machine's own kernel and Haswell's)
REPORTED = {"haswell": {"haswell"}, "prescott": {"prescott", "katmai"}}
X86 = platform.machine().lower() in ("x86_64", "amd64")

PROBE = (
    "import json, numpy, threadpoolctl; "
    "print(json.dumps([i for i in threadpoolctl.threadpool_info() if i.get('internal_api') == 'openblas']))"
)


def _default_blas_threads() -> int:
    from threadpoolctl import threadpool_info

    return max(i["num_threads"] for i in threadpool_info() if i.get("internal_api") == "openblas")


def _env(settings: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        env.pop(key, None)  # the machine's own settings would mask the variation
    env.update(settings)
    return env


@pytest.mark.slow
@pytest.mark.parametrize("name", list(VARIATIONS))
def test_reproducibility_tests_pass_under(name):
    settings = VARIATIONS[name]
    if "OPENBLAS_CORETYPE" in settings and not X86:
        pytest.skip(f"OPENBLAS_CORETYPE={settings['OPENBLAS_CORETYPE']} names an x86-64 kernel; this is {platform.machine()}")
    env = _env(settings)
    if name == "2-threads" and _default_blas_threads() == 2:
        pytest.skip("this machine's own default is 2 BLAS threads: the main test run is this variation")
    probe = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    libs = json.loads(probe.stdout)
    assert libs, "numpy's OpenBLAS not found by threadpoolctl"
    for lib in libs:
        if "OPENBLAS_CORETYPE" in settings:
            assert lib["architecture"].lower() in REPORTED[settings["OPENBLAS_CORETYPE"].lower()], lib
        if "OMP_NUM_THREADS" in settings:
            assert lib["num_threads"] == min(int(settings["OMP_NUM_THREADS"]), os.cpu_count() or 1), lib
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-m", "reproducibility", "-p", "no:cacheprovider", "tests"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=1800,
    )
    tail = "\n".join((run.stdout + run.stderr).splitlines()[-40:])
    print(f"\n{name}: {json.dumps(settings)}\n{tail}")
    assert run.returncode == 0, f"reproducibility tests failed under {settings}:\n{tail}"
