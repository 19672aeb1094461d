"""`glassfrac calibrate` and `--calibration` in predict / infer-speed, command by command."""

from __future__ import annotations

import json

import jax.random as jr
import pytest
from click.testing import CliRunner

from glassfrac.calibrate import simulate_counts, write_manifest
from glassfrac.cli import cli


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    rows = simulate_counts(600, key=jr.key(3), speeds=(0.2, 40.0), thicknesses=(1e-3, 10e-3))
    rows.append({"material": "soda-lime", "thickness": "4 mm", "speed": "", "radial_count": "3"})
    manifest = write_manifest(rows, d / "m.csv")
    out = d / "cal.json"
    res = CliRunner().invoke(cli, ["calibrate", str(manifest), "-o", str(out), "--steps", "200",
                                   "--seed", "1", "--report", str(d / "report"), "--quiet"])
    return d, manifest, out, res


def test_calibrate_writes_file_report_and_summary(calibrated):
    d, _, out, res = calibrated
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["n_observations"] == 600
    assert summary["skipped"] == [{"row": 602, "reason": summary["skipped"][0]["reason"]}]
    assert "speed" in summary["skipped"][0]["reason"]
    assert "shorter than 50" in res.stderr  # 200 steps is too short, and it says so
    assert out.is_file() and summary["parameters"]["k"]["ci95"][0] < summary["parameters"]["k"]["map"]
    index = (d / "report" / "index.md").read_text()
    for name in ("corner.png", "counts_vs_vstar.png", "residuals.csv"):
        assert (d / "report" / name).is_file() and name in index


def test_calibrate_refuses_to_overwrite_and_strict(calibrated):
    d, manifest, out, _ = calibrated
    before = out.read_bytes()
    res = CliRunner().invoke(cli, ["calibrate", str(manifest), "-o", str(out)])
    assert res.exit_code == 2 and "exists" in res.stderr and out.read_bytes() == before
    res = CliRunner().invoke(cli, ["calibrate", str(manifest), "-o", str(d / "x.json"), "--strict"])
    assert res.exit_code == 2 and "row 602" in res.stderr and "Traceback" not in res.output
    assert not (d / "x.json").exists()
    res = CliRunner().invoke(cli, ["calibrate", str(d / "none.csv"), "-o", str(d / "y.json")])
    assert res.exit_code == 2 and "not found" in res.stderr


def test_predict_and_infer_speed_with_calibration(calibrated):
    _, _, out, _ = calibrated
    r = CliRunner().invoke(cli, ["predict", "--thickness", "4 mm", "--speed", "10 m/s",
                                 "--calibration", str(out), "--json"])
    assert r.exit_code == 0, r.output
    p = json.loads(r.stdout)
    cal = json.loads(out.read_text())
    assert p["law"]["k"] == pytest.approx(cal["parameters"]["k"]["median"])
    lo, hi = p["posterior"]["n_radial_mean_interval"]
    assert lo < p["n_radial_mean"] < hi
    r = CliRunner().invoke(cli, ["infer-speed", "--radials", "20", "--thickness", "4 mm",
                                 "--calibration", str(out), "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    lo, hi = s["posterior"]["speed_interval_m_s"]
    assert lo < s["speed_m_s"] < hi
    r = CliRunner().invoke(cli, ["infer-speed", "--radials", "20", "--thickness", "4 mm",
                                 "--calibration", "nope.json"])
    assert r.exit_code == 2 and "not found" in r.stderr


def test_generate_with_calibration_draws_per_seed(calibrated, tmp_path):
    """Each seed draws its law (and so its radial count) from the posterior; a seed repeats."""
    _, _, cal, _ = calibrated

    def run(seed, name):
        out = tmp_path / name
        # No branches or rings: the radial count is what the calibration sets here, and the
        # pattern stays small.
        r = CliRunner().invoke(cli, ["generate", "--calibration", str(cal), "--seed", str(seed),
                                     "--speed", "10 m/s", "--branch-prob", "0", "--rings", "0",
                                     "-o", str(out)])
        assert r.exit_code == 0, r.output
        return out

    # Seeds 7 and 8 draw 17 and 26 radials here: one generator capacity, one compilation.
    a, a2, b = run(7, "a.json"), run(7, "a2.json"), run(8, "b.json")
    assert a.read_bytes() == a2.read_bytes()
    radials = [sum(c["kind"] == "radial" for c in json.loads(p.read_text())["cracks"]) for p in (a, b)]
    assert radials[0] != radials[1], radials
    r = CliRunner().invoke(cli, ["generate", "--calibration", str(tmp_path / "none.json"),
                                 "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 2 and "not found" in r.stderr and not (tmp_path / "c.json").exists()
