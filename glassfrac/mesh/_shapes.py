"""Glass meshes the project makes itself: a flat pane and a curved windshield.

``pane_mesh`` is the box the CLI's ``--pane W,H,T`` stands for; ``windshield`` is a doubly
curved shell of constant thickness, the fixture for the general (manifold3d) cutting path and
its benchmark. Both are watertight and outward-oriented, in metres.
"""

from __future__ import annotations

import numpy as np
import trimesh

from .._errors import GlassfracError

__all__ = ["pane_mesh", "windshield"]


def pane_mesh(width: float, height: float, thickness: float) -> trimesh.Trimesh:
    """A ``width`` x ``height`` x ``thickness`` [m] box centred on the origin, thickness along z
    (the top face is at ``z = thickness / 2``)."""
    for name, value in (("width", width), ("height", height), ("thickness", thickness)):
        if not (np.isfinite(value) and value > 0):
            raise GlassfracError(f"pane_mesh: {name} must be > 0 m, got {value!r}")
    return trimesh.creation.box(extents=(float(width), float(height), float(thickness)))


def windshield(
    width: float = 1.4,
    height: float = 0.8,
    thickness: float = 0.005,
    *,
    sag: float = 0.12,
    cross_sag: float = 0.04,
    resolution: tuple[int, int] = (100, 50),
) -> trimesh.Trimesh:
    """A curved windshield: a shell of constant ``thickness`` [m] over a ``width`` x ``height``
    [m] footprint, bowed by ``sag`` [m] across its width and ``cross_sag`` [m] across its
    height (the centre is highest, at z = 0, with the outer surface facing +z).

    ``resolution`` (nu, nv) quads per surface; the default gives 20,300 triangles.
    """
    nu, nv = (int(r) for r in resolution)
    if nu < 2 or nv < 2:
        raise GlassfracError(f"windshield: resolution must be at least (2, 2), got {resolution}")
    if not (thickness > 0 and width > 0 and height > 0):
        raise GlassfracError("windshield: width, height and thickness must be > 0 m")
    a, b = width / 2.0, height / 2.0
    x, y = np.meshgrid(np.linspace(-a, a, nu + 1), np.linspace(-b, b, nv + 1), indexing="ij")
    z = -sag * (x / a) ** 2 - cross_sag * (y / b) ** 2
    # the inner surface is the outer one offset along its normal, so the glass keeps its
    # thickness everywhere (a vertical offset would thin it where the shell is steep)
    dzdx = -2 * sag * x / a**2
    dzdy = -2 * cross_sag * y / b**2
    normal = np.stack([-dzdx, -dzdy, np.ones_like(z)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    outer = np.stack([x, y, z], axis=-1)
    inner = outer - thickness * normal
    n_grid = (nu + 1) * (nv + 1)
    vertices = np.concatenate([outer.reshape(-1, 3), inner.reshape(-1, 3)])

    idx = np.arange(n_grid).reshape(nu + 1, nv + 1)
    i00, i10 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    i01, i11 = idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    top = np.concatenate([np.c_[i00, i10, i11], np.c_[i00, i11, i01]])
    bottom = top[:, ::-1] + n_grid
    # the rim: walk the boundary of the grid counter-clockwise (seen from +z) and join the
    # outer and inner loops with quads
    ring = np.concatenate([idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]])
    r0, r1 = ring, np.roll(ring, -1)
    side = np.concatenate([np.c_[r0, r0 + n_grid, r1 + n_grid], np.c_[r0, r1 + n_grid, r1]])
    faces = np.concatenate([top, bottom, side])
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh
