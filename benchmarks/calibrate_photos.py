"""Recovery from rendered photos: a synthetic photo set made with known parameters (several
speeds and thicknesses, two materials) -> manifest -> calibration -> is each true value inside
its 95% interval, and are the MAPs of k and beta within 10%?

The set: patterns from glassfrac.pattern.generate whose radial counts are negative-binomial
draws from TRUTH (k 2.1, beta 0.45, dispersion 25), photographed by
glassfrac.photo.synth.render_photo, analysed by glassfrac.photo.analyze through the manifest.
Three fits, to tell the model from the measurement:

* ``photos``: the counts the photo analysis extracted (the real pipeline);
* ``render_truth``: the same rows with the render's true crossing count of the counting circle
  as a hand count (what a perfect analysis would report);
* ``pattern_truth``: the generated patterns' radial counts (what the law drew).

    .venv/bin/python benchmarks/calibrate_photos.py [--n 48] [--size 500] [--level easy]
        [--materials soda-lime,pmma]

Writes benchmarks/results/calibrate_photos.json. Machine: 2 cores shared, 24 GiB, noisy.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import write_results  # noqa: E402

from glassfrac.calibrate import ChainTooShortWarning, calibrate, simulate_photos, write_manifest  # noqa: E402
from glassfrac.calibrate._synthetic import TRUTH  # noqa: E402


def _check(run) -> dict:
    par = run.calibration.parameters
    out = {}
    for name, truth in TRUTH.items():
        p = par[name]
        out[name] = {
            "truth": truth, "map": p["map"], "median": p["median"], "ci95": p["ci95"],
            "inside_ci95": bool(p["ci95"][0] <= truth <= p["ci95"][1]),
            "map_rel_error": p["map"] / truth - 1,
        }
    for name in ("k", "beta"):
        out[name]["map_within_10pct"] = bool(abs(out[name]["map_rel_error"]) < 0.10)
    for name in ("branch_prob", "branch_decay", "ring_scale", "ring_growth", "ring_scatter"):
        p = par[name]
        out[name] = {"informed": p["informed"], "map": p["map"], "median": p["median"], "ci95": p["ci95"]}
    out["n_observations"] = len(run.observations)
    out["skipped"] = [{"row": s.row, "reason": s.reason} for s in run.skipped]
    mc = run.calibration.record["diagnostics"]["mcmc"]
    out["acceptance_fraction"] = mc["acceptance_fraction"]
    out["ess_k"] = mc["ess"]["k"]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=48)
    ap.add_argument("--size", type=int, default=500)
    ap.add_argument("--level", default="easy")
    ap.add_argument("--walkers", type=int, default=32)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    # Glass and acrylic: PMMA's V* (about 1 to 20) sits far below glass's (20 to 1000), so the
    # set spans three decades of V* and pins the intercept k, which glass alone leaves as an
    # extrapolation strongly tied to beta.
    ap.add_argument("--materials", default="soda-lime,pmma")
    args = ap.parse_args()
    materials = tuple(m.strip() for m in args.materials.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t = time.perf_counter()
        rows, truths = simulate_photos(args.n, d, key=jr.key(args.seed), size_px=args.size,
                                       level=args.level, speeds=(1.0, 40.0), materials=materials,
                                       thicknesses=(2e-3, 10e-3))
        render_s = time.perf_counter() - t
        write_manifest(rows, d / "photos.csv")
        fits = {}
        timings = {"render_s": render_s}
        for label, column in (("render_truth", "n_radial_photo"), ("pattern_truth", "n_radial_pattern")):
            hand = [{**{k: v for k, v in r.items() if k != "photo"}, "radial_count": str(tr[column])}
                    for r, tr in zip(rows, truths)]
            write_manifest(hand, d / f"{label}.csv")
        for label in ("photos", "render_truth", "pattern_truth"):
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ChainTooShortWarning)
                run = calibrate(d / f"{label}.csv", seed=args.seed, walkers=args.walkers,
                                steps=args.steps, cache_dir=None, progress=False)
            timings[f"{label}_s"] = time.perf_counter() - t
            fits[label] = _check(run)
            if label == "photos":
                measured = {o.row: o.n_radial for o in run.observations}
        # Row r of the manifest is photo r - 2.
        pairs = [(measured[i + 2], tr["n_radial_photo"], tr["n_radial_pattern"])
                 for i, tr in enumerate(truths) if i + 2 in measured]
        m, photo_truth, pattern_truth = (np.array(x, dtype=float) for x in zip(*pairs))
        counts = {
            "n_photos": args.n, "n_analysed": len(pairs),
            "measured_over_render_truth_median": float(np.median(m / photo_truth)),
            "measured_over_render_truth_mean": float(np.mean(m / photo_truth)),
            "measured_minus_render_truth_mean": float(np.mean(m - photo_truth)),
            "exact_fraction": float(np.mean(m == photo_truth)),
            "within_10pct_fraction": float(np.mean(np.abs(m / photo_truth - 1) <= 0.10)),
            "render_truth_over_pattern_median": float(np.median(photo_truth / pattern_truth)),
        }
    figures = {
        "settings": {"n": args.n, "size_px": args.size, "level": args.level, "walkers": args.walkers,
                     "steps": args.steps, "seed": args.seed, "speeds_m_s": [1.0, 40.0],
                     "thicknesses_m": [2e-3, 10e-3], "materials": list(materials)},
        "truth": TRUTH,
        "counts": counts,
        "fits": fits,
        "timings_s": timings,
        "note": "machine: 2 cores shared with other jobs, 24 GiB, noisy",
    }
    print(json.dumps(figures, indent=2))
    write_results("calibrate_photos", figures)


if __name__ == "__main__":
    main()
