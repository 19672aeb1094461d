"""Contacts: where and how a moving object first touches a fracturable one.

This is the original tool's "Generate Contacts" (thesis chapter III): the scene is stepped
frame by frame with its substeps (in MuJoCo, so kinematic objects follow their keys, fly
ballistically after the last one and bounce off static colliders), fracturable objects are left
out of the collisions so that movers pass through them as if they broke, and the first touch of
each (fracturable, other) pair is recorded: when, where, the surface normal, the relative
velocity from the positions one frame earlier (the thesis's backward difference), and the star
crack law's V*, predicted radial count and the impact's kinetic energy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from .._errors import GlassfracError
from ..materials import Material
from ..physics import StarCrackLaw, count_interval, kinetic_energy, mean_radial_count, v_star
from ._file import Scene, SceneObject
from ._simulate import Engine, body_for_object, run_scene

__all__ = ["Contact", "find_contacts", "law_from_calibration", "thickness_at"]


@dataclass
class Contact:
    """One contact, in world coordinates and SI units.

    ``target`` is the fracturable object, ``other`` what touched it (an object name or
    ``"ground"``); ``velocity`` is the other's velocity relative to the target [m/s], from
    positions one frame apart; ``normal`` the target's outward surface normal at ``point``
    [m]; ``normal_speed`` the approach speed along it; ``thickness`` the target's thickness
    through ``point`` along the normal [m]; ``kinetic_energy`` [J] of the impactor mass
    ``impactor_mass`` [kg] at the relative speed.
    """

    id: int
    frame: int
    time: float
    target: str
    other: str
    point: np.ndarray
    normal: np.ndarray
    velocity: np.ndarray
    normal_speed: float
    thickness: float
    impactor_mass: float
    impactor_diameter: float
    v_star: float
    n_radial_mean: float
    n_radial_interval: tuple[int, int]
    kinetic_energy: float
    target_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target_rotation: Rotation = field(default_factory=Rotation.identity)
    target_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.velocity))

    def local_point(self) -> np.ndarray:
        """The contact point in the target's mesh frame [m]."""
        return self.target_rotation.inv().apply(self.point - self.target_position)

    def local_velocity(self) -> np.ndarray:
        """The relative velocity in the target's mesh frame [m/s]."""
        return self.target_rotation.inv().apply(self.velocity)

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id, "frame": self.frame, "time_s": self.time,
            "target": self.target, "other": self.other,
            "point_m": [float(x) for x in self.point],
            "normal": [float(x) for x in self.normal],
            "velocity_m_s": [float(x) for x in self.velocity],
            "speed_m_s": self.speed, "normal_speed_m_s": self.normal_speed,
            "thickness_m": self.thickness, "impactor_mass_kg": self.impactor_mass,
            "impactor_diameter_m": self.impactor_diameter, "v_star": self.v_star,
            "n_radial_mean": self.n_radial_mean,
            "n_radial_interval_90": [int(x) for x in self.n_radial_interval],
            "kinetic_energy_J": self.kinetic_energy,
        }


def law_from_calibration(calibration: Any) -> StarCrackLaw:
    """The star-crack law of a calibration (a path, a loaded calibration or None).

    Uses ``glassfrac.load_calibration`` when the calibration stage provides it, else reads the
    JSON's ``parameters.{k,beta,dispersion}.map`` itself.
    """
    if calibration is None:
        return StarCrackLaw()
    if isinstance(calibration, StarCrackLaw):
        return calibration
    law = getattr(calibration, "law", None)
    if callable(law):  # a loaded calibration: its MAP, as read from the file below
        law = law(which="map")
    if isinstance(law, StarCrackLaw):
        return law
    import json
    from pathlib import Path

    path = Path(calibration)
    if not path.is_file():
        raise GlassfracError(f"calibration file {str(path)!r} does not exist")
    try:
        params = json.loads(path.read_text("utf-8"))["parameters"]
        values = {name: float(params[name]["map"]) for name in ("k", "beta", "dispersion")
                  if name in params}
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as e:
        raise GlassfracError(f"calibration file {str(path)!r}: expected JSON with "
                             f"parameters.k.map and parameters.beta.map ({e})") from None
    return StarCrackLaw(**values)


def thickness_at(obj: SceneObject, local_point, local_normal) -> float:
    """Thickness [m] of ``obj`` through a surface point along its inward normal (mesh frame)."""
    if obj.primitive in ("pane", "box"):
        axis = int(np.argmax(np.abs(local_normal)))
        return float(obj.size[axis])
    if obj.primitive == "sphere":
        return 2.0 * float(obj.size[0])
    start = np.asarray(local_point) - 1e-6 * np.asarray(local_normal)
    locs, _, _ = obj.mesh.ray.intersects_location([start], [-np.asarray(local_normal)])
    if len(locs) == 0:
        return float(min(obj.mesh.extents))
    return float(np.min(np.linalg.norm(locs - start, axis=1)))


def _surface(obj: SceneObject, position, rotation: Rotation, near) -> tuple[np.ndarray, np.ndarray]:
    """The closest point of ``obj``'s mesh to ``near`` and the outward normal there (world)."""
    local = rotation.inv().apply(np.asarray(near) - position)
    closest, _, tri = trimesh.proximity.closest_point(obj.mesh, [local])
    normal = np.array(obj.mesh.face_normals[int(tri[0])], dtype=float)
    return rotation.apply(closest[0]) + position, rotation.apply(normal)


