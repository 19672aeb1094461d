"""Bad material mappings and files: toughness is validated like every other property."""

from __future__ import annotations

import json
import math

import pytest

import glassfrac as gf
from glassfrac.materials import material_from_mapping


@pytest.mark.parametrize("toughness,message", [
    (-760000, "must be a finite number > 0"),        # K^2 / E dropped the sign
    ("-0.76 MPa*m^0.5", "must be a finite number > 0"),
    (0, "must be a finite number > 0"),
    (math.nan, "must be a finite number > 0"),
    (True, "got True"),                              # was 1 Pa m^0.5
    ([1, 2], r"got \[1, 2\]"),                       # was a TypeError
    (None, "got None"),                              # was silently ignored
    ("0.76 GPa", "which is a pressure"),
])
def test_toughness_is_validated(toughness, message):
    with pytest.raises(gf.GlassfracError, match=message):
        material_from_mapping({"base": "soda-lime", "toughness": toughness}, origin="m.toml")


def test_from_toughness_refuses_a_negative_toughness():
    with pytest.raises(gf.GlassfracError, match="toughness"):
        gf.Material.from_toughness(youngs_modulus=70e9, toughness=-0.76e6, poisson_ratio=0.22,
                                   density=2500.0)
    m = gf.Material.from_toughness(youngs_modulus=70e9, toughness=0.76e6, poisson_ratio=0.22,
                                   density=2500.0)
    assert float(m.fracture_energy) == pytest.approx(0.76e6**2 / 70e9)


def test_name_must_be_a_string():
    for name in (None, 3, ["a"]):
        with pytest.raises(gf.GlassfracError, match="name must be a string"):
            material_from_mapping({"base": "soda-lime", "name": name})
    assert material_from_mapping({"base": "soda-lime"}).name == "soda-lime"


def test_dimensionless_property_as_text():
    # Every cell of a CSV manifest is text.
    assert float(material_from_mapping({"base": "soda-lime", "poisson_ratio": "0.2"})
                 .poisson_ratio) == 0.2
    with pytest.raises(gf.GlassfracError, match="must be a plain number such as 0.22, got 'abc'"):
        material_from_mapping({"base": "soda-lime", "poisson_ratio": "abc"})
    with pytest.raises(gf.GlassfracError, match="must be a number, got"):
        material_from_mapping({"base": "soda-lime", "poisson_ratio": [0.2]})


def test_files_with_odd_numbers(tmp_path):
    f = tmp_path / "m.json"
    f.write_text('{"base": "soda-lime", "density": 1' + "0" * 400 + "}")
    with pytest.raises(gf.GlassfracError, match="too large"):
        gf.load_material(f)
    f.write_text('{"base": "soda-lime", "density": 1' + "0" * 5000 + "}")
    with pytest.raises(gf.GlassfracError, match="could not be parsed"):
        gf.load_material(f)
    f.write_text(json.dumps({"base": "soda-lime", "toughness": -1}))
    with pytest.raises(gf.GlassfracError, match=str(f)):
        gf.load_material(f)
    g = tmp_path / "m.txt"
    g.write_text("x")
    with pytest.raises(gf.GlassfracError, match="expected a .toml or .json file"):
        gf.load_material(g)


@pytest.mark.parametrize("mapping,message", [
    ("{base: soda-lime, toughness: [1, 2]}", r"got \[1, 2\]"),  # a TypeError traceback before
    ("{base: soda-lime, toughness: -760000}", "must be a finite number > 0"),
])
def test_scene_material_mappings(mapping, message):
    from pathlib import Path

    from glassfrac.scene._file import parse_scene

    scenes = Path(__file__).resolve().parents[1] / "fixtures" / "scenes"
    text = (scenes / "window_ball.yaml").read_text()
    assert "material: soda-lime " in text
    with pytest.raises(gf.GlassfracError, match=message):
        parse_scene(text.replace("material: soda-lime ", f"material: {mapping} ", 1),
                    origin="s.yaml", base=scenes)
