"""Contacts from keyframed animation, the engine's restitution, and `glassfrac scene contacts`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from glassfrac.cli import cli
from glassfrac.physics import v_star
from glassfrac.scene import find_contacts, load_scene, parse_scene
from glassfrac.scene._simulate import body_for_object, run_scene

EXAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "scenes" / "window_ball.yaml"


@pytest.fixture(scope="module")
def example():
    return load_scene(EXAMPLE)


def test_example_contact(example):
    contacts = find_contacts(example)
    assert len(contacts) == 1
    c = contacts[0]
    assert (c.id, c.target, c.other) == (1, "window", "ball")
    # Ballistic flight from the last key (frame 6, 12 m/s along y) to the glass face at
    # y = -2 mm: the ball's surface touches when its centre is a radius short of it.
    t_key = 5 / 24
    t_hit = t_key + (3.5 - 0.002 - 0.037) / 12.0
    assert c.time == pytest.approx(t_hit, abs=1.5 / (24 * 20))
    assert c.frame == 1 + int(np.ceil(t_hit * 24))
    np.testing.assert_allclose(c.normal, [0, -1, 0], atol=1e-9)
    assert c.point[1] == pytest.approx(-0.002, abs=1e-9)
    vz_key = 0.12 / t_key
    z_hit = 1.72 + vz_key * (t_hit - t_key) - 0.5 * 9.81 * (t_hit - t_key) ** 2
    # semi-implicit Euler over ~140 steps of 2 ms falls about 1 cm more than the parabola
    assert c.point[2] == pytest.approx(z_hit, abs=1.5e-2)
    assert c.point[0] == pytest.approx(0.15, abs=1e-6)
    # backward difference over the preceding frame, as the original tool: under gravity the
    # vertical part is the mean over that frame, not the instantaneous value
    t0 = t_hit - 1 / 24
    vz_mean = vz_key - 9.81 * 0.5 * ((t0 - t_key) + (t_hit - t_key))
    np.testing.assert_allclose(c.velocity, [0, 12.0, vz_mean], atol=0.05)
    assert c.normal_speed == pytest.approx(12.0, abs=1e-6)
    assert c.thickness == pytest.approx(0.004)
    window = example.object("window")
    assert c.v_star == pytest.approx(float(v_star(window.material, 0.004, c.normal_speed)),
                                     rel=1e-6)
    assert c.n_radial_mean == pytest.approx(1.7 * c.v_star**0.5, rel=1e-6)
    assert c.kinetic_energy == pytest.approx(0.5 * 0.145 * c.speed**2, rel=1e-9)


def _bounce(restitution: float) -> float:
    text = f"""
fps: 60
frames: [1, 90]
world: {{substeps: 20}}
objects:
  ball:
    primitive: sphere
    radius: 5 cm
    role: kinematic
    mass: 1 kg
    restitution: {restitution}
    keys: {{1: {{position: [0, 0, 1.05]}}}}
"""
    s = parse_scene(text)
    run = run_scene(s, [body_for_object(o) for o in s.objects])
    z = run.tracks["ball"].positions[:, 2] - 0.05
    assert z.min() > -0.01  # never sinks through the ground
    first = int(np.argmax(z < 0.01))
    return float(z[first:].max())


def test_restitution_of_the_engine():
    # A ball dropped from 1 m rebounds higher the bouncier it is (mixed with the ground's 0.2
    # by MuJoCo), never above where it started, and hardly at all when dead.
    dead, mid, lively = _bounce(0.0), _bounce(0.4), _bounce(0.9)
    assert dead < 0.06 < mid < lively < 1.0
    assert lively > 0.2


def test_no_contacts_exit_zero(tmp_path):
    text = EXAMPLE.read_text().replace("1: {position: [0.15 m, -6.0 m, 1.60 m]}",
                                       "1: {position: [3.15 m, -6.0 m, 1.60 m]}")
    text = text.replace("6: {position: [0.15 m, -3.5 m, 1.72 m]}",
                        "6: {position: [3.15 m, -3.5 m, 1.72 m]}")
    p = tmp_path / "miss.yaml"
    p.write_text(text.replace("overrides:\n  1:\n    n_radial: 14\n    n_rings: 4\n"
                              "    force_falloff: 2 cm\n", ""))
    r = CliRunner().invoke(cli, ["scene", "contacts", str(p), "-o", str(tmp_path / "c.json")])
    assert r.exit_code == 0, r.output
    assert "no contacts" in r.output
    assert json.loads((tmp_path / "c.json").read_text()) == []


def test_cli_contacts_stdout_and_errors(tmp_path):
    r = CliRunner().invoke(cli, ["scene", "contacts", str(EXAMPLE)])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    assert data[0]["target"] == "window" and data[0]["frame"] == 13
    bad = tmp_path / "bad.yaml"
    bad.write_text(EXAMPLE.read_text().replace("role: kinematic", "role: flying"))
    r = CliRunner().invoke(cli, ["scene", "contacts", str(bad)])
    assert r.exit_code == 2
    assert "error:" in r.output and "'ball'" in r.output and "flying" in r.output
    assert "Traceback" not in r.output
