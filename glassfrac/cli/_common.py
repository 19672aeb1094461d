"""What every command shares: unit-aware option types, material options, error handling.

Commands import the heavy libraries (JAX, OpenCV, trimesh) inside their function bodies, so
``glassfrac --help`` and argument errors answer without loading them.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from typing import Any, Callable

import click

from .._errors import GlassfracError


class GlassfracGroup(click.Group):
    """A click group whose errors are one line on stderr, exit status 2, no traceback."""

    def main(self, args=None, prog_name=None, standalone_mode=True, **extra):  # noqa: D401
        try:
            rv = super().main(args=args, prog_name=prog_name, standalone_mode=False, **extra)
        except click.exceptions.NoArgsIsHelpError as e:
            # `glassfrac` or `glassfrac scene` alone: the help as click lays it out (the
            # one-line form below is for errors), with click's exit status.
            click.echo(e.ctx.get_help(), err=True)
            code = e.exit_code
        except click.exceptions.Abort:
            click.echo("glassfrac: aborted", err=True)
            code = 1
        except click.ClickException as e:
            click.echo(f"glassfrac: error: {_one_line(e.format_message())}", err=True)
            code = e.exit_code
        except GlassfracError as e:
            click.echo(f"glassfrac: error: {_one_line(str(e))}", err=True)
            code = 2
        except click.exceptions.Exit as e:
            code = e.exit_code
        else:
            code = rv if isinstance(rv, int) else 0
        if standalone_mode:
            sys.exit(code)
        return code


# A seed of the CLI: JAX's PRNG keys and NumPy's generators take it as a 32-bit word, so 2**32
# and -1 would silently repeat the patterns of 0 and 2**32 - 1; they are refused instead.
SEED = click.IntRange(0, 2**32 - 1)


def use_compilation_cache() -> None:
    """Keep JAX's compiled functions on disk between runs of the CLI.

    Every command is a new process, and compiling the pattern generator takes seconds; with
    the cache a second `glassfrac generate` of a similar size starts at once. The folder is
    ``$GLASSFRAC_JAX_CACHE`` (``off`` disables it), else ``$XDG_CACHE_HOME/glassfrac/jax``
    (``~/.cache/glassfrac/jax``).
    """
    import os
    from pathlib import Path

    path = os.environ.get("GLASSFRAC_JAX_CACHE")
    if path is None:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = str(Path(base) / "glassfrac" / "jax")
    if path.strip().lower() in ("", "0", "off", "none", "false"):
        return
    import jax

    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # a read-only home: run without the cache rather than fail
    jax.config.update("jax_compilation_cache_dir", path)
    # The small helpers compile in a fraction of a second each, but there are dozens of them.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def _one_line(text: str) -> str:
    return " ".join(text.split())


class Quantity(click.ParamType):
    """A quantity with a unit ("4 mm"), converted to an SI float."""

    def __init__(self, kind: str):
        self.kind = kind
        self.name = kind.replace("_", " ")

    def convert(self, value, param, ctx):
        if isinstance(value, float):
            return value
        from ..units import parse_quantity

        try:
            return parse_quantity(value, self.kind, name=_param_name(param))
        except GlassfracError as e:
            self.fail(str(e).split(": ", 1)[-1], param, ctx)


class QuantityList(click.ParamType):
    """Comma-separated quantities of one kind ("1m,0.5m"), a fixed count of them."""

    def __init__(self, kind: str, count: int | tuple[int, ...], example: str):
        self.kind = kind
        self.counts = (count,) if isinstance(count, int) else count
        self.example = example
        self.name = f"{kind} list"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        from ..units import parse_quantity

        parts = [p for p in str(value).split(",")]
        if len(parts) not in self.counts:
            want = " or ".join(str(c) for c in self.counts)
            self.fail(
                f"expected {want} comma-separated values such as '{self.example}', "
                f"got {value!r}",
                param,
                ctx,
            )
        try:
            return tuple(parse_quantity(p, self.kind, name=_param_name(param)) for p in parts)
        except GlassfracError as e:
            self.fail(str(e).split(": ", 1)[-1], param, ctx)


def _param_name(param) -> str:
    return param.opts[0] if param is not None and param.opts else "value"


def positive(name: str, value: float | None, unit: str, *, allow_zero: bool = False) -> None:
    """Refuse a negative (or zero) quantity with a message naming the flag; ``unit`` is the
    SI unit the value is in, for the message."""
    if value is None:
        return
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise click.BadParameter(f"must be {bound}, got {value:g} {unit}", param_hint=name)


def material_options(func: Callable) -> Callable:
    """--material, --material-file and per-property overrides with units."""
    options = [
        click.option(
            "--material",
            "material_name",
            default="soda-lime",
            show_default=True,
            help="Material preset name (see `glassfrac materials`).",
        ),
        click.option(
            "--material-file",
            type=click.Path(dir_okay=False),
            help="TOML or JSON file of material properties (overrides --material).",
        ),
        click.option("--youngs", type=Quantity("pressure"), help="Young's modulus, e.g. '70 GPa'."),
        click.option("--poisson", type=float, help="Poisson ratio, e.g. 0.22."),
        click.option("--density", type=Quantity("density"), help="Density, e.g. '2500 kg/m^3'."),
        click.option(
            "--fracture-energy",
            type=Quantity("fracture_energy"),
            help="Fracture energy Gamma = K_Ic^2/E, e.g. '8.25 J/m^2'.",
        ),
        click.option(
            "--toughness",
            type=Quantity("toughness"),
            help="Fracture toughness K_Ic, e.g. '0.76 MPa*m^0.5' (instead of --fracture-energy).",
        ),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def resolve_material(
    material_name: str,
    material_file: str | None,
    youngs: float | None,
    poisson: float | None,
    density: float | None,
    fracture_energy: float | None,
    toughness: float | None,
):
    """The material the flags describe, with a preset's caution printed once on stderr."""
    from ..materials import (
        GlassfracWarning,
        get_material,
        load_material,
        preset_warning,
    )

    # (Gamma = K^2 / E would drop the sign of a negative --toughness, and an empty
    # --material-file would quietly mean --material.)
    positive("--toughness", toughness, "Pa*m^0.5")
    if material_file is not None and not material_file.strip():
        raise click.BadParameter("expected a TOML or JSON file, got an empty path; leave the "
                                 "flag out to use --material", param_hint="--material-file")
    if material_file is not None:
        material = load_material(material_file)
    else:
        warning = preset_warning(material_name)
        if warning:
            click.echo(f"glassfrac: warning: {warning}", err=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GlassfracWarning)
            material = get_material(material_name)
    if fracture_energy is not None and toughness is not None:
        raise click.BadParameter(
            "give either --fracture-energy or --toughness, not both", param_hint="--toughness"
        )
    changes: dict[str, Any] = {}
    if youngs is not None:
        changes["youngs_modulus"] = youngs
    if poisson is not None:
        changes["poisson_ratio"] = poisson
    if density is not None:
        changes["density"] = density
    if fracture_energy is not None:
        changes["fracture_energy"] = fracture_energy
    if toughness is not None:
        changes["fracture_energy"] = toughness**2 / changes.get(
            "youngs_modulus", float(material.youngs_modulus)
        )
    if changes:
        name = material.name if material_file else f"{material.name} (modified)"
        material = material.replace(**changes, name=name)
    return material


def emit_json(obj: Any) -> None:
    """One JSON object on stdout (NaN written as null)."""
    click.echo(json.dumps(_clean(obj), indent=2))


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "ndim", 1) == 0:
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def table(rows: list[tuple[str, str]]) -> str:
    """A two-column aligned text table."""
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in rows)
