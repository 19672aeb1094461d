"""The manifest of a photo set: what is known about each photo (or each hand-counted break).

A manifest is a UTF-8 CSV or YAML file with one row per photo or per observation. Quantities carry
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
thickness              plate thickness ("4 mm"), at most 1 m (``MAX_THICKNESS``)
speed                  normal impact speed ("22 m/s"), at most 10 km/s (``MAX_SPEED``)
speed_sigma            standard uncertainty of the speed ("1.5 m/s" or "10 %")
impactor_mass          impactor mass ("145 g"); default a baseball (drives ring radii)
impactor_diameter      impactor diameter ("74 mm")
pane_width/height      pane size ("1 m"); default 1 m (sets the generator's step and reach)
px_per_mm              pixel scale of the photo (a number of pixels per millimetre, or "12 px/mm")
center_x, center_y     impact centre in pixels (column, row), when known
radial_count           hand count of radial cracks (takes the place of extraction), at most
                       10000 (``MAX_COUNT``)
ring_count             hand count of concentric rings (at most 10000)
=====================  ========================================================================

In YAML the file is either a list of rows or a mapping with ``rows`` (a list) and ``defaults``
(a mapping applied to every row that lacks the column).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import math
import warnings
from pathlib import Path
from typing import Any

from .._errors import GlassfracError
from ..materials import GlassfracWarning, Material, get_material, material_from_mapping
from ..units import parse_quantity

__all__ = ["ManifestRow", "Manifest", "SkippedRow", "read_manifest", "COLUMNS", "MAX_THICKNESS",
           "MAX_SPEED", "MAX_COUNT", "check_impact"]

# Plausibility bounds of an impact on a plate, shared by manifests and `glassfrac predict` /
# `infer-speed`: a value beyond them is a unit slip ("4 m" for "4 mm", "22 km/s" for "22 m/s"),
# not a measurement, and the law's answer there is meaningless or numerically broken.
# Thickness: the thickest transparent panels built (aquarium acrylic) are under 1 m, and the
# star-crack law is a law of plates, thin beside the pane.
MAX_THICKNESS = 1.0  # m
# Speed: the law is fitted to impacts of metres to tens of m/s (Vandenberghe et al. 2013), and
# what it is meant for (hail, stones, balls, bullets) stays under about 1.5 km/s; above about
# 10 km/s an impact is hypervelocity (orbital debris), far faster than any plate wave (c is
# 1.5 to 6 km/s for the presets): it craters and vaporises the plate instead of bending it.
# At 1e12 m/s the count interval no longer even holds the mean.
MAX_SPEED = 1e4  # m/s
# Counts: within the bounds above the published law's mean is at most about 5000 radials (1 m
# of fused silica at 10 km/s); real stars have tens to hundreds. A count above this is a typo.
MAX_COUNT = 10_000


def check_impact(thickness: float | None, speed: float | None, *, thickness_name: str = "thickness",
                 speed_name: str = "speed") -> None:
    """Refuse a thickness above MAX_THICKNESS or a speed above MAX_SPEED (both SI, None: not
    checked), naming the input as the caller calls it."""
    if thickness is not None and thickness > MAX_THICKNESS:
        raise GlassfracError(
            f"{thickness_name}: {thickness:.4g} m is thicker than any glass plate (glassfrac "
            f"takes up to {MAX_THICKNESS:g} m); check the unit, e.g. '4 mm'"
        )
    if speed is not None and speed > MAX_SPEED:
        raise GlassfracError(
            f"{speed_name}: {speed:.4g} m/s is faster than the impacts the star-crack law "
            f"describes (glassfrac takes up to {MAX_SPEED:g} m/s; faster, an impact craters the "
            "plate instead of bending it); check the unit, e.g. '10 m/s'"
        )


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
    expected = f"{column} must be a whole number >= 0 (at most {MAX_COUNT})"
    if isinstance(value, bool):  # YAML's true would count as 1
        raise GlassfracError(f"{expected}, got {value!r}")
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        raise GlassfracError(f"{expected}, got {value!r}") from None
    # The bound comes first: int() of inf ('inf', '1e400') raises OverflowError.
    if not (0 <= f <= MAX_COUNT and f == int(f)):
        raise GlassfracError(f"{expected}, got {value!r}")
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
        px = float(str(value).replace("px", ""))
    except ValueError:
        raise GlassfracError(f"{column} must be a pixel coordinate such as '512', got {value!r}") from None
    if not math.isfinite(px):
        raise GlassfracError(f"{column} must be a pixel coordinate such as '512', got {value!r}")
    return px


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
    check_impact(thickness, speed)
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
        # newline="": the lines as csv wants them (a quoted cell may hold a line break).
        lines = list(io.StringIO(_read_text(path), newline=""))
        # Row numbers are file line numbers, so they match what an editor shows.
        reader = csv.DictReader(lines)
        try:
            if reader.fieldnames is None:
                raise GlassfracError(f"{path}: the CSV manifest is empty; expected a header row "
                                     f"with columns such as {', '.join(COLUMNS[:4])}")
            out = []
            for raw in reader:
                clean = {(k.strip() if isinstance(k, str) else k): v for k, v in raw.items()}
                if all(_blank(v) for k, v in clean.items() if k is not None):
                    continue
                out.append((reader.line_num, clean))
        except csv.Error as e:  # a cell over csv's size limit, say: a binary file, not a table
            raise GlassfracError(f"{path}: line {reader.line_num}: not a readable CSV row ({e}); "
                                 "expected a CSV manifest") from None
        return out
    if suffix in (".yaml", ".yml"):
        import yaml

        try:
            doc = yaml.safe_load(_read_text(path))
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


def _read_text(path: Path) -> str:
    """The manifest's text: UTF-8, with or without the byte-order mark spreadsheets write."""
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise GlassfracError(
            f"{path}: not a UTF-8 text file (byte {e.start} is {e.object[e.start:e.start + 1]!r}); "
            "save the manifest as UTF-8 CSV or YAML"
        ) from None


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
