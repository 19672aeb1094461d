"""The crack-pattern generator: counts, geometry, topology, reproducibility, several impacts,
JSON/SVG/PNG output and bad input."""

from __future__ import annotations

import json
import math

import jax.random as jr
import numpy as np
import pytest
import shapely

import glassfrac as gf
from glassfrac.params import PatternParams, pattern_params
from glassfrac.pattern import Capacity, CrackPattern, check_outline, generate, rectangle

from tests_support import CAP  # one capacity for all pattern tests: the generator compiles once
BASE = PatternParams(n_radial=12, n_rings=5, step=0.025, ring_radius=0.04, ring_growth=1.5,
                     branch_prob=0.03)


@pytest.fixture(scope="module")
def pattern():
    return generate(BASE, key=jr.key(7), capacity=CAP)


def dangling_ends(pat: CrackPattern, tol=2e-5):
    """Crack ends that are on neither the outline, another crack, nor the impact."""
    edge = pat.pane_polygon().exterior
    lines = [shapely.LineString(c.points) for c in pat.cracks]
    tree = shapely.STRtree(lines)
    bad = []
    for i, c in enumerate(pat.cracks):
        for end in (c.points[0], c.points[-1]):
            pt = shapely.Point(end)
            if edge.distance(pt) < 1e-9 or np.linalg.norm(end - pat.impacts[c.impact]) < 1e-12:
                continue
            if any(j != i and lines[j].distance(pt) < tol for j in tree.query(pt.buffer(tol))):
                continue
            bad.append((i, c.kind, end))
    return bad


def test_exact_radial_count_and_kinds(pattern):
    assert pattern.count("radial") == 12
    assert pattern.count("concentric") > 0
    assert not pattern.overflow
    assert {c.kind for c in pattern} <= {"radial", "branch", "concentric"}
    assert all(c.depth >= 1 for c in pattern.select("branch"))


def test_radials_start_at_the_impact_nearly_but_never_exactly_regular(pattern):
    angles = np.sort([math.atan2(*c.points[1, ::-1]) for c in pattern.select("radial")])
    gaps = np.diff(np.concatenate([angles, angles[:1] + 2 * np.pi]))
    assert all(np.allclose(c.points[0], 0.0) for c in pattern.select("radial"))
    assert gaps.std() > 1e-3  # not a perfect star
    assert gaps.max() < 2 * (2 * np.pi / 12)  # but nearly uniform


def test_every_crack_ends_on_the_outline_or_on_another_crack(pattern):
    assert dangling_ends(pattern) == []
    pane = pattern.pane_polygon()
    for c in pattern:
        assert pane.buffer(1e-9).contains(shapely.LineString(c.points))


def test_branches_start_where_their_parent_ends(pattern):
    ends = np.array([c.points[-1] for c in pattern if c.kind in ("radial", "branch")])
    for b in pattern.select("branch"):
        assert np.min(np.linalg.norm(ends - b.points[0], axis=1)) < 1e-12


def test_rings_sit_near_their_radii_and_join_cracks(pattern):
    params = pattern.params[0]
    for c in pattern.select("concentric"):
        r = np.linalg.norm(c.points, axis=1)
        nominal = params["ring_radius"] * params["ring_growth"] ** c.ring
        assert np.all(np.abs(r / nominal - 1) < 0.5)


def test_same_key_same_pattern_other_key_other_pattern(pattern):
    again = generate(BASE, key=jr.key(7), capacity=CAP)
    assert again.to_json() == pattern.to_json()
    other = generate(BASE, key=jr.key(8), capacity=CAP)
    assert other.to_json() != pattern.to_json()


def test_straight_cracks_with_zero_curviness_and_jaggedness():
    p = BASE.replace(curviness=0.0, jaggedness=0.0, branch_prob=0.0, n_rings=0)
    pat = generate(p, key=jr.key(1), capacity=CAP)
    for c in pat.select("radial"):
        d = np.diff(c.points, axis=0)
        cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
        assert np.allclose(cross, 0.0, atol=1e-12)
    assert pat.count("branch") == 0 and pat.count("concentric") == 0


def test_terminating_distance_stops_everything():
    p = BASE.replace(terminate=True, terminate_distance=0.2)
    pat = generate(p, key=jr.key(2), capacity=CAP)
    for c in pat:
        assert np.linalg.norm(c.points, axis=1).max() <= 0.2 + 1e-4
    assert all(0.04 * 1.5**c.ring * 0.8 <= 0.2 for c in pat.select("concentric"))
    nothing = generate(p.replace(terminate_distance=0.0), key=jr.key(2), capacity=CAP)
    assert len(nothing) == 0


def test_any_simple_outline_and_off_centre_impact():
    hexagon = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 7)[:-1]]) * 0.4
    ell = np.array([[-0.4, -0.4], [0.4, -0.4], [0.4, 0.0], [0.0, 0.0], [0.0, 0.4], [-0.4, 0.4]])
    for outline, impact in ((hexagon, (0.1, -0.05)), (ell, (-0.2, -0.2))):
        pat = generate(BASE.replace(impact=impact), key=jr.key(3), outline=outline, capacity=CAP)
        assert pat.count("radial") == 12
        assert dangling_ends(pat) == []
        assert all(np.allclose(c.points[0], impact) for c in pat.select("radial"))


