"""``glassfrac analyze``: measure the crack star in photographs (one JSON record per photo)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

from .._errors import GlassfracError


def _numbers(n: int, what: str, example: str):
    """A click callback parsing ``n`` comma-separated numbers (``what``, like ``example``)."""

    def parse(ctx, param, value):
        if value is None:
            return None
        parts = value.split(",")
        try:
            if len(parts) != n:
                raise ValueError
            return tuple(float(v) for v in parts)
        except ValueError:
            raise click.BadParameter(f"expected {what} such as {example!r}, got {value!r}",
                                     param_hint=param.opts[0]) from None

    return parse


def _one(path: str, center, pixel_scale, pane, overlay: Path | None):
    """Analyse one photo (and write its overlay at ``overlay``): a bad file, a failure to
    write the overlay, or any other failure becomes a record with an ``error``, not an
    exception, so that the other photos of the call are still analysed and reported."""
    from ..photo import analyze, write_overlay

    try:
        m = analyze(path, center=center, pixel_scale=pixel_scale, pane=pane,
                    keep_debug=overlay is not None)
    except GlassfracError as e:
        return {"file": path, "found": False, "error": str(e), "reason": str(e)}, True
    except MemoryError:
        e = (f"not enough memory to analyse photo {path!r}: analyse fewer photos at a time "
             "(--workers), or reduce the photo")
        return {"file": path, "found": False, "error": e, "reason": e}, True
    except Exception as exc:  # a bug: reported, and the other photos go on
        e = (f"internal error while analysing photo {path!r} ({type(exc).__name__}: {exc}); "
             "please report it with the photo")
        return {"file": path, "found": False, "error": e, "reason": e}, True
    rec = m.to_dict()
    if overlay is not None and m.debug is not None:
        try:
            write_overlay(m, overlay)
        except GlassfracError as e:
            rec["error"] = str(e)
            return rec, True
        rec["overlay"] = str(overlay)
    return rec, False


def _overlay_paths(photos, overlay_dir) -> list[Path | None]:
    """Where each photo's overlay goes: ``<stem>_overlay.png`` in ``overlay_dir``, and for a
    stem that an earlier photo of the call has (``a/0001.jpg`` and ``b/0001.jpg``)
    ``<stem>-2_overlay.png``, ``-3``, ..., so that no overlay of the call overwrites another."""
    if overlay_dir is None:
        return [None] * len(photos)
    out, seen = [], set()
    for p in photos:
        stem, k = Path(p).stem, 1
        name = f"{stem}_overlay.png"
        while name in seen:
            k += 1
            name = f"{stem}-{k}_overlay.png"
        seen.add(name)
        out.append(Path(overlay_dir) / name)
    return out


def _tempered_line(rec: dict) -> str:
    """The fragments and the EN 12150-1 dicing count of a record, in words."""
    frag, dicing = rec["fragments"], rec.get("dicing")
    area = frag.get("area_mm2") or frag.get("area_px2")
    unit = "mm2" if "area_mm2" in frag else "px2"
    out = f"{frag['count']} fragments" + (f" (median {area['median']:.3g} {unit})" if area else "")
    if dicing is None:
        return out
    if dicing.get("count") is None:
        return out + f"; no dicing count: {dicing['reason']}"
    x, y, side, _ = dicing["square_xywh_px"]
    return (out + f"; dicing count {dicing['count']:g} (EN 12150-1: {dicing['whole']} whole and "
            f"{dicing['cut']} cut fragments in the sparsest 50 x 50 mm square, at ({x:.0f}, "
            f"{y:.0f}) px, {side:.0f} px wide)")


@click.command("analyze")
@click.argument("photos", nargs=-1, required=True)
@click.option("--center", callback=_numbers(2, "X,Y in pixels", "812,604"), help="Impact point X,Y in pixels (x right, y down).")
@click.option("--px-per-mm", type=float, help="Pixel scale of the photos [px/mm] (tempered dicing).")
@click.option("--pane", callback=_numbers(4, "X0,Y0,X1,Y1 in pixels (the pane's top-left "
                                                 "and bottom-right corners)", "40,32,980,710"),
              help="The pane's box X0,Y0,X1,Y1 in pixels (tempered glass: fragments are counted "
              "in it; found from them when not given).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (a list for several photos).")
@click.option("--overlay", "overlay_dir", type=click.Path(file_okay=False),
              help="Folder to write <photo>_overlay.png debug pictures into (created).")
@click.option("--workers", type=int, default=1, show_default=True, help="Photos analysed in parallel.")
def analyze_cmd(photos, center, px_per_mm, pane, as_json, overlay_dir, workers):
    """Measure radial cracks, crossing profile, rings and the crushed zone in PHOTO files."""
    from concurrent.futures import ThreadPoolExecutor

    if px_per_mm is not None and not (math.isfinite(px_per_mm) and px_per_mm > 0):
        raise click.BadParameter(f"must be a finite number > 0 px/mm, got {px_per_mm:g}",
                                 param_hint="--px-per-mm")
    if workers < 1:
        raise click.BadParameter(f"must be >= 1, got {workers}", param_hint="--workers")
    if overlay_dir is not None:
        Path(overlay_dir).mkdir(parents=True, exist_ok=True)
    scale = None if px_per_mm is None else px_per_mm * 1000.0
    # OpenCV and NumPy release the GIL in their heavy loops, so threads share the cores.
    overlays = _overlay_paths(photos, overlay_dir)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(lambda p, o: _one(p, center, scale, pane, o), photos, overlays))
    failed = 0
    for rec, bad in results:
        if bad:
            failed += 1
            click.echo(f"glassfrac: error: {rec['error']}", err=True)
        if "n_radial" in rec and not as_json:  # analysed (its overlay may have failed)
            if rec["found"]:
                lo, hi = rec["n_radial_interval"]
                cx, cy = rec["center_xy"]
                n, rings = rec["n_radial"], rec["n_rings"]
                click.echo(
                    f"{rec['file']}: {n} radial crack{'' if n == 1 else 's'} ({lo}-{hi}), "
                    f"{rings} ring{'' if rings == 1 else 's'}, centre ({cx:.0f}, {cy:.0f}) px, "
                    f"crushed zone r = {rec['crushed_zone_radius_px']:.0f} px"
                )
            else:
                click.echo(f"{rec['file']}: not counted: {rec['reason']}")
            if "fragments" in rec:
                click.echo(f"{rec['file']}: {_tempered_line(rec)}")
            for w in rec.get("warnings", []):
                click.echo(f"{rec['file']}: warning: {w}", err=True)
    if as_json:
        records = [r for r, _ in results]
        click.echo(json.dumps(records[0] if len(records) == 1 else records, indent=2))
    return 2 if failed else 0
