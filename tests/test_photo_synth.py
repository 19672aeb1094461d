"""The synthetic photo renderer: reproducible, truthful, harder with the level."""

from __future__ import annotations

import numpy as np
import pytest

from glassfrac._errors import GlassfracError
from glassfrac.photo import analyze
from glassfrac.photo.synth import LEVELS, handmade_star, render_photo, truth_crossings


def test_reproducible_and_levels_differ():
    pat = handmade_star(0, n_radial=7, n_rings=1)
    a, ta = render_photo(pat, seed=5, level="hard", size=(240, 320))
    b, tb = render_photo(pat, seed=5, level="hard", size=(240, 320))
    np.testing.assert_array_equal(a, b)
    assert ta == tb
    c, _ = render_photo(pat, seed=6, level="hard", size=(240, 320))
    assert not np.array_equal(a, c)
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    assert list(LEVELS) == ["easy", "medium", "hard", "extreme"]
    assert ta["n_radial_pattern"] == 7 and ta["n_radial"] >= 7


def test_truth_places_every_impact():
    # The photographed impact is the centre; another lies where the scale puts it (no
    # perspective tilt at the easy level; y down in the photo, up on the pane).
    import dataclasses

    pat = handmade_star(0, n_radial=7, n_rings=0)
    pat = dataclasses.replace(pat, impacts=np.array([pat.impacts[0], pat.impacts[0] + [0.2, 0.1]]))
    _, t = render_photo(pat, seed=5, level="easy", size=(240, 320))
    first, second = t["impacts_xy"]
    np.testing.assert_allclose(first, t["center_xy"])
    np.testing.assert_allclose(np.subtract(second, first), [0.2 * t["px_per_m"], -0.1 * t["px_per_m"]])


def test_truth_crossings_at_any_radius():
    pat = handmade_star(3, n_radial=6, n_rings=0, branch_prob=0.0)
    _, t = render_photo(pat, seed=2, level="easy", size=(240, 320))
    assert truth_crossings(t, t["count_radius_px"]) == t["n_radial"]
    # Without branches, every circle around the impact that stays inside the cracks' reach
    # crosses each radial once; a tiny circle around a far-away point crosses none.
    assert truth_crossings(t, 2 * t["count_radius_px"]) == 6
    assert truth_crossings(t, 1.0, center=(1e4, 1e4)) == 0


def test_touching_crossings_count_once():
    # Two cracks 1 px apart at r = 50 px, drawn 3.4 px wide, are one line in the photo; a
    # third far from them is another. Without merging, every crossing counts.
    truth = {"center_xy": [0.0, 0.0], "widths_px": [3.4, 3.4, 3.4],
             "cracks_px": [[[0, 0], [100, 0]], [[0, 0], [100, 2]], [[0, 0], [0, -100]]]}
    assert truth_crossings(truth, 50.0) == 2
    assert truth_crossings(truth, 50.0, merge=False) == 3
    # farther out the two have parted (6 px apart at r = 200): three lines
    truth["cracks_px"] = [[[0, 0], [400, 0]], [[0, 0], [400, 12]], [[0, 0], [0, -400]]]
    assert truth_crossings(truth, 200.0) == 3


def test_touching_crossings_share_a_line():
    """The visible lines behind the merged count: touching crossings, one after another round
    the circle (across the 0/2pi seam too), share a label; the labels are the count."""
    from glassfrac.photo.synth import _merge_count, _merge_groups

    r = 100.0
    angles = [6.27, 0.005, 0.02, 1.0, 1.015, 3.0]  # 1.8 px apart across the seam, then 1.5 px
    half = [1.0] * 6  # strokes 2 px wide touch when closer than 3 px
    g = _merge_groups(angles, half, r)
    assert g[0] == g[1] == g[2] and g[3] == g[4]
    assert len({g[0], g[3], g[5]}) == 3
    assert sorted(set(g.tolist())) == [0, 1, 2] and _merge_count(angles, half, r) == 3
    assert _merge_groups([0.1], [1.0], r).tolist() == [0]
    assert len(_merge_groups([], [], r)) == 0


