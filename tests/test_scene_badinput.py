"""Bad input to the scene workflow: one-line errors naming the line, refused before the
simulation, and no input or earlier output overwritten or left half-written."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from glassfrac import GlassfracError
from glassfrac.cli import cli
from glassfrac.scene import bake, load_scene, parse_scene, shatter

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "fixtures" / "scenes" / "window_ball.yaml"
CALIBRATION = REPO / "calibration" / "default.json"

# Nothing touches the pane in three frames: contacts and shatter take well under a second.
TINY = """\
fps: 24
frames: [1, 3]
world: {substeps: 2}
objects:
  pane:
    primitive: pane
    size: [0.2 m, 0.2 m, 4 mm]
    position: [0, 0, 1]
    rotation: [90, 0, 0]
    role: static
    fracturable: true
    friction: 0.4
    restitution: 0.1
  ball:
    primitive: sphere
    radius: 1 cm
    role: kinematic
    mass: 10 g
    keys:
      1: {position: [2, -1, 1]}
      3: {position: [2, -0.9, 1]}
"""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert "Traceback" not in r.output
    return r


@pytest.fixture
def tiny(tmp_path):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    return p


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail any test whose command gets as far as the simulation."""
    import glassfrac.scene

    def boom(*a, **k):
        raise AssertionError("the simulation ran before the bad input was refused")

    monkeypatch.setattr(glassfrac.scene, "find_contacts", boom)
    monkeypatch.setattr(glassfrac.scene, "shatter", boom)


def _error(text: str) -> str:
    with pytest.raises(GlassfracError) as e:
        parse_scene(text, origin="s.yaml")
    return str(e.value)


# --- scene contacts -o ---------------------------------------------------------------------


def test_contacts_never_overwrites_an_input(tmp_path, tiny, no_simulation):
    cal = tmp_path / "c.json"
    shutil.copy(CALIBRATION, cal)
    before = _sha(cal)
    for force in ([], ["--force"]):
        r = _run("scene", "contacts", tiny, "--calibration", cal, "-o", cal, *force)
        assert r.exit_code == 2 and "inputs" in r.output and "c.json" in r.output
        assert _sha(cal) == before
        r = _run("scene", "contacts", tiny, "-o", tiny, *force)
        assert r.exit_code == 2 and "inputs" in r.output
        assert tiny.read_text() == TINY


def test_contacts_existing_output_needs_force(tmp_path, tiny):
    out = tmp_path / "e.json"
    out.write_text("mine")
    r = _run("scene", "contacts", tiny, "-o", out)
    assert r.exit_code == 2 and "--force" in r.output
    assert out.read_text() == "mine"
    r = _run("scene", "contacts", tiny, "-o", out, "--force")
    assert r.exit_code == 0, r.output
    assert out.read_text() == "[]\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.json", "tiny.yaml"]  # no temp


def test_contacts_bad_output_or_calibration_refused_up_front(tmp_path, tiny, no_simulation):
    (tmp_path / "afile.txt").write_text("x")
    bad_cal = tmp_path / "bad.json"
    bad_cal.write_text("{}")
    for args, expect in [
        (["-o", tmp_path / "nosuchdir" / "c.json"], "does not exist"),
        (["-o", tmp_path / "afile.txt" / "c.json"], "not a folder"),
        (["-o", ""], "expected a file name"),
        (["--calibration", bad_cal], "parameters.k.map"),
        (["--calibration", tmp_path / "none.json"], "does not exist"),
    ]:
        r = _run("scene", "contacts", tiny, *args)
        assert r.exit_code == 2, r.output
        assert "error:" in r.output and expect in r.output


# --- scene shatter -o ----------------------------------------------------------------------


def test_shatter_never_overwrites_a_calibration_in_the_output(tmp_path, tiny, no_simulation):
    out = tmp_path / "so"
    out.mkdir()
    cal = out / "shatter.json"
    shutil.copy(CALIBRATION, cal)
    r = _run("scene", "shatter", tiny, "-o", out, "--calibration", cal)
    assert r.exit_code == 2 and "inputs" in r.output and "shatter.json" in r.output
    assert _sha(cal) == _sha(CALIBRATION)


def test_shatter_bad_output_refused_up_front(tmp_path, tiny, no_simulation):
    (tmp_path / "afile.txt").write_text("x")
    (tmp_path / "mix" / "scene.glb").mkdir(parents=True)
    bad_cal = tmp_path / "bad.json"
    bad_cal.write_text('{"parameters": {"k": {"map": 1.7}, "beta": {"map": 0.5}}}')
    for args, expect in [
        (["-o", tmp_path / "afile.txt" / "sub"], "is a file"),
        (["-o", ""], "expected a folder name"),
        (["-o", tmp_path / "mix"], "scene.glb is a folder"),
        # read as contacts do, but not a calibration file as the fracture reads it
        (["-o", tmp_path / "out", "--calibration", bad_cal], "calibration"),
    ]:
        r = _run("scene", "shatter", tiny, *args)
        assert r.exit_code == 2, r.output
        assert "error:" in r.output and expect in r.output
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def tiny_result():
    return shatter(parse_scene(TINY))


