"""Threads for the independent pieces of one analysis (the filter scales of the crack map,
the candidate centres' scores): their NumPy, SciPy and OpenCV kernels release the GIL, so
on a machine with several cores they overlap, and the numbers are the same as in turn."""

from __future__ import annotations

import contextlib
import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

# Analyses running in threads of their own (`glassfrac analyze --workers N`) share one limit.
# When each set it and put back what it found on leaving, the first to leave lifted it under
# the others, and the last put back their limit of 1: BLAS stayed on one thread in the
# process for good (4 threads x 200 entries, every run).
_BLAS_LOCK = threading.Lock()
_blas_users = 0
_blas_limiter = None


def threads(n: int) -> ThreadPoolExecutor:
    """A pool of up to ``n`` threads, no more than the machine's cores."""
    return ThreadPoolExecutor(max_workers=max(1, min(n, os.cpu_count() or 1)))


@functools.lru_cache(maxsize=None)
def _controller():
    """The BLAS libraries of the process, found once: the analysis' own libraries (OpenCV
    and SciPy each bring an OpenBLAS besides NumPy's) are loaded first, so that all are."""
    import cv2  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextlib.contextmanager
def one_blas_thread():
    """A context in which BLAS runs on one thread: inside this module's threads, matrix
    products that each started threads of their own would fight over the same cores (the
    centre's halves took 2.5 times as long), and one thread gives the same numbers on any
    machine. (The limit holds for the whole process while any thread is in the context; the
    last to leave puts back the limits the first found.)"""
    global _blas_users, _blas_limiter
    with _BLAS_LOCK:
        if _blas_users == 0:
            _blas_limiter = _controller().limit(limits=1, user_api="blas")
        _blas_users += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _blas_users -= 1
            if _blas_users == 0:
                _blas_limiter.restore_original_limits()
                _blas_limiter = None
