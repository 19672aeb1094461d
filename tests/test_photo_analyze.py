"""Measuring stars in photos: rendered photos with known truth, bad and empty inputs, and the
real tempered-glass photographs of the reference data (skipped without them)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from glassfrac._errors import GlassfracError
from glassfrac.photo import analyze, write_overlay
from glassfrac.photo.synth import handmade_star, render_photo


def _wiggly_star(img, c, angles, radii, rng, value, thickness=2, shift=0):
    """Draw cracks from ``c`` at ``angles`` that wander a little (a random walk of the angle
    along ``radii``); ``value(i)`` (or a number) is the gray value of crack i."""
    import cv2

    for i, a in enumerate(angles):
        wig = np.cumsum(rng.normal(0, 0.01, radii.size))
        pts = c + np.c_[np.cos(a + wig), np.sin(a + wig)] * radii[:, None]
        pts = np.round(pts * 2**shift) if shift else pts
        cv2.polylines(img, [pts.astype(np.int32)], False, value(i) if callable(value) else value,
                      thickness, cv2.LINE_AA, shift=shift)


@pytest.fixture(scope="module")
def easy():
    pat = handmade_star(3, n_radial=9, n_rings=2)
    return render_photo(pat, seed=11, level="easy", size=(480, 640))


def test_easy_photo_exact_count_and_centre(easy):
    img, truth = easy
    m = analyze(img)
    assert m.found, m.reason
    assert m.n_radial == truth["n_radial"]
    assert m.n_radial_interval[0] <= m.n_radial <= m.n_radial_interval[1]
    assert np.hypot(*(np.subtract(m.center_xy, truth["center_xy"]))) < 6
    d = m.to_dict()
    for key in ("file", "found", "reason", "center_xy", "n_radial", "n_radial_interval",
                "n_rings", "ring_radii_px", "crossings", "crushed_zone_radius_px", "warnings"):
        assert key in d
    radii = [r for r, _ in d["crossings"]]
    assert radii == sorted(radii) and len(radii) > 3
    # The count belongs to a radius just outside the crushed zone, inside the crossing profile.
    assert d["crushed_zone_radius_px"] < d["count_radius_px"] < radii[-1]


def test_given_centre_and_other_dtypes_agree(easy):
    img, truth = easy
    m = analyze(img, center=truth["center_xy"])
    assert m.center_given and m.center_xy == tuple(truth["center_xy"])
    assert abs(m.n_radial - truth["n_radial"]) <= 1
    rgba16 = np.dstack([img, np.full(img.shape[:2], 255, np.uint8)]).astype(np.uint16) * 257
    assert analyze(rgba16).n_radial == analyze(img).n_radial
    with pytest.raises(GlassfracError, match="outside"):
        analyze(img, center=(-5, 10))


def test_large_photo_keeps_thin_cracks(easy):
    import cv2

    img, truth = easy
    big = cv2.resize(img, (1920, 1440), interpolation=cv2.INTER_LINEAR)
    m = analyze(big)
    assert m.working_scale < 1
    assert abs(m.n_radial - truth["n_radial"]) <= 1
    assert np.hypot(*(np.subtract(m.center_xy, np.multiply(truth["center_xy"], 3)))) < 20


def test_a_thumbnail_is_refused_with_its_size(easy):
    import cv2

    img, _ = easy
    thumb = cv2.resize(img, (60, 45), interpolation=cv2.INTER_AREA)
    m = analyze(thumb)
    assert not m.found and m.n_radial is None
    assert "60 x 45 px" in m.reason and "too small" in m.reason
    # a single row of pixels is a photo too small, not an error
    m = analyze(img[:1])
    assert not m.found and "640 x 1 px" in m.reason
    # at the smallest size analysed the photo is measured (whatever it finds)
    m = analyze(cv2.resize(img, (86, 64), interpolation=cv2.INTER_AREA))
    assert "too small" not in (m.reason or "")


@pytest.mark.parametrize("kind", ["uniform", "noise", "blurred scene"])
def test_no_star_is_not_found(kind):
    rng = np.random.default_rng(1)
    if kind == "uniform":
        img = np.full((300, 400), 128, np.uint8)
    elif kind == "noise":
        img = (128 + rng.normal(0, 3, (300, 400))).clip(0, 255).astype(np.uint8)
    else:
        import cv2
        import skimage.data

        img = cv2.GaussianBlur(skimage.data.coffee(), (0, 0), 6)
    m = analyze(img)
    assert not m.found
    assert m.reason and m.n_radial is None


@pytest.mark.parametrize("scene", ["astronaut", "chelsea", "camera", "immunohistochemistry", "text",
                                   "rocket"])
def test_busy_crack_free_scenes_are_not_stars(scene):
    # Sharp photos with many straight edges and no crack at all: some point of their edges
    # always scores best, and enough of them point at it, but it stands out of the voting grid
    # no more than other points do, or random halves of the edges do not find it again (these
    # six were reported as stars before; "rocket" stood out of the grid).
    import skimage.data

    m = analyze(getattr(skimage.data, scene)())
    assert not m.found
    assert m.reason and m.n_radial is None
    # Warnings about a count that was not made would only confuse (all but "camera" had some,
    # from the counting circles around the best point, before they were kept for stars).
    assert m.warnings == []
    # Nor any figure of a star around the point it tried: that goes under "tried".
    d = m.to_dict()
    assert d["center_xy"] is None and d["center_support"] is None and d["crossings"] == []
    assert d["crushed_zone_radius_px"] is None and d["count_radius_px"] is None
    h, w = d["image_size"]
    x, y = d["tried"]["center_xy"]
    assert 0 <= x < w and 0 <= y < h and d["tried"]["count_radius_px"] > 0


def test_a_star_has_no_tried_centre_and_a_photo_without_one_none(easy):
    # "tried" is only for a centre that was turned down: a star has its figures in place, and
    # a photo that got no centre at all (uniform) tries none.
    d = analyze(easy[0]).to_dict()
    assert d["found"] and d["tried"] is None and d["center_xy"] is not None
    u = analyze(np.full((300, 400), 0.5, np.float32)).to_dict()
    assert not u["found"] and u["tried"] is None and u["center_xy"] is None


def test_overlay_of_a_photo_turned_down_draws_no_count(easy):
    # A photo turned down shows the centre that was tried (a magenta cross) and no counting
    # circle or crossing marks; a star shows them (red cross, yellow circle).
    import skimage.data

    from glassfrac.photo._overlay import TRIED, render_overlay

    def pixels(pic, rgb):  # within 60 per channel: the anti-aliased 1 px circles blend
        return int(np.all(np.abs(pic.astype(int) - rgb) <= 60, axis=-1).sum())

    no = analyze(skimage.data.chelsea(), keep_debug=True)
    assert not no.found and "counts" in no.debug
    pic = render_overlay(no)
    assert pixels(pic, TRIED) > 20
    assert pixels(pic, (255, 230, 0)) == 0 and pixels(pic, (255, 40, 40)) == 0
    star = render_overlay(analyze(easy[0], keep_debug=True))
    assert pixels(star, TRIED) == 0
    assert pixels(star, (255, 230, 0)) > 50 and pixels(star, (255, 0, 0)) > 20


def test_an_impact_is_found_again_by_halves_of_its_cracks():
    # (Nearly) every random half of a star's cracks finds its centre again. A star of a few
    # cracks has halves with one crack or none, which find nothing: it stands on its
    # prominence and the share of crack pixels pointing at it instead.
    import cv2

    import glassfrac.photo._analyze as analyze_mod
    from glassfrac.photo._center import HALVES, find_center
    from glassfrac.photo._cracks import crack_map, working_gray
    from glassfrac.photo._load import to_gray

    def centre(img):
        gray, scale = working_gray(to_gray(img))
        cm = crack_map(gray, scale=scale)
        return find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton), scale

    img = np.full((768, 1024), 170, np.uint8)  # at the working resolution: not enlarged
    for a in np.linspace(0, 2 * np.pi, 12, endpoint=False) + 0.1:
        cv2.line(img, (512, 384), (int(512 + 640 * np.cos(a)), int(384 + 640 * np.sin(a))), 90, 2,
                 cv2.LINE_AA)
    c, scale = centre(img)
    assert scale == 1.0 and np.hypot(c.xy[0] - 512, c.xy[1] - 384) < 3
    # (drawn at 640 x 480 and analysed at that size, all 24 found it; at 1024 px, 23)
    assert round(c.stability * HALVES) >= HALVES - 1
    assert analyze(img).n_radial == 12
    img, truth = render_photo(handmade_star(2, n_radial=4, n_rings=0), seed=2, level="easy",
                              size=(480, 640))
    # (fewer of its halves find it than a prominent centre needs)
    assert round(centre(img)[0].stability * HALVES) < analyze_mod.MIN_STABLE_HALVES_PROMINENT
    m = analyze(img)
    assert m.found and m.n_radial == truth["n_radial"] == 4


# The photos of several impacts below are analysed at their own size (max_side 640). Enlarged
# to the default working resolution (MIN_SIDE), or drawn at it, the two small stars of the
# three-impact layout stand out of the voting grid by less than SECOND_PROMINENCE, and the
# two-impact layout's first impact (seed 3) passes the halves test on its own: these hand-drawn
# layouts were made at 640 px. benchmarks/photo_two_impacts.py measures the search at the
# default.
_OWN = 640


def _stars(seed, stars):
    """Impacts on a 640 x 480 photo: ``stars`` lists ((x, y), cracks, reach [px]) (a later
    impact's cracks stop short of an earlier one's)."""
    rng = np.random.default_rng(seed)
    img = np.full((480, 640), 175, np.uint8)
    for c, n, reach in stars:
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 1)
        _wiggly_star(img, np.array(c), angles, np.linspace(6, reach, 200), rng, 80)
    return np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)


def _two_stars(seed, n_a, n_b):
    """Two impacts, at A (210, 250) with ``n_a`` long cracks and at B (450, 210) with ``n_b``
    that stop short of A's."""
    return _stars(seed, (((210.0, 250.0), n_a, 420), ((450.0, 210.0), n_b, 190)))


