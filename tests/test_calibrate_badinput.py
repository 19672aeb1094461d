"""Bad input to `glassfrac calibrate`, its manifests and its calibration files: a one-line
error (or the row left out with its reason), before the fit, and nothing written or lost."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from glassfrac import GlassfracError
from glassfrac.calibrate import load_calibration, read_manifest, write_report
from glassfrac.calibrate._extract import check_scheduler
from glassfrac.cli import cli

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "calibration" / "default.json"
PHOTOS = REPO / "fixtures" / "calibration" / "photos" / "manifest.csv"


def _one_line_error(res, *needles):
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("glassfrac: error:"), res.stderr
    assert "Traceback" not in res.output and res.stdout == ""
    for n in needles:
        assert n in lines[0], lines[0]
    # Refused before the fit: its progress line (on without --quiet) never came.
    assert "MAP after" not in res.stderr


@pytest.fixture
def manifest(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("material,thickness,speed,radial_count\nsoda-lime,4 mm,10 m/s,20\n"
                 "soda-lime,6 mm,20 m/s,30\n")
    (tmp_path / "afile.txt").write_text("a plain file\n")
    return m


def _calibrate(tmp_path, *args):
    return CliRunner().invoke(cli, ["calibrate", str(tmp_path / "m.csv"), "--walkers", "16",
                                    "--steps", "20", *args])


@pytest.mark.parametrize("output,report,needle", [
    ("rep/index.md", "rep", "inside the report folder"),   # the report's index.md replaced it
    ("rep/sub/c.json", "rep", "inside the report folder"),
    ("rep", "rep", "is the report folder"),
    ("c.json", "c.json/rep", "inside the calibration file's path"),
])
def test_output_and_report_must_not_overlap(manifest, tmp_path, output, report, needle):
    res = _calibrate(tmp_path, "-o", str(tmp_path / output), "--report", str(tmp_path / report))
    _one_line_error(res, needle)
    assert not (tmp_path / "rep").exists() and not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("args,flag", [(["-o", ""], "-o"), (["-o", "{d}/c.json", "--report", " "],
                                                             "--report")])
def test_empty_paths(manifest, tmp_path, args, flag):
    res = _calibrate(tmp_path, *(a.format(d=tmp_path) for a in args))
    _one_line_error(res, flag, "expected a path, got an empty string")
    assert not (tmp_path / "c.json").exists()


def test_output_is_never_the_manifest(manifest, tmp_path):
    before = manifest.read_bytes()
    res = _calibrate(tmp_path, "-o", str(tmp_path / "sub" / ".." / "m.csv"))
    _one_line_error(res, "is the manifest")
    assert manifest.read_bytes() == before


@pytest.mark.parametrize("args,flag", [
    (["-o", "{d}/afile.txt/o1.json"], "-o"),                        # FileExistsError after the fit
    (["-o", "{d}/o4.json", "--report", "{d}/afile.txt/rep"], "--report"),  # NotADirectoryError
    (["-o", "{d}/afile.txt/deeper/o1.json"], "-o"),
])
def test_unwritable_paths_are_refused_before_the_fit(manifest, tmp_path, args, flag):
    res = _calibrate(tmp_path, *(a.format(d=tmp_path) for a in args))
    _one_line_error(res, flag, "afile.txt is a file, not a folder")
    assert not (tmp_path / "o4.json").exists()
    assert (tmp_path / "afile.txt").read_text() == "a plain file\n"


def test_scheduler_address_is_checked_first(tmp_path):
    res = CliRunner().invoke(cli, ["calibrate", str(PHOTOS), "-o", str(tmp_path / "c.json"),
                                   "--scheduler", "garbage", "--no-cache"])
    _one_line_error(res, "--scheduler", "tcp://HOST:PORT", "'garbage'")
    assert not (tmp_path / "c.json").exists()
    for bad in ("garbage", "tcp://host", "tcp://host:", "tcp://:8786", "host:99999", "://h:1"):
        with pytest.raises(GlassfracError, match="tcp://HOST:PORT"):
            check_scheduler(bad)
    for good in ("tcp://10.0.0.5:8786", "localhost:8786", "tls://h.example:8786",
                 "tcp://[::1]:8786", "inproc://192.0.2.2/5567/1"):
        assert check_scheduler(good) == good


# ---- manifests ---------------------------------------------------------------------------

def test_non_utf8_manifests(tmp_path):
    junk = bytes(range(128, 256)) * 2
    for name in ("m.csv", "m.yaml"):
        (tmp_path / name).write_bytes(b"material,thickness\n" + junk)
        with pytest.raises(GlassfracError, match="not a UTF-8 text file"):
            read_manifest(tmp_path / name)
    # A spreadsheet's byte-order mark is not part of the first column's name.
    (tmp_path / "bom.csv").write_bytes("\ufeffmaterial,thickness,speed,radial_count\n"
                                       "soda-lime,4 mm,10 m/s,3\n".encode())
    man = read_manifest(tmp_path / "bom.csv")
    assert len(man.rows) == 1 and not man.skipped


def test_counts_out_of_range_are_skipped_with_their_reason(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("material,thickness,speed,radial_count,center_x,center_y\n"
                 "soda-lime,4 mm,10 m/s,inf,,\n"
                 "soda-lime,4 mm,10 m/s,1e400,,\n"
                 "soda-lime,4 mm,10 m/s,10001,,\n"
                 "soda-lime,4 mm,10 m/s,12,inf,3\n"
                 "soda-lime,4 mm,10 m/s,12,,\n")
    man = read_manifest(m)
    assert [r.row for r in man.rows] == [6]
    reasons = {s.row: s.reason for s in man.skipped}
    for row in (2, 3, 4):
        assert "radial_count must be a whole number >= 0 (at most 10000)" in reasons[row]
    assert "center_x" in reasons[5]
    y = tmp_path / "m.yaml"
    y.write_text("defaults: {material: soda-lime, thickness: 4 mm, speed: 10 m/s}\n"
                 "rows:\n  - {radial_count: 1.0e400}\n  - {radial_count: .inf}\n"
                 "  - {radial_count: true}\n  - {radial_count: 1" + "0" * 400 + "}\n"
                 "  - {radial_count: 7}\n")
    man = read_manifest(y)
    assert [r.row for r in man.rows] == [5]
    assert all("radial_count" in s.reason for s in man.skipped) and len(man.skipped) == 4
    with pytest.raises(GlassfracError, match="row 2: radial_count"):
        read_manifest(m, strict=True)


def test_implausible_thickness_and_speed_rows(tmp_path):
    m = tmp_path / "m.csv"
    m.write_text("material,thickness,speed,radial_count\n"
                 "soda-lime,4 parsecs,10 m/s,3\n"
                 "soda-lime,4 mm,1e12 m/s,3\n"
                 "soda-lime,1 m,10 km/s,3\n")
    man = read_manifest(m)
    assert [r.row for r in man.rows] == [4]  # the bounds themselves are accepted
    reasons = {s.row: s.reason for s in man.skipped}
    assert "thicker than any glass plate" in reasons[2] and "1 m" in reasons[2]
    assert "10000 m/s" in reasons[3]


def test_material_property_cells(tmp_path):
    m = tmp_path / "m.csv"
    # Every CSV cell is text: a Poisson ratio of 0.2 arrives as "0.2".
    m.write_text("material,thickness,speed,radial_count,poisson_ratio,toughness\n"
                 "soda-lime,4 mm,10 m/s,3,0.2,\n"
                 "soda-lime,4 mm,10 m/s,3,,-0.76 MPa*m^0.5\n")
    man = read_manifest(m)
    assert [r.row for r in man.rows] == [2] and float(man.rows[0].material.poisson_ratio) == 0.2
    assert "toughness" in man.skipped[0].reason and "> 0" in man.skipped[0].reason
    y = tmp_path / "m.yaml"
    y.write_text("- {material: soda-lime, thickness: 4 mm, speed: 10 m/s, radial_count: 3, "
                 "toughness: [1, 2]}\n")
    (skipped,) = read_manifest(y).skipped
    assert "toughness" in skipped.reason and "[1, 2]" in skipped.reason


# ---- calibration files -------------------------------------------------------------------

def _edit(path, change):
    rec = json.loads(DEFAULT.read_text())
    change(rec)
    path.write_text(json.dumps(rec))
    return path


@pytest.mark.parametrize("change,needle", [
    (lambda r: r.__setitem__("parameters", list(r["parameters"].values())),
     "'parameters' must be a mapping"),
    (lambda r: r.__setitem__("samples", r["samples"]["values"]), "'samples' must be a mapping"),
    (lambda r: r["samples"].pop("names"), "samples.names must be a list"),
    (lambda r: r["samples"]["values"][3].pop(), "samples.values[3] must be a list of 8 numbers"),
    (lambda r: r["parameters"]["k"].__setitem__("median", None), "parameters.k.median"),
    (lambda r: r["parameters"]["k"].__setitem__("median", "abc"), "parameters.k.median"),
    (lambda r: r["parameters"]["beta"].__setitem__("map", -0.5), "parameters.beta.map"),
    (lambda r: r["samples"].__setitem__("values", [[None] * 8] * 4), "samples.values[0] has k"),
    (lambda r: r["samples"].__setitem__("values", []), "samples.values must be a non-empty"),
    (lambda r: r["parameters"].pop("branch_prob"), "parameters.branch_prob is missing"),
    (lambda r: r["parameters"]["k"].__setitem__("ci95", [1]), "parameters.k.ci95"),
    (lambda r: r["samples"]["values"][7].__setitem__(2, -1.0), "samples.values[7] has dispersion"),
])
def test_malformed_calibration_files(tmp_path, change, needle):
    path = _edit(tmp_path / "c.json", change)
    with pytest.raises(GlassfracError) as err:
        load_calibration(path)
    assert needle in str(err.value) and "re-run `glassfrac calibrate`" in str(err.value)


def test_malformed_calibration_through_the_commands(tmp_path):
    path = _edit(tmp_path / "c.json", lambda r: r["parameters"]["k"].__setitem__("median", None))
    res = CliRunner().invoke(cli, ["predict", "--thickness", "4 mm", "--speed", "10 m/s",
                                   "--calibration", str(path)])
    _one_line_error(res, "parameters.k.median", "null")
    path = _edit(tmp_path / "d.json", lambda r: r["parameters"].pop("branch_prob"))
    res = CliRunner().invoke(cli, ["generate", "--calibration", str(path),
                                   "-o", str(tmp_path / "p.json")])
    _one_line_error(res, "parameters.branch_prob")
    assert not (tmp_path / "p.json").exists()


def test_save_and_report_refuse_paths_they_cannot_write(tmp_path):
    cal = load_calibration(DEFAULT)
    (tmp_path / "afile.txt").write_text("x")
    with pytest.raises(GlassfracError, match="afile.txt is a file, not a folder"):
        cal.save(tmp_path / "afile.txt" / "c.json")
    with pytest.raises(GlassfracError, match="is a file, not a folder"):
        write_report(cal, tmp_path / "afile.txt" / "rep")
    out = cal.save(tmp_path / "new" / "c.json")
    assert load_calibration(out).n_samples == cal.n_samples
    before = out.read_bytes()
    with pytest.raises(GlassfracError, match="exists"):
        cal.save(out)
    assert out.read_bytes() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["c.json"]  # no temporary left


@pytest.mark.parametrize("flags, message", [
    (["--walkers", "15"], "--walkers must be even and >= 2"),
    (["--steps", "5"], "--steps must be at least 10"),
    (["--steps", "100", "--burn", "200"], "burn-in must be in [0, steps)"),
])
def test_sampler_settings_are_checked_before_the_fit(tmp_path, monkeypatch, flags, message):
    import glassfrac.calibrate._pipeline as pipeline

    def no_fit(*a, **k):
        raise AssertionError("the MAP fit ran before the sampler settings were checked")

    monkeypatch.setattr(pipeline, "fit_map", no_fit)
    m = tmp_path / "m.csv"
    m.write_text("radial_count,material,thickness,speed\n10,soda-lime,4 mm,10 m/s\n")
    res = CliRunner().invoke(cli, ["calibrate", str(m), "-o", str(tmp_path / "o.json"), *flags])
    _one_line_error(res, message)
    assert not (tmp_path / "o.json").exists()
