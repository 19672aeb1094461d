"""Mesh cutting by invariants: watertight fragments, volume sum, surface kept, masses,
velocities from the force falloff, merges counted, and the bad inputs of issue 6."""

from __future__ import annotations

import math
import warnings

import jax
import numpy as np
import pytest
import trimesh

from _mesh_helpers import (
    IMPACT, PANE, SMALL, non_crack_area, pane_fragments, shield, shield_fragments, soda_lime,
)
from glassfrac import GlassfracError, GlassfracWarning
from glassfrac.mesh import Impact, fracture, pane_mesh
from glassfrac.params import PatternParams
from glassfrac.pattern import Crack, CrackPattern, rectangle


def _check_mass_properties(f):
    """Mass properties are the mesh's own (trimesh's integrals), about the centroid, in world
    axes, in kg m^2, and a physical inertia (what a rigid-body engine accepts)."""
    props = trimesh.triangles.mass_properties(f.mesh.triangles, density=float(soda_lime().density))
    assert f.volume == pytest.approx(props.volume, rel=1e-9)
    assert f.centroid == pytest.approx(props.center_mass, abs=1e-12)
    scale = np.abs(props.inertia).max()
    assert f.inertia == pytest.approx(props.inertia, rel=1e-7, abs=1e-9 * scale)
    assert np.array_equal(f.inertia, f.inertia.T)
    moments = np.linalg.eigvalsh(f.inertia)
    assert np.all(moments > 0)
    assert moments[0] + moments[1] >= moments[2] * (1 - 1e-9)  # triangle inequality


def _check_invariants(fr, original: trimesh.Trimesh):
    assert len(fr) >= 2
    for f in fr:
        assert f.mesh.is_watertight and f.mesh.is_winding_consistent, f.name
        assert f.volume > 0
        assert f.mass == pytest.approx(f.volume * float(soda_lime().density), rel=1e-12)
        assert f.crack_faces.shape == (len(f.mesh.faces),)
        assert f.crack_faces.any(), f"{f.name} has no crack face"
        _check_mass_properties(f)
    total = sum(f.volume for f in fr)
    assert abs(total - original.volume) / original.volume < 1e-4
    assert fr.volume_error == pytest.approx(abs(total - original.volume) / original.volume)
    assert [f.name for f in fr] == [f"fragment_{i:04d}" for i in range(len(fr))]
    assert [f.id for f in fr] == list(range(len(fr)))
    # the original surface is kept: what is not crack face is exactly the input's surface
    assert non_crack_area(fr) == pytest.approx(original.area, rel=1e-4)


def test_flat_pane_generated_pattern():
    fr = pane_fragments()
    assert fr.path == "flat"
    _check_invariants(fr, pane_mesh(*PANE))
    assert fr.volume_error < 1e-12  # exact extrusion
    assert fr.pattern.count("radial") == SMALL["n_radial"]
    # crack faces are the vertical walls, the rest is the original surface
    for f in fr:
        nz = np.abs(f.mesh.face_normals[f.crack_faces][:, 2])
        assert np.all(nz < 1e-9)
    # the mass properties agree with trimesh's own
    f = fr[0]
    assert f.centroid == pytest.approx(f.mesh.center_mass, abs=1e-12)
    assert f.mass == pytest.approx(f.mesh.volume * float(soda_lime().density))


def test_velocity_follows_the_force_falloff():
    fr = pane_fragments()
    hit = fr[0]
    assert hit.impact_distance == 0.0
    assert hit.velocity == pytest.approx(IMPACT.velocity)
    for f in fr:
        expected = IMPACT.velocity * math.exp(-f.impact_distance / SMALL["force_falloff"])
        assert f.velocity == pytest.approx(expected, abs=1e-12)
    d = np.array([f.impact_distance for f in fr])
    assert np.all(np.diff(d) >= 0)  # ids go outwards from the impact
    assert d[-1] > 0.1


def test_zero_falloff_moves_only_the_hit_fragment():
    fr = fracture(
        pane_mesh(*PANE), IMPACT, material=soda_lime(), key=jax.random.key(3),
        **{**SMALL, "force_falloff": 0.0},
    )
    moving = [f for f in fr if np.any(f.velocity != 0)]
    assert len(moving) == 1 and moving[0].impact_distance == 0.0


def test_same_key_same_fragments():
    a = pane_fragments()
    b = fracture(pane_mesh(*PANE), IMPACT, material=soda_lime(), key=jax.random.key(3), **SMALL)
    assert len(a) == len(b)
    assert [f.volume for f in a] == [f.volume for f in b]


def test_general_path_curved_windshield():
    fr = shield_fragments()
    assert fr.path == "general"
    _check_invariants(fr, shield())
    hit = fr[0]
    assert hit.impact_distance < 1e-9
    assert hit.velocity == pytest.approx([0, 0, -8.0])


def _pattern(cracks, outline=rectangle(1.0, 1.0)):
    return CrackPattern(outline, [[0.0, 0.0]], [Crack(k, 0, 0, p) for k, p in cracks])


