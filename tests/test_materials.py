"""Materials: presets with sources, validation, custom materials, unit parsing."""

from __future__ import annotations

import json
import math

import pytest

import glassfrac as gf
from glassfrac.materials import material_from_mapping
from glassfrac.units import parse_quantity

PRESETS = ["soda-lime", "heat-strengthened", "tempered", "borosilicate", "fused-silica",
           "aluminosilicate", "pmma", "polycarbonate", "laminated"]


def test_every_preset_is_there_with_a_source_for_every_value():
    presets = {p.key: p for p in gf.list_materials()}
    assert list(presets) == PRESETS
    for p in presets.values():
        for field in ("youngs_modulus", "poisson_ratio", "density", "fracture_energy",
                      "tensile_strength", "surface_stress"):
            assert p.sources.get(field), (p.key, field)


def test_fracture_energy_follows_the_toughness_convention():
    for p in gf.list_materials():
        m = p.material
        derived = float(m.toughness) ** 2 / float(m.youngs_modulus)
        assert float(m.fracture_energy) == pytest.approx(derived, rel=1e-12)
    soda = gf.get_material("soda-lime")
    # 0.76 MPa m^0.5 squared over 70 GPa = 5.776e11 / 7e10 = 8.25 J/m^2
    assert float(soda.fracture_energy) == pytest.approx(0.76e6**2 / 70e9, rel=2e-4)


def test_names_aliases_and_case():
    assert gf.get_material("Acrylic").name == "PMMA (acrylic)"
    assert gf.get_material("soda-lime fully tempered") is gf.get_material("tempered")


def test_unknown_material_suggests_close_names():
    with pytest.raises(gf.GlassfracError, match="did you mean 'soda-lime'"):
        gf.get_material("sodalime")
    with pytest.raises(gf.GlassfracError, match="known presets"):
        gf.get_material("unobtainium")


def test_polycarbonate_warns():
    with pytest.warns(gf.GlassfracWarning, match="ductile"):
        gf.get_material("polycarbonate")


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("youngs_modulus", 0.0, "Young's modulus"),
        ("poisson_ratio", 0.5, r"in \[0, 0.5\)"),
        ("poisson_ratio", -0.1, "Poisson"),
        ("density", -2500.0, "density"),
        ("fracture_energy", 0.0, "fracture energy"),
        ("surface_stress", -1.0, "surface compression"),
    ],
)
def test_validation_names_field_value_and_range(field, value, match):
    good = dict(youngs_modulus=70e9, poisson_ratio=0.22, density=2500.0, fracture_energy=8.25)
    with pytest.raises(gf.GlassfracError, match=match) as err:
        gf.Material(**{**good, field: value})
    assert repr(value) in str(err.value)


def test_custom_material_from_mapping_and_files(tmp_path):
    m = material_from_mapping({"base": "soda-lime", "youngs_modulus": "72 GPa", "name": "mine"})
    assert float(m.youngs_modulus) == 72e9 and float(m.density) == 2500.0
    m2 = material_from_mapping({"youngs_modulus": 70e9, "poisson_ratio": 0.2, "density": "2.5 g/cm^3",
                                "toughness": "0.7 MPa*m^0.5"})
    assert float(m2.fracture_energy) == pytest.approx(0.7e6**2 / 70e9)
    (tmp_path / "g.toml").write_text('base = "borosilicate"\ndensity = "2300 kg/m^3"\n')
    assert float(gf.load_material(tmp_path / "g.toml").density) == 2300.0
    (tmp_path / "g.json").write_text(json.dumps({"base": "pmma", "poisson_ratio": 0.35}))
    assert float(gf.load_material(tmp_path / "g.json").poisson_ratio) == 0.35
    with pytest.raises(gf.GlassfracError, match="unknown key"):
        material_from_mapping({"base": "pmma", "youngs": 1.0})
    with pytest.raises(gf.GlassfracError, match="missing"):
        material_from_mapping({"youngs_modulus": 1e9})
    with pytest.raises(gf.GlassfracError, match="does not exist"):
        gf.load_material(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("= broken")
    with pytest.raises(gf.GlassfracError, match="could not be parsed"):
        gf.load_material(tmp_path / "bad.toml")


def test_to_dict_is_plain_si():
    d = gf.get_material("aluminosilicate").to_dict()
    assert d["tensile_strength_Pa"] is None  # unknown, not a made-up number
    assert d["surface_stress_Pa"] == 800e6
    json.dumps(d)


@pytest.mark.parametrize(
    "text,kind,expected",
    [("4mm", "length", 0.004), ("0.5 in", "length", 0.0127), ("36 km/h", "speed", 10.0),
     ("145 g", "mass", 0.145), ("70 GPa", "pressure", 70e9), ("30 deg", "angle", math.pi / 6),
     ("2500 kg/m^3", "density", 2500.0), ("8 J/m^2", "fracture_energy", 8.0)],
)
def test_parse_quantity(text, kind, expected):
    assert parse_quantity(text, kind) == pytest.approx(expected)


@pytest.mark.parametrize(
    "text,kind,match",
    [("4kg", "length", "which is a mass"), ("4", "length", "has no unit"),
     ("fast", "speed", "not a number with a unit"), ("30", "angle", "has no unit"),
     ("", "length", "empty"), ("inf m", "length", "finite")],
)
def test_parse_quantity_errors(text, kind, match):
    with pytest.raises(gf.GlassfracError, match=match):
        parse_quantity(text, kind, name="--x")
