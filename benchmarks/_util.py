"""Shared helpers for the benchmark scripts: timing medians, machine description, results."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> str:
    try:
        mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError):
        mem = float("nan")
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {mem:.0f} GiB, {platform.system()}"


def median_time(fn, repeats: int = 7, warmup: int = 1) -> tuple[float, list[float]]:
    """Median wall time [s] of ``fn()`` over ``repeats`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), times


def write_results(name: str, figures: dict) -> Path:
    """Write ``figures`` with the machine and date to ``benchmarks/results/<name>.json``."""
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f"{name}.json"
    data = {"benchmark": name, "machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M"),
            **figures}
    out.write_text(json.dumps(data, indent=2) + "\n")
    return out
