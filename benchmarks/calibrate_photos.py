"""Recovery from rendered photos: a synthetic photo set made with known parameters (several
speeds and thicknesses, two materials) -> manifest -> calibration -> is each true value inside
its 95% interval, and are the MAPs of k and beta within 10%?

The set: patterns from glassfrac.pattern.generate whose radial counts are negative-binomial
draws from TRUTH (k 2.1, beta 0.45, dispersion 25), photographed by
glassfrac.photo.synth.render_photo, analysed by glassfrac.photo.analyze through the manifest.
Three fits, to tell the model from the measurement:

* ``photos``: the counts the photo analysis extracted (the real pipeline: each photo count is
  modelled as the visible lines on the analysis's counting circle, with branching and
  crowding; glassfrac.calibrate._model);
* ``photos_given_centres``: the same with the impact centres in the manifest (center_x,
  center_y), as a user who clicked them would give: the photos of a single crack, which an
  automatic centre cannot tell from no star, then count 1 instead of being left out;
* ``render_truth``: the render's true visible crossings of its counting circle
  (glassfrac.photo.synth.truth_crossings: what a perfect analysis would report), given to the
  model as photo measurements (count radius, mean drawn crack width, pixel scale);
* ``render_truth_as_radials``: the same counts as hand counts, i.e. taken for the number of
  radials (the model before the measurement model; shows what it corrects);
* ``pattern_truth``: the generated patterns' radial counts (what the law drew).

    .venv/bin/python benchmarks/calibrate_photos.py [--n 160] [--seed 0] [--size 1000] [--level easy]
        [--materials soda-lime,pmma]

Writes benchmarks/results/calibrate_photos-seed<N>.json (one file per seed: the recovery of one
set of photos depends on its draw, so it is quoted over several). Machine: 2 cores shared,
24 GiB, noisy.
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

import jax.numpy as jnp  # noqa: E402
import jax.random as jr  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _util import write_results  # noqa: E402

from glassfrac.calibrate import (  # noqa: E402
    ChainTooShortWarning,
    calibrate,
    calibrate_observations,
    read_manifest,
    simulate_photos,
    write_manifest,
)
from glassfrac.calibrate._model import expected_observed_count_jit, to_unconstrained  # noqa: E402
from glassfrac.calibrate._pipeline import observation  # noqa: E402
from glassfrac.calibrate._synthetic import TRUTH  # noqa: E402


# What the patterns were generated with (pattern_params defaults for annealed glass and PMMA).
GENERATOR = {"branch_prob": 0.02, "branch_decay": 2.0}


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
        if name in GENERATOR:
            out[name]["generator"] = GENERATOR[name]
    # The model's mean count at the true parameters against what was counted (the measurement
    # model's check on this set: about 1 for the render's truth; the analysis's own error
    # shows as the ratio for the photos).
    u = to_unconstrained({**TRUTH, **GENERATOR})
    mean = np.asarray(expected_observed_count_jit(jnp.asarray(u), run.data))[:len(run.observations)]
    counted = np.array([o.n_radial for o in run.observations], dtype=float)
    out["counted_over_model_at_truth"] = {"median": float(np.median(counted / mean)),
                                          "mean": float(np.mean(counted / mean)),
                                          "sum_ratio": float(counted.sum() / mean.sum())}
    out["n_observations"] = len(run.observations)
    out["skipped"] = [{"row": s.row, "reason": s.reason} for s in run.skipped]
    mc = run.calibration.record["diagnostics"]["mcmc"]
    out["acceptance_fraction"] = mc["acceptance_fraction"]
    out["ess_k"] = mc["ess"]["k"]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=160)
    # 1000 px: at 500 px the cracks of the high-count breaks (50 radials) crowd into each
    # other on the counting circle and the analysis over-counts by half on average.
    ap.add_argument("--size", type=int, default=1000)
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
        # The same photos with the impact centres given (as a user who clicked them would):
        # single-crack photos then count as 1 instead of being left out as no star.
        write_manifest([{**r, "center_x": f"{tr['center_xy'][0]:.1f}",
                         "center_y": f"{tr['center_xy'][1]:.1f}"} for r, tr in zip(rows, truths)],
                       d / "photos_given_centres.csv")
        fits = {}
        timings = {"render_s": render_s}
        for label, column in (("render_truth_as_radials", "n_radial_photo"),
                              ("pattern_truth", "n_radial_pattern")):
            hand = [{**{k: v for k, v in r.items() if k != "photo"}, "radial_count": str(tr[column])}
                    for r, tr in zip(rows, truths)]
            write_manifest(hand, d / f"{label}.csv")
        # The render's truth as photo measurements: what a perfect analysis would report.
        photo_rows = read_manifest(d / "photos.csv").rows
        render_obs = [observation(r, {"n_radial": tr["n_radial_photo"],
                                      "count_radius_px": tr["count_radius_px"],
                                      "crack_width_px": tr["crack_width_px"]})
                      for r, tr in zip(photo_rows, truths)]
        for label in ("photos", "photos_given_centres", "render_truth", "render_truth_as_radials",
                      "pattern_truth"):
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ChainTooShortWarning)
                if label == "render_truth":
                    run = calibrate_observations(render_obs, seed=args.seed, walkers=args.walkers,
                                                 steps=args.steps)
                else:
                    run = calibrate(d / f"{label}.csv", seed=args.seed, walkers=args.walkers,
                                    steps=args.steps, cache_dir=None, progress=False)
            timings[f"{label}_s"] = time.perf_counter() - t
            fits[label] = _check(run)
            if label == "photos":
                measured = {o.row: o.n_radial for o in run.observations}
                analysis = {o.row: o.measurement for o in run.observations}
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
            "render_truth_over_pattern_mean": float(np.mean(photo_truth / pattern_truth)),
        }
        # What the analysis reports for the measurement model, against the render's truth.
        geo = [(analysis[i + 2].get("count_radius_px"), tr["count_radius_px"],
                analysis[i + 2].get("crack_width_px"), tr["crack_width_px"])
               for i, tr in enumerate(truths) if i + 2 in analysis]
        geo = [g for g in geo if None not in g]
        if geo:
            a_r, t_r, a_w, t_w = (np.array(x, dtype=float) for x in zip(*geo))
            counts["count_radius_over_render_median"] = float(np.median(a_r / t_r))
            counts["crack_width_px_median"] = float(np.median(a_w))
            counts["render_crack_width_px_median"] = float(np.median(t_w))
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
    write_results(f"calibrate_photos-seed{args.seed}", figures)


if __name__ == "__main__":
    main()
