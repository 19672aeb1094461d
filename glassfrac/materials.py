"""Materials: a validated pytree of elastic and fracture properties, and the shipped presets.

A :class:`Material` is an ``equinox.Module``, so it passes through ``jax.jit``, ``jax.vmap``
and ``jax.grad`` like any pytree and its float fields can be differentiated. Presets live in
``glassfrac/data/materials.toml`` with a source for every value; the convention for fracture
energy is Gamma = K_Ic^2 / E throughout (see DESIGN.md, literature notes).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import tomllib
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

import equinox as eqx
import jax

from ._errors import GlassfracError
from .units import parse_quantity

__all__ = [
    "Material",
    "MaterialPreset",
    "GlassfracWarning",
    "get_material",
    "list_materials",
    "load_material",
    "material_names",
]


class GlassfracWarning(UserWarning):
    """A result glassfrac can give but that the user should treat with care."""


# field -> (quantity kind for unit strings, description for messages)
_FIELDS: dict[str, tuple[str, str]] = {
    "youngs_modulus": ("pressure", "Young's modulus E"),
    "poisson_ratio": ("", "Poisson ratio nu"),
    "density": ("density", "density rho"),
    "fracture_energy": ("fracture_energy", "fracture energy Gamma"),
    "tensile_strength": ("pressure", "tensile strength"),
    "surface_stress": ("pressure", "residual surface compression"),
}


def _concrete(x: Any) -> float | None:
    """The value of ``x`` as a float, or None while tracing (checks then run outside jit)."""
    if isinstance(x, jax.core.Tracer):
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        raise GlassfracError(f"expected a number, got {x!r} ({type(x).__name__})") from None


class Material(eqx.Module):
    """Elastic and fracture properties of a plate material, in SI units.

    Attributes:
        youngs_modulus: Young's modulus E [Pa], > 0.
        poisson_ratio: Poisson ratio nu [-], 0 <= nu < 0.5.
        density: density rho [kg/m^3], > 0.
        fracture_energy: fracture energy Gamma = K_Ic^2 / E [J/m^2], > 0.
        tensile_strength: characteristic bending strength [Pa]; NaN when unknown.
        surface_stress: magnitude of the residual surface compression [Pa], >= 0
            (about 100 MPa for fully tempered glass, 0 for annealed).
        name: a label, not used in any computation.
    """

    youngs_modulus: Any
    poisson_ratio: Any
    density: Any
    fracture_energy: Any
    tensile_strength: Any = math.nan
    surface_stress: Any = 0.0
    name: str = eqx.field(static=True, default="custom")

    def __check_init__(self):
        checks = {
            "youngs_modulus": (lambda v: v > 0, "> 0 Pa", "e.g. 70e9 for soda-lime glass"),
            "poisson_ratio": (lambda v: 0 <= v < 0.5, "in [0, 0.5)", "e.g. 0.22 for glass"),
            "density": (lambda v: v > 0, "> 0 kg/m^3", "e.g. 2500 for glass"),
            "fracture_energy": (lambda v: v > 0, "> 0 J/m^2", "e.g. 8.25 for soda-lime glass"),
            "tensile_strength": (
                lambda v: math.isnan(v) or v > 0,
                "> 0 Pa (or NaN when unknown)",
                "e.g. 45e6 for annealed glass",
            ),
            "surface_stress": (lambda v: v >= 0, ">= 0 Pa", "0 for annealed, ~100e6 tempered"),
        }
        for field, (ok, valid, hint) in checks.items():
            raw = getattr(self, field)
            value = _concrete(raw)
            if value is None:
                continue
            if (field != "tensile_strength" and not math.isfinite(value)) or not ok(value):
                raise GlassfracError(
                    f"Material {self.name!r}: {_FIELDS[field][1]} ({field}) must be {valid}, "
                    f"got {value!r}; {hint}"
                )

    @classmethod
    def from_toughness(cls, *, youngs_modulus, toughness, **kwargs) -> "Material":
        """A material whose fracture energy is K_Ic^2 / E from its toughness K_Ic [Pa m^0.5]."""
        k = _concrete(toughness)
        # K^2 drops the sign, so Gamma's own check cannot see a negative K: checked here.
        if k is not None and not (math.isfinite(k) and k > 0):
            raise GlassfracError(
                f"Material {kwargs.get('name', 'custom')!r}: {_TOUGHNESS_RULE}, got {k!r}"
            )
        return cls(
            youngs_modulus=youngs_modulus,
            fracture_energy=toughness**2 / youngs_modulus,
            **kwargs,
        )

    @property
    def toughness(self):
        """Fracture toughness K_Ic = sqrt(Gamma E) [Pa m^0.5]."""
        return (self.fracture_energy * self.youngs_modulus) ** 0.5

    def replace(self, **changes) -> "Material":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-float SI properties, keyed with their units, for JSON output."""
        out: dict[str, Any] = {"name": self.name}
        units = {
            "youngs_modulus": "Pa",
            "poisson_ratio": "",
            "density": "kg_m3",
            "fracture_energy": "J_m2",
            "tensile_strength": "Pa",
            "surface_stress": "Pa",
        }
        for field, unit in units.items():
            value = float(getattr(self, field))
            out[f"{field}_{unit}" if unit else field] = None if math.isnan(value) else value
        out["toughness_Pa_sqrt_m"] = float(self.toughness)
        return out


