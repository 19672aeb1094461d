"""What makes the hardest rendered level hard: the radial count with one group of the renderer's
settings swapped between the ``hard`` and ``extreme`` levels at a time.

Each row renders the same generated patterns (as in photo_accuracy.py) at one level with one
group of settings taken from the other (the crack contrast; the noise and JPEG quality; the
crack width and the camera blur; the scene behind the glass; the stamped text, boxes and
watermark; the flakes and glints; the uneven light and vignetting), and reports the share of
photos counted within max(1, 15 %) of the truth with the centre found and with the true centre
given, and the median visibility of the counted crossings (see glassfrac.photo.synth). A group
that lifts ``extreme`` a long way, or drops ``hard`` a long way, is what decides; if none does
alone, the levels differ by the sum of many. Seeds 963000 and up (dev seeds: never the held-out
ones of photo_accuracy.py). A group with counts in it (text, flakes) changes how many random
draws the renderer makes, so the draws after it (the contrast among them) differ from the
row's level as it is: rows differ by that noise as well as by the group. Writes
benchmarks/results/photo_ablation.json.

    .venv/bin/python benchmarks/photo_ablation.py [--per-row 30] [--workers 2]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import time

import numpy as np

from _util import write_results

SEED0 = 963_000
GROUPS = {
    "contrast": ("contrast",),
    "noise and JPEG": ("noise", "jpeg"),
    "width and blur": ("width", "blur"),
    "scene": ("background", "scene_blur"),
    "text, boxes, watermark": ("text", "boxes", "watermark"),
    "flakes and glints": ("flakes", "glints"),
    "light and vignette": ("light", "vignette"),
}


@functools.lru_cache(maxsize=None)
def _capacity():
    import jax

    from glassfrac.pattern._generate import Capacity

    jax.config.update("jax_enable_x64", True)
    return Capacity()


def _one(job):
    """Scores of one photo: (row, seed, within found, within given, visibility)."""
    from photo_accuracy import star_pattern

    from glassfrac.photo import analyze
    from glassfrac.photo.synth import LEVELS, render_photo, truth_crossings

    row, level, other, group, seed, size = job
    overrides = {k: LEVELS[other][k] for k in GROUPS[group]} if group else {}
    img, truth = render_photo(star_pattern(seed, _capacity()), seed=seed, level=level,
                              size=size, overrides=overrides)
    ok = []
    for center in (None, truth["center_xy"]):
        m = analyze(img, center=center)
        if m.n_radial is None:
            ok.append(False)
            continue
        t = truth_crossings(truth, m.count_radius_px)
        ok.append(abs(m.n_radial - t) <= max(1, 0.15 * t))
    return row, seed, ok[0], ok[1], truth["visibility"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--per-row", type=int, default=30)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--size", default="768x1024")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    rows = [("extreme", "hard", None)] + [("extreme", "hard", g) for g in GROUPS]
    rows += [("hard", "extreme", None)] + [("hard", "extreme", g) for g in GROUPS]
    jobs = [(i, lv, other, g, SEED0 + k, size) for i, (lv, other, g) in enumerate(rows)
            for k in range(args.per_row)]
    t0 = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        done = list(pool.imap_unordered(_one, jobs, chunksize=4))
    table = []
    for i, (lv, other, g) in enumerate(rows):
        got = [d for d in done if d[0] == i]
        entry = {
            "level": lv, "from": other if g else None, "group": g, "photos": len(got),
            "within_max_1_15pct_found_centre": float(np.mean([d[2] for d in got])),
            "within_max_1_15pct_true_centre": float(np.mean([d[3] for d in got])),
            "visibility_median": float(np.median([d[4] for d in got])),
        }
        table.append(entry)
        what = f"{lv}, {g} from {other}" if g else f"{lv} as it is"
        print(f"{what:42s} found centre {entry['within_max_1_15pct_found_centre']:.2f}  "
              f"true centre {entry['within_max_1_15pct_true_centre']:.2f}  "
              f"visibility {entry['visibility_median']:.1f}", flush=True)
    out = write_results("photo_ablation", {"seed0": SEED0, "size": list(size),
                                           "seconds": round(time.time() - t0), "rows": table})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
