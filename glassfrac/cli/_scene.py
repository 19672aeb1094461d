"""``glassfrac scene``: the scene workflow from a YAML scene file.

``scene contacts`` lists where moving objects first touch fracturable ones; ``scene shatter``
breaks them there, simulates the pieces and bakes the animation into an output folder. The
scene file, its meshes and the calibration are only read, and every output is checked before
the simulation starts; a re-run replaces only what is in the output folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from ._common import SEED


def _check_calibration(calibration):
    """Read the calibration now, as contacts and fracture will, so that a bad one is refused
    before the simulation rather than after it."""
    if calibration is None:
        return
    from ..calibrate import load_calibration
    from ..scene._contacts import law_from_calibration

    law_from_calibration(calibration)
    load_calibration(calibration)


def _check_output_file(output: str, force: bool, inputs: set[Path]) -> Path:
    """The -o file of `scene contacts`, refused before any work when it cannot be written, is
    an input (never overwritten, even with --force) or exists without --force."""
    if not output:
        raise click.BadParameter("expected a file name, got ''; leave -o out to print the "
                                 "contacts on stdout", param_hint="-o")
    out = Path(output)
    if out.resolve() in inputs:
        raise click.BadParameter(f"{output!r} is one of the inputs (the scene file, its meshes "
                                 "or the calibration file), which are never overwritten; "
                                 "choose another file", param_hint="-o")
    if out.exists() and not out.is_file():
        raise click.BadParameter(f"{output!r} is not a file", param_hint="-o")
    if out.exists() and not force:
        raise click.BadParameter(f"{output!r} exists; pass --force to overwrite it",
                                 param_hint="-o")
    folder = out.parent
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "does not exist"
        raise click.BadParameter(f"{str(folder)!r} {what}; create the folder or give another "
                                 "path", param_hint="-o")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise click.BadParameter(f"cannot write into folder {str(folder)!r} (permission "
                                 "denied)", param_hint="-o")
    return out


def _write_replacing(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and move it into place, so a failed
    write leaves no half-written file and an existing one as it was."""
    from .._errors import GlassfracError

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:  # created as write_text would, with the umask's mode
            f.write(text)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise GlassfracError(f"cannot write {str(path)!r} ({e.strerror}); it was left as it "
                             "was") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@click.group("scene")
def scene_cmd():
    """Scene workflow: contacts, fracture, rigid-body simulation, baked animation."""


@scene_cmd.command("contacts")
@click.argument("scene_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="Write the contacts as JSON here (default: stdout); an existing file only "
                   "with --force.")
@click.option("--calibration", type=click.Path(dir_okay=False),
              help="Calibration file: its star-crack law gives V* counts.")
@click.option("--force", is_flag=True, help="Overwrite the output file if it exists (never an "
                                            "input).")
def contacts_cmd(scene_file, output, calibration, force):
    """Find where moving objects first touch fracturable ones in SCENE_FILE (YAML)."""
    from ..scene import find_contacts, load_scene, scene_inputs
    from ..scene._contacts import law_from_calibration
    from ._common import _clean

    scene = load_scene(scene_file)
    if calibration is not None:
        law_from_calibration(calibration)  # refused now, not after the simulation
    out = None
    if output is not None:
        out = _check_output_file(output, force, scene_inputs(scene, calibration))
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
    if out is not None:
        _write_replacing(out, text + "\n")
    else:
        click.echo(text)


@scene_cmd.command("shatter")
@click.argument("scene_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "outdir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created; only scene.usda, scene.glb, shatter.json and "
                   "preview.png in it are replaced, all together, never an input).")
@click.option("--calibration", type=click.Path(dir_okay=False),
              help="Calibration file for the star-crack law.")
@click.option("--seed", type=SEED, default=0, show_default=True,
              help="Seed of the radial counts and crack patterns.")
def shatter_cmd(scene_file, outdir, calibration, seed):
    """Fracture, simulate and bake SCENE_FILE into OUTDIR."""
    import time

    from ..scene import bake, check_outdir, load_scene, scene_inputs, shatter

    def say(msg):
        click.echo(msg, err=True)

    t0 = time.perf_counter()
    scene = load_scene(scene_file)
    _check_calibration(calibration)
    check_outdir(outdir, scene_inputs(scene, calibration))  # before the simulation
    result = shatter(scene, seed=seed, calibration=calibration, progress=say)
    paths = bake(result, outdir, progress=say)
    n = sum(len(b.body_names) for b in result.broken)
    say(f"{len(result.contacts)} contact(s), {n} fragments, {time.perf_counter() - t0:.1f} s")
    for p in paths.values():
        click.echo(str(p))
