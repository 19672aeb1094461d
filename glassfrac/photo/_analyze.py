"""``analyze``: one photograph in, one :class:`Measurement` out.

The steps of the data flow in order: gray at a working resolution, crack map, impact centre
(found or given), counts on circles, optional tempered-glass fragment statistics; the result
is reported in the photo's own pixels. A photo whose cracks come out wide at the working
resolution (a close-up) is analysed again at a lower one (see WIDE_PX), and a quiet photo in
which no star was found is analysed again with a lower crack threshold (see FAINT_FLOOR). Other
impacts' stars are reported beside the one counted (see SECOND_PROMINENCE). A photo
without a crack star gets ``found=False`` and a reason, never a made-up count.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import GlassfracError
from ._center import HALVES
from ._load import read_image, to_gray
from ._pool import one_blas_thread

__all__ = ["Measurement", "analyze"]

# Cracks that must leave a centre the analysis found itself for a star to be reported: one
# crack from a found point is no evidence of an impact (any point on a crack line gets it).
# The calibration's photo-count law is truncated accordingly (glassfrac.calibrate._model).
MIN_FOUND_RADIALS = 2
# A single crack line through the photo (see _one_line_through): its two crossings within
# LINE_OPPOSITE [rad] of opposite, and at least LINE_COHERENT of the crack pixels near the
# centre along it. On three drawn single lines the crossings were within 0.05 rad of
# opposite and 0.95-1.0 of the pixels along the line. (This drops a few more found-centre
# counts of 2 than the calibration's truncation below 2 assumes: only breaks whose two
# radials leave exactly opposite with no crushed glass, which rendered ones do not do.)
LINE_OPPOSITE = 0.1
LINE_COHERENT = 0.9
# How far the best centre must stand out of the coarse voting grid (its score above the grid's
# median, in median absolute deviations: _center.Center.prominence) for a found centre to be
# an impact. The support test alone (the share of crack pixels pointing at it) passed 16 of 36
# crack-free photos (scikit-image's sample scenes, sharp and blurred by 2 px) as stars with
# made-up counts; with this, 2 of 36 (both views of "rocket"). Of 46 views (sharp and blurred
# by 2 px) of 23 sample images, 5 were stars with this alone ("rocket" and
# "shepp_logan_phantom" twice, the sharp "logo") and 2 with the halves below as well (the
# sharp "logo", the blurred "shepp_logan_phantom").
MIN_PROMINENCE = 2.5
# And how many of _center.HALVES random halves of the crack pieces must find the centre again
# (_center.Center.stability): an impact's cracks all point at it, so any half of them does; the
# best point of a scene's edges is a coincidence of a few lines that half of them seldom repeat.
# A found centre stands (_stands) with MIN_STABLE_HALVES and a prominence of at least
# MIN_PROMINENCE_STABLE (the vanishing point of a page of text lines is stable too, but stands
# out of the grid by 1.5 only), or with MIN_PROMINENCE and either MIN_STABLE_HALVES_PROMINENT or
# STABLE_SUPPORT of the crack pixels pointing at it (a star of 3 or 4 clean cracks has halves
# with one crack or none, which find nothing, and nearly all its pixels point at its centre; the
# crack-free crops below reached 0.58 at most). The prominence alone is a poor test: on the dev
# photos (seeds 962000-962179) 41 of 136 crack-free scene crops reached 2.5, and 30 of the 134
# hard photos whose centre was right within 15 px did not. There (simulated on the answers with
# this gate off, the other checks as they were) this took the false stars among 144 crops from
# 0.090 to 0.042, hard photos within max(1, 15 %) from 0.444 to 0.472 and extreme ones from
# 0.072 to 0.100. On fresh seeds (962180-962239, 60 photos per level, and 144 fresh crops) false
# stars went from 0.090 to 0.056, easy ones stayed exact, medium within went from 0.967 to
# 0.983, hard from 0.383 to 0.400, extreme from 0.067 to 0.050 (one photo). Those figures were
# for 5 and 3 of 6 halves; with 24 (see _center.HALVES) the bars are 17 and 13 of 24. (The
# figures that follow came with the count's rule for faint cracks the skeleton misses, see
# _count's note above PATH_CAP, which came in at the same time.) On dev photos (seeds
# 962840-962959, found centre) the hard centres right within 15 px that stand
# went from 78 to 79 of 90 (extreme 25 -> 24 of 33, medium 118 of 119 both) and the counts
# within max(1, 15 %) from 45 to 45 hard, 10 to 11 extreme, 113 to 113 medium of 120; false
# stars on 400 crack-free crops (rng 5000536-5000935) went from 16 to 10, and of the 46
# sample scenes (sharp and blurred by 2 px) "logo" and the blurred "shepp_logan_phantom"
# stood before, the sharp "shepp_logan_phantom" after. On benchmarks/photo_accuracy.py's three
# sets (240 photos a level) within max(1, 15 %) went from 85 to 89 hard, 25 to 28 extreme and
# 227 to 226 medium (a star of 4 cracks found again by 16 of 24 halves), easy ones unchanged,
# and false stars from 15 to 10 of 216. At 16 of 24 (sets A and B) that star stood and one
# more extreme photo was counted within, but one more crack-free photo of the sets, one more
# of the 400 crops and the blurred "camera" were stars.
# Tried and left (session 26, dev seeds 964000-964239, found centre, and 400 crack-free crops,
# rng 5000936-5001335): the centres right within 15 px that these checks turn down (47 hard
# and extreme photos: 8-13 of 24 halves, prominence 1.8-2.5, support 0.2-0.3) look like the
# best centres of the crops (astronaut, camera, coffee: 9-16 halves, 2.0-2.8, 0.2-0.4), and no
# third test told them apart: the ridge summed along the best paths through the counting
# annulus (_count._path_count's excess over its null) at the centre against 8 points 3 or 6 %
# of the diagonal away was 1.07-2.06 times as high (10th-90th percentile, 6 %) on those
# photos, 0.95-2.77 on the crops. Nor does a crushed zone (session 30, dev 964000-964119,
# crops i = 936-1335): the mean ridge within 2.5 % of the diagonal of the centre over that
# of the ring 5-10 % out was 0.54-1.32 (10th-90th percentile) at the 17 hard and extreme
# centres within 10 px that were turned down, 0.72-2.46 at the crops' (1.5 and 4 % alike).
MIN_STABLE_HALVES = 17
MIN_STABLE_HALVES_PROMINENT = 13
MIN_PROMINENCE_STABLE = 1.8
STABLE_SUPPORT = 0.6
# The least share of the crack pieces that must point at (or circle) a found centre.
MIN_SUPPORT = 0.22
# Two impacts in one photo (two stones on a windscreen). The later impact's cracks stop at the
# earlier one's, so its star is the smaller; where the two are alike, random halves of the crack
# pieces find one centre or the other, and the best centre of all fails the halves test (_stands)
# although both stars are plain. A second impact is looked for among the crack pixels that do not
# point at the first (_center.find_center's ``exclude``, SECOND_POINTS line elements); where the
# first failed the halves test, it is found again among those that do not point at the second. Each
# must stand on its own pixels: MIN_SUPPORT, the stricter halves bar MIN_STABLE_HALVES and
# SECOND_PROMINENCE, above a first centre's MIN_PROMINENCE (the best of what is left once the best
# is taken out is always somewhere). The count is of the first; the second is reported
# (``other_impacts_xy``) with a warning. Session 31, dev seeds: of 40 two-impact patterns
# (964439-964478) the second impact was reported on 22 easy and 13 medium photos (on 25 of the
# other 45 its centre was found within 10 px but fell short of a bar: 4-23 halves, prominence
# 2.1-5.2); of 12 more easy photos and 6 medium ones (964427-964438), one of each "pointed at no
# one place" before this and is counted now. On one-impact photos no answer changed (360 dev photos
# of seeds 964000-964119, the 120 easy ones, 400 crack-free crops): there the best centre away from
# the impact reached 13-14 halves with a prominence of 3.5-4.3 (3 medium photos and a crop: ring
# and branch junctions), or 17-22 halves with 2.6-3.0. The search scores SECOND_POINTS line
# elements and skips the halves where the grid alone is under the bar: 21-30 ms on the busy 2 MP
# photos of benchmarks/photo_speed.py (32-52 ms scoring them). Held out:
# benchmarks/photo_two_impacts.py.
SECOND_PROMINENCE = 3.5
SECOND_POINTS = 1200
# More impacts (a pane hit by several stones or shots): once one other impact is found, the next
# is looked for among the crack pixels that point at none found so far, on the same bars, up to
# MAX_OTHER_IMPACTS; the search runs again only where the last one found another, so a photo
# with one impact costs the same. Session 32, dev seeds 964479-964498 (three impacts in random
# time order, easy and medium): other impacts reported 9 -> 11 of 32 easy, 4 -> 5 of 32 medium,
# none at no impact; on the two-impact dev patterns 964439-964478 no answer changed (a third was
# looked for on the 34 easy and medium photos with a second, and never reported). Held out:
# benchmarks/photo_two_impacts.py --impacts 3.
MAX_OTHER_IMPACTS = 3
# Wide cracks: the ridge filters' fine scales (up to 1.8 px) see a crack wider than about
# WIDE_PX working px as two edges, and the count falls apart. Such a photo (a close-up) is
# analysed again at the resolution that makes its cracks WIDE_TARGET px wide, and that answer
# is kept where it is a clean star: found, with no warning, and WIDE_SUPPORT of the crack
# pieces pointing at the centre (found or given). Busy scenes measure wide too (57 of 72
# crack-free scene crops, 25 of 60 hard dev photos), and the support test keeps them
# out. On 24 stars of 12 radials drawn 6-8, 9-12 and 13-16 px wide on plain backgrounds, 5
# were counted within max(1, 15 %) before and 23 after (22 with the centre given); of 72
# crack-free scene crops, 4 were taken for stars before and after (10 taking every second
# answer that was found); on 100 dev photos per level (seeds 962000-962099) no answer changed.
# The first look tells which photos the second can serve (session 30). On 24 wide stars (12
# radials drawn 6-16 px wide, seeds 964403-964426) 0.86-0.97 of the first look's crack pieces
# pointed at its centre (found or turned down; as many at the true centre given), about as
# many as at the second look's (0.85-0.96). Of the 457 photos that took the second look in
# vain (dev 964000-964119: 54 hard, 74 extreme, 3 medium; 326 of 400 crack-free scene crops,
# i = 936-1335), 6 crops reached WIDE_FIRST_SUPPORT: three whose crack map is one line
# (support 1.0, turned down as a single crack) and three at 0.62-0.66; the dev photos were at
# 0.51 at most (also with the true centre given). Below it the second look is skipped: there
# it had kept nothing, and taken 15-24 % of those photos' time. The answers of 1180 analyses
# are the same (dev photos of every level, the crops and wide stars above, 9 renders at 2 and
# 12 MP; the hard, extreme and wide ones also with the true centre given).
WIDE_PX = 5.0
WIDE_TARGET = 3.0
WIDE_SUPPORT = 0.75
WIDE_FIRST_SUPPORT = 0.6
MIN_WIDE_SIDE = 160
# Faint cracks on a quiet background: the crack map's threshold floor (HIGH_FLOOR, a Weber
# contrast of 4 %) is there for JPEG blocks and the soft edges of clean scenes, and the
# relative bars of the count follow the strongest lines (text, boxes). Cracks of 1.5-2 %
# against a smooth sky or wall then never reach the map, though a person counts them at once.
# So where no star was found and the photo is quiet (the ridge of 90 % of its pixels under
# FAINT_QUIET times FAINT_FLOOR), it is analysed again with the floor at FAINT_FLOOR, and that
# answer is kept, with a warning, if it finds a star (every check of a found centre passed)
# and at least FAINT_SUPPORT of the crack pieces point at its centre (a box corner under a
# watermark passed the usual 0.22 as a star of 3; rings are left out, or the rim of a blurred
# cup supports its centre). On 150 dev photos per level (seeds 962000-962149, found centre)
# this took hard photos within max(1, 15 %) from 0.313 to 0.353 (7 answers kept, 6 of them
# within), medium from 0.933 to 0.940 and extreme from 0.087 to 0.093, easy unchanged; none
# of 144 crack-free scene crops became a star (at FAINT_QUIET 0.2: one did, and 3 of 5
# extreme answers kept were off). On the held-out sets of benchmarks/photo_accuracy.py (960
# star photos) it gained 5 counts within max(1, 15 %), lost none, and made no false star.
# Lowering HIGH_FLOOR itself to 0.02 instead cost easy photos exact counts (0.967 -> 0.933)
# and medium ones 0.933 -> 0.900 within max(1, 15 %): cracks far above the floor gain
# nothing from it, and clutter enters. The second look thresholds the first one's filter
# responses again: a quiet 2 MP photo with no star takes 0.75 s instead of 0.48 s (median of
# 5, this 2-core machine; 0.89 s computing them anew); found stars never take it.
FAINT_FLOOR = 0.02
FAINT_QUIET = 0.15
FAINT_SUPPORT = 0.3
# A photo whose short side is under MIN_PHOTO_SIDE px is a thumbnail: a rendered easy star of
# 10 radials was counted right from 150 px, lost at 90 px and gave an empty crack map at 30-60
# px, where "crack-free or blurred" would mislead. The analysis is meant for 300 px and up.
MIN_PHOTO_SIDE = 64


@dataclasses.dataclass
class Measurement:
    """What :func:`analyze` measured; lengths in photo pixels (x right, y down).

    ``crossings`` is the crossing profile n(r) as ``[radius_px, count]`` pairs;
    ``n_radial_interval`` the range of radial counts the photo supports (from stricter and
    looser track lengths, and the counts that hold for a while across the counting annulus);
    ``crack_width_px`` the median width of the cracks (full width at half depth of their
    profile across); ``count_radius_px`` the radius of the circle the radial count was read
    on (in an annulus just outside the crushed zone, where the count holds over the widest
    range of radii). ``ring_radii_px`` are the rings' radii, or in an oblique view, where the
    rings are ellipses (see _count.SQUASH_GAIN), their long semi-axes: ``ring_axis_ratio`` is
    then their short axis over their long one (1: circles) and ``ring_axis_deg`` the short
    axis's direction (degrees from x right towards y down); both are None without rings.
    Tempered-glass results (``fragments``, ``dicing``) are present when asked for;
    ``pane_given`` says whether the pane's box they were measured in was given. ``debug``
    holds the working-resolution maps for the overlay and is not part of :meth:`to_dict`.
    With ``found`` False, ``reason`` says why, and every figure that belongs to a star is None
    or empty: ``center_xy``, ``center_support``, ``n_radial``, ``n_radial_interval``, the
    rings, ``crossings``, ``crushed_zone_radius_px`` and ``count_radius_px`` (a count around a
    point that is no impact would be a made-up one). Where the analysis got as far as a centre
    (found or given) and turned it down, ``tried`` says where: its ``center_xy``,
    ``center_support``, ``crushed_zone_radius_px`` and ``count_radius_px`` (the overlay's
    magenta cross); otherwise ``tried`` is None. ``other_impacts_xy`` lists the centres of
    other impact stars in the photo (see SECOND_PROMINENCE), whose cracks the count is not
    of; it is empty with the centre given.
    """

    file: str | None
    found: bool
    reason: str | None = None
    center_xy: tuple[float, float] | None = None
    center_given: bool = False
    center_support: float | None = None
    pane_given: bool = False
    n_radial: int | None = None
    n_radial_interval: tuple[int, int] | None = None
    n_rings: int | None = None
    ring_radii_px: list[float] = dataclasses.field(default_factory=list)
    ring_axis_ratio: float | None = None
    ring_axis_deg: float | None = None
    crossings: list[tuple[float, int]] = dataclasses.field(default_factory=list)
    crushed_zone_radius_px: float | None = None
    count_radius_px: float | None = None
    crack_width_px: float | None = None
    warnings: list[str] = dataclasses.field(default_factory=list)
    image_size: tuple[int, int] | None = None
    working_scale: float | None = None
    pixel_scale: float | None = None
    fragments: dict[str, Any] | None = None
    dicing: dict[str, Any] | None = None
    seconds: float | None = None
    tried: dict[str, Any] | None = None
    other_impacts_xy: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    debug: Any = dataclasses.field(default=None, repr=False, compare=False)
    # The working-resolution crack map while analyze decides on a second resolution.
    _crack_map: Any = dataclasses.field(default=None, repr=False, compare=False)
    _fragments_wanted: bool = dataclasses.field(default=False, repr=False, compare=False)
    _pane: Any = dataclasses.field(default=None, repr=False, compare=False)  # given [photo px]

    def to_dict(self) -> dict[str, Any]:
        """The JSON record of ``glassfrac analyze --json``."""
        out: dict[str, Any] = {
            "file": self.file,
            "found": bool(self.found),
            "reason": self.reason,
            "center_xy": None if self.center_xy is None else [round(float(v), 2) for v in self.center_xy],
            "center_given": self.center_given,
            "center_support": None if self.center_support is None else round(self.center_support, 3),
            "pane_given": self.pane_given,
            "n_radial": self.n_radial,
            "n_radial_interval": None if self.n_radial_interval is None else list(self.n_radial_interval),
            "n_rings": self.n_rings,
            "ring_radii_px": [round(float(r), 1) for r in self.ring_radii_px],
            "ring_axis_ratio": self.ring_axis_ratio,
            "ring_axis_deg": None if self.ring_axis_deg is None else round(self.ring_axis_deg, 1),
            "crossings": [[round(float(r), 1), int(n)] for r, n in self.crossings],
            "crushed_zone_radius_px": None if self.crushed_zone_radius_px is None else round(self.crushed_zone_radius_px, 1),
            "count_radius_px": None if self.count_radius_px is None else round(self.count_radius_px, 1),
            "crack_width_px": None if self.crack_width_px is None else round(self.crack_width_px, 2),
            "warnings": list(self.warnings),
            "image_size": None if self.image_size is None else list(self.image_size),
            "working_scale": self.working_scale,
            "px_per_mm": None if self.pixel_scale is None else self.pixel_scale / 1000.0,
        }
        if self.fragments is not None:
            out["fragments"] = self.fragments
        if self.dicing is not None:
            out["dicing"] = self.dicing
        t = self.tried
        out["tried"] = None if t is None else {
            "center_xy": [round(float(v), 2) for v in t["center_xy"]],
            "center_support": None if t["center_support"] is None else round(t["center_support"], 3),
            "crushed_zone_radius_px": None if t["crushed_zone_radius_px"] is None else round(t["crushed_zone_radius_px"], 1),
            "count_radius_px": None if t["count_radius_px"] is None else round(t["count_radius_px"], 1),
        }
        out["other_impacts_xy"] = [[round(float(v), 2) for v in xy] for xy in self.other_impacts_xy]
        out["seconds"] = None if self.seconds is None else round(self.seconds, 3)
        return out


def analyze(
    image: np.ndarray | str | Path,
    *,
    center: tuple[float, float] | None = None,
    pixel_scale: float | None = None,
    tempered: bool | None = None,
    pane: tuple[float, float, float, float] | None = None,
    max_side: int | None = None,
    file: str | None = None,
    keep_debug: bool = False,
) -> Measurement:
    """Measure the crack star in ``image`` (an array or an image file path).

    ``center``: the impact (x, y) [photo px, x right, y down], found automatically when None.
    ``pixel_scale``: photo pixels per metre [px/m]; with it, tempered-glass dicing counts in
    50 mm x 50 mm squares are reported. ``tempered``: also report fragment statistics (default:
    when ``pixel_scale`` is given). ``max_side``: longest side of the working image [px]
    (default 1024; a smaller photo is enlarged to it, or to MIN_SIDE in
    glassfrac.photo._cracks where that is lower; without it, a photo whose cracks are
    wide at that resolution is analysed again at a lower one, see WIDE_PX). A quiet photo in
    which no star was found is analysed again with a lower crack threshold (see FAINT_FLOOR;
    with ``center`` given, see _given_faint_star). ``keep_debug`` keeps the working maps for
    :func:`write_overlay`.
    """
    t0 = time.perf_counter()
    notes = []
    if isinstance(image, (str, Path)):
        file = str(image) if file is None else file
        image, notes = read_image(image)
    kw = dict(center=center, pixel_scale=pixel_scale, tempered=tempered, pane=pane, file=file,
              keep_debug=keep_debug)
    # BLAS on one thread: the analysis runs its independent pieces in threads of its own
    # (glassfrac.photo._pool), and its few small matrix products (the centre's votes, a
    # density estimate) gain nothing from more; left to start threads of their own, those
    # spin on the cores the pieces need (a 2 MP photo took a fifth more CPU time on two
    # cores, and 5-10 % longer).
    with one_blas_thread():
        m = _looks(image, max_side, center, kw)
    m.warnings.extend(notes)
    m._crack_map = None
    if keep_debug and m.debug and m.debug.get("crack_map") is not None:
        m.debug["crack_map"].responses = None  # tens of MB the overlay does not need
    return _done(m, t0)


def _looks(image: np.ndarray, max_side: int | None, center, kw: dict) -> Measurement:
    """The looks :func:`analyze` takes at ``image``: the first, and again at a lower working
    resolution (wide cracks) or a lower crack threshold (a quiet photo) where that one asks
    for it; ``kw`` holds the rest of _analyze's arguments."""
    m = _analyze(image, max_side=max_side, **kw)
    width = (m.crack_width_px or 0.0) * (m.working_scale or 0.0)  # [working px]
    if (max_side is None and m.fragments is None and width > WIDE_PX
            and _first_support(m, center) >= WIDE_FIRST_SUPPORT):
        side = int(max(m.image_size) * m.working_scale * WIDE_TARGET / width)
        if side >= MIN_WIDE_SIDE:
            again = _analyze(image, max_side=side, **kw)
            if again.found and not again.warnings and _support(again, center) >= WIDE_SUPPORT:
                m = again
    if not m.found and _quiet(m):
        # The filter responses of the first look are reused (the crack map's costly part).
        again = _analyze(image, max_side=max_side, floor=FAINT_FLOOR,
                         responses=m._crack_map.responses, **kw)
        if again.found and _radial_support(again) >= FAINT_SUPPORT and (
                center is None or _given_faint_star(again)):
            again.warnings.append(
                f"faint cracks on a quiet background: counted with the crack threshold lowered "
                f"to a contrast of {100 * FAINT_FLOOR:g}% (no star was found at the usual "
                "one); check the overlay"
            )
            m = again
    return m