def test_bake_failure_keeps_the_earlier_set(tmp_path, tiny_result, monkeypatch):
    import glassfrac.scene._bake as bake_module

    out = tmp_path / "out"
    bake(tiny_result, out)
    names = ["preview.png", "scene.glb", "scene.usda", "shatter.json"]
    assert sorted(p.name for p in out.iterdir()) == names
    before = {n: _sha(out / n) for n in names}
    (out / "shatter.json").write_text("older run")
    before["shatter.json"] = _sha(out / "shatter.json")

    def disk_full(result, path, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bake_module, "write_preview", disk_full)
    with pytest.raises(GlassfracError, match="nothing there was replaced"):
        bake(tiny_result, out)
    assert {n: _sha(out / n) for n in names} == before  # not a mix of two runs
    assert sorted(p.name for p in out.iterdir()) == names  # no temporary folder left
    monkeypatch.undo()

    # A folder in the way is found before anything is written.
    (out / "scene.glb").unlink()
    (out / "scene.glb").mkdir()
    with pytest.raises(GlassfracError, match="scene.glb is a folder"):
        bake(tiny_result, out)
    assert _sha(out / "scene.usda") == before["scene.usda"]
    assert _sha(out / "shatter.json") == before["shatter.json"]


# --- scene file values -----------------------------------------------------------------------


@pytest.mark.parametrize("old,new,line", [
    ("fps: 24", "fps: .nan", 1),
    ("fps: 24", "fps: .inf", 1),
    ("world: {substeps: 2}", "world: {substeps: .inf}", 3),
    ("world: {substeps: 2}", "world: {iterations: .nan}", 3),
    ("friction: 0.4", "friction: .nan", 12),
    ("friction: 0.4", "friction: .inf", 12),
    ("restitution: 0.1", "restitution: .nan", 13),
    ("restitution: 0.1", "restitution: .inf", 13),
])
def test_non_finite_numbers_refused_with_line(old, new, line):
    msg = _error(TINY.replace(old, new))
    assert "finite" in msg and f"s.yaml:{line}:" in msg


@pytest.mark.parametrize("old,new,line,message", [
    ("fps: 24", "fps: 100000000", 1, "expected a value in [1e-09, 10000000.0]"),
    ("world: {substeps: 2}", "world: {substeps: 10000000}", 3, "2e+07 physics steps"),
    ("frames: [1, 3]", "frames: [1, 100000000]", 3, "2e+08 physics steps"),
])
def test_absurd_frame_rates_and_step_counts_refused_with_line(old, new, line, message):
    msg = _error(TINY.replace(old, new))
    assert message in msg and f"s.yaml:{line}:" in msg, msg


def test_non_finite_override_refused_with_line():
    msg = _error(TINY + "overrides:\n  1: {n_radial: .inf}\n")
    assert "finite" in msg and "n_radial" in msg and "s.yaml:23:" in msg
    msg = _error(TINY + "overrides:\n  1:\n    curviness: .nan\n")
    assert "finite" in msg and "s.yaml:24:" in msg


def test_impact_override_refused():
    # the pattern is centred at the contact: an impact override was a TypeError in fracture()
    msg = _error(TINY + "overrides:\n  1:\n    impact: [5 m, 5 m]\n")
    assert "impact" in msg and "s.yaml:24:" in msg and "contact" in msg


def test_scene_file_not_utf8(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_bytes(b"fps: 24\n\xff\xfe\x80 binary\n")
    with pytest.raises(GlassfracError, match="UTF-8"):
        load_scene(p)
    r = _run("scene", "contacts", p)
    assert r.exit_code == 2 and "UTF-8" in r.output


def test_yaml_the_loader_cannot_build():
    msg = _error(TINY.replace("fps: 24", "fps: !!python/name:os.system"))
    assert "s.yaml:1:" in msg and "YAML" in msg
    msg = _error(TINY.replace("fps: 24", "? [a, b]\n: 1"))
    assert "key" in msg and "s.yaml:1:" in msg
    msg = _error(TINY.replace("fps: 24", "description: &a [*a]"))
    assert "alias" in msg and "s.yaml:1:" in msg


def test_contacts_take_a_loaded_calibration():
    from glassfrac.calibrate import load_calibration
    from glassfrac.scene._contacts import law_from_calibration

    assert law_from_calibration(load_calibration(CALIBRATION)) == \
        law_from_calibration(CALIBRATION)
