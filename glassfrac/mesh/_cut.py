"""Cutting glass along a crack pattern: the cells of the crack network, and the solids they cut.

The crack polylines are noded together with the outline (shapely ``unary_union``) and
polygonized into cells; cracks that do not close a cell (dangles) do not separate glass and
make no fragment. Cells below a minimum area are merged into the neighbour they share most
boundary with (counted, never dropped), on the cells' adjacency graph, with one union per
merged group at the end. Then:

* flat path (a slab of parallel faces, any outline): each cell is extruded through the
  thickness exactly, in float64, with :func:`manifold3d.triangulate` for the caps, all cells
  in one vectorised pass;
* general path (any watertight mesh): the mesh is split by manifold3d with prisms of cell
  unions, halving the set of cells at each level (``Manifold.split`` returns both sides of one
  cut, so every bit of glass ends in exactly one leaf and volume is conserved by
  construction). The prisms run along the impact normal, so on curved panels the cracks are
  the pattern projected along that normal onto the surface.

Everything here works in a :class:`Frame`: the pattern plane (u, v) and its normal n.
"""

from __future__ import annotations

import dataclasses
import heapq

import manifold3d
import numpy as np
import shapely
import trimesh
from scipy.spatial import cKDTree

from .._errors import GlassfracError

__all__ = ["Frame", "Slab", "detect_slab", "cells_from_pattern", "merge_small_cells",
           "extrude_cells", "cut_general"]


# Cells or pieces below this fraction of the glass area or volume are float crumbs, not shards.
SLIVER = 1e-9


@dataclasses.dataclass(frozen=True)
class Frame:
    """An orthonormal frame: ``origin`` (3,) [m] and rows ``axes`` (3, 3) = (u, v, n)."""

    origin: np.ndarray
    axes: np.ndarray

    @classmethod
    def from_normal(cls, origin, normal) -> "Frame":
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        # u follows world x where it can (so a pane in the xy plane keeps its own x and y)
        ref = np.eye(3)[0] if abs(n[0]) < 0.9 else np.eye(3)[1]
        u = ref - np.dot(ref, n) * n
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        return cls(np.asarray(origin, dtype=float), np.stack([u, v, n]))

    def to_local(self, points) -> np.ndarray:
        return (np.asarray(points, dtype=float) - self.origin) @ self.axes.T

    def to_world(self, points) -> np.ndarray:
        return np.asarray(points, dtype=float) @ self.axes + self.origin

    def matrix(self) -> np.ndarray:
        """The (3, 4) local-to-world affine matrix (manifold3d's layout)."""
        return np.concatenate([self.axes.T, self.origin[:, None]], axis=1)


@dataclasses.dataclass(frozen=True)
class Slab:
    """A flat pane: its ``frame`` (n along the thickness), ``outline`` (shapely, in the
    frame's u, v), and the heights ``z0 < z1`` [m] of its two faces along n."""

    frame: Frame
    outline: object
    z0: float
    z1: float

    @property
    def thickness(self) -> float:
        return self.z1 - self.z0


def detect_slab(mesh: trimesh.Trimesh, *, tol: float = 1e-7) -> Slab | None:
    """The slab ``mesh`` is (two parallel caps joined by walls perpendicular to them, a
    right prism), or None when it is anything else."""
    normals = mesh.face_normals
    areas = mesh.area_faces
    n = normals[int(np.argmax(areas))]
    dots = normals @ n
    cap = np.abs(dots) > 1 - 1e-9
    wall = np.abs(dots) < 1e-9
    if not np.all(cap | wall):
        return None
    h = mesh.vertices @ n
    scale = max(float(np.ptp(h)), float(np.linalg.norm(mesh.extents)) * 1e-3)
    up, down = cap & (dots > 0), cap & (dots < 0)
    hu, hd = h[mesh.faces[up]], h[mesh.faces[down]]
    if not (up.any() and down.any()):
        return None
    z1, z0 = float(hu.mean()), float(hd.mean())
    if np.ptp(hu) > tol * scale or np.ptp(hd) > tol * scale or not z1 > z0:
        return None
    area_up, area_down = float(areas[up].sum()), float(areas[down].sum())
    if abs(area_up - area_down) > 1e-9 * area_up:
        return None
    if abs(mesh.volume - area_up * (z1 - z0)) > 1e-9 * abs(mesh.volume):
        return None
    frame0 = Frame.from_normal(np.zeros(3), n)
    tri2d = frame0.to_local(mesh.vertices)[:, :2][mesh.faces[up]]
    outline = shapely.coverage_union_all(shapely.polygons(tri2d))
    outline = shapely.make_valid(outline) if not outline.is_valid else outline
    if abs(outline.area - area_up) > 1e-9 * area_up:
        return None
    # centre the frame on the pane (the pattern frame's origin is the pane centre)
    minx, miny, maxx, maxy = outline.bounds
    centre = np.array([(minx + maxx) / 2, (miny + maxy) / 2, 0.0])
    frame = Frame(frame0.to_world(centre), frame0.axes)
    outline = shapely.affinity.translate(outline, -centre[0], -centre[1])
    return Slab(frame, outline, z0 - float(np.dot(frame.origin, n)), z1 - float(np.dot(frame.origin, n)))


