"""Regenerate the README gallery: `make gallery` (or `.venv/bin/python docs/gallery.py`).

Six patterns on a 1 m x 1 m pane, every control derived from physics (pattern_params) except
where a caption says otherwise; seeds fixed, so the picture is reproducible.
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


if __name__ == "__main__":
    main()
