"""Quantities at the edges: unit strings such as "4 mm", "36 km/h" or "145 g" become SI floats.

Everything inside glassfrac is SI (metres, seconds, kilograms, pascals, joules, radians).
Conversion happens only here, through pint, so that CLI flags, manifests and scene files all
accept the same spellings. A bare number is refused where a unit is needed: "4" could be
millimetres or metres, and guessing wrong by a factor of 1000 is worse than asking.
"""

from __future__ import annotations

import functools
import math

import pint

from ._errors import GlassfracError

__all__ = ["DIMENSIONS", "parse_quantity", "format_quantity"]

# What each kind of quantity is called in messages, its pint dimensionality, an example and
# the SI unit returned.
DIMENSIONS: dict[str, tuple[str, str, str]] = {
    "length": ("[length]", "4 mm", "m"),
    "speed": ("[length] / [time]", "10 m/s", "m/s"),
    "mass": ("[mass]", "145 g", "kg"),
    "time": ("[time]", "2 ms", "s"),
    "pressure": ("[mass] / [length] / [time] ** 2", "70 GPa", "Pa"),
    "density": ("[mass] / [length] ** 3", "2500 kg/m^3", "kg/m^3"),
    "fracture_energy": ("[mass] / [time] ** 2", "8.3 J/m^2", "J/m^2"),
    "toughness": ("[mass] / [length] ** 0.5 / [time] ** 2", "0.76 MPa*m^0.5", "Pa*m^0.5"),
    "energy": ("[mass] * [length] ** 2 / [time] ** 2", "10 J", "J"),
    "acceleration": ("[length] / [time] ** 2", "9.81 m/s^2", "m/s^2"),
    "angle": ("", "30 deg", "rad"),
}


@functools.cache
def _registry() -> pint.UnitRegistry:
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def _describe(dim: pint.util.UnitsContainer) -> str:
    for name, (spec, _, _) in DIMENSIONS.items():
        if spec and _registry().get_dimensionality(spec) == dim:
            return name.replace("_", " ")
    return "dimensionless" if not dim else str(dim)


def parse_quantity(value: str | float | int, kind: str, *, name: str = "value") -> float:
    """Parse ``value`` as a quantity of ``kind`` (a key of :data:`DIMENSIONS`) and return SI.

    ``value`` is a string with a unit ("4 mm", "0.5 in", "36 km/h", "30 deg"). Bare numbers
    are refused for every kind, angles included, so "30" never silently means radians.
    ``name`` names the input in error messages. Raises :class:`GlassfracError`.
    """
    if kind not in DIMENSIONS:
        raise KeyError(f"unknown quantity kind {kind!r}; expected one of {sorted(DIMENSIONS)}")
    spec, example, si = DIMENSIONS[kind]
    label = kind.replace("_", " ")
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise GlassfracError(
            f"{name}: expected a {label} with a unit such as '{example}', got {value!r}"
        )
    text = str(value).strip()
    if not text:
        raise GlassfracError(f"{name}: expected a {label} such as '{example}', got an empty string")
    ureg = _registry()
    try:
        q = ureg.Quantity(text)
    except Exception:  # pint raises several unrelated types for unparsable text
        raise GlassfracError(
            f"{name}: expected a {label} such as '{example}', got {text!r}, which is not a "
            "number with a unit"
        ) from None
    if not isinstance(q, pint.Quantity):  # a plain number
        q = ureg.Quantity(q)
    if kind != "angle" and q.dimensionless and q.units == ureg.dimensionless:
        raise GlassfracError(
            f"{name}: {text!r} has no unit; expected a {label} such as '{example}'"
        )
    if kind == "angle":
        if q.units == ureg.dimensionless:
            raise GlassfracError(
                f"{name}: {text!r} has no unit; write the angle as '{example}' or '0.5 rad'"
            )
        if not q.dimensionless:
            raise GlassfracError(
                f"{name}: expected an angle such as '{example}', got {text!r} "
                f"({_describe(q.dimensionality)})"
            )
        out = float(q.to("radian").magnitude)
    else:
        if q.dimensionality != ureg.get_dimensionality(spec):
            raise GlassfracError(
                f"{name}: expected a {label} such as '{example}', got {text!r}, which is a "
                f"{_describe(q.dimensionality)}"
            )
        out = float(q.to_base_units().magnitude)
    if not math.isfinite(out):
        raise GlassfracError(f"{name}: expected a finite {label}, got {text!r}")
    return out


def format_quantity(value: float, kind: str, unit: str | None = None, digits: int = 4) -> str:
    """Format an SI ``value`` of ``kind`` for people, in ``unit`` (default: the SI unit)."""
    si = "radian" if kind == "angle" else DIMENSIONS[kind][2]
    if unit is None:
        return f"{value:.{digits}g} {DIMENSIONS[kind][2]}"
    q = _registry().Quantity(value, si)
    return f"{q.to(unit).magnitude:.{digits}g} {unit}"
