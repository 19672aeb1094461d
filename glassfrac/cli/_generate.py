"""`glassfrac generate`: a crack pattern from physics and artist controls, to SVG, PNG or JSON.

The pattern flags (:func:`pattern_options`) and their translation into
:class:`~glassfrac.params.PatternParams` (:func:`params_from_flags`) are shared with
`glassfrac fracture`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from .._errors import GlassfracError
from ._common import SEED, Quantity, QuantityList, material_options, positive, resolve_material

# flag name -> (PatternParams field, click type, help)
PATTERN_FLAGS: list[tuple[str, str, Any, str]] = [
    ("--radials", "n_radial", int, "Number of radial cracks (default: the star-crack law)."),
    ("--step", "step", Quantity("length"), "Radial step scale, e.g. '2 cm'."),
    ("--curviness", "curviness", Quantity("angle"), "Radial direction change per step, e.g. '3 deg'."),
    ("--jaggedness", "jaggedness", float, "Radial sideways jitter per point, as a fraction of the step."),
    ("--branch-prob", "branch_prob", float, "Branching probability per step, in [0, 1]."),
    ("--branch-decay", "branch_decay", float, "Children branch with p**decay (>= 1.1; default 2)."),
    ("--branch-angle", "branch_angle", Quantity("angle"), "Angle between two branches, e.g. '30 deg'."),
    ("--rings", "n_rings", int, "Number of concentric rings."),
    ("--ring-radius", "ring_radius", Quantity("length"), "Radius of the first ring, e.g. '3 cm'."),
    ("--ring-growth", "ring_growth", float, "Ratio of successive ring radii (> 1)."),
    ("--ring-step", "ring_step", Quantity("length"), "Ring step scale, e.g. '1.5 cm'."),
    ("--ring-curviness", "ring_curviness", Quantity("angle"), "Ring direction change per step, e.g. '5 deg'."),
    ("--ring-jaggedness", "ring_jaggedness", float, "Ring jitter per point, as a fraction of the ring step."),
    ("--ring-completeness", "ring_completeness", float, "Probability that each ring arc exists."),
    ("--ring-spread", "ring_spread", float, "Relative scatter of ring radii."),
    ("--force-falloff", "force_falloff", Quantity("length"), "Distance over which fragment speed falls by e, e.g. '10 cm'."),
    ("--terminate", "terminate_distance", Quantity("length"), "Terminating edge: cracks stop this far from the impact, e.g. '30 cm'."),
]

# PatternParams field -> quantity kind, for unit strings in --impacts files.
FIELD_KINDS = {field: getattr(kind, "kind", None) for _, field, kind, _ in PATTERN_FLAGS}


def pattern_options(func):
    """The physics-free pattern flags: every artist control, plus --pane, --impact, --seed."""
    options = [
        click.option("--pane", type=QuantityList("length", 2, "1m,1m"), default="1m,1m",
                     show_default=True, help="Pane width,height."),
        click.option("--impact", type=QuantityList("length", 2, "0.1m,0.2m"), default="0m,0m",
                     show_default=True, help="Impact x,y from the pane centre."),
        click.option("--seed", type=SEED, default=0, show_default=True,
                     help="Random seed: the same seed gives the same pattern."),
        click.option("--impactor-mass", type=Quantity("mass"), default="145 g", show_default=True,
                     help="Impactor mass (kinetic energy, crack extent)."),
        click.option("--impactor-diameter", type=Quantity("length"), default="74 mm",
                     show_default=True, help="Impactor diameter (contact time, ring radius)."),
    ] + [
        click.option(flag, field, type=kind, default=None, help=text)
        for flag, field, kind, text in PATTERN_FLAGS
    ]
    for option in reversed(options):
        func = option(func)
    return func


def overrides_from_flags(flags: dict[str, Any]) -> dict[str, Any]:
    """The PatternParams overrides the user gave (unset flags left to physics)."""
    out = {}
    for flag, field, _, _ in PATTERN_FLAGS:
        value = flags.get(field)
        if value is None:
            continue
        if field in ("n_radial", "n_rings") and value < 0:
            raise click.BadParameter(f"a count must be >= 0, got {value}", param_hint=flag)
        if field in ("branch_prob", "ring_completeness") and not 0 <= value <= 1:
            raise click.BadParameter(f"a probability must be in [0, 1], got {value:g}", param_hint=flag)
        if field == "ring_growth" and not value > 1:
            raise click.BadParameter(
                f"rings grow outwards: the ratio must be > 1, got {value:g}", param_hint=flag
            )
        if field == "terminate_distance":
            positive(flag, value, "m", allow_zero=True)
            out["terminate"] = True
        out[field] = value
    return out


def params_from_flags(material, thickness: float, speed: float, *, pane, impact, impactor_mass,
                      impactor_diameter, key, law=None, overrides: dict[str, Any]):
    """PatternParams for one impact: physics defaults, then the user's overrides."""
    from ..params import Impactor, pattern_params
    from ..physics import StarCrackLaw

    impactor = Impactor(mass=impactor_mass, diameter=impactor_diameter)
    return pattern_params(
        material, thickness, speed, impact=impact, pane_size=pane, impactor=impactor,
        law=law or StarCrackLaw(), key=key, **overrides,
    )


