"""Parallel work: ``n_jobs`` as joblib reads it, and one-thread settings of process-wide pools.

Small numeric kernels (6 x 6 Cholesky factors, products of a few thousand
rows) gain nothing from intra-op threads, and on a busy machine their
synchronisation makes each call several times slower; parallel work in
bayeshead runs over independent units (models, sentences, emotions) with
joblib instead, each worker on one thread.
"""
from __future__ import annotations

import contextlib
import numbers
import threading

from bayeshead._errors import InputError


def check_n_jobs(n_jobs) -> int | None:
    """``n_jobs`` as joblib reads it: None or a non-zero integer (InputError otherwise)."""
    if n_jobs is None:
        return None
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, numbers.Integral) or n_jobs == 0:
        raise InputError(f"n_jobs: expected None or a non-zero integer (1: serial, -1: all cores), got {n_jobs!r}")
    return int(n_jobs)


def n_workers(n_jobs: int | None) -> int:
    """How many workers joblib would use for ``n_jobs`` (1 means: run in this process)."""
    if n_jobs == 1:
        return 1
    from joblib import effective_n_jobs

    return max(int(effective_n_jobs(n_jobs)), 1)


class OneThread:
    """Reference-counted "one thread" setting of a process-wide thread pool.

    The first user saves the setting and limits it, the last one restores
    it. A plain save/restore is wrong when several fits or batches run in
    threads of one process (joblib's threading backend): one finishing
    first would give the others their threads back, and the last would
    leave the caller limited for good.

    Parameters
    ----------
    limit : callable() -> saved
        Limits the pool to one thread and returns what ``restore`` needs.
    restore : callable(saved)
    """

    def __init__(self, limit, restore):
        self._limit, self._restore = limit, restore
        self._lock = threading.Lock()
        self._users = 0
        self._saved = None

    @contextlib.contextmanager
    def __call__(self):
        with self._lock:
            if self._users == 0:
                self._saved = self._limit()
            self._users += 1
        try:
            yield
        finally:
            with self._lock:
                self._users -= 1
                if self._users == 0:
                    self._restore(self._saved)


def _limit_blas():
    from threadpoolctl import threadpool_limits  # scikit-learn depends on it

    return threadpool_limits(limits=1, user_api="blas")


single_thread_blas = OneThread(_limit_blas, lambda limiter: limiter.restore_original_limits())
"""Context manager: one BLAS thread (threadpoolctl) while any user is inside."""
