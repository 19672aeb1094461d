"""The scene file: a YAML description of a keyframed shot, read into a checked :class:`Scene`.

It holds what the original tool's world-properties, object-types and object-properties panels
held (thesis chapter III): frame rate and range; gravity, up axis, ground, substeps, solver
iterations; and per object a mesh file or primitive, a transform, a role (static, kinematic,
dynamic), a material, mass or density, friction, restitution, whether it can break, and for
kinematic objects their keyframes. Per-contact overrides of pattern parameters sit beside them.
Every error names the file, the line and the object, read from YAML's node marks.

Numbers: a quantity is either a string with a unit ("4 mm", "145 g", "30 deg") or a bare
number in SI base units (metres, kilograms, seconds); bare rotation angles are degrees, as in
every animation package. Rotations are XYZ Euler angles (extrinsic, applied X then Y then Z).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import yaml
from scipy.spatial.transform import Rotation

from .._errors import GlassfracError
from ..materials import Material, get_material, material_from_mapping
from ..units import parse_quantity

__all__ = ["Scene", "SceneObject", "World", "Keyframe", "load_scene", "ROLES", "PRIMITIVES"]

ROLES = ("static", "kinematic", "dynamic")
PRIMITIVES = ("box", "sphere", "pane")
AXES = {"x": 0, "y": 1, "z": 2}

# Bounds against typos, not physics: the fastest high-speed cameras film about a million
# frames a second, and the physics steps of a shot (frames x substeps) are simulated one by one
# (MuJoCo takes tens of microseconds to milliseconds a step with fragments), so 10 million
# steps would already run for hours.
MAX_FPS = 1e7
MAX_PHYSICS_STEPS = 10_000_000

_TOP_KEYS = {"name", "description", "fps", "frames", "world", "objects", "overrides"}
_WORLD_KEYS = {"gravity", "up", "ground", "ground_height", "substeps", "iterations",
               "fragment_collisions"}
_OBJECT_KEYS = {"mesh", "primitive", "size", "radius", "scale", "position", "rotation", "role",
                "material", "mass", "density", "friction", "restitution", "bounciness",
                "fracturable", "keys", "interpolation"}
_KEY_KEYS = {"position", "rotation"}
# Pattern parameters whose values are lengths or angles, so unit strings can be given.
_LENGTH_PARAMS = {"step", "ring_step", "ring_radius", "force_falloff", "terminate_distance"}
_ANGLE_PARAMS = {"branch_angle"}


@dataclass(frozen=True)
class Keyframe:
    """A kinematic key: ``frame`` (scene frame number), ``position`` (3,) [m] and
    ``rotation`` (a scipy Rotation)."""

    frame: float
    position: np.ndarray
    rotation: Rotation
    line: int = 0


@dataclass
class World:
    """World properties: gravity magnitude [m/s^2] along minus the ``up`` axis (0, 1, 2), the
    ground plane and its height [m], physics substeps per frame and solver iterations."""

    gravity: float = 9.81
    up: int = 2
    ground: bool = True
    ground_height: float = 0.0
    substeps: int = 20
    iterations: int = 30
    fragment_collisions: bool = False

    @property
    def up_vector(self) -> np.ndarray:
        v = np.zeros(3)
        v[self.up] = 1.0
        return v

    @property
    def gravity_vector(self) -> np.ndarray:
        return -self.gravity * self.up_vector


@dataclass
class SceneObject:
    """One object of the scene, its mesh in its own frame (scale applied, not moved).

    ``position`` [m] and ``rotation`` place the mesh in the world at the first frame; ``mass``
    [kg] is given or density x volume; ``friction`` is a Coulomb coefficient, ``restitution``
    the ratio of rebound to approach speed in [0, 1].
    """

    name: str
    line: int
    role: str
    mesh: trimesh.Trimesh
    source: str
    primitive: str | None
    size: tuple[float, ...] | None
    position: np.ndarray
    rotation: Rotation
    material: Material | None
    mass: float | None
    friction: float
    restitution: float
    fracturable: bool
    keys: list[Keyframe] = field(default_factory=list)
    interpolation: str = "linear"

    @property
    def moves(self) -> bool:
        return self.role != "static"

    @property
    def diameter(self) -> float:
        """Impactor diameter [m]: the sphere's, else that of the sphere of equal volume."""
        if self.primitive == "sphere":
            return 2.0 * float(self.size[0])
        vol = abs(float(self.mesh.volume)) if self.mesh.is_volume else float(
            np.prod(self.mesh.extents))
        return float((6.0 * vol / math.pi) ** (1.0 / 3.0))


