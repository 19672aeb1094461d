"""Writing fragments where artists' tools read them: GLB, OBJ and USD.

* GLB (trimesh): one node per fragment, named, placed at its centroid, with mass, velocity,
  inertia and ids in the node extras; faces are ordered surface first, and the extras'
  ``crack_face_start`` says where the crack faces begin.
* OBJ: a ``g`` group per fragment, with ``usemtl glass`` / ``usemtl crack`` for the two face
  groups and a small ``.mtl`` beside it.
* USD (usd-core): ``/Fragments/<name>`` Xform at the centroid with ``UsdPhysics.RigidBodyAPI``
  (initial velocity) and ``MassAPI`` (mass, centre of mass, principal inertia), a child Mesh
  with collision, and GeomSubsets ``surface`` and ``crack`` bound to two materials.

Files are written to a temporary name beside the target and renamed, so a failed export
leaves what was there; an existing file is only replaced with ``force=True``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._errors import GlassfracError

__all__ = ["export", "EXTENSIONS"]

EXTENSIONS = (".glb", ".obj", ".usd", ".usda", ".usdc")


def export(fragments, path: str | Path, *, force: bool = False) -> Path:
    """Write ``fragments`` to ``path``; the format follows the extension (:data:`EXTENSIONS`).

    Refuses to replace an existing file unless ``force``.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in EXTENSIONS:
        raise GlassfracError(
            f"cannot write fragments to {str(path)!r}: expected one of {', '.join(EXTENSIONS)}, "
            f"got {ext or 'no extension'!r}"
        )
    targets = [path] + ([path.with_suffix(".mtl")] if ext == ".obj" else [])
    for target in targets:
        if target.exists() and not force:
            raise GlassfracError(
                f"{str(target)!r} already exists; choose another output or pass force=True "
                "(--force) to replace it"
            )
    if not path.parent.is_dir():
        raise GlassfracError(f"the folder {str(path.parent)!r} does not exist; create it first")
    writer = {".glb": _write_glb, ".obj": _write_obj}.get(ext, _write_usd)
    writer(fragments, path)
    return path


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def _commit(tmp: Path, path: Path) -> None:
    os.replace(tmp, path)


# --- GLB ------------------------------------------------------------------------------------
def _write_glb(fragments, path: Path) -> None:
    import trimesh

    scene = trimesh.Scene()
    scene.metadata.update(_scene_extras(fragments))
    for f in fragments:
        local = trimesh.Trimesh(f.mesh.vertices - f.centroid, f.mesh.faces, process=False)
        local.metadata["crack_face_start"] = f.crack_face_start
        transform = np.eye(4)
        transform[:3, 3] = f.centroid
        scene.add_geometry(
            local, node_name=f.name, geom_name=f.name, transform=transform, metadata=f.extras()
        )
    tmp = _temporary(path)
    try:
        tmp.write_bytes(scene.export(file_type="glb"))
        _commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _scene_extras(fragments) -> dict:
    return {
        "generator": "glassfrac",
        "units": "m",
        "fragments": len(fragments),
        "original_volume_m3": float(fragments.original_volume),
        "volume_error": float(fragments.volume_error),
        "merges": int(fragments.merges),
        "material": getattr(fragments.material, "name", None),
    }


# --- OBJ ------------------------------------------------------------------------------------
_MTL = """# glassfrac fragment materials
newmtl glass
Kd 0.85 0.92 0.95
d 0.3
newmtl crack
Kd 0.55 0.75 0.72
d 0.8
"""


def _write_obj(fragments, path: Path) -> None:
    mtl = path.with_suffix(".mtl")
    lines = [
        f"# glassfrac: {len(fragments)} fragments, metres, volume error "
        f"{fragments.volume_error:.3g}, {fragments.merges} merges",
        f"mtllib {mtl.name}",
    ]
    offset = 1
    for f in fragments:
        lines.append(f"g {f.name}")
        lines.append(
            f"# mass_kg {f.mass:.9g} velocity_m_s {' '.join(f'{x:.9g}' for x in f.velocity)}"
        )
        lines.extend(f"v {x:.12g} {y:.12g} {z:.12g}" for x, y, z in f.mesh.vertices)
        faces = np.asarray(f.mesh.faces) + offset
        start = f.crack_face_start
        for material, block in (("glass", faces[:start]), ("crack", faces[start:])):
            if len(block):
                lines.append(f"usemtl {material}")
                lines.extend(f"f {a} {b} {c}" for a, b, c in block)
        offset += len(f.mesh.vertices)
    tmp, tmp_mtl = _temporary(path), _temporary(mtl)
    try:
        tmp.write_text("\n".join(lines) + "\n")
        tmp_mtl.write_text(_MTL)
        _commit(tmp_mtl, mtl)
        _commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
        tmp_mtl.unlink(missing_ok=True)