@dataclasses.dataclass(frozen=True)
class MaterialPreset:
    """A shipped material: its key, the material, aliases, a source per value, a warning."""

    key: str
    material: Material
    aliases: tuple[str, ...]
    sources: dict[str, str]
    warning: str | None = None


@functools.cache
def _presets() -> dict[str, MaterialPreset]:
    text = resources.files("glassfrac").joinpath("data/materials.toml").read_text("utf-8")
    out = {}
    for key, row in tomllib.loads(text).items():
        material = Material(
            youngs_modulus=float(row["youngs_modulus"]),
            poisson_ratio=float(row["poisson_ratio"]),
            density=float(row["density"]),
            fracture_energy=float(row["fracture_energy"]),
            tensile_strength=float(row["tensile_strength"]),
            surface_stress=float(row["surface_stress"]),
            name=row["name"],
        )
        out[key] = MaterialPreset(
            key=key,
            material=material,
            aliases=tuple(row.get("aliases", ())),
            sources=dict(row["sources"]),
            warning=row.get("warning"),
        )
    return out


def _normalise(name: str) -> str:
    return "-".join(name.strip().lower().replace("_", " ").split())


def material_names() -> list[str]:
    """Preset keys, in the order of the data file."""
    return list(_presets())


def list_materials() -> list[MaterialPreset]:
    """All presets with their sources."""
    return list(_presets().values())


def _lookup(name: str) -> MaterialPreset:
    presets = _presets()
    wanted = _normalise(name)
    names: dict[str, str] = {}
    for key, preset in presets.items():
        names[key] = key
        names[_normalise(preset.material.name)] = key
        for alias in preset.aliases:
            names[_normalise(alias)] = key
    if wanted in names:
        return presets[names[wanted]]
    close = difflib.get_close_matches(wanted, list(names), n=3, cutoff=0.5)
    suggestion = sorted({names[c] for c in close}, key=list(presets).index)
    hint = (
        f"did you mean {', '.join(repr(s) for s in suggestion)}?"
        if suggestion
        else f"known presets: {', '.join(presets)}"
    )
    raise GlassfracError(f"unknown material {name!r}; {hint} (`glassfrac materials` lists them)")


def get_material(name: str) -> Material:
    """The preset called ``name`` (a key, its full name or an alias; case-insensitive).

    Unknown names raise :class:`GlassfracError` suggesting the closest preset names. Presets
    that the brittle law fits poorly (polycarbonate) emit a :class:`GlassfracWarning`.
    """
    preset = _lookup(name)
    if preset.warning:
        warnings.warn(preset.warning, GlassfracWarning, stacklevel=2)
    return preset.material


def preset_warning(name: str) -> str | None:
    """The preset's caution, if it has one (used by the CLI to print it once)."""
    return _lookup(name).warning


# Toughness is no field (a Material keeps Gamma = K^2 / E) but is read like one.
_TOUGHNESS = ("toughness", "fracture toughness K_Ic")
_TOUGHNESS_RULE = ("toughness (fracture toughness K_Ic) must be a finite number > 0 Pa*m^0.5, "
                   "e.g. '0.76 MPa*m^0.5' for soda-lime glass")