@dataclass
class Scene:
    """A loaded scene: file path, frame rate [1/s], first and last frame (inclusive), world,
    objects, and pattern overrides by contact id (1-based, in time order)."""

    path: Path | None
    fps: float
    frame_start: int
    frame_end: int
    world: World
    objects: list[SceneObject]
    overrides: dict[int, dict[str, Any]] = field(default_factory=dict)
    override_lines: dict[int, int] = field(default_factory=dict)
    name: str = "scene"

    @property
    def n_frames(self) -> int:
        return self.frame_end - self.frame_start + 1

    @property
    def dt(self) -> float:
        """Physics timestep [s]."""
        return 1.0 / (self.fps * self.world.substeps)

    def time(self, frame: float) -> float:
        """Scene time [s] of a frame number (0 at the first frame)."""
        return (frame - self.frame_start) / self.fps

    def object(self, name: str) -> SceneObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise GlassfracError(f"scene has no object {name!r}; it has {[o.name for o in self.objects]}")


# ---------------------------------------------------------------------------------------------
# YAML with line numbers: compose the node tree and convert it ourselves, so every value keeps
# the line it came from (and duplicate keys, which PyYAML silently merges, become errors).


# Ends the path of a mapping key while it is read, so that an error about it has its line.
_KEY = object()


class _Doc:
    def __init__(self, origin: str):
        self.origin = origin
        self.lines: dict[tuple, int] = {}

    def error(self, path: tuple, message: str) -> GlassfracError:
        line = self.line(path)
        where = f"{self.origin}:{line}" if line else self.origin
        return GlassfracError(f"{where}: {message}")

    def line(self, path: tuple) -> int:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get((), 0)

    def convert(self, node: yaml.Node, path: tuple = (), _open: frozenset = frozenset()) -> Any:
        self.lines[path] = node.start_mark.line + 1
        # An alias of a node that contains it (`&a [*a]`) would recurse without end.
        if id(node) in _open:
            raise self.error(path, "an alias (*name) refers to a node that contains it; "
                                   "write the value out instead")
        inner = _open | {id(node)}
        if isinstance(node, yaml.MappingNode):
            out: dict = {}
            for knode, vnode in node.value:
                kpath = path + (_KEY,)  # the key itself, for an error about it
                self.lines[kpath] = knode.start_mark.line + 1
                key = (knode.value if knode.tag == "tag:yaml.org,2002:str"
                       else self.scalar(knode, kpath))
                try:
                    hash(key)
                except TypeError:
                    raise self.error(kpath, f"a key must be a name or a number, got {key!r}") \
                        from None
                del self.lines[kpath]
                if key in out:
                    self.lines[path + (key,)] = knode.start_mark.line + 1
                    raise self.error(path + (key,), f"key {key!r} is given twice")
                out[key] = self.convert(vnode, path + (key,), inner)
                self.lines[path + (key,)] = knode.start_mark.line + 1
            return out
        if isinstance(node, yaml.SequenceNode):
            return [self.convert(v, path + (i,), inner) for i, v in enumerate(node.value)]
        return self.scalar(node, path)

    def scalar(self, node: yaml.Node, path: tuple) -> Any:
        # Tags the safe loader has no constructor for (!!python/..., merge keys `<<`) fail only
        # here, on the node alone: name the scene file's line, not the one-node document's.
        try:
            return yaml.safe_load(yaml.serialize(node))
        except yaml.YAMLError as e:
            problem = getattr(e, "problem", None) or str(e)
            raise self.error(path, f"not valid scene YAML ({problem}); give plain numbers, "
                                   "strings, lists and mappings") from None


def _compose(text: str, origin: str) -> tuple[Any, _Doc]:
    doc = _Doc(origin)
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"{origin}:{mark.line + 1}" if mark else origin
        problem = getattr(e, "problem", None) or str(e)
        raise GlassfracError(f"{where}: not valid YAML ({problem}); check the indentation "
                             "and the colons") from None
    if node is None:
        raise GlassfracError(f"{origin}: the scene file is empty; see fixtures/scenes/"
                             "window_ball.yaml for an example")
    return doc.convert(node), doc


