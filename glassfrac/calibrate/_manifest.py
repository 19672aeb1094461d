"""The manifest of a photo set: what is known about each photo (or each hand-counted break).

A manifest is a CSV or YAML file with one row per photo or per observation. Quantities carry
their units in the cell ("4 mm", "22 m/s") and are parsed by :func:`glassfrac.units.parse_quantity`;
photo paths are relative to the manifest. Rows that cannot be used (missing file, unknown
material, no speed, a quantity of the wrong kind, neither a photo nor a count) are never dropped
silently: :func:`read_manifest` lists each with its row number and the reason, and with
``strict=True`` the first such row is an error instead.

Columns (only ``material``, ``thickness`` and ``speed`` are required, plus ``photo`` or
``radial_count``):

=====================  ========================================================================
photo                  image path, relative to the manifest
material               a preset name (``glassfrac materials``); property columns
                       ``youngs_modulus``, ``poisson_ratio``, ``density``, ``fracture_energy``
                       or ``toughness``, ``tensile_strength``, ``surface_stress`` override it
                       or, without a name, describe a custom material
thickness              plate thickness ("4 mm")
speed                  normal impact speed ("22 m/s")
speed_sigma            standard uncertainty of the speed ("1.5 m/s" or "10 %")
impactor_mass          impactor mass ("145 g"); default a baseball (drives ring radii)
impactor_diameter      impactor diameter ("74 mm")
pane_width/height      pane size ("1 m"); default 1 m (sets the generator's step and reach)
px_per_mm              pixel scale of the photo (a number of pixels per millimetre, or "12 px/mm")
center_x, center_y     impact centre in pixels (column, row), when known
radial_count           hand count of radial cracks (takes the place of extraction)
ring_count             hand count of concentric rings
=====================  ========================================================================

In YAML the file is either a list of rows or a mapping with ``rows`` (a list) and ``defaults``
(a mapping applied to every row that lacks the column).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import math
import warnings
from pathlib import Path
from typing import Any

from .._errors import GlassfracError
from ..materials import GlassfracWarning, Material, get_material, material_from_mapping
from ..units import parse_quantity

__all__ = ["ManifestRow", "Manifest", "SkippedRow", "read_manifest", "COLUMNS"]

_PROPERTY_COLUMNS = (
    "youngs_modulus",
    "poisson_ratio",
    "density",
    "fracture_energy",
    "toughness",
    "tensile_strength",
    "surface_stress",
)
COLUMNS = (
    "photo",
    "material",
    "thickness",
    "speed",
    "speed_sigma",
    "impactor_mass",
    "impactor_diameter",
    "pane_width",
    "pane_height",
    "px_per_mm",
    "center_x",
    "center_y",
    "radial_count",
    "ring_count",
    "label",
) + _PROPERTY_COLUMNS


@dataclasses.dataclass(frozen=True)
class ManifestRow:
    """One usable row, in SI units.

    Attributes:
        row: the row number as the user sees it (CSV: the line number, header = 1; YAML: the
            1-based position in the list).
        photo: absolute path of the photo, or None for a counts-only row.
        material: the plate material; ``material_name`` is what the row called it.
        thickness: plate thickness [m]; speed: impact speed [m/s]; speed_sigma: its standard
            uncertainty [m/s] (0 when exact).
        impactor_mass [kg], impactor_diameter [m]: None when not given.
        pane_size: (width, height) [m].
        pixel_scale: metres per pixel, or None.
        center: impact centre (x, y) in pixels, or None.
        radial_count, ring_count: hand counts, or None.
    """

    row: int
    photo: Path | None
    material: Material
    material_name: str
    thickness: float
    speed: float
    speed_sigma: float = 0.0
    impactor_mass: float | None = None
    impactor_diameter: float | None = None
    pane_size: tuple[float, float] = (1.0, 1.0)
    pixel_scale: float | None = None
    center: tuple[float, float] | None = None
    radial_count: int | None = None
    ring_count: int | None = None
    label: str = ""

    def describe(self) -> dict[str, Any]:
        """Plain values for provenance and reports."""
        return {
            "row": self.row,
            "label": self.label,
            "photo": None if self.photo is None else str(self.photo),
            "material": self.material_name,
            "thickness_m": self.thickness,
            "speed_m_s": self.speed,
            "speed_sigma_m_s": self.speed_sigma,
            "impactor_mass_kg": self.impactor_mass,
            "impactor_diameter_m": self.impactor_diameter,
            "pane_size_m": list(self.pane_size),
            "pixel_scale_m_per_px": self.pixel_scale,
            "center_px": None if self.center is None else list(self.center),
            "radial_count": self.radial_count,
            "ring_count": self.ring_count,
        }


@dataclasses.dataclass(frozen=True)
class SkippedRow:
    """A row left out, with its number and the reason."""

    row: int
    reason: str

    def __str__(self) -> str:
        return f"row {self.row}: {self.reason}"


@dataclasses.dataclass
class Manifest:
    """The usable rows of a manifest, the rows left out, and the file's identity."""

    path: Path
    rows: list[ManifestRow]
    skipped: list[SkippedRow]
    sha256: str

    def provenance(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "sha256": self.sha256,
            "n_rows": len(self.rows) + len(self.skipped),
            "n_used": len(self.rows),
            "skipped": [{"row": s.row, "reason": s.reason} for s in self.skipped],
        }


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


