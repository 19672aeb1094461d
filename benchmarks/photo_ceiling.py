"""How well could any analysis count the rendered photos? An ideal observer's ceiling.

For each crossing of a counted (radial or branch) crack with the truth's counting circle, the
ideal observer knows the crack's exact path and the crack's own signal along it, blur and
polarity flips included: the rendered photo minus the same photo without the counted cracks,
before noise (``render_photo(..., return_layers=True)``). It looks along two reaches of the path
(REACHES): through the counting annulus the analysis reads (from the circle to 1.5 times as
far, plus 2 % of the short side), and along the crack's whole length outward from the circle
(to where it ends or forks, inside the photo; the generator starts each branch as a crack of
its own). It correlates that signal with the photo after a high-pass filter (the photo minus
a Gaussian blur of it; the best of three widths per crossing), which is the matched filter,
and compares the score with the same template moved sideways (8-60 px across the crack,
whole pixels) over the photo without the counted cracks: the scores of everything else there
(scene, flakes, text, fine cracks, noise, JPEG). Its signal-to-clutter ratio (the SNR) is the
score's distance from those scores' mean in their standard deviations. A second SNR knows the
path but not the polarity: the absolute scores of pieces 10 px long, summed (a crack that
turns from light to dark and back adds up).

An analysis must also find the path, the centre and the crushed zone, and must not count
clutter, so it cannot do better than this observer. The ceiling of a photo counts the
crossings whose SNR reaches a bar (3, 4 or 5), merged as the truth merges them (strokes that
touch count once), and the benchmark reports the share of photos whose ceiling count is within
max(1, 15 %) of the truth; beside it, the analysis given the true centre on the same photos. How
far clutter reaches is measured too: each crossing's template moved 70-130 px sideways
(DECOYS) and scored on the photo where no counted crack is (decoys); a search of the 100-300
places on a circle keeps false cracks under one a photo only at a bar that under about 0.3 %
of decoys reach (and a search along whole cracks tries more paths). Seeds
963000 and up (dev seeds, as photo_ablation.py: not photo_accuracy.py's held-out ones).
Writes benchmarks/results/photo_ceiling.json.

    .venv/bin/python benchmarks/photo_ceiling.py [--per-level 80] [--workers 2]  # 14 min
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
BARS = (3.0, 4.0, 5.0)
# [px] sideways: the decoy templates, scored where there is no crack of their shape
DECOYS = (-130, -100, -70, 70, 100, 130)
HIGH_PASS = (1.5, 3.0, 6.0)  # Gaussian widths [px at 768 px short side] of the high-pass
SHIFTS = np.r_[-60:-7:2, 8:61:2]  # sideways moves of the template for its null scores [px]
PIECE = 10.0  # [px] pieces of the path for the polarity-blind score
GRAY = np.float32([0.299, 0.587, 0.114])
# How far out along each crack the observer looks: (factor, share) for a path from the counting
# circle r0 to factor * r0 + share * (short side), where the crack ends or forks if sooner.
# "annulus" is the stretch the analysis reads; "whole" the crack's whole length in the photo.
REACHES = {"annulus": (1.5, 0.02), "whole": (100.0, 0.0)}


@functools.lru_cache(maxsize=None)
def _capacity():
    import jax

    from glassfrac.pattern._generate import Capacity

    jax.config.update("jax_enable_x64", True)
    return Capacity()


def _path_in_annulus(pts, hit, center, r0, r1):
    """The stretch of polyline ``pts`` [px] through the annulus r0..r1 that holds ``hit``,
    resampled every 0.5 px: (n, 2) points."""
    seg = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(2, int(math.ceil(np.hypot(*(b - a)) / 0.5)) + 1)
        seg.append(a + (b - a) * np.linspace(0, 1, n, endpoint=False)[:, None])
    seg.append(pts[-1:])
    p = np.concatenate(seg)
    d = np.hypot(p[:, 0] - center[0], p[:, 1] - center[1])
    inside = (d >= r0 - 1.0) & (d <= r1)
    k = int(np.argmin(np.hypot(p[:, 0] - hit[0], p[:, 1] - hit[1])))
    if not inside[k]:
        return p[k:k + 1]
    a = k
    while a > 0 and inside[a - 1]:
        a -= 1
    b = k
    while b < len(p) - 1 and inside[b + 1]:
        b += 1
    return p[a:b + 1]


def _templates(signal, path, width, shape, sigma):
    """The high-passed crack signal along ``path`` as sparse pieces: a list of (rows, cols,
    weights), one per PIECE px of the path."""
    import cv2

    h, w = shape
    rad = int(math.ceil(0.5 * width + 3))
    halo = int(math.ceil(3 * sigma)) + rad + 1
    x0 = max(0, int(path[:, 0].min()) - halo)
    x1 = min(w, int(path[:, 0].max()) + halo + 1)
    y0 = max(0, int(path[:, 1].min()) - halo)
    y1 = min(h, int(path[:, 1].max()) + halo + 1)
    if x1 <= x0 or y1 <= y0:
        return []
    step = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
    along = np.r_[0, np.cumsum(step)]
    n_pieces = max(1, int(round(along[-1] / PIECE)))
    out = []
    for k in range(n_pieces):
        sel = (along >= k * along[-1] / n_pieces) & (along <= (k + 1) * along[-1] / n_pieces)
        q = path[sel] if sel.sum() >= 2 else path[:2] if len(path) >= 2 else path
        tube = np.zeros((y1 - y0, x1 - x0), np.uint8)
        pts = np.round((q - [x0, y0]) * 16).astype(np.int32)
        if len(pts) == 1:
            pts = np.r_[pts, pts]
        cv2.polylines(tube, [pts], False, 1, 2 * rad + 1, cv2.LINE_8, shift=4)
        crop = signal[y0:y1, x0:x1] * tube
        t = crop - cv2.GaussianBlur(crop, (0, 0), sigma)
        r, c = np.nonzero(np.abs(t) > 1e-5)
        out.append((r + y0, c + x0, t[r, c]))
    return out


def _snr(pieces, photo_hp, clutter_hp, normal):
    """(exact SNR, polarity-blind SNR) of one crossing's template ``pieces``."""
    h, w = photo_hp.shape

    def score(img, dx, dy):
        s = np.array([float(np.dot(img[(r + dy) % h, (c + dx) % w], t)) for r, c, t in pieces])
        return s.sum(), np.abs(s).sum()

    true = score(photo_hp, 0, 0)
    null = np.array([score(clutter_hp, int(round(o * normal[0])), int(round(o * normal[1])))
                     for o in SHIFTS])
    sd = null.std(axis=0) + 1e-12
    return (true[0] - null[:, 0].mean()) / sd[0], (true[1] - null[:, 1].mean()) / sd[1]


