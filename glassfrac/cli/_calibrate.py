"""`glassfrac calibrate`: fit the model to a photo set (or hand counts) and write a calibration file."""

from __future__ import annotations

import os
from pathlib import Path

import click

from .._errors import GlassfracError
from ._common import SEED, emit_json


def _same_path(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one path (relative parts and links resolved)."""
    return a.resolve() == b.resolve()


def _inside(a: Path, folder: Path) -> bool:
    return folder.resolve() in a.resolve().parents


def _check_writable(path: Path, hint: str) -> None:
    """Refuse, before the fit (minutes), a path that could not be written after it: a file
    where a folder must be made, or a folder this user cannot write in."""
    for parent in reversed(path.parents):  # from the root down: the first existing file
        if parent.exists() and not parent.is_dir():
            raise click.BadParameter(f"cannot write {path}: {parent} is a file, not a folder",
                                     param_hint=hint)
    existing = next(p for p in path.parents if p.exists())
    if not os.access(existing, os.W_OK | os.X_OK):
        raise click.BadParameter(f"cannot write {path}: folder {existing} is not writable",
                                 param_hint=hint)


@click.command("calibrate")
@click.argument("manifest", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Calibration file to write (JSON); an existing file is never overwritten, and "
                   "it may not be the manifest or lie in the --report folder.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False),
              help="Folder for the report (corner plot, counts vs V*, branching fit, overlays, "
                   "residuals, index.md).")
@click.option("--walkers", type=int, default=32, show_default=True, help="emcee walkers (even, >= 16).")
@click.option("--steps", type=int, default=2000, show_default=True, help="emcee steps per walker.")
@click.option("--burn", type=int, default=None, help="Steps discarded as burn-in [default: steps/4].")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the sampler (the run is reproducible from it).")
@click.option("--workers", type=int, default=1, show_default=True, help="Processes for photo extraction.")
@click.option("--scheduler", help="Dask scheduler address (tcp://HOST:PORT) to extract photos on a cluster.")
@click.option("--no-cache", is_flag=True, help="Do not read or write the extraction cache (.glassfrac-cache beside the manifest).")
@click.option("--strict", is_flag=True, help="Fail on the first row that cannot be used instead of leaving it out.")
@click.option("--quiet", is_flag=True, help="No progress bars or messages on stderr.")
def calibrate_cmd(manifest, output, report_dir, walkers, steps, burn, seed, workers, scheduler,
                  no_cache, strict, quiet):
    """Calibrate k, beta, dispersion, branching and ring parameters from MANIFEST (CSV or YAML).

    Prints a JSON summary (parameters with MAP, median, 68% and 95% intervals; diagnostics) on
    stdout; progress and left-out rows go to stderr.
    """
    for hint, value in (("-o", output), ("--report", report_dir)):
        if value is not None and not value.strip():  # Path("") is the current folder
            raise click.BadParameter("expected a path, got an empty string", param_hint=hint)
    out = Path(output)
    if _same_path(out, Path(manifest)):
        raise click.BadParameter(f"{out} is the manifest; write the calibration elsewhere",
                                 param_hint="-o")
    if out.exists():
        raise click.BadParameter(f"{out} exists; choose another path or remove it first",
                                 param_hint="-o")
    _check_writable(out, "-o")
    if report_dir is not None and Path(report_dir).exists() and any(Path(report_dir).iterdir()):
        raise click.BadParameter(f"{report_dir} exists and is not empty; choose another folder",
                                 param_hint="--report")
    if report_dir is not None:
        report = Path(report_dir)
        # The report fills its folder (index.md, corner.png, ...) after the calibration is
        # written: the calibration there would be replaced, or block the folder.
        if _same_path(out, report) or _inside(out, report):
            where = "the report folder" if _same_path(out, report) else "inside the report folder"
            raise click.BadParameter(f"{out} is {where} {report}; write the calibration elsewhere, "
                                     "e.g. -o calibration.json", param_hint="-o")
        if _inside(report, out):
            raise click.BadParameter(f"{report} is inside the calibration file's path {out}; "
                                     "choose another folder", param_hint="--report")
        _check_writable(report / "index.md", "--report")
    if workers < 1:
        raise click.BadParameter(f"must be >= 1, got {workers}", param_hint="--workers")
    from ..calibrate._fit import check_sampler

    check_sampler(walkers, steps, burn)  # before the photos and the MAP fit, not after
    import warnings

    import jax

    # Counts of tens with dispersions of tens: the negative-binomial log-likelihood differences
    # that the fit and the sampler compare are below float32 resolution, so fit in float64.
    jax.config.update("jax_enable_x64", True)
    from ..calibrate import calibrate, write_report
    from ..calibrate._fit import ChainTooShortWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ChainTooShortWarning)
        run = calibrate(manifest, seed=seed, walkers=walkers, steps=steps, burn=burn,
                        workers=workers, strict=strict, cache_dir=None if no_cache else "auto",
                        scheduler=scheduler, progress=not quiet)
    for w in caught:
        if issubclass(w.category, ChainTooShortWarning):
            click.echo(f"glassfrac: warning: {w.message}", err=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    cal = run.calibration
    cal.record["provenance"]["command"] = (
        f"glassfrac calibrate {manifest} -o {output} --walkers {walkers} --steps {steps} --seed {seed}"
    )
    try:
        cal.save(out)
    except GlassfracError:
        raise
    summary = {
        "calibration": str(out),
        "n_observations": len(run.observations),
        "skipped": [{"row": s.row, "reason": s.reason} for s in run.skipped],
        "parameters": {n: {k: p[k] for k in ("map", "median", "ci68", "ci95", "informed")}
                       for n, p in cal.parameters.items()},
        "diagnostics": {k: cal.record["diagnostics"]["mcmc"][k]
                        for k in ("acceptance_fraction", "autocorr_time", "ess", "warnings")},
    }
    if report_dir is not None:
        measurements = {o.row: o.measurement for o in run.observations if o.measurement}
        summary["report"] = str(write_report(cal, report_dir, measurements=measurements))
    emit_json(summary)
