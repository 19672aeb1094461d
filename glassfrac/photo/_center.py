"""The impact centre of a star crack pattern: where the straight pieces of the cracks point.

Radial cracks run away from the impact, so their line elements point at it, and they still
do in an oblique view (a perspective maps lines through a point to lines through its image);
ring cracks run across the rays, so their normals point at it (a break with few radials and
many rings, as in PMMA, is located by its rings). Scene edges, text and boxes give line
elements too, but they do not all point at one place. The score of a candidate centre is how
sharply the line elements (the crack map's ridge crests, directions from its Hessian) line up
with the rays from it (or across them), counted per direction sector so that votes from all
round beat as many from one line; the best candidate of a grid is refined around itself. The
votes come from every ridge crest above the low threshold, not only from the skeleton of the
crack mask: a faint crack seldom reaches the high threshold that seeds the mask, but its
crests still point at the impact. Where the skeleton itself points at that centre (a clean
photo), it has the last word on the centre's last few pixels.
:func:`segments` gives the straight pieces (OpenCV's probabilistic Hough transform) that the
overlay draws.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._cracks import select
from ._pool import one_blas_thread, threads

__all__ = ["Center", "find_center"]

N_SECTORS = 12  # direction sectors around a candidate centre (30 deg each)
# Weight of the ring votes: a ring crack runs across the rays from the impact, so its line
# elements vote for the centres on their normal. On the photos of ring-rich PMMA breaks (few
# radials, many rings) of the calibration recovery set, the centre came within 10 px in 27 of
# 30 with ring votes (weight 0.5 or 1) against 6 of 30 without; on 30 dev photos per level,
# easy and medium ones were unchanged, hard ones within 10 px 0.50 at 0.5 against 0.43 at 1
# and without.
RING_WEIGHT = 0.5
# Votes from the ridge crests rather than the skeleton, with the polish below: on 60 dev
# photos per level (seeds 962000-962059) the centre came within 10 px on 0.67 of the hard
# ones against 0.43 from the skeleton, on 0.25 of the extreme ones against 0.07, on 0.95 of the
# medium ones against 0.93, and on all easy ones. The faint crests of a clean photo pull the
# centre a few px off, and counts with it: where at least POLISH_SUPPORT of the skeleton
# points at the centre, it is refined once more on the skeleton, within +-1.5 diag / POLISH
# (150 easy dev photos: exact count 0.947 without this, 0.967 with it).
# Tried and left (session 22; hard and extreme dev photos, seeds 962420-962479, 60 each): on
# the hard ones the centre came within 10 px on 0.57 (within 20 px on 0.88), and the count
# within max(1, 15 %) on 0.53 of those within 10 px against 0.26 of the 19 that were 10-20 px
# off. Only a quarter of the voting crests lie on the cracks there (within 2 px), and on those
# 19 photos the found centre outscores the true one under every variant of the score tried
# (no ring votes, near votes weighted up, cos**16, the sector sum, each crest piece's votes
# capped): the score, not the search, puts it there. Refinements around the found centre,
# each worse or no better: the sector score of crests 0.02-0.12 diag away (within 10 px 0.62,
# within 20 px 0.82), other reaches (0.2-0.58 within 10 px); the point most lines pass within
# 2-5 px of (crest directions, skeleton directions, Hough segments: 0.13-0.40); the point that
# makes the polar ridge sharpest along the rays (0.20-0.47); the crushed zone's texture
# (0.07). Nor is the ridge along the cracks' paths a better judge (session 26): on 96 hard
# and extreme dev photos whose centre was found 30 px or more off (seeds 964000-964239), the
# ridge summed along the best paths through the counting annulus (_count._path_count's excess
# over its null) was higher at the true centre than at the found one on 57 % of them.
# Nor are votes from long straight pieces only (session 27): the crests kept where a Hough
# segment of at least 2 % of the diagonal runs (OpenCV's probabilistic Hough on the crest
# map, within 1 px of it), on 120 dev photos a level (seeds 964000-964119, found centre),
# put the centre within 10 px on 13 hard photos against 64 with every crest (extreme 1
# against 29, medium 111 against 120), and the count within max(1, 15 %) on 10 against 46:
# a faint crack's crests seldom line up into a segment, so most of its votes go.
# Nor a coarse grid twice as fine (diag / 80, session 30; the same 120 dev photos a level):
# centres within 10 px hard 64 -> 63, medium 120 -> 117, extreme 29 -> 27; counts within
# max(1, 15 %) hard 46 -> 47 and extreme 11 -> 15 (of both, 11 gained and 6 lost: churn,
# not better centres); crack-free crops taken for stars 10 -> 12 of 400 (i = 936-1335).
# Nor twice the line elements (max_points 5000, session 31): on those dev photos counts within
# max(1, 15 %) hard 46 -> 51, extreme 11 -> 17, medium 112 -> 110, crops taken for stars
# 10 -> 12 (12 changed); on held-out set A easy exact 0.9625 -> 0.95, hard within 0.4125 ->
# 0.375, extreme 0.1125 -> 0.1375, false stars 2 -> 4 of 72, for twice the centre's cost.
POLISH = 160.0
POLISH_SUPPORT = 0.5
# The centre's stability: the share of HALVES random halves of the crack pieces (connected
# pieces of the crest map, each half about half of them) whose own best centre comes within
# STABLE_WITHIN of the diagonal of the centre of all of them (see find_center). With 6 halves
# the share moved by a sixth from one draw of the halves to another: the sharp "camera" (no
# cracks) had 2 of 6, 9 of 12 and 15 of 24, "immunohistochemistry" 2 of 6 and 10 of 12, so
# whether a scene passed hung on the draw. Each half is refined as the centre of all is, but
# decided as soon as the rounds left cannot bring it within STABLE_WITHIN (or take it out),
# and halves at the same point are scored together (see _stable_share). The answers were the
# same as with each half refined in full (every field of find_center's result on 120 rendered
# photos of seeds 964000-964029 and the 18 crack-free scenes), at about half the cost. find_center
# takes 80-97 ms with 24 halves against 57-66 ms with one (1024 px working side, this 2-core
# machine); refined in full, 24 halves took 115-142 ms, and the whole analysis of
# benchmarks/photo_speed.py's 2 MP photo 0.43 s against 0.39 s now (the two in turn in one
# process).
HALVES = 24
STABLE_WITHIN = 0.015
# Another impact is looked for (find_center's ``exclude``) at least this share of the
# diagonal away from the one found.
EXCLUDE_NEAR = 0.06


@dataclasses.dataclass(frozen=True)
class Center:
    """A centre at working resolution: ``xy`` [px], ``support`` (share of crack pixels that
    point at it within 18 deg), ``n_lines`` (crack pixels used), ``tolerance`` (final grid
    step [px]), ``ring_support`` (share that run across the rays from it within 18 deg),
    ``prominence`` (how far the best cell of the coarse grid stands out of the others, in
    median absolute deviations from their median), ``stability`` (the share of random halves
    of the crack pieces that find the centre again, see HALVES)."""

    xy: tuple[float, float]
    support: float
    n_lines: int
    tolerance: float
    ring_support: float = 0.0
    prominence: float = 0.0
    stability: float = 0.0


def segments(skeleton: np.ndarray) -> np.ndarray:
    """Straight pieces of the skeleton, (N, 4) as x0, y0, x1, y1 [px]."""
    import cv2

    diag = math.hypot(*skeleton.shape)
    min_len = max(8, int(0.02 * diag))
    lines = cv2.HoughLinesP(
        skeleton.astype(np.uint8) * 255, 1, np.pi / 360, threshold=max(6, min_len // 2),
        minLineLength=min_len, maxLineGap=2,
    )
    if lines is None:
        return np.zeros((0, 4), np.float64)
    return lines.reshape(-1, 4).astype(np.float64)


def _without(pixels: np.ndarray, ux, uy, exclude) -> np.ndarray:
    """``pixels`` less those that point at one of the points ``exclude`` (x, y) [px] (within
    18 deg, as :func:`_supports` counts them, and farther than 2 % of the diagonal): the
    cracks of another impact."""
    if not exclude:
        return pixels
    ys, xs = np.nonzero(pixels)
    r_min = 0.02 * math.hypot(*pixels.shape)
    drop = np.zeros(len(xs), bool)
    for ex, ey in exclude:
        vx, vy = xs - np.float32(ex), ys - np.float32(ey)
        d = np.sqrt(vx * vx + vy * vy) + np.float32(1e-6)
        cos = np.abs(vx * ux[ys, xs] + vy * uy[ys, xs]) / d
        drop |= (cos > 0.95) & (d > r_min)
    out = pixels.copy()
    out[ys[drop], xs[drop]] = False
    return out


def _elements(pixels: np.ndarray, ux, uy, max_points: int):
    """Up to about ``max_points`` of the True pixels of ``pixels`` (evenly strided) and their
    line directions: (x, y, ux, uy) float32 arrays, or None with fewer than 30 pixels."""
    ys, xs = np.nonzero(pixels)
    if len(xs) < 30:
        return None
    stride = max(1, len(xs) // max_points)
    ys, xs = ys[::stride], xs[::stride]
    return (xs.astype(np.float32), ys.astype(np.float32), ux[ys, xs].astype(np.float32),
            uy[ys, xs].astype(np.float32))


def find_center(
    skeleton: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    *,
    max_points: int = 2500,
    support_from: np.ndarray | None = None,
    halves: int = HALVES,
    exclude=(),
    min_prominence: float = 0.0,
) -> Center | None:
    """The point the crack line elements converge on, or None without enough crack pixels.

    Each pixel of ``skeleton`` (crack centre lines or crests) is a line element (its Hessian
    direction). A candidate centre scores ``cos(angle)**8 + RING_WEIGHT * sin(angle)**8``
    between each element and the ray from the candidate to it (along the ray: a radial; across
    it: a ring), so only precise alignment counts; the votes are summed per 30 deg sector
    around the candidate and the sectors' square roots added, so that votes from many
    directions (an impact) beat as many from one line. A coarse grid over the photo is
    refined three times around its best cell. ``support`` and ``ring_support`` of the result
    are measured on the pixels of ``support_from`` when given (the crack skeleton, when the
    votes came from fainter line elements), else on those that voted. ``stability``: each of
    ``halves`` random halves of the connected pieces of ``skeleton`` is scored on the same
    grid and refined on its own, and the share of them whose centre comes within
    STABLE_WITHIN of the diagonal of the centre of all (before the polish below) is reported.
    The pixels that point at the points ``exclude`` (x, y) [px] take no part, neither in the
    votes, the pieces nor the support (another impact's cracks, see :func:`_without`). None
    too where the best cell stands out of the grid by less than ``min_prominence``.
    """
    # Without another impact's pixels its cracks no longer join this one's into one piece.
    skeleton = _without(skeleton, ux, uy, exclude)
    el = _elements(skeleton, ux, uy, max_points)
    if el is None:
        return None
    h, w = skeleton.shape
    diag = math.hypot(h, w)
    r_min = 0.02 * diag
    r_min2 = np.float32(r_min * r_min)
    inv = np.float32(1.0 / (0.25 * diag))
    masks = _halves(skeleton, el, halves)

    def score(cands: np.ndarray, sectors: bool, el, masks=None):
        """The candidates' scores, and with ``masks`` (one column per half of the line
        elements) each half's scores beside them."""
        chunks = [cands[i:i + 128] for i in range(0, len(cands), 128)]
        if len(chunks) == 1:
            parts = [score_chunk(chunks[0], sectors, el, masks)]
        else:
            with threads(len(chunks)) as pool:
                parts = list(pool.map(lambda c: score_chunk(c, sectors, el, masks), chunks))
        full = np.concatenate([p[0] for p in parts])
        return full if masks is None else (full, np.concatenate([p[1] for p in parts]))

    def score_chunk(cands: np.ndarray, sectors: bool, el, masks):
        x, y, ux_, uy_ = el
        c = cands.astype(np.float32)
        vx = x[None] - c[:, :1]
        vy = y[None] - c[:, 1:]
        d2 = vx * vx + vy * vy
        cos2 = (vx * ux_ + vy * uy_) ** 2 / (d2 + np.float32(1e-6))
        sin2 = np.float32(1.0) - cos2
        cos8 = (cos2 * cos2) ** 2 + np.float32(RING_WEIGHT) * (sin2 * sin2) ** 2
        dist = np.sqrt(d2)
        wgt = (d2 > r_min2) / (np.float32(1.0) + dist * inv)
        vote = wgt * cos8
        if not sectors:
            if masks is not None:
                return None, (vote @ masks) / np.maximum(wgt @ masks, 1e-6)
            return vote.sum(-1) / np.maximum(wgt.sum(-1), 1e-6), None
        # Votes summed per direction sector around the candidate and added up under a
        # square root: an impact gets them from all round, a point on one crack (or on a
        # scene edge, a text line) from one or two sectors only, however long the line.
        sector = _sectors(vx, vy, dist)
        acc = np.zeros(len(c), np.float32)
        half = None if masks is None else np.zeros((len(c), masks.shape[1]), np.float32)
        for k in range(N_SECTORS):
            vk = vote * (sector == k)
            acc += np.sqrt(vk.sum(-1))
            if masks is not None:
                half += np.sqrt(vk @ masks)
        full = acc / np.sqrt(np.maximum(wgt.sum(-1), 1e-6))
        if masks is not None:
            half /= np.sqrt(np.maximum(wgt @ masks, 1e-6))
        return full, half

    def refine(best, step, rounds, el):
        for _ in range(rounds):
            offs = np.linspace(-1.5 * step, 1.5 * step, 9)
            cands = (best + np.stack(np.meshgrid(offs, offs), -1).reshape(-1, 2)).astype(np.float32)
            # Near the winner the plain mean is sharper than the sector sum.
            best = cands[int(np.argmax(score(cands, False, el)))]
            step /= 4.0
        return best, step

    step = diag / 40.0
    gx = np.arange(step / 2, w, step)
    gy = np.arange(step / 2, h, step)
    cands = np.stack(np.meshgrid(gx, gy), -1).reshape(-1, 2).astype(np.float32)
    # Around an excluded impact the pixels it leaves (its crushed zone, its curved cracks)
    # still converge: another impact is looked for away from it.
    near = np.zeros(len(cands), bool)
    for ex in exclude:
        near |= np.hypot(cands[:, 0] - ex[0], cands[:, 1] - ex[1]) < EXCLUDE_NEAR * diag
    if near.all():
        return None

    def prominence_of(grid) -> float:
        """How far the best cell stands out of the others: an impact is a sharp peak, the
        best point of a scene's edges a mild one."""
        med = float(np.median(grid[~near]))
        mad = float(np.median(np.abs(grid[~near] - med))) + 1e-9
        return (float(grid[~near].max()) - med) / mad

    with one_blas_thread():
        # Below ``min_prominence`` the halves are not worth scoring: the grid alone first.
        if min_prominence > 0 and prominence_of(score(cands, True, el)) < min_prominence:
            return None
        grid, half_grid = score(cands, True, el, masks)
    grid = np.where(near, -np.inf, grid)
    half_grid = np.where(near[:, None], -np.inf, half_grid)
    best = cands[int(np.argmax(grid))]
    prominence = prominence_of(grid)
    first = step
    best, step = refine(best, step, 3, el)
    # Each half of the crack pieces on its own: an impact's cracks all point at it, so any
    # half of them finds it again; the best point of a scene's edges is a coincidence of a
    # few lines, which half of them seldom repeat.
    stability = _stable_share(
        cands[np.argmax(half_grid, axis=0)], first, best, STABLE_WITHIN * diag, masks,
        lambda c, m: score_chunk(c, False, el, m)[1],
    )
    if support_from is not None:
        el = _elements(_without(support_from, ux, uy, exclude), ux, uy, max_points)
        if el is None:
            return Center((float(best[0]), float(best[1])), 0.0, 0, float(step), 0.0, prominence,
                          stability)
    support, ring_support, n_far = _supports(el, best, r_min)
    if support_from is not None and POLISH and support >= POLISH_SUPPORT:
        best, step = refine(best, diag / POLISH, 2, el)
        support, ring_support, n_far = _supports(el, best, r_min)
    return Center((float(best[0]), float(best[1])), support, n_far, float(step), ring_support,
                  prominence, stability)


