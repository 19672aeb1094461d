"""The calibration file: a versioned JSON record of a fit, and the object that drives generation.

Schema (``schema_version`` 1)::

    {
      "schema": "glassfrac.calibration", "schema_version": 1, "created": "<ISO 8601 UTC>",
      "parameters": {"k": {"map", "median", "ci68": [lo, hi], "ci95": [lo, hi],
                           "informed": bool, "prior": str, "meaning": str}, ...},
      "samples": {"names": [...], "values": [[...], ...]},    # thinned posterior, natural scale
      "diagnostics": {"map": {...}, "mcmc": {acceptance_fraction, autocorr_time, ess, ...}},
      "observations": [{"row", "label", "v_star", "n_radial", "n_radial_pred", ...}, ...],
      "provenance": {"manifest": {...}, "photos": [{"row", "path", "sha256"}],
                     "versions": {...}, "seed": int, "settings": {...}}
    }

``informed`` is false for a parameter no observation constrains (a counts-only set says nothing
about rings): its posterior is its prior, and :meth:`Calibration.pattern_overrides` leaves that
control to the physics default instead of drawing it from the prior.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np

from .._errors import GlassfracError
from ..materials import Material
from ..physics import StarCrackLaw, count_cdf, count_log_pmf, speed_for_count, v_star
from ._model import PARAMETER_NAMES, PARAMETERS

__all__ = ["Calibration", "load_calibration", "SCHEMA", "SCHEMA_VERSION"]

SCHEMA = "glassfrac.calibration"
SCHEMA_VERSION = 1
_PATTERN_CONTROLS = {"branch_prob": "branch_prob", "branch_decay": "branch_decay",
                     "ring_growth": "ring_growth"}


def _versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {}
    for name in ("glassfrac", "jax", "numpy", "equinox", "optimistix", "emcee"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "unknown"
    return out


def summarise(samples: dict[str, np.ndarray], map_values: dict[str, float],
              informed: dict[str, bool]) -> dict[str, dict[str, Any]]:
    """The ``parameters`` block from posterior samples and the MAP."""
    out = {}
    for p in PARAMETERS:
        s = np.asarray(samples[p.name])
        q = np.quantile(s, [0.025, 0.16, 0.5, 0.84, 0.975])
        out[p.name] = {
            "map": float(map_values[p.name]),
            "median": float(q[2]),
            "ci68": [float(q[1]), float(q[3])],
            "ci95": [float(q[0]), float(q[4])],
            "informed": bool(informed[p.name]),
            "prior": p.describe(),
            "meaning": p.meaning,
        }
    return out


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _file_in_the_way(path: Path) -> Path | None:
    """The existing file (not folder) among the parents of ``path``, where a folder would have
    to be made; None when there is none."""
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            return parent
    return None


class Calibration:
    """A loaded calibration: parameter summaries, posterior samples, and the ways to use them.

    The usual calls:

    * ``cal.law()`` -> :class:`~glassfrac.StarCrackLaw` at the posterior median (``which="map"``
      for the MAP);
    * ``cal.sample_law(key)`` -> the law of one posterior draw chosen by ``key``;
    * ``cal.pattern_params(material, thickness, speed, key=key, **overrides)`` ->
      :class:`~glassfrac.params.PatternParams` for one seed, every calibrated control drawn
      from the same posterior sample, so variations over seeds carry the fitted scatter.
    """

    def __init__(self, record: dict[str, Any], path: Path | None = None):
        self.record = record
        self.path = path
        names = record["samples"]["names"]
        values = np.asarray(record["samples"]["values"], dtype=float)
        if values.ndim != 2 or values.shape[1] != len(names) or values.shape[0] == 0:
            raise GlassfracError(f"{path or 'calibration'}: 'samples' must be a non-empty table "
                                 f"with one column per name in {names}")
        self.samples = {n: values[:, i] for i, n in enumerate(names)}

    # ---- reading -------------------------------------------------------------------------
    @property
    def parameters(self) -> dict[str, dict[str, Any]]:
        return self.record["parameters"]

    @property
    def n_samples(self) -> int:
        return len(next(iter(self.samples.values())))

    def value(self, name: str, which: str = "median") -> float:
        if which not in ("median", "map"):
            raise GlassfracError(f"which must be 'median' or 'map', got {which!r}")
        return float(self.parameters[name][which])

    def save(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the JSON file (refuses to overwrite an existing file unless ``overwrite``)."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise GlassfracError(f"{path} exists; choose another -o path or remove it first")
        text = json.dumps(_json_safe(self.record), indent=1) + "\n"
        blocker = _file_in_the_way(path)
        if blocker is not None:
            raise GlassfracError(f"cannot write {path}: {blocker} is a file, not a folder; "
                                 "choose another -o path")
        # Written whole or not at all: a full disk leaves no torn calibration behind, and
        # without ``overwrite`` a file made since the check above is not replaced either.
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        made = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            made = tmp if overwrite else path
            with made.open("w" if overwrite else "x") as f:
                f.write(text)
            if overwrite:
                tmp.replace(path)
            made = None
        except FileExistsError:
            made = None  # someone else's file
            raise GlassfracError(f"{path} exists; choose another -o path or remove it "
                                 "first") from None
        except OSError as e:
            raise GlassfracError(f"cannot write the calibration file {str(path)!r} "
                                 f"({e.strerror or e}); choose another -o path") from None
        finally:
            if made is not None:
                made.unlink(missing_ok=True)
        self.path = path
        return path

    # ---- the law -------------------------------------------------------------------------
    def law(self, which: str = "median") -> StarCrackLaw:
        """The star-crack law at the posterior median (or the MAP with ``which="map"``)."""
        return StarCrackLaw(k=self.value("k", which), beta=self.value("beta", which),
                            dispersion=self.value("dispersion", which))

    def draw(self, key: jax.Array) -> dict[str, float]:
        """One posterior sample (natural scale), chosen by ``key``."""
        i = int(jr.randint(key, (), 0, self.n_samples))
        return {n: float(v[i]) for n, v in self.samples.items()}

    def sample_law(self, key: jax.Array) -> StarCrackLaw:
        """The law of one posterior draw chosen by ``key``."""
        d = self.draw(key)
        return StarCrackLaw(k=d["k"], beta=d["beta"], dispersion=d["dispersion"])

    def law_samples(self, max_samples: int | None = None) -> SimpleNamespace:
        """The law's parameters as arrays over the posterior samples (``.k``, ``.beta``,
        ``.dispersion``; accepted wherever the physics functions take a law)."""
        s = slice(None) if max_samples is None else slice(0, max_samples)
        return SimpleNamespace(k=jnp.asarray(self.samples["k"][s]),
                               beta=jnp.asarray(self.samples["beta"][s]),
                               dispersion=jnp.asarray(self.samples["dispersion"][s]))

    # ---- generation ----------------------------------------------------------------------
    def pattern_overrides(self, material: Material, thickness: float, speed: float, *,
                          key: jax.Array | None = None, which: str = "median",
                          impactor=None, pane_size=(1.0, 1.0)) -> dict[str, Any]:
        """Pattern controls the calibration sets: ``branch_prob``, ``branch_decay``, ``ring_radius`` (the fitted
        scale times the physics default for this impact), ``ring_growth``; only those its data
        constrained. With ``key``, from one posterior draw; else at ``which`` (median/map)."""
        from ..params import DEFAULT_IMPACTOR, MIN_BRANCH_DECAY, pattern_params

        values = self.draw(key) if key is not None else {n: self.value(n, which) for n in PARAMETER_NAMES}
        informed = {n: bool(self.parameters[n].get("informed", True)) for n in PARAMETER_NAMES}
        out: dict[str, Any] = {}
        if informed["branch_prob"]:
            out["branch_prob"] = min(max(values["branch_prob"], 0.0), 1.0)
        if informed["branch_decay"]:
            out["branch_decay"] = max(values["branch_decay"], MIN_BRANCH_DECAY)
        if informed["ring_growth"]:
            out["ring_growth"] = max(values["ring_growth"], 1.0 + 1e-6)
        if informed["ring_scale"]:
            base = pattern_params(material, thickness, speed, impactor=impactor or DEFAULT_IMPACTOR,
                                  pane_size=pane_size, n_radial=1)
            out["ring_radius"] = values["ring_scale"] * float(base.ring_radius)
        return out

    def pattern_params(self, material: Material, thickness: float, speed: float, *,
                       key: jax.Array | None = None, which: str = "median", **kwargs):
        """:func:`glassfrac.params.pattern_params` with the calibrated law and controls.

        With ``key``: the key is split; one half picks a posterior draw (law and controls
        together), the other draws the radial count. Without: the median (or MAP) and the
        rounded mean count. Explicit ``kwargs`` overrides win over the calibration's.
        """
        from ..params import pattern_params

        if key is not None:
            k_post, k_count = jr.split(key)
            values = self.draw(k_post)
            law = StarCrackLaw(k=values["k"], beta=values["beta"], dispersion=values["dispersion"])
            cal = self.pattern_overrides(material, thickness, speed, key=k_post,
                                         impactor=kwargs.get("impactor"),
                                         pane_size=kwargs.get("pane_size", (1.0, 1.0)))
        else:
            k_count = None
            law = self.law(which)
            cal = self.pattern_overrides(material, thickness, speed, which=which,
                                         impactor=kwargs.get("impactor"),
                                         pane_size=kwargs.get("pane_size", (1.0, 1.0)))
        for name in list(cal):
            if name in kwargs:
                del cal[name]
        kwargs.setdefault("law", law)
        return pattern_params(material, thickness, speed, key=k_count, **cal, **kwargs)

    # ---- posterior predictions -----------------------------------------------------------
    def predict_count(self, material: Material, thickness: float, speed: float,
                      level: float = 0.9) -> dict[str, Any]:
        """Posterior of the mean radial count and the posterior-predictive count interval.

        ``mean_interval`` is the central ``level`` credible interval of k V*^beta over the
        samples; ``count_interval`` the central interval of the count itself, from the mixture
        of the negative binomials of all samples (parameter and count scatter together).
        """
        law = self.law_samples()
        vs = float(v_star(material, thickness, speed))
        means = np.asarray(law.k * vs**law.beta)
        alpha = (1 - level) / 2
        # The grid is rounded up to a multiple of 256 so nearby predictions share one program.
        top = -(-int(np.ceil(means.max() * 4 + 50)) // 256) * 256
        grid = jnp.arange(top, dtype=float)
        cdf = np.asarray(_mixture_cdf(grid, jnp.asarray(means), law.dispersion))
        lo = int(np.searchsorted(cdf, alpha))
        hi = int(np.searchsorted(cdf, 1 - alpha))
        return {
            "v_star": vs,
            "mean_median": float(np.median(means)),
            "mean_interval": [float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))],
            "count_interval": [lo, hi],
            "level": level,
            "n_samples": int(means.size),
        }

    def infer_speed(self, n_radial: int, material: Material, thickness: float,
                    level: float = 0.9, grid_points: int = 600) -> dict[str, Any]:
        """Posterior of the impact speed [m/s] behind ``n_radial`` observed radial cracks.

        Prior: log-uniform in speed (scale-free) over a range wide enough for the count; the
        likelihood is averaged over the posterior samples of the law, so the interval carries
        both the count scatter and the calibration's uncertainty. ``law_interval`` is the spread
        of the point estimate (the speed whose mean is ``n_radial``) over the samples alone.
        """
        law = self.law_samples()
        n = max(int(n_radial), 0)
        central = np.asarray(_central_speeds(material, float(thickness), float(max(n, 0.5)),
                                             law.k, law.beta))
        lo_v, hi_v = float(central.min()) / 50.0, float(central.max()) * 50.0
        speeds = np.geomspace(lo_v, hi_v, grid_points)
        like = np.asarray(_speed_log_lik(float(n), material, float(thickness), jnp.asarray(speeds),
                                         law.k, law.beta, law.dispersion))
        w = np.exp(like - like.max())
        cdf = np.cumsum(w) / w.sum()
        alpha = (1 - level) / 2
        sp = np.asarray(speeds)
        post = [float(np.interp(alpha, cdf, sp)), float(np.interp(1 - alpha, cdf, sp))]
        return {
            "speed_median": float(np.interp(0.5, cdf, sp)),
            "speed_interval": post,
            "law_interval": [float(np.quantile(central, alpha)), float(np.quantile(central, 1 - alpha))],
            "level": level,
            "n_samples": int(central.size),
        }

    def __repr__(self) -> str:
        ps = ", ".join(f"{n}={self.parameters[n]['median']:.4g}" for n in ("k", "beta", "dispersion"))
        return f"Calibration({ps}, samples={self.n_samples}, path={str(self.path)!r})"


@jax.jit
def _mixture_cdf(grid, means, dispersion):
    """P(N <= grid) under the mixture of negative binomials over the posterior samples."""
    return jax.vmap(lambda m, r: count_cdf(grid, m, r))(means, dispersion).mean(axis=0)


@eqx.filter_jit
def _central_speeds(material, thickness, n, k, beta):
    """The speed whose mean count is ``n`` [m/s], per posterior sample."""
    return speed_for_count(material, thickness, n, SimpleNamespace(k=k, beta=beta))


@eqx.filter_jit
def _speed_log_lik(n, material, thickness, speeds, k, beta, dispersion):
    """log P(n | speed) averaged over posterior samples (up to a constant), per grid speed."""
    vs = v_star(material, thickness, speeds)  # (G,)
    means = k[:, None] * vs[None, :] ** beta[:, None]  # (S, G)
    logp = count_log_pmf(n, means, dispersion[:, None])
    return jax.scipy.special.logsumexp(logp, axis=0)  # a log-uniform prior in V adds nothing


def make_record(*, parameters: dict, samples: dict[str, np.ndarray], diagnostics: dict,
                observations: list[dict], provenance: dict, max_samples: int = 1000,
                seed: int = 0) -> dict[str, Any]:
    """A schema-1 record; the samples are thinned evenly to at most ``max_samples``."""
    total = len(next(iter(samples.values())))
    idx = np.unique(np.linspace(0, total - 1, min(total, max_samples)).round().astype(int))
    values = np.stack([np.asarray(samples[n])[idx] for n in PARAMETER_NAMES], axis=1)
    prov = dict(provenance)
    prov.setdefault("versions", _versions())
    prov.setdefault("seed", seed)
    return {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "parameters": parameters,
        "samples": {"names": list(PARAMETER_NAMES), "values": values.tolist()},
        "diagnostics": diagnostics,
        "observations": observations,
        "provenance": prov,
    }


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file written by ``glassfrac calibrate`` (schema version 1)."""
    path = Path(path)
    if not path.is_file():
        raise GlassfracError(f"calibration file {str(path)!r} not found; make one with "
                             "`glassfrac calibrate MANIFEST -o calibration.json`")
    try:
        record = json.loads(path.read_text())
    except ValueError as e:  # JSON or UTF-8 errors, or an integer of over 4300 digits
        raise GlassfracError(f"{path}: not a JSON calibration file ({e})") from None
    if not isinstance(record, dict) or record.get("schema") != SCHEMA:
        raise GlassfracError(f"{path}: not a glassfrac calibration file (expected \"schema\": "
                             f"\"{SCHEMA}\"); make one with `glassfrac calibrate`")
    version = record.get("schema_version")
    if version != SCHEMA_VERSION:
        raise GlassfracError(f"{path}: calibration schema version {version!r} is not supported "
                             f"(this glassfrac reads version {SCHEMA_VERSION}); re-run "
                             "`glassfrac calibrate` with this version")
    missing = [k for k in ("parameters", "samples", "diagnostics", "provenance") if k not in record]
    if missing:
        raise GlassfracError(f"{path}: calibration file lacks {', '.join(missing)}")
    _check_record(record, path)
    return Calibration(record, path)


