"""Rigid-body simulation of a scene in MuJoCo: static colliders, keyframed and dynamic bodies,
fragments released at their contact, gravity, ground, friction and restitution.

The original tool ran its scenes in MassFX (PhysX); this module does the same with MuJoCo.
Each body gets one convex collision shape: the exact sphere or box of a primitive, else the
convex hull MuJoCo builds from the mesh (fragments of a pane are nearly convex prisms). A
body's frame is its mesh's frame, so the baked transform of a body moves its mesh as given.

Roles follow the thesis: static bodies never move; kinematic bodies follow their keys (their
state is set before every physics step, so they push what they hit without being pushed) and
become ordinary dynamic bodies after the last key with the velocity of the last segment;
dynamic bodies sleep (held at rest, no gravity) until an awake body touches them.

Restitution ``e`` maps onto MuJoCo's contact damping ratio through the damped-oscillator
relation ``zeta = -ln e / sqrt(pi^2 + ln^2 e)`` (``e = 0`` is critically damped), with the
contact time constant at four physics steps (MuJoCo's stable minimum is two; gram-weight shards
bouncing on their edges gained energy at two). A fragment's mass and inertia are the exact ones
of its mesh (from the fracture); other bodies take theirs from their mesh, or from their shape. Friction is
a Coulomb coefficient per body; MuJoCo uses the larger of the two in contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from ._file import Scene, SceneObject, World

__all__ = ["Body", "Engine", "Track", "keyed_state", "body_for_object", "damping_ratio"]

CONTACT_TIMECONST_STEPS = 4.0
INTEGRATOR = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
GROUND_FRICTION = 0.6
GROUND_RESTITUTION = 0.2
# contype/conaffinity bits: every collider has BIT_SOLID; fragments swap it for BIT_FRAGMENT
# when they must not collide with each other (their hulls touch along every crack).
BIT_SOLID, BIT_FRAGMENT = 1, 2


def damping_ratio(restitution: float) -> float:
    """Damping ratio of a linear contact spring that rebounds at ``restitution`` x the
    approach speed (1 for no rebound)."""
    if restitution <= 0:
        return 1.0
    ln = math.log(min(restitution, 0.999))
    return -ln / math.sqrt(math.pi**2 + ln**2)


@dataclass
class Body:
    """One rigid body for the engine, in SI units.

    ``shape`` is ``("sphere", r)``, ``("box", half_extents)`` or ``("mesh", vertices, faces)``
    in the body frame; ``position`` [m] and ``rotation`` place that frame in the world.
    ``inertia`` (3, 3) [kg m^2] is about the centre of mass ``com`` (body frame, default the
    body origin), in the body frame's axes, or None to let MuJoCo compute it from the shape
    with the body's mass.
    """

    name: str
    owner: str
    static: bool
    shape: tuple
    position: np.ndarray
    rotation: Rotation
    mass: float = 1.0
    inertia: np.ndarray | None = None
    com: np.ndarray | None = None
    friction: float = 0.5
    restitution: float = 0.25
    collides: bool = True
    fragment: bool = False


@dataclass
class Track:
    """A body's baked motion: per frame position (F, 3) [m], quaternion (F, 4) as (w, x, y, z)
    and visibility (F,)."""

    name: str
    owner: str
    positions: np.ndarray
    quaternions: np.ndarray
    visible: np.ndarray
    fragment: bool = False


def _quat_wxyz(rot: Rotation) -> np.ndarray:
    x, y, z, w = rot.as_quat()
    return np.array([w, x, y, z])


def _rot_from_wxyz(q) -> Rotation:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])


def body_for_object(obj: SceneObject, *, collides: bool = True) -> Body:
    """The engine body of a scene object, its shape exact for primitives."""
    if obj.primitive == "sphere":
        shape = ("sphere", float(obj.size[0]))
    elif obj.primitive in ("box", "pane"):
        shape = ("box", np.asarray(obj.size, float) / 2.0)
    else:
        shape = ("mesh", np.asarray(obj.mesh.vertices, float), np.asarray(obj.mesh.faces))
    inertia = com = None
    if obj.mass is not None and obj.primitive is None and obj.mesh.is_volume:
        # trimesh's inertia is about the centre of mass, in the mesh (body) axes.
        com = np.asarray(obj.mesh.center_mass)
        scale = obj.mass / float(obj.mesh.mass) if float(obj.mesh.mass) > 0 else 1.0
        inertia = np.asarray(obj.mesh.moment_inertia) * scale
    return Body(name=obj.name, owner=obj.name, static=obj.role == "static", shape=shape,
                position=np.asarray(obj.position, float), rotation=obj.rotation,
                mass=float(obj.mass or 1.0), inertia=inertia, com=com, friction=obj.friction,
                restitution=obj.restitution, collides=collides)


def keyed_state(obj: SceneObject, t: float, scene: Scene):
    """Position [m], rotation, linear velocity [m/s] and angular velocity [rad/s] (world) of a
    kinematic object at scene time ``t`` [s], following its keys (held before the first)."""
    times = np.array([scene.time(k.frame) for k in obj.keys])
    pos = np.array([k.position for k in obj.keys])
    if len(times) == 1 or t <= times[0]:
        return pos[0], obj.keys[0].rotation, np.zeros(3), np.zeros(3)
    t = min(t, times[-1])
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    t0, t1 = times[i], times[i + 1]
    u = (t - t0) / (t1 - t0)
    if obj.interpolation == "smooth" and len(times) > 2:
        spline = CubicSpline(times, pos, bc_type="natural")
        p, v = spline(t), spline(t, 1)
    else:
        p = pos[i] + u * (pos[i + 1] - pos[i])
        v = (pos[i + 1] - pos[i]) / (t1 - t0)
    r0, r1 = obj.keys[i].rotation, obj.keys[i + 1].rotation
    delta = (r1 * r0.inv()).as_rotvec()
    rot = Rotation.from_rotvec(u * delta) * r0
    return p, rot, v, delta / (t1 - t0)


class Engine:
    """A MuJoCo model of a list of bodies, stepped with the scene's world settings.

    ``dt`` is the physics step [s]; ``iterations`` the constraint-solver iterations.
    """

    def __init__(self, bodies: list[Body], world: World, dt: float):
        self.bodies = {b.name: b for b in bodies}
        self.dt = dt
        spec = mujoco.MjSpec()
        spec.option.timestep = dt
        spec.option.gravity = world.gravity_vector
        spec.option.iterations = int(world.iterations)
        spec.option.integrator = INTEGRATOR
        timeconst = CONTACT_TIMECONST_STEPS * dt
        self._fragment_bits = (BIT_SOLID, BIT_SOLID | BIT_FRAGMENT) if world.fragment_collisions \
            else (BIT_FRAGMENT, BIT_SOLID)
        if world.ground:
            g = spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                        size=[0, 0, 1])
            up = np.zeros(3)
            up[world.up] = 1.0
            g.quat = _quat_wxyz(Rotation.align_vectors([up], [[0, 0, 1]])[0])
            g.pos = up * world.ground_height
            g.friction = [GROUND_FRICTION, 0.005, 0.0001]
            g.solref = [timeconst, damping_ratio(GROUND_RESTITUTION)]
            g.contype, g.conaffinity = BIT_SOLID, BIT_SOLID | BIT_FRAGMENT
        self._geom_names: dict[str, str] = {}
        for b in bodies:
            parent = spec.worldbody
            if b.static:
                frame_pos, frame_quat = b.position, _quat_wxyz(b.rotation)
                target = parent
            else:
                target = parent.add_body(name=b.name, pos=b.position, quat=_quat_wxyz(b.rotation))
                target.add_freejoint(name=b.name + "/free")
                frame_pos, frame_quat = np.zeros(3), np.array([1.0, 0, 0, 0])
                target.mass = b.mass
                if b.inertia is not None and np.all(np.linalg.eigvalsh(b.inertia) > 0):
                    target.explicitinertial = True
                    # ipos must be set: left unset, MuJoCo puts the centre of mass at the
                    # body's position (in its parent frame), not at the body origin.
                    target.ipos = np.zeros(3) if b.com is None else np.asarray(b.com, float)
                    target.iquat = [1.0, 0.0, 0.0, 0.0]
                    i = b.inertia
                    target.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
            gname = b.name + "/geom"
            kwargs = dict(name=gname, pos=frame_pos, quat=frame_quat)
            if b.shape[0] == "sphere":
                geom = target.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                       size=[b.shape[1], 0, 0], **kwargs)
            elif b.shape[0] == "box":
                geom = target.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(b.shape[1]),
                                       **kwargs)
            else:
                mesh = spec.add_mesh(name=b.name + "/mesh")
                mesh.uservert = np.asarray(b.shape[1], float).ravel()
                mesh.userface = np.asarray(b.shape[2], np.int32).ravel()
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
                geom = target.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                                       **kwargs)
            if not b.static and (b.inertia is None or not target.explicitinertial):
                geom.mass = b.mass
            geom.friction = [b.friction, 0.005, 0.0001]
            geom.solref = [timeconst, damping_ratio(b.restitution)]
            # Compiled as colliding even when off for now: MuJoCo builds a mesh's convex hull
            # only for geoms that can collide; collisions are switched off after compiling.
            geom.contype, geom.conaffinity = self._bits(b, True)
            self._geom_names[b.name] = gname
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.geom = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                     for n, g in self._geom_names.items()}
        self.ground_geom = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
                            if world.ground else -1)
        self.qadr, self.dadr, self.body_id = {}, {}, {}
        for b in bodies:
            if b.static:
                continue
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, b.name + "/free")
            self.qadr[b.name] = int(m.jnt_qposadr[j])
            self.dadr[b.name] = int(m.jnt_dofadr[j])
            self.body_id[b.name] = int(m.jnt_bodyid[j])
        self.geom_owner = np.full(m.ngeom, -1, dtype=np.int64)
        self._names = list(self.body_id)
        for k, n in enumerate(self._names):
            self.geom_owner[self.geom[n]] = k
        for b in bodies:
            if not b.collides:
                self.set_collides(b.name, False)
        mujoco.mj_forward(m, self.data)

    def _bits(self, b: Body, on: bool) -> tuple[int, int]:
        if not on:
            return 0, 0
        return self._fragment_bits if b.fragment else (BIT_SOLID, BIT_SOLID | BIT_FRAGMENT)

    def set_collides(self, name: str, on: bool) -> None:
        g = self.geom[name]
        self.model.geom_contype[g], self.model.geom_conaffinity[g] = self._bits(
            self.bodies[name], on)

    def set_state(self, name, position, rotation: Rotation, linvel=None, angvel=None) -> None:
        """Place a free body; ``angvel`` [rad/s] is in the world frame."""
        q, d = self.qadr[name], self.dadr[name]
        self.data.qpos[q:q + 3] = position
        self.data.qpos[q + 3:q + 7] = _quat_wxyz(rotation)
        lin = np.zeros(3) if linvel is None else np.asarray(linvel)
        ang = np.zeros(3) if angvel is None else rotation.inv().apply(angvel)
        self.data.qvel[d:d + 3] = lin
        self.data.qvel[d + 3:d + 6] = ang  # free joints take angular velocity in the body frame

    def position(self, name) -> np.ndarray:
        if name not in self.qadr:
            return np.asarray(self.bodies[name].position, float)
        q = self.qadr[name]
        return self.data.qpos[q:q + 3].copy()

    def quaternion(self, name) -> np.ndarray:
        if name not in self.qadr:
            return _quat_wxyz(self.bodies[name].rotation)
        q = self.qadr[name]
        return self.data.qpos[q + 3:q + 7].copy()

    def rotation(self, name) -> Rotation:
        return _rot_from_wxyz(self.quaternion(name))

    def velocity(self, name) -> np.ndarray:
        """Linear velocity [m/s] of a body's origin, world frame (zero for static ones)."""
        if name not in self.dadr:
            return np.zeros(3)
        d = self.dadr[name]
        return self.data.qvel[d:d + 3].copy()

    def set_velocity(self, name, linvel) -> None:
        d = self.dadr[name]
        self.data.qvel[d:d + 3] = linvel

    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)

    def touching(self, names: list[str]) -> set[str]:
        """Which of the free bodies ``names`` are in contact with a free body not in ``names``
        (used to wake sleeping bodies)."""
        n = self.data.ncon
        if n == 0 or not names:
            return set()
        geoms = np.asarray(self.data.contact.geom)[:n]
        dist = np.asarray(self.data.contact.dist)[:n]
        owner = self.geom_owner[geoms]
        index = {self._names.index(nm) for nm in names}
        out = set()
        for (a, b), dd in zip(owner, dist):
            if dd > 0 or a < 0 or b < 0:
                continue
            if a in index and b not in index:
                out.add(self._names[a])
            elif b in index and a not in index:
                out.add(self._names[b])
        return out


