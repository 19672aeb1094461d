"""The whole scene workflow: contacts, fracture at each contact, simulation of the pieces.

:func:`shatter` is what ``glassfrac scene shatter`` runs before baking: every contacted
fracturable object is broken at its contacts (several contacts on one object are several
impacts, in time order) by :func:`glassfrac.mesh.fracture` in the object's own mesh frame;
the fragments are placed where the object was at the contact, held still and out of the
collisions until their contact's time, then released with the object's velocity plus their
fracture velocity (the force falloff). The impactor loses the momentum the fragments gained,
capped so that it never gives more than it had along the normal; everything else is left to
MuJoCo. The scene and its meshes are only read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import jax
import jax.random as jr
import numpy as np

from .._errors import GlassfracError
from ._contacts import Contact, find_contacts, law_from_calibration
from ._file import Scene
from ._simulate import Body, Release, RunResult, Track, body_for_object, run_scene

__all__ = ["Shattered", "BrokenObject", "shatter", "fracture_contacts"]


@dataclass
class BrokenObject:
    """One fractured object: its contacts, the :class:`glassfrac.mesh.Fragments`, which
    contact each fragment belongs to, the factor the fracture velocities were scaled by per
    contact to conserve momentum, and each fragment's body name."""

    name: str
    contacts: list[Contact]
    fragments: Any
    contact_of: np.ndarray
    velocity_scale: dict[int, float]
    body_names: list[str]
    overrides: dict[str, Any]


@dataclass
class Shattered:
    """A shattered scene: contacts, broken objects, the simulation's tracks (every body at
    every frame), the seed and diagnostics (momenta [kg m/s] exchanged at each contact)."""

    scene: Scene
    contacts: list[Contact]
    broken: list[BrokenObject]
    run: RunResult | None
    seed: int
    calibration: str | None
    momentum: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def tracks(self) -> dict[str, Track]:
        return {} if self.run is None else self.run.tracks


def _check_overrides(scene: Scene, contacts: list[Contact]) -> None:
    ids = {c.id for c in contacts}
    for cid in scene.overrides:
        if cid not in ids:
            line = scene.override_lines.get(cid, 0)
            where = f"{scene.path}:{line}" if scene.path is not None else "scene"
            raise GlassfracError(
                f"{where}: overrides for contact {cid}, but the scene has "
                f"{len(contacts)} contact(s) (ids {sorted(ids) or 'none'}); run "
                "`glassfrac scene contacts` to see them")


def fracture_contacts(scene: Scene, contacts: list[Contact], *, key: jax.Array,
                      calibration: Any = None, overrides: dict[int, dict] | None = None,
                      progress: Callable[[str], None] | None = None) -> list[BrokenObject]:
    """Fracture every contacted object at its contacts (in its mesh frame).

    ``overrides`` maps contact ids to pattern parameters (the scene's own overrides are used
    when None).
    """
    from ..mesh import Impact, fracture
    from ..params import Impactor, pattern_params

    overrides = scene.overrides if overrides is None else overrides
    law = law_from_calibration(calibration)
    by_target: dict[str, list[Contact]] = {}
    for c in contacts:
        by_target.setdefault(c.target, []).append(c)
    broken = []
    keys = jr.split(key, max(len(by_target), 1))
    for (name, cs), k in zip(sorted(by_target.items()), keys):
        obj = scene.object(name)
        impacts = [Impact(c.local_point(), c.local_velocity(), mass=c.impactor_mass,
                          diameter=c.impactor_diameter) for c in cs]
        per_contact = [dict(overrides.get(c.id, {})) for c in cs]
        if progress:
            progress(f"fracturing {name} at contact(s) {[c.id for c in cs]}")
        try:
            if len(cs) == 1:
                frags = fracture(obj.mesh, impacts[0], material=obj.material,
                                 calibration=calibration, key=k, **per_contact[0])
            else:
                # One set of controls per impact, so each contact keeps its own overrides.
                ext = np.sort(obj.mesh.extents)[::-1]
                kp, k = jr.split(k)
                params = [
                    pattern_params(obj.material, c.thickness, c.normal_speed,
                                   pane_size=(float(ext[0]), float(ext[1])),
                                   impactor=Impactor(mass=c.impactor_mass,
                                                     diameter=c.impactor_diameter),
                                   law=law, key=kk, **ov)
                    for c, ov, kk in zip(cs, per_contact, jr.split(kp, len(cs)))
                ]
                frags = fracture(obj.mesh, impacts, material=obj.material, params=params,
                                 calibration=calibration, key=k)
        except GlassfracError as e:
            raise GlassfracError(f"object {name!r} (line {obj.line}): fracture failed: {e}") \
                from None
        points = np.array([c.local_point() for c in cs])
        centroids = np.array([f.centroid for f in frags.fragments])
        d = np.linalg.norm(centroids[:, None, :] - points[None, :, :], axis=2)
        contact_of = np.array([cs[i].id for i in np.argmin(d, axis=1)])
        broken.append(BrokenObject(name=name, contacts=cs, fragments=frags,
                                   contact_of=contact_of, velocity_scale={},
                                   body_names=[f"{name}/{f.name}" for f in frags.fragments],
                                   overrides={c.id: per_contact[i] for i, c in enumerate(cs)}))
    return broken