# ---------------------------------------------------------------------------------------------
# Values


def _quantity(doc: _Doc, path: tuple, value: Any, kind: str, what: str) -> float:
    if isinstance(value, bool) or value is None:
        raise doc.error(path, f"{what}: expected a {kind.replace('_', ' ')} (a number in SI "
                              f"units or a string with a unit), got {value!r}")
    if isinstance(value, (int, float)):
        v = float(value)
        if kind == "angle":
            v = math.radians(v)
    else:
        try:
            v = parse_quantity(str(value), kind, name=what)
        except GlassfracError as e:
            raise doc.error(path, str(e)) from None
    if not math.isfinite(v):
        raise doc.error(path, f"{what}: expected a finite value, got {value!r}")
    return v


def _vector(doc: _Doc, path: tuple, value: Any, kind: str, what: str, n: int = 3) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise doc.error(path, f"{what}: expected a list of {n} values such as "
                              f"{'[0 m, 0 m, 1 m]' if kind == 'length' else '[0, 90, 0]'}, "
                              f"got {value!r}")
    return np.array([_quantity(doc, path + (i,), v, kind, what) for i, v in enumerate(value)])


def _number(doc, path, value, what, lo=None, hi=None, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise doc.error(path, f"{what}: expected a number, got {value!r}")
    # Before the range test, which NaN passes (every comparison with it is false), and before
    # int(), which raises OverflowError on infinity.
    if not math.isfinite(value):
        raise doc.error(path, f"{what}: expected a finite number, got {value!r}")
    if integer and int(value) != value:
        raise doc.error(path, f"{what}: expected a whole number, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise doc.error(path, f"{what}: expected a value {rng}, got {value!r}")
    return int(value) if integer else float(value)


def _bool(doc, path, value, what) -> bool:
    if not isinstance(value, bool):
        raise doc.error(path, f"{what}: expected true or false, got {value!r}")
    return value


def _check_keys(doc: _Doc, path: tuple, data: Any, allowed: set, what: str) -> dict:
    if not isinstance(data, dict):
        raise doc.error(path, f"{what}: expected a mapping of keys, got {data!r}")
    for key in data:
        if key not in allowed:
            raise doc.error(path + (key,), f"{what}: unknown key {key!r}; expected some of "
                                           f"{sorted(allowed)}")
    return data


def _rotation(doc, path, value, what) -> Rotation:
    return Rotation.from_euler("xyz", _vector(doc, path, value, "angle", what))


# ---------------------------------------------------------------------------------------------


def load_scene(path: str | Path) -> Scene:
    """Read and check a scene file (YAML); mesh paths are relative to the file's folder.

    Raises :class:`GlassfracError` naming the line and object of the first problem.
    """
    path = Path(path)
    if not path.is_file():
        raise GlassfracError(f"scene file {str(path)!r} does not exist")
    try:
        text = path.read_text("utf-8")
    except UnicodeDecodeError as e:
        raise GlassfracError(f"{path}: not a text scene file (byte {e.start} is not UTF-8); "
                             "give a YAML scene file saved as UTF-8") from None
    except OSError as e:
        raise GlassfracError(f"cannot read scene file {str(path)!r} ({e.strerror})") from None
    return parse_scene(text, origin=str(path), base=path.parent, path=path)


def parse_scene(text: str, *, origin: str = "scene", base: Path | None = None,
                path: Path | None = None) -> Scene:
    """A :class:`Scene` from YAML text; ``base`` is the folder mesh paths are relative to."""
    data, doc = _compose(text, origin)
    base = Path(".") if base is None else base
    _check_keys(doc, (), data, _TOP_KEYS, "scene")
    fps = _number(doc, ("fps",), data.get("fps", 24), "fps", lo=1e-9, hi=MAX_FPS)
    frames = data.get("frames", [1, 120])
    if (not isinstance(frames, list) or len(frames) != 2
            or not all(isinstance(f, int) and not isinstance(f, bool) for f in frames)
            or frames[1] <= frames[0]):
        raise doc.error(("frames",), f"frames: expected [first, last] whole frame numbers with "
                                     f"last > first, such as [1, 120], got {frames!r}")
    world = _world(doc, data.get("world", {}) or {})
    steps = (frames[1] - frames[0]) * world.substeps
    if steps > MAX_PHYSICS_STEPS:
        at = ("world", "substeps") if "substeps" in (data.get("world") or {}) else ("frames",)
        raise doc.error(at, f"frames {frames} x {world.substeps} substeps are {steps:.3g} physics "
                            f"steps, more than the {MAX_PHYSICS_STEPS:.0e} a shot may take (hours "
                            "of simulation); use fewer substeps or a shorter frame range")
    objs = data.get("objects")
    if not isinstance(objs, dict) or not objs:
        raise doc.error(("objects",) if "objects" in data else (),
                        "objects: expected a mapping of object names to their properties "
                        "(at least one object)")
    objects = [_object(doc, name, props, frames, base) for name, props in objs.items()]
    overrides, override_lines = _overrides(doc, data.get("overrides", {}) or {})
    return Scene(path=path, fps=float(fps), frame_start=frames[0], frame_end=frames[1],
                 world=world, objects=objects, overrides=overrides,
                 override_lines=override_lines, name=str(data.get("name", "scene")))


def _world(doc: _Doc, data: Any) -> World:
    p = ("world",)
    _check_keys(doc, p, data, _WORLD_KEYS, "world")
    w = World()
    if "gravity" in data:
        w.gravity = _quantity(doc, p + ("gravity",), data["gravity"], "acceleration",
                              "world.gravity")
    if "up" in data:
        up = str(data["up"]).lower()
        if up not in AXES:
            raise doc.error(p + ("up",), f"world.up: expected x, y or z, got {data['up']!r}")
        w.up = AXES[up]
    if "ground" in data:
        w.ground = _bool(doc, p + ("ground",), data["ground"], "world.ground")
    if "ground_height" in data:
        w.ground_height = _quantity(doc, p + ("ground_height",), data["ground_height"], "length",
                                    "world.ground_height")
    if "substeps" in data:
        w.substeps = _number(doc, p + ("substeps",), data["substeps"], "world.substeps", lo=1,
                             integer=True)
    if "iterations" in data:
        w.iterations = _number(doc, p + ("iterations",), data["iterations"], "world.iterations",
                               lo=1, integer=True)
    if "fragment_collisions" in data:
        w.fragment_collisions = _bool(doc, p + ("fragment_collisions",),
                                      data["fragment_collisions"], "world.fragment_collisions")
    return w


def _primitive_mesh(kind: str, size: tuple[float, ...]) -> trimesh.Trimesh:
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=size[0])
    if kind == "pane":
        try:
            from ..mesh import pane_mesh
        except ImportError:  # the mesh stage not installed yet: the same box by hand
            return trimesh.creation.box(extents=size)
        return pane_mesh(*size)
    return trimesh.creation.box(extents=size)


def _object(doc: _Doc, name: Any, props: Any, frames: list[int], base: Path) -> SceneObject:
    p = ("objects", name)
    name = str(name)
    what = f"object {name!r}"
    _check_keys(doc, p, props, _OBJECT_KEYS, what)
    line = doc.line(p)

    role = props.get("role")
    if role not in ROLES:
        raise doc.error(p + ("role",), f"{what}: role must be one of {list(ROLES)}, got "
                                       f"{role!r}" + ("" if role is not None else
                                                      " (the key is missing)"))

    if ("mesh" in props) == ("primitive" in props):
        raise doc.error(p, f"{what}: give exactly one of 'mesh: FILE' or 'primitive: "
                           f"{'|'.join(PRIMITIVES)}'")
    primitive, size = None, None
    if "primitive" in props:
        primitive = props["primitive"]
        if primitive not in PRIMITIVES:
            raise doc.error(p + ("primitive",), f"{what}: primitive must be one of "
                                                f"{list(PRIMITIVES)}, got {primitive!r}")
        if primitive == "sphere":
            if "radius" not in props:
                raise doc.error(p, f"{what}: a sphere needs 'radius', such as 'radius: 3.7 cm'")
            size = (_quantity(doc, p + ("radius",), props["radius"], "length", f"{what} radius"),)
        else:
            if "size" not in props:
                hint = "[1 m, 1 m, 4 mm] (width, height, thickness)" if primitive == "pane" \
                    else "[1 m, 0.5 m, 0.2 m]"
                raise doc.error(p, f"{what}: a {primitive} needs 'size', such as {hint}")
            size = tuple(_vector(doc, p + ("size",), props["size"], "length", f"{what} size"))
        if min(size) <= 0:
            raise doc.error(p + ("size" if primitive != "sphere" else "radius",),
                            f"{what}: sizes must be > 0, got {size}")
        for k in ("size", "radius"):
            if k in props and (k == "radius") != (primitive == "sphere"):
                raise doc.error(p + (k,), f"{what}: {k!r} does not apply to a {primitive}")
        mesh = _primitive_mesh(primitive, size)
        source = f"primitive {primitive}"
    else:
        mesh_path = base / str(props["mesh"])
        if not mesh_path.is_file():
            raise doc.error(p + ("mesh",), f"{what}: mesh file {str(mesh_path)!r} does not "
                                           "exist (paths are relative to the scene file)")
        try:
            mesh = trimesh.load(str(mesh_path), force="mesh", process=True)
        except Exception as e:  # trimesh raises many types for unreadable files
            raise doc.error(p + ("mesh",), f"{what}: cannot read mesh {str(mesh_path)!r} "
                                           f"({type(e).__name__}: {e})") from None
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise doc.error(p + ("mesh",), f"{what}: mesh {str(mesh_path)!r} has no triangles")
        source = str(props["mesh"])
    if "scale" in props:
        s = props["scale"]
        values = s if isinstance(s, list) else [s]
        if len(values) not in (1, 3):
            raise doc.error(p + ("scale",), f"{what}: scale is one number or three, got {s!r}")
        scale = np.broadcast_to([_number(doc, p + ("scale",), v, f"{what} scale", lo=1e-12)
                                 for v in values], (3,))
        mesh = mesh.copy()
        mesh.apply_transform(np.diag([*scale, 1.0]))

    fracturable = _bool(doc, p + ("fracturable",), props.get("fracturable", False),
                        f"{what} fracturable")
    if fracturable:
        if not mesh.is_watertight:
            mesh = mesh.copy()
            trimesh.repair.fill_holes(mesh)
            trimesh.repair.fix_normals(mesh)
        if not mesh.is_watertight:
            raise doc.error(p + ("mesh",), f"{what}: a fracturable mesh must be watertight "
                                           "(closed, every edge shared by two faces); "
                                           f"{source!r} is not and trimesh could not repair it. "
                                           "Close it in your modelling package, or set "
                                           "'fracturable: false'")

    position = (_vector(doc, p + ("position",), props["position"], "length", f"{what} position")
                if "position" in props else np.zeros(3))
    rotation = (_rotation(doc, p + ("rotation",), props["rotation"], f"{what} rotation")
                if "rotation" in props else Rotation.identity())

    material = None
    if "material" in props:
        m = props["material"]
        try:
            if isinstance(m, str):
                material = get_material(m)
            elif isinstance(m, dict):
                material = material_from_mapping(m, origin=f"{what} material")
            else:
                raise GlassfracError(f"expected a preset name or a mapping of properties, "
                                     f"got {m!r}")
        except GlassfracError as e:
            raise doc.error(p + ("material",), f"{what}: material: {e}") from None
    elif fracturable:
        material = get_material("soda-lime")

    mass = None
    if "mass" in props and "density" in props:
        raise doc.error(p + ("density",), f"{what}: give mass or density, not both")
    if "mass" in props:
        mass = _quantity(doc, p + ("mass",), props["mass"], "mass", f"{what} mass")
        if mass <= 0:
            raise doc.error(p + ("mass",), f"{what}: mass must be > 0, got {mass:g} kg")
    else:
        density = None
        if "density" in props:
            density = _quantity(doc, p + ("density",), props["density"], "density",
                                f"{what} density")
            if density <= 0:
                raise doc.error(p + ("density",), f"{what}: density must be > 0")
        elif material is not None:
            density = float(material.density)
        if density is not None:
            if not mesh.is_volume:
                raise doc.error(p, f"{what}: its mesh is not a closed volume, so density "
                                   "cannot give a mass; give 'mass' instead")
            mass = density * float(mesh.volume)
    if role != "static" and mass is None:
        raise doc.error(p, f"{what}: a {role} object needs 'mass', 'density' or 'material' "
                           "to have a mass")

    friction = _number(doc, p + ("friction",), props.get("friction", 0.5), f"{what} friction",
                       lo=0)
    if "restitution" in props and "bounciness" in props:
        raise doc.error(p + ("bounciness",), f"{what}: restitution and bounciness are the same "
                                             "thing; give one")
    rkey = "bounciness" if "bounciness" in props else "restitution"
    restitution = _number(doc, p + (rkey,), props.get(rkey, 0.25), f"{what} {rkey}", lo=0, hi=1)

    interpolation = props.get("interpolation", "linear")
    if interpolation not in ("linear", "smooth"):
        raise doc.error(p + ("interpolation",), f"{what}: interpolation must be 'linear' or "
                                                f"'smooth', got {interpolation!r}")
    keys: list[Keyframe] = []
    if "keys" in props:
        if role != "kinematic":
            raise doc.error(p + ("keys",), f"{what}: only kinematic objects have keys; this one "
                                           f"is {role}")
        kd = props["keys"]
        if not isinstance(kd, dict) or not kd:
            raise doc.error(p + ("keys",), f"{what}: keys: expected a mapping frame -> "
                                           "{position: [...], rotation: [...]}")
        for frame, key in kd.items():
            kp = p + ("keys", frame)
            if isinstance(frame, bool) or not isinstance(frame, (int, float)):
                raise doc.error(kp, f"{what}: key frame must be a frame number, got {frame!r}")
            if not frames[0] <= frame <= frames[1]:
                raise doc.error(kp, f"{what}: key at frame {frame} is outside the frame range "
                                    f"{frames[0]}-{frames[1]}; move the key or widen 'frames'")
            _check_keys(doc, kp, key, _KEY_KEYS, f"{what} key {frame}")
            kpos = (_vector(doc, kp + ("position",), key["position"], "length",
                            f"{what} key {frame} position") if "position" in key else position)
            krot = (_rotation(doc, kp + ("rotation",), key["rotation"],
                              f"{what} key {frame} rotation") if "rotation" in key else rotation)
            keys.append(Keyframe(float(frame), kpos, krot, line=doc.line(kp)))
        keys.sort(key=lambda k: k.frame)
        position, rotation = keys[0].position, keys[0].rotation
    elif role == "kinematic":
        raise doc.error(p, f"{what}: a kinematic object needs 'keys' (frame -> position, "
                           "rotation); without keys make it static or dynamic")

    return SceneObject(name=name, line=line, role=role, mesh=mesh, source=source,
                       primitive=primitive, size=size, position=position, rotation=rotation,
                       material=material, mass=mass, friction=friction,
                       restitution=restitution, fracturable=fracturable, keys=keys,
                       interpolation=interpolation)


def _overrides(doc: _Doc, data: Any) -> tuple[dict[int, dict[str, Any]], dict[int, int]]:
    from ..params import PatternParams

    names = {f.name for f in dataclasses.fields(PatternParams)}
    p = ("overrides",)
    if not isinstance(data, dict):
        raise doc.error(p, "overrides: expected a mapping contact id -> {parameter: value}")
    out: dict[int, dict[str, Any]] = {}
    lines: dict[int, int] = {}
    for cid, params in data.items():
        cp = p + (cid,)
        if isinstance(cid, bool) or not isinstance(cid, int) or cid < 1:
            raise doc.error(cp, f"overrides: contact ids are whole numbers from 1 (see "
                                f"`glassfrac scene contacts`), got {cid!r}")
        _check_keys(doc, cp, params, names, f"overrides for contact {cid}")
        values: dict[str, Any] = {}
        for k, v in params.items():
            kp = cp + (k,)
            what = f"overrides for contact {cid}: {k}"
            if k in _LENGTH_PARAMS:
                values[k] = _quantity(doc, kp, v, "length", what)
            elif k in _ANGLE_PARAMS:
                values[k] = _quantity(doc, kp, v, "angle", what)
            elif k == "terminate":
                values[k] = _bool(doc, kp, v, what)
            elif k == "impact":
                # The crack pattern is centred where the contact is (fracture() places every
                # impact's pattern there), so there is nothing for an override to move.
                raise doc.error(kp, f"{what}: the impact point is where the contact is (see "
                                    "`glassfrac scene contacts`) and cannot be overridden; "
                                    "move the objects or their keys to move it")
            elif k in ("n_radial", "n_rings"):
                values[k] = _number(doc, kp, v, what, lo=0, integer=True)
            else:
                values[k] = _number(doc, kp, v, what)
        out[cid] = values
        lines[cid] = doc.line(cp)
    return out, lines