def test_hand_made_cut_is_exact_and_dangles_do_not_separate():
    mesh = pane_mesh(1.0, 1.0, 0.01)
    pattern = _pattern([
        ("radial", [[0.0, 0.0], [0.5, 0.0]]),  # ends exactly on the outline
        ("radial", [[0.0, 0.0], [-0.5, 0.0]]),
        ("radial", [[0.0, 0.0], [0.0, 0.3]]),  # a dangle: separates nothing
    ])
    params = PatternParams(force_falloff=0.0)
    fr = fracture(mesh, Impact((0, 0, 0.005), (0, 0, -5)), material=soda_lime(), params=params,
                  pattern=pattern, key=jax.random.key(0))
    assert len(fr) == 2
    assert sorted(f.volume for f in fr) == pytest.approx([0.005, 0.005], rel=1e-12)
    assert fr.merges == 0


def test_small_cells_are_merged_not_dropped():
    mesh = pane_mesh(1.0, 1.0, 0.01)
    # a 2 mm sliver between two nearly parallel cracks
    pattern = _pattern([
        ("radial", [[-0.5, 0.1], [0.5, 0.1]]),
        ("radial", [[-0.5, 0.102], [0.5, 0.102]]),
        ("radial", [[0.0, -0.5], [0.0, 0.5]]),
    ])
    kw = dict(material=soda_lime(), params=PatternParams(), pattern=pattern, key=jax.random.key(0))
    impact = Impact((0.2, -0.2, 0.005), (0, 0, -5))
    kept = fracture(mesh, impact, min_fragment_volume=0.0, **kw)
    assert len(kept) == 6
    merged = fracture(mesh, impact, min_fragment_volume=1e-5, **kw)
    assert merged.merges == 2 and len(merged) == 4
    assert merged.volume_error < 1e-12
    assert min(f.volume for f in merged) > 1e-5


def test_pattern_with_no_cracks_gives_one_fragment():
    mesh = pane_mesh(*PANE)
    empty = CrackPattern(rectangle(PANE[0], PANE[1]), [[0, 0]], [])
    fr = fracture(mesh, IMPACT, material=soda_lime(), pattern=empty, key=jax.random.key(0))
    assert len(fr) == 1
    assert fr[0].volume == pytest.approx(mesh.volume, rel=1e-12)
    assert not fr[0].crack_faces.any()
    assert fr[0].velocity == pytest.approx(IMPACT.velocity)
    curved = fracture(shield(), Impact((0, 0, 0), (0, 0, -5)), material=soda_lime(),
                      pattern=CrackPattern(rectangle(1, 1), [[0, 0]], []), key=jax.random.key(0))
    assert len(curved) == 1 and curved.volume_error < 1e-9


def test_two_impacts_add_their_velocities():
    mesh = pane_mesh(*PANE)
    second = Impact((-0.2, 0.15, 0.003), (0.0, 0.0, -4.0))
    # a hand-made two-impact pattern: the generator's own multi-impact path is tested with it
    pattern = CrackPattern(rectangle(PANE[0], PANE[1]), [[0.05, -0.02], [-0.2, 0.15]], [
        Crack("radial", 0, 0, [[0.05, -0.02], [0.3, -0.02]]),
        Crack("radial", 0, 0, [[0.05, -0.02], [0.05, 0.25]]),
        Crack("radial", 0, 0, [[0.05, -0.02], [-0.3, -0.02]]),
        Crack("radial", 1, 0, [[-0.2, 0.25], [-0.2, -0.02]]),
    ])
    fr = fracture(mesh, [IMPACT, second], material=soda_lime(), pattern=pattern,
                  key=jax.random.key(5), force_falloff=0.05)
    assert len(fr.params) == 2 and len(fr) == 4
    _check_invariants(fr, mesh)
    near_second = min(fr, key=lambda f: np.linalg.norm(f.centroid[:2] - [-0.3, 0.2]))
    far = min(fr, key=lambda f: np.linalg.norm(f.centroid[:2] - [0.2, -0.2]))
    assert near_second.velocity[2] == pytest.approx(-4.0 - 8.0 * math.exp(-0.25 / 0.05), rel=1e-9)
    assert far.velocity[2] == pytest.approx(-8.0 - 4.0 * math.exp(-0.17 / 0.05), rel=1e-9)


def test_impact_snapped_with_warning_and_refused_far_off():
    mesh = pane_mesh(*PANE)
    with pytest.warns(GlassfracWarning, match="snapped"):
        fr = fracture(mesh, Impact((0.05, -0.02, 0.0035), (0, 0, -8)), material=soda_lime(),
                      pattern=CrackPattern(rectangle(0.6, 0.5), [[0, 0]], []), key=jax.random.key(0))
    assert fr.impacts[0].point[2] == pytest.approx(0.003)
    with pytest.raises(GlassfracError, match="off the mesh surface"):
        fracture(mesh, Impact((0.0, 0.0, 0.2), (0, 0, -8)), material=soda_lime(),
                 key=jax.random.key(0), **SMALL)