def _stable_share(starts, step, best, radius, masks, half_scores, rounds: int = 3) -> float:
    """The share of the halves (the columns of ``masks``) whose centre, refined from
    ``starts`` (one point a half) as find_center refines the centre of all (``rounds`` 9 x 9
    grids, each a quarter of the last), comes within ``radius`` of ``best``.
    ``half_scores(cands, masks)`` gives each half's plain mean scores of the candidates. A
    half is decided as soon as the rounds left cannot change the answer, and halves at the
    same point are scored together (their votes differ only in which elements count)."""
    n = masks.shape[1]
    live = [b for b in range(n) if masks[:, b].sum() >= 2]  # a half of under 2 elements fails
    points = {b: starts[b] for b in live}
    stable = 0
    for k in range(rounds + 1):
        # The most the rounds left can move a point: 1.5 steps along each axis a round.
        reach = 1.5 * math.sqrt(2.0) * step * sum(0.25 ** j for j in range(rounds - k))
        undecided = []
        for b in live:
            d = math.hypot(*(points[b] - best))
            if k == rounds:
                stable += d <= radius
            elif d + reach < radius - 1e-3:
                stable += 1
            elif d - reach <= radius + 1e-3:
                undecided.append(b)
        if k == rounds or not undecided:
            break
        groups: dict[tuple[float, float], list[int]] = {}
        for b in undecided:
            groups.setdefault((float(points[b][0]), float(points[b][1])), []).append(b)
        offs = np.linspace(-1.5 * step, 1.5 * step, 9)
        grid = np.stack(np.meshgrid(offs, offs), -1).reshape(-1, 2)
        for at, bs in groups.items():
            cands = (np.asarray(at, np.float32) + grid).astype(np.float32)
            # Near the winner the plain mean is sharper than the sector sum (as in refine).
            win = np.argmax(half_scores(cands, masks[:, bs]), axis=0)
            for b, i in zip(bs, win):
                points[b] = cands[i]
        live = undecided
        step /= 4.0
    return stable / max(n, 1)


