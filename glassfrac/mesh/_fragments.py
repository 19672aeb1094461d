"""The shards: each a watertight mesh with mass, centroid, inertia, initial velocity and the
mask of its new crack faces, and the :class:`Fragments` result that holds them with the
checks an artist needs (volume error against the original, merges of tiny cells).

Faces of each fragment are ordered original surface first, crack faces after, so the two face
groups are contiguous runs (exporters store one start index; renderers bind two materials).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import trimesh

__all__ = ["Fragment", "Fragments", "make_fragment", "make_fragments", "mass_properties"]


@dataclasses.dataclass
class Fragment:
    """One piece of glass, in the frame of the input mesh (SI units).

    Attributes:
        id: index in :class:`Fragments` (0 is nearest the first impact).
        name: ``"fragment_0007"``.
        mesh: watertight ``trimesh.Trimesh``.
        volume: [m^3].
        mass: density x volume [kg].
        centroid: (3,) centre of mass [m].
        inertia: (3, 3) inertia tensor about the centroid in world axes (the input mesh's
            frame) [kg m^2], density x the mesh's second-moment integrals; symmetric positive
            definite, principal moments obey the triangle inequality.
        velocity: (3,) initial linear velocity [m/s] from the force falloff.
        crack_faces: (n_faces,) bool, True for the new crack faces.
        cell: index of the pattern cell it came from.
        impact_distance: distance [m] from the first impact point to the fragment.
    """

    id: int
    name: str
    mesh: trimesh.Trimesh
    volume: float
    mass: float
    centroid: np.ndarray
    inertia: np.ndarray
    velocity: np.ndarray
    crack_faces: np.ndarray
    cell: int = -1
    impact_distance: float = 0.0

    @property
    def crack_face_start(self) -> int:
        """Index of the first crack face (faces are sorted surface first)."""
        return int(np.count_nonzero(~self.crack_faces))

    def extras(self) -> dict[str, Any]:
        """What exporters attach to the fragment's node (JSON-ready)."""
        return {
            "glassfrac_id": int(self.id),
            "name": self.name,
            "cell": int(self.cell),
            "mass_kg": float(self.mass),
            "volume_m3": float(self.volume),
            "centroid_m": [float(x) for x in self.centroid],
            "velocity_m_s": [float(x) for x in self.velocity],
            "inertia_kg_m2": [[float(x) for x in row] for row in self.inertia],
            "crack_face_start": self.crack_face_start,
            "n_faces": int(len(self.crack_faces)),
        }


def mass_properties(pieces, density: float):
    """Volumes [m^3], centroids (K, 3) [m] and inertia tensors (K, 3, 3) [kg m^2] about the
    centroids, in world axes, of closed triangle meshes ``pieces`` (a list of (vertices,
    faces, ...)) of uniform ``density`` [kg/m^3], all in one vectorised pass.

    The divergence-theorem integrals of Eberly ("Polyhedral Mass Properties", 2002) summed
    per piece. Each piece is integrated about its own first vertex, not the world origin, so a
    small shard far from the origin keeps its precision (the parallel-axis shift back to the
    centroid then subtracts nearly equal numbers only at the shard's own scale).
    """
    n_tri = np.array([len(p[1]) for p in pieces], dtype=np.int64)
    ref = np.array([np.asarray(p[0], float)[0] for p in pieces]).reshape(-1, 3)
    tris = np.concatenate([np.asarray(p[0], float)[np.asarray(p[1])] for p in pieces])
    owner = np.repeat(np.arange(len(pieces)), n_tri)
    tris = tris - ref[owner][:, None, :]
    # (vertex, coordinate, triangle): every operand below is a contiguous row of length N
    p0, p1, p2 = np.ascontiguousarray(tris.transpose(1, 2, 0))
    e1, e2 = p1 - p0, p2 - p0
    d = np.stack([e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                  e1[0] * e2[1] - e1[1] * e2[0]])
    t0 = p0 + p1
    f1 = t0 + p2
    t1 = p0 * p0
    t2 = t1 + p1 * t0
    f2 = t2 + p2 * f1
    f3 = p0 * t1 + p1 * t2 + p2 * f2
    g0 = f2 + p0 * (f1 + p0)
    g1 = f2 + p1 * (f1 + p1)
    g2 = f2 + p2 * (f1 + p2)
    terms = np.stack([
        d[0] * f1[0],
        d[0] * f2[0], d[1] * f2[1], d[2] * f2[2],
        d[0] * f3[0], d[1] * f3[1], d[2] * f3[2],
        # the products x*y, y*z, z*x
        *[d[a] * (p0[b] * g0[a] + p1[b] * g1[a] + p2[b] * g2[a])
          for a, b in ((0, 1), (1, 2), (2, 0))],
    ], axis=1)
    if np.all(n_tri > 0):
        integral = np.add.reduceat(terms, np.r_[0, np.cumsum(n_tri)[:-1]], axis=0)
    else:
        integral = np.zeros((len(pieces), 10))
        np.add.at(integral, owner, terms)
    integral *= np.array([1 / 6, 1 / 24, 1 / 24, 1 / 24, 1 / 60, 1 / 60, 1 / 60,
                          1 / 120, 1 / 120, 1 / 120])
    volume = integral[:, 0]
    safe = np.where(volume != 0, volume, 1.0)
    c = integral[:, 1:4] / safe[:, None]
    xx, yy, zz = integral[:, 4], integral[:, 5], integral[:, 6]
    xy = integral[:, 7] - volume * c[:, 0] * c[:, 1]
    yz = integral[:, 8] - volume * c[:, 1] * c[:, 2]
    zx = integral[:, 9] - volume * c[:, 2] * c[:, 0]
    sx = xx - volume * c[:, 0] ** 2
    sy = yy - volume * c[:, 1] ** 2
    sz = zz - volume * c[:, 2] ** 2
    inertia = np.empty((len(pieces), 3, 3))
    inertia[:, 0, 0] = sy + sz
    inertia[:, 1, 1] = sx + sz
    inertia[:, 2, 2] = sx + sy
    inertia[:, 0, 1] = inertia[:, 1, 0] = -xy
    inertia[:, 1, 2] = inertia[:, 2, 1] = -yz
    inertia[:, 0, 2] = inertia[:, 2, 0] = -zx
    return volume, c + ref, inertia * density