# --- cells ----------------------------------------------------------------------------------
def _prepared_lines(pattern, scale: float) -> list[np.ndarray]:
    """The crack polylines, with free ends pushed a hair past where they stop.

    A concentric arc that ends "on" a radial, or a radial that ends "on" the outline, does so
    only to float precision; without the push the end can fall short by 1e-17 m, the crack
    dangles, and a whole ring of cells stays closed. Ends shared with another crack (radials
    at the impact, a branch at its parent's end) are snapped together instead, so they do not
    cross each other into dust.
    """
    if not pattern.cracks:
        return []
    pts = [np.asarray(c.points, dtype=float).reshape(-1, 2) for c in pattern.cracks]
    line = np.repeat(np.arange(len(pts)), [len(p) for p in pts])
    pts = np.concatenate(pts)
    # drop repeated points (a zero-length segment has no direction to push along)
    keep = np.r_[True, (line[1:] != line[:-1]) | np.any(pts[1:] != pts[:-1], axis=1)]
    pts, line = pts[keep], line[keep]
    counts = np.bincount(line, minlength=int(line.max()) + 1)
    long_enough = counts >= 2
    keep = long_enough[line]
    pts, line, counts = pts[keep], line[keep], counts[long_enough]
    if not len(counts):
        return []
    last = np.cumsum(counts) - 1
    first = last - counts + 1
    ends = np.stack([pts[first], pts[last]], axis=1).reshape(-1, 2)
    # float32 patterns (JAX without x64) are only good to ~1e-7 of the pane size
    join, push = 1e-7 * scale, 1e-5 * scale
    pairs = cKDTree(ends).query_pairs(join, output_type="ndarray")
    pairs = pairs[pairs[:, 0] // 2 != pairs[:, 1] // 2]
    shared = np.zeros(len(ends), bool)
    shared[pairs.ravel()] = True
    for i, j in pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]:
        ends[j] = ends[i]
    end_idx = np.stack([first, last], axis=1).ravel()
    inner_idx = np.stack([first + 1, last - 1], axis=1).ravel()
    d = pts[end_idx] - pts[inner_idx]
    norm = np.linalg.norm(d, axis=1)
    pushed = pts[end_idx] + d / np.where(norm > 0, norm, 1.0)[:, None] * push
    pts[end_idx] = np.where(shared[:, None], ends, pushed)
    return np.split(pts, last[:-1] + 1)


