"""Speed of ``glassfrac.photo.analyze`` on 2 MP and 12 MP photos (medians of several runs).

The photos are rendered (medium level) from a hand-made star at 1200x1600 and 3000x4000 px;
the time covers the analysis of the decoded array (wall clock, and the CPU time of all the
process' threads, which other load on the machine sways less), and separately decode +
analysis of a JPEG file. Busy photos take longer (more crack pieces to join, second looks),
so the same star is also rendered at 2 and 12 MP at the hard level over scikit-image scenes
(seeds 2-13), each photo timed ``--busy-runs`` times: their median, and the slowest photo's.
Writes benchmarks/results/photo_speed.json.

    .venv/bin/python benchmarks/photo_speed.py [--runs 5] [--busy-runs 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from glassfrac.photo import analyze
from glassfrac.photo.synth import handmade_star, render_photo


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--busy-runs", type=int, default=3)
    args = ap.parse_args()
    pat = handmade_star(1, n_radial=14, n_rings=2)
    out = {"machine": f"{platform.processor() or platform.machine()}, 2 cores shared, 24 GiB, noisy",
           "runs": args.runs, "results": {}}
    targets = {"2MP": 0.5, "12MP": 2.0}
    for name, size in (("2MP", (1200, 1600)), ("12MP", (3000, 4000))):
        img, truth = render_photo(pat, seed=2, level="medium", size=size)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "p.jpg"
            cv2.imwrite(str(path), img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
            analyze(img)  # warm-up: imports and caches
            arr, cpu, full = [], [], []
            for _ in range(args.runs):
                t, c = time.perf_counter(), time.process_time()
                m = analyze(img)
                arr.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
                t = time.perf_counter()
                analyze(path)
                full.append(time.perf_counter() - t)
        res = {"array_s_median": float(np.median(arr)), "file_s_median": float(np.median(full)),
               "array_cpu_s_median": float(np.median(cpu)),
               "target_s": targets[name], "n_radial": m.n_radial, "truth": truth["n_radial"]}
        out["results"][name] = res
        print(f"{name}: analyze(array) {res['array_s_median']:.3f} s (CPU time, all threads: "
              f"{res['array_cpu_s_median']:.3f} s), analyze(jpeg file) "
              f"{res['file_s_median']:.3f} s (target {targets[name]} s)")
    for name, size in (("2MP", (1200, 1600)), ("12MP", (3000, 4000))):
        per_photo, cpu = [], []
        for seed in range(2, 14):
            img, _ = render_photo(pat, seed=seed, level="hard", size=size,
                                  overrides={"background": ("scene",)})
            analyze(img)  # warm-up
            arr, cp = [], []
            for _ in range(args.busy_runs):
                t, c = time.perf_counter(), time.process_time()
                analyze(img)
                arr.append(time.perf_counter() - t)
                cp.append(time.process_time() - c)
            per_photo.append(float(np.median(arr)))
            cpu.append(float(np.median(cp)))
        res = {"array_s_median": float(np.median(per_photo)), "array_s_slowest": max(per_photo),
               "array_cpu_s_median": float(np.median(cpu)), "array_s_per_photo": per_photo,
               "target_s": targets[name], "photos": "hard level, scene backgrounds, seeds 2-13"}
        out["results"][f"{name}_busy"] = res
        print(f"{name} busy (12 photos): analyze(array) median {res['array_s_median']:.3f} s, "
              f"slowest {res['array_s_slowest']:.3f} s (CPU time, all threads: "
              f"{res['array_cpu_s_median']:.3f} s; target {targets[name]} s)")
    p = Path(__file__).parent / "results" / "photo_speed.json"
    p.write_text(json.dumps(out, indent=1))
    print(f"wrote {p}")


if __name__ == "__main__":
    main()
