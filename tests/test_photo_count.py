"""Pieces of the radial count: the slanted radial opening, tracks joined across a gap, the
single-polarity crack map, the fine-scale ridge, a thin crack beside a wide one, the crushed
zone's edge, the count's interval, the rings (on ellipses in an oblique view) and the count
along the cracks' paths."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from glassfrac.photo._center import N_SECTORS, _sectors
from glassfrac.photo._count import _lined_up, _median, _radial_opening, _rings, _squash, _tracks
from glassfrac.photo._cracks import crack_map


def test_direction_sectors_are_the_arctan2_bins():
    """The centre's vote sectors, read off cosines, are the bins of atan2 in float32, on the
    axes too (a grid point and a pixel often share a row or a column) and all round."""
    rng = np.random.default_rng(3)
    ints = rng.integers(-1300, 1301, (3, 200_000)).astype(np.float32)
    ints[1, ::3] = 0  # on the x axis
    ints[2, ::3] = 0  # on the y axis
    axes = np.array([[5, -5, 0, 0, 7, -7], [0, 0, 5, -5, 7, -7]], np.float32)
    vx = np.concatenate([ints[0], ints[0], ints[2], axes[0]])
    vy = np.concatenate([ints[1], ints[1][::-1], ints[0], axes[1]])
    keep = (vx != 0) | (vy != 0)
    vx, vy = vx[keep], vy[keep]
    want = np.minimum((np.arctan2(vy, vx) + np.float32(np.pi))
                      * np.float32(N_SECTORS / (2 * np.pi)), N_SECTORS - 1).astype(np.int8)
    got = _sectors(vx, vy, np.sqrt(vx * vx + vy * vy))
    assert np.array_equal(got, want)
    assert set(np.unique(got)) == set(range(N_SECTORS))  # every sector, -x in the last
    assert (got[(vx < 0) & (vy == 0)] == N_SECTORS - 1).all()
    # Off the integer grid the two differ only at the sector edges, where float32 atan2 and
    # the cosine round differently (a few in 100 000).
    fx, fy = (rng.random((2, 200_000)) * 2600 - 1300).astype(np.float32)
    want = np.minimum((np.arctan2(fy, fx) + np.float32(np.pi))
                      * np.float32(N_SECTORS / (2 * np.pi)), N_SECTORS - 1).astype(np.int8)
    assert (_sectors(fx, fy, np.sqrt(fx * fx + fy * fy)) != want).mean() < 3e-4


@pytest.mark.parametrize("n", [1, 2, 5, 6])
def test_median_is_numpys(n):
    v = np.random.default_rng(n).random(n)
    assert _median(v) == float(np.median(v))


def test_radial_opening_keeps_slanted_cracks_and_drops_rings():
    pol = np.zeros((200, 60), np.float32)
    cols = np.arange(60)
    for d in (-1, 0, 1):  # a thin crack (3 rows) at an angle to the radius
        pol[(20 + 0.3 * cols).astype(int) + d, cols] = 1.0
    pol[100, :] = 1.0  # a crack along the radius
    pol[140:180, 30] = 1.0  # a ring: along the angle, one radius wide
    out = _radial_opening(pol)
    assert out[(20 + 0.3 * cols[5:-5]).astype(int), cols[5:-5]].min() == 1.0
    assert out[100, 5:-5].min() == 1.0
    assert out[140:180, 30].max() == 0.0


def test_a_track_broken_by_a_ring_counts_once():
    band = np.zeros((300, 40), np.uint8)
    band[50, :12] = 1  # the radial, hidden where a ring crosses it (columns 12 to 21)
    band[51, 22:] = 1
    band[200, :] = 1  # another crack
    assert _tracks(band, 0.5)[0] == 1  # the broken one is too short in each piece
    assert _tracks(band, 0.5, link_gap=0.4, link_rows=4)[0] == 2
    # pieces that do not line up stay apart (and are too short on their own)
    band2 = band.copy()
    band2[51, 22:] = 0
    band2[90, 22:] = 1
    assert _tracks(band2, 0.5, link_gap=0.4, link_rows=4)[0] == 1



def test_pieces_line_up_as_a_loop_over_every_pair_finds_them():
    # 700 short pieces (more than one block of 512) at random places of a band 360 rows
    # around (the seam included) and 60 columns across; pairs found as the spec reads, one
    # pair at a time.
    rng = np.random.default_rng(5)
    n_theta, width, n = 360, 60, 701
    ids, rows, cols = [], [], []
    for c in range(1, n):
        c0 = int(rng.integers(0, width - 3))
        k = np.arange(c0, min(width, c0 + int(rng.integers(1, 12))))
        r = (rng.integers(0, n_theta) + np.cumsum(rng.integers(-1, 2, len(k)))) % n_theta
        ids.append(np.full(len(k), c)), rows.append(r), cols.append(k)
    ids, rows, cols = (np.concatenate(v) for v in (ids, rows, cols))
    cmin = np.full(n, width, np.int64)
    cmax = np.full(n, -1, np.int64)
    np.minimum.at(cmin, ids, cols)
    np.maximum.at(cmax, ids, cols)
    ends = {c: (np.mean(rows[(ids == c) & (cols == cmin[c])]),
                np.mean(rows[(ids == c) & (cols == cmax[c])])) for c in range(1, n)}
    expected = []
    for a in range(1, n):
        for b in range(1, n):
            d = abs((ends[b][0] - ends[a][1] + n_theta / 2) % n_theta - n_theta / 2)
            if 0 < cmin[b] - cmax[a] <= 6.0 and d <= 4.0:
                expected.append((a, b))
    assert len(expected) > 100
    assert _lined_up(ids, rows, cols, cmin, cmax, n_theta, 6.0, 4.0) == expected

def _lines(polarity_sign: int):
    img = np.full((200, 260), 0.6, np.float32)
    for x, thick in ((60, 1), (66, 3), (150, 1)):  # a thin crack 6 px beside a thick one
        cv2.line(img, (x, 10), (x, 190), 0.6 + polarity_sign * 0.3, thick, cv2.LINE_AA)
    rng = np.random.default_rng(0)
    return np.clip(img + rng.normal(0, 0.003, img.shape), 0, 1).astype(np.float32)


def test_fine_ridge_keeps_thin_crack_beside_thick_one():
    cm = crack_map(_lines(-1), polarity="dark")
    prof = cm.ridge_fine[100, :]
    # both the thin crack at x = 60 and the thick one at x = 66 raise their own crest
    assert prof[58:63].max() > 0.3 * prof[63:70].max()
    assert prof[58:63].argmax() + 58 in (59, 60, 61)
    # the ridge over all scales merges them into one crest on the thick crack
    assert cm.ridge[100, 58:63].max() < cm.ridge[100, 62:70].max()


def test_a_photo_of_light_cracks_gets_a_light_only_crack_map():
    from glassfrac.photo._cracks import working_gray
    from glassfrac.photo._load import to_gray
    from glassfrac.photo.synth import handmade_star, render_photo

    signs = []
    for seed in range(6):  # easy photos have one polarity, light or dark
        img, _ = render_photo(handmade_star(seed, n_radial=12), seed=seed, level="easy",
                              size=(360, 480))
        g, _ = working_gray(to_gray(img))
        cm = crack_map(g)
        # One polarity (pixels the mask's closing added have none). Ridges of the other are
        # kept only away from the dominant cracks, so no side lobe of theirs survives: at most
        # a few pixels (the crushed zone's fine cracks have both).
        light = int((cm.polarity[cm.mask] > 0).sum())
        dark = int((cm.polarity[cm.mask] < 0).sum())
        assert min(light, dark) <= 0.01 * max(light, dark), (light, dark)
        assert max(light, dark) > 0.95 * cm.mask.sum(), (light, dark)
        signs.append(light > dark)
        assert cm.polarity_mode == ("light" if light > dark else "dark")
    assert any(signs) and not all(signs)  # both kinds were drawn


def test_side_lobe_rule_only_where_both_polarities_compete():
    """A thin crack 4 px beside one three times stronger. Where both polarities are kept, a
    weak crest beside a much stronger one is the strong one's side lobe and is dropped; in a
    one-polarity crack map there are no such lobes (they have the other sign), so the thin
    crack's crest counts."""
    from glassfrac.photo._count import _peak_band

    h = w = 241
    c = (120.0, 120.0)
    lines = np.zeros((h, w), np.float32)
    for a, amp in ((0.5, 1.0), (2.2, 1.0), (3.9, 1.0), (5.3, 1.0)):
        p1 = (int(round(c[0] + 115 * np.cos(a))), int(round(c[1] + 115 * np.sin(a))))
        cv2.line(lines, (int(c[0]), int(c[1])), p1, amp, 1, cv2.LINE_AA)
    # the thin, weaker one: parallel to the first, 4 px to its side
    a = 0.5
    n = np.array([-np.sin(a), np.cos(a)]) * 4.0
    q0 = np.array(c) + 20 * np.array([np.cos(a), np.sin(a)]) + n
    q1 = np.array(c) + 115 * np.array([np.cos(a), np.sin(a)]) + n
    thin = np.zeros_like(lines)
    cv2.line(thin, tuple(int(round(v)) for v in q0), tuple(int(round(v)) for v in q1), 1.0, 1,
             cv2.LINE_AA)
    ridge = cv2.GaussianBlur(lines, (0, 0), 1.0) * 0.3 + cv2.GaussianBlur(thin, (0, 0), 1.0) * 0.1
    counts = {}
    for lobes in (True, False):
        band, crests = _peak_band(ridge, c, 80.0, 504, 50, 80, 0.01, lobes=lobes)
        counts[lobes] = _tracks(band, 0.5, crests=crests)[0]
    assert counts == {True: 4, False: 5}