def _quantity(raw: dict, column: str, kind: str, *, required: bool = False):
    value = raw.get(column)
    if _blank(value):
        if required:
            raise GlassfracError(f"no {column} given; add a '{column}' cell such as "
                                 f"'{ {'length': '4 mm', 'speed': '10 m/s'}.get(kind, '1') }'")
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        raise GlassfracError(
            f"{column} {value!r} has no unit; write it with one, e.g. "
            f"'{value} {'mm' if kind == 'length' else 'm/s' if kind == 'speed' else 'g'}'"
        )
    return parse_quantity(str(value), kind, name=column)


def _count(raw: dict, column: str) -> int | None:
    value = raw.get(column)
    if _blank(value):
        return None
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise GlassfracError(f"{column} must be a whole number >= 0, got {value!r}") from None
    if not (f >= 0 and f == int(f)):
        raise GlassfracError(f"{column} must be a whole number >= 0, got {value!r}")
    return int(f)


def _pixel_scale(raw: dict) -> float | None:
    """Metres per pixel from a ``px_per_mm`` cell: a bare number (the column names the unit)
    or a string such as '12 px/mm' or '300 px/in'."""
    value = raw.get("px_per_mm")
    if _blank(value):
        return None
    text = str(value).strip()
    try:
        per_mm = float(text)
    except ValueError:
        num, _, unit = text.partition("px/")
        if not unit:
            raise GlassfracError(
                f"px_per_mm: expected pixels per millimetre such as '12' or '12 px/mm', got {text!r}"
            ) from None
        try:
            per_mm = float(num) * 1e-3 / parse_quantity(f"1 {unit}", "length", name="px_per_mm")
        except ValueError:
            raise GlassfracError(
                f"px_per_mm: expected pixels per length such as '12 px/mm', got {text!r}"
            ) from None
    if not (per_mm > 0 and math.isfinite(per_mm)):
        raise GlassfracError(f"px_per_mm must be > 0, got {text!r}")
    return 1e-3 / per_mm


def _pixel(raw: dict, column: str) -> float | None:
    value = raw.get(column)
    if _blank(value):
        return None
    try:
        return float(str(value).replace("px", ""))
    except ValueError:
        raise GlassfracError(f"{column} must be a pixel coordinate such as '512', got {value!r}") from None


def _material(raw: dict) -> tuple[Material, str]:
    name = raw.get("material")
    props = {c: raw[c] for c in _PROPERTY_COLUMNS if not _blank(raw.get(c))}
    if _blank(name) and not props:
        raise GlassfracError("no material given; add a 'material' preset name (see "
                             "`glassfrac materials`) or property columns")
    with warnings.catch_warnings():
        # A preset's caution (polycarbonate) is about predictions, not about fitting to it.
        warnings.simplefilter("ignore", GlassfracWarning)
        if props:
            mapping: dict[str, Any] = dict(props)
            if not _blank(name):
                mapping["base"] = str(name).strip()
            mapping.setdefault("name", str(name).strip() if not _blank(name) else "custom")
            return material_from_mapping(mapping, origin="material"), str(mapping["name"])
        return get_material(str(name).strip()), str(name).strip()


