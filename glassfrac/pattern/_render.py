"""Pictures of crack patterns: SVG and PNG through matplotlib, byte-for-byte reproducible.

The drawing is of the pattern itself (for previews, reports and the README gallery): the pane
outline, cracks by kind (radial and branch darker and thicker, rings thinner), impact marks.
Photo-like renders with backgrounds and lighting are in :mod:`glassfrac.photo.synth`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._errors import GlassfracError

__all__ = ["render", "draw"]

_STYLE = {
    "radial": dict(color="#1b2a3a", lw=1.1),
    "branch": dict(color="#2f4f6f", lw=0.9),
    "concentric": dict(color="#5b7f9f", lw=0.7),
}


def draw(pattern, ax, *, impacts: bool = True, background: str = "#eef4f8") -> None:
    """Draw ``pattern`` on a matplotlib axes, in metres, equal aspect."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon

    ax.add_patch(Polygon(pattern.outline, closed=True, facecolor=background,
                         edgecolor="#333333", lw=1.2, zorder=0))
    for kind, style in _STYLE.items():
        lines = [c.points for c in pattern.cracks if c.kind == kind]
        if lines:
            ax.add_collection(LineCollection(lines, zorder=2 if kind != "concentric" else 1,
                                             capstyle="round", joinstyle="round", **style))
    if impacts:
        ax.plot(pattern.impacts[:, 0], pattern.impacts[:, 1], "o", ms=3, color="#c0392b", zorder=3)
    xmin, ymin = pattern.outline.min(axis=0)
    xmax, ymax = pattern.outline.max(axis=0)
    pad = 0.02 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.axis("off")


def render(pattern, path: str | Path, *, size_px: int = 800, title: str | None = None) -> Path:
    """Write ``pattern`` to ``path`` as SVG or PNG (by extension), ``size_px`` on its long side.

    The same pattern always gives the same bytes: no dates in the metadata and a fixed SVG
    id salt.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".svg", ".png"):
        raise GlassfracError(f"render: expected a .svg or .png path, got {str(path)!r}")
    span = np.ptp(pattern.outline, axis=0)
    aspect = float(span[1] / span[0]) if span[0] > 0 else 1.0
    dpi = 100
    w = size_px / dpi if aspect <= 1 else size_px / dpi / aspect
    h = w * aspect
    with plt.rc_context({"svg.hashsalt": "glassfrac", "svg.fonttype": "none"}):
        fig = plt.figure(figsize=(w, h + (0.3 if title else 0)), dpi=dpi)
        ax = fig.add_axes((0, 0, 1, h / (h + (0.3 if title else 0))))
        draw(pattern, ax)
        if title:
            fig.suptitle(title, fontsize=9, y=0.995)
        metadata = {"Date": None, "Creator": "glassfrac"} if ext == ".svg" else {"Software": "glassfrac"}
        fig.savefig(path, dpi=dpi, metadata=metadata)
        plt.close(fig)
    return path
