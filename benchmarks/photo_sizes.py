"""Accuracy against the photo's size: the same patterns photographed from 300 x 400 px to 12 MP.

Each of ``--patterns`` generated patterns (benchmarks/photo_accuracy.star_pattern, 3-24
radials, 0-3 rings) is rendered by glassfrac.photo.synth at the easy, medium and hard levels.
Sizes below the renderer's 768 x 1024 are that photo reduced with cv2.INTER_AREA, as a photo
is when it is downscaled for a web page or a message (a thin crack loses contrast, the
noise averages out); 2 MP (1200 x 1600) and 12 MP (3000 x 4000) are rendered at that size
(the cracks, the noise and the JPEG compression drawn at full resolution). Each photo is
analysed with the centre found. Reported per level and size: found, the radial count exact
and within max(1, 15 %) of the truth at the radius it was read on (as
benchmarks/photo_accuracy.py counts it), rings exact, the median centre error as a share of
the photo's short side, and the median analysis time. Writes
benchmarks/results/photo_sizes.json.

    .venv/bin/python benchmarks/photo_sizes.py [--patterns 40] [--seed0 7980000] [--workers 2]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time

import numpy as np

from _util import write_results

# Seeds 7980000 on were first run on commit 22ef86d (session 33; dev seeds 964509-964538 had
# been looked at before), then once more on the lower crack floors of small photos (session
# 33), and once more on the enlargement of small photos to MIN_SIDE in
# glassfrac/photo/_cracks.py (session 34, chosen on dev seeds 964509-964538 and
# 964541-964600, held out on 7980040-7980079 before this run).
SEED0 = 7_980_000
LEVELS = ("easy", "medium", "hard")
# (rows, cols); the renderer's own size is the one reduced from.
RENDERED = (768, 1024)
SIZES = ((300, 400), (480, 640), RENDERED, (1200, 1600), (3000, 4000))


@functools.lru_cache(maxsize=None)
def _capacity():
    import jax

    from glassfrac.pattern._generate import Capacity

    jax.config.update("jax_enable_x64", True)
    return Capacity()


def _one(job):
    """The records of one pattern at one level, one per size."""
    import cv2
    from photo_accuracy import star_pattern

    from glassfrac.photo import analyze
    from glassfrac.photo.synth import render_photo, truth_crossings

    seed, level = job
    pattern = star_pattern(seed, _capacity())
    base, base_truth = render_photo(pattern, seed=seed, level=level, size=RENDERED)
    out = []
    for size in SIZES:
        if size[0] > RENDERED[0]:
            img, truth = render_photo(pattern, seed=seed, level=level, size=size)
            s = 1.0
        else:
            img, truth = base, base_truth
            s = size[1] / RENDERED[1]
            if s != 1.0:
                img = cv2.resize(base, (size[1], size[0]), interpolation=cv2.INTER_AREA)
        t0 = time.perf_counter()
        m = analyze(img)
        seconds = time.perf_counter() - t0
        rec = {"seed": seed, "level": level, "size": f"{size[0]}x{size[1]}",
               "found": m.found, "seconds": seconds, "n": m.n_radial, "rings": m.n_rings,
               "truth_rings": truth["n_rings"]}
        if m.found:
            # The truth is read where the count was (in the rendered photo's pixels).
            t = truth_crossings(truth, m.count_radius_px / s)
            rec.update(
                truth=t, exact=m.n_radial == t,
                within=bool(abs(m.n_radial - t) <= max(1, 0.15 * t)),
                rings_exact=m.n_rings == truth["n_rings"],
                center_error=float(np.hypot(*(np.asarray(m.center_xy) / s
                                               - np.asarray(truth["center_xy"])))
                                   / min(RENDERED if s != 1.0 else size)))
        out.append(rec)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--patterns", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=SEED0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = [(args.seed0 + i, lv) for i in range(args.patterns) for lv in LEVELS]
    t0 = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        records = [r for recs in pool.map(_one, jobs, chunksize=1) for r in recs]
    summary = {}
    for lv in LEVELS:
        for size in SIZES:
            key = f"{size[0]}x{size[1]}"
            rs = [r for r in records if r["level"] == lv and r["size"] == key]
            got = [r for r in rs if r["found"]]
            row = summary.setdefault(lv, {})[key] = {
                "photos": len(rs),
                "found": float(np.mean([r["found"] for r in rs])),
                # Of all the photos: one turned down counts as wrong.
                "exact": float(np.mean([r.get("exact", False) for r in rs])),
                "within_max_1_15pct": float(np.mean([r.get("within", False) for r in rs])),
                "rings_exact": float(np.mean([r.get("rings_exact", False) for r in rs])),
                "center_error_median_of_short_side": (
                    float(np.median([r["center_error"] for r in got])) if got else None),
                "seconds_median": float(np.median([r["seconds"] for r in rs])),
            }
            ce = row["center_error_median_of_short_side"]
            ce = "-" if ce is None else f"{100 * ce:.2f}%"
            print(f"{lv:6s} {key:>9s}: found {row['found']:.3f}, exact {row['exact']:.3f}, "
                  f"within max(1,15%) {row['within_max_1_15pct']:.3f}, rings exact "
                  f"{row['rings_exact']:.3f}, centre off by {ce} of the short side, "
                  f"{row['seconds_median']:.2f} s (medians)", flush=True)
    name = "photo_sizes" if args.seed0 == SEED0 else f"photo_sizes-seed{args.seed0}"
    path = write_results(name, {"seed0": args.seed0, "patterns": args.patterns,
                                "workers": args.workers, "seconds": round(time.time() - t0),
                                "summary": summary, "records": records})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