def _star_with_a_close_pair(offset: float, thin_depth: float = 0.25):
    """Eight wide dark radials on light glass, and a thin dark crack ``offset`` px beside the
    first, parallel to it: (gray image, centre)."""
    h = w = 241
    c = (120.0, 120.0)
    g = np.full((h, w), 0.6, np.float32)

    def line(p, q, value, thick):
        cv2.line(g, tuple(int(round(16 * v)) for v in p), tuple(int(round(16 * v)) for v in q),
                 value, thick, cv2.LINE_AA, shift=4)

    for a in 0.3 + np.arange(8) * 2 * np.pi / 8:
        u = np.array([np.cos(a), np.sin(a)])
        line(np.array(c) + 10 * u, np.array(c) + 118 * u, 0.15, 2)  # about 3.4 px wide
    u = np.array([np.cos(0.3), np.sin(0.3)])
    n = np.array([-u[1], u[0]]) * offset
    line(np.array(c) + 15 * u + n, np.array(c) + 118 * u + n, 0.6 - thin_depth, 1)  # 1.3 px
    g = cv2.GaussianBlur(g, (0, 0), 0.5)
    rng = np.random.default_rng(0)
    return np.clip(g + rng.normal(0, 0.003, g.shape), 0, 1).astype(np.float32), c


