"""`glassfrac materials`: the shipped presets with their values and sources."""

from __future__ import annotations

import click

from ._common import emit_json


@click.command("materials")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def materials_cmd(as_json):
    """List the material presets with their values and sources."""
    from ..materials import list_materials

    presets = list_materials()
    if as_json:
        emit_json([
            {"key": p.key, "aliases": list(p.aliases), **p.material.to_dict(),
             "sources": p.sources, "warning": p.warning}
            for p in presets
        ])
        return
    header = f"{'key':<18} {'E [GPa]':>8} {'nu':>5} {'rho':>6} {'Gamma [J/m2]':>13} {'K_Ic':>6} {'strength':>9} {'surface':>8}  name"
    click.echo(header)
    for p in presets:
        m = p.material
        strength = float(m.tensile_strength)
        s = "-" if strength != strength else f"{strength / 1e6:.0f} MPa"
        click.echo(
            f"{p.key:<18} {float(m.youngs_modulus) / 1e9:>8.1f} {float(m.poisson_ratio):>5.2f} "
            f"{float(m.density):>6.0f} {float(m.fracture_energy):>13.4g} "
            f"{float(m.toughness) / 1e6:>6.2f} {s:>9} {float(m.surface_stress) / 1e6:>4.0f} MPa  {m.name}"
        )
    click.echo("\nK_Ic in MPa m^0.5; surface = residual surface compression. Sources: "
               "`glassfrac materials --json`.")
