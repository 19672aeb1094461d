"""Calibration speed: MAP for 100 observations (after compilation) and emcee with 32 walkers x
2000 steps. Targets: MAP < 2 s, emcee < 30 s. Medians of several runs; writes
benchmarks/results/calibrate_speed.json (``--no-write``: print only).

``--photos``: the same counts as photo counts (counting circle of 40 px, crack width 2 px,
0.5 mm/px, centres found by the analysis, so the photo measurement model with branching,
crowding and the truncation below 2 is in the likelihood),
for the cost of that model; the figures then go under ``photo_counts`` in the file. The law's
counts taken as visible counts on so small a circle are far more crowded than real photos
(kernel windows of about 80 crossing counts per row; the cost grows with their total).

    .venv/bin/python benchmarks/calibrate_speed.py [--repeats 3] [--photos] [--no-write]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.random as jr  # noqa: E402

from glassfrac.calibrate import (  # noqa: E402
    ChainTooShortWarning,
    build_data,
    fit_map,
    observation,
    sample_posterior,
    simulate_counts,
)
from glassfrac.calibrate._manifest import _parse_row  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--photos", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    rows = simulate_counts(100, key=jr.key(0))
    obs = [observation(_parse_row(r, i + 2, Path("."))) for i, r in enumerate(rows)]
    if args.photos:
        for o in obs:
            o.measurement = {"n_radial": o.n_radial, "count_radius_px": 40.0, "crack_width_px": 2.0,
                             "center_given": False}
            o.pixel_scale = 5e-4
    data = build_data(obs)
    t = time.perf_counter()
    best = fit_map(data)
    compile_s = time.perf_counter() - t
    map_times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        best = fit_map(data)
        map_times.append(time.perf_counter() - t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ChainTooShortWarning)
        sample_posterior(data, best, seed=0, walkers=32, steps=20)  # compile
        mc_times = []
        for i in range(args.repeats):
            t = time.perf_counter()
            post = sample_posterior(data, best, seed=i, walkers=32, steps=2000)
            mc_times.append(time.perf_counter() - t)
    out = {
        "machine": f"{platform.machine()}, 2 cores shared, 24 GiB, noisy (other jobs running)",
        "n_observations": 100,
        "count_model": "photo counts (branching and crowding)" if args.photos else "hand counts",
        "kernel_entries": int(jax.numpy.isfinite(data.kernel_log).sum()) if args.photos else None,
        "map_first_call_with_compile_s": compile_s,
        "map_s_median": statistics.median(map_times),
        "map_s_all": map_times,
        "map_target_s": 2.0,
        "emcee_32x2000_s_median": statistics.median(mc_times),
        "emcee_s_all": mc_times,
        "emcee_target_s": 30.0,
        "acceptance_fraction": post.acceptance_fraction,
        "autocorr_time_k": post.autocorr_time["k"],
    }
    print(json.dumps(out, indent=2))
    if args.no_write:
        return
    path = Path(__file__).parent / "results" / "calibrate_speed.json"
    path.parent.mkdir(exist_ok=True)
    if args.photos:
        old = json.loads(path.read_text()) if path.exists() else {}
        out = {**old, "photo_counts": out}
    else:
        old = json.loads(path.read_text()) if path.exists() else {}
        if "photo_counts" in old:
            out["photo_counts"] = old["photo_counts"]
    path.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