@pytest.mark.parametrize("offset", [4.0, 5.0])
def test_a_thin_crack_beside_a_wide_one_is_found_in_the_photos_contrast(offset):
    """A thin crack 4-5 px beside a wide one has no crest of its own in the ridge (its
    curvature and the wide one's shoulder cancel), so the crests count eight; the photo's
    contrast along the circles still peaks on it, and with that contrast the count is nine.
    Without the thin crack the contrast adds nothing: a wide crack is not split in two."""
    from glassfrac.photo._count import count_cracks
    from glassfrac.photo._cracks import weber

    for thin_depth, with_contrast in ((0.25, 9), (0.0, 8)):
        g, c = _star_with_a_close_pair(offset, thin_depth)
        cm = crack_map(g, polarity="dark")
        kw = dict(ridge=cm.ridge_fine, ridge_floor=cm.threshold[1], lobes=False,
                  crushed_radius=20.0)
        assert count_cracks(cm.skeleton, cm.ux, cm.uy, c, **kw).n_radial == 8
        counts = count_cracks(cm.skeleton, cm.ux, cm.uy, c, contrast=-weber(g),
                              noise=cm.responses.noise, **kw)
        assert counts.n_radial == with_contrast


def test_contrast_maxima_on_a_flat_top_are_dropped_quietly():
    """A wide flat top (an overexposed patch) holds a maximum with no lower ground within the
    window: it has no prominence and is dropped, without find_peaks' warning on stderr."""
    import warnings

    from glassfrac.photo._count import _contrast_peaks

    prof = np.zeros(400, np.float32)
    prof[100:160] = 1.0
    prof[200] = 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows, prom, _, _ = _contrast_peaks(prof, 0.01, 1.0)
    assert rows.tolist() == [200] and prom.tolist() == [0.5]