def _number(x: Any) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer of hundreds of digits
        return False


def _show(x: Any) -> str:
    """``x`` as the file spells it, cut short."""
    text = json.dumps(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _support(prior) -> tuple[float, float]:
    """The open interval a parameter lives in on the natural scale."""
    return (prior.offset, math.inf) if prior.transform == "log" else (0.0, 1.0)


def _check_record(record: dict[str, Any], path: Path) -> None:
    """Refuse a record that :class:`Calibration` could not use, naming the key at fault: an
    edited or damaged file would otherwise fail deep inside predict or generate. A null is
    how ``save`` writes a NaN (JSON has none), so a null estimate or draw is refused too."""
    fix = "re-run `glassfrac calibrate` to make a new file"
    for key in ("parameters", "samples", "diagnostics", "provenance"):
        if not isinstance(record[key], dict):
            raise GlassfracError(f"{path}: '{key}' must be a mapping, got "
                                 f"{type(record[key]).__name__}; {fix}")
    params = record["parameters"]
    for prior in PARAMETERS:
        name, (lo, hi) = prior.name, _support(prior)
        p = params.get(name)
        if not isinstance(p, dict):
            raise GlassfracError(f"{path}: parameters.{name} is missing or not a mapping (expected "
                                 f"map, median, ci68 and ci95); {fix}")
        for key in ("map", "median"):
            v = p.get(key)
            if not (_number(v) and lo < v < hi):
                within = f"> {lo:g}" if hi == math.inf else f"in ({lo:g}, {hi:g})"
                nan = " (a NaN: the fit that wrote it failed)" if v is None else ""
                raise GlassfracError(f"{path}: parameters.{name}.{key} must be a number {within}, "
                                     f"got {_show(v)}{nan}; {fix}")
        for key in ("ci68", "ci95"):
            v = p.get(key)
            if not (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)):
                raise GlassfracError(f"{path}: parameters.{name}.{key} must be a list [low, high] "
                                     f"of two numbers, got {_show(v)}; {fix}")
        if not isinstance(p.get("informed", True), bool):
            raise GlassfracError(f"{path}: parameters.{name}.informed must be true or false, got "
                                 f"{_show(p['informed'])}; {fix}")
    samples = record["samples"]
    names, values = samples.get("names"), samples.get("values")
    if not (isinstance(names, list) and all(isinstance(n, str) for n in names)
            and len(set(names)) == len(names)):
        raise GlassfracError(f"{path}: samples.names must be a list of distinct parameter names, "
                             f"got {_show(names)}; {fix}")
    lacking = [n for n in PARAMETER_NAMES if n not in names]
    if lacking:
        raise GlassfracError(f"{path}: samples.names lacks {', '.join(lacking)}; {fix}")
    if not (isinstance(values, list) and values):
        raise GlassfracError(f"{path}: samples.values must be a non-empty list of draws, got "
                             f"{_show(values)}; {fix}")
    for i, row in enumerate(values):
        if not (isinstance(row, list) and len(row) == len(names)):
            got = f"{len(row)} values" if isinstance(row, list) else _show(row)
            raise GlassfracError(f"{path}: samples.values[{i}] must be a list of {len(names)} "
                                 f"numbers (one per name in samples.names), got {got}; {fix}")
        for name, x in zip(names, row):
            if not _number(x):
                nan = " (a NaN: the fit that wrote it failed)" if x is None else ""
                raise GlassfracError(f"{path}: samples.values[{i}] has {name} {_show(x)}{nan}; "
                                     f"expected a finite number; {fix}")
    table = np.asarray(values, dtype=float)
    for prior in PARAMETERS:
        lo, hi = _support(prior)
        column = table[:, names.index(prior.name)]
        bad = ~((column > lo) & (column < hi))
        if bad.any():
            within = f"> {lo:g}" if hi == math.inf else f"in ({lo:g}, {hi:g})"
            raise GlassfracError(f"{path}: samples.values[{int(np.argmax(bad))}] has {prior.name} "
                                 f"{float(column[bad][0])!r}, which must be {within}; {fix}")
