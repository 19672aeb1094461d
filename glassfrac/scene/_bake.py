"""Baking: every object's transform at every frame, written where renderers can read it.

The original tool's "Bake All" put a key on every object at every frame. Here a shattered
scene becomes, in one output folder:

* ``scene.usda``: a USD stage (Z or Y up as the scene, metres, the scene's frame rate) with one
  Xform per object and per fragment, time-sampled translate and orient ops, a Mesh under each
  (crack faces as a GeomSubset) and time-sampled visibility, so the intact glass disappears on
  the frame the fragments appear;
* ``scene.glb``: the same as glTF 2.0 binary, one node per body with translation, rotation and
  scale channels (glTF has no visibility: scale steps from 0 to 1, with STEP interpolation);
* ``shatter.json``: the contacts, the pattern parameters used for each, fracture summaries,
  the momentum exchanged, the seed and calibration;
* ``preview.png``: a contact sheet of frames rendered headless with matplotlib.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import GlassfracError
from .._paths import check_output_folder, temp_folder
from ._shatter import Shattered

__all__ = ["bake", "check_outdir", "scene_inputs", "write_usd", "write_glb", "write_report",
           "write_preview", "OUTPUTS"]

OUTPUTS = ("scene.usda", "scene.glb", "shatter.json", "preview.png")


def _meshes(result: Shattered) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """Vertices in the body frame, faces and crack-face mask of every tracked body."""
    out = {}
    for o in result.scene.objects:
        out[o.name] = (np.asarray(o.mesh.vertices, float), np.asarray(o.mesh.faces), None)
    for br in result.broken:
        for f, name in zip(br.fragments.fragments, br.body_names):
            out[name] = (np.asarray(f.mesh.vertices, float) - f.centroid,
                         np.asarray(f.mesh.faces), np.asarray(f.crack_faces, bool))
    return out


def _ident(name: str) -> str:
    from pxr import Tf

    return Tf.MakeValidIdentifier(name)


def write_usd(result: Shattered, path: Path) -> Path:
    """The baked animation as a USD stage at ``path`` (.usda or .usdc)."""
    from pxr import Gf, Usd, UsdGeom, Vt

    scene = result.scene
    path = Path(path)
    if path.exists():
        path.unlink()
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, "Y" if scene.world.up == 1 else "Z")  # USD knows only Y, Z
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(scene.fps)
    stage.SetFramesPerSecond(scene.fps)
    stage.SetStartTimeCode(scene.frame_start)
    stage.SetEndTimeCode(scene.frame_end)
    root = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(root.GetPrim())
    meshes = _meshes(result)
    frames = scene.frame_start + np.arange(scene.n_frames)
    for name, tr in result.tracks.items():
        parts = [_ident(p) for p in name.split("/")]
        if tr.fragment:
            parts[0] += "_fragments"
            UsdGeom.Xform.Define(stage, "/World/" + parts[0])
        prim_path = "/World/" + "/".join(parts)
        xf = UsdGeom.Xform.Define(stage, prim_path)
        t_op = xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble)
        o_op = xf.AddOrientOp(UsdGeom.XformOp.PrecisionFloat)
        vis = xf.GetVisibilityAttr()
        last_vis = None
        for f, p, q, v in zip(frames, tr.positions, tr.quaternions, tr.visible):
            t_op.Set(Gf.Vec3d(*map(float, p)), Usd.TimeCode(float(f)))
            o_op.Set(Gf.Quatf(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
                     Usd.TimeCode(float(f)))
            if v != last_vis:
                vis.Set(UsdGeom.Tokens.inherited if v else UsdGeom.Tokens.invisible,
                        Usd.TimeCode(float(f)))
                last_vis = v
        verts, faces, crack = meshes[name]
        mesh = UsdGeom.Mesh.Define(stage, prim_path + "/mesh")
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(verts.astype(np.float32)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
            np.full(len(faces), 3, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
            faces.astype(np.int32).ravel()))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, verts.min(0))),
                                             Gf.Vec3f(*map(float, verts.max(0)))]))
        if crack is not None and crack.any():
            UsdGeom.Subset.CreateGeomSubset(
                mesh, "crack_faces", UsdGeom.Tokens.face,
                Vt.IntArray.FromNumpy(np.flatnonzero(crack).astype(np.int32)))
        prim = xf.GetPrim()
        prim.SetCustomDataByKey("glassfrac:owner", tr.owner)
    stage.GetRootLayer().Save()
    return path


# --- glTF --------------------------------------------------------------------------------


def write_glb(result: Shattered, path: Path) -> Path:
    """The baked animation as a binary glTF 2.0 file: one mesh node per body and one animation
    with a translation, rotation and scale channel per node (frames at the scene rate)."""
    scene = result.scene
    meshes = _meshes(result)
    blob = bytearray()
    views, accessors = [], []

    def add(array: np.ndarray, gltype: str, *, target: int | None = None, minmax=False) -> int:
        comp = 5126 if array.dtype == np.float32 else 5125
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": array.nbytes,
                      **({"target": target} if target else {})})
        blob.extend(array.tobytes())
        acc = {"bufferView": len(views) - 1, "componentType": comp, "count": len(array),
               "type": gltype}
        if minmax:
            acc["min"] = [float(x) for x in np.atleast_1d(array.min(axis=0))]
            acc["max"] = [float(x) for x in np.atleast_1d(array.max(axis=0))]
        accessors.append(acc)
        return len(accessors) - 1

    materials = [
        {"name": "glass", "pbrMetallicRoughness": {"baseColorFactor": [0.75, 0.9, 0.95, 0.45],
                                                   "metallicFactor": 0.0,
                                                   "roughnessFactor": 0.05},
         "alphaMode": "BLEND", "doubleSided": True},
        {"name": "crack", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.95, 1.0, 0.8],
                                                   "metallicFactor": 0.0,
                                                   "roughnessFactor": 0.4},
         "alphaMode": "BLEND"},
        {"name": "solid", "pbrMetallicRoughness": {"baseColorFactor": [0.6, 0.55, 0.5, 1.0],
                                                   "metallicFactor": 0.0,
                                                   "roughnessFactor": 0.8}},
    ]
    glassy = {o.name for o in scene.objects if o.fracturable}
    nodes, gmeshes = [], []
    times = (np.arange(scene.n_frames) / scene.fps).astype(np.float32)
    t_acc = add(times, "SCALAR", minmax=True)
    channels, samplers = [], []
    for name, tr in result.tracks.items():
        verts, faces, crack = meshes[name]
        pos = add(verts.astype(np.float32), "VEC3", target=34962, minmax=True)
        prims = []
        groups = [(faces, 0 if tr.owner in glassy else 2)] if crack is None else [
            (faces[~crack], 0), (faces[crack], 1)]
        for fs, mat in groups:
            if len(fs):
                idx = add(fs.astype(np.uint32).ravel(), "SCALAR", target=34963)
                prims.append({"attributes": {"POSITION": pos}, "indices": idx, "material": mat})
        gmeshes.append({"name": name, "primitives": prims})
        q = tr.quaternions
        node = {"name": name, "mesh": len(gmeshes) - 1,
                "translation": [float(x) for x in tr.positions[0]],
                "rotation": [float(q[0, 1]), float(q[0, 2]), float(q[0, 3]), float(q[0, 0])],
                "scale": [1.0, 1.0, 1.0] if tr.visible[0] else [0.0, 0.0, 0.0],
                "extras": {"glassfrac_owner": tr.owner, "fragment": bool(tr.fragment)}}
        nodes.append(node)
        n = len(nodes) - 1
        outs = {
            "translation": (add(tr.positions.astype(np.float32), "VEC3"), "LINEAR"),
            "rotation": (add(np.ascontiguousarray(q[:, [1, 2, 3, 0]], dtype=np.float32),
                             "VEC4"), "LINEAR"),
        }
        if not tr.visible.all():
            s = np.repeat(tr.visible.astype(np.float32)[:, None], 3, axis=1)
            outs["scale"] = (add(np.ascontiguousarray(s), "VEC3"), "STEP")
        for path_name, (acc, interp) in outs.items():
            samplers.append({"input": t_acc, "output": acc, "interpolation": interp})
            channels.append({"sampler": len(samplers) - 1,
                             "target": {"node": n, "path": path_name}})
    while len(blob) % 4:
        blob.append(0)
    gltf = {
        "asset": {"version": "2.0", "generator": "glassfrac scene bake"},
        "scene": 0,
        "scenes": [{"name": scene.name, "nodes": list(range(len(nodes)))}],
        "nodes": nodes, "meshes": gmeshes, "materials": materials,
        "accessors": accessors, "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
        "animations": [{"name": "bake", "channels": channels, "samplers": samplers}],
        "extras": {"fps": scene.fps, "frame_start": scene.frame_start,
                   "frame_end": scene.frame_end, "up_axis": "XYZ"[scene.world.up]},
    }
    if scene.world.up == 2:
        # glTF is Y up: a root rotation turns the scene's Z up into it.
        gltf["nodes"].append({"name": "z_up_to_y_up", "rotation": [-math.sqrt(0.5), 0, 0,
                                                                    math.sqrt(0.5)],
                              "children": list(range(len(nodes)))})
        gltf["scenes"][0]["nodes"] = [len(gltf["nodes"]) - 1]
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    out = bytearray()
    total = 12 + 8 + len(text) + 8 + len(blob)
    out += struct.pack("<4sII", b"glTF", 2, total)
    out += struct.pack("<II", len(text), 0x4E4F534A) + text
    out += struct.pack("<II", len(blob), 0x004E4942) + blob
    Path(path).write_bytes(bytes(out))
    return Path(path)


def read_glb_json(path: Path) -> dict[str, Any]:
    """The JSON chunk of a GLB file (for checks)."""
    data = Path(path).read_bytes()
    magic, version, _ = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF":
        raise GlassfracError(f"{path} is not a GLB file")
    length, _ = struct.unpack_from("<II", data, 12)
    return json.loads(data[20:20 + length])


# --- report and preview --------------------------------------------------------------------


def report(result: Shattered) -> dict[str, Any]:
    """The JSON-ready record of a shattered scene: contacts, parameters, fractures."""
    import glassfrac

    scene = result.scene
    broken = []
    for br in result.broken:
        fr = br.fragments
        broken.append({
            "object": br.name, "contacts": [c.id for c in br.contacts],
            "fragments": len(fr.fragments), "volume_error": float(fr.volume_error),
            "merges": int(fr.merges), "path": fr.path,
            "pattern_params": [p.to_dict() for p in fr.params],
            "overrides": {str(k): v for k, v in br.overrides.items()},
            "velocity_scale": {str(k): v for k, v in br.velocity_scale.items()},
            "fragment_names": br.body_names,
        })
    return {
        "glassfrac_version": glassfrac.__version__,
        "scene": str(scene.path) if scene.path else None, "name": scene.name,
        "fps": scene.fps, "frames": [scene.frame_start, scene.frame_end],
        "seed": result.seed, "calibration": result.calibration,
        "contacts": [c.to_dict() for c in result.contacts],
        "broken": broken, "momentum": result.momentum,
        "notes": [] if result.run is None else result.run.notes,
        "timings_s": result.timings,
    }


def write_report(result: Shattered, path: Path) -> Path:
    from ..cli._common import _clean

    Path(path).write_text(json.dumps(_clean(report(result)), indent=2))
    return Path(path)


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def write_preview(result: Shattered, path: Path, *, n_panels: int = 8) -> Path:
    """A contact sheet of ``n_panels`` frames from a fixed three-quarter camera."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    scene = result.scene
    meshes = _meshes(result)
    up = scene.world.up
    # A camera looking down 20 degrees from the side, 35 degrees round from the first axis.
    horiz = [a for a in range(3) if a != up]
    az, el = math.radians(-35.0), math.radians(20.0)
    view = np.zeros(3)
    view[horiz[0]], view[horiz[1]], view[up] = (math.cos(el) * math.sin(az),
                                                math.cos(el) * math.cos(az), -math.sin(el))
    up_v = np.zeros(3)
    up_v[up] = 1.0
    right = np.cross(view, up_v)
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, view)
    light = -view + 0.5 * up_v
    light /= np.linalg.norm(light)
    frames = np.unique(np.linspace(0, scene.n_frames - 1, n_panels).round().astype(int))
    glassy = {o.name for o in scene.objects if o.fracturable}
    cols = 4
    rows = int(math.ceil(len(frames) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), dpi=90,
                             squeeze=False)
    world_pts = []
    for tr in result.tracks.values():
        if tr.visible.any():
            world_pts.append(tr.positions[tr.visible])
    allp = np.concatenate(world_pts)
    lo2, hi2 = np.percentile(allp @ np.stack([right, cam_up]).T, [2, 98], axis=0)
    pad = 0.25 * (hi2 - lo2).max() + 0.2
    for ax, f in zip(axes.ravel(), frames):
        polys, colors, depth = [], [], []
        for name, tr in result.tracks.items():
            if not tr.visible[f]:
                continue
            verts, faces, _ = meshes[name]
            world = verts @ _quat_matrix(tr.quaternions[f]).T + tr.positions[f]
            tri = world[faces]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nn = np.linalg.norm(n, axis=1, keepdims=True)
            n = n / np.where(nn > 0, nn, 1)
            front = n @ view < 0
            if not front.any():
                continue
            tri, n = tri[front], n[front]
            shade = 0.35 + 0.65 * np.clip(n @ light, 0, 1)
            base = np.array([0.55, 0.8, 0.9]) if tr.owner in glassy else np.array(
                [0.72, 0.6, 0.5])
            polys.append(np.stack([tri @ right, tri @ cam_up], axis=-1))
            colors.append(shade[:, None] * base)
            depth.append(tri.mean(axis=1) @ view)
        if polys:
            P, C, D = np.concatenate(polys), np.concatenate(colors), np.concatenate(depth)
            order = np.argsort(-D)
            ax.add_collection(PolyCollection(P[order], facecolors=C[order], edgecolors="none"))
        ax.set_xlim(lo2[0] - pad, hi2[0] + pad)
        ax.set_ylim(lo2[1] - pad, hi2[1] + pad)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"frame {scene.frame_start + f}", fontsize=9)
    for ax in axes.ravel()[len(frames):]:
        ax.axis("off")
    fig.suptitle(f"{scene.name}: {sum(len(b.body_names) for b in result.broken)} fragments",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def scene_inputs(scene, calibration: Any = None) -> set[Path]:
    """The files a run reads, resolved: the scene file, its mesh files and the calibration
    file (a path, or a loaded calibration's ``path``)."""
    inputs = set()
    if scene.path is not None:
        inputs.add(Path(scene.path).resolve())
        for o in scene.objects:
            if o.primitive is None:
                inputs.add((Path(scene.path).parent / o.source).resolve())
    cal = getattr(calibration, "path", calibration)
    if isinstance(cal, (str, Path)) and str(cal):
        inputs.add(Path(cal).resolve())
    return inputs


def check_outdir(outdir: str | Path, inputs: set[Path] = frozenset()) -> Path:
    """Refuse an output folder :func:`bake` could not fill completely, before any work.

    The folder must be given (not ``""``, which would be the current folder), be a folder or
    creatable as one, and be writable; each of :data:`OUTPUTS` in it must be a file or absent
    (a folder of that name cannot be replaced) and none may be one of ``inputs`` (resolved
    paths, see :func:`scene_inputs`): inputs are never overwritten.
    """
    outdir = check_output_folder(outdir, "output folder", "shatter-out")
    for name in OUTPUTS:
        path = outdir / name
        if path.resolve() in inputs:
            raise GlassfracError(f"{path} is one of the inputs (the scene file, its meshes or "
                                 "the calibration file); choose another output folder (inputs "
                                 "are never overwritten)")
        if path.exists() and not path.is_file():
            raise GlassfracError(f"{path} is a folder, not a file, so it cannot be replaced; "
                                 "move it away or choose another output folder")
    return outdir


def bake(result: Shattered, outdir: str | Path, *, progress=None) -> dict[str, Path]:
    """Write every output of a shattered scene into ``outdir`` (created; only the files named
    in :data:`OUTPUTS` are replaced) and return their paths.

    The files are written into a temporary folder inside ``outdir`` and moved into place only
    when all are written, so a failure leaves an earlier run's set as it was.
    """
    say = progress or (lambda msg: None)
    outdir = check_outdir(outdir, scene_inputs(result.scene, result.calibration))
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        tmp = temp_folder(outdir, ".bake-")
    except OSError as e:
        raise GlassfracError(f"cannot create output folder {str(outdir)!r} ({e.strerror})") \
            from None
    try:
        say("writing scene.usda")
        write_usd(result, tmp / "scene.usda")
        say("writing scene.glb")
        write_glb(result, tmp / "scene.glb")
        write_report(result, tmp / "shatter.json")
        say("rendering preview.png")
        write_preview(result, tmp / "preview.png")
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise GlassfracError(f"cannot write the outputs into {str(outdir)!r} ({e}); nothing "
                             "there was replaced") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        for name in OUTPUTS:
            os.replace(tmp / name, outdir / name)
    except OSError as e:
        raise GlassfracError(f"cannot move the outputs into {str(outdir)!r} ({e})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"usd": outdir / "scene.usda", "glb": outdir / "scene.glb",
            "json": outdir / "shatter.json", "preview": outdir / "preview.png"}