def test_counting_circles_are_kept_inside_the_photo():
    """An impact 150 px from the photo's edge with a crushed zone measured too wide (faint
    cracks start late in the crack map): the counting circles would mostly leave the photo.
    They are brought in to stay at least FIT_INSIDE inside it, with a warning, and count there."""
    from glassfrac.photo._count import FIT_INSIDE, count_cracks

    img = np.full((480, 640), 0.6, np.float32)
    c = (150.0, 240.0)
    angles = np.linspace(0, 2 * np.pi, 10, endpoint=False) + 0.2
    for a in angles:
        p1 = (int(round(c[0] + 600 * np.cos(a))), int(round(c[1] + 600 * np.sin(a))))
        cv2.line(img, (int(c[0]), int(c[1])), p1, 0.3, 1, cv2.LINE_AA)
    rng = np.random.default_rng(1)
    img = np.clip(img + rng.normal(0, 0.003, img.shape), 0, 1).astype(np.float32)
    cm = crack_map(img)
    counts = count_cracks(cm.skeleton, cm.ux, cm.uy, c, crushed_radius=70.0,
                          ridge=cm.ridge_fine, ridge_floor=cm.threshold[1])
    assert counts.valid_fraction >= FIT_INSIDE
    # unfitted, the annulus would run from 2.5 crushed radii (+1 % of the short side) to
    # 1.5 times that (+2 %): out to 280 px
    r_out = 1.5 * (2.5 * 70.0 + 4.8) + 9.6
    assert counts.count_radii[1] < r_out - 50
    assert any("brought in" in w for w in counts.warnings)
    # scaled up from the part of the circles inside the photo (8 or 9 of the 10 cross it)
    assert abs(counts.n_radial - 10) <= 1


def test_crushed_zone_is_where_the_radials_begin_together():
    """Three cracks leave a crushed zone 40 px wide; fifteen fainter ones show only further
    out (60 to 200 px). The crushed zone is where the tracks begin together, not a percentile of
    where they begin (which the later ones pull out); the counting annulus keeps that
    percentile (START_PERCENTILE), as its constants were chosen with it."""
    from glassfrac.photo._count import COUNT_GAP, START_PERCENTILE, count_cracks

    img = np.full((800, 800), 0.6, np.float32)
    c = (400.0, 400.0)
    starts = [40.0] * 3 + list(np.linspace(60, 200, 15))
    angles = np.linspace(0, 2 * np.pi, len(starts), endpoint=False)
    for a, r0 in zip(np.random.default_rng(2).permutation(angles), starts):
        p0 = (int(round(c[0] + r0 * np.cos(a))), int(round(c[1] + r0 * np.sin(a))))
        p1 = (int(round(c[0] + 390 * np.cos(a))), int(round(c[1] + 390 * np.sin(a))))
        cv2.line(img, p0, p1, 0.3, 1, cv2.LINE_AA)
    rng = np.random.default_rng(1)
    img = np.clip(img + rng.normal(0, 0.003, img.shape), 0, 1).astype(np.float32)
    cm = crack_map(img)
    counts = count_cracks(cm.skeleton, cm.ux, cm.uy, c)
    assert abs(counts.crushed_radius - 40.0) <= 6.0
    start = float(np.percentile(starts, START_PERCENTILE))
    assert start > 55.0
    assert abs(counts.count_radii[0] - (COUNT_GAP * start + 8.0)) <= 10.0
    # the same arrays with the crushed zone given: it is used for both
    given = count_cracks(cm.skeleton, cm.ux, cm.uy, c, crushed_radius=40.0)
    assert given.crushed_radius == 40.0
    assert abs(given.count_radii[0] - (COUNT_GAP * 40.0 + 8.0)) <= 1.0


