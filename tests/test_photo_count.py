"""Pieces of the radial count: the slanted radial opening, tracks joined across a gap, the
single-polarity crack map and the fine-scale ridge."""

from __future__ import annotations

import cv2
import numpy as np

from glassfrac.photo._count import _radial_opening, _tracks
from glassfrac.photo._cracks import crack_map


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
    assert any(signs) and not all(signs)  # both kinds were drawn
