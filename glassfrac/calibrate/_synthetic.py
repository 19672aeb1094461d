"""Synthetic observation sets with known parameters: the recovery checks, the notebooks and the
shipped default calibration are made from these, so everything traces back to a seed.

:func:`simulate_counts` draws hand-count rows (radial counts from the negative binomial around
``k V*^beta`` at a true speed scattered around the nominal one); :func:`simulate_photos`
renders a photo set instead: patterns from :func:`glassfrac.pattern.generate` with the radial
count drawn from the same law, photographed by :func:`glassfrac.photo.synth.render_photo`;
:func:`write_manifest` writes rows as a CSV manifest with units in every cell.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np

from ..materials import get_material
from ..physics import StarCrackLaw, count_quantile, mean_radial_count

__all__ = ["simulate_counts", "simulate_photos", "write_manifest", "TRUTH"]

_quantiles = jax.jit(count_quantile)

# The parameters the shipped fixtures are drawn from (not the defaults, so a recovery check
# that returned the prior would fail).
TRUTH = {"k": 2.1, "beta": 0.45, "dispersion": 25.0}


def simulate_counts(n: int, *, key, truth: dict[str, float] = TRUTH,
                    materials=("soda-lime", "borosilicate"), speeds=(0.5, 40.0),
                    thicknesses=(2e-3, 10e-3), speed_sigma: float = 0.05) -> list[dict[str, Any]]:
    """``n`` manifest rows (dicts of unit strings) with radial counts drawn from ``truth``.

    Speeds [m/s] and thicknesses [m] are log-uniform over their ranges; each row's true speed
    is lognormal around its nominal speed with relative sd ``speed_sigma`` (the manifest states
    that sd), and the count is negative binomial around ``k V*^beta`` at the true speed.
    """
    k_mat, k_v, k_h, k_noise, k_count = jr.split(key, 5)
    law = StarCrackLaw(k=truth["k"], beta=truth["beta"], dispersion=truth["dispersion"])
    mats = np.asarray(jr.randint(k_mat, (n,), 0, len(materials)))
    lv = np.asarray(jr.uniform(k_v, (n,), minval=math.log(speeds[0]), maxval=math.log(speeds[1])))
    lh = np.asarray(jr.uniform(k_h, (n,), minval=math.log(thicknesses[0]),
                               maxval=math.log(thicknesses[1])))
    z = np.asarray(jr.normal(k_noise, (n,)))
    u = np.asarray(jr.uniform(k_count, (n,)))
    names = [materials[int(i)] for i in mats]
    # Round first so the manifest's cells are exactly the values the counts were drawn at.
    v = np.array([float(f"{x:.4g}") for x in np.exp(lv)])
    h = np.array([float(f"{x * 1e3:.3g}") * 1e-3 for x in np.exp(lh)])
    true_v = v * np.exp(math.log1p(speed_sigma) * z)
    mean = np.empty(n)
    for name in set(names):
        sel = np.array([x == name for x in names])
        mean[sel] = np.asarray(mean_radial_count(get_material(name), jnp.asarray(h[sel]),
                                                 jnp.asarray(true_v[sel]), law))
    counts = np.asarray(_quantiles(jnp.asarray(u), jnp.asarray(mean), law.dispersion))
    rows = []
    for i in range(n):
        rows.append({
            "label": f"synthetic-{i:03d}",
            "material": names[i],
            "thickness": f"{h[i] * 1e3:.3g} mm",
            "speed": f"{v[i]:.4g} m/s",
            "speed_sigma": f"{100 * speed_sigma:g} %" if speed_sigma > 0 else "",
            "radial_count": str(int(counts[i])),
        })
    return rows


def simulate_photos(n: int, outdir: str | Path, *, key, truth: dict[str, float] = TRUTH,
                    materials=("soda-lime", "borosilicate"), speeds=(2.0, 30.0),
                    thicknesses=(2e-3, 8e-3), size_px: int = 400, level: str = "easy",
                    pane_size=(1.0, 1.0)) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Render ``n`` photos of generated breaks into ``outdir``; return ``(rows, truths)``: the
    manifest rows (photo paths relative to ``outdir``) and each photo's ground truth.

    Materials cycle through ``materials``; speeds [m/s] and thicknesses [m] are log-uniform over
    their ranges (rounded to the precision written in the manifest). Each pattern's radial
    count is a negative-binomial draw from ``truth`` (k, beta, dispersion) at the written
    speed, so the manifest states the exact speed (no ``speed_sigma``). Photos are ``size_px``
    square JPEGs of the given :data:`~glassfrac.photo.synth.LEVELS` level; ``px_per_mm`` comes
    from the render, so crossing and ring radii convert to metres. ``truths`` holds the
    pattern's radial count, the render's truth (crossings just outside the crushed zone at
    ``count_radius_px``, the mean drawn width ``crack_width_px`` of the radial and branch
    cracks, rings, centre) and the parameters, so a recovery check can compare the analysis with them. All
    patterns share one generator capacity, so the generator compiles once.
    """
    import cv2

    from ..params import pattern_params
    from ..pattern import generate, rectangle
    from ..pattern._generate import Capacity
    from ..photo.synth import render_photo

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    k_v, k_h, k_cnt, k_pat = jr.split(key, 4)
    law = StarCrackLaw(k=truth["k"], beta=truth["beta"], dispersion=truth["dispersion"])
    lv = np.asarray(jr.uniform(k_v, (n,), minval=math.log(speeds[0]), maxval=math.log(speeds[1])))
    lh = np.asarray(jr.uniform(k_h, (n,), minval=math.log(thicknesses[0]),
                               maxval=math.log(thicknesses[1])))
    v = np.array([float(f"{x:.3g}") for x in np.exp(lv)])
    h = np.array([float(f"{x * 1e3:.2g}") * 1e-3 for x in np.exp(lh)])
    names = [materials[i % len(materials)] for i in range(n)]
    outline = rectangle(*pane_size)
    plist = [pattern_params(get_material(names[i]), float(h[i]), float(v[i]), law=law,
                            key=jr.fold_in(k_cnt, i), pane_size=pane_size) for i in range(n)]
    cap = Capacity.for_params(plist[0], outline)
    for p in plist[1:]:
        cap = cap.union(Capacity.for_params(p, outline))
    rows, truths = [], []
    for i, p in enumerate(plist):
        pattern = generate(p, key=jr.fold_in(k_pat, i), outline=outline, capacity=cap)
        image, t = render_photo(pattern, seed=i, level=level, size=(size_px, size_px))
        name = f"photo-{i:03d}.jpg"
        cv2.imwrite(str(outdir / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                    [cv2.IMWRITE_JPEG_QUALITY, 92])
        rows.append({
            "photo": name,
            "material": names[i],
            "thickness": f"{h[i] * 1e3:.2g} mm",
            "speed": f"{v[i]:.3g} m/s",
            "px_per_mm": f"{t['px_per_m'] * 1e-3:.6g}",
        })
        truths.append({
            "photo": name, "material": names[i], "thickness_m": float(h[i]), "speed_m_s": float(v[i]),
            "n_radial_pattern": int(p.n_radial), "n_radial_photo": int(t["n_radial"]),
            "count_radius_px": float(t["count_radius_px"]),
            "crack_width_px": float(np.mean(t["widths_px"])),
            "n_rings": int(t["n_rings"]), "center_xy": [float(c) for c in t["center_xy"]],
            "px_per_m": float(t["px_per_m"]), "truth": dict(truth),
        })
    return rows, truths


def write_manifest(rows: list[dict[str, Any]], path: str | Path) -> Path:
    """Write ``rows`` (dicts of cells) as a CSV manifest; columns in first-seen order."""
    path = Path(path)
    columns: list[str] = []
    for r in rows:
        for c in r:
            if c not in columns:
                columns.append(c)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in columns})
    return path
