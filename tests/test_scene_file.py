"""Scene files: the example loads; bad inputs give errors naming the line and the object."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from glassfrac import GlassfracError
from glassfrac.scene import load_scene, parse_scene

EXAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "scenes" / "window_ball.yaml"

BASE = """\
fps: 24
frames: [1, 48]
objects:
  pane:
    primitive: pane
    size: [1 m, 1 m, 4 mm]
    position: [0, 0, 1.5]
    rotation: [90, 0, 0]
    role: dynamic
    fracturable: true
  ball:
    primitive: sphere
    radius: 3 cm
    role: kinematic
    mass: 100 g
    keys:
      1: {position: [0, -3, 1.5]}
      5: {position: [0, -2, 1.5]}
"""


def test_example_loads():
    s = load_scene(EXAMPLE)
    assert (s.fps, s.frame_start, s.frame_end, s.n_frames) == (24.0, 1, 120, 120)
    assert s.world.up == 2 and s.world.ground and s.world.gravity == pytest.approx(9.81)
    roles = {o.name: o.role for o in s.objects}
    assert roles["window"] == "dynamic" and roles["ball"] == "kinematic"
    assert roles["frame_top"] == "static"
    window = s.object("window")
    assert window.fracturable and window.mesh.is_watertight
    assert window.mass == pytest.approx(1.0 * 1.2 * 0.004 * 2500)
    assert s.object("ball").mass == pytest.approx(0.145)
    assert s.overrides[1]["force_falloff"] == pytest.approx(0.02)


def test_units_and_keys():
    s = parse_scene(BASE)
    ball = s.object("ball")
    assert [k.frame for k in ball.keys] == [1.0, 5.0]
    np.testing.assert_allclose(ball.keys[1].position, [0, -2, 1.5])
    pane = s.object("pane")
    # the pane's thickness (its z) lies along -y after the 90 degree turn about x
    np.testing.assert_allclose(pane.rotation.apply([0, 0, 1]), [0, -1, 0], atol=1e-12)


def _error(text: str, tmp_path: Path | None = None) -> str:
    with pytest.raises(GlassfracError) as e:
        if tmp_path is None:
            parse_scene(text, origin="s.yaml")
        else:
            p = tmp_path / "s.yaml"
            p.write_text(text)
            load_scene(p)
    return str(e.value)


def test_unknown_role_names_object_and_line():
    msg = _error(BASE.replace("role: dynamic", "role: dynamik"))
    assert "s.yaml:9" in msg and "'pane'" in msg and "dynamik" in msg and "static" in msg


def test_unknown_key_names_line():
    msg = _error(BASE.replace("    radius: 3 cm", "    radius: 3 cm\n    colour: red"))
    assert "s.yaml:14" in msg and "'ball'" in msg and "colour" in msg


def test_keyframe_out_of_range():
    msg = _error(BASE.replace("      5: {", "      60: {"))
    assert "s.yaml:18" in msg and "frame 60" in msg and "1-48" in msg


def test_missing_mesh(tmp_path):
    text = BASE.replace("    primitive: pane\n    size: [1 m, 1 m, 4 mm]\n", "    mesh: nope.obj\n")
    msg = _error(text, tmp_path)
    assert "s.yaml:5" in msg and "'pane'" in msg and "nope.obj" in msg and "does not exist" in msg


def test_non_watertight_fracturable_mesh(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    keep = sphere.triangles_center[:, 2] < 0.15  # a big cap cut off: a hole trimesh cannot fill
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep])
    open_mesh.export(tmp_path / "bowl.obj")
    text = BASE.replace("    primitive: pane\n    size: [1 m, 1 m, 4 mm]\n", "    mesh: bowl.obj\n")
    text = text.replace("    role: dynamic\n", "    role: dynamic\n    mass: 1 kg\n")
    msg = _error(text, tmp_path)
    assert "'pane'" in msg and "watertight" in msg and "s.yaml:5" in msg


def test_duplicate_and_bad_values():
    assert "twice" in _error(BASE + "fps: 30\n")
    assert "radius" in _error(BASE.replace("    radius: 3 cm\n", ""))
    assert "mass" in _error(BASE.replace("    mass: 100 g\n", ""))
    assert "keys" in _error(BASE.replace("    keys:\n      1: {position: [0, -3, 1.5]}\n"
                                         "      5: {position: [0, -2, 1.5]}\n", ""))
    msg = _error(BASE.replace("radius: 3 cm", "radius: 3 kg"))
    assert "length" in msg and "s.yaml:13" in msg
    msg = _error(BASE + "overrides:\n  1: {n_radials: 3}\n")
    assert "n_radials" in msg and "s.yaml:20" in msg
    assert "YAML" in _error("objects: [\n")