def test_visibility_measures_the_cracks_against_their_surroundings():
    pat = handmade_star(4, n_radial=8, n_rings=1, branch_prob=0.0)
    kw = dict(seed=3, level="easy", size=(240, 320))
    _, t = render_photo(pat, **kw)
    # One visibility per counted crossing; on this easy-to-see photo every crack stands well
    # above its surroundings.
    assert len(t["crossing_visibility"]) == t["n_radial"] == 8
    assert t["visibility"] == pytest.approx(np.median(t["crossing_visibility"]))
    assert min(t["crossing_visibility"]) > 3
    # Fainter cracks or more noise (the same photo otherwise, the same geometry): less
    # visible; cracks drawn with no contrast at all: nothing to see.
    faint = render_photo(pat, **kw, overrides={"contrast": (0.05, 0.05)})[1]
    noisy = render_photo(pat, **kw, overrides={"noise": (0.08, 0.08)})[1]
    for other in (faint, noisy):
        assert other["visibility"] < 0.7 * t["visibility"]
        assert other["n_radial"] == t["n_radial"] and other["center_xy"] == t["center_xy"]
    gone = render_photo(pat, **kw, overrides={"contrast": (0.0, 0.0)})[1]
    assert max(gone["crossing_visibility"]) == 0.0


def test_layers_hold_the_counted_cracks_signal():
    import cv2

    pat = handmade_star(4, n_radial=8, n_rings=1, branch_prob=0.0)
    kw = dict(seed=3, level="medium", size=(240, 320))
    img, t = render_photo(pat, **kw)
    img2, t2, lay = render_photo(pat, **kw, return_layers=True)
    # Asking for the layers changes nothing else.
    np.testing.assert_array_equal(img, img2)
    assert t == t2
    assert lay["clean"].shape == lay["scene"].shape == (240, 320, 3)
    # Their difference is the counted cracks: there along a radial, nil away from every crack
    # (and from the crushed zone, whose fine cracks are in both).
    diff = np.abs(lay["clean"] - lay["scene"]).max(axis=2)
    crack = np.asarray(t["cracks_px"][0])
    x, y = np.round(crack[len(crack) // 2]).astype(int)
    assert diff[y - 2:y + 3, x - 2:x + 3].max() > 0.05
    ink = np.zeros(diff.shape, np.uint8)
    for pts in t["cracks_px"]:
        cv2.polylines(ink, [np.round(np.asarray(pts)).astype(np.int32)], False, 1, 9)
    yy, xx = np.mgrid[0:240, 0:320]
    far = (ink == 0) & (np.hypot(xx - t["center_xy"][0], yy - t["center_xy"][1]) > 30)
    assert diff[far].max() < 1e-3


def test_bad_arguments():
    pat = handmade_star(0, n_radial=5, n_rings=0)
    with pytest.raises(GlassfracError, match="level"):
        render_photo(pat, seed=0, level="impossible")
    with pytest.raises(GlassfracError, match="size"):
        render_photo(pat, seed=0, size=(10, 10))


def test_generated_pattern_photo_is_measured():
    """The real JAX generator's pattern, rendered at medium difficulty, is counted within 1."""
    import jax.random as jr

    from glassfrac.params import PatternParams
    from glassfrac.pattern import generate

    pat = generate(PatternParams(n_radial=9, n_rings=1), key=jr.PRNGKey(3))
    img, truth = render_photo(pat, seed=3, level="medium", size=(480, 640))
    m = analyze(img)
    assert m.found, m.reason
    # Forks right at the crushed zone are a few px apart there and cannot be resolved: the
    # count lies between the pattern's radials and the crossings at the truth radius.
    assert truth["n_radial_pattern"] - 1 <= m.n_radial <= truth["n_radial"] + 1
    assert np.hypot(*(np.subtract(m.center_xy, truth["center_xy"]))) < 10


def test_every_scene_loads():
    from glassfrac.photo.synth import _SCENES, _scene

    for name in _SCENES:
        img = _scene(name)
        assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8


# --- tempered glass: dicing photos with known fragments -------------------------------------


@pytest.fixture(scope="module")
def dicing():
    from glassfrac.photo.synth import render_dicing

    return render_dicing(seed=11, level="medium", size=(384, 512))


def test_dicing_photo_is_reproducible(dicing):
    from glassfrac.photo.synth import render_dicing

    img, truth = dicing
    again, truth2 = render_dicing(seed=11, level="medium", size=(384, 512))
    np.testing.assert_array_equal(img, again)
    assert truth == truth2
    other, _ = render_dicing(seed=12, level="medium", size=(384, 512))
    assert not np.array_equal(img, other)
    assert img.shape == (384, 512, 3) and img.dtype == np.uint8


def test_dicing_truth_is_the_fragments_of_the_pane(dicing):
    import shapely

    from glassfrac.photo.synth import truth_dicing_count

    img, t = dicing
    cells = [shapely.Polygon(p) for p in t["fragments_px"]]
    x, y, w, h = t["pane_xywh_px"]
    # The fragments tile the pane: no gap, no overlap.
    assert sum(c.area for c in cells) == pytest.approx(w * h, rel=1e-6)
    assert shapely.union_all(cells).area == pytest.approx(w * h, rel=1e-6)
    ppm = t["px_per_mm"]
    mm2 = np.array([c.area for c in cells]) / ppm**2
    far = np.array([np.hypot(c.centroid.x - t["center_xy"][0], c.centroid.y - t["center_xy"][1])
                    for c in cells]) >= 100 * ppm
    # Away from the impact tempered glass dices into pieces of some tens of mm^2 (EN 12150-1
    # asks for at least 40 in 50 mm x 50 mm for 4-12 mm glass); near it they are finer.
    assert 10 < np.median(mm2[far]) < 200
    assert np.median(mm2[~far]) < np.median(mm2[far])
    framed = [c for c in cells if min(c.bounds[:2]) > 1 and c.bounds[2] < 511 and c.bounds[3] < 383]
    assert t["n_fragments"] == len(framed)
    # The truth's square: the count of the fragments in it, 25 mm inside the pane's edges and
    # 100 mm from the impact; any other square on the search grid holds no fewer.
    sx, sy, side, _ = t["dicing_square_xywh_px"]
    assert side == pytest.approx(50 * ppm)
    assert t["dicing_count"] == truth_dicing_count(t, t["dicing_square_xywh_px"])
    assert sx >= x + 25 * ppm - 1e-6 and sx + side <= x + w - 25 * ppm + 1e-6
    near = np.hypot(np.clip(t["center_xy"][0], sx, sx + side) - t["center_xy"][0],
                    np.clip(t["center_xy"][1], sy, sy + side) - t["center_xy"][1])
    assert near >= 100 * ppm - 1e-6
    for dx, dy in ((5, 0), (0, 5), (-5, 5)):
        moved = [sx + dx * ppm, sy + dy * ppm, side, side]
        if (moved[0] >= x + 25 * ppm and moved[0] + side <= x + w - 25 * ppm
                and moved[1] >= y + 25 * ppm and moved[1] + side <= y + h - 25 * ppm):
            assert truth_dicing_count(t, moved) >= t["dicing_count"] - 1e-9


def test_dicing_count_rule_on_a_known_square(dicing):
    # A square around one whole fragment and cutting nothing else counts 1 plus halves of the
    # fragments it cuts: check against shapely directly.
    import shapely

    from glassfrac.photo.synth import truth_dicing_count

    _, t = dicing
    cells = [shapely.Polygon(p) for p in t["fragments_px"]]
    sq = shapely.box(100, 100, 160, 160)
    whole = sum(1 for c in cells if sq.covers(c))
    cut = sum(1 for c in cells if sq.intersects(c) and not sq.covers(c)
              and sq.intersection(c).area > 0)
    assert truth_dicing_count(t, [100, 100, 60, 60]) == whole + 0.5 * cut


def test_dicing_on_a_textured_table(dicing):
    # The same pane and cracks, on a mottled table, with its ground edge a dark band.
    from glassfrac.photo.synth import render_dicing

    img, t = dicing
    tex, t2 = render_dicing(seed=11, level="medium", size=(384, 512),
                            overrides={"table": "textured"})
    assert t2 == t
    x, y, w, h = (int(round(v)) for v in t["pane_xywh_px"])
    g, g2 = img.astype(float).mean(-1), tex.astype(float).mean(-1)
    inside = (slice(y + 4, y + h - 4), slice(x + 4, x + w - 4))
    assert np.abs(g2[inside] - g[inside]).mean() < 1.0  # the glass as on the plain table
    table = np.ones(g.shape, bool)
    table[max(0, y - 4):y + h + 4, max(0, x - 4):x + w + 4] = False
    assert g2[table].std() > g[table].std() + 4  # the table mottled
    edge = np.r_[g2[y + 1, x + 8:x + w - 8], g2[y + 8:y + h - 8, x + 1]]  # the ground edge
    assert np.median(edge) < np.median(g2[inside]) - 15


def test_dicing_bad_arguments():
    from glassfrac.photo.synth import render_dicing

    with pytest.raises(GlassfracError, match="level must be one of"):
        render_dicing(seed=0, level="extreme")
    with pytest.raises(GlassfracError, match="size must be"):
        render_dicing(seed=0, size=(32, 512))
    with pytest.raises(GlassfracError, match="table must be 'plain' or 'textured', got 'wood'"):
        render_dicing(seed=0, overrides={"table": "wood"})