def _off_cracks(signal, pieces, moved) -> bool:
    """Whether the counted cracks' signal under the ``moved`` template is under 1 % (in
    energy) of what it is under the template itself."""
    own = sum(float(np.square(signal[r, c]).sum()) for r, c, _ in pieces)
    there = sum(float(np.square(signal[r, c]).sum()) for r, c, _ in moved)
    return there < 0.01 * own


def _crossing_snrs(img, truth, lay, r1):
    """(exact, polarity-blind) SNR of each crossing of the truth's counting circle, along the
    crack out to radius ``r1`` [px] (where the crack ends or forks, if sooner)."""
    import cv2

    from glassfrac.photo.synth import _circle_hits, _merge_count

    h, w = img.shape[:2]
    short = min(h, w)
    photo = (img.astype(np.float32) / 255.0) @ GRAY
    signal = np.clip(lay["clean"], 0, 1) @ GRAY - np.clip(lay["scene"], 0, 1) @ GRAY
    clutter = photo - signal
    center = np.asarray(truth["center_xy"])
    r0 = truth["count_radius_px"]
    cracks = [np.asarray(c) for c in truth["cracks_px"]]
    hits = _circle_hits(cracks, center, r0)
    snr = np.zeros((len(hits), 2))
    decoy = np.full((len(hits), len(DECOYS), 2), -np.inf)
    for sigma0 in HIGH_PASS:
        sigma = sigma0 * short / 768
        photo_hp = photo - cv2.GaussianBlur(photo, (0, 0), sigma)
        clutter_hp = clutter - cv2.GaussianBlur(clutter, (0, 0), sigma)
        for j, (i, x, y) in enumerate(hits):
            if not (0 <= x < w and 0 <= y < h):
                continue  # a crossing outside the photo shows nothing
            path = _path_in_annulus(cracks[i], (x, y), center, r0, r1)
            path = path[(path[:, 0] >= 0) & (path[:, 1] >= 0)
                        & (path[:, 0] < w) & (path[:, 1] < h)]
            if len(path) < 4:
                continue
            tang = path[-1] - path[0]
            normal = np.array([-tang[1], tang[0]]) / (np.hypot(*tang) + 1e-9)
            pieces = _templates(signal, path, truth["widths_px"][i], (h, w), sigma)
            if pieces:
                snr[j] = np.maximum(snr[j], _snr(pieces, photo_hp, clutter_hp, normal))
                # Decoys: the same template moved sideways, scored on the photo itself (where
                # no counted crack is): how often clutter reaches a bar.
                for k, o in enumerate(DECOYS):
                    dx, dy = (int(round(o * v)) for v in normal)
                    moved = [(r + dy, c + dx, t) for r, c, t in pieces]
                    if all(((r >= 0) & (r < h) & (c >= 0) & (c < w)).all() for r, c, _ in moved) \
                            and _off_cracks(signal, pieces, moved):
                        decoy[j, k] = np.maximum(decoy[j, k],
                                                 _snr(moved, photo_hp, clutter_hp, normal))
    angles = [math.atan2(y - center[1], x - center[0]) for _, x, y in hits]
    half = [0.5 * truth["widths_px"][i] for i, _, _ in hits]
    ceiling = {}
    for kind, col in (("exact", 0), ("blind", 1)):
        for bar in BARS:
            keep = snr[:, col] >= bar
            ceiling[f"{kind}_{bar:g}"] = _merge_count([a for a, k in zip(angles, keep) if k],
                                                 [v for v, k in zip(half, keep) if k], r0)
    decoy = decoy.reshape(-1, 2)
    return snr, ceiling, decoy[np.isfinite(decoy[:, 0])]