def test_interval_holds_the_count_on_either_side_of_a_fork():
    """Ten radials, one of which forks in the middle of the counting annulus: the count is 10
    on its inner circles and 11 on its outer ones, and the interval holds both."""
    from glassfrac.photo._count import COUNT_GAP, count_cracks

    img = np.full((800, 800), 0.6, np.float32)
    c = np.array([400.0, 400.0])
    r_in = COUNT_GAP * 40.0 + 8.0
    r_fork = 1.25 * r_in + 8.0  # the middle of the annulus (r_in to 1.5 r_in + 16)
    angles = np.linspace(0, 2 * np.pi, 10, endpoint=False) + 0.1

    def ray(a, r):
        return tuple(np.round(c + r * np.array([np.cos(a), np.sin(a)])).astype(int))

    for a in angles[1:]:
        cv2.line(img, ray(a, 5), ray(a, 390), 0.3, 1, cv2.LINE_AA)
    fork = ray(angles[0], r_fork)
    cv2.line(img, ray(angles[0], 5), fork, 0.3, 1, cv2.LINE_AA)
    for s in (-1, 1):
        a = angles[0] + s * 0.14
        tip = np.array(fork) + 300 * np.array([np.cos(a), np.sin(a)])
        cv2.line(img, fork, tuple(np.round(tip).astype(int)), 0.3, 1, cv2.LINE_AA)
    rng = np.random.default_rng(1)
    img = np.clip(img + rng.normal(0, 0.003, img.shape), 0, 1).astype(np.float32)
    cm = crack_map(img)
    counts = count_cracks(cm.skeleton, cm.ux, cm.uy, tuple(c),
                          crushed_radius=40.0, ridge=cm.ridge_fine, ridge_floor=cm.threshold[1])
    assert counts.n_radial in (10, 11)
    assert counts.interval == (10, 11)


def _twelve_radials(strong_every: int, gain: float, faint_at: float):
    """Twelve straight radials of a 500 px image around (250, 250) as a ridge map: every
    ``strong_every``-th one drawn ``gain`` times stronger than the others (or, with a negative
    ``strong_every``, all but those), and the floor set so that the faint crests stand at
    ``faint_at`` floors. Returns count_cracks' arguments and keywords."""
    size, c = 500, (250.0, 250.0)
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False) + 0.05
    strong = np.zeros((size, size), np.float32)
    faint = np.zeros_like(strong)
    skel = np.zeros((size, size), np.uint8)
    for i, a in enumerate(angles):
        p0 = (int(round(c[0] + 20 * np.cos(a))), int(round(c[1] + 20 * np.sin(a))))
        p1 = (int(round(c[0] + 240 * np.cos(a))), int(round(c[1] + 240 * np.sin(a))))
        is_strong = (i % abs(strong_every) == 0) == (strong_every > 0)
        cv2.line(strong if is_strong else faint, p0, p1, 1.0, 1, cv2.LINE_AA)
        cv2.line(skel, p0, p1, 1, 1)
    line_peak = float(cv2.GaussianBlur(faint, (0, 0), 1.0).max())
    ridge = cv2.GaussianBlur(gain * strong + faint, (0, 0), 1.0)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    d = np.hypot(xx - c[0], yy - c[1]) + 1e-6
    ux, uy = (xx - c[0]) / d, (yy - c[1]) / d
    kw = dict(crushed_radius=30.0, ridge=ridge, ridge_floor=line_peak / faint_at, lobes=False)
    return (skel.astype(bool), ux, uy, c), kw


def test_interval_holds_the_counts_at_a_lower_and_a_higher_crest_floor(monkeypatch):
    """Eight clear radials and four faint ones whose crests stand just above what a crest must
    reach (CREST_HEIGHT times the floor): the count holds all twelve, but at a floor FLOOR_SPAN
    times higher the faint ones drop, so the count hangs on the floor and the interval says
    so. Without the span it would not."""
    import glassfrac.photo._count as count_mod

    # the faint crests at 0.85 floor, the clear ones at 3 floors
    args, kw = _twelve_radials(-3, 3.5, 0.85)
    counts = count_mod.count_cracks(*args, **kw)
    assert counts.n_radial == 12
    assert counts.interval[0] <= 8 and counts.interval[1] >= 12
    monkeypatch.setattr(count_mod, "FLOOR_SPAN", ())
    assert count_mod.count_cracks(*args, **kw).interval == (12, 12)


def _arcs(shape, center, radii_cover, seed=0):
    """A mask of ring-direction crack pixels: for each (radius, share) an arc of that share of
    a turn, starting at a random angle, 1 px wide."""
    rng = np.random.default_rng(seed)
    mask = np.zeros(shape, np.uint8)
    for r, share in radii_cover:
        start = rng.uniform(0, 360)
        cv2.ellipse(mask, (int(center[0]), int(center[1])), (int(r), int(r)), 0, start,
                    start + 360 * share, 1, 1)
    return mask.astype(bool)


