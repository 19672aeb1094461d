"""The calibration run end to end: manifest -> observations -> MAP -> posterior -> calibration.

:func:`calibrate` is what ``glassfrac calibrate`` calls; :func:`observations_from_rows` turns
manifest rows (and photo measurements) into :class:`~glassfrac.calibrate.Observation` objects;
:func:`calibrate_observations` fits a list of observations (the counts-only path and the tests
use it directly).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._errors import GlassfracError
from ..params import DEFAULT_IMPACTOR, Impactor, pattern_params
from ._extract import ExtractionResult, check_scheduler, extract
from ._file import Calibration, make_record, summarise
from ._fit import MapResult, Posterior, fit_map, sample_posterior
from ._manifest import Manifest, ManifestRow, SkippedRow, read_manifest
from ._model import (Observation, ObservationData, build_data, expected_observed_moments_jit,
                     natural_values, pointwise_jit)

__all__ = ["CalibrationRun", "calibrate", "calibrate_observations", "observations_from_rows",
           "observation"]


@dataclasses.dataclass
class CalibrationRun:
    """Everything a run produced: the calibration and what the report needs."""

    calibration: Calibration
    observations: list[Observation]
    data: ObservationData
    map: MapResult
    posterior: Posterior
    skipped: list[SkippedRow]
    manifest: Manifest | None = None


def observation(row: ManifestRow, measurement: dict[str, Any] | None = None,
                sha256: str | None = None) -> Observation:
    """The model's view of one manifest row (hand counts, or a photo measurement)."""
    impactor = DEFAULT_IMPACTOR
    if row.impactor_mass is not None:
        impactor = Impactor(mass=row.impactor_mass, diameter=row.impactor_diameter)
    # The generator's own defaults for this impact: the step that sets what a "per step"
    # branching probability means, and the physics first-ring radius the ring scale multiplies.
    base = pattern_params(row.material, row.thickness, row.speed, impactor=impactor,
                          pane_size=row.pane_size, n_radial=1)
    obs = Observation(
        row=row.row, label=row.label, material=row.material, material_name=row.material_name,
        thickness=row.thickness, speed=row.speed, speed_sigma=row.speed_sigma,
        step=float(base.step), ring_r0=float(base.ring_radius),
        reach=0.5 * min(row.pane_size), n_radial=row.radial_count, n_rings=row.ring_count,
        photo=None if row.photo is None else str(row.photo), photo_sha256=sha256,
        curviness=float(base.curviness), jaggedness=float(base.jaggedness),
    )
    if measurement is not None and row.radial_count is None:
        obs.measurement = measurement
        obs.n_radial = int(measurement["n_radial"])
        if row.ring_count is None and measurement.get("n_rings") is not None:
            obs.n_rings = int(measurement["n_rings"])
        scale = row.pixel_scale
        if scale is None and measurement.get("px_per_mm"):
            scale = 1e-3 / float(measurement["px_per_mm"])
        # A photo count is modelled as what the photo shows at the analysis's counting
        # radius (branching and crowding; see glassfrac.calibrate._model), which needs the
        # scale to put that radius in generator steps.
        obs.pixel_scale = float(scale) if scale else None
        if scale:
            crushed = float(measurement.get("crushed_zone_radius_px") or 0.0)
            obs.crossings = [(float(r) * scale, float(c)) for r, c in measurement.get("crossings") or []
                             if float(r) > crushed]
            obs.ring_radii = [float(r) * scale for r in measurement.get("ring_radii_px") or []
                              if float(r) > crushed]
            # The analysis looks for rings outside about 1.3 crushed-zone radii
            # (glassfrac.photo._count): a ring of the pattern further in cannot be found.
            obs.ring_floor = 1.3 * crushed * scale
    return obs


def observations_from_rows(rows: list[ManifestRow], extraction: ExtractionResult | None = None
                           ) -> list[Observation]:
    out = []
    failed = {s.row for s in extraction.skipped} if extraction else set()
    for r in rows:
        if r.row in failed:
            continue
        if r.radial_count is not None:
            sha = extraction.hashes.get(r.row) if extraction else None
            out.append(observation(r, None, sha))
        elif extraction is not None and r.row in extraction.measurements:
            out.append(observation(r, extraction.measurements[r.row], extraction.hashes.get(r.row)))
    return out


def _residuals(observations: list[Observation], data: ObservationData, map_u) -> list[dict]:
    th = {k: float(v) for k, v in natural_values(map_u).items()}
    parts = {k: np.asarray(v) for k, v in pointwise_jit(jnp.asarray(map_u), data).items()}
    # The mean of what was counted: n-bar for hand counts, the visible lines for photo counts.
    moments = expected_observed_moments_jit(jnp.asarray(map_u), data)
    observed, observed_var = (np.asarray(x) for x in moments)
    photo_model = np.asarray(data.photo_mask) > 0
    out = []
    for i, o in enumerate(observations):
        vs = float(data.v_star[i])
        law = th["k"] * vs ** th["beta"]
        mean = float(observed[i])
        sd = math.sqrt(max(float(observed_var[i]), 1e-12))
        rec = {
            "row": o.row, "label": o.label, "photo": o.photo, "material": o.material_name,
            "thickness_m": o.thickness, "speed_m_s": o.speed, "speed_sigma_m_s": o.speed_sigma,
            "v_star": vs, "n_radial": o.n_radial, "n_radial_pred": mean, "n_radial_law": law,
            "count_model": "photo" if photo_model[i] else "radials",
            "pearson_residual": None if o.n_radial is None else (o.n_radial - mean) / sd,
            "n_rings": o.n_rings, "ring_radii_m": o.ring_radii, "crossings": o.crossings,
            "step_m": o.step, "ring_r0_m": o.ring_r0,
            "log_lik": {k: float(v[i]) for k, v in parts.items()},
        }
        out.append(rec)
    return out


