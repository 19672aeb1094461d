"""`glassfrac calibrate`: fit the model to a photo set (or hand counts) and write a calibration file."""

from __future__ import annotations

from pathlib import Path

import click

from .._errors import GlassfracError
from ._common import emit_json


@click.command("calibrate")
@click.argument("manifest", type=click.Path(dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Calibration file to write (JSON); an existing file is never overwritten.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False),
              help="Folder for the report (corner plot, counts vs V*, branching fit, overlays, "
                   "residuals, index.md).")
@click.option("--walkers", type=int, default=32, show_default=True, help="emcee walkers (even, >= 16).")
@click.option("--steps", type=int, default=2000, show_default=True, help="emcee steps per walker.")
@click.option("--burn", type=int, default=None, help="Steps discarded as burn-in [default: steps/4].")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the sampler (the run is reproducible from it).")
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
    out = Path(output)
    if out.exists():
        raise click.BadParameter(f"{out} exists; choose another path or remove it first",
                                 param_hint="-o")
    if report_dir is not None and Path(report_dir).exists() and any(Path(report_dir).iterdir()):
        raise click.BadParameter(f"{report_dir} exists and is not empty; choose another folder",
                                 param_hint="--report")
    if workers < 1:
        raise click.BadParameter(f"must be >= 1, got {workers}", param_hint="--workers")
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