def test_two_close_rings_are_both_found():
    # Rings at 45 and 70 px of a photo whose far corner is 600 px away: a separation of a
    # twentieth of that (30 px) made them one.
    c = (300, 300)
    mask = _arcs((600, 640), c, [(45, 0.6), (70, 0.9)])
    radii = _rings(mask, *c, r_crushed=15.0, r_far=600.0)
    assert len(radii) == 2 and abs(radii[0] - 45) <= 3 and abs(radii[1] - 70) <= 3


def test_crushed_glass_fading_outwards_is_not_a_ring():
    # The crushed zone's fine cracks reach past its measured edge (15 px here) and thin out
    # to 30 px: their cover only fades, so no ring there; a ring apart from them is found.
    c = (300, 300)
    felt = [(r, 0.5 - 0.012 * (r - 12)) for r in range(12, 31)]
    mask = _arcs((600, 640), c, felt + [(90, 0.7)], seed=3)
    radii = _rings(mask, *c, r_crushed=15.0, r_far=600.0)
    assert len(radii) == 1 and abs(radii[0] - 90) <= 3


def test_interval_holds_the_count_without_the_bar_set_by_strong_lines(monkeypatch):
    """Four strong radials (or text edges) and eight faint cracks whose crests stand above the
    floor but under a quarter of the strong ones: the relative bar PEAK_REL drops the faint
    cracks, so the count is 4, and the interval must reach the 12 counted without that bar.
    Without PEAK_REL_SPAN it would not. The count along the cracks' paths has no such bar:
    it finds the twelve, and is reported with a warning."""
    import glassfrac.photo._count as count_mod

    # the faint crests at 1.5 floors, the strong ones at 15
    args, kw = _twelve_radials(3, 10.0, 1.5)
    counts = count_mod.count_cracks(*args, **kw, paths=False)
    assert counts.n_radial == 4
    assert counts.interval[0] <= 4 and counts.interval[1] >= 12
    with_paths = count_mod.count_cracks(*args, **kw)
    assert with_paths.n_radial == 12 and with_paths.interval[0] <= 4
    assert any("path count is reported" in w for w in with_paths.warnings)
    assert len(with_paths.crossing_points[0]) == 12
    monkeypatch.setattr(count_mod, "PEAK_REL_SPAN", ())
    assert count_mod.count_cracks(*args, **kw, paths=False).interval[1] < 12


def _clutter_and_cracks(seed: int, cracks: int = 10):
    """A polar ridge image (rows: angle, 1 px of arc; columns: radius) of short scattered
    pieces of clutter at 2.5 floors (a busy scene: gravel, grass, letters), with noise, and the
    same with ``cracks`` broken faint cracks at 1.5 floors running across it."""
    rng = np.random.default_rng(seed)
    n_theta, width = 600, 50
    clutter = np.zeros((n_theta, width), np.float32)
    for _ in range(300):
        r, c, n = rng.integers(0, n_theta), rng.integers(0, width), rng.integers(2, 7)
        slope = rng.uniform(-1.5, 1.5)
        for j in range(n):
            clutter[int(r + slope * j) % n_theta, min(width - 1, c + j)] = 2.5
    clutter += np.abs(rng.normal(0, 0.3, clutter.shape)).astype(np.float32)
    both = clutter.copy()
    rows = np.sort(rng.choice(np.arange(0, n_theta, 25), cracks, replace=False))
    rows = rows + rng.integers(0, 5, cracks)
    cols = np.arange(width)
    for r in rows:
        rr = (r + rng.uniform(-0.15, 0.15) * cols).round().astype(int) % n_theta
        keep = rng.random(width) > 0.2  # a broken line
        both[rr[keep], cols[keep]] = np.maximum(both[rr[keep], cols[keep]], 1.5)
    return clutter, both, rows


