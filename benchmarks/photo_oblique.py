"""Oblique views: rings counted on photos squashed as a pane seen at an angle is.

Each of ``--patterns`` generated patterns (benchmarks/photo_accuracy.star_pattern, 3-24
radials, 0-3 rings) is rendered by glassfrac.photo.synth at the easy and medium levels, and
the photo is squashed across x (even seeds) or y (odd seeds) with cv2.resize to axis ratios
1, 0.9, 0.8, 0.7 and 0.6 (a view 0, 26, 37, 46 and 53 degrees from the pane's normal): its
rings become ellipses whose long semi-axes are the rendered rings' radii. Each photo is
analysed as glassfrac does (rings looked for on ellipses, see SQUASH_GAIN in
glassfrac/photo/_count.py) and on circles alone (SQUASH_GAIN infinite, as before that), in
one run. Reported per level and ratio: found, rings exact, the median relative error of
the ring radii where the count is exact, and of the axis ratio and its direction where
rings were found on ellipses. Writes benchmarks/results/photo_oblique.json.

    .venv/bin/python benchmarks/photo_oblique.py [--patterns 40] [--seed0 7970000] [--workers 2]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time

import numpy as np

from _util import write_results

# The rule was tried on dev seeds 964479-964508 (session 32); 7970000 on were first run on it
# as it stands.
SEED0 = 7_970_000
LEVELS = ("easy", "medium")
RATIOS = (1.0, 0.9, 0.8, 0.7, 0.6)


@functools.lru_cache(maxsize=None)
def _capacity():
    import jax

    from glassfrac.pattern._generate import Capacity

    jax.config.update("jax_enable_x64", True)
    return Capacity()


def _one(job):
    """The records of one pattern at one level: one per ratio and way of looking."""
    import cv2
    from photo_accuracy import star_pattern

    import glassfrac.photo._count as count_mod
    from glassfrac.photo import analyze
    from glassfrac.photo.synth import render_photo

    seed, level = job
    img, truth = render_photo(star_pattern(seed, _capacity()), seed=seed, level=level)
    h, w = img.shape[:2]
    across = "x" if seed % 2 == 0 else "y"
    out = []
    for q in RATIOS:
        size = (int(round(w * q)), h) if across == "x" else (w, int(round(h * q)))
        im = img if q == 1 else cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        for way, gain in (("ellipses", count_mod.SQUASH_GAIN), ("circles", float("inf"))):
            saved, count_mod.SQUASH_GAIN = count_mod.SQUASH_GAIN, gain
            try:
                m = analyze(im)
            finally:
                count_mod.SQUASH_GAIN = saved
            rec = {"seed": seed, "level": level, "ratio": q, "across": across, "way": way,
                   "found": m.found, "truth_rings": truth["n_rings"], "rings": m.n_rings,
                   "exact": bool(m.found and m.n_rings == truth["n_rings"]),
                   "ring_axis_ratio": m.ring_axis_ratio, "ring_axis_deg": m.ring_axis_deg}
            if rec["exact"] and m.n_rings:
                rec["radius_error"] = float(np.median(
                    np.abs(np.subtract(m.ring_radii_px, truth["ring_radii_px"]))
                    / np.asarray(truth["ring_radii_px"])))
            out.append(rec)
    return out


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--patterns", type=int, default=40)
    ap.add_argument("--seed0", type=int, default=SEED0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = [(args.seed0 + i, lv) for i in range(args.patterns) for lv in LEVELS]
    t0 = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        records = [r for recs in pool.map(_one, jobs, chunksize=2) for r in recs]
    summary = {}
    for lv in LEVELS:
        for q in RATIOS:
            row = summary.setdefault(lv, {}).setdefault(str(q), {})
            for way in ("ellipses", "circles"):
                rs = [r for r in records if r["level"] == lv and r["ratio"] == q
                      and r["way"] == way]
                squashed = [r for r in rs if r["rings"] and (r["ring_axis_ratio"] or 1) < 1]
                row[way] = {
                    "photos": len(rs),
                    "found": float(np.mean([r["found"] for r in rs])),
                    "rings_exact": float(np.mean([r["exact"] for r in rs])),
                    "ring_radius_error_median": _median(r.get("radius_error") for r in rs),
                    "seen_on_ellipses": len(squashed),
                    "axis_ratio_error_median": _median(
                        abs(r["ring_axis_ratio"] / q - 1) for r in squashed),
                    "axis_deg_error_median": _median(
                        abs((r["ring_axis_deg"] - (0.0 if r["across"] == "x" else 90.0) + 90)
                            % 180 - 90) for r in squashed),
                }
            e, c = row["ellipses"], row["circles"]
            fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
            print(f"{lv:6s} ratio {q:.1f}: rings exact {e['rings_exact']:.3f} (on circles "
                  f"{c['rings_exact']:.3f}), found {e['found']:.3f} ({c['found']:.3f}); on "
                  f"ellipses in {e['seen_on_ellipses']} photos, axis ratio off by "
                  f"{fmt(e['axis_ratio_error_median'])}, direction by "
                  f"{fmt(e['axis_deg_error_median'])} deg (medians)")
    name = "photo_oblique" if args.seed0 == SEED0 else f"photo_oblique-seed{args.seed0}"
    path = write_results(name, {"seed0": args.seed0, "patterns": args.patterns,
                                "seconds": round(time.time() - t0), "summary": summary,
                                "records": records})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