def cells_from_pattern(pattern, outline) -> list:
    """The cells (shapely Polygons, in the pattern frame) that ``pattern``'s cracks cut
    ``outline`` (a shapely Polygon or MultiPolygon) into; their areas sum to the outline's."""
    minx, miny, maxx, maxy = outline.bounds
    scale = max(maxx - minx, maxy - miny)
    lines = _prepared_lines(pattern, scale)
    if not lines:
        return list(shapely.get_parts(outline))
    # No clipping to the outline first: the outline's boundary is noded in with the cracks, so
    # every face polygonize returns lies wholly inside or wholly outside it, and the test
    # below drops the outside ones (clipping thousands of cracks costs more than the test).
    ids = np.repeat(np.arange(len(lines)), [len(ln) for ln in lines])
    cracks = shapely.multilinestrings(shapely.linestrings(np.concatenate(lines), indices=ids))
    noded = shapely.unary_union([cracks, outline.boundary])
    polys = shapely.get_parts(shapely.polygonize([noded]))
    # polygonize also closes the holes of an outline with holes: keep what lies inside it
    shapely.prepare(outline)
    areas = shapely.area(polys)
    inside = shapely.contains_properly(outline, shapely.point_on_surface(polys)) & (areas > 0)
    polys, areas = polys[inside], areas[inside]
    total = float(areas.sum())
    if abs(total - outline.area) > 1e-9 * outline.area:
        raise GlassfracError(
            f"internal: the crack cells cover {total:.12g} m^2 of a {outline.area:.12g} m^2 "
            "outline; please report this pattern"
        )
    return list(polys)


def _edge_table(cells):
    """Every boundary segment of ``cells``: its cell, its ring, its two end indices into the
    returned points, and a key that is the same for the two cells sharing it.

    Cells made by polygonize share their common boundary vertex for vertex (both sides come
    from the same noded crack line), so a shared edge is found by exact coordinates.
    """
    cells = shapely.orient_polygons(np.asarray(cells, dtype=object))
    rings, ring_cell = shapely.get_rings(cells, return_index=True)
    coords, ring_of = shapely.get_coordinates(rings, return_index=True)
    same = ring_of[1:] == ring_of[:-1]
    a = np.flatnonzero(same)
    a = a[np.any(coords[a] != coords[a + 1], axis=1)]  # repeated vertices: no edge
    p, q = coords[a], coords[a + 1]
    swap = (p[:, 0] > q[:, 0]) | ((p[:, 0] == q[:, 0]) & (p[:, 1] > q[:, 1]))
    lo, hi = np.where(swap[:, None], q, p), np.where(swap[:, None], p, q)
    _, key, count = np.unique(np.c_[lo, hi], axis=0, return_inverse=True, return_counts=True)
    key = key.ravel()
    return dict(cells=cells, coords=coords, ring_of=ring_of, ring_cell=ring_cell, start=a,
                cell=ring_cell[ring_of[a]], key=key, count=count[key],
                length=np.linalg.norm(q - p, axis=1))


def merge_small_cells(cells: list, min_area: float) -> tuple[list, int, int]:
    """Merge every cell below ``min_area`` [m^2] into the neighbour it shares the longest
    boundary with, smallest first, until none is left below it (or a small cell has no
    neighbour).

    The merging runs on the cells' adjacency graph (shared boundary lengths from the edge
    table), and each group of merged cells is unioned once at the end, so the cost does not
    grow with the number of merges.

    Returns the cells, the number of merges of real cells, and the number of slivers merged
    (cells below :data:`SLIVER` of the total area: float crumbs where crack ends meet, not
    shards; merged all the same, whatever ``min_area`` is).
    """
    cells = list(cells)
    if len(cells) < 2:
        return cells, 0, 0
    areas = shapely.area(np.array(cells, dtype=object))
    crumb = SLIVER * float(areas.sum())
    min_area = max(min_area, crumb)
    small = np.flatnonzero(areas < min_area)
    if not len(small):
        return cells, 0, 0
    edges = _edge_table(cells)
    inner = edges["count"] == 2
    order = np.argsort(edges["key"][inner], kind="stable")
    ends_cell = edges["cell"][inner][order].reshape(-1, 2)
    ends_len = edges["length"][inner][order][::2]
    nbr: dict[int, dict[int, float]] = {}
    for (i, j), length in zip(ends_cell.tolist(), ends_len.tolist()):
        if i == j:
            continue
        nbr.setdefault(i, {})
        nbr.setdefault(j, {})
        nbr[i][j] = nbr[i].get(j, 0.0) + length
        nbr[j][i] = nbr[j].get(i, 0.0) + length
    area = areas.astype(float).copy()
    owner = np.arange(len(cells))
    heap = [(float(area[i]), int(i)) for i in small]
    heapq.heapify(heap)
    merges = slivers = 0
    while heap:
        a, i = heapq.heappop(heap)
        if owner[i] != i or a != area[i]:
            continue
        links = nbr.get(i)
        if not links:
            continue
        # longest shared boundary; ties to the lowest index, so the result is reproducible
        best = min(links, key=lambda j: (-links[j], j))
        for k, length in links.items():
            del nbr[k][i]
            if k != best:
                nbr[best][k] = nbr[best].get(k, 0.0) + length
                nbr[k][best] = nbr[k].get(best, 0.0) + length
        del nbr[i]
        owner[i] = best
        area[best] += a
        if a < crumb:
            slivers += 1
        else:
            merges += 1
        if area[best] < min_area:
            heapq.heappush(heap, (float(area[best]), int(best)))
    root = owner.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    groups: dict[int, list[int]] = {}
    for i, r in enumerate(root.tolist()):
        groups.setdefault(r, []).append(i)
    result = []
    for r in sorted(groups):
        members = groups[r]
        if len(members) == 1:
            result.append(cells[r])
            continue
        merged = shapely.coverage_union_all([cells[i] for i in members])
        if merged.geom_type != "Polygon":
            merged = shapely.union_all([cells[i] for i in members])
        if merged.geom_type != "Polygon":
            raise GlassfracError(
                "internal: merging small cells made a cell in several parts; please report "
                "this pattern"
            )
        result.append(merged)
    return result, merges, slivers