def _stands(c) -> bool:
    """Whether a found centre ``c`` (_center.Center) is an impact's: found again by nearly
    all random halves of the crack pieces, or standing out of the voting grid and found again
    by half of them or pointed at by most crack pixels (see MIN_STABLE_HALVES)."""
    k = round(c.stability * HALVES)
    if k >= MIN_STABLE_HALVES and c.prominence >= MIN_PROMINENCE_STABLE:
        return True
    return c.prominence >= MIN_PROMINENCE and (k >= MIN_STABLE_HALVES_PROMINENT
                                               or c.support >= STABLE_SUPPORT)


def _other_impacts(cm, c):
    """``(others, first)``: the centres of other impacts in the crack map ``cm`` besides the
    best one ``c`` (_center.Center; at most MAX_OTHER_IMPACTS, each looked for among the
    crack pixels that point at none found so far), and the first impact's centre (``c``
    itself, or found again without the others' crack pieces where ``c`` failed the halves
    test because the pieces point at several; see SECOND_PROMINENCE)."""
    from ._center import EXCLUDE_NEAR, find_center, support_at

    if not (_stands(c) or c.prominence >= MIN_PROMINENCE):
        return [], c
    apart = EXCLUDE_NEAR * math.hypot(*cm.shape)
    h, w = cm.shape

    def alone(k, found) -> bool:
        return (k is not None and k.support >= MIN_SUPPORT and k.prominence >= SECOND_PROMINENCE
                and round(k.stability * HALVES) >= MIN_STABLE_HALVES
                and 0 <= k.xy[0] < w and 0 <= k.xy[1] < h
                and all(math.dist(k.xy, o.xy) >= apart for o in found))

    others = []
    while len(others) < MAX_OTHER_IMPACTS:
        k = find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton,
                        exclude=[c.xy] + [o.xy for o in others], max_points=SECOND_POINTS,
                        min_prominence=SECOND_PROMINENCE)
        if not alone(k, [c, *others]):
            break
        others.append(k)
    if not others:
        return [], c
    theirs = [o.xy for o in others]
    if _stands(c):
        # Its support among the pieces that point at none of the others.
        support = support_at(cm.skeleton, cm.ux, cm.uy, c.xy, exclude=theirs)
        return others, dataclasses.replace(c, support=support)
    first = find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton, exclude=theirs,
                        min_prominence=SECOND_PROMINENCE)
    if not alone(first, others):
        return [], c
    return others, first


