"""`glassfrac fracture`: cut a mesh (or a pane made on the spot) into fragments and export them.

Uses the pattern flags of `glassfrac generate` (the same :data:`PATTERN_FLAGS` and their
checks), the material flags, an optional calibration file, and writes GLB, OBJ or USD with an
optional preview picture. Summary on stdout (``--json`` for JSON), progress on stderr.
"""

from __future__ import annotations

import time
from pathlib import Path

import click

from .._errors import GlassfracError
from ._common import SEED, Quantity, QuantityList, emit_json, material_options, positive, resolve_material, table
from ._generate import PATTERN_FLAGS, check_output, overrides_from_flags

OUTPUTS = (".glb", ".obj", ".usd", ".usda", ".usdc")


class Vector(QuantityList):
    """Three comma-separated quantities; a bare number is taken in SI units (``unit``)."""

    def __init__(self, kind: str, unit: str, example: str):
        super().__init__(kind, 3, example)
        self.unit = unit

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        if len(str(value).split(",")) not in self.counts:
            # Refused as given (before bare numbers get their unit).
            return super().convert(str(value), param, ctx)
        parts = []
        for part in str(value).split(","):
            try:
                float(part)
                parts.append(f"{part.strip()} {self.unit}")
            except ValueError:
                parts.append(part)
        return super().convert(",".join(parts), param, ctx)


def _pattern_flags(func):
    for flag, field, kind, text in reversed(PATTERN_FLAGS):
        func = click.option(flag, field, type=kind, default=None, help=text)(func)
    return func


@click.command("fracture")
@click.argument("mesh_path", required=False, type=click.Path(dir_okay=False))
@click.option("--pane", type=Vector("length", "m", "1,1,6mm"),
              help="Instead of MESH: a W,H,T box centred at the origin, thickness along z "
                   "(bare numbers in m).")
@click.option("--impact", required=True, type=Vector("length", "m", "0,0,3mm"),
              help="Impact point X,Y,Z on the surface (bare numbers in m).")
@click.option("--velocity", required=True, type=Vector("speed", "m/s", "0,0,-10"),
              help="Impactor velocity VX,VY,VZ (bare numbers in m/s).")
@click.option("--impactor-mass", type=Quantity("mass"), help="Impactor mass, e.g. '145 g'.")
@click.option("--impactor-diameter", type=Quantity("length"), help="Impactor diameter, e.g. '74 mm'.")
@material_options
@click.option("--calibration", type=click.Path(dir_okay=False),
              help="Calibration file (from `glassfrac calibrate`) for the crack law.")
@_pattern_flags
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Random seed: the same seed gives the same fragments.")
@click.option("--min-fragment-volume", type=float, default=None,
              help="Pieces below this volume [m^3] are merged into a neighbour (default (h/4)^2 h).")
