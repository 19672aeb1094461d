"""The example scene end to end: fracture at the contact, MuJoCo simulation, baked outputs.

One `glassfrac scene shatter` run of the example (about 60 fragments) is shared by every test
in this module; the physics checks read the same simulation through the Python API.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from glassfrac.cli import cli
from glassfrac.scene import load_scene, read_glb_json, shatter

EXAMPLE = Path(__file__).resolve().parents[1] / "fixtures" / "scenes" / "window_ball.yaml"
G = 9.81


@pytest.fixture(scope="module")
def result():
    return shatter(load_scene(EXAMPLE), seed=3)


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    out = tmp_path_factory.mktemp("shatter")
    before = hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    r = CliRunner().invoke(cli, ["scene", "shatter", str(EXAMPLE), "-o", str(out), "--seed", "3"])
    assert r.exit_code == 0, r.output
    assert hashlib.sha256(EXAMPLE.read_bytes()).hexdigest() == before  # input untouched
    return out


def _fragments(result):
    return [t for t in result.tracks.values() if t.fragment]


def _world_vertices(result, track, f):
    br = result.broken[0]
    frag = br.fragments.fragments[br.body_names.index(track.name)]
    local = np.asarray(frag.mesh.vertices) - frag.centroid
    q = track.quaternions[f]
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply(local) + track.positions[f]


def test_fracture_at_the_contact(result):
    assert len(result.contacts) == 1 and len(result.broken) == 1
    br = result.broken[0]
    assert br.name == "window" and len(br.fragments.fragments) > 20
    assert br.fragments.volume_error < 1e-4
    assert br.fragments.params[0].n_radial == 14  # the scene's override of contact 1


def test_fragments_fall_under_gravity(result):
    frags = _fragments(result)
    t_break = result.contacts[0].time
    f0 = int(np.ceil(t_break * result.scene.fps)) + 1
    z = np.array([t.positions[:, 2] for t in frags])
    assert z[:, -1].mean() < z[:, f0].mean() - 0.5  # the pane's 1.4 m centre comes down
    assert np.median(z[:, -1]) < 0.05  # most pieces end on the ground
    # a piece in free flight accelerates at g: second differences of the height over frames
    acc = (z[:, f0 + 2] - 2 * z[:, f0 + 1] + z[:, f0]) * result.scene.fps**2
    assert np.median(acc) == pytest.approx(-G, rel=0.05)


def test_nothing_passes_through_ground_or_frame(result):
    scene = result.scene
    bars = [scene.object(n) for n in ("frame_top", "frame_bottom", "frame_left", "frame_right")]
    worst_ground, worst_bar, resting = 0.0, 0.0, 0.0
    for tr in _fragments(result):
        for f in np.flatnonzero(tr.visible):
            v = _world_vertices(result, tr, f)
            worst_ground = max(worst_ground, -v[:, 2].min())
            if f == len(tr.visible) - 1:
                resting = max(resting, -v[:, 2].min())
            for bar in bars:
                half = np.asarray(bar.size) / 2
                inside = half - np.abs(v - bar.position)
                depth = inside.min(axis=1)
                worst_bar = max(worst_bar, depth.max())
    # MuJoCo's contacts are soft: a shard landing at 5 m/s dips up to about a centimetre for a
    # step or two (it would be metres had it passed through); at rest, a millimetre or so.
    assert worst_ground < 2e-2
    assert resting < 3e-3
    assert worst_bar < 2e-2
    ball = result.tracks["ball"].positions
    assert ball[:, 2].min() > 0.037 - 5e-3


def test_momentum_exchange_at_impact(result):
    scene = result.scene
    c = result.contacts[0]
    ball = result.tracks["ball"]
    f_hit = int(np.ceil(c.time * scene.fps))  # first frame with the pieces out
    v_before = (ball.positions[f_hit - 1] - ball.positions[f_hit - 2]) * scene.fps
    v_after = (ball.positions[f_hit + 1] - ball.positions[f_hit]) * scene.fps
    assert abs(v_after[1]) < abs(v_before[1]) - 1.0  # the impactor slows at the glass
    lost = 0.145 * (v_before[1] - v_after[1])
    br = result.broken[0]
    masses = np.array([f.mass for f in br.fragments.fragments])
    vel = np.array([(result.tracks[n].positions[f_hit + 1] - result.tracks[n].positions[f_hit])
                    * scene.fps for n in br.body_names])
    gained = float(masses @ vel[:, 1])
    assert gained > 0
    assert gained == pytest.approx(lost, rel=0.15)
    rec = result.momentum[0]
    assert rec["fragment_momentum_kg_m_s"][1] <= rec["impactor_momentum_kg_m_s"] + 1e-12


def test_baked_usd(baked, result):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(baked / "scene.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Z"
    assert stage.GetTimeCodesPerSecond() == 24
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 120)
    frags = stage.GetPrimAtPath("/World/window_fragments").GetChildren()
    assert len(frags) == len(result.broken[0].body_names)
    ball = UsdGeom.Xformable(stage.GetPrimAtPath("/World/ball"))
    assert len(ball.GetOrderedXformOps()[0].GetTimeSamples()) == 120
    window = UsdGeom.Imageable(stage.GetPrimAtPath("/World/window"))
    f_hit = result.contacts[0].frame
    assert window.ComputeVisibility(1) == UsdGeom.Tokens.inherited
    assert window.ComputeVisibility(f_hit + 1) == UsdGeom.Tokens.invisible
    piece = UsdGeom.Imageable(frags[0])
    assert piece.ComputeVisibility(1) == UsdGeom.Tokens.invisible
    assert piece.ComputeVisibility(120) == UsdGeom.Tokens.inherited
    z_end = UsdGeom.Xformable(frags[0]).ComputeLocalToWorldTransform(120).ExtractTranslation()[2]
    assert z_end < 1.0
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath(frags[0].GetPath().AppendChild("mesh")))
    assert len(mesh.GetFaceVertexCountsAttr().Get()) > 0


def test_baked_glb_json_png(baked, result):
    import trimesh

    scene = trimesh.load(baked / "scene.glb")
    n_bodies = len(result.tracks)
    gltf = read_glb_json(baked / "scene.glb")
    # trimesh reads each primitive (fragments: surface and crack faces) as one geometry
    assert len(scene.geometry) == sum(len(m["primitives"]) for m in gltf["meshes"])
    assert {n["name"] for n in gltf["nodes"] if "mesh" in n} == set(result.tracks)

    anim = gltf["animations"][0]
    paths = {(ch["target"]["node"], ch["target"]["path"]) for ch in anim["channels"]}
    assert sum(p == "translation" for _, p in paths) == n_bodies
    assert sum(p == "scale" for _, p in paths) >= len(result.broken[0].body_names)
    t_acc = gltf["accessors"][anim["samplers"][0]["input"]]
    assert t_acc["count"] == 120 and t_acc["max"][0] == pytest.approx(119 / 24)
    data = json.loads((baked / "shatter.json").read_text())
    assert data["seed"] == 3 and data["contacts"][0]["target"] == "window"
    assert data["broken"][0]["pattern_params"][0]["n_radial"] == 14
    assert data["broken"][0]["fragments"] == len(result.broken[0].body_names)
    import matplotlib.image

    img = matplotlib.image.imread(baked / "preview.png")
    assert img.shape[0] > 200 and img[..., :3].std() > 0.05


def test_rerun_only_replaces_outputs(baked):
    keep = baked / "notes.txt"
    keep.write_text("mine")
    r = CliRunner().invoke(cli, ["scene", "shatter", str(EXAMPLE), "-o", str(baked), "--seed", "4"])
    assert r.exit_code == 0, r.output
    assert keep.read_text() == "mine"
    assert json.loads((baked / "shatter.json").read_text())["seed"] == 4


def test_override_of_missing_contact(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(EXAMPLE.read_text().replace("overrides:\n  1:", "overrides:\n  2:"))
    r = CliRunner().invoke(cli, ["scene", "shatter", str(p), "-o", str(tmp_path / "out")])
    assert r.exit_code == 2
    assert "contact 2" in r.output and "1 contact" in r.output