def _given_faint_star(m: Measurement) -> bool:
    """Whether the second look at a quiet photo (see FAINT_FLOOR) with its centre given found
    a star worth reporting: with a given centre the checks that a star is there are skipped
    (one crack is a count), so at the lower floor, where clutter enters, it must count at
    least MIN_FOUND_RADIALS cracks, in an interval no wider than the one that warns that the
    count varies. Giving the impact must not lose what finding it counts (a quiet photo's
    faint cracks, rendered at 7-9 % of the light, were "no cracks found" with the centre
    given and counted right without it), but a look that sees 1 of 12 such cracks at 5-7 %
    is no answer."""
    lo, hi = m.n_radial_interval
    return m.n_radial >= MIN_FOUND_RADIALS and hi - lo <= max(2, 0.3 * m.n_radial)


def _quiet(m: Measurement) -> bool:
    """Whether the photo's crack map (ridge strength) is quiet: its 90th percentile under
    FAINT_QUIET times FAINT_FLOOR (see FAINT_FLOOR)."""
    cm = m._crack_map
    if cm is None:
        return False
    return float(np.percentile(cm.ridge[::2, ::2], 90)) <= FAINT_QUIET * FAINT_FLOOR


def _radial_support(m: Measurement, xy=None) -> float:
    """The share of the crack pieces of ``m``'s crack map that point at its centre, or at
    ``xy`` [photo px] (rings, which may also support a found centre, left out)."""
    from ._center import support_at

    s = m.working_scale
    x, y = m.center_xy if xy is None else xy
    return support_at(m._crack_map.skeleton, m._crack_map.ux, m._crack_map.uy, (x * s, y * s))