def _rings(poly) -> list[np.ndarray]:
    """Exterior counter-clockwise, holes clockwise, without the closing point or repeats."""
    poly = shapely.orient_polygons(poly)
    out = []
    for ring in (poly.exterior, *poly.interiors):
        pts = np.asarray(ring.coords)[:-1]
        keep = np.any(pts != np.roll(pts, 1, axis=0), axis=1)
        pts = pts[keep]
        if len(pts) >= 3:
            out.append(pts)
    return out


# --- flat path ------------------------------------------------------------------------------
def extrude_cells(cells: list, slab: Slab):
    """Each cell extruded from ``slab.z0`` to ``slab.z1``, in world coordinates.

    Returns a list of (vertices (V, 3), faces (F, 3), crack_faces (F,) bool); crack faces are
    the walls not on the pane's outline. Faces come surface first (bottom cap, top cap, walls
    on the outline), crack walls after. Built for all cells in one vectorised pass; only the
    cap triangulation (:func:`manifold3d.triangulate`) runs per cell.
    """
    if not len(cells):
        return []
    e = _edge_table(cells)
    coords, ring_of, ring_cell = e["coords"], e["ring_of"], e["ring_cell"]
    n_cells = len(cells)
    # the ring points without the closing point or repeats, in ring order
    start = e["start"]
    pts = coords[start]
    pt_ring = ring_of[start]
    pt_cell = ring_cell[pt_ring]
    n_pts = len(pts)
    # an edge is a crack unless no other cell has it (then it is on the outline); a vertex
    # dropped by a union would break that pairing, so check against the outline's length
    outline_edge = e["count"] == 1
    perimeter = slab.outline.length
    if abs(float(e["length"][outline_edge].sum()) - perimeter) > 1e-9 * perimeter:
        boundary = slab.outline.boundary
        minx, miny, maxx, maxy = slab.outline.bounds
        tol = 1e-9 * max(maxx - minx, maxy - miny)
        mids = 0.5 * (pts + coords[start + 1])
        outline_edge = shapely.distance(shapely.points(mids), boundary) <= tol
    # next point around each ring (cyclic)
    ring_first = np.r_[True, pt_ring[1:] != pt_ring[:-1]]
    ring_last = np.r_[pt_ring[1:] != pt_ring[:-1], True]
    first_of = np.maximum.accumulate(np.where(ring_first, np.arange(n_pts), 0))
    nxt = np.where(ring_last, first_of, np.arange(n_pts) + 1)
    counts = np.bincount(pt_cell, minlength=n_cells)
    cell_start = np.r_[0, np.cumsum(counts)[:-1]]
    local = np.arange(n_pts) - cell_start[pt_cell]
    # caps: one triangulation per cell, of its rings (exterior ccw, holes cw)
    splits = np.flatnonzero(ring_first)
    ring_pts = np.split(pts, splits[1:])
    ring_owner = pt_cell[splits]
    cap_tris, cap_cell = [], []
    r = 0
    for c in range(n_cells):
        k = r
        while k < len(ring_pts) and ring_owner[k] == c:
            k += 1
        tri = np.asarray(manifold3d.triangulate(ring_pts[r:k]), dtype=np.int64).reshape(-1, 3)
        cap_tris.append(tri)
        cap_cell.append(np.full(len(tri), c))
        r = k
    tri = np.concatenate(cap_tris)
    tri_cell = np.concatenate(cap_cell)
    n_of = counts  # points per cell; top copies sit at local index + n
    i, j = local, local[nxt]
    nn = n_of[pt_cell]
    walls = np.concatenate([np.c_[i, j, j + nn], np.c_[i, j + nn, i + nn]])
    wall_cell = np.r_[pt_cell, pt_cell]
    wall_crack = np.r_[~outline_edge, ~outline_edge]
    faces = np.concatenate([tri[:, ::-1], tri + n_of[tri_cell][:, None], walls])
    face_cell = np.r_[tri_cell, tri_cell, wall_cell]
    crack = np.r_[np.zeros(2 * len(tri), bool), wall_crack]
    order = np.lexsort((crack, face_cell))
    faces, face_cell, crack = faces[order], face_cell[order], crack[order]
    # vertices: per cell its points at z0 then at z1
    zeros = np.full(n_pts, slab.z0)
    bottom = slab.frame.to_world(np.c_[pts, zeros])
    top = slab.frame.to_world(np.c_[pts, np.full(n_pts, slab.z1)])
    face_split = np.cumsum(np.bincount(face_cell, minlength=n_cells))[:-1]
    vert_split = np.cumsum(counts)[:-1]
    out = []
    for b, t, f, cr in zip(np.split(bottom, vert_split), np.split(top, vert_split),
                           np.split(faces, face_split), np.split(crack, face_split)):
        out.append((np.concatenate([b, t]), f, cr))
    return out


