"""Manifests: CSV and YAML, units in cells, unusable rows listed with row numbers, --strict."""

from __future__ import annotations

import math

import pytest

from glassfrac import GlassfracError
from glassfrac.calibrate import read_manifest


def _write(path, text):
    path.write_text(text)
    return path


def test_csv_rows_units_and_skipped_reasons(tmp_path):
    (tmp_path / "a.png").write_bytes(b"not really a png")
    m = _write(tmp_path / "m.csv", "\n".join([
        "photo,material,thickness,speed,speed_sigma,radial_count,px_per_mm,center_x,center_y",
        "a.png,soda-lime,4 mm,36 km/h,10 %,,12,100,120",
        ",borosilicate,0.125 in,5 m/s,0.5 m/s,14,,,",
        "missing.png,soda-lime,4 mm,10 m/s,,,,,",
        ",unobtainium,4 mm,10 m/s,,12,,,",
        ",soda-lime,4 mm,,,12,,,",
        ",soda-lime,22 m/s,10 m/s,,12,,,",
        ",soda-lime,4,10 m/s,,12,,,",
        ",soda-lime,4 mm,10 m/s,,,,,",
        ",soda-lime,4 mm,10 m/s,,twelve,,,",
    ]) + "\n")
    man = read_manifest(m)
    assert [r.row for r in man.rows] == [2, 3]
    a, b = man.rows
    assert a.photo == (tmp_path / "a.png").resolve()
    assert a.thickness == pytest.approx(4e-3)
    assert a.speed == pytest.approx(10.0)
    assert a.speed_sigma == pytest.approx(1.0)
    assert a.pixel_scale == pytest.approx(1e-3 / 12)
    assert a.center == (100.0, 120.0)
    assert b.thickness == pytest.approx(0.125 * 0.0254)
    assert b.radial_count == 14 and b.speed_sigma == pytest.approx(0.5)
    reasons = {s.row: s.reason for s in man.skipped}
    assert sorted(reasons) == [4, 5, 6, 7, 8, 9, 10]
    assert "not found" in reasons[4]
    assert "unobtainium" in reasons[5]
    assert "speed" in reasons[6]
    assert "speed" in reasons[7] and "length" in reasons[7]  # a speed in the thickness column
    assert "no unit" in reasons[8]
    assert "neither a photo nor a radial_count" in reasons[9]
    assert "whole number" in reasons[10]
    assert man.provenance()["n_used"] == 2 and len(man.sha256) == 64


def test_strict_fails_on_first_bad_row(tmp_path):
    m = _write(tmp_path / "m.csv", "material,thickness,speed,radial_count\n"
               "soda-lime,4 mm,10 m/s,12\nsoda-lime,4 mm,,12\n")
    assert len(read_manifest(m).skipped) == 1
    with pytest.raises(GlassfracError, match="row 3.*speed"):
        read_manifest(m, strict=True)


def test_yaml_with_defaults_and_custom_material(tmp_path):
    m = _write(tmp_path / "m.yaml", """
defaults:
  material: soda-lime
  thickness: 6 mm
rows:
  - {speed: 10 m/s, radial_count: 20}
  - {speed: 5 m/s, radial_count: 11, impactor_mass: 145 g, impactor_diameter: 74 mm}
  - {speed: 3 m/s, radial_count: 7, youngs_modulus: 63 GPa, fracture_energy: 9 J/m^2}
  - {speed: 3 m/s, radial_count: 7, colour: green}
  - just a string
""")
    man = read_manifest(m)
    assert [r.row for r in man.rows] == [1, 2, 3]
    assert man.rows[0].thickness == pytest.approx(6e-3)
    assert man.rows[1].impactor_mass == pytest.approx(0.145)
    assert float(man.rows[2].material.youngs_modulus) == pytest.approx(63e9)
    assert float(man.rows[2].material.poisson_ratio) == pytest.approx(0.22)  # from the base preset
    reasons = {s.row: s.reason for s in man.skipped}
    assert "colour" in reasons[4] and "mapping" in reasons[5]


def test_bad_files(tmp_path):
    with pytest.raises(GlassfracError, match="not found"):
        read_manifest(tmp_path / "nope.csv")
    with pytest.raises(GlassfracError, match=r"\.csv, \.yaml"):
        read_manifest(_write(tmp_path / "m.txt", "x"))
    with pytest.raises(GlassfracError, match="not valid YAML"):
        read_manifest(_write(tmp_path / "m.yaml", "rows: [a, {b"))
    with pytest.raises(GlassfracError, match="empty"):
        read_manifest(_write(tmp_path / "e.csv", ""))
    man = read_manifest(_write(tmp_path / "p.csv", "material,thickness,speed,radial_count,px_per_mm\n"
                                                   "soda-lime,4 mm,1 m/s,3,300 px/in\n"))
    assert man.rows[0].pixel_scale == pytest.approx(0.0254 / 300)
    assert math.isfinite(man.rows[0].pixel_scale)