def make_fragments(
    pieces, density: float, *, cells=None, first_id: int = 0,
) -> list[Fragment]:
    """:class:`Fragment` objects from raw ``pieces`` (vertices (V, 3), faces (F, 3),
    crack_faces (F,) bool; world frame [m]) of ``density`` [kg/m^3], ids from ``first_id``."""
    if not len(pieces):
        return []
    volume, centroid, inertia = mass_properties(pieces, density)
    out = []
    for k, (vertices, faces, crack) in enumerate(pieces):
        if len(crack) > 1 and np.any(crack[1:] < crack[:-1]):
            order = np.argsort(crack, kind="stable")
            faces, crack = faces[order], crack[order]
        # a visual handed in skips trimesh's own default-visual set-up (most of its
        # construction time); it is the same empty ColorVisuals trimesh would make
        mesh = trimesh.Trimesh(vertices, faces, process=False, validate=False,
                               visual=trimesh.visual.ColorVisuals())
        index = first_id + k
        out.append(Fragment(
            id=index,
            name=fragment_name(index),
            mesh=mesh,
            volume=float(volume[k]),
            mass=float(volume[k] * density),
            centroid=centroid[k],
            inertia=inertia[k],
            velocity=np.zeros(3),
            crack_faces=crack,
            cell=-1 if cells is None else int(cells[k]),
        ))
    return out


def make_fragment(
    index: int, vertices: np.ndarray, faces: np.ndarray, crack: np.ndarray, density: float,
    *, cell: int = -1,
) -> Fragment:
    """One :class:`Fragment` from raw arrays (world frame [m])."""
    return make_fragments([(vertices, faces, crack)], density, cells=[cell], first_id=index)[0]


def fragment_name(index: int) -> str:
    return f"fragment_{index:04d}"


@dataclasses.dataclass
class Fragments:
    """The result of :func:`glassfrac.mesh.fracture`.

    Attributes:
        fragments: the pieces, nearest the first impact first.
        original_volume: volume of the input mesh [m^3].
        volume_error: |sum of fragment volumes - original| / original.
        merges: cells or pieces below the minimum size merged into a neighbour.
        pattern: the crack pattern that was cut (in the pattern frame).
        material: the glass.
        impacts: the impacts, in time order (snapped onto the surface).
        path: "flat" (exact extrusion) or "general" (manifold3d booleans).
        frame: (4, 4) pattern frame to world matrix (pattern (x, y) and the normal as z).
        params: the pattern controls used, one per impact.
        timings: seconds spent per stage.
        slivers: float crumbs (cells or pieces below 1e-9 of the area or volume) where crack
            ends or cutter walls meet: cells are merged into a neighbour, pieces of the
            general path removed (their volume, if any, is in ``volume_error``).
    """

    fragments: list[Fragment]
    original_volume: float
    volume_error: float
    merges: int
    pattern: Any
    material: Any
    impacts: list
    path: str = "flat"
    frame: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))
    params: list = dataclasses.field(default_factory=list)
    timings: dict[str, float] = dataclasses.field(default_factory=dict)
    slivers: int = 0

    def __len__(self) -> int:
        return len(self.fragments)

    def __iter__(self) -> Iterator[Fragment]:
        return iter(self.fragments)

    def __getitem__(self, i) -> Fragment:
        return self.fragments[i]

    @property
    def total_volume(self) -> float:
        return float(sum(f.volume for f in self.fragments))

    @property
    def total_mass(self) -> float:
        return float(sum(f.mass for f in self.fragments))

    def summary(self) -> dict[str, Any]:
        """Counts and checks, JSON-ready."""
        return {
            "fragments": len(self.fragments),
            "path": self.path,
            "original_volume_m3": self.original_volume,
            "fragment_volume_m3": self.total_volume,
            "volume_error": self.volume_error,
            "merges": int(self.merges),
            "slivers_removed": int(self.slivers),
            "mass_kg": self.total_mass,
            "cracks": len(self.pattern.cracks) if self.pattern is not None else 0,
            "moving_fragments": int(sum(np.any(f.velocity != 0) for f in self.fragments)),
            "timings_s": dict(self.timings),
        }

    def save(self, path: str | Path, *, force: bool = False) -> Path:
        """Write to ``.glb``, ``.obj``, ``.usd``, ``.usda`` or ``.usdc`` (by extension)."""
        from ._export import export

        return export(self, path, force=force)

    def exploded(self, factor: float = 0.05) -> list[trimesh.Trimesh]:
        """Copies of the fragment meshes pushed away from the overall centroid by
        ``factor`` x their distance to it (to see the pieces in a preview)."""
        centre = sum(f.centroid * f.mass for f in self.fragments) / max(self.total_mass, 1e-300)
        out = []
        for f in self.fragments:
            m = f.mesh.copy()
            m.apply_translation(factor * (f.centroid - centre))
            out.append(m)
        return out