def _parse_property(field: str, value: Any, origin: str) -> float:
    kind, label = _TOUGHNESS if field == "toughness" else _FIELDS[field]
    if isinstance(value, str) and kind:
        return parse_quantity(value, kind, name=f"{origin}: {field}")
    if isinstance(value, str):
        # The dimensionless Poisson ratio as text, as every cell of a CSV manifest is.
        try:
            return float(value)
        except ValueError:
            raise GlassfracError(
                f"{origin}: {field} ({label}) must be a plain number such as 0.22, got {value!r}"
            ) from None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        expected = "a number in SI units or a string with a unit" if kind else "a number"
        raise GlassfracError(f"{origin}: {field} ({label}) must be {expected}, got {value!r}")
    try:
        return float(value)
    except OverflowError:  # an integer of hundreds of digits
        raise GlassfracError(
            f"{origin}: {field} ({label}) is too large, got an integer of {len(str(value))} digits"
        ) from None


def material_from_mapping(data: dict[str, Any], *, origin: str = "material") -> Material:
    """A material from a mapping of properties (SI numbers or unit strings).

    ``base`` names a preset to start from; ``toughness`` (K_Ic) may stand in for
    ``fracture_energy``. Unknown keys are errors, so a typo is not silently ignored.
    """
    data = dict(data)
    allowed = set(_FIELDS) | {"name", "base", "toughness"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise GlassfracError(
            f"{origin}: unknown key(s) {', '.join(unknown)}; expected some of {sorted(allowed)}"
        )
    base = data.pop("base", None)
    if "name" in data and not isinstance(data["name"], str):
        # str() would make a JSON null the name "None".
        raise GlassfracError(
            f"{origin}: name must be a string such as \"my glass\", got {data['name']!r}"
        )
    name = str(data.pop("name", base or "custom"))
    fields: dict[str, float] = {}
    if base is not None:
        b = _lookup(str(base)).material
        fields = {f: float(getattr(b, f)) for f in _FIELDS}
    has_toughness = "toughness" in data  # a null is refused below, like a null of a field
    toughness = data.pop("toughness", None)
    for field, value in data.items():
        fields[field] = _parse_property(field, value, origin)
    if has_toughness:
        if "fracture_energy" in data:
            raise GlassfracError(
                f"{origin}: give either fracture_energy or toughness, not both"
            )
        k = _parse_property("toughness", toughness, origin)
        # K^2 drops the sign, so the check of Gamma cannot see a negative K: checked here.
        if not (math.isfinite(k) and k > 0):
            raise GlassfracError(f"{origin}: {_TOUGHNESS_RULE}, got {toughness!r}")
        if "youngs_modulus" not in fields:
            raise GlassfracError(f"{origin}: toughness needs youngs_modulus to give Gamma")
        fields["fracture_energy"] = k**2 / fields["youngs_modulus"]
    missing = [f for f in ("youngs_modulus", "poisson_ratio", "density", "fracture_energy")
               if f not in fields]
    if missing:
        raise GlassfracError(
            f"{origin}: missing {', '.join(missing)}; give them, or `base = \"soda-lime\"` "
            "to start from a preset"
        )
    return Material(**fields, name=name)


def load_material(path: str | Path) -> Material:
    """A custom material from a TOML or JSON file of properties (see
    :func:`material_from_mapping` for the keys)."""
    path = Path(path)
    if not path.is_file():
        raise GlassfracError(f"material file {str(path)!r} does not exist")
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(path.read_text("utf-8"))
        elif path.suffix.lower() == ".json":
            data = json.loads(path.read_text("utf-8"))
        else:
            raise GlassfracError(
                f"material file {str(path)!r}: expected a .toml or .json file, got "
                f"{path.suffix or 'no extension'!r}"
            )
    except GlassfracError:
        raise
    except ValueError as e:  # TOML, JSON or UTF-8 errors, or an integer of over 4300 digits
        raise GlassfracError(f"material file {str(path)!r} could not be parsed: {e}") from None
    if not isinstance(data, dict):
        raise GlassfracError(f"material file {str(path)!r}: expected a table of properties")
    return material_from_mapping(data, origin=str(path))
