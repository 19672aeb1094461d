"""Tempered glass: fragment counts on rendered dicing photographs with known fragments.

Each of ``--photos`` seeds is rendered by glassfrac.photo.synth.render_dicing at each level
(a square-on photo of a broken tempered pane whose fragments are known) and analysed as
``glassfrac analyze --px-per-mm`` does, with the impact found by the analysis. Reported per
level: the EN 12150-1 count (the 50 mm x 50 mm square with the fewest fragments) against the
true one (the same rule on the true fragments, searched on a 5 mm grid): its median relative
error, the share within 10% and 20%, and how often both agree on the 4-12 mm pass mark (40);
in the square the analysis chose, its count against the true count there (segmentation apart
from the search); the fragment count and median area over the photo against the truth
(fragments wholly inside the photo), and both the count in the square and over the photo
against the true fragments that a photo of this size resolves: at least MIN_AREA_PX2 (the
smallest region the analysis takes for a fragment; the finest fragments by the impact are a
few pixels across between crack lines 1-2 px wide) and at least RESOLVED_WIDTH_PX wide (twice
the area over the perimeter: slivers between two cracks that run side by side photograph as
one wide crack line); the impact error; how far the pane's box as found (from which the
25 mm band along its edges is kept out) lies from the true one, how many boxes lie more than
OFF_PX off, and how many the analysis flags as running to the photo's border
(``fragments.pane_at_border``, with a warning); seconds per photo. Writes
benchmarks/results/photo_dicing.json.

    .venv/bin/python benchmarks/photo_dicing.py [--photos 30] [--seed0 7990100] [--workers 2]
        [--table plain|textured]

With ``--table textured`` the panes lie on a mottled table (paper, cloth) and their ground edge
photographs as a dark band, as in the real photos (the same panes and cracks as on the plain
table); the results file's name ends in ``-textured``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time

import numpy as np

from _util import write_results
from glassfrac.photo._tempered import MIN_REGION_PX2 as MIN_AREA_PX2

# Dev seeds 964621-964675 were used while building the renderer and the analysis's fragment
# segmentation; 7990000-7990029 were run on an earlier version of the renderer (coarser
# fragments, whole stretches of crack left out); 7990100 on were first run as it stands;
# 7990130-7990159 were first run to compare the fragment watershed's markers, 7990160-7990189
# to compare the closing of crack pixels without a direction (session 36), 7990190-7990219 to
# compare the square kept off regions left out (session 37), 7990250-7990279 to compare the
# pane's box cut where the fragments' cover falls, and 7990280-7990309 to compare the plain
# table with the textured one (session 38); 7990340-7990369 to compare the crack lines'
# polarity told by how they hang together (session 40).
SEED0 = 7_990_100
LEVELS = ("easy", "medium", "hard")
PASS_MARK = 40  # EN 12150-1 minimum for 4-12 mm glass
# Narrower fragments (2 area / perimeter [px]) are slivers between two cracks a pixel or two
# apart, drawn as one wide line: in squares the analysis counted at under 3/4 of the truth
# there (9 easy photos of 7990100-7990129) the truth came from 55-166 down to 36-78 without
# them, against 32-64 counted.
RESOLVED_WIDTH_PX = 1.5
OFF_PX = 8  # a pane's box found further than this from the true one [px] counts as off


def _one(job):
    import shapely

    from glassfrac.photo import analyze
    from glassfrac.photo.synth import render_dicing, truth_dicing_count

    seed, level, table = job
    img, truth = render_dicing(seed=seed, level=level, overrides={"table": table})
    t = time.perf_counter()
    m = analyze(img, pixel_scale=truth["px_per_mm"] * 1000.0)
    seconds = time.perf_counter() - t
    dicing = m.dicing or {}
    frag = m.fragments or {}
    square = dicing.get("square_xywh_px")
    cells = [shapely.Polygon(c) for c in truth["fragments_px"]]
    area = shapely.area(cells)
    resolved = (area >= MIN_AREA_PX2) & (2 * area / shapely.length(cells) >= RESOLVED_WIDTH_PX)
    rec = {
        "seed": seed, "level": level, "seconds": seconds, "cracks": truth["cracks"],
        "px_per_mm": truth["px_per_mm"],
        "truth_count": truth["dicing_count"], "count": dicing.get("count"),
        "square_xywh_px": square,
        "truth_in_square": truth_dicing_count(truth, square) if square else None,
        "truth_in_square_resolved": truth_dicing_count(
            {"fragments_px": [c for c, ok in zip(truth["fragments_px"], resolved) if ok]},
            square) if square else None,
        "truth_fragments": truth["n_fragments"], "fragments": frag.get("count"),
        "truth_fragments_resolved": int((resolved & _framed(cells, img.shape, shapely)).sum()),
        "truth_area_median": truth["fragment_area_px2"]["median"],
        "area_median": (frag.get("area_px2") or {}).get("median"),
        "center_error_px": None if m.center_xy is None else float(
            np.hypot(*np.subtract(m.center_xy, truth["center_xy"]))),
        "pane_xyxy_px": dicing.get("pane_xyxy_px"),
        "pane_error_px": _pane_error(dicing.get("pane_xyxy_px"), truth["pane_xywh_px"]),
        "pane_at_border": frag.get("pane_at_border"),
    }
    return rec


def _pane_error(found, true_xywh):
    """The largest distance [px] between a side of the pane's box as the analysis found it
    (x0, y0, x1, y1) and the true one: the 25 mm band kept out runs from it."""
    if found is None:
        return None
    x, y, w, h = true_xywh
    return float(np.abs(np.subtract(found, [x, y, x + w, y + h])).max())


def _framed(cells, shape, shapely) -> np.ndarray:
    """Which true fragments (shapely Polygons) lie wholly inside the photo, as the truth's
    n_fragments frames them (the analysis works at the photo's size here, 768 x 1024)."""
    h, w = shape[:2]
    b = shapely.bounds(cells)
    return (b[:, 0] > 1) & (b[:, 1] > 1) & (b[:, 2] < w - 1) & (b[:, 3] < h - 1)


def _ratio(a, b):
    return None if a is None or b in (None, 0) else a / b


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summarize(records, level):
    rs = [r for r in records if r["level"] == level]
    counted = [r for r in rs if r["count"] is not None and r["truth_count"]]
    rel = [abs(r["count"] - r["truth_count"]) / r["truth_count"] for r in counted]
    off = [r["pane_error_px"] is not None and r["pane_error_px"] > OFF_PX for r in rs]
    flagged = [bool(r.get("pane_at_border")) for r in rs]
    return {
        "photos": len(rs),
        "counted": len(counted),
        "count_error_median": _median(rel),
        "count_ratio_median": _median(_ratio(r["count"], r["truth_count"]) for r in counted),
        "within_10pct": float(np.mean([e <= 0.10 for e in rel])) if rel else 0.0,
        "within_20pct": float(np.mean([e <= 0.20 for e in rel])) if rel else 0.0,
        "pass_mark_agrees": float(np.mean([(r["count"] >= PASS_MARK)
                                           == (r["truth_count"] >= PASS_MARK)
                                           for r in counted])) if counted else 0.0,
        "truth_pass_share": float(np.mean([r["truth_count"] >= PASS_MARK for r in counted]))
        if counted else 0.0,
        "in_square_ratio_median": _median(_ratio(r["count"], r["truth_in_square"])
                                          for r in counted),
        "in_square_resolved_ratio_median": _median(_ratio(r["count"],
                                                          r["truth_in_square_resolved"])
                                                   for r in counted),
        "fragments_ratio_median": _median(_ratio(r["fragments"], r["truth_fragments"]) for r in rs),
        "fragments_resolved_ratio_median": _median(_ratio(r["fragments"],
                                                          r["truth_fragments_resolved"])
                                                   for r in rs),
        "area_ratio_median": _median(_ratio(r["area_median"], r["truth_area_median"]) for r in rs),
        "center_error_px_median": _median(r["center_error_px"] for r in rs),
        "pane_error_px_median": _median(r["pane_error_px"] for r in rs),
        "pane_error_px_max": max((r["pane_error_px"] for r in rs if r["pane_error_px"] is not None),
                                 default=None),
        # How many panes' boxes are more than OFF_PX off, how many the analysis flags (the
        # fragments run to the photo's border: fragments.pane_at_border), and how many of
        # those off it flags.
        "pane_off": sum(off),
        "pane_flagged": sum(flagged),
        "pane_off_flagged": sum(a and b for a, b in zip(off, flagged)),
        "seconds_median": _median(r["seconds"] for r in rs),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", type=int, default=30)
    ap.add_argument("--seed0", type=int, default=SEED0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--table", choices=("plain", "textured"), default="plain",
                    help="the table under the pane: plain, or mottled (paper, cloth) with the "
                    "pane's edge a dark band, as in the real photos")
    args = ap.parse_args()
    jobs = [(args.seed0 + i, lv, args.table) for i in range(args.photos) for lv in LEVELS]
    t0 = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        records = pool.map(_one, jobs, chunksize=1)
    summary = {lv: summarize(records, lv) for lv in LEVELS}
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    for lv, s in summary.items():
        print(f"{lv:6s}: EN count error {fmt(s['count_error_median'])} (ratio "
              f"{fmt(s['count_ratio_median'])}), within 10% {s['within_10pct']:.3f}, 20% "
              f"{s['within_20pct']:.3f}, pass mark agrees {s['pass_mark_agrees']:.3f} "
              f"({s['counted']}/{s['photos']} counted); in its square "
              f"{fmt(s['in_square_ratio_median'])} (resolved "
              f"{fmt(s['in_square_resolved_ratio_median'])}); "
              f"fragments {fmt(s['fragments_ratio_median'])} (resolved "
              f"{fmt(s['fragments_resolved_ratio_median'])}), median area "
              f"{fmt(s['area_ratio_median'])}; impact {fmt(s['center_error_px_median'])} px; "
              f"pane's edges {fmt(s['pane_error_px_median'])} px (max "
              f"{fmt(s['pane_error_px_max'])}; {s['pane_off']} over {OFF_PX} px, "
              f"{s['pane_off_flagged']} of them flagged; {s['pane_flagged']} flagged); "
              f"{fmt(s['seconds_median'])} s")
    name = "photo_dicing" if args.seed0 == SEED0 else f"photo_dicing-seed{args.seed0}"
    if args.table != "plain":
        name += f"-{args.table}"
    path = write_results(name, {"seed0": args.seed0, "photos": args.photos, "table": args.table,
                                "seconds": round(time.time() - t0), "summary": summary,
                                "records": records})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
