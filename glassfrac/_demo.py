"""The demo: the whole pipeline on embedded default inputs, written to a report folder.

Each stage of the data flow adds a section (a function taking the output folder and returning
Markdown) to :data:`SECTIONS`; ``glassfrac demo`` runs them in order and writes ``report.md``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import click

# (material preset, thickness [m], speed [m/s], impactor mass [kg], diameter [m], label)
IMPACTS = [
    ("soda-lime", 4e-3, 5.0, 0.145, 0.074, "baseball at 18 km/h on a 4 mm window"),
    ("soda-lime", 4e-3, 20.0, 0.145, 0.074, "baseball at 72 km/h on a 4 mm window"),
    ("soda-lime", 2e-3, 10.0, 0.0067, 0.012, "marble at 10 m/s on 2 mm glass"),
    ("borosilicate", 3.3e-3, 10.0, 0.028, 0.019, "steel ball on a 3.3 mm borosilicate plate"),
    ("pmma", 3e-3, 50.0, 0.00026, 0.004, "4 mm steel bead at 50 m/s on 3 mm acrylic"),
    ("tempered", 6e-3, 8.0, 0.5, 0.05, "half-kilo steel ball on 6 mm tempered glass"),
]


def predictions_section(outdir: Path) -> str:
    """Predictions of the star-crack law for the embedded impacts, and a plot of the law."""
    import matplotlib

    matplotlib.use("Agg")
    import jax.numpy as jnp
    import matplotlib.pyplot as plt

    from .materials import get_material
    from .physics import StarCrackLaw, count_interval, mean_radial_count, predict

    law = StarCrackLaw()
    rows, records = [], []
    for key, h, v, mass, diam, label in IMPACTS:
        m = get_material(key)
        p = predict(m, h, v, law=law, impactor_mass=mass, impactor_diameter=diam)
        lo, hi = (int(x) for x in p.n_radial_interval)
        rec = {
            "label": label, "material": key, "thickness_m": h, "speed_m_s": v,
            "impactor_mass_kg": mass, "impactor_diameter_m": diam,
            "wave_speed_m_s": float(p.wave_speed), "v_star": float(p.v_star),
            "n_radial_mean": float(p.n_radial_mean), "n_radial_interval": [lo, hi],
            "kinetic_energy_J": float(p.kinetic_energy), "contact_time_s": float(p.contact_time),
        }
        records.append(rec)
        rows.append(
            f"| {label} | {rec['v_star']:.4g} | {rec['n_radial_mean']:.1f} | {lo}-{hi} | "
            f"{rec['kinetic_energy_J']:.3g} J | {rec['contact_time_s'] * 1e6:.0f} us |"
        )
        click.echo(f"{label}: {rec['n_radial_mean']:.1f} radial cracks (90%: {lo}-{hi})", err=True)
    (outdir / "predictions.json").write_text(json.dumps(records, indent=2))

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    speeds = jnp.geomspace(0.5, 100.0, 120)
    for key, h in [("soda-lime", 2e-3), ("soda-lime", 6e-3), ("pmma", 3e-3)]:
        m = get_material(key)
        mean = mean_radial_count(m, h, speeds, law)
        lo, hi = count_interval(mean, law.dispersion, 0.9)
        line = ax.plot(speeds, mean, label=f"{key}, {h * 1e3:g} mm")[0]
        ax.fill_between(speeds, lo, hi, color=line.get_color(), alpha=0.15, step="mid")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("impact speed [m/s]")
    ax.set_ylabel("radial cracks")
    ax.set_title("Star-crack law n = 1.7 V*^0.5 with 90% count band")
    ax.legend()
    fig.tight_layout()
    fig.savefig(outdir / "radial_law.png")
    plt.close(fig)
    return "\n".join([
        "## Radial-crack predictions",
        "",
        "Vandenberghe, Vermorel & Villermaux, Phys. Rev. Lett. 110, 174302 (2013): "
        "n = k V*^beta, k = 1.7, beta = 1/2; count interval from a negative binomial.",
        "",
        "| impact | V* | mean radials | 90% | kinetic energy | Hertz contact |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
        "![radial law](radial_law.png)",
        "",
        "Data: `predictions.json`.",
    ])


SECTIONS: list[Callable[[Path], str]] = [predictions_section]


def run_demo(outdir: str | Path) -> Path:
    """Run every demo section into ``outdir`` (created if needed) and return the report path."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    parts = ["# glassfrac demo", "", "Everything below was computed from embedded defaults."]
    for section in SECTIONS:
        parts += ["", section(outdir)]
    report = outdir / "report.md"
    report.write_text("\n".join(parts) + "\n")
    return report
