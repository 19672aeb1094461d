"""The crack-pattern generator: radial cracks, branches and concentric rings, in JAX.

The process (DESIGN.md, steps 3-4; thesis chapter III):

1. ``n_radial`` cracks leave the impact at nearly uniform angles (a random phase and a jitter
   of up to a quarter of the spacing, so never exactly regular).
2. Each crack grows point by point: its direction turns by ``curviness * N(0, 1)`` per step,
   it advances by ``step``, and each emitted point is jittered sideways by
   ``jaggedness * step * N(0, 1)``. It stops where it leaves the outline or passes the
   terminating distance; its last segment is clipped there, so it ends exactly on the edge.
3. After each step a crack of depth ``d`` branches with probability ``p**(2**d)``: it ends, and
   two cracks of depth ``d + 1`` start at that point, ``branch_angle`` apart around its
   direction (the thesis's recursive p -> p^2).
4. Concentric cracks come after the radials: ring ``i`` at radius ``r0 g**i`` (with a small
   log-normal ``ring_spread``) is made of arcs between the neighbouring cracks where they cross
   that radius; each arc exists with probability ``ring_completeness`` and has its own
   curviness (a bridge that keeps its ends on the cracks) and jaggedness.

Everything runs with fixed capacities (:class:`Capacity`) and masks, so one compiled function
serves every parameter value of a given size and ``jax.vmap`` runs thousands of patterns at
once. Capacity is chosen from the parameters (rounded up to shared sizes); when a draw
overflows it anyway, :func:`generate` retries with more room and, failing that, flags the
result, never dropping cracks silently.

Several impacts (:func:`generate` with a list of parameters) are generated in time order; the
cracks of a later impact stop where they meet the cracks of an earlier one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np

from .._errors import GlassfracError
from ..params import PatternParams
from ._pattern import Crack, CrackPattern, rectangle

__all__ = ["Capacity", "RawPattern", "generate", "generate_raw", "check_outline"]

# Cracks overshoot their end (the outline, or the crack they stop on) by this much before the
# exact clip, so that the network is closed when it is noded (float32 ends sit a few
# 1e-8 m off the line they end on otherwise) [m].
_OVERSHOOT = 1e-5


class Capacity(eqx.Module):
    """Fixed sizes of the generator's arrays (all static: a new size compiles anew).

    Attributes:
        max_radials: room for radial cracks (``n_radial`` must not exceed it).
        max_steps: points per crack after the first.
        branch_slots: room for cracks at depth 1, 2, ... (its length is the deepest level).
        max_rings: room for rings (``n_rings`` must not exceed it).
        arc_points: points per ring arc (long arcs get coarser spacing, never cut short).
    """

    max_radials: int = eqx.field(static=True, default=32)
    max_steps: int = eqx.field(static=True, default=64)
    branch_slots: tuple[int, ...] = eqx.field(static=True, default=(64, 32, 16))
    max_rings: int = eqx.field(static=True, default=16)
    arc_points: int = eqx.field(static=True, default=16)

    @property
    def total_cracks(self) -> int:
        return self.max_radials + sum(self.branch_slots)

    def grown(self) -> "Capacity":
        """Twice the room for branches and steps (after an overflow)."""
        return Capacity(
            max_radials=self.max_radials,
            max_steps=self.max_steps * 2,
            branch_slots=tuple(2 * s for s in self.branch_slots) + (self.branch_slots[-1],),
            max_rings=self.max_rings,
            arc_points=self.arc_points,
        )

    @classmethod
    def for_params(cls, params: PatternParams, outline: np.ndarray) -> "Capacity":
        """Room for a pattern with these (concrete) parameters on ``outline``.

        Sizes are rounded up to powers of two so that nearby parameters share a compiled
        function. Branch slots follow the expected number of cracks at each depth (the closed
        form of :mod:`glassfrac.pattern.stats`) with a wide margin.
        """
        p = params
        impact = np.asarray([float(p.impact[0]), float(p.impact[1])])
        reach = float(np.max(np.linalg.norm(np.asarray(outline) - impact, axis=1)))
        if bool(p.terminate):
            reach = min(reach, float(p.terminate_distance))
        step = float(p.step)
        steps = _pow2(int(math.ceil(reach / step * 1.25)) + 8, 16)
        n = int(p.n_radial)
        q = float(p.branch_prob)
        slots = []
        alive = float(max(n, 1))  # expected lineages entering depth d
        d = 0
        while d < 10:
            qd = q ** (2.0**d)
            p_branch = 1.0 - (1.0 - qd) ** steps
            entering = 2.0 * alive * p_branch  # expected cracks at depth d + 1
            if entering < 1e-3 and d >= 1:
                break
            want = entering + 6.0 * math.sqrt(entering + 1.0) + 4.0
            slots.append(min(_pow2(int(math.ceil(want)), 8), 8192))
            alive = entering
            d += 1
        if not slots:
            slots = [8]
        rings = _pow2(max(int(p.n_rings), 1), 4)
        # Arcs between neighbours are about 2 pi r / n long; give them room for 3 steps more.
        widest = max(n, 1)
        r_max = min(reach, float(p.ring_radius) * float(p.ring_growth) ** max(int(p.n_rings) - 1, 0))
        arc_len = 2 * math.pi * r_max / widest
        arc_points = min(_pow2(int(math.ceil(arc_len / float(p.ring_step))) + 4, 8), 64)
        return cls(
            max_radials=_pow2(max(n, 1), 8),
            max_steps=steps,
            branch_slots=tuple(slots),
            max_rings=rings,
            arc_points=arc_points,
        )

    def union(self, other: "Capacity") -> "Capacity":
        """Room for both (for batches of differing parameters)."""
        n = max(len(self.branch_slots), len(other.branch_slots))
        a = self.branch_slots + (0,) * (n - len(self.branch_slots))
        b = other.branch_slots + (0,) * (n - len(other.branch_slots))
        return Capacity(
            max_radials=max(self.max_radials, other.max_radials),
            max_steps=max(self.max_steps, other.max_steps),
            branch_slots=tuple(max(x, y) for x, y in zip(a, b)),
            max_rings=max(self.max_rings, other.max_rings),
            arc_points=max(self.arc_points, other.arc_points),
        )


def _pow2(n: int, minimum: int) -> int:
    return max(minimum, 1 << max(int(n) - 1, 0).bit_length())


class RawPattern(eqx.Module):
    """The generator's fixed-capacity output for one impact (JAX arrays).

    Cracks (radial then each branch depth, ``N = capacity.total_cracks``):
        points (N, S+1, 2), npts (N,), active (N,), depth (N,), parent (N,) index into the
        same arrays (-1 for radials), end (N,) 0 branched / still growing, 1 outline,
        2 terminating distance.
    Rings: ring_radius (M,), ring_present (M,), arcs (M, N, P, 2), arc_npts (M, N),
        arc_valid (M, N).
    overflow: () bool, True if some crack or branch did not fit.
    """

    points: jax.Array
    npts: jax.Array
    active: jax.Array
    depth: jax.Array
    parent: jax.Array
    end: jax.Array
    ring_radius: jax.Array
    ring_present: jax.Array
    arcs: jax.Array
    arc_npts: jax.Array
    arc_valid: jax.Array
    overflow: jax.Array


class _Cracks(NamedTuple):
    points: jax.Array
    npts: jax.Array
    active: jax.Array
    depth: jax.Array
    parent: jax.Array
    end: jax.Array
    overflow: jax.Array


# --- geometry helpers (JAX) ---------------------------------------------------------------


def _inside(pt, outline):
    """Even-odd point-in-polygon test for a simple polygon (E, 2)."""
    a = outline
    b = jnp.roll(outline, -1, axis=0)
    crosses = (a[:, 1] > pt[1]) != (b[:, 1] > pt[1])
    denom = jnp.where(crosses, b[:, 1] - a[:, 1], 1.0)
    x_at = a[:, 0] + (pt[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / denom
    return jnp.sum(crosses & (pt[0] < x_at)) % 2 == 1


def _edge_hit(p0, p1, outline):
    """Smallest t in (0, 1] where the segment p0 -> p1 meets the outline (inf if none)."""
    a = outline
    e = jnp.roll(outline, -1, axis=0) - a
    d = p1 - p0
    denom = d[0] * e[:, 1] - d[1] * e[:, 0]
    w = a - p0
    safe = jnp.where(jnp.abs(denom) > 0, denom, 1.0)
    t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / safe
    u = (w[:, 0] * d[1] - w[:, 1] * d[0]) / safe
    ok = (jnp.abs(denom) > 0) & (t > 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return jnp.min(jnp.where(ok, t, jnp.inf))


def _circle_exit(p0, p1, centre, radius):
    """The t in [0, 1] where p0 -> p1 leaves the disc of ``radius`` (inf if it does not)."""
    d = p1 - p0
    f = p0 - centre
    a = jnp.maximum(d @ d, 1e-30)
    b = 2.0 * (f @ d)
    c = f @ f - radius**2
    disc = b * b - 4 * a * c
    t = (-b + jnp.sqrt(jnp.maximum(disc, 0.0))) / (2 * a)
    ok = jnp.isfinite(radius) & (disc >= 0) & (t >= 0) & (t <= 1) & (c <= 0)
    return jnp.where(ok, t, jnp.inf)


# --- stage 1: radial and branch cracks -----------------------------------------------------


def _grow_one(start, theta0, alive0, q, key, p: PatternParams, outline, extent, *,
              can_branch: bool, steps: int):
    """Grow one crack for up to ``steps`` steps; returns its points and how it ended."""
    k1, k2, k3 = jr.split(key, 3)
    z_turn = jr.normal(k1, (steps,))
    z_jag = jr.normal(k2, (steps,))
    u_branch = jr.uniform(k3, (steps,))
    centre = jnp.asarray(p.impact, dtype=start.dtype)

    def body(state, inputs):
        pos, prev, theta, alive, end, branched, b_theta, overflow = state
        zt, zj, ub = inputs
        theta_new = theta + p.curviness * zt
        heading = jnp.stack([jnp.cos(theta_new), jnp.sin(theta_new)])
        normal = jnp.stack([-heading[1], heading[0]])
        pos_new = pos + p.step * heading
        pt = pos_new + p.jaggedness * p.step * zj * normal
        t_edge = _edge_hit(prev, pt, outline)
        t_hit = jnp.minimum(t_edge, _circle_exit(prev, pt, centre, extent))
        stops = t_hit <= 1.0
        clipped = prev + jnp.minimum(t_hit, 1.0) * (pt - prev)
        emitted = jnp.where(stops, clipped, pt)
        will_branch = (~stops) & (ub < q)
        new_end = jnp.where(stops, jnp.where(t_edge <= t_hit, 1, 2), end)
        overflow = overflow | (alive & will_branch & (not can_branch))
        do_branch = alive & will_branch & can_branch
        still = alive & ~stops & ~do_branch
        state = (
            jnp.where(alive, pos_new, pos),
            jnp.where(alive, emitted, prev),
            jnp.where(alive, theta_new, theta),
            still,
            jnp.where(alive, new_end, end),
            branched | do_branch,
            jnp.where(do_branch, theta_new, b_theta),
            overflow,
        )
        return state, (emitted, alive)

    init = (start, start, theta0, alive0, jnp.int32(0), jnp.bool_(False), theta0, jnp.bool_(False))
    (pos, last, theta, alive, end, branched, b_theta, overflow), (pts, valid) = jax.lax.scan(
        body, init, (z_turn, z_jag, u_branch)
    )
    points = jnp.concatenate([start[None], pts], axis=0)
    npts = jnp.where(alive0, 1 + jnp.sum(valid), 0)
    overflow = overflow | alive  # still growing after the last step
    return points, npts, end, branched, last, b_theta, overflow


def _crack_stage(p: PatternParams, key, outline, cap: Capacity) -> _Cracks:
    dtype = outline.dtype
    extent = jnp.where(jnp.asarray(p.terminate), jnp.asarray(p.terminate_distance, dtype), jnp.inf)
    centre = jnp.asarray(p.impact, dtype=dtype)
    k_phase, k_jit, k_levels = jr.split(key, 3)
    n = jnp.asarray(p.n_radial)
    slots = jnp.arange(cap.max_radials)
    spacing = 2 * jnp.pi / jnp.maximum(n, 1)
    phase = jr.uniform(k_phase, (), dtype, 0, 2 * jnp.pi)
    jitter = jr.uniform(k_jit, (cap.max_radials,), dtype, -0.25, 0.25) * spacing
    theta = phase + slots * spacing + jitter
    starts = jnp.broadcast_to(centre, (cap.max_radials, 2))
    active = slots < n
    overflow = jnp.asarray(n > cap.max_radials)

    levels = (cap.max_radials,) + tuple(cap.branch_slots)
    level_keys = jr.split(k_levels, len(levels))

    out_points, out_npts, out_active, out_depth, out_parent, out_end = [], [], [], [], [], []
    offset = 0
    parents = -jnp.ones(cap.max_radials, jnp.int32)
    for d, size in enumerate(levels):
        q = jnp.asarray(p.branch_prob, dtype) ** (2.0**d)
        can_branch = d + 1 < len(levels)
        keys = jr.split(level_keys[d], size)
        grow = jax.vmap(
            functools.partial(_grow_one, can_branch=can_branch, steps=cap.max_steps),
            in_axes=(0, 0, 0, None, 0, None, None, None),
        )
        pts, npts, end, branched, last, b_theta, ovf = grow(
            starts, theta, active, q, keys, p, outline, extent
        )
        branched = branched & active
        overflow = overflow | jnp.any(ovf & active)
        out_points.append(pts)
        out_npts.append(npts)
        out_active.append(active)
        out_depth.append(jnp.full(size, d, jnp.int32))
        out_parent.append(parents)
        out_end.append(jnp.where(branched, 0, end))
        if not can_branch:
            break
        child_size = levels[d + 1]
        idx = jnp.cumsum(branched) - 1
        count = 2 * jnp.sum(branched)
        overflow = overflow | (count > child_size)
        half = p.branch_angle / 2.0
        slot_a = jnp.where(branched, 2 * idx, child_size)
        slot_b = jnp.where(branched, 2 * idx + 1, child_size)
        starts = (
            jnp.zeros((child_size, 2), dtype)
            .at[slot_a].set(last, mode="drop")
            .at[slot_b].set(last, mode="drop")
        )
        theta = (
            jnp.zeros(child_size, dtype)
            .at[slot_a].set(b_theta - half, mode="drop")
            .at[slot_b].set(b_theta + half, mode="drop")
        )
        parent_ids = offset + jnp.arange(size, dtype=jnp.int32)
        parents = (
            -jnp.ones(child_size, jnp.int32)
            .at[slot_a].set(parent_ids, mode="drop")
            .at[slot_b].set(parent_ids, mode="drop")
        )
        active = jnp.arange(child_size) < count
        offset += size

    return _Cracks(
        points=jnp.concatenate(out_points),
        npts=jnp.concatenate(out_npts),
        active=jnp.concatenate(out_active),
        depth=jnp.concatenate(out_depth),
        parent=jnp.concatenate(out_parent),
        end=jnp.concatenate(out_end),
        overflow=overflow,
    )


# --- stage 2: concentric rings -------------------------------------------------------------


def _first_crossing(points, npts, active, centre, radius):
    """Where a crack first crosses the circle outwards: (found, point, angle)."""
    p0, p1 = points[:-1], points[1:]
    r0 = jnp.linalg.norm(p0 - centre, axis=1)
    r1 = jnp.linalg.norm(p1 - centre, axis=1)
    seg_ok = jnp.arange(points.shape[0] - 1) < (npts - 1)
    cross = seg_ok & (r0 < radius) & (r1 >= radius)
    i = jnp.argmax(cross)
    found = active & jnp.any(cross)
    t = _circle_exit(p0[i], p1[i], centre, radius)
    t = jnp.where(jnp.isfinite(t), t, 1.0)
    pt = p0[i] + t * (p1[i] - p0[i])
    rel = pt - centre
    return found, pt, jnp.arctan2(rel[1], rel[0])


def _ring(radius, present, key, cracks: _Cracks, p: PatternParams, arc_points: int):
    dtype = cracks.points.dtype
    centre = jnp.asarray(p.impact, dtype=dtype)
    found, pts, ang = jax.vmap(_first_crossing, in_axes=(0, 0, 0, None, None))(
        cracks.points, cracks.npts, cracks.active, centre, radius
    )
    n_cracks = found.shape[0]
    order = jnp.argsort(jnp.where(found, ang, jnp.inf))
    m = jnp.sum(found)
    a_sorted = ang[order]
    p_sorted = pts[order]
    j = jnp.arange(n_cracks)
    nxt = jnp.where(j + 1 < m, j + 1, 0)
    a0 = a_sorted
    a1 = jnp.where(j + 1 < m, a_sorted[nxt], a_sorted[0] + 2 * jnp.pi)
    span = jnp.where(m == 1, 2 * jnp.pi, a1 - a0)
    start = p_sorted
    end = p_sorted[nxt]

    k_keep, k_curv, k_jag = jr.split(key, 3)
    keep = jr.uniform(k_keep, (n_cracks,)) < p.ring_completeness
    valid = present & (j < m) & keep

    n_pts = jnp.clip(jnp.ceil(radius * span / p.ring_step).astype(jnp.int32) + 1, 2, arc_points)
    i = jnp.arange(arc_points)
    t = jnp.minimum(i[None, :], n_pts[:, None] - 1) / (n_pts[:, None] - 1)
    # Curviness: the arc's heading wanders like a radial crack's; integrated, that is a random
    # walk of the radius, turned into a bridge so that both ends stay on their cracks.
    z = jr.normal(k_curv, (n_cracks, arc_points))
    slope = jnp.cumsum(p.ring_curviness * z, axis=1)
    dr = jnp.cumsum(p.ring_step * slope, axis=1)
    last = jnp.take_along_axis(dr, (n_pts - 1)[:, None], axis=1)
    dr = dr - dr[:, :1] - t * (last - dr[:, :1])
    jag = p.ring_jaggedness * p.ring_step * jr.normal(k_jag, (n_cracks, arc_points))
    interior = (i[None, :] > 0) & (i[None, :] < n_pts[:, None] - 1)
    rr = radius + dr + jnp.where(interior, jag, 0.0)
    theta = a0[:, None] + t * span[:, None]
    arc = centre + rr[..., None] * jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)
    arc = arc.at[:, 0].set(start)
    is_end = i[None, :] >= n_pts[:, None] - 1
    arc = jnp.where(is_end[..., None], end[:, None, :], arc)
    return arc, jnp.where(valid, n_pts, 0), valid


def _ring_stage(p: PatternParams, key, cracks: _Cracks, cap: Capacity):
    dtype = cracks.points.dtype
    k_spread, k_rings = jr.split(key)
    k = jnp.arange(cap.max_rings)
    spread = jnp.exp(p.ring_spread * jr.normal(k_spread, (cap.max_rings,), dtype))
    radius = p.ring_radius * jnp.asarray(p.ring_growth, dtype) ** k * spread
    extent = jnp.where(jnp.asarray(p.terminate), jnp.asarray(p.terminate_distance, dtype), jnp.inf)
    present = (k < p.n_rings) & (radius <= extent)
    keys = jr.split(k_rings, cap.max_rings)
    arcs, arc_npts, arc_valid = jax.vmap(_ring, in_axes=(0, 0, 0, None, None, None))(
        radius, present, keys, cracks, p, cap.arc_points
    )
    overflow = jnp.asarray(p.n_rings > cap.max_rings)
    return radius, present, arcs, arc_npts, arc_valid, overflow


def _to_raw(cracks: _Cracks, rings) -> RawPattern:
    radius, present, arcs, arc_npts, arc_valid, ring_overflow = rings
    return RawPattern(
        points=cracks.points,
        npts=cracks.npts,
        active=cracks.active,
        depth=cracks.depth,
        parent=cracks.parent,
        end=cracks.end,
        ring_radius=radius,
        ring_present=present,
        arcs=arcs,
        arc_npts=arc_npts,
        arc_valid=arc_valid,
        overflow=cracks.overflow | ring_overflow,
    )


def _prepare(params: PatternParams, outline) -> PatternParams:
    """The controls as arrays of the working dtype, so one compile serves all their values."""
    dtype = outline.dtype
    changes = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if f.name in ("n_radial", "n_rings"):
            changes[f.name] = jnp.asarray(value, jnp.int32)
        elif f.name == "terminate":
            changes[f.name] = jnp.asarray(value, bool)
        else:
            changes[f.name] = jnp.asarray(value, dtype)
    return dataclasses.replace(params, **changes)


@functools.partial(jax.jit, static_argnames=("capacity",))
def _generate_raw_jit(params, key, outline, capacity):
    k_cracks, k_rings = jr.split(key)
    cracks = _crack_stage(params, k_cracks, outline, capacity)
    return _to_raw(cracks, _ring_stage(params, k_rings, cracks, capacity))


@functools.partial(jax.jit, static_argnames=("capacity",))
def _crack_stage_jit(params, key, outline, capacity):
    return _crack_stage(params, jr.split(key)[0], outline, capacity)


@functools.partial(jax.jit, static_argnames=("capacity",))
def _ring_stage_jit(params, key, cracks, capacity):
    return _to_raw(cracks, _ring_stage(params, jr.split(key)[1], cracks, capacity))


def generate_raw(params: PatternParams, key: jax.Array, outline=None,
                 capacity: Capacity | None = None) -> RawPattern:
    """One impact's pattern as fixed-capacity arrays (jit-compiled; ``jax.vmap`` over ``key``
    or over a batch of params works).

    Args:
        params: the impact's controls (array fields may be traced).
        key: PRNG key.
        outline: (E, 2) simple polygon of the pane [m]; default a 1 m square.
        capacity: array sizes; default :meth:`Capacity.for_params` (needs concrete params).
    """
    outline = _outline_array(outline)
    if capacity is None:
        capacity = Capacity.for_params(params, np.asarray(outline))
    return _generate_raw_jit(_prepare(params, outline), key, outline, capacity)


def _outline_array(outline):
    if outline is None:
        outline = rectangle(1.0, 1.0)
    return jnp.asarray(np.asarray(outline, dtype=float), dtype=jnp.result_type(float))


# --- checks ---------------------------------------------------------------------------------


def check_outline(outline) -> np.ndarray:
    """A validated (E, 2) outline: a simple polygon with non-zero area, counter-clockwise."""
    import shapely

    arr = np.asarray(outline, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 3:
        raise GlassfracError(
            f"pane outline: expected at least 3 points of shape (n, 2), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise GlassfracError("pane outline: points must be finite numbers")
    poly = shapely.Polygon(arr)
    if not poly.is_valid or poly.area <= 0:
        reason = shapely.is_valid_reason(poly)
        raise GlassfracError(
            f"pane outline is not a simple polygon ({reason}); give its corners in order "
            "around the pane without the edges crossing"
        )
    if not poly.exterior.is_ccw:
        arr = arr[::-1].copy()
    return arr


def _check_params(params: PatternParams, outline: np.ndarray, index: int) -> None:
    import shapely

    x, y = float(params.impact[0]), float(params.impact[1])
    poly = shapely.Polygon(outline)
    if not poly.contains(shapely.Point(x, y)):
        xmin, ymin, xmax, ymax = poly.bounds
        raise GlassfracError(
            f"impact {index} at ({x:g}, {y:g}) m is outside the pane "
            f"(x {xmin:g}..{xmax:g}, y {ymin:g}..{ymax:g} m, origin at the pane centre); "
            "move it onto the pane"
        )


# --- the public entry point -----------------------------------------------------------------


def generate(
    params: PatternParams | Sequence[PatternParams],
    *,
    key: jax.Array,
    outline=None,
    capacity: Capacity | None = None,
    max_retries: int = 3,
) -> CrackPattern:
    """Generate the crack pattern of one or several impacts.

    Args:
        params: one impact's controls, or several in time order: the cracks of a later impact
            stop where they meet those of an earlier one.
        key: PRNG key (``jax.random.key(seed)``); the same key gives the same pattern.
        outline: (E, 2) simple polygon of the pane [m] in the pane frame; default a 1 m x 1 m
            square centred on the origin. Impacts must lie inside it.
        capacity: array sizes; default chosen from the parameters.
        max_retries: times to grow the capacity after an overflow before flagging it.

    Returns:
        A :class:`CrackPattern`; ``overflow`` is True only if the pattern still did not fit.
    """
    plist = [params] if isinstance(params, PatternParams) else list(params)
    if not plist:
        raise GlassfracError("generate: expected at least one PatternParams, got none")
    for i, p in enumerate(plist):
        if not isinstance(p, PatternParams):
            raise GlassfracError(f"generate: params[{i}] must be a PatternParams, got {type(p).__name__}")
    outline_np = check_outline(rectangle(1.0, 1.0) if outline is None else outline)
    for i, p in enumerate(plist):
        _check_params(p, outline_np, i)
    outline_j = _outline_array(outline_np)
    keys = jr.split(key, len(plist))
    cracks_out: list[Crack] = []
    overflow = False
    earlier = None  # shapely geometry of the earlier impacts' cracks
    for i, (p, k) in enumerate(zip(plist, keys)):
        cap = capacity or Capacity.for_params(p, outline_np)
        pj = _prepare(p, outline_j)
        for attempt in range(max_retries + 1):
            if earlier is None:
                raw = _generate_raw_jit(pj, k, outline_j, cap)
            else:
                cr = _crack_stage_jit(pj, k, outline_j, cap)
                cr = _truncate_at(cr, earlier)
                raw = _ring_stage_jit(pj, k, cr, cap)
            if not bool(raw.overflow) or capacity is not None:
                break
            if attempt < max_retries:
                cap = cap.grown()
        overflow |= bool(raw.overflow)
        new = _raw_to_cracks(raw, i, outline_np, earlier)
        cracks_out.extend(new)
        import shapely

        geom = shapely.MultiLineString([c.points for c in new]) if new else None
        if geom is not None:
            earlier = geom if earlier is None else shapely.union(earlier, geom)
    return CrackPattern(
        outline=outline_np,
        impacts=np.array([[float(p.impact[0]), float(p.impact[1])] for p in plist]),
        cracks=cracks_out,
        overflow=overflow,
        params=[p.to_dict() for p in plist],
    )


# --- NumPy side: exact clipping and several impacts -------------------------------------------


def _extend(points: np.ndarray, at_end: bool = True, at_start: bool = False) -> np.ndarray:
    pts = points.copy()
    if at_end and len(pts) >= 2:
        d = pts[-1] - pts[-2]
        n = np.linalg.norm(d)
        if n > 0:
            pts[-1] = pts[-1] + d / n * _OVERSHOOT
    if at_start and len(pts) >= 2:
        d = pts[0] - pts[1]
        n = np.linalg.norm(d)
        if n > 0:
            pts[0] = pts[0] + d / n * _OVERSHOOT
    return pts


def _clip_pieces(points: np.ndarray, pane, keep: str):
    """The parts of a polyline inside the pane: the piece from its start ('start'), or every
    piece ('all')."""
    import shapely

    line = shapely.LineString(points)
    inside = shapely.intersection(line, pane)
    parts = [g for g in getattr(inside, "geoms", [inside]) if isinstance(g, shapely.LineString)
             and not g.is_empty and g.length > 0]
    if keep == "start":
        start = shapely.Point(points[0])
        parts = [g for g in parts if g.distance(start) < 1e-9]
        # shapely may split at self-touching points: glue consecutive pieces back together.
        merged = shapely.line_merge(shapely.MultiLineString(parts)) if len(parts) > 1 else None
        if merged is not None:
            parts = [g for g in getattr(merged, "geoms", [merged]) if g.distance(start) < 1e-9]
        parts = parts[:1]
    return [np.asarray(g.coords) for g in parts]


def _raw_to_cracks(raw: RawPattern, impact: int, outline: np.ndarray, earlier) -> list[Crack]:
    import shapely

    pane = shapely.Polygon(outline)
    points = np.asarray(raw.points, dtype=float)
    npts = np.asarray(raw.npts)
    active = np.asarray(raw.active)
    depth = np.asarray(raw.depth)
    end = np.asarray(raw.end)
    out: list[Crack] = []
    for j in np.flatnonzero(active & (npts >= 2)):
        pts = points[j, : npts[j]]
        if end[j] == 1:  # ends on the outline: overshoot, then clip exactly on it
            pieces = _clip_pieces(_extend(pts), pane, "start")
        else:
            pieces = [pts]
        for piece in pieces:
            if len(piece) >= 2:
                out.append(Crack("radial" if depth[j] == 0 else "branch", impact, int(depth[j]), piece))
    arcs = np.asarray(raw.arcs, dtype=float)
    arc_npts = np.asarray(raw.arc_npts)
    arc_valid = np.asarray(raw.arc_valid) & np.asarray(raw.ring_present)[:, None]
    for ring, a in zip(*np.nonzero(arc_valid)):
        pts = arcs[ring, a, : arc_npts[ring, a]]
        pts = _extend(pts, at_end=True, at_start=True)
        pieces = _clip_pieces(pts, pane, "all")
        if earlier is not None:
            pieces = [q for piece in pieces for q in _cut_arc(piece, earlier)]
        for piece in pieces:
            if len(piece) >= 2:
                out.append(Crack("concentric", impact, 0, piece, ring=int(ring)))
    return out


def _cut_arc(points: np.ndarray, earlier):
    """The two end pieces of an arc that meets earlier cracks (both stay attached to the
    cracks of their own impact), or the whole arc."""
    import shapely
    from shapely import ops

    line = shapely.LineString(points)
    hits = shapely.intersection(line, earlier)
    if hits.is_empty:
        return [points]
    ds = [line.project(g) for g in getattr(hits, "geoms", [hits]) for g in _points_of(g)]
    if not ds:
        return [points]
    d0, d1 = min(ds), max(ds)
    pieces = []
    if d0 > 0:
        pieces.append(_extend(np.asarray(ops.substring(line, 0, d0).coords)))
    if d1 < line.length:
        rest = np.asarray(ops.substring(line, d1, line.length).coords)
        pieces.append(_extend(rest, at_end=False, at_start=True))
    return [p for p in pieces if len(p) >= 2]


def _points_of(geom):
    import shapely

    if isinstance(geom, shapely.Point):
        return [geom]
    if isinstance(geom, shapely.LineString):  # overlapping: its first point counts
        return [shapely.Point(geom.coords[0])]
    return [g for sub in getattr(geom, "geoms", []) for g in _points_of(sub)]


def _truncate_at(cracks: _Cracks, earlier) -> _Cracks:
    """Stop each crack of a later impact where it first meets an earlier crack; drop the
    descendants of cracks stopped before they branched."""
    import shapely

    points = np.asarray(cracks.points, dtype=float).copy()
    npts = np.asarray(cracks.npts).copy()
    active = np.asarray(cracks.active).copy()
    end = np.asarray(cracks.end).copy()
    parent = np.asarray(cracks.parent)
    prepared = earlier
    shapely.prepare(prepared)
    cut = np.zeros(len(npts), bool)
    for j in range(len(npts)):
        if not active[j] or npts[j] < 2:
            continue
        if parent[j] >= 0 and (cut[parent[j]] or not active[parent[j]]):
            active[j] = False
            cut[j] = True
            continue
        pts = points[j, : npts[j]]
        line = shapely.LineString(pts)
        if not shapely.intersects(prepared, line):
            continue
        hits = shapely.intersection(line, prepared)
        ds = [line.project(g) for g in _points_of(hits)]
        ds = [d for d in ds if d > 1e-12]
        if not ds:
            continue
        d = min(ds)
        seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        i = int(np.searchsorted(cum, d, side="right"))  # the point after the hit
        hit = np.asarray(line.interpolate(d).coords[0])
        direction = pts[min(i, len(pts) - 1)] - pts[i - 1]
        norm = np.linalg.norm(direction)
        hit = hit + (direction / norm * _OVERSHOOT if norm > 0 else 0)
        points[j, i] = hit
        points[j, i + 1:] = hit
        npts[j] = i + 1
        end[j] = 3
        cut[j] = True
    return cracks._replace(
        points=jnp.asarray(points, cracks.points.dtype),
        npts=jnp.asarray(npts),
        active=jnp.asarray(active),
        end=jnp.asarray(end),
    )