def shatter(scene: Scene, *, seed: int = 0, calibration: Any = None,
            overrides: dict[int, dict] | None = None, contacts: list[Contact] | None = None,
            progress: Callable[[str], None] | None = None) -> Shattered:
    """Contacts, fracture and rigid-body simulation of a scene; nothing is written.

    Args:
        scene: a loaded scene (:func:`load_scene`).
        seed: seed of the JAX key for the radial counts and crack patterns.
        calibration: calibration file path or object (the star-crack law), or None.
        overrides: pattern parameters by contact id (default: the scene's ``overrides``).
        contacts: contacts already found (else found here).
        progress: called with one-line progress messages.
    """
    import time

    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if contacts is None:
        say("finding contacts")
        contacts = find_contacts(scene, calibration=calibration)
    timings["contacts"] = time.perf_counter() - t0
    ov = scene.overrides if overrides is None else overrides
    if overrides is None:
        _check_overrides(scene, contacts)
    cal_name = None if calibration is None else str(getattr(calibration, "path", calibration))
    if not contacts:
        say("no contacts: nothing breaks")
    t0 = time.perf_counter()
    broken = fracture_contacts(scene, contacts, key=jr.PRNGKey(seed), calibration=calibration,
                               overrides=ov, progress=say) if contacts else []
    timings["fracture"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    broken_names = {b.name for b in broken}
    bodies: list[Body] = []
    held: set[str] = set()
    for o in scene.objects:
        # A broken object stays in the run as a ghost that follows its own motion, so its
        # baked track (visible until the contact) comes from the same simulation.
        b = body_for_object(o, collides=o.name not in broken_names)
        if o.name in broken_names or (o.fracturable and o.role == "static"):
            b.static = False
            if o.role != "kinematic":
                held.add(o.name)
        bodies.append(b)
    releases: list[Release] = []
    hidden_until: dict[str, float] = {}
    momentum = []
    masses = {o.name: o.mass for o in scene.objects}
    for br in broken:
        obj = scene.object(br.name)
        for c in br.contacts:
            sel = [i for i, cid in enumerate(br.contact_of) if cid == c.id]
            frs = [br.fragments.fragments[i] for i in sel]
            p_frag = sum((f.mass * c.target_rotation.apply(f.velocity) for f in frs), np.zeros(3))
            inward = -c.normal
            p_in = float(np.dot(p_frag, inward))
            free_impactor = c.other != "ground" and scene.object(c.other).role != "static"
            available = c.impactor_mass * c.normal_speed
            scale = 1.0
            if free_impactor and p_in > 0:
                # The fracture velocities are the impact velocity scaled by the falloff, so the
                # hit fragment leaves at the impact speed. Momentum caps that: at most the
                # perfectly inelastic share, where the impactor and the hit fragment leave
                # together: s V = V - s p_in / m  ->  s = m V / (m V + p_in).
                scale = min(1.0, available / (available + p_in))
            br.velocity_scale[c.id] = scale
            states = {}
            for i, f in zip(sel, frs):
                name = br.body_names[i]
                pos = c.target_position + c.target_rotation.apply(f.centroid)
                vel = c.target_velocity + scale * c.target_rotation.apply(f.velocity)
                states[name] = (pos, c.target_rotation, vel, np.zeros(3))
                hidden_until[name] = c.time
            dv = -scale * p_frag / masses[c.other] if free_impactor else None
            releases.append(Release(time=c.time, states=states,
                                    impactor=c.other if free_impactor else None,
                                    impactor_dv=dv))
            momentum.append({"contact": c.id, "fragments": len(frs),
                             "fragment_momentum_kg_m_s": [float(x) for x in scale * p_frag],
                             "impactor_momentum_kg_m_s": available if free_impactor else None,
                             "velocity_scale": scale})
        for f, name in zip(br.fragments.fragments, br.body_names):
            verts = np.asarray(f.mesh.vertices) - f.centroid
            bodies.append(Body(
                name=name, owner=br.name, static=False,
                shape=("mesh", verts, np.asarray(f.mesh.faces)),
                position=obj.position + obj.rotation.apply(f.centroid), rotation=obj.rotation,
                mass=float(f.mass), inertia=np.asarray(f.inertia, float), friction=obj.friction,
                restitution=obj.restitution, collides=False, fragment=True))
            held.add(name)

    nf = scene.n_frames

    def frame_progress(f, n):
        if f % 24 == 0 or f == n - 1:
            say(f"simulating frame {scene.frame_start + f}/{scene.frame_end}")

    say(f"simulating {len(bodies)} bodies, {nf} frames x {scene.world.substeps} substeps")
    run = run_scene(scene, bodies, hidden_until=hidden_until, releases=releases, held=held,
                    progress=frame_progress)
    first_break = {b.name: min(c.time for c in b.contacts) for b in broken}
    for name, t_break in first_break.items():
        tr = run.tracks[name]
        tr.visible = tr.visible & (run.times < t_break - 1e-9)
    timings["simulate"] = time.perf_counter() - t0
    return Shattered(scene=scene, contacts=contacts, broken=broken, run=run, seed=seed,
                     calibration=cal_name, momentum=momentum, timings=timings)