def find_contacts(scene: Scene, *, calibration: Any = None, progress=None) -> list[Contact]:
    """Every first touch between a fracturable object and anything else, in time order.

    ``calibration`` (a calibration file path or object) gives the star-crack law used for V*
    and the predicted radial count. An empty list means nothing ever touches a fracturable
    object in the frame range.
    """
    law = law_from_calibration(calibration)
    objects = {o.name: o for o in scene.objects}
    targets = [o for o in scene.objects if o.fracturable]
    if not targets:
        return []
    bodies = [body_for_object(o, collides=not o.fracturable) for o in scene.objects]
    # Fracturable bodies are ghosts here (no collision response), so they must stay where they
    # are unless keyed: hold the sleeping ones.
    held = {o.name for o in targets if o.role in ("dynamic", "static")}
    bodies = [b if b.name not in held else _as_free(b) for b in bodies]
    sub = scene.world.substeps
    history: dict[str, list[np.ndarray]] = {o.name: [] for o in scene.objects}
    pairs = []
    for tgt in targets:
        for other in scene.objects:
            if other.name != tgt.name:
                pairs.append((tgt.name, other.name))
        if scene.world.ground:
            pairs.append((tgt.name, "ground"))
    last_dist = {p: math.inf for p in pairs}
    last_fromto = {p: None for p in pairs}
    found: dict[tuple[str, str], dict] = {}
    fromto = np.zeros(6)

    def on_step(engine: Engine, k: int, t: float):
        # After mj_step the geom poses are still those from before the step; bring them to
        # the new state so distances and positions agree with the time t.
        mujoco.mj_kinematics(engine.model, engine.data)
        for o in scene.objects:
            h = history[o.name]
            h.append(engine.position(o.name))
            if len(h) > sub + 1:
                h.pop(0)
        for pair in pairs:
            if pair in found:
                continue
            tname, oname = pair
            g1 = engine.geom[tname]
            g2 = engine.ground_geom if oname == "ground" else engine.geom[oname]
            moving = (objects[tname].role == "kinematic" or
                      (oname != "ground" and objects[oname].role != "static"))
            if not moving:
                continue
            d = mujoco.mj_geomDistance(engine.model, engine.data, g1, g2, 0.5, fromto)
            if d <= 0 and last_dist[pair] > 0:
                found[pair] = _record(engine, scene, objects, tname, oname, k, t, d,
                                      last_dist[pair], fromto.copy(), last_fromto[pair],
                                      history, law)
            last_dist[pair] = d
            last_fromto[pair] = fromto.copy()

    run_scene(scene, bodies, held=held, on_step=on_step, progress=progress)
    contacts = sorted(found.values(), key=lambda c: (c.time, c.target, c.other))
    for i, c in enumerate(contacts, start=1):
        c.id = i
    return contacts


def _as_free(b):
    b.static = False
    return b


def _record(engine: Engine, scene: Scene, objects, tname, oname, k, t, d, d_prev, fromto,
            fromto_prev, history, law) -> Contact:
    tgt = objects[tname]
    # Interpolate the touch time between the last step apart and this one.
    frac = 1.0 if not math.isfinite(d_prev) else d_prev / max(d_prev - d, 1e-12)
    t_touch = t - scene.dt * (1.0 - min(max(frac, 0.0), 1.0))
    tpos, trot = engine.position(tname), engine.rotation(tname)

    def vel(name):
        if name == "ground":
            return np.zeros(3)
        h = history[name]
        if len(h) > scene.world.substeps:
            return (h[-1] - h[0]) * scene.fps
        return engine.velocity(name)

    if fromto_prev is not None:
        # One step before the touch the two were apart: the target's nearest point then lies on
        # the face that is hit (a fast mover may be past the mid-plane of thin glass by now).
        # Carry it along with the sliding part of the relative motion up to the touch.
        near, normal0 = _surface(tgt, tpos, trot, fromto_prev[:3])
        slide = (vel(oname) - vel(tname)) * (t_touch - (t - scene.dt))
        near = near + slide - np.dot(slide, normal0) * normal0
    else:
        near = 0.5 * (fromto[:3] + fromto[3:])
    point, normal = _surface(tgt, tpos, trot, near)

    rel = vel(oname) - vel(tname)
    vn = float(-np.dot(rel, normal))
    if vn <= 0:  # grazing or separating; use the speed so the law still gets a positive value
        vn = float(np.linalg.norm(rel))
    local_p = trot.inv().apply(point - tpos)
    local_n = trot.inv().apply(normal)
    h = thickness_at(tgt, local_p, local_n)
    mat: Material = tgt.material
    if oname == "ground" or objects[oname].role == "static":
        m_imp = float(tgt.mass)
        diam = tgt.diameter
    else:
        m_imp = float(objects[oname].mass)
        diam = objects[oname].diameter
    speed = max(vn, 1e-9)
    mean = float(mean_radial_count(mat, h, speed, law))
    lo, hi = count_interval(mean, law.dispersion, 0.9)
    frame = scene.frame_start + int(math.ceil(t_touch * scene.fps - 1e-9))
    return Contact(
        id=0, frame=frame, time=float(t_touch), target=tname, other=oname, point=point,
        normal=normal, velocity=rel, normal_speed=vn, thickness=h, impactor_mass=m_imp,
        impactor_diameter=diam, v_star=float(v_star(mat, h, speed)), n_radial_mean=mean,
        n_radial_interval=(int(lo), int(hi)),
        kinetic_energy=float(kinetic_energy(m_imp, float(np.linalg.norm(rel)))),
        target_position=tpos, target_rotation=trot, target_velocity=vel(tname),
    )
