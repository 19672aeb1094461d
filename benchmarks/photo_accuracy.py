"""Accuracy of ``glassfrac.photo.analyze`` on rendered photographs of generated patterns.

Patterns come from the JAX generator (glassfrac.pattern.generate) with radial counts 3-24 and
0-3 rings; each is rendered by glassfrac.photo.synth at every difficulty level. The seeds
(SEED0 and up) were never used while the analysis was developed, but have since helped accept
or reject changes; seeds 7780000 on (set D) are kept for reporting (see the note at SEED0).
Reports per level: exact radial count, within +-1, within +-15 %,
within max(1, 15 %), centre error [px], exact ring count, and on crack-free photos how many
are reported as stars, and the share within max(1, 15 %) by the visibility of the cracks
(render_photo's ``visibility``: the median over the counted crossings of the crack's signal
over the noise and the clutter around it), over all levels together; and what the answer
itself tells: the share of photos counted with no warning and how many of those counts are
within max(1, 15 %), and how often the count's interval holds the truth; and where the count
is lost (see where_lost: the centre, the checks that a star is there, or the count). Writes
benchmarks/results/photo_accuracy.json. With ``--true-centre easy,medium`` the photos of those
levels are also analysed with the true centre given: a diagnostic that separates the errors of
the count from those of the centre (reported as ``given_centre`` per level).

    .venv/bin/python benchmarks/photo_accuracy.py [--per-level 80] [--size 768x1024]
        [--no-star 72] [--true-centre easy,medium]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import cv2
import jax
import jax.random as jr
import numpy as np

from glassfrac.params import PatternParams
from glassfrac.pattern import generate
from glassfrac.pattern._generate import Capacity
from glassfrac.photo import analyze
from glassfrac.photo.synth import _SCENES, LEVELS, _scene, render_photo, truth_crossings

SEED0 = 7_450_000
# Seeds 7670000 on (set C) were first run in session 9, once, to report figures that no choice
# had seen: sets A (SEED0) and B (7560000) had by then helped accept or reject changes (the
# session 8 and 9 notes say which). Sets A, B and C were later run on candidate changes too
# (see below), and in session 27 set C helped turn one down (_count's note above PATH_CAP), so
# seeds 7780000 on (set D) were run then, once, on the code as it stood, to report. One more
# candidate was run on A-D in that session (the read rule noted above _count.PLATEAU_WIN): it
# moved no within figure of D and left its easy exact count at 75 of 80, and was not kept.
# In session 28 a thin crack beside a wide one found in the photo's contrast
# (glassfrac.photo._count.SPLIT_PX) was chosen on dev seeds and run on sets A, B and C (easy
# exact 76/75/77 -> 77/79/77 of 80, nothing else within moved) and kept; D was then run once
# to report it (easy exact 75 -> 78 of 80, no other figure within max(1, 15 %) moved).
# In session 29 the analysis was made faster (commit b9d0030: the same numbers but where two
# crests of one circle tie in height, which the count's crests at three floors now settle
# alike); all four sets were run once on it: hard within max(1, 15 %) on A 32 -> 33 of 80,
# no other summary figure of any set moved (11 of the 1280 records changed, on hard and extreme
# photos: an interval bound, the circle read on, a warning).
# Keep D for reporting; choose on the dev seeds.
# The truth radial count is render_photo's ``n_radial``: the crossings of the radial and
# branch cracks with the circle of radius 1.3 x crushed zone + 2 % of the short side, in the
# photo's pixels (after the perspective), i.e. the number of cracks leaving the crushed zone,
# which is what analyze reports. Forks inside that circle count twice, later ones once.
# Since rework 3 the truth is taken at the analysis's own count_radius_px (same definition,
# same radius). Since rework 5 crossings whose drawn strokes touch on that circle (closer than
# half their two widths plus 1 px) count once, as they are one line in the photo; the count of
# every crossing is kept as truth_all_crossings and summarised as exact_all_crossings.
# Rework 5 (side-lobe and weak-crest filters, counting 2.5 crushed-zone radii out) used seeds
# 960000-960029 and 961000-961023 while developing; its figures come from SEED0 = 7450000 on,
# never run before (the round-4 figures came from 7340000 on). Round 5b (cracks drawn at the
# level's width instead of about twice it, slanted radial openings, tracks joined across a
# ring, the dev set 962000-962059) was measured on the same held-out seeds, which were not
# used to choose any setting. Round 6 (the ridge's two-sided test on a less smoothed image,
# ring votes for the centre) was chosen on the same dev set and the calibration recovery set
# (benchmarks/calibrate_photos.py, seed 1), and measured on the same held-out seeds. Round 7
# (the count read on the longest stretch of circles where it holds, crests counted rather
# than the band's runs, the threshold floor lowered for thin lines far above the noise, a
# single straight crack not taken for a star) was chosen on the dev set 962000-962149 and
# measured on the same held-out seeds. The second look at quiet photos with a lower crack
# threshold (glassfrac.photo._analyze.FAINT_FLOOR, session 14) was chosen on the same dev set
# and then run on sets A, B and C: 5 counts within max(1, 15 %) gained (1, 2 and 2), none
# lost, the same false stars. The count along the cracks' paths
# (glassfrac.photo._count.PATH_FAR, session 15) was chosen on dev seeds 962000-962059, checked
# on 962060-962119 and then run once on sets A, B and C: within max(1, 15 %) on hard 29/26/27
# -> 30/26/29 photos of 80, on the hardest 6/5/7 -> 7/8/4, medium 76/75/75 -> 76/75/77, easy
# unchanged. The ridge filter's smoothing done by OpenCV instead of SciPy (session 23, a
# change of float32 rounding only, for speed) moved 68 of the 960 counts on sets A, B and C,
# all but 2 of them on hard and extreme photos, through the centre found: within max(1, 15 %)
# 10 lost and 3 gained (hard 30/28/29 -> 29/27/29 of 80, the hardest 11/9/8 -> 10/8/7, medium
# 76/76/77 -> 76/75/76), one false star fewer (set C); on the dev seeds 962640-962719, which
# no choice has seen, 3 lost and 4 gained (hard 36 -> 36, the hardest 11 -> 11, medium 77 ->
# 78). The centre found on a hard photo hangs on rounding: the figures of these sets move by
# a photo or two without any change of method. Seeds 930000-930029 were the dev set of rework 4
# (ridge-crest counting); 920000-920029 were used in rework 3 (dev set), 900000-900039 while
# reworking the counting (rework 2); earlier development used 0-99, 1000-1099 and 5000-5099.
# Bin edges of the visibility report (see main).
VISIBILITY_BINS = [0.0, 2.0, 3.0, 4.5, 7.0, float("inf")]


def star_pattern(seed: int, cap: Capacity):
    """The generated pattern photographed for ``seed``: 3-24 radials, 0-3 rings."""
    rng = np.random.default_rng(seed)
    pp = PatternParams(
        n_radial=int(rng.integers(3, 25)), n_rings=int(rng.integers(0, 4)),
        ring_radius=float(rng.uniform(0.05, 0.12)), curviness=float(rng.uniform(0.02, 0.08)),
    )
    return generate(pp, key=jr.PRNGKey(seed), capacity=cap)


def _centre_and_radius(m):
    """The centre and count radius [photo px] of a measurement: its star's, or for a photo
    turned down, those of the centre it tried (``Measurement.tried``); None where it got no
    centre at all."""
    if m.found:
        return m.center_xy, m.count_radius_px
    if m.tried is not None:
        return m.tried["center_xy"], m.tried["count_radius_px"]
    return None, None


def where_lost(recs) -> dict[str, float]:
    """The share of photos at each step of the analysis where the count is won or lost: the
    centre more than 10 px off (whatever came of it), the centre right but no star reported
    (the checks on the centre turned it down), the centre right and the count off by more than
    max(1, 15 %), and the centre right and the count within it."""
    out = {"centre_off": 0, "centre_right_no_star": 0, "centre_right_count_off": 0,
           "centre_right_count_within": 0}
    for r in recs:
        if r.get("center_err", math.inf) >= 10:
            out["centre_off"] += 1
        elif not r["found"]:
            out["centre_right_no_star"] += 1
        elif abs(r["n"] - r["truth"]) <= max(1, 0.15 * r["truth"]):
            out["centre_right_count_within"] += 1
        else:
            out["centre_right_count_off"] += 1
    return {k: v / max(len(recs), 1) for k, v in out.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-level", type=int, default=80)
    ap.add_argument("--size", default="768x1024")
    ap.add_argument("--seed0", type=int, default=SEED0,
                    help="first seed (dev runs: not SEED0); other than SEED0, the figures go to "
                         "results/photo_accuracy-seed<SEED0>.json")
    ap.add_argument("--no-star", type=int, default=72, help="crack-free photos to analyse")
    ap.add_argument("--true-centre", default="", help="levels also analysed with the true centre")
    args = ap.parse_args()
    rows_, cols_ = (int(v) for v in args.size.split("x"))
    jax.config.update("jax_enable_x64", True)
    cap = Capacity()
    results = {lv: [] for lv in LEVELS}
    given_levels = [lv for lv in args.true_centre.split(",") if lv]
    for lv in given_levels:
        if lv not in LEVELS:
            ap.error(f"--true-centre: unknown level {lv!r}; one of {list(LEVELS)}")
    given = {lv: [] for lv in given_levels}
    t0 = time.time()
    for i in range(args.per_level):
        seed = args.seed0 + i
        pat = star_pattern(seed, cap)
        for lv in LEVELS:
            img, truth = render_photo(pat, seed=seed, level=lv, size=(rows_, cols_))
            m = analyze(img)
            # Like with like: the truth is the crossings at the radius the analysis counted at
            # (the count of cracks grows outwards as they branch), or for a photo turned down,
            # would have counted at; the renderer's fixed-radius figure is kept as
            # truth_fixed_radius.
            center_xy, count_radius = _centre_and_radius(m)
            t_n = (truth_crossings(truth, count_radius) if count_radius is not None
                   else truth["n_radial"])
            t_all = (truth_crossings(truth, count_radius, merge=False)
                     if count_radius is not None else None)
            rec = {"seed": seed, "truth": t_n, "truth_fixed_radius": truth["n_radial"],
                   "truth_all_crossings": t_all,
                   "rings_truth": truth["n_rings"], "visibility": truth["visibility"],
                   "found": m.found, "n": m.n_radial, "rings": m.n_rings, "seconds": m.seconds,
                   "interval": m.n_radial_interval, "warnings": m.warnings}
            if center_xy is not None:
                rec["center_err"] = float(np.hypot(*np.subtract(center_xy, truth["center_xy"])))
            if m.found and m.crushed_zone_radius_px:
                rec["crushed_ratio"] = m.crushed_zone_radius_px / truth["crushed_zone_radius_px"]
            results[lv].append(rec)
            if lv in given:
                mg = analyze(img, center=truth["center_xy"])
                rg = _centre_and_radius(mg)[1]
                tg = truth_crossings(truth, rg) if rg is not None else truth["n_radial"]
                given[lv].append({"seed": seed, "truth": tg, "n": mg.n_radial, "found": mg.found})
        print(f"{i + 1}/{args.per_level} patterns, {time.time() - t0:.0f} s", flush=True)
    summary = {}
    for lv, recs in results.items():
        t = np.array([r["truth"] for r in recs], float)
        n = np.array([r["n"] if r["n"] is not None else -99 for r in recs], float)
        err = np.abs(n - t)
        # Centre error over the photos where a centre was reported; the others are counted
        # in centre_missing (a NaN or infinity would hide the figure).
        ce = np.array([r["center_err"] for r in recs if "center_err" in r])
        ce = ce if len(ce) else np.array([np.nan])
        # What a user can tell from the answer alone: the counts that come with no warning,
        # and whether the interval holds the truth.
        found = [r for r, e in zip(recs, err) if r["found"]]
        plain = [e <= max(1, 0.15 * r["truth"]) for r, e in zip(recs, err)
                 if r["found"] and not r["warnings"]]
        # The crushed zone's radius against the renderer's, over the photos with a star.
        crushed = np.array([r["crushed_ratio"] for r in recs if "crushed_ratio" in r])
        summary[lv] = {
            "photos": len(recs),
            "found": float(np.mean([r["found"] for r in recs])),
            "exact": float(np.mean(err == 0)),
            "exact_all_crossings": float(np.mean([r["n"] == r["truth_all_crossings"] for r in recs])),
            "within_1": float(np.mean(err <= 1)),
            "within_15pct": float(np.mean(err <= 0.15 * t)),
            "within_max_1_15pct": float(np.mean(err <= np.maximum(1, 0.15 * t))),
            "center_missing": float(np.mean(["center_err" not in r for r in recs])),
            "center_within_10px": float(np.mean([r.get("center_err", np.inf) < 10 for r in recs])),
            "center_err_px_median": float(np.median(ce)),
            "center_err_px_p90": float(np.percentile(ce, 90)),
            "rings_exact": float(np.mean([r["rings"] == r["rings_truth"] for r in recs])),
            "crushed_zone_ratio_median": float(np.median(crushed)) if len(crushed) else None,
            "crushed_zone_within_30pct": (float(np.mean(np.abs(crushed - 1) <= 0.3))
                                          if len(crushed) else None),
            "no_warning": len(plain) / len(recs),
            "no_warning_within_max_1_15pct": float(np.mean(plain)) if plain else None,
            "interval_holds_truth": (float(np.mean([r["interval"][0] <= r["truth"] <= r["interval"][1]
                                                    for r in found])) if found else None),
            "where_lost": where_lost(recs),
        }
        s = summary[lv]
        print(f"{lv:8s} n={s['photos']} found {s['found']:.2f} exact {s['exact']:.2f} "
              f"+-1 {s['within_1']:.2f} +-15% {s['within_15pct']:.2f} "
              f"max(1,15%) {s['within_max_1_15pct']:.2f} centre {s['center_err_px_median']:.1f}px "
              f"(p90 {s['center_err_px_p90']:.1f}, missing {s['center_missing']:.2f}) rings {s['rings_exact']:.2f}")
        if len(crushed):
            print(f"{'':8s} crushed zone radius / truth: median {s['crushed_zone_ratio_median']:.2f}, "
                  f"within 30% on {s['crushed_zone_within_30pct']:.2f} of the stars found")
        print(f"{'':8s} where it is lost: " + ", ".join(f"{k.replace('_', ' ')} {v:.2f}"
                                                        for k, v in s["where_lost"].items()))
        if plain:
            print(f"{'':8s} with no warning: {s['no_warning']:.2f} of the photos, "
                  f"{s['no_warning_within_max_1_15pct']:.2f} of them within max(1,15%); "
                  f"interval holds the truth on {s['interval_holds_truth']:.2f} of the counts")
    # How the count fares with the visibility of the cracks, whatever the level: where the
    # figures fall (and a level's mix of visibilities) says what a photo must show to be
    # counted.
    edges = VISIBILITY_BINS
    by_vis, shown = [], []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = {lv: [r for r in recs if lo <= r["visibility"] < hi] for lv, recs in results.items()}
        ok = [r["n"] is not None and abs(r["n"] - r["truth"]) <= max(1, 0.15 * r["truth"])
              for recs in sel.values() for r in recs]
        by_vis.append({"visibility": [lo, hi if math.isfinite(hi) else None], "photos": len(ok),
                       "within_max_1_15pct": float(np.mean(ok)) if ok else None,
                       "levels": {lv: len(recs) for lv, recs in sel.items()}})
        shown.append(f"[{lo:g}, {hi:g}) n={len(ok)} " + (f"{np.mean(ok):.2f}" if ok else "-"))
    summary["by_visibility"] = by_vis
    for lv, recs in results.items():
        summary[lv]["visibility_median"] = float(np.median([r["visibility"] for r in recs]))
    print("within max(1,15%) by visibility, all levels: " + ", ".join(shown))
    for lv, recs in given.items():
        t = np.array([r["truth"] for r in recs], float)
        n = np.array([r["n"] if r["n"] is not None else -99 for r in recs], float)
        err = np.abs(n - t)
        g = {
            "photos": len(recs),
            "exact": float(np.mean(err == 0)),
            "within_1": float(np.mean(err <= 1)),
            "within_max_1_15pct": float(np.mean(err <= np.maximum(1, 0.15 * t))),
            "bias": float(np.mean((n - t)[n >= 0])) if (n >= 0).any() else None,
        }
        summary[lv]["given_centre"] = g
        print(f"{lv:8s} given centre: exact {g['exact']:.2f} +-1 {g['within_1']:.2f} "
              f"max(1,15%) {g['within_max_1_15pct']:.2f} bias {g['bias']:+.2f}")
    # Crack-free photos must give found: false: the scenes the renderer puts behind the glass
    # (scikit-image's sample images), each a random crop zoomed to the photo size, blurred by
    # 0-2 px, with noise and JPEG compression, and no crack. (The whole images, sharp and
    # blurred by 2 px, were used to set glassfrac.photo._analyze.MIN_PROMINENCE; these crops
    # are other views of the same scenes.)
    no_star = []
    for i in range(args.no_star):
        rng = np.random.default_rng(args.seed0 + 500_000 + i)
        name = _SCENES[i % len(_SCENES)]
        src = _scene(name)
        frac = rng.uniform(0.5, 1.0)
        ch = int(min(src.shape[0], src.shape[1] * rows_ / cols_) * frac)
        cw = int(ch * cols_ / rows_)
        y0 = rng.integers(0, src.shape[0] - ch + 1)
        x0 = rng.integers(0, src.shape[1] - cw + 1)
        img = cv2.resize(src[y0:y0 + ch, x0:x0 + cw], (cols_, rows_)).astype(np.float32)
        blur = rng.uniform(0.0, 2.0)
        img = cv2.GaussianBlur(img, (0, 0), blur) if blur > 0.3 else img
        img = np.clip(img + rng.normal(0, 3.0, img.shape), 0, 255).astype(np.uint8)
        ok, enc = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(60, 95))])
        m = analyze(cv2.imdecode(enc, cv2.IMREAD_UNCHANGED))
        no_star.append({"scene": name, "blur_px": blur, "found": m.found, "n": m.n_radial,
                        "reason": m.reason})
    summary["no_star"] = {"photos": len(no_star),
                          "found": float(np.mean([r["found"] for r in no_star]))}
    print(f"no star  n={len(no_star)} found (false stars) {summary['no_star']['found']:.2f}")
    out = {
        "machine": f"{platform.processor() or platform.machine()}, 2 cores shared, 24 GiB, noisy",
        "size": [rows_, cols_], "seed0": args.seed0, "summary": summary, "records": results,
        "no_star_records": no_star,
        "given_centre_records": given,
        "targets": {"easy_exact": 0.95, "extreme_within_max_1_15pct": 0.80},
    }
    name = "photo_accuracy.json" if args.seed0 == SEED0 else f"photo_accuracy-seed{args.seed0}.json"
    path = Path(__file__).parent / "results" / name
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
