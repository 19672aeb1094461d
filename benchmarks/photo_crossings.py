"""Which cracks the radial count finds, one crossing at a time, given the true centre.

A photo's count can be right while it misses two cracks and counts two scene edges, and a
share of photos within max(1, 15 %) over 80 photos moves by several points with the luck of
the draw. This benchmark looks under the count: on each rendered photo the analysis is given
the true centre, and on the circle it read its count on, its crossing marks are matched one to
one with the truth's crossings (the visible lines: crossings whose strokes touch are one, as
the truth counts them) within MATCH_PX of arc. It reports per level the recall (true lines
marked), the precision (marks on a true line), and where the other marks lie: near a crack
(within NEAR_PX of any rendered crack, on or off the circle: a second crest on one crack, a
side lobe, a branch about to start) or on the scene (clutter). Over 80 photos a level these
shares rest on 1000-2000 crossings, so they show changes that the photo shares cannot.
Seeds 963000 and up, as photo_ceiling.py and photo_ablation.py (dev seeds, not
photo_accuracy.py's held-out ones). Writes benchmarks/results/photo_crossings.json.

    .venv/bin/python benchmarks/photo_crossings.py [--per-level 80] [--workers 2]  # 3 min
"""

from __future__ import annotations

import argparse
import functools
import math
import multiprocessing
import time

import numpy as np

from _util import write_results

SEED0 = 963_000
MATCH_PX = 4.0  # [px of arc] a mark this close to a true line marks it
NEAR_PX = 8.0  # [px] a mark this close to a rendered crack is the crack's, not the scene's


@functools.lru_cache(maxsize=None)
def _capacity():
    import jax

    from glassfrac.pattern._generate import Capacity

    jax.config.update("jax_enable_x64", True)
    return Capacity()


def _match(marks, lines, radius: float) -> tuple[int, np.ndarray]:
    """One-to-one matches of ``marks`` [rad] to ``lines`` (a list of arrays of the angles
    [rad] of each visible line's crossings) within MATCH_PX of arc, nearest first. Returns the
    number of matches and whether each mark is matched."""
    matched = np.zeros(len(marks), bool)
    if not len(marks) or not lines:
        return 0, matched
    d = np.full((len(marks), len(lines)), np.inf)
    for j, a in enumerate(lines):
        diff = np.abs((marks[:, None] - a[None, :] + np.pi) % (2 * np.pi) - np.pi)
        d[:, j] = diff.min(axis=1) * radius
    used = np.zeros(len(lines), bool)
    n = 0
    for flat in np.argsort(d, axis=None):
        i, j = np.unravel_index(flat, d.shape)
        if d[i, j] > MATCH_PX:
            break
        if matched[i] or used[j]:
            continue
        matched[i] = used[j] = True
        n += 1
    return n, matched


def _one(job):
    """One photo: its true lines, marks, matches and the marks near a crack, on the circle
    the analysis (given the true centre) counted on."""
    import cv2
    from photo_accuracy import star_pattern

    from glassfrac.photo import analyze
    from glassfrac.photo.synth import _circle_hits, _merge_groups, render_photo

    level, seed, size = job
    img, truth = render_photo(star_pattern(seed, _capacity()), seed=seed, level=level, size=size)
    m = analyze(img, center=truth["center_xy"], keep_debug=True)
    if m.n_radial is None:
        return level, seed, None
    cx, cy = truth["center_xy"]
    r = float(m.count_radius_px)
    hits = _circle_hits(truth["cracks_px"], (cx, cy), r)
    angles = np.array([math.atan2(y - cy, x - cx) for _, x, y in hits])
    groups = _merge_groups(angles, [0.5 * truth["widths_px"][i] for i, _, _ in hits], r)
    lines = [angles[groups == g] for g in np.unique(groups)]
    # The marks: the counted crossings on the circle the count was read on (working px).
    pts = m.debug["counts"].crossing_points[0] / m.working_scale
    marks = np.arctan2(pts[:, 1] - cy, pts[:, 0] - cx)
    n_match, matched = _match(marks, lines, r)
    canvas = np.full(img.shape[:2], 255, np.uint8)
    for p in truth["cracks_px"]:
        cv2.polylines(canvas, [np.round(np.asarray(p)).astype(np.int32)], False, 0, 1)
    dist = cv2.distanceTransform(canvas, cv2.DIST_L2, 3)
    xi = np.clip(np.round(pts[:, 0]).astype(int), 0, img.shape[1] - 1)
    yi = np.clip(np.round(pts[:, 1]).astype(int), 0, img.shape[0] - 1)
    near = dist[yi, xi] <= NEAR_PX
    return level, seed, {"lines": len(lines), "marks": len(marks), "matched": n_match,
                         "extra_near_crack": int((~matched & near).sum()),
                         "extra_clutter": int((~matched & ~near).sum()),
                         "n": int(m.n_radial), "count_radius_px": r}


def main():
    from glassfrac.photo.synth import LEVELS

    ap = argparse.ArgumentParser()
    ap.add_argument("--per-level", type=int, default=80)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", default="768x1024")
    ap.add_argument("--levels", default=",".join(LEVELS))
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    levels = [lv for lv in args.levels.split(",") if lv]
    for lv in levels:
        if lv not in LEVELS:
            ap.error(f"--levels: unknown level {lv!r}; one of {list(LEVELS)}")
    jobs = [(lv, SEED0 + k, size) for lv in levels for k in range(args.per_level)]
    t0 = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        done = list(pool.imap_unordered(_one, jobs, chunksize=2))
    table = []
    for lv in levels:
        got = sorted((d for d in done if d[0] == lv), key=lambda d: d[1])
        recs = [d[2] for d in got if d[2] is not None]
        tot = {k: sum(r[k] for r in recs) for k in
               ("lines", "marks", "matched", "extra_near_crack", "extra_clutter")}
        entry = {
            "level": lv, "photos": len(got), "counted": len(recs), **tot,
            "recall": tot["matched"] / max(tot["lines"], 1),
            "precision": tot["matched"] / max(tot["marks"], 1),
            "extra_near_crack_share": tot["extra_near_crack"] / max(tot["marks"], 1),
            "extra_clutter_share": tot["extra_clutter"] / max(tot["marks"], 1),
            "per_photo": [{"seed": d[1], **(d[2] or {})} for d in got],
        }
        table.append(entry)
        print(f"{lv:8s} {len(recs)}/{len(got)} photos counted: {tot['lines']} true lines, "
              f"{tot['marks']} marks; recall {entry['recall']:.3f}, precision "
              f"{entry['precision']:.3f}; other marks near a crack "
              f"{entry['extra_near_crack_share']:.3f}, on the scene "
              f"{entry['extra_clutter_share']:.3f} (of all marks)", flush=True)
    out = write_results("photo_crossings", {"seed0": SEED0, "size": list(size),
                                            "match_px": MATCH_PX, "near_px": NEAR_PX,
                                            "seconds": round(time.time() - t0), "levels": table})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