def calibrate_observations(observations: list[Observation], *, seed: int = 0, walkers: int = 32,
                           steps: int = 2000, burn: int | None = None, progress: bool = False,
                           provenance: dict[str, Any] | None = None,
                           skipped: list[SkippedRow] | None = None,
                           manifest: Manifest | None = None,
                           pad_to: int | None = None) -> CalibrationRun:
    """Fit MAP and posterior to ``observations`` and build the calibration.

    Args:
        observations: from :func:`observations_from_rows` or made by hand.
        seed: seeds the sampler (the whole run is reproducible from it).
        walkers, steps, burn: emcee settings (see :func:`sample_posterior`).
        progress: emcee's progress bar on stderr.
        pad_to: pad the data to this many observations (shares compiled code across sets).
    """
    data = build_data(observations, pad_to=pad_to)
    best = fit_map(data)
    if progress:
        print(f"glassfrac: MAP after {best.steps} BFGS steps: "
              + ", ".join(f"{k}={v:.4g}" for k, v in best.values.items()), file=sys.stderr)
    post = sample_posterior(data, best, seed=seed, walkers=walkers, steps=steps, burn=burn,
                            progress=progress)
    informed = data.informs()
    params = summarise(post.samples, best.values, informed)
    prov = dict(provenance or {})
    prov.setdefault("seed", seed)
    prov["photos"] = [{"row": o.row, "path": o.photo, "sha256": o.photo_sha256}
                      for o in observations if o.photo is not None]
    prov["settings"] = {"walkers": walkers, "steps": steps, "burn": post.burn, "thin": post.thin,
                        "map_solver": "optimistix.BFGS(rtol=1e-8, atol=1e-8)"}
    diagnostics = {
        "map": {"converged": best.converged, "steps": best.steps,
                "log_posterior": best.log_posterior},
        "mcmc": post.diagnostics(),
        "n_observations": len(observations),
        "skipped": [{"row": s.row, "reason": s.reason} for s in (skipped or [])],
    }
    record = make_record(parameters=params, samples=post.samples, diagnostics=diagnostics,
                         observations=_residuals(observations, data, best.u),
                         provenance=prov, seed=seed)
    return CalibrationRun(Calibration(record), observations, data, best, post, list(skipped or []),
                          manifest)


def calibrate(manifest: str | Path | Manifest, *, seed: int = 0, walkers: int = 32,
              steps: int = 2000, burn: int | None = None, workers: int = 1, strict: bool = False,
              cache_dir: str | Path | None = "auto", scheduler: str | None = None,
              progress: bool = True) -> CalibrationRun:
    """Calibrate from a manifest: read it, extract the photos, fit, sample.

    Args:
        manifest: a manifest path (CSV/YAML) or a :class:`Manifest` already read.
        seed, walkers, steps, burn: see :func:`calibrate_observations`.
        workers: processes for photo extraction.
        strict: fail on the first unusable row (including photos with no crack found).
        cache_dir: extraction cache; "auto" puts it in ``.glassfrac-cache`` beside the
            manifest, None disables it.
        scheduler: Dask scheduler address for extraction on a cluster.
        progress: progress bars and messages on stderr.
    """
    if scheduler is not None:  # a typo is refused before the manifest is read
        scheduler = check_scheduler(scheduler)
    if not isinstance(manifest, Manifest):
        manifest = read_manifest(manifest, strict=strict)
    skipped = list(manifest.skipped)
    photo_rows = [r for r in manifest.rows if r.photo is not None and r.radial_count is None]
    extraction = None
    hashed_rows = [r for r in manifest.rows if r.photo is not None]
    if hashed_rows:
        if cache_dir == "auto":
            cache_dir = manifest.path.parent / ".glassfrac-cache"
        extraction = extract(photo_rows, workers=workers, cache_dir=cache_dir,
                             scheduler=scheduler, progress=progress)
        from ._extract import file_sha256

        for r in hashed_rows:
            extraction.hashes.setdefault(r.row, file_sha256(r.photo))
        if strict and extraction.skipped:
            raise GlassfracError(f"{manifest.path}: {extraction.skipped[0]} (--strict)")
        skipped += extraction.skipped
    skipped.sort(key=lambda s: s.row)
    if progress:
        for s in skipped:
            print(f"glassfrac: left out {s}", file=sys.stderr)
    observations = observations_from_rows(manifest.rows, extraction)
    if not observations:
        raise GlassfracError(f"{manifest.path}: no usable rows ({len(skipped)} left out); "
                             "fix the rows listed above")
    prov = {"manifest": manifest.provenance()}
    if extraction is not None:
        prov["extraction"] = {"from_cache": extraction.from_cache, "computed": extraction.computed,
                              "scheduler": scheduler, "workers": workers}
    run = calibrate_observations(observations, seed=seed, walkers=walkers, steps=steps, burn=burn,
                                 progress=progress, provenance=prov, skipped=skipped,
                                 manifest=manifest)
    return run