@pytest.mark.parametrize("seed", [0, 4])
def test_path_count_follows_faint_cracks_through_clutter(seed):
    """Ten faint broken cracks across a busy scene: the crests of single circles multiply
    (the clutter's pieces chain into tracks), the sums along paths count the ten, and the
    clutter alone gives at most two."""
    from glassfrac.photo._count import _path_count, _peak_band

    clutter, both, rows = _clutter_and_cracks(seed)
    n_theta, width = both.shape
    n, found = _path_count(both, 1.0, width // 2, 1.0)
    assert n == 10
    d = np.abs((found[:, None] - rows[None, :] + n_theta / 2) % n_theta - n_theta / 2)
    assert (d.min(axis=1) <= 4).sum() >= 9  # at the cracks (which run +-4 rows off their row)
    assert _path_count(clutter, 1.0, width // 2, 1.0)[0] <= 2
    band, crests = _peak_band(None, (0.0, 0.0), width - 1, n_theta, 0, width - 1, 1.0, pol=both)
    band = cv2.morphologyEx(band, cv2.MORPH_CLOSE, np.ones((1, 7), np.uint8))
    assert _tracks(band, 0.5, 0.4, 4.0, crests=crests)[0] > 15
    # the same answer every time (the null's random turns are seeded)
    assert _path_count(both, 1.0, width // 2, 1.0)[0] == n


def test_crests_count_where_the_skeleton_misses_faint_cracks_if_their_paths_agree():
    """Twelve faint radials whose ridge crests stand at 1.5 floors, of which the crack map's
    skeleton (seeded at the high threshold) holds only one: the crests and the paths along
    them both give twelve, so twelve is the count (it was the skeleton's one). Scattered
    clutter crests with the same lone skeleton line stay that one line: their paths do not
    agree with their crests."""
    from glassfrac.photo._count import count_cracks

    (skel, ux, uy, c), kw = _twelve_radials(-1, 1.0, 1.5)  # all twelve at 1.5 floors
    # the first of the twelve (at 0.05 rad), the skeleton's only line
    p0 = (int(c[0] + 20 * np.cos(0.05)), int(c[1] + 20 * np.sin(0.05)))
    p1 = (int(c[0] + 240 * np.cos(0.05)), int(c[1] + 240 * np.sin(0.05)))
    lone = np.zeros_like(skel)
    cv2.line(lone.view(np.uint8), p0, p1, 1, 1)
    assert count_cracks(skel, ux, uy, c, **kw).n_radial == 12
    counts = count_cracks(lone, ux, uy, c, **kw)
    assert counts.n_radial == 12 and counts.interval[0] <= 12 <= counts.interval[1]
    # clutter: short strokes in every direction at 1.5 floors, and the one line
    rng = np.random.default_rng(2)
    clutter = np.zeros(skel.shape, np.float32)
    for _ in range(2500):
        x, y = rng.uniform(0, skel.shape[1], 2)
        t = rng.uniform(0, np.pi)
        n = rng.uniform(3, 8)
        cv2.line(clutter, (int(x), int(y)), (int(x + n * np.cos(t)), int(y + n * np.sin(t))),
                 1.0, 1, cv2.LINE_AA)
    cv2.line(clutter, p0, p1, 1.0, 1, cv2.LINE_AA)
    kw["ridge"] = cv2.GaussianBlur(clutter, (0, 0), 1.0)
    counts = count_cracks(lone, ux, uy, c, **kw)
    assert counts.n_radial == 1


def test_the_squash_of_an_oblique_view_is_read_off_its_rings():
    # Ring arcs on ellipses 0.6 as wide along 30 deg as across it; on circles; and clutter.
    def rings(q, deg, seed=0):
        rng = np.random.default_rng(seed)
        img = np.zeros((600, 800), np.uint8)
        for a in (60, 110, 180):
            start = rng.uniform(0, 360)
            cv2.ellipse(img, (400, 300), (int(q * a), a), deg, start, start + 250, 1, 1)
        return img.astype(bool)

    q, phi = _squash(rings(0.6, 30), 400, 300, 20, 400)
    assert abs(q - 0.6) <= 0.02 and abs(np.degrees(phi) - 30) <= 3
    assert _squash(rings(1.0, 0), 400, 300, 20, 400) == (1.0, 0.0)
    # Hardly squashed, the band round each radius holds the rings: circles.
    assert _squash(rings(0.9, 30), 400, 300, 20, 400) == (1.0, 0.0)
    clutter = np.random.default_rng(1).random((600, 800)) < 0.01
    assert _squash(clutter, 400, 300, 20, 400) == (1.0, 0.0)