def _parse_row(raw: dict, number: int, base: Path) -> ManifestRow:
    unknown = sorted(k for k in raw if k is not None and k not in COLUMNS and not _blank(k))
    if unknown:
        raise GlassfracError(
            f"unknown column(s) {', '.join(unknown)}; expected some of {', '.join(COLUMNS)}"
        )
    if None in raw:  # csv.DictReader puts extra cells under None
        raise GlassfracError("more cells than header columns; check the commas in this row")
    photo = None
    if not _blank(raw.get("photo")):
        photo = (base / str(raw["photo"]).strip()).resolve()
        if not photo.is_file():
            raise GlassfracError(f"photo {raw['photo']!r} not found (looked for {photo})")
    material, material_name = _material(raw)
    thickness = _quantity(raw, "thickness", "length", required=True)
    speed = _quantity(raw, "speed", "speed", required=True)
    if not thickness > 0:
        raise GlassfracError(f"thickness must be > 0, got {raw['thickness']!r}")
    if not speed > 0:
        raise GlassfracError(f"speed must be > 0, got {raw['speed']!r}")
    sigma_cell = raw.get("speed_sigma")
    sigma = 0.0
    if not _blank(sigma_cell):
        text = str(sigma_cell).strip()
        if text.endswith("%"):
            try:
                sigma = float(text[:-1]) / 100.0 * speed
            except ValueError:
                raise GlassfracError(f"speed_sigma: expected '10 %' or '1 m/s', got {text!r}") from None
        else:
            sigma = _quantity(raw, "speed_sigma", "speed")
        if not (sigma >= 0 and sigma < speed):
            raise GlassfracError(
                f"speed_sigma must be >= 0 and below the speed ({speed:g} m/s), got {text!r}"
            )
    mass = _quantity(raw, "impactor_mass", "mass")
    diameter = _quantity(raw, "impactor_diameter", "length")
    if (mass is None) != (diameter is None):
        raise GlassfracError("give impactor_mass and impactor_diameter together (or neither)")
    for label, v in (("impactor_mass", mass), ("impactor_diameter", diameter)):
        if v is not None and not v > 0:
            raise GlassfracError(f"{label} must be > 0, got {raw[label]!r}")
    width = _quantity(raw, "pane_width", "length") or 1.0
    height = _quantity(raw, "pane_height", "length") or width
    cx, cy = _pixel(raw, "center_x"), _pixel(raw, "center_y")
    if (cx is None) != (cy is None):
        raise GlassfracError("give center_x and center_y together (or neither)")
    radial = _count(raw, "radial_count")
    rings = _count(raw, "ring_count")
    if photo is None and radial is None:
        raise GlassfracError("neither a photo nor a radial_count; give one of them")
    label = "" if _blank(raw.get("label")) else str(raw["label"]).strip()
    return ManifestRow(
        row=number,
        photo=photo,
        material=material,
        material_name=material_name,
        thickness=thickness,
        speed=speed,
        speed_sigma=float(sigma),
        impactor_mass=mass,
        impactor_diameter=diameter,
        pane_size=(width, height),
        pixel_scale=_pixel_scale(raw),
        center=None if cx is None else (cx, cy),
        radial_count=radial,
        ring_count=rings,
        label=label or (photo.name if photo is not None else f"row {number}"),
    )


def _raw_rows(path: Path) -> list[tuple[int, dict]]:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        with path.open(newline="", encoding="utf-8") as f:
            lines = [line for line in f]
        # Row numbers are file line numbers, so they match what an editor shows.
        reader = csv.DictReader(lines)
        if reader.fieldnames is None:
            raise GlassfracError(f"{path}: the CSV manifest is empty; expected a header row "
                                 f"with columns such as {', '.join(COLUMNS[:4])}")
        out = []
        for raw in reader:
            clean = {(k.strip() if isinstance(k, str) else k): v for k, v in raw.items()}
            if all(_blank(v) for k, v in clean.items() if k is not None):
                continue
            out.append((reader.line_num, clean))
        return out
    if suffix in (".yaml", ".yml"):
        import yaml

        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except yaml.YAMLError as e:
            raise GlassfracError(f"{path}: not valid YAML ({_first_line(e)})") from None
        defaults: dict = {}
        if isinstance(doc, dict):
            defaults = doc.get("defaults") or {}
            doc = doc.get("rows")
            if not isinstance(defaults, dict):
                raise GlassfracError(f"{path}: 'defaults' must be a mapping of columns")
        if not isinstance(doc, list):
            raise GlassfracError(
                f"{path}: expected a list of rows, or a mapping with 'rows' (a list) and "
                "'defaults'; got something else"
            )
        out = []
        for i, raw in enumerate(doc, start=1):
            if not isinstance(raw, dict):
                out.append((i, {"__error__": f"expected a mapping of columns, got {raw!r}"}))
                continue
            merged = dict(defaults)
            merged.update(raw)
            out.append((i, {str(k): v for k, v in merged.items()}))
        return out
    raise GlassfracError(
        f"{path}: expected a .csv, .yaml or .yml manifest, got a '{path.suffix or 'no'}' extension"
    )


def _first_line(e: Exception) -> str:
    return str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


def read_manifest(path: str | Path, *, strict: bool = False) -> Manifest:
    """Read a manifest (CSV or YAML) into usable rows and the rows left out.

    Args:
        path: the manifest file; photo paths in it are relative to its folder.
        strict: raise :class:`GlassfracError` on the first row that cannot be used instead of
            listing it in ``Manifest.skipped``.
    """
    path = Path(path)
    if not path.is_file():
        raise GlassfracError(f"manifest {str(path)!r} not found; give the path of a .csv or .yaml file")
    base = path.resolve().parent
    rows, skipped = [], []
    for number, raw in _raw_rows(path):
        try:
            if "__error__" in raw:
                raise GlassfracError(raw["__error__"])
            rows.append(_parse_row(raw, number, base))
        except GlassfracError as e:
            if strict:
                raise GlassfracError(f"{path}: row {number}: {e} (--strict stops at the first "
                                     "unusable row; drop it to list and skip such rows)") from None
            skipped.append(SkippedRow(number, str(e)))
    return Manifest(
        path=path.resolve(),
        rows=rows,
        skipped=skipped,
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
    )
