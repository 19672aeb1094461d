"""The debug overlay: one PNG that shows what was counted, so a person can judge the number.

Drawn on the dimmed working image: crack pixels coloured by what they counted as (green
radial, blue ring, gray other), the centre (red cross), the crushed zone (orange circle), the
counting circles (yellow) with a red dot at each crossing counted, the rings found (cyan;
ellipses in an oblique view), other impacts in the photo (white diagonal crosses: not the one
counted), and a caption with the count, its interval and the warnings. Without a star, the
caption gives the reason, and only the centre that was tried is drawn (a magenta cross), the
crack pixels coloured by how they lie around it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._errors import GlassfracError

__all__ = ["render_overlay", "write_overlay"]

TRIED = (255, 0, 255)  # the cross of a centre that was tried, in a photo turned down
OTHER = (255, 255, 255)  # the diagonal cross of another impact, whose cracks were not counted


def render_overlay(measurement) -> np.ndarray:
    """The overlay of a :class:`Measurement` made with ``keep_debug=True``, as uint8 RGB at
    the working resolution."""
    import cv2

    dbg = measurement.debug
    if not dbg or "crack_map" not in dbg:
        raise GlassfracError(
            "this measurement kept no working maps; call analyze(..., keep_debug=True) to draw "
            "its overlay"
        )
    cm = dbg["crack_map"]
    base = (cm.gray * 0.55 * 255).astype(np.uint8)
    img = np.stack([base] * 3, axis=-1)
    img[cm.skeleton] = (150, 150, 150)
    counts = dbg.get("counts")
    m = measurement
    if counts is not None:
        img[counts.ring_mask] = (60, 140, 255)
        img[counts.radial_mask] = (40, 220, 40)
        cx, cy = dbg["center"]
        c = (int(round(cx)), int(round(cy)))
        if m.found:
            # The counting annulus (thin) and the circle the count was read on, with its
            # crossings. (A photo turned down has no count: its circles are not drawn.)
            for r in counts.count_radii[[0, -1]]:
                cv2.circle(img, c, int(round(r)), (160, 150, 0), 1, cv2.LINE_AA)
            cv2.circle(img, c, int(round(counts.count_radius)), (255, 230, 0), 1, cv2.LINE_AA)
            for pts in counts.crossing_points:
                for x, y in pts:
                    cv2.circle(img, (int(round(x)), int(round(y))), 3, (255, 40, 40), -1,
                               cv2.LINE_AA)
            if counts.crushed_radius > 0:
                cv2.circle(img, c, int(round(counts.crushed_radius)), (255, 140, 0), 2,
                           cv2.LINE_AA)
            q, phi = counts.squash
            for r in counts.ring_radii:
                # An ellipse in an oblique view: q times r along phi, r across.
                cv2.ellipse(img, c, (int(round(q * r)), int(round(r))), math.degrees(phi), 0,
                            360, (0, 230, 230), 1, cv2.LINE_AA)
        arm = max(6, int(0.015 * max(img.shape)))
        colour = (255, 0, 0) if m.found else TRIED
        cv2.line(img, (c[0] - arm, c[1]), (c[0] + arm, c[1]), colour, 2, cv2.LINE_AA)
        cv2.line(img, (c[0], c[1] - arm), (c[0], c[1] + arm), colour, 2, cv2.LINE_AA)
        scale = m.working_scale or 1.0
        for ox, oy in m.other_impacts_xy:
            # Another impact, not counted: a diagonal cross.
            o = (int(round(ox * scale)), int(round(oy * scale)))
            cv2.line(img, (o[0] - arm, o[1] - arm), (o[0] + arm, o[1] + arm), OTHER, 2, cv2.LINE_AA)
            cv2.line(img, (o[0] - arm, o[1] + arm), (o[0] + arm, o[1] - arm), OTHER, 2, cv2.LINE_AA)
    if m.found:
        lines = [
            f"radials: {m.n_radial} (range {m.n_radial_interval[0]}-{m.n_radial_interval[1]})"
            f"   rings: {m.n_rings}"
            + ("" if (m.ring_axis_ratio or 1) >= 1 else
               f" (ellipses, short axis {m.ring_axis_ratio:.2f} of the long: an oblique view)"),
            f"centre ({m.center_xy[0]:.0f}, {m.center_xy[1]:.0f}) px"
            + ("" if m.center_support is None else f", {100 * m.center_support:.0f}% of cracks point at or circle it")
            + ("  [given]" if m.center_given else ""),
        ]
    else:
        lines = [f"NOT FOUND: {m.reason}"]
        if counts is not None:
            lines.append("the magenta cross: the " + ("given" if m.center_given else "best")
                         + " centre, where no count was made (the cracks green where they "
                         "point at it)")
    if m.dicing and m.dicing.get("count") is not None:
        lines.append(f"dicing: {m.dicing['count']:.1f} fragments in the sparsest 50x50 mm square")
    lines += [f"! {w}" for w in m.warnings]
    fs = max(0.4, img.shape[1] / 1800)
    y = int(28 * fs / 0.6)
    for text in lines:
        for chunk in _wrap(text, img.shape[1] - 20, fs):
            # A dark outline from the same thin strokes shifted around (a thicker stroke would
            # also space the letters wider, and its text would run past the white one).
            for dx, dy in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
                cv2.putText(img, chunk, (10 + 2 * dx, y + 2 * dy), cv2.FONT_HERSHEY_SIMPLEX, fs,
                            (0, 0, 0), 1, cv2.LINE_AA)
            cv2.putText(img, chunk, (10, y), cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 255), 1,
                        cv2.LINE_AA)
            y += int(24 * fs / 0.6)
    return img


def _wrap(text: str, width: int, scale: float) -> list[str]:
    """``text`` in lines no wider than ``width`` [px] as OpenCV draws them at ``scale``."""
    import cv2

    def fits(t):
        return cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] <= width

    out, line = [], ""
    for word in text.split():
        if line and not fits(f"{line} {word}"):
            out.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return out + ([line] if line else [])


def write_overlay(measurement, path: str | Path) -> Path:
    """Write the overlay of ``measurement`` as a PNG at ``path`` (the folder must exist)."""
    import cv2

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise GlassfracError(f"overlays are PNG files: expected a .png path, got {str(path)!r}")
    if not path.parent.is_dir():
        raise GlassfracError(f"the folder {str(path.parent)!r} for the overlay does not exist")
    img = render_overlay(measurement)
    if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
        raise GlassfracError(f"could not write the overlay {str(path)!r}")
    return path
