"""Regenerate the README's pictures: `make gallery` (or `.venv/bin/python docs/gallery.py`).

gallery.png: six patterns on a 1 m x 1 m pane, every control derived from physics
(pattern_params) except where a caption says otherwise. tempered_overlay.jpg: the overlay of a
rendered broken tempered pane (glassfrac.photo.synth.render_dicing) analysed with its pixel
scale, beside the EN 12150-1 square it counted, enlarged. Seeds fixed, so the pictures are
reproducible.
"""

from __future__ import annotations

from pathlib import Path

import jax.random as jr
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import glassfrac as gf  # noqa: E402
from glassfrac.params import Impactor, pattern_params  # noqa: E402
from glassfrac.pattern import generate  # noqa: E402
from glassfrac.pattern._render import draw  # noqa: E402

BASEBALL = Impactor(mass=0.145, diameter=0.074)
MARBLE = Impactor(mass=0.02, diameter=0.025)

CASES = [
    ("soda-lime 4 mm, baseball 5 m/s", "soda-lime", 4e-3, [((0.0, 0.0), 5.0)], BASEBALL, {}),
    ("soda-lime 4 mm, baseball 20 m/s", "soda-lime", 4e-3, [((0.0, 0.0), 20.0)], BASEBALL, {}),
    ("soda-lime 2 mm, marble 15 m/s", "soda-lime", 2e-3, [((0.05, -0.1), 15.0)], MARBLE, {}),
    ("PMMA 3 mm, marble 30 m/s", "pmma", 3e-3, [((0.0, 0.0), 30.0)], MARBLE, {}),
    ("laminated 6 mm, baseball 15 m/s, terminating edge 35 cm", "laminated", 6e-3,
     [((0.0, 0.0), 15.0)], BASEBALL, {"terminate": True, "terminate_distance": 0.35}),
    ("two impacts: 12 m/s, then 8 m/s", "soda-lime", 4e-3,
     [((-0.15, -0.1), 12.0), ((0.22, 0.2), 8.0)], BASEBALL, {}),
]


def main(out: Path = Path(__file__).resolve().parent / "gallery.png") -> Path:
    fig, axes = plt.subplots(2, 3, figsize=(12, 8.4), dpi=100)
    for ax, (title, material, h, impacts, impactor, overrides) in zip(axes.flat, CASES):
        m = gf.get_material(material)
        keys = jr.split(jr.key(len(title)), len(impacts) + 1)
        plist = [
            pattern_params(m, h, v, impact=pos, impactor=impactor, key=k, **overrides)
            for (pos, v), k in zip(impacts, keys[1:])
        ]
        pattern = generate(plist, key=keys[0])
        draw(pattern, ax)
        n = ", ".join(str(p.n_radial) for p in plist)
        ax.set_title(f"{title}\n{n} radials", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, metadata={"Software": "glassfrac"})
    print("written", out)
    return out


def tempered(out: Path = Path(__file__).resolve().parent / "tempered_overlay.jpg") -> Path:
    import cv2
    import numpy as np

    from glassfrac.photo import analyze
    from glassfrac.photo._overlay import render_overlay
    from glassfrac.photo.synth import render_dicing

    img, truth = render_dicing(seed=964650, level="medium")
    m = analyze(img, pixel_scale=truth["px_per_mm"] * 1000.0, keep_debug=True)
    pic = render_overlay(m)
    rows = m.debug["crack_map"].gray.shape[0]
    x0, y0, x1, y1 = m.debug["fragments"]["square"]
    pad = (x1 - x0) // 4
    zoom = pic[max(0, y0 - pad):y1 + pad, max(0, x0 - pad):x1 + pad]
    zoom = cv2.resize(zoom, None, fx=rows / zoom.shape[0], fy=rows / zoom.shape[0],
                      interpolation=cv2.INTER_NEAREST)
    top = np.hstack([pic[:rows], np.zeros((rows, 8, 3), np.uint8), zoom])
    band = pic[rows:]
    both = np.vstack([top, np.pad(band, ((0, 0), (0, top.shape[1] - band.shape[1]), (0, 0)))])
    both = cv2.resize(both, None, fx=0.75, fy=0.75, interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(out), cv2.cvtColor(both, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 88])
    print("written", out, f"(dicing count {m.dicing['count']:g}, true {truth['dicing_count']:g})")
    return out


if __name__ == "__main__":
    main()
    tempered()
