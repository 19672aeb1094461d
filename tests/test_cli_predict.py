"""`glassfrac predict`, `infer-speed` and `materials`, and their bad inputs."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from glassfrac.cli import cli


def run(*args):
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_predict_json_has_the_documented_keys():
    code, out, _ = run("predict", "--material", "soda-lime", "--thickness", "4mm", "--speed",
                       "10m/s", "--impactor-mass", "145g", "--impactor-diameter", "74mm", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["wave_speed_m_s"] == pytest.approx(5424.40, rel=1e-4)
    assert d["v_star"] == pytest.approx(193.249, rel=1e-4)
    assert d["n_radial_mean"] == pytest.approx(23.632, rel=1e-4)
    lo, hi = d["n_radial_interval"]
    assert lo < d["n_radial_mean"] < hi and isinstance(lo, int)
    assert d["kinetic_energy_J"] == pytest.approx(7.25)
    assert d["contact_time_s"] == pytest.approx(8.1319e-5, rel=1e-4)
    assert d["material"]["youngs_modulus_Pa"] == 70e9
    assert d["inputs"] == {"thickness_m": 0.004, "speed_m_s": 10.0, "impactor_mass_kg": 0.145,
                           "impactor_diameter_m": 0.074}


def test_predict_accepts_unit_strings_and_custom_properties():
    code, out, _ = run("predict", "--thickness", "0.5 in", "--speed", "36 km/h", "--json",
                       "--youngs", "72 GPa", "--density", "2.4 g/cm^3")
    assert code == 0
    d = json.loads(out)
    assert d["inputs"]["thickness_m"] == pytest.approx(0.0127)
    assert d["inputs"]["speed_m_s"] == pytest.approx(10.0)
    assert d["material"]["youngs_modulus_Pa"] == 72e9
    assert "kinetic_energy_J" not in d


def test_predict_table():
    code, out, _ = run("predict", "--thickness", "4mm", "--speed", "10m/s")
    assert code == 0 and "radial cracks (90%)" in out and "23.6" in out


def test_infer_speed_round_trip():
    code, out, _ = run("predict", "--thickness", "3mm", "--speed", "15m/s", "--json")
    n = round(json.loads(out)["n_radial_mean"])
    code, out, _ = run("infer-speed", "--radials", str(n), "--thickness", "3mm", "--json")
    assert code == 0
    d = json.loads(out)
    lo, hi = d["speed_interval_m_s"]
    assert lo < 15.0 < hi
    assert d["speed_m_s"] == pytest.approx(15.0, rel=0.15)


def test_materials_command():
    code, out, _ = run("materials")
    assert code == 0 and "borosilicate" in out
    code, out, _ = run("materials", "--json")
    rows = json.loads(out)
    assert len(rows) == 9 and all(r["sources"] for r in rows)


def test_material_file_flag(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('base = "soda-lime"\nfracture_energy = "10 J/m^2"\nname = "test glass"\n')
    code, out, _ = run("predict", "--material-file", str(f), "--thickness", "4mm",
                       "--speed", "10m/s", "--json")
    assert code == 0 and json.loads(out)["material"]["name"] == "test glass"


def test_polycarbonate_warns_on_stderr():
    code, out, err = run("predict", "--material", "polycarbonate", "--thickness", "4mm",
                         "--speed", "10m/s")
    assert code == 0 and "ductile" in err


@pytest.mark.parametrize(
    "args,message",
    [
        (["predict", "--material", "sodalime", "--thickness", "4mm", "--speed", "1m/s"],
         "did you mean 'soda-lime'"),
        (["predict", "--poisson", "0.5", "--thickness", "4mm", "--speed", "1m/s"], "[0, 0.5)"),
        (["predict", "--thickness", "0mm", "--speed", "1m/s"], "must be > 0"),
        (["predict", "--thickness", "-2mm", "--speed", "1m/s"], "must be > 0"),
        (["predict", "--thickness", "4", "--speed", "1m/s"], "has no unit"),
        (["predict", "--thickness", "4kg", "--speed", "1m/s"], "which is a mass"),
        (["predict", "--thickness", "4mm", "--speed", "3 kg"], "which is a mass"),
        (["predict", "--thickness", "4mm"], "Missing option '--speed'"),
        (["infer-speed", "--radials", "-3", "--thickness", "4mm"], "must be >= 0"),
        (["infer-speed", "--radials", "many", "--thickness", "4mm"], "not a valid integer"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, message):
    code, out, err = run(*args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("glassfrac: error:")
    assert message in lines[0]
    assert "Traceback" not in err and out == ""
