"""``fracture``: from a glass mesh and its impacts to fragments, the entry point of mesh cutting.

It places the impacts on the surface, lays the pattern plane at the first impact (normal to
the surface there), derives the pattern controls from physics when none are given (the normal
impact speed, the glass thickness at the impact, the impactor), generates or takes the crack
pattern, and cuts: exact extrusion for flat panes, manifold3d for any other watertight mesh.
Fragment velocities come from the force falloff: each impact's velocity scaled by
``exp(-d / force_falloff)`` with ``d`` the distance from the impact to the fragment.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.random as jr
import numpy as np
import shapely
import trimesh

from .._errors import GlassfracError
from ..params import DEFAULT_IMPACTOR, Impactor, PatternParams, pattern_params
from ..physics import StarCrackLaw
from ._cut import (
    Frame,
    Slab,
    cells_from_pattern,
    cut_general,
    detect_slab,
    extrude_cells,
    from_manifold,
    merge_small_cells,
    merge_small_pieces,
)
from ._fragments import Fragments, make_fragments
from ._impact import Impact, locate

__all__ = ["fracture", "prepare_mesh"]


def prepare_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A watertight, outward-oriented copy of ``mesh`` (trimesh's repair tried when needed)."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise GlassfracError(
            f"expected a trimesh.Trimesh, got {type(mesh).__name__}; load a mesh file with "
            "trimesh.load(path, force='mesh')"
        )
    if len(mesh.faces) == 0:
        raise GlassfracError("the mesh has no faces")
    mesh = mesh.copy()
    if not mesh.is_watertight:
        mesh.merge_vertices()
        mesh.update_faces(mesh.nondegenerate_faces())
        mesh.update_faces(mesh.unique_faces())
        mesh.remove_unreferenced_vertices()
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
        if not mesh.is_watertight:
            raise GlassfracError(
                f"the mesh is not watertight (it has {len(_open_edges(mesh))} open edges and "
                "trimesh's repair could not close them); glass must be a closed solid to be cut "
                "into fragments: close the holes in your modelling tool"
            )
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh's centre of mass of 0 m^3
        volume = float(mesh.volume)
    if volume < 0:
        mesh.invert()
        volume = -volume
    # A closed surface around nothing (a sheet with both sides, a flattened box) has no
    # thickness to break through.
    extent = float(np.max(mesh.extents))
    if not volume > 1e-9 * extent ** 3:
        raise GlassfracError(
            f"the mesh encloses no volume ({volume:.3g} m^3 inside a "
            f"{' x '.join(f'{e:.3g}' for e in mesh.extents)} m box): glass must be a solid "
            "with a thickness; give the sheet a thickness (solidify it) in your modelling tool"
        )
    return mesh


def _open_edges(mesh):
    counts = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
    return counts


def _law(calibration) -> StarCrackLaw:
    if calibration is None:
        return StarCrackLaw()
    if isinstance(calibration, StarCrackLaw):
        return calibration
    if hasattr(calibration, "law"):
        law = calibration.law
        return law() if callable(law) else law
    if isinstance(calibration, (str, Path)):
        try:
            from ..calibrate import load_calibration
        except ImportError:
            raise GlassfracError(
                "calibration files need glassfrac.calibrate, which is not available in this "
                "version; pass a StarCrackLaw instead"
            ) from None
        return _law(load_calibration(calibration))
    raise GlassfracError(
        f"calibration must be a calibration file path, a calibration object or a StarCrackLaw, "
        f"got {type(calibration).__name__}"
    )


def _thickness_at(mesh: trimesh.Trimesh, point: np.ndarray, normal: np.ndarray) -> float:
    """Glass thickness [m] under ``point`` along the inward normal."""
    scale = float(np.linalg.norm(mesh.extents))
    origin = point - 1e-7 * scale * normal
    locations, _, _ = mesh.ray.intersects_location(origin[None], -normal[None])
    if len(locations):
        d = np.linalg.norm(locations - point, axis=1)
        d = d[d > 1e-6 * scale]
        if len(d):
            return float(d.min())
    return float(np.ptp(mesh.vertices @ normal))


# A hit on a flat pane whose face normal is within this cosine of the pane's plane (84 deg or
# more from the pane's normal) is on its rim, and breaks the pane in its plane.
RIM_COS = 0.1


def _reframe_slab(slab: Slab, normal: np.ndarray) -> Slab:
    """The same slab seen from the face whose outward normal is ``normal``."""
    if np.dot(slab.frame.axes[2], normal) > 0:
        return slab
    frame = Frame.from_normal(slab.frame.origin, normal)
    m = frame.axes[:2] @ slab.frame.axes[:2].T  # 2x2 map between the two (u, v)
    outline = shapely.transform(slab.outline, lambda xy: xy @ m.T)
    return Slab(frame, outline, -slab.z1, -slab.z0)


def fracture(
    mesh: trimesh.Trimesh,
    impact: Impact | list[Impact],
    *,
    material,
    params: PatternParams | list[PatternParams] | None = None,
    pattern=None,
    calibration=None,
    key: jax.Array,
    min_fragment_volume: float | None = None,
    snap_tolerance: float | None = None,
    **pattern_overrides,
) -> Fragments:
    """Break ``mesh`` at ``impact`` into :class:`Fragments`.

    Args:
        mesh: watertight glass mesh [m]; not modified.
        impact: one :class:`Impact` or several in time order.
        material: the glass (its density gives the masses).
        params: pattern controls, one per impact; derived from physics when None.
        pattern: a ready crack pattern in the pattern frame (then nothing is generated).
        calibration: calibration file, object with ``.law``, or a ``StarCrackLaw``.
        key: PRNG key (split for the radial counts and the pattern).
        min_fragment_volume: pieces below this volume [m^3] are merged into a neighbour;
            default ``(h/4)^2 * h`` with ``h`` the glass thickness at the impact (a shard a
            quarter of the thickness across).
        snap_tolerance: largest distance [m] an impact point is snapped onto the surface.
        **pattern_overrides: any :class:`PatternParams` field, applied to every impact.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    impacts = [impact] if isinstance(impact, Impact) else list(impact)
    if not impacts or not all(isinstance(i, Impact) for i in impacts):
        raise GlassfracError("impact must be an Impact or a non-empty list of Impacts")
    mesh = prepare_mesh(mesh)
    contacts = [locate(mesh, i, tolerance=snap_tolerance) for i in impacts]
    first = contacts[0]
    density = float(material.density)

    slab = detect_slab(mesh)
    across = None if slab is None else abs(float(np.dot(slab.frame.axes[2], first.normal)))
    rim = across is not None and across < RIM_COS
    if slab is not None and across > 1 - 1e-9:
        slab = _reframe_slab(slab, first.normal)
        frame, outline, thickness = slab.frame, slab.outline, slab.thickness
        path = "flat"
    elif rim:
        # A hit on the pane's rim: its cracks run into the pane from the edge, in the pane's
        # plane (laid in the plane of the narrow face hit, they would cut nothing across it).
        frame, outline, thickness = slab.frame, slab.outline, slab.thickness
        path = "flat"
    else:
        slab = None
        path = "general"
        frame = Frame.from_normal(first.point, first.normal)
        uv = frame.to_local(mesh.vertices)[:, :2]
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        pad = 0.02 * (hi - lo).max()
        outline = shapely.box(lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)
        thickness = _thickness_at(mesh, first.point, first.normal)
    points2d = [frame.to_local(c.point)[:2] for c in contacts]
    if rim:
        # The pattern starts just inside the outline (a point on it is outside the pane for
        # the generator): half a thickness in from the edge, against the rim's normal.
        inward = -(frame.axes[:2] @ first.normal)
        inward /= max(float(np.linalg.norm(inward)), 1e-12)
        points2d[0] = points2d[0] + 0.5 * thickness * inward
    timings["setup"] = time.perf_counter() - t_start

    # --- pattern controls and pattern ---------------------------------------------------
    t0 = time.perf_counter()
    k_params, k_pattern = jr.split(key)
    minx, miny, maxx, maxy = outline.bounds
    if params is None and pattern is not None and pattern.params:
        params = [PatternParams.from_dict(p) for p in pattern.params]
    if params is None:
        law = _law(calibration)
        keys = jr.split(k_params, len(contacts))
        params_list = []
        for c, p2, k in zip(contacts, points2d, keys):
            impactor = Impactor(
                mass=c.impact.mass if c.impact.mass is not None else DEFAULT_IMPACTOR.mass,
                diameter=(
                    c.impact.diameter if c.impact.diameter is not None else DEFAULT_IMPACTOR.diameter
                ),
            )
            params_list.append(
                pattern_params(
                    material, thickness, c.normal_speed, impact=(float(p2[0]), float(p2[1])),
                    pane_size=(maxx - minx, maxy - miny), impactor=impactor, law=law, key=k,
                    **pattern_overrides,
                )
            )
    else:
        params_list = [params] if isinstance(params, PatternParams) else list(params)
        if len(params_list) != len(contacts):
            raise GlassfracError(
                f"got {len(params_list)} PatternParams for {len(contacts)} impacts; give one per "
                "impact (or none to derive them)"
            )
        if pattern_overrides:
            params_list = [p.replace(**pattern_overrides) for p in params_list]
        if pattern is None:
            params_list = [
                p.replace(impact=(float(p2[0]), float(p2[1]))) for p, p2 in zip(params_list, points2d)
            ]
    generated = pattern is None
    if pattern is None:
        try:
            from ..pattern import generate
        except ImportError:
            raise GlassfracError(
                "the crack pattern generator is not available; pass pattern=CrackPattern(...)"
            ) from None
        exterior = np.asarray(
            max(shapely.get_parts(outline), key=lambda p: p.area).exterior.coords
        )[:-1]
        pattern = generate(
            params_list if len(params_list) > 1 else params_list[0], key=k_pattern,
            outline=exterior,
        )
    timings["pattern"] = time.perf_counter() - t0

    # --- cells and cutting --------------------------------------------------------------
    t0 = time.perf_counter()
    if min_fragment_volume is None:
        min_fragment_volume = (thickness / 4) ** 2 * thickness
    if not (min_fragment_volume >= 0):
        raise GlassfracError(f"min_fragment_volume must be >= 0 m^3, got {min_fragment_volume!r}")
    cells = cells_from_pattern(pattern, outline)
    cells, merges, slivers = merge_small_cells(cells, min_fragment_volume / thickness)
    timings["cells"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    falloffs = [float(p.force_falloff) for p in params_list]
    if slab is not None:
        raw = extrude_cells(cells, slab)
        cell_of = np.arange(len(cells))
        cell_arr = np.array(cells, dtype=object)
        dist = np.stack([shapely.distance(cell_arr, shapely.Point(p)) for p in points2d])
    else:
        leaves, original_id = cut_general(mesh, cells, frame)
        pieces, piece_merges, piece_slivers = merge_small_pieces(
            [m for _, m in leaves], min_fragment_volume
        )
        merges += piece_merges
        slivers += piece_slivers
        raw = [from_manifold(m, original_id) for m in pieces]
        cell_of = _cells_of_pieces(raw, cells, frame)
        dist = np.stack([_distances(raw, c.point) for c in contacts])
    timings["cut"] = time.perf_counter() - t0

    # --- fragments ----------------------------------------------------------------------
    t0 = time.perf_counter()
    order = np.argsort(dist[0], kind="stable")
    scale = float(np.linalg.norm(mesh.extents))
    fragments = make_fragments([raw[k] for k in order], density, cells=cell_of[order])
    dist = dist[:, order]
    centroids = np.array([f.centroid for f in fragments])
    weights = np.zeros_like(dist)
    for i, (c, f) in enumerate(zip(contacts, falloffs)):
        if f > 0:
            weights[i] = np.exp(-dist[i] / f)
        else:
            # no falloff: only the fragment the impact lies in moves; when the point sits on a
            # crack junction (the star's centre), the touching piece whose centre is nearest
            touching = np.flatnonzero(dist[i] <= 1e-9 * scale)
            if len(touching) == 0:
                touching = np.array([int(np.argmin(dist[i]))])
            near = np.linalg.norm(centroids[touching] - c.point, axis=1)
            weights[i, touching[int(np.argmin(near))]] = 1.0
    velocities = weights.T @ np.array([c.impact.velocity for c in contacts])
    for k, frag in enumerate(fragments):
        frag.velocity = velocities[k]
        frag.impact_distance = float(dist[0, k])
    if len(fragments) == 1 and generated:  # (a pattern given without cracks means it)
        import warnings

        from ..materials import GlassfracWarning

        warnings.warn(
            "the cracks cut the mesh into one piece only, which moves whole: the impact may be "
            "on a narrow face of a mesh that is not a flat pane (the pattern is laid in the "
            "plane of the face hit, so hit a broad face), or the cracks stop before they reach "
            "across (a short --terminate, or --radials 0)",
            GlassfracWarning,
            stacklevel=2,
        )
    original = float(mesh.volume)
    total = sum(f.volume for f in fragments)
    timings["fragments"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    to_world = np.eye(4)
    to_world[:3, :3] = frame.axes.T
    to_world[:3, 3] = frame.origin
    snapped = [
        Impact(c.point, c.impact.velocity, c.impact.mass, c.impact.diameter) for c in contacts
    ]
    return Fragments(
        fragments=fragments,
        original_volume=original,
        volume_error=abs(total - original) / original,
        merges=merges,
        pattern=pattern,
        material=material,
        impacts=snapped,
        path=path,
        frame=to_world,
        params=params_list,
        timings=timings,
        slivers=slivers,
    )


def _distances(raw, point: np.ndarray) -> np.ndarray:
    """Distance [m] from ``point`` to each piece's surface (0 for the piece it lies on)."""
    tris = np.concatenate([v[f] for v, f, _ in raw])
    counts = np.array([len(f) for _, f, _ in raw])
    closest = trimesh.triangles.closest_point(tris, np.broadcast_to(point, (len(tris), 3)))
    d = np.linalg.norm(closest - point, axis=1)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return np.minimum.reduceat(d, starts)


def _cells_of_pieces(raw, cells, frame: Frame) -> np.ndarray:
    """The cell each piece came from (after merges: the cell holding its centre)."""
    centres = np.array([frame.to_local(v.mean(axis=0))[:2] for v, _, _ in raw])
    tree = shapely.STRtree(cells)
    idx = tree.query_nearest(shapely.points(centres), all_matches=False)
    return np.asarray(idx[1], dtype=int)
