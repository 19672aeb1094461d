"""Bad input to `glassfrac predict` and `infer-speed`: one line, exit status 2, no output."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from glassfrac.cli import cli

PREDICT = ["predict", "--thickness", "4 mm", "--speed", "10 m/s", "--json"]
INFER = ["infer-speed", "--radials", "10", "--thickness", "4 mm", "--json"]


def run(*args):
    res = CliRunner().invoke(cli, list(args))
    return res.exit_code, res.stdout, res.stderr


@pytest.mark.parametrize("args,message", [
    # click's FloatRange lets NaN through: predict failed converting NaN to an integer, and
    # infer-speed answered 1.05e9 m/s with an interval level of null.
    (PREDICT + ["--level", "nan"], "expected a probability strictly between 0 and 1"),
    (INFER + ["--level", "nan"], "expected a probability strictly between 0 and 1"),
    (INFER + ["--level", "NaN"], "got 'NaN'"),
    (PREDICT + ["--level", "1"], "not in the range"),
    # Past an int64, an OverflowError in JAX; well before it, no real star crack.
    (INFER[:2] + ["99999999999999999999999"] + INFER[3:], "at most 10000"),
    (INFER[:2] + ["10001"] + INFER[3:], "at most 10000"),
    # K^2 / E dropped the sign.
    (PREDICT + ["--toughness", "-0.76 MPa*m^0.5"], "--toughness"),
    (INFER + ["--toughness", "0 MPa*m^0.5"], "--toughness"),
    # An empty path quietly meant soda-lime.
    (PREDICT + ["--material-file", ""], "--material-file"),
    (INFER + ["--material-file", ""], "--material-file"),
    (["predict", "--thickness", "4 parsecs", "--speed", "10 m/s"], "thicker than any glass plate"),
    (["infer-speed", "--radials", "3", "--thickness", "2 m"], "up to 1 m"),
    # At 1e12 m/s the interval [6100288, 6100288] no longer held the mean 7473219.
    (["predict", "--thickness", "4 mm", "--speed", "1e12 m/s"], "up to 10000 m/s"),
    (["predict", "--thickness", "4 mm", "--speed", "36001 km/h"], "--speed"),
])
def test_bad_input_is_one_line_exit_2(args, message):
    code, out, err = run(*args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("glassfrac: error:"), err
    assert message in lines[0]
    assert "Traceback" not in err and out == ""


def test_the_bounds_themselves_are_accepted():
    code, out, _ = run("predict", "--thickness", "1 m", "--speed", "10 km/s", "--json")
    assert code == 0
    d = json.loads(out)
    lo, hi = d["n_radial_interval"]
    assert lo < d["n_radial_mean"] < hi
    code, out, _ = run("infer-speed", "--radials", "10000", "--thickness", "4 mm", "--json")
    assert code == 0 and json.loads(out)["n_radial"] == 10000
    code, out, _ = run(*PREDICT, "--level", "0.5")
    assert code == 0 and json.loads(out)["interval_level"] == 0.5


@pytest.mark.parametrize("content,message", [
    ({"base": "soda-lime", "toughness": -760000}, "toughness"),
    ({"base": "soda-lime", "toughness": True}, "True"),
    ({"base": "soda-lime", "toughness": [1, 2]}, "[1, 2]"),   # a TypeError traceback before
    ({"base": "soda-lime", "name": None}, "name must be a string"),
])
def test_material_file_errors(tmp_path, content, message):
    f = tmp_path / "m.json"
    f.write_text(json.dumps(content))
    code, out, err = run(*PREDICT, "--material-file", str(f))
    assert code == 2 and out == "" and "Traceback" not in err
    assert err.startswith("glassfrac: error:") and message in err


def test_material_file_poisson_ratio_as_text(tmp_path):
    f = tmp_path / "m.json"
    f.write_text(json.dumps({"base": "soda-lime", "poisson_ratio": "0.2"}))
    code, out, _ = run(*PREDICT, "--material-file", str(f))
    assert code == 0 and json.loads(out)["material"]["poisson_ratio"] == 0.2