@pytest.mark.parametrize("seed, n_a, n_b", [(2, 12, 12), (3, 11, 9)])
def test_two_impacts_are_counted_one_and_the_other_reported(seed, n_a, n_b):
    # Half of the crack pieces point at each impact, so random halves of them find one or the
    # other and the best centre of all fails the halves test: each is found again among the
    # pieces that do not point at the other, the count is of one and the other is reported.
    import glassfrac.photo._analyze as analyze_mod

    img = _two_stars(seed, n_a, n_b)
    a, b = (210, 250), (450, 210)
    m = analyze(img, keep_debug=True, max_side=_OWN)
    assert m.found, m.reason
    (other,) = m.other_impacts_xy
    mine, theirs = (a, b) if np.hypot(*np.subtract(m.center_xy, a)) < 5 else (b, a)
    assert np.hypot(*np.subtract(m.center_xy, mine)) < 5
    assert np.hypot(*np.subtract(other, theirs)) < 8
    assert m.n_radial == (n_a if mine == a else n_b)
    assert any(w.startswith("another impact at") and f"--center {other[0]:.0f},{other[1]:.0f}" in w
               for w in m.warnings)
    assert m.to_dict()["other_impacts_xy"] == [[round(other[0], 2), round(other[1], 2)]]
    # The overlay marks the other impact (white) at its place.
    from glassfrac.photo._overlay import render_overlay

    pic = render_overlay(m)
    x, y = (int(round(v * m.working_scale)) for v in other)
    assert (pic[y - 12:y + 13, x - 12:x + 13] == 255).all(-1).sum() > 20
    # With the centre given, no other impact is looked for.
    assert analyze(img, center=theirs, max_side=_OWN).other_impacts_xy == []
    # The first impact alone: no other.
    alone = analyze(_two_stars(seed, n_a, 0), max_side=_OWN)
    assert alone.found and alone.n_radial == n_a and alone.other_impacts_xy == []
    # Without the search for other impacts, the crack pieces point at no one place.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(analyze_mod, "_other_impacts", lambda cm, c: ([], c))
        assert "point at no one place" in analyze(img, max_side=_OWN).reason


@pytest.mark.parametrize("seed", [2, 8])
def test_three_impacts_are_counted_one_and_both_others_reported(seed):
    # Each other impact is looked for among the crack pixels that point at none found so far.
    import glassfrac.photo._analyze as analyze_mod

    a, b, c = (200.0, 250.0), (450.0, 130.0), (460.0, 370.0)
    img = _stars(seed, ((a, 12, 420), (b, 10, 150), (c, 9, 140)))
    m = analyze(img, max_side=_OWN)
    assert m.found, m.reason
    assert np.hypot(*np.subtract(m.center_xy, a)) < 5 and m.n_radial == 12
    assert len(m.other_impacts_xy) == 2
    for theirs, other in zip((b, c), sorted(m.other_impacts_xy, key=lambda xy: xy[1])):
        assert np.hypot(*np.subtract(other, theirs)) < 8
        assert any(w.startswith("another impact at") and
                   f"--center {other[0]:.0f},{other[1]:.0f}" in w for w in m.warnings)
    # Looking for one other impact only, the third is not reported.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(analyze_mod, "MAX_OTHER_IMPACTS", 1)
        assert len(analyze(img, max_side=_OWN).other_impacts_xy) == 1


def test_the_halves_are_decided_early_as_refining_each_in_full_would():
    # _stable_share stops refining a half once the rounds left cannot bring it within the
    # radius or take it out of it, and scores halves at one point together; its share must be
    # what refining each half on its own through every round gives. Each half here scores
    # candidates by their distance to a point of its own, near the radius of the centre.
    from glassfrac.photo._center import _stable_share

    rng = np.random.default_rng(7)
    offs = np.linspace(-1.5, 1.5, 9)
    unit = np.stack(np.meshgrid(offs, offs), -1).reshape(-1, 2)
    early = full = 0
    for _ in range(200):
        n = int(rng.integers(1, 9))
        best = rng.uniform(100, 300, 2).astype(np.float32)
        radius, step = float(rng.uniform(10, 30)), float(rng.uniform(16, 40))
        ang = rng.uniform(0, 2 * np.pi, n)
        dist = radius * rng.uniform(0.3, 1.7, n)
        targets = best + np.c_[np.cos(ang), np.sin(ang)] * dist[:, None]
        # Several halves start at one point (as most of a star's do), others elsewhere.
        starts = np.round(targets / step) * step
        starts[rng.random(n) < 0.5] = np.round(best / step) * step
        starts = starts.astype(np.float32)
        masks = np.vstack([np.eye(n, dtype=np.float32), np.ones((1, n), np.float32)])
        masks[:n, rng.random(n) < 0.1] = 0.0  # a half of one element fails

        def half_scores(cands, m):
            own = targets[np.argmax(m[:n], axis=0)]
            return -((cands[:, None, :] - own[None]) ** 2).sum(-1)

        share = _stable_share(starts, step, best, radius, masks, half_scores)
        ref = 0
        for b in range(n):
            if masks[:, b].sum() < 2:
                continue
            p, s = starts[b], step
            for _ in range(3):
                cands = (p + unit * s).astype(np.float32)
                p = cands[int(np.argmax(half_scores(cands, masks[:, [b]])[:, 0]))]
                s /= 4.0
            ref += np.hypot(*(p - best)) <= radius
        assert share == ref / n
        early += share > 0
        full += share == 1
    # (both answers occur, and halves were decided either way)
    assert 0 < full < early < 200


def test_overlay_written(tmp_path, easy):
    import cv2

    img, _ = easy
    m = analyze(img, keep_debug=True)
    out = write_overlay(m, tmp_path / "o.png")
    pic = cv2.imread(str(out))
    # At the working resolution (a 480 x 640 photo is enlarged to MIN_SIDE), the caption in a
    # black band below the picture.
    assert pic is not None
    rows, cols = (round(n * m.working_scale) for n in img.shape[:2])
    assert (rows, cols) == (768, 1024) and pic.shape[1] == cols and pic.shape[0] > rows + 40
    band = pic[rows:]
    assert (band.max(-1) == 0).mean() > 0.8 and (band.min(-1) > 200).sum() > 100
    with pytest.raises(GlassfracError, match="keep_debug"):
        write_overlay(analyze(img), tmp_path / "p.png")


