"""The debug overlay: one PNG that shows what was counted, so a person can judge the number.

Drawn on the dimmed working image: crack pixels coloured by what they counted as (green
radial, blue ring, gray other), the centre (red cross), the crushed zone (orange circle), the
counting circles (yellow) with a red dot at each crossing counted, the rings found (cyan;
ellipses in an oblique view), other impacts in the photo (white diagonal crosses: not the one
counted), and a caption with the count, its interval and the warnings (in a band below the
picture, so that it hides none of it: a dicing square is often near the top). Without a star, the
caption gives the reason, and only the centre that was tried is drawn (a magenta cross), the
crack pixels coloured by how they lie around it. Tempered glass (fragments measured): every
fragment found is tinted a colour of its own, so that two fragments merged into one show as
one patch; the EN 12150-1 square counted is outlined in white, the fragments wholly in it
green (each counts 1) and those its edge cuts yellow (1/2 each), the 100 mm round the impact
that the count keeps out in pink, and in gray the pane's box as found (a thick line) and the
box the square was looked for in, 25 mm inside it (a thin one).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .._errors import GlassfracError

__all__ = ["render_overlay", "write_overlay"]

TRIED = (255, 0, 255)  # the cross of a centre that was tried, in a photo turned down
OTHER = (255, 255, 255)  # the diagonal cross of another impact, whose cracks were not counted
WHOLE = (40, 220, 40)  # a fragment wholly in the dicing square (counts 1)
CUT = (255, 220, 0)  # a fragment cut by the dicing square's edge (counts 1/2)
SQUARE = (255, 255, 255)  # the dicing square's outline
EXCLUDED = (255, 110, 190)  # the 100 mm round the impact kept out of the dicing count
SEARCHED = (170, 170, 170)  # the pane's box as found, and the box the square was looked for in
TINT = 0.35  # opacity of a fragment's own colour (its own and the photo's shading show through)
FILL = 0.6  # opacity of the colours of the fragments counted in the square


def render_overlay(measurement) -> np.ndarray:
    """The overlay of a :class:`Measurement` made with ``keep_debug=True``, as uint8 RGB: the
    picture at the working resolution, the caption in a band below it."""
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
    frags = dbg.get("fragments")
    if frags and "labels" in frags:
        _tint_fragments(img, frags)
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
    if frags and "square" in frags:
        _draw_dicing(img, frags)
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
    if m.fragments is not None:
        area = m.fragments.get("area_mm2") or m.fragments.get("area_px2")
        lines.append(f"fragments: {m.fragments['count']} (each its own tint)" + (
            "" if not area else f", median {area['median']:.3g} "
            + ("mm2" if "area_mm2" in m.fragments else "px2")))
    if m.dicing and m.dicing.get("count") is not None:
        d = m.dicing
        lines.append(f"dicing: {d['count']:.1f} fragments in the sparsest 50x50 mm square (white:"
                     f" {d['whole']} whole, green, + {d['cut']} cut by its edge, yellow, at 1/2)"
                     + ("; pink: the 100 mm round the impact, kept out"
                        if frags and frags.get("impact_exclusion") else "")
                     + "; gray: the pane as " + ("given" if m.pane_given else "found")
                     + ", and 25 mm inside it the box searched")
    elif m.dicing:
        lines.append(f"no dicing count: {m.dicing.get('reason')}")
    lines += [f"! {w}" for w in m.warnings]
    fs = max(0.4, img.shape[1] / 1800)
    chunks = [c for text in lines for c in _wrap(text, img.shape[1] - 20, fs)]
    step = int(24 * fs / 0.6)
    band = np.zeros((step * len(chunks) + int(14 * fs / 0.6), img.shape[1], 3), np.uint8)
    y = int(26 * fs / 0.6)
    for chunk in chunks:
        cv2.putText(band, chunk, (10, y), cv2.FONT_HERSHEY_SIMPLEX, fs, (255, 255, 255), 1,
                    cv2.LINE_AA)
        y += step
    return np.vstack([img, band])


def _tint_fragments(img: np.ndarray, frags: dict) -> None:
    """Each fragment of ``frags["labels"]`` tinted its own colour (one from its label, so the
    same photo is drawn alike), the fragments counted in the dicing square in shades of green
    (whole) or yellow (cut by its edge); in place on ``img`` (RGB, uint8)."""
    labels = frags["labels"]
    n = int(labels.max()) + 1
    rng = np.random.default_rng(0)
    hue = rng.uniform(0.0, 1.0, n)
    # Bright, saturated colours (HSV with S = 0.6, V = 1), none of them the counted ones.
    k = (np.arange(3)[None, :] * 1.0 / 3.0 + hue[:, None]) % 1.0
    colour = 255.0 * (1.0 - 0.6 * np.clip(np.abs(6.0 * k - 3.0) - 1.0, 0.0, 1.0))
    colour = colour[:, [0, 2, 1]]
    alpha = np.full(n, TINT)
    # The counted ones in shades of their colour, so that each stands apart from its neighbours.
    shade = rng.uniform(0.55, 1.0, n)
    for key, c in (("whole", WHOLE), ("cut", CUT)):
        ids = np.asarray(frags.get(key, []), int)
        colour[ids] = np.asarray(c, float)[None, :] * shade[ids, None]
        alpha[ids] = FILL
    colour[0], alpha[0] = 0.0, 0.0  # cracks and regions left out keep the photo
    a = alpha[labels][..., None]
    img[:] = np.round((1.0 - a) * img + a * colour[labels]).astype(np.uint8)


def _draw_dicing(img: np.ndarray, frags: dict) -> None:
    """The dicing square (white), the pane's box as found and the box the square was looked
    for in (gray, thick and thin) and the 100 mm round the impact kept out (pink), in place on
    ``img``."""
    import cv2

    x0, y0, x1, y1 = frags["pane"]
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), SEARCHED, 2, cv2.LINE_AA)
    x0, y0, x1, y1 = (int(round(v)) for v in frags["searched"])
    cv2.rectangle(img, (x0, y0), (x1, y1), SEARCHED, 1, cv2.LINE_AA)
    if frags.get("impact_exclusion"):
        (cx, cy), r = frags["impact_exclusion"]
        cv2.circle(img, (int(round(cx)), int(round(cy))), int(round(r)), EXCLUDED, 2, cv2.LINE_AA)
    x0, y0, x1, y1 = frags["square"]
    cv2.rectangle(img, (x0 - 1, y0 - 1), (x1, y1), SQUARE, 2, cv2.LINE_AA)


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