def _one(job):
    """One photo: its truth, the SNRs and ceiling counts of its crossings along each reach,
    and the analysis with the true centre."""
    from photo_accuracy import star_pattern

    from glassfrac.photo import analyze
    from glassfrac.photo.synth import render_photo, truth_crossings

    level, seed, size = job
    img, truth, lay = render_photo(star_pattern(seed, _capacity()), seed=seed, level=level,
                                   size=size, return_layers=True)
    short = min(img.shape[:2])
    r0 = truth["count_radius_px"]
    per_reach = {}
    for name, (factor, extra) in REACHES.items():
        snr, ceiling, decoy = _crossing_snrs(img, truth, lay, factor * r0 + extra * short)
        per_reach[name] = (snr.tolist(), ceiling, decoy.tolist())
    m = analyze(img, center=truth["center_xy"])
    if m.n_radial is None:
        given = None
    else:
        t = truth_crossings(truth, m.count_radius_px)
        given = bool(abs(m.n_radial - t) <= max(1, 0.15 * t))
    return level, seed, truth["n_radial"], per_reach, given, truth["visibility"]


def _within(n, t):
    return abs(n - t) <= max(1, 0.15 * t)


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
        entry = {"level": lv, "photos": len(got),
                 "visibility_median": float(np.median([d[5] for d in got])),
                 "analysis_true_centre_within": float(np.mean([bool(d[4]) for d in got]))}
        print(f"{lv:8s} {len(got)} photos, visibility {entry['visibility_median']:.1f}; the "
              f"analysis with the true centre: {entry['analysis_true_centre_within']:.2f} within "
              "max(1, 15%)", flush=True)
        for reach in REACHES:
            snr = np.concatenate([np.asarray(d[3][reach][0]).reshape(-1, 2) for d in got])
            decoy = np.concatenate([np.asarray(d[3][reach][2]).reshape(-1, 2) for d in got])
            sub = {"crossings": len(snr), "decoys": len(decoy),
                   "snr_median": {"exact": float(np.median(snr[:, 0])),
                                  "blind": float(np.median(snr[:, 1]))}}
            for kind, col in (("exact", 0), ("blind", 1)):
                for bar in BARS:
                    key = f"{kind}_{bar:g}"
                    sub[f"crossings_snr_{key}"] = float(np.mean(snr[:, col] >= bar))
                    sub[f"decoys_snr_{key}"] = float(np.mean(decoy[:, col] >= bar))
                    sub[f"ceiling_within_{key}"] = float(np.mean(
                        [_within(d[3][reach][1][key], d[2]) for d in got]))
            entry[reach] = sub
            print(f"  {reach}: {len(snr)} crossings, SNR median exact "
                  f"{sub['snr_median']['exact']:.1f}, blind {sub['snr_median']['blind']:.1f}",
                  flush=True)
            for kind in ("exact", "blind"):
                cells = "  ".join(
                    f"bar {bar:g}: crossings {sub[f'crossings_snr_{kind}_{bar:g}']:.2f}, "
                    f"decoys {sub[f'decoys_snr_{kind}_{bar:g}']:.3f}, "
                    f"photos {sub[f'ceiling_within_{kind}_{bar:g}']:.2f}" for bar in BARS)
                print(f"    {kind:5s} {cells}", flush=True)
        entry["per_photo"] = [{"seed": d[1], "truth": d[2],
                               "ceiling": {r: d[3][r][1] for r in REACHES},
                               "analysis_true_centre_within": d[4]} for d in got]
        table.append(entry)
    out = write_results("photo_ceiling", {"seed0": SEED0, "size": list(size),
                                          "reaches": {k: list(v) for k, v in REACHES.items()},
                                          "seconds": round(time.time() - t0), "levels": table})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