# The PatternParams fields of --impacts files that are plain numbers (no unit), by their type.
_PLAIN_TYPES = {field: kind for _, field, kind, _ in PATTERN_FLAGS if kind in (int, float)}


def _plain_value(where: str, field: str, value):
    """A unitless value of an --impacts file: ``terminate`` a boolean, a count a whole number,
    the others a finite number (YAML's booleans are not numbers here)."""
    import math

    if field == "terminate":
        if not isinstance(value, bool):
            raise GlassfracError(f"{where}: terminate must be true or false, got {value!r}")
        return value
    want = _PLAIN_TYPES.get(field, float)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if want is int:
        ok = ok and float(value) == int(value)
    if not ok:
        what = "a whole number" if want is int else "a finite number"
        raise GlassfracError(f"{where}: {field} must be {what}, got {value!r}")
    return int(value) if want is int else float(value)


def _read_impacts(path: str, defaults: dict[str, Any]) -> list[dict[str, Any]]:
    """Impacts from a YAML or JSON file: a list (or {"impacts": [...]}) of
    ``{position: "x,y" | [x, y], speed, time, <PatternParams overrides>}``, sorted by time."""
    import yaml

    from ..units import parse_quantity

    p = Path(path)
    if not p.is_file():
        raise GlassfracError(f"--impacts: file {path!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text("utf-8"))  # YAML is a superset of JSON
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise GlassfracError(f"--impacts: {path!r} is not valid YAML or JSON: {e}") from None
    if isinstance(data, dict):
        data = data.get("impacts")
    if not isinstance(data, list) or not data:
        raise GlassfracError(
            f"--impacts: {path!r} must hold a list of impacts, e.g. "
            "[{position: '0.1m,0.2m', speed: '10 m/s', time: '0 s'}]"
        )
    out = []
    for i, row in enumerate(data):
        where = f"--impacts {path}: impact {i + 1}"
        if not isinstance(row, dict) or "position" not in row:
            raise GlassfracError(f"{where}: expected a mapping with at least 'position'")
        row = dict(row)
        pos = row.pop("position")
        parts = pos.split(",") if isinstance(pos, str) else list(pos) if isinstance(pos, list) else []
        if len(parts) != 2:
            raise GlassfracError(f"{where}: position must be 'x,y', got {pos!r}")
        position = tuple(parse_quantity(str(v), "length", name=f"{where}: position") for v in parts)
        speed = row.pop("speed", None)
        if speed is None:
            speed = defaults["speed"]
        else:
            speed = parse_quantity(str(speed), "speed", name=f"{where}: speed")
            positive(f"{where}: speed", speed, "m/s")
        time = row.pop("time", None)
        time = float(i) if time is None else parse_quantity(str(time), "time", name=f"{where}: time")
        overrides = {}
        for field, value in row.items():
            if field not in FIELD_KINDS and field not in ("terminate",):
                raise GlassfracError(
                    f"{where}: unknown key {field!r}; expected position, speed, time or a "
                    f"pattern parameter ({', '.join(sorted(FIELD_KINDS))})"
                )
            kind = FIELD_KINDS.get(field)
            if kind:
                overrides[field] = parse_quantity(str(value), kind, name=f"{where}: {field}")
            else:
                overrides[field] = _plain_value(where, field, value)
            if field == "terminate_distance":
                overrides["terminate"] = True
        out.append({"position": position, "speed": speed, "time": time, "overrides": overrides})
    return sorted(out, key=lambda r: r["time"])


def check_output(path: str, force: bool, allowed: tuple[str, ...], *, inputs=(),
                 hint: str = "-o") -> Path:
    """The output path, refusing unknown extensions, a folder, a missing folder and, even with
    --force, any of ``inputs`` (the command's input files); without --force, existing files."""
    p = Path(path)
    if p.suffix.lower() not in allowed:
        raise click.BadParameter(
            f"expected a file ending in {', '.join(allowed)}, got {path!r}", param_hint=hint
        )
    if p.is_dir():
        raise click.BadParameter(f"{path!r} is a folder; give a file path", param_hint=hint)
    for src in inputs:
        if src is not None and _same_file(p, Path(src)):
            raise click.BadParameter(
                f"{path!r} is an input of this command ({str(src)!r}); write the output elsewhere",
                param_hint=hint,
            )
    if p.exists() and not force:
        raise click.BadParameter(f"{path!r} exists; pass --force to overwrite it", param_hint=hint)
    if not p.parent.exists():
        raise click.BadParameter(f"folder {str(p.parent)!r} does not exist", param_hint=hint)
    if not p.parent.is_dir():
        raise click.BadParameter(f"{str(p.parent)!r} is a file, not a folder", param_hint=hint)
    return p


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (links and relative paths resolved)."""
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


@click.command("generate")
@material_options
@click.option("--thickness", type=Quantity("length"), default="4 mm", show_default=True,
              help="Plate thickness.")
@click.option("--speed", type=Quantity("speed"), default="10 m/s", show_default=True,
              help="Normal impact speed.")
@pattern_options
@click.option("--impacts", "impacts_file", type=click.Path(dir_okay=False),
              help="YAML/JSON list of timed impacts (position, speed, time, overrides).")
@click.option("--calibration", "calibration_file", type=click.Path(dir_okay=False),
              help="Calibration file from `glassfrac calibrate`: each seed draws the law and "
                   "the calibrated controls from its posterior (flags still override).")
@click.option("-o", "--output", required=True, help="Output file: .svg, .png or .json.")
@click.option("--force", is_flag=True, help="Overwrite the output file if it exists.")
def generate_cmd(material_name, material_file, youngs, poisson, density, fracture_energy,
                 toughness, thickness, speed, pane, impact, seed, impactor_mass,
                 impactor_diameter, impacts_file, calibration_file, output, force, **flags):
    """Generate a crack pattern and write it as SVG, PNG or JSON."""
    out = check_output(output, force, (".svg", ".png", ".json"),
                       inputs=(impacts_file, calibration_file, material_file))
    positive("--thickness", thickness, "m")
    positive("--speed", speed, "m/s")
    positive("--impactor-mass", impactor_mass, "kg")
    positive("--impactor-diameter", impactor_diameter, "m")
    for flag, value in (("--pane", pane),):
        for v in value:
            positive(flag, v, "m")
    overrides = overrides_from_flags(flags)
    material = resolve_material(material_name, material_file, youngs, poisson, density,
                                fracture_energy, toughness)

    import jax.random as jr

    from ..pattern import generate, rectangle

    cal = None
    if calibration_file is not None:
        from ..calibrate import load_calibration

        cal = load_calibration(calibration_file)

    if impacts_file and click.get_current_context().get_parameter_source("impact") is not \
            click.core.ParameterSource.DEFAULT:
        raise click.UsageError("give either --impact or --impacts (the file's positions), not both")
    impacts = (
        _read_impacts(impacts_file, {"speed": speed})
        if impacts_file
        else [{"position": impact, "speed": speed, "time": 0.0, "overrides": {}}]
    )
    key = jr.key(seed)
    k_params, k_pattern = jr.split(key)
    param_keys = jr.split(k_params, len(impacts))
    plist = []
    for imp, k in zip(impacts, param_keys):
        if cal is not None:
            from ..params import Impactor

            plist.append(cal.pattern_params(
                material, thickness, imp["speed"], key=k, impact=imp["position"], pane_size=pane,
                impactor=Impactor(mass=impactor_mass, diameter=impactor_diameter),
                **{**overrides, **imp["overrides"]},
            ))
            continue
        plist.append(params_from_flags(
            material, thickness, imp["speed"], pane=pane, impact=imp["position"],
            impactor_mass=impactor_mass, impactor_diameter=impactor_diameter, key=k,
            overrides={**overrides, **imp["overrides"]},
        ))
    pattern = generate(plist, key=k_pattern, outline=rectangle(*pane))
    pattern.seed = seed
    pattern.save(out)
    counts = ", ".join(f"{pattern.count(k)} {k}" for k in ("radial", "branch", "concentric"))
    click.echo(f"{out}: {len(impacts)} impact(s), {counts}", err=True)
    if pattern.overflow:
        click.echo("glassfrac: warning: the pattern did not fit its capacity; some cracks "
                   "were cut short (lower --branch-prob or raise --step)", err=True)
