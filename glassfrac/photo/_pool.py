"""Threads for the independent pieces of one analysis (the filter scales of the crack map,
the candidate centres' scores): their NumPy, SciPy and OpenCV kernels release the GIL, so
on a machine with several cores they overlap, and the numbers are the same as in turn."""

from __future__ import annotations

import contextlib
import functools
import os
from concurrent.futures import ThreadPoolExecutor


def threads(n: int) -> ThreadPoolExecutor:
    """A pool of up to ``n`` threads, no more than the machine's cores."""
    return ThreadPoolExecutor(max_workers=max(1, min(n, os.cpu_count() or 1)))


@functools.lru_cache(maxsize=None)
def _controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread() -> contextlib.AbstractContextManager:
    """A context in which BLAS runs on one thread: inside this module's threads, matrix
    products that each started threads of their own would fight over the same cores (the
    centre's halves took 2.5 times as long), and one thread gives the same numbers on any
    machine. (The limit holds for the whole process while the context is open.)"""
    return _controller().limit(limits=1, user_api="blas")