@click.option("-o", "--output", required=True, help="Output: .glb, .obj, .usd, .usda or .usdc.")
@click.option("--preview", type=click.Path(dir_okay=False), help="Also write a PNG of the fragments.")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def fracture_cmd(mesh_path, pane, impact, velocity, impactor_mass, impactor_diameter,
                 material_name, material_file, youngs, poisson, density, fracture_energy,
                 toughness, calibration, seed, min_fragment_volume, output, preview, force,
                 as_json, **flags):
    """Break MESH (or --pane W,H,T) at --impact with --velocity into fragments."""
    inputs = (mesh_path, calibration, material_file)
    out = check_output(output, force, OUTPUTS, inputs=inputs)
    if out.suffix.lower() == ".obj":  # the OBJ's materials go beside it
        check_output(str(out.with_suffix(".mtl")), force, (".mtl",), inputs=inputs)
    if preview is not None:
        check_output(preview, force, (".png",), inputs=inputs + (output,), hint="--preview")
    if (mesh_path is None) == (pane is None):
        raise click.UsageError("give either a MESH file or --pane W,H,T (not both)")
    if pane is not None:
        for v in pane:
            positive("--pane", v, "m")
    positive("--impactor-mass", impactor_mass, "kg")
    positive("--impactor-diameter", impactor_diameter, "m")
    if min_fragment_volume is not None:
        positive("--min-fragment-volume", min_fragment_volume, "m^3", allow_zero=True)
    if calibration is not None and not Path(calibration).is_file():
        raise click.BadParameter(f"file {calibration!r} does not exist", param_hint="--calibration")
    overrides = overrides_from_flags(flags)
    material = resolve_material(material_name, material_file, youngs, poisson, density,
                                fracture_energy, toughness)

    import jax.random as jr
    import numpy as np
    import trimesh

    from ..mesh import Impact, fracture, pane_mesh
    from ..mesh._preview import preview as write_preview

    if pane is not None:
        mesh = pane_mesh(*pane)
    else:
        if not Path(mesh_path).is_file():
            raise click.BadParameter(f"file {mesh_path!r} does not exist", param_hint="MESH")
        try:
            # Read raw first: trimesh's processing silently drops non-finite vertices with
            # their faces (and "repairs" the hole), which would break a different mesh.
            raw = trimesh.load(mesh_path, force="mesh", process=False)
            if isinstance(raw, trimesh.Trimesh) and not np.isfinite(raw.vertices).all():
                bad = int((~np.isfinite(raw.vertices).all(axis=1)).sum())
                raise GlassfracError(
                    f"mesh {mesh_path!r} has {bad} vertices with NaN or infinite coordinates; "
                    "fix them in the modelling tool and export it again"
                )
            mesh = trimesh.load(mesh_path, force="mesh")
        except GlassfracError:
            raise
        except ImportError:
            # trimesh reads a file it cannot parse as binary as text, guessing the encoding
            # with an optional module: a damaged file, not a missing install.
            raise GlassfracError(
                f"cannot read mesh {mesh_path!r}: it is not a valid "
                f"{Path(mesh_path).suffix.lstrip('.').upper() or 'mesh'} file (truncated or "
                "damaged?); export it again"
            ) from None
        except Exception as e:  # trimesh raises many types for unreadable files
            raise GlassfracError(f"cannot read mesh {mesh_path!r}: {e}") from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise GlassfracError(f"{mesh_path!r} holds no triangle mesh")
    law = None
    if calibration is not None:
        from ..calibrate import load_calibration

        law = load_calibration(calibration)
    t0 = time.perf_counter()
    click.echo(f"glassfrac: fracturing {len(mesh.faces)} triangles ...", err=True)
    hit = Impact(impact, velocity, impactor_mass, impactor_diameter)
    import warnings

    from ..materials import GlassfracWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GlassfracWarning)
        fragments = fracture(mesh, hit, material=material, calibration=law, key=jr.key(seed),
                             min_fragment_volume=min_fragment_volume, **overrides)
    for w in caught:
        click.echo(f"glassfrac: warning: {w.message}", err=True)
    fragments.save(out, force=force)
    if preview is not None:
        write_preview(fragments, preview)
    elapsed = time.perf_counter() - t0
    summary = fragments.summary()
    summary.update(output=str(out), preview=preview, seed=seed, time_s=elapsed)
    if as_json:
        emit_json(summary)
    else:
        click.echo(table([
            ("output", str(out)),
            ("fragments", str(summary["fragments"])),
            ("path", summary["path"]),
            ("volume", f"{summary['fragment_volume_m3']:.6g} m^3 of {summary['original_volume_m3']:.6g}"
                       f" (relative error {summary['volume_error']:.2g})"),
            ("merges", str(summary["merges"])),
            ("mass", f"{summary['mass_kg']:.4g} kg"),
            ("moving", f"{summary['moving_fragments']} fragments"),
            ("time", f"{elapsed:.2f} s"),
        ]))
