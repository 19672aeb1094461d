"""Export round trips: every file reopened with its own library (trimesh for GLB and OBJ, pxr
for USD) gives back the fragment count, names, volumes, masses and velocities."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from _mesh_helpers import pane_fragments, shield_fragments
from glassfrac import GlassfracError
from glassfrac.mesh import export


@pytest.fixture(scope="module")
def fr():
    return pane_fragments()


def test_glb_nodes_names_extras_volumes(fr, tmp_path):
    path = fr.save(tmp_path / "pane.glb")
    scene = trimesh.load(path, force="scene")
    names = sorted(scene.graph.nodes_geometry)
    assert names == [f.name for f in fr]
    for f in fr:
        transform, geom = scene.graph[f.name]
        mesh = scene.geometry[geom].copy()
        mesh.apply_transform(transform)
        assert mesh.is_watertight
        assert abs(mesh.volume) == pytest.approx(f.volume, rel=1e-5)
        assert mesh.center_mass == pytest.approx(f.centroid, abs=1e-6)
        extras = scene.graph.transforms.edge_data[(scene.graph.base_frame, f.name)]["metadata"]
        assert extras["glassfrac_id"] == f.id
        assert extras["mass_kg"] == pytest.approx(f.mass)
        assert extras["velocity_m_s"] == pytest.approx(list(f.velocity))
        assert extras["crack_face_start"] == f.crack_face_start
    assert scene.metadata["fragments"] == len(fr)


def test_obj_groups(fr, tmp_path):
    path = fr.save(tmp_path / "pane.obj")
    assert (tmp_path / "pane.mtl").exists()
    scene = trimesh.load(path, force="scene", split_groups=True, group_material=False)
    got = {name: abs(g.volume) for name, g in scene.geometry.items()}
    assert sorted(got) == [f.name for f in fr]
    for f in fr:
        assert got[f.name] == pytest.approx(f.volume, rel=1e-6)
    text = path.read_text()
    assert text.count("usemtl crack") == len(fr)


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_usd_rigid_bodies_and_subsets(ext, tmp_path):
    from pxr import Usd, UsdGeom, UsdPhysics

    fr = shield_fragments()
    path = fr.save(tmp_path / f"shield{ext}")
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    prims = [p for p in stage.GetPrimAtPath("/Fragments").GetChildren() if p.IsA(UsdGeom.Xform)]
    assert [p.GetName() for p in prims] == [f.name for f in fr]
    cache = UsdGeom.XformCache()
    for prim, f in zip(prims, fr):
        assert prim.HasAPI(UsdPhysics.RigidBodyAPI) and prim.HasAPI(UsdPhysics.MassAPI)
        mass = UsdPhysics.MassAPI(prim)
        assert mass.GetMassAttr().Get() == pytest.approx(f.mass, rel=1e-6)
        assert np.array(UsdPhysics.RigidBodyAPI(prim).GetVelocityAttr().Get()) == pytest.approx(
            f.velocity, rel=1e-6, abs=1e-9)
        # principal inertia and axes give back the tensor
        q = mass.GetPrincipalAxesAttr().Get()
        from pxr import Gf

        r = np.array(Gf.Matrix3d(Gf.Rotation(Gf.Quatd(q))).GetTranspose())
        moments = np.array(mass.GetDiagonalInertiaAttr().Get())
        tensor = r @ np.diag(moments) @ r.T
        assert tensor == pytest.approx(f.inertia / float(f.mass) * float(f.mass), rel=1e-4,
                                       abs=1e-6 * np.abs(f.inertia).max())
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/Fragments/{f.name}/mesh"))
        world = np.array(cache.GetLocalToWorldTransform(mesh.GetPrim()))
        points = np.array(mesh.GetPointsAttr().Get(), dtype=float)
        points = points @ world[:3, :3] + world[3, :3]  # Gf: row vectors
        faces = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        tm = trimesh.Trimesh(points, faces, process=False)
        assert tm.is_watertight
        assert tm.volume == pytest.approx(f.volume, rel=1e-4)
        subsets = {s.GetPrim().GetName(): np.array(s.GetIndicesAttr().Get())
                   for s in UsdGeom.Subset.GetAllGeomSubsets(mesh)}
        assert set(subsets) == {"surface", "crack"}
        assert np.array_equal(np.sort(subsets["crack"]), np.flatnonzero(f.crack_faces))
        assert len(subsets["surface"]) + len(subsets["crack"]) == len(faces)


def test_refuses_overwrite_and_unknown_extension(fr, tmp_path):
    target = tmp_path / "keep.glb"
    target.write_bytes(b"precious")
    with pytest.raises(GlassfracError, match="already exists"):
        export(fr, target)
    assert target.read_bytes() == b"precious"
    export(fr, target, force=True)
    assert target.read_bytes() != b"precious"
    (tmp_path / "keep.mtl").write_text("mine")
    with pytest.raises(GlassfracError, match="already exists"):
        export(fr, tmp_path / "keep.obj")
    assert not (tmp_path / "keep.obj").exists()
    with pytest.raises(GlassfracError, match="expected one of"):
        export(fr, tmp_path / "pane.fbx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.glb", "keep.mtl"]
    json.dumps(fr.summary())
