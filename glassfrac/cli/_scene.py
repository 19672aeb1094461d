"""``glassfrac scene``: the scene workflow from a YAML scene file.

``scene contacts`` lists where moving objects first touch fracturable ones; ``scene shatter``
breaks them there, simulates the pieces and bakes the animation into an output folder. The
scene file and its meshes are only read; a re-run replaces only what is in the output folder.
"""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.group("scene")
def scene_cmd():
    """Scene workflow: contacts, fracture, rigid-body simulation, baked animation."""


@scene_cmd.command("contacts")
@click.argument("scene_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Write the contacts as JSON here (default: stdout).")
@click.option("--calibration", type=click.Path(dir_okay=False),
              help="Calibration file: its star-crack law gives V* counts.")
def contacts_cmd(scene_file, output, calibration):
    """Find where moving objects first touch fracturable ones in SCENE_FILE (YAML)."""
    from ..scene import find_contacts, load_scene
    from ._common import _clean

    scene = load_scene(scene_file)
    click.echo(f"stepping {scene.n_frames} frames x {scene.world.substeps} substeps", err=True)
    contacts = find_contacts(scene, calibration=calibration)
    if not contacts:
        click.echo("no contacts: no moving object touches a fracturable one in frames "
                   f"{scene.frame_start}-{scene.frame_end}", err=True)
    for c in contacts:
        click.echo(f"contact {c.id}: frame {c.frame}, {c.other} -> {c.target} at "
                   f"{c.normal_speed:.3g} m/s, V* {c.v_star:.3g}, "
                   f"{c.n_radial_mean:.1f} radial cracks", err=True)
    text = json.dumps(_clean([c.to_dict() for c in contacts]), indent=2)
    if output:
        if Path(output).resolve() == Path(scene_file).resolve():
            raise click.BadParameter("would overwrite the scene file", param_hint="-o")
        Path(output).write_text(text + "\n")
    else:
        click.echo(text)


@scene_cmd.command("shatter")
@click.argument("scene_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created; only scene.usda, scene.glb, shatter.json and "
                   "preview.png in it are replaced).")
@click.option("--calibration", type=click.Path(dir_okay=False),
              help="Calibration file for the star-crack law.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the radial counts and crack patterns.")
def shatter_cmd(scene_file, outdir, calibration, seed):
    """Fracture, simulate and bake SCENE_FILE into OUTDIR."""
    import time

    from ..scene import bake, load_scene, shatter

    def say(msg):
        click.echo(msg, err=True)

    t0 = time.perf_counter()
    scene = load_scene(scene_file)
    result = shatter(scene, seed=seed, calibration=calibration, progress=say)
    paths = bake(result, outdir, progress=say)
    n = sum(len(b.body_names) for b in result.broken)
    say(f"{len(result.contacts)} contact(s), {n} fragments, {time.perf_counter() - t0:.1f} s")
    for p in paths.values():
        click.echo(str(p))
