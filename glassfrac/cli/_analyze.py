"""``glassfrac analyze``: measure the crack star in photographs (one JSON record per photo)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .._errors import GlassfracError


def _center(ctx, param, value):
    if value is None:
        return None
    parts = value.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return (float(parts[0]), float(parts[1]))
    except ValueError:
        raise click.BadParameter(
            f"expected X,Y in pixels such as '812,604', got {value!r}", param_hint="--center"
        ) from None


def _one(path: str, center, pixel_scale, overlay_dir):
    """Analyse one photo; a bad file becomes a record with an error, not an exception."""
    from ..photo import analyze, write_overlay

    try:
        m = analyze(path, center=center, pixel_scale=pixel_scale, keep_debug=overlay_dir is not None)
    except GlassfracError as e:
        return {"file": path, "found": False, "error": str(e), "reason": str(e)}, True
    rec = m.to_dict()
    if overlay_dir is not None and m.debug is not None:
        out = Path(overlay_dir) / (Path(path).stem + "_overlay.png")
        write_overlay(m, out)
        rec["overlay"] = str(out)
    return rec, False


@click.command("analyze")
@click.argument("photos", nargs=-1, required=True)
@click.option("--center", callback=_center, help="Impact point X,Y in pixels (x right, y down).")
@click.option("--px-per-mm", type=float, help="Pixel scale of the photos [px/mm] (tempered dicing).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (a list for several photos).")
@click.option("--overlay", "overlay_dir", type=click.Path(file_okay=False),
              help="Folder to write <photo>_overlay.png debug pictures into (created).")
@click.option("--workers", type=int, default=1, show_default=True, help="Photos analysed in parallel.")
def analyze_cmd(photos, center, px_per_mm, as_json, overlay_dir, workers):
    """Measure radial cracks, crossing profile, rings and the crushed zone in PHOTO files."""
    from concurrent.futures import ThreadPoolExecutor

    if px_per_mm is not None and not px_per_mm > 0:
        raise click.BadParameter(f"must be > 0 px/mm, got {px_per_mm:g}", param_hint="--px-per-mm")
    if workers < 1:
        raise click.BadParameter(f"must be >= 1, got {workers}", param_hint="--workers")
    if overlay_dir is not None:
        Path(overlay_dir).mkdir(parents=True, exist_ok=True)
    scale = None if px_per_mm is None else px_per_mm * 1000.0
    # OpenCV and NumPy release the GIL in their heavy loops, so threads share the cores.
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(lambda p: _one(p, center, scale, overlay_dir), photos))
    failed = 0
    for rec, bad in results:
        if bad:
            failed += 1
            click.echo(f"glassfrac: error: {rec['error']}", err=True)
        elif not as_json:
            if rec["found"]:
                lo, hi = rec["n_radial_interval"]
                cx, cy = rec["center_xy"]
                click.echo(
                    f"{rec['file']}: {rec['n_radial']} radial cracks ({lo}-{hi}), "
                    f"{rec['n_rings']} rings, centre ({cx:.0f}, {cy:.0f}) px, crushed zone "
                    f"r = {rec['crushed_zone_radius_px']:.0f} px"
                )
            else:
                click.echo(f"{rec['file']}: not counted: {rec['reason']}")
            for w in rec.get("warnings", []):
                click.echo(f"{rec['file']}: warning: {w}", err=True)
    if as_json:
        records = [r for r, _ in results]
        click.echo(json.dumps(records[0] if len(records) == 1 else records, indent=2))
    return 2 if failed else 0