def test_later_impacts_stop_at_earlier_cracks():
    second = BASE.replace(impact=(0.25, 0.2), n_radial=8)
    pat = generate([BASE, second], key=jr.key(4), capacity=CAP)
    first_geom = shapely.MultiLineString([c.points for c in pat.select(impact=0)])
    assert pat.count("radial", impact=1) == 8
    for c in pat.select(impact=1):
        line = shapely.LineString(c.points)
        if c.kind != "concentric" and len(c.points) > 2:
            inner = shapely.LineString(c.points[:-1])
            assert not inner.crosses(first_geom), "a later crack runs through an earlier one"
        assert line.intersection(first_geom).length == 0
    assert dangling_ends(pat) == []
    assert pat.impacts.tolist() == [[0.0, 0.0], [0.25, 0.2]]


def test_overflow_is_flagged_never_silent():
    tiny = Capacity(max_radials=16, max_steps=64, branch_slots=(4,), max_rings=8, arc_points=16)
    pat = generate(BASE.replace(branch_prob=0.3), key=jr.key(5), capacity=tiny)
    assert pat.overflow
    roomy = generate(BASE.replace(branch_prob=0.3), key=jr.key(5))  # capacity grows itself
    assert not roomy.overflow


def test_json_round_trip_is_lossless(tmp_path, pattern):
    path = pattern.save(tmp_path / "p.json")
    data = json.loads(path.read_text())
    assert data["units"] == "m" and len(data["pane"]) == 4 and data["impacts"] == [[0.0, 0.0]]
    assert {"kind", "impact", "depth", "points"} <= set(data["cracks"][0])
    back = CrackPattern.load(path)
    assert back.to_json() == pattern.to_json()
    for a, b in zip(back, pattern):
        assert np.array_equal(a.points, b.points) and (a.kind, a.depth, a.ring) == (b.kind, b.depth, b.ring)


def test_numpy_and_shapely_conversions(pattern):
    arrays = pattern.to_numpy()
    assert arrays["offsets"][-1] == len(arrays["points"]) and len(arrays["kind"]) == len(pattern)
    mls = pattern.to_shapely()
    assert len(mls.geoms) == len(pattern)
    assert mls.length == pytest.approx(pattern.total_length)
    assert len(pattern.to_shapely("radial").geoms) == 12


def test_svg_and_png_are_reproducible(tmp_path, pattern):
    for ext in ("svg", "png"):
        a = pattern.save(tmp_path / f"a.{ext}").read_bytes()
        b = pattern.save(tmp_path / f"b.{ext}").read_bytes()
        assert a == b and len(a) > 1000
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(gf.GlassfracError, match="extension"):
        pattern.save(tmp_path / "a.pdf")


def test_load_errors(tmp_path):
    with pytest.raises(gf.GlassfracError, match="does not exist"):
        CrackPattern.load(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(gf.GlassfracError, match="not valid JSON"):
        CrackPattern.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"hello": 1}')
    with pytest.raises(gf.GlassfracError, match="glassfrac pattern"):
        CrackPattern.load(tmp_path / "other.json")


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"n_radial": -1}, "n_radial"),
        ({"n_rings": -2}, "n_rings"),
        ({"branch_prob": 1.2}, r"probability in \[0, 1\]"),
        ({"branch_prob": -0.1}, "branch_prob"),
        ({"ring_growth": 1.0}, "ring_growth must be > 1"),
        ({"branch_decay": 1.0}, r"branch_decay must be >= 1\.1"),
        ({"ring_completeness": 2.0}, "ring_completeness"),
        ({"step": 0.0}, "step"),
    ],
)
def test_bad_params(changes, match):
    with pytest.raises(gf.GlassfracError, match=match):
        BASE.replace(**changes)


def test_bad_impact_and_outline():
    with pytest.raises(gf.GlassfracError, match="outside the pane"):
        generate(BASE.replace(impact=(0.7, 0.0)), key=jr.key(0), capacity=CAP)
    bowtie = np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)
    with pytest.raises(gf.GlassfracError, match="not a simple polygon"):
        check_outline(bowtie)
    with pytest.raises(gf.GlassfracError, match="at least 3 points"):
        check_outline([[0, 0], [1, 1]])
    cw = rectangle(1, 1)[::-1]
    assert shapely.Polygon(check_outline(cw)).exterior.is_ccw


def test_pattern_params_from_physics():
    soda = gf.get_material("soda-lime")
    p = pattern_params(soda, 4e-3, 10.0)
    # the rounded star-crack mean 23.63 -> 24
    assert p.n_radial == 24
    # bending zone sqrt(c h tau) = sqrt(5424.4 * 0.004 * 8.1319e-5) = 0.04201 m
    assert p.ring_radius == pytest.approx(0.04201, rel=1e-3)
    # energy budget: 0.1 * 7.25 J / (8.25 J/m^2 * 0.004 m) / 24 radials = 0.9154 m
    assert p.terminate_distance == pytest.approx(0.9154, rel=1e-3)
    assert p.branch_prob == pytest.approx(0.02)
    tempered = pattern_params(gf.get_material("tempered"), 4e-3, 10.0)
    assert tempered.branch_prob > 0.5  # stored energy: tempered glass dices
    drawn = {pattern_params(soda, 4e-3, 10.0, key=jr.key(s)).n_radial for s in range(12)}
    assert len(drawn) > 3 and all(10 <= n <= 45 for n in drawn)
    assert pattern_params(soda, 4e-3, 10.0, n_radial=7, impact=(0.1, 0.2)).n_radial == 7
    with pytest.raises(gf.GlassfracError, match="unknown pattern parameter"):
        pattern_params(soda, 4e-3, 10.0, radials=7)
    with pytest.raises(gf.GlassfracError, match="speed must be > 0"):
        pattern_params(soda, 4e-3, 0.0)
