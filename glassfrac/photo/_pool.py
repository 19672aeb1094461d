"""Threads for the independent pieces of one analysis (the filter scales of the crack map,
the candidate centres' scores): their NumPy, SciPy and OpenCV kernels release the GIL, so
on a machine with several cores they overlap, and the numbers are the same as in turn."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor


def threads(n: int) -> ThreadPoolExecutor:
    """A pool of up to ``n`` threads, no more than the machine's cores."""
    return ThreadPoolExecutor(max_workers=max(1, min(n, os.cpu_count() or 1)))