def test_overlay_text_is_wrapped_to_the_picture():
    # Long reasons and warnings are wrapped at the drawn width of their words, not at a guess
    # of it: the text stays inside the picture.
    import cv2

    from glassfrac.photo._overlay import _wrap

    text = ("the crushed zone's edge puts the counting circles outside the photo; they were "
            "brought in to stay in it (the count is read nearer the impact)")
    for width, scale in ((1004, 0.57), (620, 0.4), (300, 0.6)):
        chunks = _wrap(text, width, scale)
        assert " ".join(chunks) == text
        assert all(cv2.getTextSize(c, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] <= width
                   for c in chunks)
        assert len(chunks) >= 2


def test_real_tempered_photos(refdata):
    photos = refdata / "photos"
    if not (photos / "annotations.csv").is_file():
        pytest.skip(f"no annotated photos in {photos}")
    with open(photos / "annotations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    close = 0
    for row in rows:
        m = analyze(photos / row["file"], pixel_scale=1000.0)
        # A dicing fan of ~150 radials over a few hundred px breaks into fragments a few px
        # across: with the broken crack lines closed, they must not merge into a few big ones.
        assert m.fragments is not None and m.fragments["count"] > 500
        assert 4 <= m.fragments["area_px2"]["median"] <= 100
        assert m.dicing is not None
        if m.center_xy is not None:
            err = np.hypot(m.center_xy[0] - float(row["impact_x"]),
                           m.center_xy[1] - float(row["impact_y"]))
            close += err < 25
    # The impact of a dicing fan is found on most of them (the annotation is hand-placed).
    assert close >= len(rows) - 1


def test_crests_keep_crowded_cracks_apart():
    """Two cracks 5 px apart on the counting circle, with masks that merge into one blob,
    still give two crests along every circle and so two tracks; a faint speck gives none."""
    import cv2

    from glassfrac.photo._count import _peak_band, _tracks

    h = w = 201
    c = (100.0, 100.0)
    lines = np.zeros((h, w), np.float32)
    angles = [0.3, 0.3 + 5.0 / 40.0, 2.0, 3.5, 5.0]  # rad; the first two 5 px apart at r = 40
    for a in angles:
        p0 = (int(round(c[0] + 10 * np.cos(a))), int(round(c[1] + 10 * np.sin(a))))
        p1 = (int(round(c[0] + 95 * np.cos(a))), int(round(c[1] + 95 * np.sin(a))))
        cv2.line(lines, p0, p1, 1.0, 1, cv2.LINE_AA)
    cv2.circle(lines, (60, 150), 1, 1.0, -1)  # a speck between the radials
    ridge = cv2.GaussianBlur(lines, (0, 0), 1.2) * 0.5
    band, crests = _peak_band(ridge, c, 60.0, 400, 36, 60, 0.02)
    n, found, _, _ = _tracks(band, 0.5, crests=crests)
    assert n == len(angles)
    # The two crowded ones are found where they are, not merged into one between them.
    got = np.sort(np.mod(found, 2 * np.pi))
    assert np.min(np.abs(got[:, None] - np.array(angles)[None]), axis=0).max() < 0.05


def test_count_is_read_where_it_does_not_change():
    """A crack that forks early in the counting band, one that forks late, and a flake that
    touches a third over two circles: the count is read on the longest stretch of circles
    where it holds (here 4, between the two forks; the median over each track's inner half,
    as before, gave 3), and the radius it reports is on that stretch."""
    from glassfrac.photo._count import _tracks

    band = np.zeros((360, 40), np.uint8)
    band[40:42, :] = 1  # splits at column 10 into two crossings
    band[42:44, 9] = 1
    band[44:46, 10:] = 1
    band[150:152, :] = 1  # splits at column 34
    band[152:155, 33] = 1
    band[155:157, 34:] = 1
    band[250:252, :] = 1
    band[252, 18] = 1  # a flake beside it, on columns 19 and 20 only
    band[253:255, 19:21] = 1
    n, angles, col, _ = _tracks(band, 0.5)
    assert n == 4 and 10 <= col <= 33
    assert len(angles) == 4


def test_white_cracks_on_an_overexposed_background_are_found():
    # White cracks on a near-white sky have a Weber contrast of a few percent, below the
    # fixed threshold floor; they stand far above the noise, so the floor comes down.
    rng = np.random.default_rng(3)
    img = np.full((480, 640), 232.0)
    c = np.array([330.0, 250.0])
    _wiggly_star(img, c, np.linspace(0, 2 * np.pi, 9, endpoint=False) + 0.2,
                 np.linspace(12, 300, 40), rng, 255.0)
    img = (img + rng.normal(0, 0.25, img.shape)).clip(0, 255).astype(np.uint8)
    m = analyze(img)
    assert m.found, m.reason
    assert m.n_radial == 9
    assert np.hypot(*(np.subtract(m.center_xy, c))) < 5


def test_a_few_light_cracks_among_dark_ones_are_counted():
    # 11 dark cracks and 3 fainter light ones: the photo is treated as dark-cracked, and the
    # light ones must not be dropped with the dark ones' side lobes (they were: count 11).
    import cv2

    rng = np.random.default_rng(4)
    img = np.full((480, 640), 200.0)
    c = np.array([320.0, 240.0])
    _wiggly_star(img, c, np.linspace(0, 2 * np.pi, 14, endpoint=False) + 0.1,
                 np.linspace(14, 260, 40), rng, lambda i: 235.0 if i % 5 == 2 else 110.0)
    cv2.circle(img, (320, 240), 12, 230.0, -1)
    img = (img + rng.normal(0, 1.5, img.shape)).clip(0, 255).astype(np.uint8)
    assert analyze(img, center=tuple(c)).n_radial == 14
    m = analyze(img)
    assert m.n_radial == 14 and np.hypot(*(np.subtract(m.center_xy, c))) < 3


def test_single_straight_crack_is_not_a_star():
    # Every point of one crack line is collinear with it, so the centre finder lands on it
    # and two cracks "leave" it on opposite sides: that is no impact.
    import cv2

    rng = np.random.default_rng(0)
    img = np.full((480, 640), 150, np.uint8)
    x = np.linspace(20, 620, 60)
    y = 240 + 0.3 * (x - 320) + np.cumsum(rng.normal(0, 1.5, 60))
    cv2.polylines(img, [np.c_[x, y].astype(np.int32)], False, 90, 2, cv2.LINE_AA)
    img = (img + rng.normal(0, 2, img.shape)).clip(0, 255).astype(np.uint8)
    m = analyze(img)
    assert not m.found and m.n_radial is None
    assert "one crack line" in m.reason
    # Given a centre on it, the two crossings are a count.
    m = analyze(img, center=(320, 240 + float(np.interp(320, x, y - 240))))
    assert m.found and m.n_radial == 2


def test_ring_rich_break_is_located_by_its_rings():
    # Few radials and complete rings (a PMMA-like break): the ring normals point at the impact
    # too (without them the centre lands over 100 px off on these photos).
    pat = handmade_star(2, n_radial=4, n_rings=4, ring_radius=0.1, ring_growth=1.5,
                        ring_completeness=1.0)
    img, truth = render_photo(pat, seed=22, level="easy", size=(480, 640))
    m = analyze(img)
    assert m.found, m.reason
    assert np.hypot(*(np.subtract(m.center_xy, truth["center_xy"]))) < 5
    assert m.n_radial == truth["n_radial"] == 4
    assert m.n_rings >= 3


def test_rings_of_an_oblique_view_are_ellipses():
    # A view 49 deg from the pane's normal squashes the rings to ellipses of axes 0.65 : 1.
    import cv2

    import glassfrac.photo._count as count_mod

    img, truth = render_photo(handmade_star(2, n_radial=10, n_rings=3), seed=2, level="easy",
                              size=(480, 640))
    squashed = cv2.resize(img, (416, 480), interpolation=cv2.INTER_AREA)  # across, x
    for im, deg in ((squashed, 0.0), (np.ascontiguousarray(squashed.transpose(1, 0, 2)), 90.0)):
        m = analyze(im)
        assert m.found and abs(m.n_radial - truth["n_radial"]) <= 1
        assert m.n_rings == truth["n_rings"] == 3
        # The long semi-axes are the rings' radii (the pane's scale across the squash).
        np.testing.assert_allclose(m.ring_radii_px, truth["ring_radii_px"], rtol=0.04)
        assert abs(m.ring_axis_ratio - 0.65) <= 0.03
        assert abs((m.ring_axis_deg - deg + 90) % 180 - 90) <= 5
        rec = m.to_dict()
        assert rec["ring_axis_ratio"] == m.ring_axis_ratio and rec["ring_axis_deg"] is not None
    # On circles alone, the band round each radius misses a ring.
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(count_mod, "SQUASH_GAIN", float("inf"))
        assert analyze(squashed).n_rings < 3
    # Seen square on: circles.
    m = analyze(img)
    assert m.n_rings == 3 and m.ring_axis_ratio == 1.0 and m.ring_axis_deg == 0.0
    assert analyze(squashed, center=truth["center_xy"] * np.array([416 / 640, 1])).n_rings == 3


def test_single_crack_counts_from_a_given_centre():
    pat = handmade_star(1, n_radial=1, n_rings=0)
    img, truth = render_photo(pat, seed=5, level="easy", size=(480, 640))
    m = analyze(img, center=truth["center_xy"])
    assert m.found and m.n_radial == truth["n_radial"] == 1


def test_crack_width_is_the_drawn_width(easy):
    # The full width at half depth across the cracks, against the widths the renderer drew
    # (the crack mask's width, used before, was about twice them).
    img, truth = easy
    m = analyze(img)
    drawn = float(np.mean(truth["widths_px"]))
    assert 0.6 * drawn < m.crack_width_px < 1.4 * drawn, (m.crack_width_px, drawn)


def _dicing_grid(seed: int) -> np.ndarray:
    """A dicing grid, 480 x 640: lines 12 px apart (1 px, 90 on 200), each end a little off."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.full((480, 640), 200, np.uint8)
    for x in range(0, 640, 12):
        cv2.line(img, (x + int(rng.integers(-2, 3)), 0), (x + int(rng.integers(-2, 3)), 479), 90,
                 1, cv2.LINE_AA)
    for y in range(0, 480, 12):
        cv2.line(img, (0, y + int(rng.integers(-2, 3))), (639, y + int(rng.integers(-2, 3))), 90,
                 1, cv2.LINE_AA)
    return img


def test_dicing_square_stays_on_the_fragmented_glass():
    # A dicing grid (12 px cells, 1 mm per px) with a bare patch where the fragments fell out:
    # the fewest-fragments square must not be taken in the hole (it would count about 2).
    img = _dicing_grid(0)
    img[150:330, 380:560] = 200
    m = analyze(img, pixel_scale=1000.0, center=(100, 100))
    x, y, w, h = m.dicing["square_xywh_px"]
    overlap = max(0, min(x + w, 560) - max(x, 380)) * max(0, min(y + h, 330) - max(y, 150))
    assert overlap < 0.15 * w * h
    assert m.dicing["count"] >= 10
    assert not any("impact was not located" in msg for msg in m.warnings)
    # A grid has no impact to find: the count is still made, and says the 100 mm round the
    # impact could not be kept out of it.
    m = analyze(img, pixel_scale=1000.0)
    assert not m.found and m.dicing["count"] >= 10
    assert any("impact was not located" in msg and "--center" in msg for msg in m.warnings)


def test_dicing_square_is_not_taken_over_a_patch_left_out():
    # A dicing grid (12 px cells, 1 mm per px) with a narrow patch whose cracks did not show:
    # too bare to be a fragment (no cracks near its middle), too narrow to make the square's
    # surroundings bare. Its fragments go uncounted, so a square over it would count fewest.
    img = _dicing_grid(1)
    img[300:340, 420:442] = 200
    m = analyze(img, pixel_scale=1000.0, center=(100, 100), keep_debug=True)
    x, y, w, h = m.dicing["square_xywh_px"]
    overlap = max(0, min(x + w, 442) - max(x, 420)) * max(0, min(y + h, 340) - max(y, 300))
    assert overlap < 0.02 * w * h, (x, y, overlap)
    labels = m.debug["fragments"]["labels"]
    s = m.working_scale
    r0, r1, c0, c1 = (int(round(v * s)) for v in (305, 335, 425, 437))
    assert (labels[r0:r1, c0:c1] == 0).all()  # the patch is left out, not counted


def test_fragments_are_cut_at_necks_only():
    # A long fragment of constant width at a slant stays whole (its distance ridge wobbles a
    # pixel as it crosses the grid); two fragments met through a gap in the crack between
    # them are cut apart at the neck.
    import cv2

    from glassfrac.photo._tempered import _split_necks

    def regions(free):
        return cv2.connectedComponents(_split_necks(free), connectivity=4)[0] - 1

    strip = np.zeros((60, 200), np.uint8)
    cv2.line(strip, (10, 20), (190, 35), 1, 8)
    assert regions(strip) == 1
    pair = np.zeros((60, 200), np.uint8)
    cv2.rectangle(pair, (20, 15), (80, 45), 1, -1)
    cv2.rectangle(pair, (84, 15), (150, 45), 1, -1)
    cv2.rectangle(pair, (80, 27), (84, 31), 1, -1)  # the gap: a 5 px neck between 31 px sides
    assert regions(pair) == 2
    # A fragment narrowing gently (a wedge) is not cut.
    wedge = np.zeros((60, 200), np.uint8)
    cv2.fillPoly(wedge, [np.array([[10, 10], [190, 22], [190, 38], [10, 50]], np.int32)], 1)
    assert regions(wedge) == 1
    # A sliver a pixel wide touching a fragment only at a corner is kept, not dropped.
    corner = np.zeros((60, 200), np.uint8)
    cv2.rectangle(corner, (20, 15), (80, 45), 1, -1)
    corner[46, 81:120] = 1
    assert regions(corner) == 2


def test_fragments_are_not_cut_into_strips_along_the_pixel_grid(monkeypatch):
    # Threshold pixels off the ridge map have no crack direction. Closed as if horizontal (the
    # angle of a zero vector), they cut the fragments of a rendered hard pane into thin
    # horizontal strips: 370 regions 3 px high and twice as wide, against 3 as narrow and tall.
    import cv2

    import glassfrac.photo._tempered as T
    from glassfrac.photo.synth import render_dicing

    seen = {}
    split = T._split_necks
    monkeypatch.setattr(T, "_split_necks", lambda free: seen.setdefault("free", split(free)))
    img, t = render_dicing(seed=964641, level="hard")
    analyze(img, pixel_scale=t["px_per_mm"] * 1000.0)
    _, _, st, _ = cv2.connectedComponentsWithStats(seen["free"], connectivity=4)
    w, h, big = st[1:, 2], st[1:, 3], st[1:, 4] >= 9
    flat = int(((h <= 3) & (w >= 2 * h) & big).sum())
    tall = int(((w <= 3) & (h >= 2 * w) & big).sum())
    assert flat <= 3 * tall + 20, (flat, tall)


@pytest.mark.parametrize("seed", [7990110, 7990104])
def test_dicing_cracks_are_told_from_the_glass_between_them(monkeypatch, seed):
    # Two rendered hard panes, dark cracks on a light box, whose crack maps keep both
    # polarities: the strips of glass between the cracks are light ridges. On 7990110 most of
    # the map was light, and the fragments were cut out of the crack lines; on 7990104 the
    # light ridges' centre lines cut the long fragments in two. In the true fewest-fragments
    # square they were counted 79 (truth 57) and 61.5 (38.5).
    from scipy import ndimage

    import glassfrac.photo._tempered as T
    from glassfrac.photo.synth import render_dicing

    seen = {}
    lines = T._crack_lines
    monkeypatch.setattr(T, "_crack_lines", lambda g8: seen.setdefault("lines", lines(g8)))
    img, t = render_dicing(seed=seed, level="hard")
    assert t["cracks"] == "dark"
    m = analyze(img, pixel_scale=t["px_per_mm"] * 1000.0, keep_debug=True)
    assert seen["lines"][1] is False  # not light
    labels = m.debug["fragments"]["labels"]
    assert m.debug["crack_map"].scale == 1.0
    x, y, side, _ = (int(round(v)) for v in t["dicing_square_xywh_px"])
    boxes = ndimage.find_objects(labels)
    count = 0.0
    for i in np.unique(labels[y:y + side, x:x + side]):
        if i > 0:
            rows, cols = boxes[i - 1]
            whole = min(rows.start - y, cols.start - x, y + side - rows.stop,
                        x + side - cols.stop) >= 0
            count += 1.0 if whole else 0.5
    assert count == pytest.approx(t["dicing_count"], rel=0.3)


def _fragment_block(shape, box, cell: int = 10) -> np.ndarray:
    """True on square fragments ``cell`` px apart (a 1 px crack between them) in ``box``
    (x0, y0, x1, y1), the pane of a mask ``shape`` (rows, cols)."""
    on = np.zeros(shape, bool)
    x0, y0, x1, y1 = box
    on[y0:y1, x0:x1] = True
    on[y0:y1, x0:x1][::cell] = False
    on[y0:y1, x0:x1][:, ::cell] = False
    return on


def test_pane_box_leaves_out_the_fringe_around_the_pane():
    from glassfrac.photo._tempered import _pane_box

    box = (50, 60, 600, 400)
    pane = _fragment_block((480, 660), box)
    got = _pane_box(pane)  # nothing around it: the box of its fragments
    assert max(abs(a - b) for a, b in zip(got, box)) <= 1, got
    # Regions scattered over the table around it, parted from it by the pane's edge line (4 px
    # where nothing is covered): left out.
    rng = np.random.default_rng(0)
    fringe = np.zeros_like(pane)
    for x, y in rng.uniform([10, 10], [650, 470], (4000, 2)).astype(int):
        fringe[y:y + 4, x:x + 5] = True
    gap = np.zeros_like(pane)
    gap[box[1] - 4:box[3] + 4, box[0] - 4:box[2] + 4] = True
    fringe &= ~gap
    assert 0.15 < fringe.sum() / (~gap).sum() < 0.5  # a sixth to a half of the table covered
    got = _pane_box(pane | fringe)
    assert max(abs(a - b) for a, b in zip(got, box)) <= 1, got
    # A crack line along the pane's edge, inside it, is not taken for the edge.
    lined = pane.copy()
    lined[:, 80:82] = False
    lined[90:92, :] = False
    got = _pane_box(lined)
    assert max(abs(a - b) for a, b in zip(got, box)) <= 1, got


def test_dicing_edge_band_is_kept_from_the_pane_not_the_fringe():
    # A rendered hard pane on a dark table: the line threshold cuts the noise just outside
    # the pane into regions among enough cracks to pass for fragments. Taken for glass, they
    # moved the pane's box 20-40 mm out, and with it the 25 mm band along its edges that
    # EN 12150-1 keeps out (this pane: 90 px at the top), where the square was then taken.
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=964680, level="hard")
    m = analyze(img, pixel_scale=t["px_per_mm"] * 1000.0, keep_debug=True)
    keep = m.debug["fragments"]
    s = m.working_scale
    x, y, w, h = t["pane_xywh_px"]
    e = 25 * t["px_per_mm"]
    searched = np.array(keep["searched"]) / s
    assert np.abs(searched - [x + e, y + e, x + w - e, y + h - e]).max() < 8, searched
    pane = m.dicing["pane_xyxy_px"]  # the record gives the pane's box as found
    assert np.abs(np.subtract(pane, [x, y, x + w, y + h])).max() < 8, pane
    rows, cols = np.nonzero(keep["labels"])
    # (a fragment along the edge may take in a few pixels of the fringe)
    assert cols.min() / s >= x - 5 and cols.max() / s <= x + w + 5
    assert rows.min() / s >= y - 5 and rows.max() / s <= y + h + 5


@pytest.mark.parametrize("seed", [964676, 964677])  # dark cracks, light cracks
def test_pane_box_follows_the_ground_edge_over_a_mottled_table(seed):
    # A pane on a mottled table (paper, cloth), its ground edge a dark band: the table is cut
    # into regions as densely as the glass, so the fragments' cover does not part them
    # (30-55 px off without the edge line); the straight ground edge does.
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=seed, level="medium", size=(384, 512),
                           overrides={"table": "textured"})
    m = analyze(img, pixel_scale=t["px_per_mm"] * 1000.0, keep_debug=True)
    x, y, w, h = t["pane_xywh_px"]
    pane = m.dicing["pane_xyxy_px"]
    assert np.abs(np.subtract(pane, [x, y, x + w, y + h])).max() < 4, pane
    rows, cols = np.nonzero(m.debug["fragments"]["labels"])
    s = m.working_scale
    assert cols.min() / s >= x - 5 and cols.max() / s <= x + w + 5
    assert rows.min() / s >= y - 5 and rows.max() / s <= y + h + 5


@pytest.mark.parametrize("seed, level, table, off", [
    # a plain table: a straight crack line 121 px inside the glass, where the fragments'
    # cover dips, was taken for the ground edge; with a bare strip round the pane it is not
    # looked for
    (7990259, "medium", "plain", 8),
    # a mottled table: the regions that touch the photo's border are left out, so the cover
    # is low along it and a mottle line there was taken for the edge (69 px off); the edge
    # (a step from the dark cloth to the table) lies beyond the covered fringe
    (7990280, "medium", "textured", 5),
])
def test_the_ground_edge_is_looked_for_beyond_the_fringe_only(seed, level, table, off):
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=seed, level=level, overrides={"table": table})
    m = analyze(img, pixel_scale=t["px_per_mm"] * 1000.0)
    x, y, w, h = t["pane_xywh_px"]
    pane = m.dicing["pane_xyxy_px"]
    assert np.abs(np.subtract(pane, [x, y, x + w, y + h])).max() < off, pane
    assert m.fragments["pane_at_border"] == []
    assert not any("--pane" in w for w in m.warnings)


@pytest.fixture(scope="module")
def fringed_pane():
    """A rendered pane on a mottled table whose fringe above the pane is wider than the edge
    is looked for in (a fifth of the box), analysed with its pixel scale."""
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=7990309, level="medium", overrides={"table": "textured"})
    return img, t, analyze(img, pixel_scale=t["px_per_mm"] * 1000.0)


def test_fragments_that_run_to_the_border_are_flagged(fringed_pane):
    # The pane's box takes the fringe in, and the record and a warning say so.
    _, _, m = fringed_pane
    assert "top" in m.fragments["pane_at_border"]
    assert any("run to the photo's" in w and "--pane X0,Y0,X1,Y1" in w for w in m.warnings)


def test_a_pane_given_is_where_the_fragments_are_counted(fringed_pane):
    # Found, the pane's box runs onto the table (the fringe). Given, the pane is where the
    # fragments are kept and the square searched for, 25 mm inside it.
    img, t, found = fringed_pane
    x, y, w, h = t["pane_xywh_px"]
    box = (x, y, x + w, y + h)
    scale = t["px_per_mm"] * 1000.0
    assert not found.pane_given
    assert np.abs(np.subtract(found.dicing["pane_xyxy_px"], box)).max() > 100  # the table's in
    m = analyze(img, pixel_scale=scale, pane=box, keep_debug=True)
    assert m.pane_given and m.to_dict()["pane_given"] is True
    assert np.allclose(m.dicing["pane_xyxy_px"], box)
    keep, s = m.debug["fragments"], m.working_scale
    e = 25 * t["px_per_mm"]
    assert np.abs(np.array(keep["searched"]) / s - [x + e, y + e, x + w - e, y + h - e]).max() < 2
    rows, cols = np.nonzero(keep["labels"])
    assert cols.min() / s >= x - 5 and cols.max() / s <= x + w + 5
    assert rows.min() / s >= y - 5 and rows.max() / s <= y + h + 5
    from glassfrac.photo._overlay import SEARCHED, render_overlay

    pic = render_overlay(m).astype(int)  # the gray outline where the pane was given
    x0, y0, x1, y1 = (int(round(v * s)) for v in box)
    rim = np.concatenate([pic[y0, x0:x1], pic[y1 - 1, x0:x1], pic[y0:y1, x0], pic[y0:y1, x1 - 1]])
    assert (np.abs(rim - SEARCHED).max(-1) <= 40).mean() > 0.9
    # Without a pixel scale, the fragments are still counted in the pane given.
    bare = analyze(img, pane=box)
    assert bare.dicing is None and bare.fragments["count"] == m.fragments["count"]


@pytest.mark.parametrize("pane, match", [
    ((10, 20, 30), "four numbers"),
    (("a", 1, 2, 3), "four numbers"),
    ((0, 0, float("nan"), 50), "finite"),
    ((50, 10, 40, 100), "x0 < x1"),
    ((0, 0, 100, 10_000), "not a box inside"),
    ((-1, 0, 100, 100), "not a box inside"),
])
def test_a_bad_pane_is_refused(easy, pane, match):
    img, _ = easy
    with pytest.raises(GlassfracError, match=match):
        analyze(img, pane=pane)


@pytest.fixture(scope="module", params=["dark", "light"])
def tempered_pane(request):
    """A rendered tempered pane with known fragments (synth.render_dicing), its cracks darker
    than the glass on a light box or lighter on a dark cloth, analysed with its pixel scale
    and the impact not given (the working maps kept for the overlay)."""
    from glassfrac.photo.synth import render_dicing

    img, t = render_dicing(seed=964662, level="medium", overrides={"polarity": request.param})
    assert t["cracks"] == request.param
    return img, t, analyze(img, pixel_scale=t["px_per_mm"] * 1000.0, keep_debug=True)


def test_dicing_count_of_a_rendered_tempered_pane(tempered_pane):
    """The square counted lies 100 mm from the impact the analysis found (EN 12150-1), the
    count in it is near the true count there, and the count near the true fewest-fragments
    count."""
    from glassfrac.photo.synth import truth_dicing_count

    img, t, m = tempered_pane
    assert m.dicing["count"] == m.dicing["whole"] + m.dicing["cut"] / 2
    x, y, side, _ = m.dicing["square_xywh_px"]
    cx, cy = t["center_xy"]
    near = np.hypot(np.clip(cx, x, x + side) - cx, np.clip(cy, y, y + side) - cy)
    assert near >= 100 * t["px_per_mm"] - 5
    there = truth_dicing_count(t, m.dicing["square_xywh_px"])
    assert m.dicing["count"] == pytest.approx(there, rel=0.25)
    assert m.dicing["count"] == pytest.approx(t["dicing_count"], rel=0.3)
    assert m.fragments["count"] == pytest.approx(t["n_fragments"], rel=0.4)


def test_overlay_of_a_tempered_pane_shows_what_the_dicing_count_counted(tempered_pane):
    # The square outlined in white where the record puts it, the fragments wholly in it green
    # and those its edge cuts yellow (as many as the record counts), the 100 mm round the
    # impact pink, the other fragments each tinted, and the count in the caption below.
    from glassfrac.photo._overlay import EXCLUDED, SEARCHED, SQUARE, render_overlay

    _, _, m = tempered_pane
    pic = render_overlay(m).astype(int)
    keep = m.debug["fragments"]
    assert (len(keep["whole"]), len(keep["cut"])) == (m.dicing["whole"], m.dicing["cut"])
    s = m.working_scale
    x0, y0, x1, y1 = keep["square"]
    x, y, side, _ = m.dicing["square_xywh_px"]
    assert abs(x0 - x * s) <= 1 and abs(y0 - y * s) <= 1 and abs(x1 - x0 - side * s) <= 1
    edge = np.concatenate([pic[y0 - 1, x0:x1], pic[y1, x0:x1], pic[y0:y1, x0 - 1], pic[y0:y1, x1]])
    assert (np.abs(edge - SQUARE).max(-1) <= 40).mean() > 0.9
    labels = keep["labels"]
    for ids, hue in ((keep["whole"], "green"), (keep["cut"], "yellow")):
        rgb = pic[:labels.shape[0]][np.isin(labels, ids)]
        r, g, b = np.median(rgb, axis=0)
        assert g > b + 60 and (g > r + 60 if hue == "green" else r > b + 60), (hue, r, g, b)
    others = pic[:labels.shape[0]][(labels > 0) & ~np.isin(labels, np.r_[keep["whole"], keep["cut"]])]
    assert others.std(axis=0).min() > 20  # tinted apart, not one colour
    assert (np.abs(pic - EXCLUDED).max(-1) <= 40).sum() > 100
    # The pane's box as found, outlined in gray where the record puts it.
    x0, y0, x1, y1 = keep["pane"]
    assert np.abs(np.subtract(keep["pane"], np.array(m.dicing["pane_xyxy_px"]) * s)).max() <= 1
    rim = np.concatenate([pic[y0, x0:x1], pic[y1 - 1, x0:x1], pic[y0:y1, x0], pic[y0:y1, x1 - 1]])
    assert (np.abs(rim - SEARCHED).max(-1) <= 40).mean() > 0.9
    band = pic[labels.shape[0]:]
    assert band.shape[0] > 40 and (band.min(-1) > 200).sum() > 100


def test_faint_cracks_locate_the_impact_among_strong_scene_lines():
    """Twelve faint cracks (a 1-px line 16 % darker, blurred: below the high threshold that
    seeds the crack mask) and ten strong straight scene lines that do not meet at the impact.
    The skeleton holds little more than the scene lines, so the centre voted by it is far off;
    the ridge crests above the low threshold hold the faint cracks and find the impact."""
    import cv2

    from glassfrac.photo._center import find_center
    from glassfrac.photo._cracks import crack_map

    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        img = np.full((480, 640), 150.0)
        c = np.array([350.0, 230.0])
        _wiggly_star(img, c, np.linspace(0, 2 * np.pi, 12, endpoint=False) + 0.3,
                     np.linspace(15, 320, 60), rng, 126.0, thickness=1, shift=4)
        for _ in range(10):
            p = rng.uniform([0, 0], [640, 480])
            b = rng.uniform(0, np.pi)
            q = p + rng.uniform(60, 140) * np.array([np.cos(b), np.sin(b)])
            cv2.line(img, tuple(int(v) for v in p), tuple(int(v) for v in q), 110.0, 2,
                     cv2.LINE_AA)
        img = cv2.GaussianBlur(img, (0, 0), 0.7)
        img = (img + rng.normal(0, 2.0, img.shape)).clip(0, 255) / 255.0
        cm = crack_map(img.astype(np.float32))
        from_skeleton = find_center(cm.skeleton, cm.ux, cm.uy)
        from_crests = find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton)
        assert np.hypot(*(np.subtract(from_skeleton.xy, c))) > 50
        assert np.hypot(*(np.subtract(from_crests.xy, c))) < 4


def test_wide_cracks_are_counted_at_a_lower_resolution():
    # A close-up: cracks drawn 9-12 px wide, which the fine ridge scales see as pairs of edges
    # at the default working resolution; analysed again where they are about 3 px wide.
    from glassfrac.photo.synth import truth_crossings

    pat = handmade_star(1, n_radial=12, n_rings=1)
    img, truth = render_photo(pat, seed=1, level="easy", overrides={"width": (9.0, 12.0)})
    for center in (None, truth["center_xy"]):
        m = analyze(img, center=center)
        assert m.found and m.working_scale < 0.5, (m.reason, m.working_scale)
        assert abs(m.n_radial - truth_crossings(truth, m.count_radius_px)) <= 1
        assert m.crack_width_px > 7
    # At the resolution asked for, the same photo is not counted right: the second look is
    # what counts it.
    m = analyze(img, max_side=1024)
    assert m.working_scale == 1.0
    assert not m.found or abs(m.n_radial - truth_crossings(truth, m.count_radius_px)) > 1


@pytest.mark.parametrize("seed, level", [(3, "medium"), (4, "easy")])
def test_a_photo_reduced_to_300_px_keeps_its_faint_rings(monkeypatch, seed, level):
    # A copy of a photo reduced for a web page: its rings are thinner than a pixel now. It is
    # analysed enlarged to the working resolution the analysis's lengths were set at
    # (MIN_SIDE); at its own size (enlarged to 640 px only, as before), a ring is lost.
    import cv2

    from glassfrac.photo import _cracks as cracks
    from glassfrac.photo.synth import truth_crossings

    img, truth = render_photo(handmade_star(seed, n_radial=12, n_rings=2), seed=seed,
                              level=level)
    small = cv2.resize(img, (400, 300), interpolation=cv2.INTER_AREA)
    m = analyze(small)
    assert m.found, m.reason
    assert m.working_scale == pytest.approx(cracks.MIN_SIDE / 400)
    assert m.n_radial == truth_crossings(truth, m.count_radius_px * 1024 / 400) == 12
    assert m.n_rings == truth["n_rings"] == 2
    monkeypatch.setattr(cracks, "MIN_SIDE", 640)
    assert analyze(small).n_rings < 2


def test_the_working_resolution_is_between_min_side_and_max_side():
    from glassfrac.photo._cracks import MAX_SIDE, MIN_SIDE, working_gray

    rng = np.random.default_rng(0)
    for shape in ((300, 400), (1500, 2000), (1024, 700)):
        gray = rng.random(shape, dtype=np.float32)
        work, scale = working_gray(gray)
        assert max(work.shape) == MAX_SIDE == MIN_SIDE and scale == pytest.approx(1024 / max(shape))
    # A lower max_side (the second look at wide cracks) is not enlarged past.
    work, scale = working_gray(rng.random((300, 400), dtype=np.float32), max_side=350)
    assert work.shape == (262, 350)
    work, scale = working_gray(rng.random((300, 400), dtype=np.float32), max_side=600)
    assert work.shape == (450, 600)


def test_no_second_look_for_wide_cracks_where_the_first_sees_no_star(monkeypatch):
    # scikit-image's brick wall: its mortar lines measure wider than WIDE_PX, but only about a
    # quarter of its crack pieces point at the best centre, and the second look keeps a star
    # only where WIDE_SUPPORT (0.75) do. It is skipped, and taken, it changes nothing.
    import skimage.data

    import glassfrac.photo._analyze as analyze_mod

    looks = []
    real = analyze_mod._analyze

    def spy(image, **kw):
        looks.append(kw["max_side"])
        return real(image, **kw)

    monkeypatch.setattr(analyze_mod, "_analyze", spy)
    img = skimage.data.brick()
    m = analyze(img)
    assert not m.found and looks == [None]
    assert m.crack_width_px * m.working_scale > analyze_mod.WIDE_PX
    assert m.tried["center_support"] < analyze_mod.WIDE_FIRST_SUPPORT
    monkeypatch.setattr(analyze_mod, "WIDE_FIRST_SUPPORT", 0.0)
    looks.clear()
    again = analyze(img)
    assert looks[0] is None and looks[1] is not None  # the second look ran...
    first, second = m.to_dict(), again.to_dict()
    first.pop("seconds"), second.pop("seconds")
    assert first == second  # ...in vain


# A smooth background behind text, boxes and a watermark: their strong edges keep the crack
# map's floor and the count's relative bars up, while the cracks are drawn at 9-12 % of the
# light.
_QUIET = {"background": ("gradient",), "text": 3, "boxes": 2, "watermark": True}


def test_faint_cracks_on_a_quiet_background_are_counted_with_a_lower_floor(monkeypatch):
    import glassfrac.photo._analyze as analyze_mod
    from glassfrac.photo.synth import truth_crossings

    pat = handmade_star(1, n_radial=12, n_rings=1)
    img, truth = render_photo(pat, seed=1, level="easy", size=(480, 640),
                              overrides={**_QUIET, "contrast": (0.09, 0.12)})
    m = analyze(img)
    assert m.found, m.reason
    assert abs(m.n_radial - truth_crossings(truth, m.count_radius_px)) <= 1
    assert np.hypot(*np.subtract(m.center_xy, truth["center_xy"])) < 10
    assert any("faint cracks" in w for w in m.warnings)
    # At the usual floor no star is found: the second look is what counts it.
    monkeypatch.setattr(analyze_mod, "FAINT_QUIET", 0.0)
    assert not analyze(img).found


def test_the_lower_floor_also_serves_a_given_centre(monkeypatch):
    # Faint cracks (7-9 % of the light) on a smooth gradient: found and counted without the
    # centre, they were "no cracks found" with it given, as the second look did not run.
    import glassfrac.photo._analyze as analyze_mod
    from glassfrac.photo.synth import truth_crossings

    pat = handmade_star(1, n_radial=12, n_rings=1)
    img, truth = render_photo(pat, seed=1, level="easy", size=(480, 640),
                              overrides={"background": ("gradient",), "contrast": (0.07, 0.09)})
    m = analyze(img, center=truth["center_xy"])
    assert m.found, m.reason
    assert m.n_radial == truth_crossings(truth, m.count_radius_px)
    assert any("faint cracks" in w for w in m.warnings)
    # Fainter (5-7 %), the second look's skeleton holds 1 of the 12 (this was "no answer"),
    # but the crests and the paths along them agree on 12 (see the note above
    # _count.PATH_CAP), with the centre given or found; fainter still (4-5 %), the crack map
    # is empty: no answer rather than a made-up count.
    for contrast, found in (((0.05, 0.07), True), ((0.04, 0.05), False)):
        fainter, t = render_photo(pat, seed=1, level="easy", size=(480, 640),
                                  overrides={"background": ("gradient",), "contrast": contrast})
        for center in (t["center_xy"], None):
            m = analyze(fainter, center=center)
            assert m.found is found, (contrast, center, m.reason)
            if found:
                assert m.n_radial == truth_crossings(t, m.count_radius_px) == 12
                assert any("faint cracks" in w for w in m.warnings)
            else:
                assert m.n_radial is None and m.reason
    monkeypatch.setattr(analyze_mod, "FAINT_QUIET", 0.0)
    assert not analyze(img, center=truth["center_xy"]).found


@pytest.mark.parametrize("seed", [1, 5])
def test_the_lower_floor_makes_no_star_of_text_and_boxes(seed):
    # The same photos with no cracks drawn (nor crushed glass, flakes or glints): quiet, and
    # analysed again at the lower floor, where a box corner under the watermark (seed 1) once
    # passed as a star of 3.
    pat = handmade_star(seed, n_radial=12, n_rings=1)
    img, _ = render_photo(pat, seed=seed, level="easy", size=(480, 640),
                          overrides={**_QUIET, "contrast": (0.0, 0.0), "crushed": (0.0, 0.0),
                                     "flakes": 0, "glints": 0})
    m = analyze(img)
    assert not m.found
    assert m.reason and m.n_radial is None


def test_a_second_crack_map_from_reused_responses_is_the_same_map():
    # The second look at a quiet photo thresholds the first look's filter responses again.
    from glassfrac.photo._cracks import crack_map, working_gray
    from glassfrac.photo._load import to_gray

    img, _ = render_photo(handmade_star(1, n_radial=12, n_rings=1), seed=1, level="easy",
                          size=(240, 320), overrides={**_QUIET, "contrast": (0.09, 0.12)})
    gray, scale = working_gray(to_gray(img))
    first = crack_map(gray, scale=scale)
    fresh = crack_map(gray, scale=scale, floor=0.02)
    reused = crack_map(gray, scale=scale, floor=0.02, responses=first.responses)
    assert fresh.threshold == reused.threshold and fresh.threshold[0] < first.threshold[0]
    for name in ("ridge", "mask", "skeleton", "crests", "texture", "polarity"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(reused, name), err_msg=name)


def test_the_ridge_filter_hessian_is_scikit_images_to_rounding():
    # _scale_hessian smooths with OpenCV instead of SciPy (4-15 times as fast); it must stay
    # the Hessian scikit-image computes, borders included, at every scale the map uses.
    from skimage.feature import hessian_matrix

    from glassfrac.photo._cracks import _normalise, _scale_hessian, working_gray
    from glassfrac.photo._load import to_gray

    img, _ = render_photo(handmade_star(2, n_radial=10, n_rings=1), seed=4, level="hard",
                          size=(200, 260))
    norm, _ = _normalise(working_gray(to_gray(img))[0])
    for s in (1.0, 1.8, 3.0):
        exact = hessian_matrix(norm.astype(np.float64), s, mode="reflect", order="rc",
                               use_gaussian_derivatives=False)
        ours = _scale_hessian(norm, s)[:3]
        theirs = hessian_matrix(norm, s, mode="reflect", order="rc",
                                use_gaussian_derivatives=False)
        for o, t, e in zip(ours, theirs, exact, strict=True):
            assert o.dtype == np.float32 and o.shape == norm.shape
            scale = float(np.abs(e).max())
            # float32 rounding, as scikit-image's own float32 result (OpenCV's other reflect
            # border, or the kernel cut at 3 sigma, fail this)
            assert np.abs(t - e).max() <= 1e-5 * scale
            assert np.abs(o - e).max() <= 1e-5 * scale


def test_half_angle_is_cos_and_sin_of_half_arctan2():
    from glassfrac.photo._cracks import _half_angle

    rng = np.random.default_rng(3)
    a, b = (rng.normal(size=4000) * 10.0 ** rng.integers(-6, 3, 4000) for _ in range(2))
    # the axes, with both signs of zero, and the tiniest slopes off them
    a[:6] = [1.0, -1.0, -1.0, 2.0, -3.0, 0.0]
    b[:6] = [0.0, 0.0, -0.0, -1e-30, 1e-30, 5.0]
    a, b = a.astype(np.float32), b.astype(np.float32)
    c, s = _half_angle(a, b)
    phi = 0.5 * np.arctan2(b.astype(np.float64), a.astype(np.float64))
    assert c.dtype == s.dtype == np.float32
    np.testing.assert_allclose(c, np.cos(phi), rtol=0, atol=3e-7)
    np.testing.assert_allclose(s, np.sin(phi), rtol=0, atol=3e-7)
    assert s[1] == 1.0 and s[2] == -1.0 and c[1] == c[2] == 0.0  # 0.5 * (+-180 deg)
    # The origin, whatever the signs of its zeros: no direction, taken as phi = 0.
    zeros = np.array([0.0, -0.0, 0.0, -0.0], np.float32)
    c, s = _half_angle(zeros, zeros[[0, 0, 1, 1]])
    assert list(c) == [1.0] * 4 and not s.any()


def test_select_is_np_where_bit_for_bit():
    # select replaces np.where on the crack map's images: it must give the very same bits,
    # signed zeros, infinities and NaNs included, for floats and the int8 polarity.
    from glassfrac.photo._cracks import select

    rng = np.random.default_rng(5)
    cond = rng.random((64, 80)) < 0.4
    a = rng.normal(size=cond.shape).astype(np.float32)
    b = rng.normal(size=cond.shape).astype(np.float32)
    a.flat[:4] = [-0.0, np.inf, -np.inf, np.nan]
    b.flat[4:8] = [-0.0, np.nan, 0.0, -np.inf]
    i, j = (rng.integers(-128, 128, cond.shape, dtype=np.int8) for _ in range(2))
    for x, y in ((a, b), (i, j), (a[:, ::2], b[:, ::2])):
        c = cond[:, : x.shape[1]]
        got, want = select(c, x, y), np.where(c, x, y)
        assert got.dtype == want.dtype and got.shape == want.shape
        assert got.tobytes() == want.tobytes()
        assert select(c, x).tobytes() == np.where(c, x, np.zeros_like(x)).tobytes()
    with pytest.raises(TypeError):
        select(cond, a, b.astype(np.float64))


def test_hysteresis_is_scikit_images():
    from skimage.filters import apply_hysteresis_threshold

    from glassfrac.photo._cracks import _hysteresis

    rng = np.random.default_rng(6)
    img = cv2_blur(rng.random((120, 150)).astype(np.float32))
    for low, high in ((0.45, 0.55), (0.5, 0.5), (0.6, 0.5), (0.0, 0.58), (0.3, 2.0)):
        np.testing.assert_array_equal(_hysteresis(img, low, high),
                                      apply_hysteresis_threshold(img, low, high))
    # neighbours across the diagonal are not connected
    img = np.zeros((8, 8), np.float32)
    img[2, 2], img[3, 3], img[2, 3] = 1.0, 0.5, 0.0
    assert _hysteresis(img, 0.4, 0.8).sum() == 1


def cv2_blur(a):
    import cv2

    return cv2.GaussianBlur(a, (0, 0), 2.0)


def test_crests_at_a_higher_floor_are_read_off_the_lowest_floors():
    # The count reads the crests of its circles at three floors off one search at the lowest:
    # at each floor they must be those a search at that floor finds.
    from scipy.signal import find_peaks

    from glassfrac.photo._count import CREST_HEIGHT, CREST_SEP, _crest_candidates

    rng = np.random.default_rng(7)
    pol = cv2_blur(rng.random((720, 40)).astype(np.float32) ** 4) * 4.0
    lo_c, hi_c, base = 10, 30, 0.05
    cands = _crest_candidates(pol, lo_c, hi_c, base)
    pad = pol.shape[0] // 8
    for floor in (base, 1.3 * base, 2.0 * base, 4.0 * base):
        for (pk, hts, prom, rows_per_px), c in zip(cands, range(lo_c, hi_c + 1), strict=True):
            ext = np.concatenate((pol[-pad:, c], pol[:, c], pol[:pad, c]))
            want, _ = find_peaks(ext, height=CREST_HEIGHT * floor, prominence=0.5 * floor,
                                 distance=max(1, int(round(CREST_SEP * rows_per_px))))
            sel = (hts >= CREST_HEIGHT * floor) & (prom >= 0.5 * floor)
            np.testing.assert_array_equal(pk[sel], want - pad)
            assert sel.sum() > 2


def test_the_analysis_runs_blas_on_one_thread(monkeypatch, easy):
    # Its small matrix products gain nothing from BLAS threads, which spin on the cores the
    # analysis' own threads need: all of it runs with BLAS on one thread, and the process's
    # limits come back after.
    import glassfrac.photo._analyze as analyze_mod
    import glassfrac.photo._pool as pool

    def blas():
        return [m["num_threads"] for m in pool._controller().info() if m["user_api"] == "blas"]

    seen = []
    real = analyze_mod.to_gray

    def spy(image):
        seen.append(blas())
        return real(image)

    before = blas()
    monkeypatch.setattr(analyze_mod, "to_gray", spy)
    analyze(easy[0])
    assert seen and all(n == 1 for n in seen[0]) and len(seen[0]) >= 2
    assert blas() == before


_BLAS_ORDER = """
import threading
import glassfrac.photo._pool as pool

def blas():
    return [m["num_threads"] for m in pool._controller().info() if m["user_api"] == "blas"]

before = blas()
entered, leave, left = threading.Event(), threading.Event(), threading.Event()

def first():
    with pool.one_blas_thread():
        entered.set()
        leave.wait(timeout=10)
    left.set()

other = threading.Thread(target=first)
other.start()
assert entered.wait(timeout=10)
with pool.one_blas_thread():  # second in, first out
    leave.set()
    assert left.wait(timeout=10)
    inside = blas()
other.join()
print(before, inside, blas())
assert all(n == 1 for n in inside), "limit lifted while a thread was inside"
assert blas() == before, "limits not put back"
"""


def test_analyses_in_threads_put_the_blas_threads_back():
    # `glassfrac analyze --workers N` runs analyses in threads, each limiting BLAS to one
    # thread (see test_the_analysis_runs_blas_on_one_thread). The limit must hold while any is inside, and the
    # process's own limits come back when the last leaves: each restoring what it found, the
    # first to leave lifted the limit under the others, and the last left 1 for good. (In a
    # fresh process: after OpenBLAS has run in threads, a limit set on one thread does not
    # always show on another.)
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _BLAS_ORDER], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_threads_give_the_same_answer_as_one(monkeypatch, easy):
    # The filter scales (in strips of rows) and the centre's candidate scores run in threads
    # (glassfrac.photo._pool): the crack map, the centre and the count must be the same as
    # computed one after another, and as each scale's filter over the whole image at once.
    import glassfrac.photo._cracks as cracks
    import glassfrac.photo._pool as pool
    from glassfrac.photo._center import find_center
    from glassfrac.photo._cracks import crack_map, working_gray
    from glassfrac.photo._load import to_gray

    img, _ = easy
    gray, scale = working_gray(to_gray(img))

    def answer():
        cm = crack_map(gray, scale=scale)
        return cm, find_center(cm.crests, cm.ux, cm.uy, support_from=cm.skeleton), analyze(img)

    monkeypatch.setattr(pool.os, "cpu_count", lambda: 4)
    cm4, c4, m4 = answer()
    monkeypatch.setattr(pool.os, "cpu_count", lambda: 1)
    cm1, c1, m1 = answer()
    monkeypatch.setattr(cracks, "STRIP_ROWS", 10 ** 6)
    cm0, c0, m0 = answer()
    for other in (cm1, cm0):
        for name in ("ridge", "ridge_fine", "ux", "uy", "skeleton", "crests", "texture", "polarity"):
            np.testing.assert_array_equal(getattr(cm4, name), getattr(other, name), err_msg=name)
    assert c4 == c1 == c0
    assert ((m4.n_radial, m4.center_xy, m4.n_radial_interval)
            == (m1.n_radial, m1.center_xy, m1.n_radial_interval)
            == (m0.n_radial, m0.center_xy, m0.n_radial_interval))