# --- general path ---------------------------------------------------------------------------
def _cross_section(geom) -> manifold3d.CrossSection:
    rings = []
    for poly in shapely.get_parts(geom):
        if poly.geom_type == "Polygon" and poly.area > 0:
            rings.extend(_rings(poly))
    return manifold3d.CrossSection(rings)


def to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    m = manifold3d.Manifold(
        manifold3d.Mesh64(
            np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            np.ascontiguousarray(mesh.faces, dtype=np.uint64),
        )
    )
    if m.status() != manifold3d.Error.NoError or m.is_empty():
        raise GlassfracError(
            f"manifold3d cannot use this mesh ({m.status()}): it must be a closed, oriented, "
            "non-self-intersecting surface; repair it (e.g. trimesh.repair) and try again"
        )
    return m.as_original()


def from_manifold(m: manifold3d.Manifold, original_id: int):
    """(vertices, faces, crack_faces) of a manifold; crack faces came from the cutters."""
    mesh = m.to_mesh64()
    verts = np.asarray(mesh.vert_properties, dtype=float)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    run_index = np.asarray(mesh.run_index, dtype=np.int64) // 3
    run_ids = np.asarray(mesh.run_original_id)
    per_face = np.repeat(run_ids, np.diff(run_index))
    return verts, faces, per_face != original_id