# --- USD ------------------------------------------------------------------------------------
def _principal(inertia: np.ndarray):
    """Principal moments and the rotation (3, 3) whose columns are the principal axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    return moments, axes


def _write_usd(fragments, path: Path) -> None:
    try:
        from pxr import Gf, Usd, UsdGeom, UsdPhysics, UsdShade, Vt
    except ImportError:  # pragma: no cover - usd-core is a dependency
        raise GlassfracError("USD export needs usd-core: pip install usd-core") from None

    tmp = _temporary(path)
    stage = Usd.Stage.CreateNew(str(tmp))
    try:
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
        root = UsdGeom.Xform.Define(stage, "/Fragments")
        stage.SetDefaultPrim(root.GetPrim())
        for key, value in _scene_extras(fragments).items():
            if value is not None:
                root.GetPrim().SetCustomDataByKey(f"glassfrac:{key}", value)
        physics = UsdPhysics.Scene.Define(stage, "/Fragments/PhysicsScene")
        physics.CreateGravityDirectionAttr(Gf.Vec3f(0, 0, -1))
        physics.CreateGravityMagnitudeAttr(9.81)
        looks = {
            "glass": _preview_material(stage, "/Fragments/Looks/glass", (0.85, 0.92, 0.95), 0.3),
            "crack": _preview_material(stage, "/Fragments/Looks/crack", (0.55, 0.75, 0.72), 0.8),
        }
        for f in fragments:
            _usd_fragment(stage, f, looks, Gf, UsdGeom, UsdPhysics, UsdShade, Vt)
        stage.GetRootLayer().Save()
        del stage
        _commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _preview_material(stage, prim_path, color, opacity):
    from pxr import Gf, Sdf, UsdShade

    material = UsdShade.Material.Define(stage, prim_path)
    shader = UsdShade.Shader.Define(stage, f"{prim_path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*color))
    shader.CreateInput("opacity", Sdf.ValueTypeNames.Float).Set(opacity)
    shader.CreateInput("ior", Sdf.ValueTypeNames.Float).Set(1.52)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def _usd_fragment(stage, f, looks, Gf, UsdGeom, UsdPhysics, UsdShade, Vt):
    from pxr import Sdf

    xform = UsdGeom.Xform.Define(stage, f"/Fragments/{f.name}")
    prim = xform.GetPrim()
    xform.AddTranslateOp().Set(Gf.Vec3d(*(float(x) for x in f.centroid)))
    body = UsdPhysics.RigidBodyAPI.Apply(prim)
    body.CreateVelocityAttr(Gf.Vec3f(*(float(x) for x in f.velocity)))
    mass = UsdPhysics.MassAPI.Apply(prim)
    mass.CreateMassAttr(float(f.mass))
    mass.CreateCenterOfMassAttr(Gf.Vec3f(0.0, 0.0, 0.0))
    moments, axes = _principal(f.inertia)
    mass.CreateDiagonalInertiaAttr(Gf.Vec3f(*(float(m) for m in moments)))
    # Gf matrices act on row vectors: the rows of the matrix are the images of x, y, z
    m4 = Gf.Matrix4d(1.0)
    m4.SetRotateOnly(Gf.Matrix3d(*axes.T.ravel().tolist()))
    q = m4.ExtractRotationQuat()
    mass.CreatePrincipalAxesAttr(Gf.Quatf(float(q.GetReal()), Gf.Vec3f(q.GetImaginary())))
    prim.CreateAttribute("glassfrac:id", Sdf.ValueTypeNames.Int).Set(int(f.id))
    prim.CreateAttribute("glassfrac:cell", Sdf.ValueTypeNames.Int).Set(int(f.cell))
    prim.CreateAttribute("glassfrac:volume", Sdf.ValueTypeNames.Double).Set(float(f.volume))

    mesh = UsdGeom.Mesh.Define(stage, f"/Fragments/{f.name}/mesh")
    points = np.asarray(f.mesh.vertices - f.centroid, dtype=np.float64)
    faces = np.asarray(f.mesh.faces, dtype=np.int32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(faces.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*points.min(axis=0)), Gf.Vec3f(*points.max(axis=0))]))
    UsdPhysics.CollisionAPI.Apply(mesh.GetPrim())
    UsdPhysics.MeshCollisionAPI.Apply(mesh.GetPrim()).CreateApproximationAttr(
        UsdPhysics.Tokens.convexHull
    )
    start = f.crack_face_start
    for name, indices in (
        ("surface", np.arange(0, start, dtype=np.int32)),
        ("crack", np.arange(start, len(faces), dtype=np.int32)),
    ):
        subset = UsdGeom.Subset.CreateGeomSubset(
            mesh, name, UsdGeom.Tokens.face, Vt.IntArray.FromNumpy(indices),
            UsdShade.Tokens.materialBind,
        )
        UsdShade.MaterialBindingAPI.Apply(subset.GetPrim()).Bind(looks["glass" if name == "surface" else "crack"])