def _first_support(m: Measurement, center) -> float:
    """What :func:`_support` measures, for a first look that may have been turned down: at
    its centre, found or ``center`` given, or the one it tried (1 where it has none, which
    turns down no second look; see WIDE_FIRST_SUPPORT)."""
    if center is not None:
        return 1.0 if m._crack_map is None else _radial_support(m, center)
    support = m.center_support if m.tried is None else m.tried["center_support"]
    return 1.0 if support is None else support


def _support(m: Measurement, center) -> float:
    """The share of the crack pieces pointing at the centre: the found centre's support, or
    for a given centre, measured on the crack map."""
    if center is None:
        return m.center_support or 0.0
    return _radial_support(m)


def _and(words: list[str]) -> str:
    """``["left", "top", "right"]`` as "left, top and right"."""
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " and " + words[-1]


def _checked_pane(pane, w: int, h: int) -> tuple[float, float, float, float]:
    """``pane`` (x0, y0, x1, y1) [photo px] as four floats, or a GlassfracError that says
    what is wrong with it in a ``w`` x ``h`` px photo."""
    try:
        x0, y0, x1, y1 = (float(v) for v in pane)
    except (TypeError, ValueError):
        raise GlassfracError(
            f"pane must be four numbers x0, y0, x1, y1 [px] (its top-left and bottom-right "
            f"corners), got {pane!r}") from None
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise GlassfracError(f"pane ({x0:g}, {y0:g}, {x1:g}, {y1:g}) must be finite numbers of px")
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise GlassfracError(
            f"pane ({x0:g}, {y0:g}, {x1:g}, {y1:g}) px is not a box inside the {w} x {h} px "
            f"photo: give x0,y0,x1,y1 in pixels from the top-left corner, with x0 < x1 <= {w} "
            f"and y0 < y1 <= {h}")
    return x0, y0, x1, y1