def cut_general(mesh: trimesh.Trimesh, cells: list, frame: Frame, *, progress=None):
    """Cut ``mesh`` into the prisms of ``cells`` (polygons in ``frame``'s u, v) along n.

    Returns a list of (cell index, manifold3d.Manifold) for every connected piece of glass,
    and the manifold3d original id of the mesh's own faces.
    """
    glass = to_manifold(mesh)
    original_id = glass.original_id()
    h = frame.to_local(mesh.vertices)[:, 2]
    margin = 0.01 * float(np.linalg.norm(mesh.extents))
    z0, height = float(h.min()) - margin, float(np.ptp(h)) + 2 * margin
    transform = frame.matrix()
    centroids = np.array([c.centroid.coords[0] for c in cells]).reshape(-1, 2)

    def prism(geom) -> manifold3d.Manifold:
        solid = _cross_section(geom).extrude(height).translate((0.0, 0.0, z0))
        return solid.transform(transform)

    # The cutter for one side B of a split is B grown outwards, minus the other side A: inside
    # the region R = A u B it is exactly B, and outside R (where this piece has no glass) its
    # walls stand clear of the walls of earlier cuts. Cutting with B itself would put new walls
    # coplanar on old ones, which manifold3d resolves into zero-volume slivers, slowly.
    grow = 1e-3 * float(np.ptp(frame.to_local(mesh.vertices)[:, :2], axis=0).max())
    leaves = []
    stack = [(glass, np.arange(len(cells)), None)]
    while stack:
        piece, idx, region = stack.pop()
        if piece.is_empty():
            continue
        if len(idx) == 1:
            for part in piece.decompose():
                leaves.append((int(idx[0]), part))
            if progress is not None:
                progress(1)
            continue
        c = centroids[idx]
        axis = int(np.argmax(np.ptp(c, axis=0)))
        order = idx[np.argsort(c[:, axis], kind="stable")]
        half = len(order) // 2
        a_idx, b_idx = order[:half], order[half:]
        ua = shapely.coverage_union_all([cells[i] for i in a_idx])
        ub = shapely.coverage_union_all([cells[i] for i in b_idx])
        cutter = prism(shapely.difference(shapely.buffer(ub, grow, join_style="mitre"), ua))
        in_b, in_a = piece.split(cutter)
        stack.append((in_b, b_idx, ub))
        stack.append((in_a, a_idx, ua))
    return leaves, original_id


def merge_small_pieces(pieces: list, min_volume: float) -> tuple[list, int, int]:
    """Union every piece (manifold3d.Manifold) below ``min_volume`` [m^3] with the piece it
    touches most (most vertices in common), smallest first.

    Returns the pieces, the number of merges, and the number of slivers removed: pieces below
    :data:`SLIVER` of the total volume are not shards but float crumbs (a few microns across)
    left where cutter walls meet the glass's own edges or each other; their volume, if any,
    shows in the reported volume error.
    """
    volumes = np.array([p.volume() for p in pieces])
    total = float(np.abs(volumes).sum())
    keep = volumes > SLIVER * total
    slivers = int(np.count_nonzero(~keep))
    pieces = [p for p, k in zip(pieces, keep) if k]
    volumes = volumes[keep]
    if len(pieces) < 2 or not np.any(volumes < min_volume):
        return pieces, 0, slivers
    verts = [np.asarray(p.to_mesh64().vert_properties)[:, :3] for p in pieces]
    allv = np.concatenate(verts)
    label = np.repeat(np.arange(len(pieces)), [len(v) for v in verts])
    scale = max(float(np.ptp(allv, axis=0).max()), 1e-12)
    tree = cKDTree(allv)
    owner = np.arange(len(pieces))
    members = {i: [i] for i in range(len(pieces))}

    def find(i):
        while owner[i] != i:
            owner[i] = owner[owner[i]]
            i = owner[i]
        return i

    merges = 0
    heap = [(v, i) for i, v in enumerate(volumes) if v < min_volume]
    heapq.heapify(heap)
    while heap:
        vol, i = heapq.heappop(heap)
        if find(i) != i or vol != volumes[i]:
            continue
        own = np.concatenate([verts[k] for k in members[i]])
        hits = tree.query_ball_point(own, 1e-7 * scale)
        labels = np.array([find(int(label[h])) for hs in hits for h in hs], dtype=int)
        labels = labels[labels != i]
        if len(labels) == 0:
            continue
        for j in np.argsort(-np.bincount(labels))[:3]:
            if np.bincount(labels)[j] == 0:
                break
            merged = pieces[j] + pieces[i]
            if len(merged.decompose()) == 1:
                break
        else:
            continue
        pieces[j] = merged
        volumes[j] = merged.volume()
        owner[i] = j
        members[j] += members.pop(i)
        merges += 1
        if volumes[j] < min_volume:
            heapq.heappush(heap, (volumes[j], j))
    return [p for i, p in enumerate(pieces) if find(i) == i], merges, slivers