def test_tangent_impact_refused():
    with pytest.raises(GlassfracError, match="tangent"):
        fracture(pane_mesh(*PANE), Impact((0, 0, 0.003), (5.0, 0.0, -0.01)), material=soda_lime(),
                 key=jax.random.key(0), **SMALL)
    with pytest.raises(GlassfracError, match="velocity is zero"):
        Impact((0, 0, 0.003), (0, 0, 0))


def test_open_mesh_repaired_or_refused():
    box = pane_mesh(*PANE)
    # unmerged vertices: trimesh's repair closes it
    split = trimesh.Trimesh(box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    assert not split.is_watertight
    fr = fracture(split, IMPACT, material=soda_lime(), key=jax.random.key(3), **SMALL)
    assert len(fr) == len(pane_fragments())
    # a sphere with a cap cut away cannot be closed by trimesh's hole filling
    sphere = trimesh.creation.icosphere(subdivisions=2)
    keep = sphere.triangles_center[:, 2] < 0.5
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    with pytest.raises(GlassfracError, match="not watertight"):
        fracture(open_mesh, Impact((0, 0, -1), (0, 0, 5)), material=soda_lime(),
                 key=jax.random.key(0), **SMALL)


def test_input_mesh_is_not_modified():
    mesh = pane_mesh(*PANE)
    before = mesh.vertices.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fracture(mesh, IMPACT, material=soda_lime(), key=jax.random.key(3), **SMALL)
    assert np.array_equal(mesh.vertices, before)


def test_mass_properties_match_closed_forms():
    """A rotated, offset box and a right-triangle prism against their textbook tensors."""
    from glassfrac.mesh._fragments import mass_properties

    a, b, c, rho = 0.3, 0.1, 0.006, 2500.0
    rot = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])
    box = trimesh.creation.box(extents=(a, b, c))
    box.apply_transform(rot)
    box.apply_translation((40.0, -25.0, 12.0))  # far from the origin: precision is kept
    volume, centroid, inertia = mass_properties([(box.vertices, box.faces)], rho)
    m = rho * a * b * c
    local = m / 12 * np.diag([b**2 + c**2, a**2 + c**2, a**2 + b**2])
    assert volume[0] == pytest.approx(a * b * c, rel=1e-12)
    assert centroid[0] == pytest.approx([40.0, -25.0, 12.0], abs=1e-12)
    assert inertia[0] == pytest.approx(rot[:3, :3] @ local @ rot[:3, :3].T, rel=1e-8, abs=1e-14)


def test_fragment_inertia_of_a_thin_prism_is_the_closed_form():
    """A pane cut along its diagonal: two right-triangle prisms, legs p = q = 1 m, t = 6 mm.

    About the centroid: I_xx = m (q^2/18 + t^2/12), I_yy = m (p^2/18 + t^2/12),
    I_zz = m (p^2 + q^2)/18, no products with z; I_xy = +m p q / 36 for legs along +x and +y,
    and -m p q / 36 here, where the right angles sit at (0.5, -0.5) and (-0.5, 0.5) (one leg
    along x is flipped on each half).
    """
    p = q = 1.0
    t = 0.006
    mesh = pane_mesh(p, q, t)
    pattern = _pattern([("radial", [[-0.5, -0.5], [0.5, 0.5]])])
    fr = fracture(mesh, Impact((0.1, -0.1, t / 2), (0, 0, -5)), material=soda_lime(),
                  params=PatternParams(force_falloff=0.0), pattern=pattern, key=jax.random.key(0))
    assert len(fr) == 2
    rho = float(soda_lime().density)
    m = rho * p * q / 2 * t
    for f in fr:
        _check_mass_properties(f)
        assert f.mass == pytest.approx(m, rel=1e-12)
        sign = np.sign(f.centroid[0] - f.centroid[1])  # which side of the diagonal
        assert f.centroid[:2] == pytest.approx([sign / 6, -sign / 6], abs=1e-12)
        expected = m * np.array([
            [q**2 / 18 + t**2 / 12, -p * q / 36, 0.0],
            [-p * q / 36, p**2 / 18 + t**2 / 12, 0.0],
            [0.0, 0.0, (p**2 + q**2) / 18],
        ])
        assert f.inertia == pytest.approx(expected, rel=1e-10, abs=1e-15)


def test_many_small_cells_merge_at_once_into_whole_cells():
    """A 12 x 12 grid of 1 cm squares with a minimum just over one square: every square is
    merged (into pairs or more), nothing is lost, and each merged cell is one polygon."""
    import shapely

    from glassfrac.mesh._cut import merge_small_cells

    x = np.linspace(0.0, 0.12, 13)
    cells = [shapely.box(x[i], x[j], x[i + 1], x[j + 1]) for i in range(12) for j in range(12)]
    merged, merges, slivers = merge_small_cells(cells, 1.01e-4)
    assert slivers == 0 and merges == len(cells) - len(merged)
    assert all(c.geom_type == "Polygon" and c.area >= 1.01e-4 for c in merged)
    assert sum(c.area for c in merged) == pytest.approx(0.12**2, rel=1e-12)
    assert shapely.union_all(merged).area == pytest.approx(0.12**2, rel=1e-12)
    # no two merged cells overlap: the areas add up to the union's
    assert merge_small_cells(merged, 1.01e-4)[1:] == (0, 0)
