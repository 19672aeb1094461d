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
