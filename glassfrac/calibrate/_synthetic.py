"""Synthetic observation sets with known parameters: the recovery checks, the notebooks and the
shipped default calibration are made from these, so everything traces back to a seed.

:func:`simulate_counts` draws hand-count rows (radial counts from the negative binomial around
``k V*^beta`` at a true speed scattered around the nominal one); :func:`write_manifest` writes
rows as a CSV manifest with units in every cell.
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

__all__ = ["simulate_counts", "write_manifest", "TRUTH"]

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