# The cosines of the sector edges of the upper half-plane, from 180 deg down (see _sectors).
_SECTOR_COS = np.round(np.cos(np.pi * np.arange(N_SECTORS // 2, 0, -1) / (N_SECTORS // 2)),
                       12).astype(np.float32)


def _sectors(vx, vy, dist):
    """The direction sector (0 .. N_SECTORS - 1, counted from -180 deg) of the vectors
    ``vx, vy`` of lengths ``dist``: the bins of ``floor((atan2(vy, vx) + pi) / (2 pi /
    N_SECTORS))`` in float32, axes included (the coarse grid and the pixels often share a row
    or a column), read off the cosine by comparisons, which take a quarter of arctan2's time.
    A vector along -x (a pixel straight left of a candidate, on its row: atan2 gives pi, on the
    last edge) is in the last sector, with the vectors just above it, not in none."""
    cos = vx / np.maximum(dist, np.float32(1e-30))
    n = N_SECTORS // 2
    above = (cos > _SECTOR_COS[0]).view(np.int8).copy()  # edges below the cosine
    for e in _SECTOR_COS[1:]:
        above += cos > e
    # (along -x no edge is below the cosine, which would give sector 2 n: the last one instead)
    sector = select(vy >= 0, np.int8(2 * n) - np.maximum(above, np.int8(1)), above - np.int8(1))
    # Straight up (vx 0, vy < 0) falls on an edge, which atan2 puts in the sector above it.
    sector[(vx == 0) & (vy < 0)] = n // 2
    return sector


def _halves(pieces: np.ndarray, el, n: int) -> np.ndarray:
    """``n`` random halves (seeded: the same every time) of the connected pieces of the mask
    ``pieces``, as (len(el[0]), n) float32 columns of 1 for the line elements ``el`` (see
    _elements) that each half holds and 0 for the others."""
    import cv2

    n_labels, labels = cv2.connectedComponents(pieces.astype(np.uint8), connectivity=8)
    keep = np.random.default_rng(0).random((n_labels, n)) < 0.5
    return keep[labels[el[1].astype(np.intp), el[0].astype(np.intp)]].astype(np.float32)


def _supports(el, xy, r_min: float) -> tuple[float, float, int]:
    """Support, ring support and the number of line elements ``el`` (see _elements) farther
    than ``r_min`` [px] from ``xy``."""
    px = np.stack(el[:2], axis=1)
    u = np.stack(el[2:], axis=1)
    v = px - np.asarray(xy, np.float32)
    d = np.sqrt((v * v).sum(-1)) + 1e-6
    cos = np.abs((v * u).sum(-1)) / d
    far = d > r_min
    # Support: the share of crack pixels aligned with the rays within 18 deg; ring support:
    # across them within 18 deg (a fifth of them either way, for directions at random).
    if not far.any():
        return 0.0, 0.0, 0
    return float((cos[far] > 0.95).mean()), float((cos[far] < 0.31).mean()), int(far.sum())


def support_at(skeleton: np.ndarray, ux: np.ndarray, uy: np.ndarray, xy,
               max_points: int = 2500, exclude=()) -> float:
    """The share of the pixels of ``skeleton`` that point at ``xy`` (x, y) [px] within 18 deg
    (as :attr:`Center.support`; 0 with fewer than 30 pixels), of those that do not point at
    the points ``exclude`` (see :func:`_without`)."""
    el = _elements(_without(skeleton, ux, uy, exclude), ux, uy, max_points)
    if el is None:
        return 0.0
    return _supports(el, xy, 0.02 * math.hypot(*skeleton.shape))[0]
