"""A quick look at fragments: an exploded 3D view (matplotlib, no GPU), crack faces tinted.

The pieces are pushed away from the overall centre of mass so the cracks open up; this is a
check picture for artists and reports, not a renderer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["preview"]


def preview(fragments, path: str | Path, *, explode: float = 0.06, dpi: int = 110) -> Path:
    """Write a PNG of ``fragments`` pulled apart by ``explode`` x their distance from the
    centre of mass (0: as cut)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    path = Path(path)
    meshes = fragments.exploded(explode)
    rng = np.random.default_rng(0)  # a fixed palette: the same picture every run
    tris, colors = [], []
    for f, m in zip(fragments, meshes):
        base = np.array([0.55, 0.75, 0.85]) + rng.uniform(-0.12, 0.12, 3)
        shade = np.clip(base, 0, 1)
        tris.append(m.triangles)
        c = np.tile(np.r_[shade, 0.9], (len(m.faces), 1))
        c[f.crack_faces] = [0.15, 0.35, 0.4, 1.0]
        colors.append(c)
    tris = np.concatenate(tris)
    colors = np.concatenate(colors)
    # light from above-left so faces read as solids
    normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    light = np.array([-0.4, -0.3, 0.87])
    colors[:, :3] *= (0.55 + 0.45 * np.abs(normals @ light))[:, None]

    fig = plt.figure(figsize=(7, 5.5), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colors, edgecolors="none"))
    lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=55, azim=-60)
    ax.set_axis_off()
    ax.set_title(f"{len(fragments)} fragments (pulled apart x{explode:g})")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