def _analyze(image, *, center, pixel_scale, tempered, pane, max_side, file, keep_debug,
             floor: float | None = None, responses=None) -> Measurement:
    """:func:`analyze` at one working resolution (``max_side``, default MAX_SIDE)."""
    from ._cracks import HIGH_FLOOR, MAX_SIDE, crack_map, weber, working_gray
    from ._center import find_center
    from ._count import count_cracks

    t0 = time.perf_counter()
    gray = to_gray(image)
    if pixel_scale is not None and not (math.isfinite(pixel_scale) and pixel_scale > 0):
        raise GlassfracError(f"pixel_scale must be a finite number > 0 px/m, got {pixel_scale!r}")
    h0, w0 = gray.shape
    if center is not None:
        cx, cy = (float(v) for v in center)
        if not (0 <= cx < w0 and 0 <= cy < h0):
            raise GlassfracError(
                f"center ({cx:g}, {cy:g}) px is outside the {w0} x {h0} px photo; give x,y in "
                f"pixels from the top-left corner"
            )
    if pane is not None:
        pane = _checked_pane(pane, w0, h0)
    m = Measurement(file=file, found=False, image_size=(h0, w0), pixel_scale=pixel_scale,
                    center_given=center is not None, pane_given=pane is not None, _pane=pane)
    if min(h0, w0) < MIN_PHOTO_SIDE:
        m.reason = (
            f"the photo is only {w0} x {h0} px: too small to see cracks in (its short side must "
            f"be at least {MIN_PHOTO_SIDE} px; the analysis is made for photos of 300 px and more)"
        )
        return _done(m, t0)
    work, scale = working_gray(gray, max_side=max_side or MAX_SIDE)
    m.working_scale = round(scale, 6)
    if float(gray.max() - gray.min()) < 2.0 / 255.0:
        m.reason = "the photo is uniform (no contrast at all): nothing to measure"
        return _done(m, t0)
    cm = crack_map(work, scale=scale, floor=HIGH_FLOOR if floor is None else floor,
                   responses=responses)
    m._crack_map = cm
    if keep_debug:
        m.debug = {"crack_map": cm}
    fraction = float(cm.skeleton.mean())
    if fraction < 2e-4:
        m.reason = "no cracks found: the crack map is empty (a crack-free or blurred photo?)"
        return _done(m, t0)
    # Fragments are measured when the analysis is done (see _done), once the impact is known:
    # EN 12150-1 keeps its 100 mm round it out of the dicing count.
    m._fragments_wanted = bool(tempered or (tempered is None and (pixel_scale is not None
                                                                  or pane is not None)))
    others = []  # other impacts' centres (see SECOND_PROMINENCE)
    if center is None:
        c = find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton)
        if c is None:
            m.reason = "no straight crack pieces to locate an impact: not a star crack pattern"
            return _done(m, t0)
        others, c = _other_impacts(cm, c)
        m.center_support = c.support
        wc = c.xy
        if not (0 <= wc[0] < cm.shape[1] and 0 <= wc[1] < cm.shape[0]):
            m.reason = (
                "the crack lines meet outside the photo: the impact is not in the picture "
                "(give --center if it is)"
            )
            return _done(m, t0)
    else:
        wc = (cx * scale, cy * scale)
    m.center_xy = (wc[0] / scale, wc[1] / scale)
    # In a one-polarity map the photo's contrast, signed so that its cracks are maxima, parts
    # a thin crack from a wide one beside it that the ridge merges (see _count.SPLIT_PX).
    contrast = None
    if cm.polarity_mode in ("light", "dark") and cm.responses is not None:
        contrast = weber(cm.gray) * np.float32(1 if cm.polarity_mode == "light" else -1)
    counts = count_cracks(cm.skeleton, cm.ux, cm.uy, wc,
                          ridge=cm.ridge_fine, ridge_floor=cm.threshold[1],
                          lobes=cm.polarity_mode == "both", contrast=contrast,
                          noise=cm.responses.noise if contrast is not None else 0.0)
    if keep_debug:
        m.debug["counts"] = counts
        m.debug["center"] = wc
    # The count's own warnings go with the count: a photo turned down below has none.
    count_warnings = counts.warnings
    m.crushed_zone_radius_px = counts.crushed_radius / scale
    m.crossings = [(r / scale, n) for r, n in counts.profile]
    m.count_radius_px = float(counts.count_radius) / scale
    m.crack_width_px = _crack_width(cm) / scale
    if center is None and counts.ring_radii:
        # Rings found around it: the crack pixels that circle the centre support it too (a
        # break with few radials and many rings, as in PMMA). Without rings, a round object
        # of the scene would.
        m.center_support = max(m.center_support, c.ring_support)
    if center is None and m.center_support is not None and m.center_support < MIN_SUPPORT:
        m.reason = (
            f"the crack pieces do not converge on one point (only {100 * m.center_support:.0f}% "
            "point at or circle the best centre): no star pattern found; give --center to count "
            "anyway"
        )
        return _done(m, t0)
    if center is None and not _stands(c):
        m.reason = (
            f"the crack pieces point at no one place: {round(c.stability * HALVES)} of {HALVES} "
            "random halves of them find the best centre again (an impact's cracks all point at "
            f"it, so any half of them finds it), and it stands out of the voting grid by "
            f"{c.prominence:.1f} spreads: no star pattern found; give --center to count anyway"
        )
        return _done(m, t0)
    if counts.valid_fraction < 0.6:
        m.reason = (
            f"{100 * (1 - counts.valid_fraction):.0f}% of the counting circles fall outside the "
            "photo: the impact is too close to the edge to count the radials"
        )
        return _done(m, t0)
    # One crack from a given centre is a count (a slow hit on a tough pane can leave a
    # single radial).
    if counts.n_radial < (1 if center is not None else MIN_FOUND_RADIALS):
        m.reason = (
            "no cracks leave the given centre: check --center (x right, y down, photo px)"
            if center is not None else
            f"only {counts.n_radial} crack(s) leave the centre: not a star pattern "
            "(give --center if the impact is known)"
        )
        return _done(m, t0)
    if center is None and _one_line_through(counts, cm, wc):
        m.reason = (
            "one crack line runs straight through the best centre (two crossings on opposite "
            "sides, no crushed glass between them): a single crack, not an impact star; give "
            "--center to count it anyway"
        )
        return _done(m, t0)
    widest = _widest_visible_gap(counts, wc, cm.shape)
    # Cracks leave an impact all round. A weakly supported centre (few crack pieces point at
    # it) must have them on every side; a well supported one may lack a wide sector.
    limit = 1.25 * math.pi if (m.center_support or 0.0) >= 0.5 else math.pi
    if center is None and widest > limit:
        # An impact sends cracks all round; lines that meet from one side only are scene
        # edges (or the impact is off the photo, which the visible fraction says).
        m.reason = (
            f"the cracks meeting at the best centre all leave it on one side (a gap of "
            f"{math.degrees(widest):.0f} deg): not a star pattern; give --center to count anyway"
        )
        return _done(m, t0)
    m.found = True
    m.other_impacts_xy = [(o.xy[0] / scale, o.xy[1] / scale) for o in others]
    for ox, oy in m.other_impacts_xy:
        m.warnings.append(
            f"another impact at ({ox:.0f}, {oy:.0f}) px: its cracks point at it, not at this "
            f"centre; the count is of this one (give --center {ox:.0f},{oy:.0f} to count that "
            "one)"
        )
    m.warnings += count_warnings
    m.n_radial = counts.n_radial
    m.n_radial_interval = counts.interval
    m.ring_radii_px = [r / scale for r in counts.ring_radii]
    m.n_rings = len(m.ring_radii_px)
    if m.n_rings:
        # The rings' shape (see _count.SQUASH_GAIN); a working resolution scales both axes.
        m.ring_axis_ratio = float(counts.squash[0])
        m.ring_axis_deg = math.degrees(counts.squash[1])
    spread = counts.interval[1] - counts.interval[0]
    if spread > max(2, 0.3 * counts.n_radial):
        m.warnings.append(
            f"the radial count varies from {counts.interval[0]} to {counts.interval[1]} over the "
            "counting circles: check the overlay"
        )
    if m.center_support is not None and m.center_support < 0.45:
        m.warnings.append(
            f"only {100 * m.center_support:.0f}% of the straight crack pieces point at (or "
            "circle) the centre: check it on the overlay, or give --center"
        )
    return _done(m, t0)


