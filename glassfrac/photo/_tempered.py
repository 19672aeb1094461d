"""Tempered glass: fragments between the cracks, their sizes, and the EN 12150-1 dicing count.

Fragments are the connected regions of pixels (4-connected, so a diagonal gap in a crack line
does not merge two fragments) that are neither on a local line threshold (dark lines, or
light ones where those hang together as a network and the dark ones do not: see _crack_lines)
nor on the crack map's centre lines of that polarity, after short gaps in the
crack lines are closed along each line's own direction and the regions are cut where two
fragments meet through a neck (a watershed of the distance to the cracks); those that touch
the photo's border (the background around the pane, or fragments cut by the frame) are left
out, and so are those outside the pane's box: the fringe of regions that the threshold cuts
out of the table just outside the pane, beyond a row or column where hardly anything is
covered (see _pane_box), or beyond the pane's straight ground edge where it shows (a mottled
table is cut as densely as the glass; see _edge_cut); the 25 mm edge band is kept from that
box (``pane_xyxy_px``), or from the pane's box where it is given.
Checked against rendered dicing photos with known fragments (``benchmarks/photo_dicing.py``).
EN 12150-1 (fragmentation test, clause 8) counts the fragments in the 50 mm x 50 mm square
with the fewest of them, outside a 100 mm radius around the impact and a 25 mm band along the
edges; fragments cut by the square's edge count as halves. Only squares on the fragmented
glass are searched (GLASS_COVER of them where the cracks are dense, and no more than the rest
over regions left out), not the background, a hole, or a patch whose fragments could not be
told apart. With a pixel scale that count is reported; the size distribution is in px^2
and, with a scale, in mm^2.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["fragment_stats"]

SQUARE_M = 0.050  # side of the counting square [m]
IMPACT_EXCLUSION_M = 0.100  # radius kept out around the impact [m]
EDGE_EXCLUSION_M = 0.025  # band kept out along the pane's edge [m]
GLASS_COVER = 0.98  # share of a counting square that must be fragmented glass
GLASS_DENSITY = 0.3  # crack density of glass, against its median on the cracked part
CLOSE_LENGTH = 5  # gaps in a crack line closed along it [working px]
# Two fragments meeting through a neck are cut apart where the neck's distance to the cracks,
# plus NECK_SOFT, is under NECK_RATIO of the narrower one's (the same share at every scale).
NECK_RATIO = 0.75
NECK_SOFT = 0.5  # [working px]: keeps the ratio sensible on fragments a few pixels wide
# Below ~3x3 px a "fragment" is a gap between two crack pixels, not glass.
MIN_REGION_PX2 = 9  # [working px^2]
# The pane's box is cut where its fragments cover under PANE_COVER of their median share of
# a row or column, and beyond it under PANE_OUTSIDE, within PANE_FRINGE of the box around
# all fragments (see _pane_box).
PANE_COVER = 0.65
PANE_OUTSIDE = 0.8
PANE_FRINGE = 0.2
# The pane's ground edge: a straight line darker (or lighter) than either side of it, by
# EDGE_DIP [gray, 0-1] over 3/4 of its length, at most EDGE_SLOPE off the photo's axes, where
# the fragments cover under EDGE_COVER of their median (see _edge_cut).
EDGE_DIP = 0.018
EDGE_SLOPE = 0.06
EDGE_COVER = 0.8
# It is looked for only on the sides where the fragments run to within EDGE_NEAR of the photo's
# width or height of its border, as a textured fringe does (the line threshold cuts it up
# everywhere, to 1-3 px from the border); a pane on a plain table has a bare strip round it,
# and is cut by _pane_box (rendered panes leave 1.8% of the photo or more: at 2%, 9 panes in
# 630 were looked at, and flagged in pane_at_border).
EDGE_NEAR = 0.012
# Where the cover outside the line found is under EDGE_BARE of the median (the photo's border,
# whose regions are left out), the edge is looked for further in: a line darker or lighter than
# both sides by 2 EDGE_DIP, or a step of EDGE_STEP from one side to the other, where the cover
# dips under EDGE_EMPTY, beyond a fringe covered EDGE_FRINGE of the median or more.
EDGE_BARE = 0.3
EDGE_STEP = 0.15
EDGE_EMPTY = 0.5
EDGE_FRINGE = 0.5


def fragment_stats(cm, *, pixel_scale: float | None = None, center=None, keep=None,
                   pane=None):
    """Fragment statistics of a crack map; ``pixel_scale`` [photo px/m], ``center`` (x, y)
    [photo px], ``pane`` the pane's box (x0, y0, x1, y1) [photo px] (found from the
    fragments when None: see _pane_box and _edge_cut). Returns (fragments dict, dicing dict
    or None); the fragments' ``pane_at_border`` names the sides of a pane's box found where
    the fragments kept run to within EDGE_NEAR of the photo's border (the pane runs past the
    photo there, or a textured background is taken for glass). With ``keep`` (a dict), what
    the overlay draws goes into it, at working resolution: ``labels`` (the fragment of each
    pixel, 0 on the cracks and on regions left out), and with a count ``square`` (x0, y0, x1,
    y1), ``whole`` and ``cut`` (the labels of the fragments counted 1 and 1/2), ``pane`` (the
    pane's box as found), ``searched`` (the box the square was looked for in, 25 mm inside
    it) and ``impact_exclusion`` ((x, y), radius) or None."""
    import cv2

    s = cm.scale
    # Dicing cracks are faint hairlines packed a few pixels apart: a local line threshold
    # closes fragment outlines far better than the ridge map made for star cracks, whose mask
    # is as wide as its filters and would fill the narrow fragments. Only the ridge map's
    # centre lines of the cracks' own polarity are added: between two dark cracks a few pixels
    # apart the strip of glass is a light ridge at the coarse scales, and where the map keeps
    # both polarities its centre line cut the long fragments in two along their length (hard
    # dev panes, seeds 7990100-7990111: 5295 of the 6087 skeleton pixels off the threshold's
    # lines were of the other polarity). It costs light cracks on a dark cloth over a mottled
    # table the pane's dark ground edge band, whose centre line had kept the glass's edge
    # regions apart from the table's (benchmarks/photo_dicing.py --table textured: 25 panes
    # of 270 more than 8 px off before, 36 after; every box that got worse is of a light-
    # cracked pane).
    lines, light = _crack_lines((cm.gray * 255).astype(np.uint8))
    crack = np.maximum(lines, (cm.skeleton & ((cm.polarity > 0) == light)).astype(np.uint8))
    # Dicing cracks photograph as broken lines: a gap of a pixel or two would merge two
    # fragments. Each crack pixel's gaps are closed along its own direction only (of four),
    # so that two parallel cracks a few pixels apart are not closed across: that would fill
    # the narrow fragment between them.
    along = np.round((np.degrees(np.arctan2(cm.uy, cm.ux)) % 180.0) / 45.0).astype(int) % 4
    # Threshold pixels off the ridge map have no direction (ux = uy = 0): they are not closed.
    # Taken as horizontal (the angle of a zero vector), they were closed in x only, and the
    # fragments came out cut into thin horizontal strips (a hard dev photo: 254 regions 3 px
    # high or less and twice as wide, 2 as narrow and twice as tall).
    along[np.hypot(cm.ux, cm.uy) < 1e-6] = 4
    closed = crack.copy()
    for d, k in zip((0, 2, 1, 3), _line_kernels(CLOSE_LENGTH)):  # x, y, down-right, down-left
        closed = np.maximum(closed, cv2.morphologyEx(crack & (along == d).astype(np.uint8),
                                                     cv2.MORPH_CLOSE, k))
    # A longer gap leaves two fragments joined by a neck: cut there.
    free = _split_necks(1 - closed)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(free, connectivity=4)
    h, w = labels.shape
    x0, y0 = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    x1 = x0 + stats[:, cv2.CC_STAT_WIDTH]
    y1 = y0 + stats[:, cv2.CC_STAT_HEIGHT]
    area = stats[:, cv2.CC_STAT_AREA].astype(np.float64)
    inner = (x0 > 0) & (y0 > 0) & (x1 < w) & (y1 < h)
    inner &= area >= MIN_REGION_PX2
    # A fragment lies among cracks: a region cut out of the bare background around the pane
    # (the table, the light box) has hardly any near it.
    k = max(15, int(0.03 * max(h, w))) | 1
    near = cv2.blur(closed.astype(np.float32), (k, k))
    typical = float(np.median(near[closed > 0])) if closed.any() else 0.0
    cxi = np.clip(np.round(cents[:, 0]).astype(int), 0, w - 1)
    cyi = np.clip(np.round(cents[:, 1]).astype(int), 0, h - 1)
    inner &= near[cyi, cxi] >= GLASS_DENSITY * typical
    inner[0] = False
    # Nor is a region cut out of the fringe just outside the pane: the pane ends where its
    # fragments stop covering the glass (see _pane_box).
    box = None
    if pane is not None:
        box = tuple(float(v) * s for v in pane)
    elif inner.any():
        box = _edge_cut(cm.gray, _pane_box(inner[labels]), inner[labels])
    at_border = []  # the sides of the pane's box found that the photo's border bounds
    if box is not None:
        bx0, by0, bx1, by1 = box
        inner &= ((cents[:, 0] >= bx0) & (cents[:, 0] < bx1)
                  & (cents[:, 1] >= by0) & (cents[:, 1] < by1))
        if pane is None and inner.any():
            gaps = (x0[inner].min(), y0[inner].min(), w - x1[inner].max(), h - y1[inner].max())
            at_border = [name for name, gap, across in zip(
                ("left", "top", "right", "bottom"), gaps, (w, h, w, h))
                if gap <= EDGE_NEAR * across]
    if keep is not None:
        keep["labels"] = np.where(inner[labels], labels, 0).astype(np.int32)
    areas_px = area[inner] / (s * s)  # back to photo pixels
    frag: dict[str, Any] = {"count": int(inner.sum()), "pane_at_border": at_border}
    if len(areas_px):
        q = np.percentile(areas_px, [10, 50, 90])
        frag["area_px2"] = {"p10": float(q[0]), "median": float(q[1]), "p90": float(q[2])}
        if pixel_scale:
            mm2 = areas_px / (pixel_scale / 1000.0) ** 2
            q = np.percentile(mm2, [10, 50, 90])
            frag["area_mm2"] = {"p10": float(q[0]), "median": float(q[1]), "p90": float(q[2])}
            edges = np.geomspace(max(mm2.min(), 1e-3), mm2.max() * 1.0001, 13)
            hist, _ = np.histogram(mm2, edges)
            frag["histogram_mm2"] = {"edges": edges.tolist(), "counts": hist.tolist()}
    if not pixel_scale:
        return frag, None
    # Regions left out (neither crack nor counted, nor a gap between crack pixels).
    left = (free > 0) & ~inner[labels] & (area[labels] >= MIN_REGION_PX2)
    return frag, _dicing(labels, inner, cents, (x0, y0, x1, y1), pixel_scale * s, center, s,
                         closed, keep, left, None if pane is None else box)


def _crack_lines(g8) -> tuple[np.ndarray, bool]:
    """The crack lines of ``g8`` (uint8) by a local threshold (1 on them), and whether they
    are lighter than the glass (against a dark background).

    The polarity is the one whose lines hang together: the crack lines of a broken pane are
    one network, the glass between them (lighter than its local mean where the cracks are
    dark) a few thousand separate fragments. So each polarity is thresholded and the one
    whose largest 8-connected piece holds the greater share of its pixels is kept. On the
    90 rendered dev panes (seeds 7990100-7990129, three levels) it was right on every one:
    the crack lines' largest piece held 2-100 % of their pixels, the glass's 0-10 % (2.5
    times less at least, on a hard pane); on the five real photos 10-22 % against 1-2 %.
    The share of the crack map's pixels that are light, used before, was wrong on 8 of the
    30 hard ones: where the map keeps both polarities, the strips of glass between dark
    cracks are light ridges as many as the cracks, and the fragments were cut out of the
    crack lines."""
    import cv2

    block = max(15, int(0.02 * max(g8.shape))) | 1
    best = None
    for light in (False, True):
        lines = cv2.adaptiveThreshold(g8, 1, cv2.ADAPTIVE_THRESH_GAUSSIAN_C,
                                      cv2.THRESH_BINARY if light else cv2.THRESH_BINARY_INV,
                                      block, -4 if light else 4)
        _, _, stats, _ = cv2.connectedComponentsWithStats(lines, connectivity=8)
        area = stats[1:, cv2.CC_STAT_AREA]
        share = float(area.max()) / float(area.sum()) if len(area) else 0.0
        if best is None or share > best[0]:
            best = (share, lines, light)
    return best[1], best[2]


def _pane_box(on) -> tuple[int, int, int, int]:
    """The pane's box (x0, y0, x1, y1) [working px] in ``on`` (True on the fragments kept).

    Across the pane, the fragments cover a steady share of each row and column (all but the
    cracks). Just outside it, the line threshold also cuts the noise of the table, or a
    textured background, into regions, and some lie among enough cracks to pass for
    fragments; the pane's edge line, where hardly anything is covered, parts them from the
    glass. So the box around all the fragments is cut, within PANE_FRINGE of its width or
    height, at the innermost column or row whose cover (over the box's middle half the other
    way, and over 3 px, so that one crack line along the edge is not taken for it) is under
    PANE_COVER of its median, where beyond it the cover is under PANE_OUTSIDE of the median.
    A fringe covered as densely as the glass is not told apart (real photo report158: the
    mottled paper above the pane)."""
    ys, xs = np.nonzero(on)
    x0, x1, y0, y1 = int(xs.min()), int(xs.max()) + 1, int(ys.min()), int(ys.max()) + 1
    sides = []
    for lo, hi, cover in (
        (x0, x1, on[y0 + (y1 - y0) // 4: y1 - (y1 - y0) // 4, x0:x1].mean(axis=0)),
        (y0, y1, on[y0:y1, x0 + (x1 - x0) // 4: x1 - (x1 - x0) // 4].mean(axis=1)),
    ):
        n = len(cover)
        k = max(1, int(PANE_FRINGE * n))
        typical = float(np.median(cover))
        low = np.convolve(cover, np.ones(3) / 3, mode="same") < PANE_COVER * typical
        before = np.cumsum(cover) / np.arange(1, n + 1)  # mean cover from the box's start
        after = (np.cumsum(cover[::-1]) / np.arange(1, n + 1))[::-1]  # and to its end
        start = np.nonzero(low[:k] & (before[:k] < PANE_OUTSIDE * typical))[0]
        end = np.nonzero(low[n - k:] & (after[n - k:] < PANE_OUTSIDE * typical))[0]
        sides.append((lo + (int(start[-1]) + 1 if len(start) else 0),
                      hi - (k - int(end[0]) if len(end) else 0)))
    (bx0, bx1), (by0, by1) = sides
    return bx0, by0, bx1, by1


def _edge_cut(gray, box, on) -> tuple[int, int, int, int]:
    """``box`` (x0, y0, x1, y1) [working px] cut further on each side where the pane's ground
    edge shows: a textured fringe (a mottled table, paper, cloth) is cut into regions as densely
    as the glass and stays in the box of _pane_box, but all five real photos show the pane's
    edge as a straight dark band. On each side, lines within EDGE_SLOPE of the photo's axis are
    scored by how much darker (or lighter) than either side of them they are (a top-hat of the
    median along each eighth of the line, at half the working resolution, 7 px wide), over 3/4
    of the eighths; the box is cut at the outermost line scoring EDGE_DIP or more, from the
    photo's border to PANE_FRINGE inside the fragments' box, where the fragments ``on`` cover
    under EDGE_COVER of their median (on plain tables, without that test, the cut fell up to
    150 px inside the pane, on lines across which the fragments lay as elsewhere). Where
    that line has next to nothing covered outside it (under EDGE_BARE: the photo's border,
    whose regions are left out), or where there is none, the cut is at the first strong line
    (EDGE_STEP, 2 EDGE_DIP) with the cover under EDGE_EMPTY on it beyond a covered fringe
    (rendered panes on a mottled table, held out: 20 in 90 kept some of the table, now 7;
    the regions at the border, and a light box's edge band lighter than the table, had
    stopped it at the border). Only the
    sides where the fragments run to within EDGE_NEAR of the photo's border are looked at:
    where a bare strip parts them from it, _pane_box has found the edge, and a straight
    crack line inside the glass was taken for it (rendered panes on a plain table: 11 in 450
    cut more than 8 px inside, one 121 px)."""
    import cv2

    g = cv2.resize(gray.astype(np.float32), None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    ys, xs = np.nonzero(on)
    fx0, fy0, fx1, fy1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
    wh, ww = on.shape
    out = list(box)
    kern = cv2.getStructuringElement(cv2.MORPH_RECT, (7, 1))
    for side in "LRTB":
        across = side in "LR"
        a, o = (g, on) if across else (g.T, on.T)
        if side in "RB":
            a, o = a[:, ::-1], o[:, ::-1]
        a = np.ascontiguousarray(a)
        lo, hi = (fx0, fx1) if across else (fy0, fy1)  # the fragments' box across the line
        ra, rb = (fy0, fy1) if across else (fx0, fx1)  # and along it
        outer = lo if side in "LT" else (ww if across else wh) - hi
        n = int(min(a.shape[1] // 2, (outer + PANE_FRINGE * (hi - lo)) / 2))
        if n < 8 or outer > EDGE_NEAR * o.shape[1]:
            continue
        rows = np.arange(int(0.1 * a.shape[0]), int(0.9 * a.shape[0])).astype(np.float32)
        offs = np.arange(n, dtype=np.float32)
        my = np.repeat(rows[:, None], n, 1)
        score = np.zeros(n, np.float32)
        step = np.zeros(n, np.float32)  # how much lighter or darker the 6 px in than out
        for b in np.arange(-EDGE_SLOPE, EDGE_SLOPE + 1e-9, 2.0 / len(rows)):
            mx = (offs[None, :] + b * (rows - a.shape[0] / 2)[:, None]).astype(np.float32)
            line = cv2.remap(a, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            med = np.stack([np.median(c, axis=0) for c in np.array_split(line, 8)])
            dark = cv2.morphologyEx(med, cv2.MORPH_CLOSE, kern) - med
            light = med - cv2.morphologyEx(med, cv2.MORPH_OPEN, kern)
            score = np.maximum(score, np.maximum(np.percentile(dark, 25, axis=0),
                                                 np.percentile(light, 25, axis=0)))
            c = np.cumsum(np.pad(med, ((0, 0), (1, 0)), mode="edge"), axis=1)
            j = np.arange(6, n - 7)
            diff = np.zeros_like(med)
            diff[:, j] = ((c[:, j + 7] - c[:, j + 1]) - (c[:, j] - c[:, j - 6])) / 6.0
            step = np.maximum(step, np.maximum(np.percentile(diff, 25, axis=0),
                                               np.percentile(-diff, 25, axis=0)))
        score[:3] = 0  # the photo's own border
        peak = ((score >= EDGE_DIP) & (score >= np.r_[0, score[:-1]])
                & (score >= np.r_[score[1:], 0]))
        cover = o[ra + (rb - ra) // 4: rb - (rb - ra) // 4].mean(axis=0)
        cover = np.convolve(cover, np.ones(3) / 3, mode="same")
        span = cover[lo:hi] if side in "LT" else cover[o.shape[1] - hi:o.shape[1] - lo]
        typical = float(np.median(span))
        dip = np.array([cover[max(0, 2 * i - 2):2 * i + 4].min() for i in range(n)])
        cut = None
        for i in np.nonzero(peak & (dip < EDGE_COVER * typical))[0]:
            cut = int(i)
            break
        if cut is None or cover[:2 * cut].mean() < EDGE_BARE * typical:
            # No line, or nothing much outside it: the regions that touch the photo's border
            # are left out, so the cover is low along it, and a mottle line there passes.
            # Where a covered fringe follows, the pane's edge is the strong line with next to
            # nothing covered on it beyond that fringe (a light box's edge band can be lighter
            # than the table, and a dark cloth's as dark as the glass: a step, not a dip).
            start = 0 if cut is None else cut
            strong = ((score >= 2 * EDGE_DIP) | (step >= EDGE_STEP)) & (dip < EDGE_EMPTY * typical)
            for i in np.nonzero(strong)[0]:
                if i > start + 2 and cover[2 * start:2 * i].mean() >= EDGE_FRINGE * typical:
                    near = np.arange(i, min(n, i + 4))
                    cut = int(near[np.argmax(np.maximum(score[near] / (2 * EDGE_DIP),
                                                        step[near] / EDGE_STEP))])
                    break
        if cut is not None:
            k = 2 * cut + 1  # [working px] from the photo's border
            if side == "L":
                out[0] = max(out[0], k)
            elif side == "R":
                out[2] = min(out[2], ww - k)
            elif side == "T":
                out[1] = max(out[1], k)
            else:
                out[3] = min(out[3], wh - k)
    return out[0], out[1], out[2], out[3]


def _split_necks(free):
    """``free`` (1 off the cracks) with watershed lines cut where two fragments meet through a
    gap in the crack line between them: a neck narrower than NECK_RATIO of both fragments'
    own width (their distance to the cracks, each plus NECK_SOFT).

    The markers are the regional maxima of the log distance reconstructed from itself less
    log(1 / NECK_RATIO) (h-maxima as Grimaud and Vachier define them): one marker for each
    fragment whose width does not fall by that share. scikit-image's ``h_maxima`` marks the
    separate tops along one ridge instead: on a strip of constant width drawn at a slant it
    gives 16 markers, and a long fragment was cut into slivers (rendered dicing counts ran
    20% high in the squares with the largest fragments)."""
    import cv2
    from skimage.morphology import local_maxima, reconstruction
    from skimage.segmentation import watershed

    off = free > 0
    dist = cv2.distanceTransform(off.astype(np.uint8), cv2.DIST_L2, 3)
    # 4-connected throughout, as the regions are: every region keeps a marker, its
    # reconstruction staying above the cracks' log(NECK_SOFT) (8-connected, a sliver touching
    # another fragment at a corner shared its plateau and lost its marker, and was dropped).
    width = np.log(dist.astype(np.float64) + NECK_SOFT)
    cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)
    kept = reconstruction(width - math.log(1.0 / NECK_RATIO), width, method="dilation",
                          footprint=cross)
    peaks = (local_maxima(kept, connectivity=1) & off).astype(np.uint8)
    _, markers = cv2.connectedComponents(peaks, connectivity=4)
    ws = watershed(-dist, markers, mask=off, watershed_line=True)
    return (free & (ws > 0)).astype(np.uint8)


def _line_kernels(n: int) -> list[np.ndarray]:
    """Line structuring elements of length ``n`` [px]: horizontal, vertical, two diagonals."""
    h = np.zeros((n, n), np.uint8)
    h[n // 2] = 1
    return [h, h.T.copy(), np.eye(n, dtype=np.uint8), np.fliplr(np.eye(n, dtype=np.uint8)).copy()]


def _dicing(labels, inner, cents, boxes, px_per_m, center, s, crack, keep, left,
            pane=None) -> dict[str, Any]:
    """The 50 mm square with the fewest fragments (working px; ``px_per_m`` at working res),
    25 mm inside ``pane`` (x0, y0, x1, y1) [working px], or where it is None inside the box
    around the fragments kept; what the overlay draws goes into ``keep`` (see
    fragment_stats) where it is a dict."""
    import cv2

    h, w = labels.shape
    side = SQUARE_M * px_per_m
    edge = EDGE_EXCLUSION_M * px_per_m
    # The pane: the one given, or the box around the inner fragments (the photo's border is
    # not the pane's).
    ys, xs = np.nonzero(inner[labels])
    if len(xs) == 0:
        return {"count": None, "reason": "no fragments found"
                + (" in the pane given" if pane is not None else "")}
    if pane is None:
        pane = (float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1))
    px0, px1 = pane[0] + edge, pane[2] - 1 - edge
    py0, py1 = pane[1] + edge, pane[3] - 1 - edge
    if px1 - px0 < side or py1 - py0 < side:
        return {
            "count": None,
            "reason": f"the pane ({(pane[2] - pane[0]) / px_per_m * 1e3:.0f} mm wide at this "
            "scale) has no room for a 50 mm square 25 mm from its edges: check --px-per-mm",
        }
    idx = np.nonzero(inner)[0]
    cx, cy = cents[idx, 0], cents[idx, 1]
    # Glass: where the cracks are dense, their share over half a square at least GLASS_DENSITY
    # of its typical (median) value on the cracked part of the photo. A square must lie on it:
    # over the background or a bare part of the photo it would find "no fragments" and win
    # the fewest-fragments search.
    k = max(3, int(side / 2)) | 1
    density = cv2.blur(crack.astype(np.float32), (k, k))
    typical = float(np.median(density[density > 0])) if (density > 0).any() else 0.0
    glass = (density >= GLASS_DENSITY * typical).astype(np.uint8)
    cover = cv2.integral(glass)
    unknown = cv2.integral(left.astype(np.uint8))
    step = max(1.0, side / 10)
    best = None
    imp = None if center is None else (center[0] * s, center[1] * s)
    for y in np.arange(py0, py1 - side + 1e-9, step):
        for x in np.arange(px0, px1 - side + 1e-9, step):
            a, b = int(round(x)), int(round(y))
            e, f = min(w, int(round(x + side))), min(h, int(round(y + side)))
            on_glass = cover[f, e] - cover[b, e] - cover[f, a] + cover[b, a]
            if on_glass < GLASS_COVER * (e - a) * (f - b):
                continue
            # Nor over regions left out (a patch whose cracks were too faint to close it
            # reads as background): their fragments would not be counted, and such a square
            # would win the search (real photo p04: a square a sixth over them, 15.5 against
            # 16.5 away from them).
            lost = unknown[f, e] - unknown[b, e] - unknown[f, a] + unknown[b, a]
            if lost > (1.0 - GLASS_COVER) * (e - a) * (f - b):
                continue
            if imp is not None:
                # Nearest point of the square to the impact must be outside the exclusion.
                nx = min(max(imp[0], x), x + side)
                ny = min(max(imp[1], y), y + side)
                if math.hypot(nx - imp[0], ny - imp[1]) < IMPACT_EXCLUSION_M * px_per_m:
                    continue
            n = int(((cx >= x) & (cx < x + side) & (cy >= y) & (cy < y + side)).sum())
            if best is None or n < best[0]:
                best = (n, x, y)
    if best is None:
        return {"count": None, "reason": "no 50 mm square fits on the fragmented glass outside "
                "the 100 mm impact zone (check --px-per-mm, or the photo shows too little glass)"}
    _, x, y = best
    # Exact EN 12150-1 count in the chosen square: whole fragments 1, cut ones 1/2.
    xi0, yi0 = int(round(x)), int(round(y))
    xi1, yi1 = int(round(x + side)), int(round(y + side))
    win = labels[yi0:yi1, xi0:xi1]
    present = np.unique(win)
    present = present[inner[present]]
    bx0, by0, bx1, by1 = (b[present] for b in boxes)
    whole = (bx0 >= xi0) & (by0 >= yi0) & (bx1 <= xi1) & (by1 <= yi1)
    count = float(whole.sum() + 0.5 * (~whole).sum())
    if keep is not None:
        keep.update(square=(xi0, yi0, xi1, yi1), whole=present[whole], cut=present[~whole],
                    pane=tuple(int(round(v)) for v in pane),
                    searched=(float(px0), float(py0), float(px1), float(py1)),
                    impact_exclusion=None if imp is None else (imp, IMPACT_EXCLUSION_M * px_per_m))
    return {
        "count": count,
        "whole": int(whole.sum()),
        "cut": int((~whole).sum()),
        "square_xywh_px": [float(x / s), float(y / s), float(side / s), float(side / s)],
        "pane_xyxy_px": [float(v / s) for v in pane],
        "rule": "EN 12150-1: fewest fragments in a 50 x 50 mm square, 100 mm from the impact "
        "and 25 mm from the edges; cut fragments count 1/2",
    }