@dataclass
class Release:
    """Bodies woken at scene time ``time`` [s] with given poses and velocities (fragments of a
    broken object), and an impactor whose velocity changes by ``impactor_dv`` [m/s]."""

    time: float
    states: dict[str, tuple]  # name -> (position, rotation, linvel, angvel)
    impactor: str | None = None
    impactor_dv: np.ndarray | None = None
    done: bool = False


@dataclass
class RunResult:
    """What a scene run gives back: tracks by body name, the step time [s] and per-step hooks'
    outputs."""

    tracks: dict[str, Track]
    times: np.ndarray
    released_at: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def run_scene(scene: Scene, bodies: list[Body], *, hidden_until: dict[str, float] | None = None,
              releases: list[Release] | None = None, held: set[str] | None = None,
              on_step: Callable[[Engine, int, float], None] | None = None,
              progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Step the scene from its first to its last frame and record every body at every frame.

    ``held`` names free bodies kept at rest, invisible to collisions, until a
    :class:`Release` wakes them; other dynamic bodies sleep until touched. ``on_step(engine,
    k, t)`` runs after step ``k`` (time ``t`` [s] after it). ``hidden_until`` maps bodies to
    the time [s] they appear (fragments).
    """
    engine = Engine(bodies, scene.world, scene.dt)
    objects = {o.name: o for o in scene.objects}
    releases = sorted(releases or [], key=lambda r: r.time)
    held = set(held or ())
    keyed = {b.name: objects[b.owner] for b in bodies
             if not b.static and b.owner in objects and objects[b.owner].role == "kinematic"
             and b.name == b.owner}
    last_key = {n: scene.time(o.keys[-1].frame) for n, o in keyed.items()}
    sleeping = {b.name for b in bodies if not b.static and b.name not in keyed
                and b.name not in held}
    rest = {b.name: (b.position, b.rotation) for b in bodies if not b.static}
    free = list(engine.qadr)
    nf = scene.n_frames
    pos = {n: np.zeros((nf, 3)) for n in engine.bodies}
    quat = {n: np.zeros((nf, 4)) for n in engine.bodies}
    hidden_until = hidden_until or {}
    result = RunResult(tracks={}, times=np.arange(nf) / scene.fps)

    sub = scene.world.substeps
    total = (nf - 1) * sub
    for k in range(total + 1):
        t = k * scene.dt
        for r in releases:
            # Released on the last step before the touch: a step later a fast impactor is
            # already deep inside thin glass, and MuJoCo would push the pieces out violently.
            if not r.done and t >= r.time - scene.dt - 1e-12:
                r.done = True
                for name, (p, rot, v, w) in r.states.items():
                    engine.set_state(name, p, rot, v, w)
                    engine.set_collides(name, True)
                    held.discard(name)
                    sleeping.discard(name)
                    result.released_at[name] = t
                if r.impactor is not None and r.impactor_dv is not None:
                    if r.impactor in keyed and t < last_key[r.impactor]:
                        result.notes.append(f"{r.impactor} is still on its keys at the contact, "
                                            "so it keeps its keyed motion")
                    elif r.impactor in engine.dadr:
                        engine.set_velocity(r.impactor, engine.velocity(r.impactor)
                                            + r.impactor_dv)
        for name, obj in keyed.items():
            if t < last_key[name] - 1e-12:
                engine.set_state(name, *keyed_state(obj, t, scene))
        for name in held | sleeping:
            engine.set_state(name, *rest[name])
        if k % sub == 0:
            f = k // sub
            for name in engine.bodies:
                pos[name][f] = engine.position(name)
                quat[name][f] = engine.quaternion(name)
            if progress is not None:
                progress(f, nf)
        if k == total:
            break
        engine.step()
        if sleeping:
            woken = engine.touching(sorted(sleeping))
            sleeping -= woken
        if on_step is not None:
            on_step(engine, k, (k + 1) * scene.dt)
    times = result.times
    for name, b in engine.bodies.items():
        appear = hidden_until.get(name, -math.inf)
        visible = times >= appear - 1e-9
        result.tracks[name] = Track(name=name, owner=b.owner, positions=pos[name],
                                    quaternions=quat[name], visible=visible,
                                    fragment=b.fragment)
    result.engine = engine
    return result