def _crack_width(cm, samples: int = 400) -> float:
    """Median crack width [working px]: the full width at half depth of the crack's profile
    across it in the photo, at up to ``samples`` skeleton pixels (fixed seed), what decides
    how close two cracks can come and still be told apart. (The crack mask is wider than the
    ink, by the hysteresis threshold and the closing: on the easy dev photos its width was
    about twice the drawn width, the half-depth width about 0.85 of it.)"""
    import cv2

    ys, xs = np.nonzero(cm.skeleton)
    if len(xs) == 0:
        return 1.0
    pick = np.random.default_rng(0).choice(len(xs), size=min(samples, len(xs)), replace=False)
    ys, xs = ys[pick], xs[pick]
    nx, ny = -cm.uy[ys, xs], cm.ux[ys, xs]  # across the crack
    t = np.arange(-8.0, 8.01, 0.5, dtype=np.float32)
    px = (xs[:, None] + t[None] * nx[:, None]).astype(np.float32)
    py = (ys[:, None] + t[None] * ny[:, None]).astype(np.float32)
    prof = cv2.remap(cm.gray, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    mid = len(t) // 2
    # The glass beside the crack: the outer 2 px on each side.
    base = np.median(np.concatenate([prof[:, :4], prof[:, -4:]], axis=1), axis=1)
    sign = cm.polarity[ys, xs].astype(np.float32)
    sign = np.where(sign == 0, np.sign(prof[:, mid] - base), sign)
    depth = (prof - base[:, None]) * sign[:, None]  # positive inside the crack
    top = mid - 2 + np.argmax(depth[:, mid - 2:mid + 3], axis=1)  # the skeleton is +-1 px off
    peak = depth[np.arange(len(depth)), top]
    widths = []
    for i in np.nonzero(peak > 0.02)[0]:
        row, half = depth[i], 0.5 * peak[i]
        lo = hi = int(top[i])
        while lo > 0 and row[lo - 1] >= half:
            lo -= 1
        while hi < len(row) - 1 and row[hi + 1] >= half:
            hi += 1
        if lo == 0 or hi == len(row) - 1:  # no edge within 8 px: not a line
            continue
        # Half-depth crossings interpolated between the samples (0.5 px apart).
        f_lo = (row[lo] - half) / max(row[lo] - row[lo - 1], 1e-9)
        f_hi = (row[hi] - half) / max(row[hi] - row[hi + 1], 1e-9)
        widths.append(0.5 * (hi - lo + f_lo + f_hi))
    return float(max(1.0, np.median(widths))) if widths else 1.0


def _one_line_through(counts, cm, center) -> bool:
    """Whether the two counted crossings are one straight crack through ``center``: on
    opposite sides (within LINE_OPPOSITE) with the crack pixels near the centre running along
    that line (at least LINE_COHERENT of them within 25 deg of it). Every point of a single
    crack is collinear with it, so the centre finder lands on it; an impact with two radials
    has crushed glass at the centre (crack pixels in all directions), and its two radials
    rarely leave exactly opposite (of 18 rendered two-radial breaks, six seeds at three
    levels, 7 were counted as 2: the closest came within 7 deg of opposite, with 0.73 of the
    pixels along the line)."""
    pts = counts.crossing_points[0] if counts.crossing_points else np.zeros((0, 2))
    if counts.n_radial != 2 or len(pts) != 2:
        return False
    a = np.arctan2(pts[:, 1] - center[1], pts[:, 0] - center[0])
    if abs((a[1] - a[0]) % (2 * math.pi) - math.pi) > LINE_OPPOSITE:
        return False
    h, w = cm.shape
    r = max(6.0, 0.02 * min(h, w))
    y0, y1 = max(0, int(center[1] - r)), min(h, int(center[1] + r) + 1)
    x0, x1 = max(0, int(center[0] - r)), min(w, int(center[0] + r) + 1)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    near = cm.skeleton[y0:y1, x0:x1] & (np.hypot(xx - center[0], yy - center[1]) <= r)
    if not near.any():
        return False
    ux, uy = cm.ux[y0:y1, x0:x1][near], cm.uy[y0:y1, x0:x1][near]
    along = np.abs(ux * math.cos(a[0]) + uy * math.sin(a[0]))
    return float(np.mean(along > math.cos(math.radians(25)))) >= LINE_COHERENT


def _widest_visible_gap(counts, center, shape) -> float:
    """The widest turn [rad] between neighbouring counted crossings, counting only the part
    of it where the counting circle is inside the photo (a circle cut by the frame leaves no
    crossings there, and that says nothing about the star)."""
    pts = counts.crossing_points[0] if counts.crossing_points else np.zeros((0, 2))
    if not len(pts):
        return 2 * math.pi
    ang = np.sort(np.mod(np.arctan2(pts[:, 1] - center[1], pts[:, 0] - center[0]), 2 * math.pi))
    r = float(counts.count_radius)
    t = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    x = center[0] + r * np.cos(t)
    y = center[1] + r * np.sin(t)
    seen = (x >= 0) & (y >= 0) & (x < shape[1]) & (y < shape[0])
    # which gap (between crossings i-1 and i) each sample angle falls in
    gap_of = np.searchsorted(ang, t) % len(ang)
    visible = np.bincount(gap_of[seen], minlength=len(ang)) * (2 * math.pi / len(t))
    return float(visible.max())


def _done(m: Measurement, t0: float) -> Measurement:
    if m._fragments_wanted and m._crack_map is not None:
        from ._tempered import fragment_stats

        m._fragments_wanted = False
        # The impact: the one found, or the one given; a centre turned down is no impact.
        impact = m.center_xy if (m.found or m.center_given) else None
        keep = None
        if m.debug is not None:
            keep = m.debug["fragments"] = {}
        m.fragments, m.dicing = fragment_stats(m._crack_map, pixel_scale=m.pixel_scale,
                                               center=impact, keep=keep, pane=m._pane)
        sides = m.fragments.get("pane_at_border")
        if sides:
            m.warnings.append(
                f"the fragments run to the photo's {_and(sides)} edge{'s' * (len(sides) > 1)}: "
                "either the pane runs past the photo there, or a textured background (a "
                "mottled table, paper) was cut into regions like the glass and taken for it; "
                "check the gray outline of the pane on the overlay, and give --pane "
                "X0,Y0,X1,Y1 (or crop the photo to the pane) if it takes in the background")
        if m.dicing is not None and m.dicing.get("count") is not None and impact is None:
            m.warnings.append(
                "the impact was not located, so the dicing count's square may lie within "
                "100 mm of it (EN 12150-1 keeps that zone out): give --center X,Y"
            )
    if not m.found:
        if m.center_xy is not None:
            # A centre turned down: what was measured around it goes under ``tried``, so that
            # no reader takes it for a star's.
            m.tried = {"center_xy": m.center_xy, "center_support": m.center_support,
                       "crushed_zone_radius_px": m.crushed_zone_radius_px,
                       "count_radius_px": m.count_radius_px}
        m.center_xy = m.center_support = None
        m.crushed_zone_radius_px = m.count_radius_px = None
        m.crossings = []
        m.other_impacts_xy = []
    m.seconds = time.perf_counter() - t0
    return m
