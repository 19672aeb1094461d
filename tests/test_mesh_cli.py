"""`glassfrac fracture` command by command: outputs, summary, and exit status 2 on bad input
with nothing overwritten."""

from __future__ import annotations

import json

import pytest
import trimesh
from click.testing import CliRunner

from glassfrac.cli import cli
from glassfrac.mesh import windshield

FLAGS = ["--radials", "8", "--rings", "3", "--step", "5cm", "--ring-step", "4cm",
         "--ring-radius", "5cm", "--ring-growth", "1.6", "--ring-completeness", "1",
         "--branch-prob", "0", "--force-falloff", "10cm"]
PANE = ["--pane", "0.6m,0.5m,6mm", "--impact", "0.05,-0.02,3mm", "--velocity", "0,0,-8"]


def run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_fracture_pane_to_glb_with_preview(tmp_path):
    out, png = tmp_path / "pane.glb", tmp_path / "pane.png"
    r = run(["fracture", *PANE, *FLAGS, "-o", str(out), "--preview", str(png), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["fragments"] > 10 and summary["volume_error"] < 1e-4
    scene = trimesh.load(out, force="scene")
    assert len(scene.geometry) == summary["fragments"]
    assert png.stat().st_size > 10_000


def test_fracture_mesh_file_to_usda(tmp_path):
    src = tmp_path / "shield.stl"
    windshield(0.6, 0.4, 0.005, sag=0.06, cross_sag=0.02, resolution=(20, 10)).export(src)
    out = tmp_path / "shield.usda"
    r = run(["fracture", str(src), "--impact", "0,0,0", "--velocity", "0,0,-8 m/s", *FLAGS,
             "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "general" in r.stdout and "fragments" in r.stdout
    from pxr import Usd

    stage = Usd.Stage.Open(str(out))
    assert len([p for p in stage.GetPrimAtPath("/Fragments").GetChildren()
                if p.GetName().startswith("fragment_")]) > 5


@pytest.mark.parametrize("args, message", [
    (["--impact", "0,0,0.3", "--velocity", "0,0,-8"], "off the mesh surface"),
    (["--impact", "0,0,3mm", "--velocity", "8,0,0"], "tangent"),
    (["--impact", "0,0,3mm", "--velocity", "0,0,8"], "points out of the glass"),
    (["--impact", "0,0,3mm", "--velocity", "0,0,-8", "--seed", "4294967296"], "0<=x<=4294967295"),
    (["--impact", "0,0,3mm", "--velocity", "0,0,-8", "-o", "x.fbx"], "expected a file ending"),
    (["--impact", "0,0", "--velocity", "0,0,-8"], "expected 3 comma-separated"),
    (["--impact", "0,0", "--velocity", "0,0,-8"], "got '0,0'"),  # as given, no units added
])
def test_bad_input_exits_2(args, message, tmp_path):
    full = ["fracture", "--pane", "0.6m,0.5m,6mm", *FLAGS, *args]
    if "-o" not in args:
        full += ["-o", str(tmp_path / "out.glb")]
    r = CliRunner().invoke(cli, full)
    assert r.exit_code == 2, r.output
    assert message in r.stderr
    assert "Traceback" not in r.output
    assert not (tmp_path / "out.glb").exists()


def test_open_mesh_and_existing_output(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    keep = sphere.triangles_center[:, 2] < 0.5
    src = tmp_path / "open.stl"
    trimesh.Trimesh(sphere.vertices, sphere.faces[keep]).export(src)
    r = CliRunner().invoke(cli, ["fracture", str(src), "--impact", "0,0,-1", "--velocity",
                                 "0,0,5", "-o", str(tmp_path / "o.glb")])
    assert r.exit_code == 2 and "not watertight" in r.stderr
    existing = tmp_path / "keep.usd"
    existing.write_text("mine")
    r = CliRunner().invoke(cli, ["fracture", *PANE, "-o", str(existing)])
    assert r.exit_code == 2 and "--force" in r.stderr
    assert existing.read_text() == "mine"
    r = CliRunner().invoke(cli, ["fracture", "--impact", "0,0,0", "--velocity", "0,0,-1",
                                 "-o", str(tmp_path / "a.glb")])
    assert r.exit_code == 2 and "MESH" in r.stderr


def test_a_mesh_around_no_volume_is_refused(tmp_path):
    # A closed sheet (both sides of one triangle) is watertight but has no thickness.
    src = tmp_path / "sheet.obj"
    src.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nf 1 2 3\nf 1 3 2\n")
    r = CliRunner().invoke(cli, ["fracture", str(src), "--impact", "0.2,-0.2,0", "--velocity",
                                 "0,0,-3", "-o", str(tmp_path / "o.glb")])
    assert r.exit_code == 2 and "encloses no volume" in r.stderr, r.output
    assert not (tmp_path / "o.glb").exists()


def test_pane_takes_bare_numbers_in_metres(tmp_path):
    out = tmp_path / "o.glb"
    r = CliRunner().invoke(cli, ["fracture", "--pane", "0.6,0.5,6mm", *FLAGS, "--impact",
                                 "0,0,3mm", "--velocity", "0,0,-8", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 0


def test_bad_mesh_files_and_outputs_that_are_inputs(tmp_path):
    box = trimesh.creation.box(extents=(0.3, 0.2, 0.006))
    src = tmp_path / "in.obj"
    box.export(src)
    before = src.read_bytes()
    hit = ["--impact", "0,0,3mm", "--velocity", "0,0,-10", *FLAGS]
    r = CliRunner().invoke(cli, ["fracture", str(src), *hit, "-o", str(src), "--force"])
    assert r.exit_code == 2 and "is an input of this command" in r.stderr
    assert src.read_bytes() == before
    (tmp_path / "afile.txt").write_text("x")
    r = CliRunner().invoke(cli, ["fracture", str(src), *hit, "-o", str(tmp_path / "a.glb"),
                                 "--preview", str(tmp_path / "afile.txt" / "p.png")])
    assert r.exit_code == 2 and "is a file, not a folder" in r.stderr
    assert not (tmp_path / "a.glb").exists()  # refused before anything was written
    lines = src.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("v "))
    lines[i] = "v nan " + " ".join(lines[i].split()[2:])
    (tmp_path / "nan.obj").write_text("\n".join(lines) + "\n")
    r = CliRunner().invoke(cli, ["fracture", str(tmp_path / "nan.obj"), *hit,
                                 "-o", str(tmp_path / "n.glb")])
    assert r.exit_code == 2 and "1 vertices with NaN or infinite coordinates" in r.stderr
    box.export(tmp_path / "whole.stl")
    data = (tmp_path / "whole.stl").read_bytes()
    (tmp_path / "cut.stl").write_bytes(data[: len(data) // 2])
    r = CliRunner().invoke(cli, ["fracture", str(tmp_path / "cut.stl"), *hit,
                                 "-o", str(tmp_path / "c.glb")])
    assert r.exit_code == 2 and "not a valid STL file" in r.stderr, r.stderr
    assert "Traceback" not in r.output


def test_a_hit_on_the_rim_breaks_the_pane_in_its_plane(tmp_path):
    # Laid in the plane of the 6 mm edge face hit, the pattern cut nothing across the pane (one
    # piece); from the edge point in the pane's plane, the cracks fan into the pane.
    r = CliRunner().invoke(cli, ["fracture", "--pane", "0.6m,0.5m,6mm", *FLAGS, "--impact",
                                 "0.3,0,0", "--velocity", "-10,0,0", "-o", str(tmp_path / "e.glb"),
                                 "--json"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["path"] == "flat" and s["fragments"] > 3 and "warning" not in r.stderr


def test_a_hit_that_cuts_one_piece_only_is_warned_of(tmp_path):
    r = CliRunner().invoke(cli, ["fracture", "--pane", "0.6m,0.5m,6mm", *FLAGS, "--radials", "0",
                                 "--rings", "0", "--impact", "0,0,3mm", "--velocity", "0,0,-10",
                                 "-o", str(tmp_path / "e.glb")])
    assert r.exit_code == 0, r.output
    assert "warning: the cracks cut the mesh into one piece only" in r.stderr
