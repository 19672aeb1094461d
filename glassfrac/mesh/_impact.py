"""Where and how the glass is hit: the :class:`Impact` record and its placement on a mesh.

An impact is a point on the mesh surface [m], the impactor's velocity [m/s] and optionally
its mass [kg] and diameter [m]. :func:`locate` finds the surface point (snapping a point that
is a little off the surface, with a warning, and refusing one that is far off), the outward
surface normal there, and the normal speed that drives the crack law; it refuses impacts that
only graze the surface.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import trimesh

from .._errors import GlassfracError
from ..materials import GlassfracWarning

__all__ = ["Impact", "Contact", "locate", "SNAP_TOLERANCE", "MIN_NORMAL_FRACTION"]

# A point closer than this fraction of the mesh's bounding-box diagonal is snapped onto the
# surface (with a warning above float noise); farther is an error. 1% lets a scene's contact
# point, found between frames, land on the glass without letting a wrong frame through.
SNAP_TOLERANCE = 0.01
# Below this fraction of the speed along the surface normal the impact grazes the glass: the
# crack law has no normal speed to work with (about 3 degrees from tangent).
MIN_NORMAL_FRACTION = 0.05


@dataclasses.dataclass(frozen=True)
class Impact:
    """One hit: ``point`` (3,) [m] on the mesh surface, ``velocity`` (3,) [m/s] of the
    impactor, and optionally its ``mass`` [kg] and ``diameter`` [m] (physics defaults of a
    baseball otherwise)."""

    point: np.ndarray
    velocity: np.ndarray
    mass: float | None = None
    diameter: float | None = None

    def __post_init__(self):
        for name in ("point", "velocity"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise GlassfracError(
                    f"Impact: {name} must be 3 finite numbers (x, y, z), got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, value)
        if not np.linalg.norm(self.velocity) > 0:
            raise GlassfracError(
                "Impact: velocity is zero; give the impactor's velocity [m/s] at contact"
            )
        for name in ("mass", "diameter"):
            value = getattr(self, name)
            if value is not None:
                if not (np.isfinite(value) and value > 0):
                    raise GlassfracError(f"Impact: {name} must be > 0, got {value!r}")
                object.__setattr__(self, name, float(value))

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.velocity))


@dataclasses.dataclass(frozen=True)
class Contact:
    """An impact placed on a mesh: the snapped ``point``, outward ``normal`` of the face hit,
    that face's index, the normal speed [m/s], and how far the given point was moved [m]."""

    impact: Impact
    point: np.ndarray
    normal: np.ndarray
    face: int
    normal_speed: float
    snapped: float


def locate(mesh: trimesh.Trimesh, impact: Impact, *, tolerance: float | None = None) -> Contact:
    """Put ``impact`` on the surface of ``mesh``.

    Args:
        mesh: watertight glass mesh [m].
        impact: the hit.
        tolerance: largest distance [m] a point may be snapped onto the surface; default
            :data:`SNAP_TOLERANCE` of the bounding-box diagonal.
    """
    diag = float(np.linalg.norm(mesh.extents))
    tol = SNAP_TOLERANCE * diag if tolerance is None else float(tolerance)
    closest, distance, face = trimesh.proximity.closest_point(mesh, impact.point[None])
    distance, face, point = float(distance[0]), int(face[0]), closest[0]
    if distance > tol:
        raise GlassfracError(
            f"impact point {impact.point.tolist()} is {distance:.4g} m off the mesh surface "
            f"(at most {tol:.4g} m can be snapped); give a point on the glass, e.g. "
            f"{np.round(point, 6).tolist()}"
        )
    if distance > 1e-9 * max(diag, 1.0):
        warnings.warn(
            f"impact point {impact.point.tolist()} is {distance:.3g} m off the surface; snapped "
            f"to {np.round(point, 9).tolist()}",
            GlassfracWarning,
            stacklevel=3,
        )
    normal = np.asarray(mesh.face_normals[face], dtype=float)
    v = impact.velocity
    vn = float(np.dot(v, normal))
    if abs(vn) < MIN_NORMAL_FRACTION * impact.speed:
        angle = np.degrees(np.arcsin(min(1.0, abs(vn) / impact.speed)))
        raise GlassfracError(
            f"impact velocity {v.tolist()} m/s is tangent to the surface (only {angle:.2g} deg "
            f"from it, normal {np.round(normal, 4).tolist()}); glass breaks from the normal "
            f"component, so give a velocity pointing into the glass"
        )
    if vn > 0:
        # Along the outward normal: the impactor leaves the glass (a mirrored velocity would
        # break it the same way, which hides the sign error).
        raise GlassfracError(
            f"impact velocity {v.tolist()} m/s points out of the glass (the face hit faces "
            f"{(np.round(normal, 4) + 0.0).tolist()}); give a velocity pointing into it, e.g. "
            f"{(np.round(-v, 6) + 0.0).tolist()}"
        )
    return Contact(impact, point, normal, face, abs(vn), distance)
