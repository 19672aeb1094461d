"""The crack-pattern generator: radial cracks, branches and concentric rings, in JAX.

The process (DESIGN.md, steps 3-4; thesis chapter III):

1. ``n_radial`` cracks leave the impact at nearly uniform angles (a random phase and a jitter
   of up to a quarter of the spacing, so never exactly regular).
2. Each crack grows point by point: its direction turns by ``curviness * N(0, 1)`` per step,
   it advances by ``step``, and each emitted point is jittered sideways by
   ``jaggedness * step * N(0, 1)``. It stops where it leaves the outline or passes the
   terminating distance; its last segment is clipped there, so it ends exactly on the edge.
3. After each step a crack of depth ``d`` branches with probability ``p**(decay**d)``: it ends,
   and two cracks of depth ``d + 1`` start at that point, ``branch_angle`` apart around its
   direction (``branch_decay`` 2 by default: the thesis's recursive p -> p^2).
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
# Modes of the ring arcs' curviness bridge (see _ring).
_BRIDGE_MODES = 6


# The most crack points a pattern may need (radials, branches and ring arcs, padded as the
# arrays are): each takes about 130-300 bytes of working memory while it is generated (a
# pattern of 2000 radials needed 0.6 million points and 75 MB above the 575 MB of a run of 100;
# one of 100 000 radials, 26 million points, asked for 4-7.6 GB), so this bounds a pattern at
# a few GB and refuses input that would take the machine down.
MAX_POINTS = 16_000_000


class Capacity(eqx.Module):
    """Fixed sizes of the generator's arrays (all static: a new size compiles anew).

    Attributes:
        max_radials: room for radial cracks (``n_radial`` must not exceed it).
        max_steps: points per crack after the first.
        branch_slots: room for cracks at depth 1, 2, ... (its length is the deepest level).
        max_rings: room for rings (``n_rings`` must not exceed it).
        max_arcs: room for arcs per ring (the cracks crossing its radius).
        arc_points: points per ring arc (long arcs get coarser spacing, never cut short).
    """

    max_radials: int = eqx.field(static=True, default=32)
    max_steps: int = eqx.field(static=True, default=64)
    branch_slots: tuple[int, ...] = eqx.field(static=True, default=(64, 32, 16))
    max_rings: int = eqx.field(static=True, default=16)
    max_arcs: int = eqx.field(static=True, default=64)
    arc_points: int = eqx.field(static=True, default=16)

    @property
    def levels(self) -> int:
        """Radials plus one level per branch depth."""
        return 1 + len(self.branch_slots)

    @property
    def slots_per_level(self) -> int:
        """Every level is padded to the largest, so that one compiled step serves them all."""
        return max((self.max_radials,) + tuple(self.branch_slots))

    @property
    def total_cracks(self) -> int:
        return self.levels * self.slots_per_level

    def grown(self) -> "Capacity":
        """Twice the room for branches, steps and arcs, one level deeper (after an overflow)."""
        return dataclasses.replace(
            self,
            max_steps=self.max_steps * 2,
            branch_slots=tuple(2 * s for s in self.branch_slots) + (self.branch_slots[-1],),
            max_arcs=self.max_arcs * 2,
        )

    @classmethod
    def for_params(cls, params: PatternParams, outline: np.ndarray) -> "Capacity":
        """Room for a pattern with these (concrete) parameters on ``outline``.

        Branch slots and arcs follow the expected number of cracks at each depth (the closed
        form of :mod:`glassfrac.pattern.stats`) with a margin of three standard deviations (an overflow retries with more room);
        sizes are rounded up so that nearby parameters share a compiled function (the CLI
        also keeps compiled functions on disk). Capacity is most of the run time: slots and
        arcs are computed whether used or not.
        """
        from .stats import expected_crossings

        p = params
        impact = np.asarray([float(p.impact[0]), float(p.impact[1])])
        reach = float(np.max(np.linalg.norm(np.asarray(outline) - impact, axis=1)))
        if bool(p.terminate):
            reach = min(reach, float(p.terminate_distance))
        step = float(p.step)
        steps = _round_up(int(math.ceil(reach / step * 1.2)) + 4, 16)
        n = max(int(p.n_radial), 1)
        _check_points(n * (steps + 1), n, steps, int(p.n_rings))
        q = float(p.branch_prob)
        decay = float(p.branch_decay)
        slots = []
        alive = float(n)  # expected lineages entering depth d
        while len(slots) < 10:
            qd = q ** (decay ** len(slots))
            entering = 2.0 * alive * (1.0 - (1.0 - qd) ** steps)  # expected at depth d + 1
            if entering < 1e-3 and slots:
                break
            slots.append(min(_round_up(int(entering + 3.0 * math.sqrt(entering + 1.0) + 2), 16), 8192))
            alive = entering
        # (compared in logs first: the power overflows for a huge ring count)
        r0, g, k = float(p.ring_radius), float(p.ring_growth), max(int(p.n_rings) - 1, 0)
        far = reach <= 0 or math.log(r0) + k * math.log(g) >= math.log(reach)
        r_max = reach if far else min(reach, r0 * g ** k)
        crossings = float(expected_crossings(r_max, n_radial=n, step=step, branch_prob=q,
                                             max_depth=len(slots), branch_decay=decay))
        max_arcs = _round_up(int(crossings + 3 * math.sqrt(crossings + 1) + 4), 16)
        # Arcs between neighbours are about 2 pi r / n long; room for a few steps more.
        arc_len = 2 * math.pi * r_max / n
        arc_points = min(_round_up(int(math.ceil(arc_len / float(p.ring_step))) + 3, 8), 64)
        radials = _round_up(n, 8)
        cap = cls(
            max_radials=radials,
            max_steps=steps,
            branch_slots=tuple(slots),
            max_rings=-(-max(int(p.n_rings), 1) // 4) * 4,
            max_arcs=min(max_arcs, radials + sum(slots)),
            arc_points=max(arc_points, 8),
        )
        _check_points(cap.points, n, steps, int(p.n_rings))
        return cap

    @property
    def points(self) -> int:
        """The crack points the arrays hold: every crack slot's steps and every ring's arcs."""
        return self.total_cracks * (self.max_steps + 1) + self.max_rings * self.max_arcs * self.arc_points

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
            max_arcs=max(self.max_arcs, other.max_arcs),
            arc_points=max(self.arc_points, other.arc_points),
        )


def _check_points(points: int, n_radial: int, steps: int, n_rings: int) -> None:
    """Refuse a pattern whose arrays would hold more than MAX_POINTS crack points."""
    if points > MAX_POINTS:
        raise GlassfracError(
            f"the pattern would need {points / 1e6:.0f} million crack points ({n_radial} radials "
            f"of {steps} steps, {n_rings} rings, with their branches), more than the "
            f"{MAX_POINTS / 1e6:.0f} million (a few GB of memory) a pattern may take: give fewer "
            f"radials or rings, or a longer step"
        )


def _round_up(n: int, multiple: int) -> int:
    return max(multiple, -(-int(n) // multiple) * multiple)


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


def _normal_pair(key, shape, dtype):
    """Two arrays of standard normals from one 32-bit draw each (Box-Muller on its two 16-bit
    halves). Random bits are most of the generator's cost on a CPU; 16-bit uniforms are far
    finer than any visible wiggle, and the tails reach 4.8 sigma."""
    bits = jr.bits(key, shape, jnp.uint32)
    u1 = ((bits >> 16).astype(dtype) + 0.5) / 65536.0
    u2 = ((bits & 0xFFFF).astype(dtype) + 0.5) / 65536.0
    r = jnp.sqrt(-2.0 * jnp.log(u1))
    return r * jnp.cos(2 * jnp.pi * u2), r * jnp.sin(2 * jnp.pi * u2)


def _first(mask):
    """Index of the first True in ``mask``, or its length when there is none."""
    return jnp.where(jnp.any(mask), jnp.argmax(mask), mask.shape[0])


def _grow_one(start, theta0, alive0, q, can_branch, key, p: PatternParams, outline, extent, *,
              steps: int):
    """Grow one crack for up to ``steps`` steps; returns its points and how it ended.

    The walk is computed for every step at once (the heading is a cumulative sum of turns,
    the path a cumulative sum of headings), then cut at the first step that leaves the pane
    or the terminating distance, or after which the crack branches. No sequential loop: this
    is what makes thousands of patterns per second possible on a CPU.
    """
    k1, k3 = jr.split(key)
    z_turn, z_jag = _normal_pair(k1, (steps,), start.dtype)
    # The first step after which the crack would branch: geometric, the number of failed
    # Bernoulli(q) trials before the first success (one draw instead of one per step).
    u = jr.uniform(k3, (), start.dtype, minval=jnp.finfo(start.dtype).tiny)
    geometric = jnp.floor(jnp.log(u) / jnp.log1p(-jnp.minimum(q, 1 - jnp.finfo(start.dtype).eps)))
    geometric = jnp.where(q > 0, geometric, jnp.inf)
    centre = jnp.asarray(p.impact, dtype=start.dtype)

    theta = theta0 + p.curviness * jnp.cumsum(z_turn)
    heading = jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)
    normal = jnp.stack([-heading[:, 1], heading[:, 0]], axis=-1)
    path = start + p.step * jnp.cumsum(heading, axis=0)
    pts = path + (p.jaggedness * p.step * z_jag)[:, None] * normal
    prev = jnp.concatenate([start[None], pts[:-1]], axis=0)

    t_edge = jax.vmap(_edge_hit, in_axes=(0, 0, None))(prev, pts, outline)
    t_circle = jax.vmap(_circle_exit, in_axes=(0, 0, None, None))(prev, pts, centre, extent)
    t_hit = jnp.minimum(t_edge, t_circle)
    stops = t_hit <= 1.0
    i_stop = _first(stops)
    # Stopping steps never branch; the branch comes at the first non-stopping step past the
    # geometric draw, which is before the stop only if no step before it stops.
    i_branch = jnp.where(geometric < steps, geometric, steps).astype(i_stop.dtype)
    wants_branch = i_branch < i_stop
    branched = alive0 & can_branch & wants_branch
    # At the deepest level the crack goes on; that it wanted to branch is an overflow.
    e = jnp.where(branched, i_branch, i_stop)
    overflow = alive0 & ((wants_branch & ~can_branch) | (e >= steps))
    e_safe = jnp.minimum(e, steps - 1)
    stopped = (~branched) & (i_stop < steps)
    clipped = prev[e_safe] + jnp.minimum(t_hit[e_safe], 1.0) * (pts[e_safe] - prev[e_safe])
    pts = pts.at[e_safe].set(jnp.where(stopped, clipped, pts[e_safe]))
    points = jnp.concatenate([start[None], pts], axis=0)
    npts = jnp.where(alive0, 2 + e_safe, 0)
    end = jnp.where(stopped, jnp.where(t_edge[e_safe] <= t_hit[e_safe], 1, 2), 0)
    return points, npts, end, branched, points[e_safe + 1], theta[e_safe], overflow


def _crack_stage(p: PatternParams, key, outline, cap: Capacity) -> _Cracks:
    """Radials, then each branch depth in turn. The depths share one padded slot count and
    run as a ``lax.scan``, so the growth step compiles once however deep the tree goes."""
    dtype = outline.dtype
    extent = jnp.where(jnp.asarray(p.terminate), jnp.asarray(p.terminate_distance, dtype), jnp.inf)
    centre = jnp.asarray(p.impact, dtype=dtype)
    k_phase, k_jit, k_levels = jr.split(key, 3)
    n = jnp.asarray(p.n_radial)
    size = cap.slots_per_level
    n_levels = cap.levels
    sizes = jnp.asarray((cap.max_radials,) + tuple(cap.branch_slots), jnp.int32)
    slots = jnp.arange(size)
    spacing = 2 * jnp.pi / jnp.maximum(n, 1)
    phase = jr.uniform(k_phase, (), dtype, 0, 2 * jnp.pi)
    jitter = jr.uniform(k_jit, (size,), dtype, -0.25, 0.25) * spacing
    theta0 = phase + slots * spacing + jitter
    starts0 = jnp.broadcast_to(centre, (size, 2))
    active0 = slots < jnp.minimum(n, cap.max_radials)
    parents0 = -jnp.ones(size, jnp.int32)
    overflow0 = jnp.asarray(n > cap.max_radials)

    grow = jax.vmap(
        functools.partial(_grow_one, steps=cap.max_steps),
        in_axes=(0, 0, 0, None, None, 0, None, None, None),
    )

    def level(carry, inputs):
        starts, theta, active, parents, overflow = carry
        d, level_key = inputs
        q = jnp.asarray(p.branch_prob, dtype) ** (jnp.asarray(p.branch_decay, dtype) ** d)
        last_level = d + 1 >= n_levels
        keys = jr.split(level_key, size)
        # At the deepest level branching is switched off; a draw that would have branched
        # there flags an overflow (the tree needed more depth).
        pts, npts, end, branched, last, b_theta, ovf = grow(
            starts, theta, active, q, ~last_level, keys, p, outline, extent
        )
        branched = branched & active
        overflow = overflow | jnp.any(ovf & active)
        child_size = sizes[jnp.minimum(d + 1, n_levels - 1)]
        idx = jnp.cumsum(branched) - 1
        count = 2 * jnp.sum(branched)
        overflow = overflow | (~last_level & (count > child_size))
        half = p.branch_angle / 2.0
        slot_a = jnp.where(branched & (2 * idx + 1 < child_size), 2 * idx, size)
        slot_b = jnp.where(branched & (2 * idx + 1 < child_size), 2 * idx + 1, size)
        new_starts = (
            jnp.zeros((size, 2), dtype).at[slot_a].set(last, mode="drop").at[slot_b].set(last, mode="drop")
        )
        new_theta = (
            jnp.zeros(size, dtype)
            .at[slot_a].set(b_theta - half, mode="drop")
            .at[slot_b].set(b_theta + half, mode="drop")
        )
        parent_ids = d * size + jnp.arange(size, dtype=jnp.int32)
        new_parents = (
            -jnp.ones(size, jnp.int32)
            .at[slot_a].set(parent_ids, mode="drop")
            .at[slot_b].set(parent_ids, mode="drop")
        )
        new_active = slots < jnp.minimum(count, child_size)
        out = (pts, npts, active, jnp.full(size, d, jnp.int32), parents, jnp.where(branched, 0, end))
        return (new_starts, new_theta, new_active, new_parents, overflow), out

    carry0 = (starts0, theta0, active0, parents0, overflow0)
    inputs = (jnp.arange(n_levels, dtype=jnp.int32), jr.split(k_levels, n_levels))
    (_, _, _, _, overflow), (pts, npts, active, depth, parent, end) = jax.lax.scan(
        level, carry0, inputs
    )

    def flat(x):
        return x.reshape((n_levels * size,) + x.shape[2:])

    return _Cracks(
        points=flat(pts),
        npts=flat(npts),
        active=flat(active),
        depth=flat(depth),
        parent=flat(parent),
        end=flat(end),
        overflow=overflow,
    )


# --- stage 2: concentric rings -------------------------------------------------------------


def _ring(radius, present, key, cracks: _Cracks, dist, reach, p: PatternParams, max_arcs: int,
          arc_points: int):
    """The arcs of one ring: between neighbouring cracks where they cross ``radius``."""
    dtype = cracks.points.dtype
    centre = jnp.asarray(p.impact, dtype=dtype)
    max_arcs = min(max_arcs, cracks.points.shape[0])
    # A crack first crosses the circle outwards at the first point whose distance reaches the
    # radius: a binary search in the running maximum of its distances (``reach``).
    first = jax.vmap(lambda row: jnp.searchsorted(row, radius, side="left"))(reach)
    found = cracks.active & (first >= 1) & (first < cracks.npts) & (dist[:, 0] < radius)
    i1 = jnp.clip(first, 1, dist.shape[1] - 1)
    p0 = jnp.take_along_axis(cracks.points, (i1 - 1)[:, None, None], axis=1)[:, 0]
    p1 = jnp.take_along_axis(cracks.points, i1[:, None, None], axis=1)[:, 0]
    t = jax.vmap(_circle_exit, in_axes=(0, 0, None, None))(p0, p1, centre, radius)
    pts = p0 + jnp.where(jnp.isfinite(t), t, 1.0)[:, None] * (p1 - p0)
    rel = pts - centre
    ang = jnp.arctan2(rel[:, 1], rel[:, 0])

    order = jnp.argsort(jnp.where(found, ang, jnp.inf))[:max_arcs]
    m = jnp.sum(found)
    overflow = present & (m > max_arcs)
    m = jnp.minimum(m, max_arcs)
    a_sorted = ang[order]
    p_sorted = pts[order]
    j = jnp.arange(max_arcs)
    nxt = jnp.where(j + 1 < m, j + 1, 0)
    a0 = a_sorted
    a1 = jnp.where(j + 1 < m, a_sorted[nxt], a_sorted[0] + 2 * jnp.pi)
    span = jnp.where(m == 1, 2 * jnp.pi, a1 - a0)
    start = p_sorted
    end = p_sorted[nxt]

    k_keep, k_curv, k_jag = jr.split(key, 3)
    keep = jr.uniform(k_keep, (max_arcs,), dtype) < p.ring_completeness
    valid = present & (j < m) & keep

    n_pts = jnp.clip(jnp.ceil(radius * span / p.ring_step).astype(jnp.int32) + 1, 2, arc_points)
    i = jnp.arange(arc_points)
    t = jnp.minimum(i[None, :], n_pts[:, None] - 1) / (n_pts[:, None] - 1)
    # Curviness: the arc's heading wanders like a radial crack's (a random walk of std
    # ring_curviness per step); integrated, the radius does an integrated random walk, pinned
    # at both ends so that they stay on their cracks. Its Karhunen-Loeve modes sin(k pi t)
    # fall off as 1/k^2, so a few modes draw it exactly enough, from a few numbers per arc.
    n_steps = (n_pts - 1).astype(dtype)[:, None]
    k = jnp.arange(1, _BRIDGE_MODES + 1, dtype=dtype)
    za, zb = _normal_pair(k_curv, (max_arcs, (_BRIDGE_MODES + 1) // 2), dtype)
    z = jnp.concatenate([za, zb], axis=1)[:, :_BRIDGE_MODES]
    # slope ~ Brownian with variance (curviness^2) per step -> radius bridge amplitude
    # step * curviness * n^(3/2) * sqrt(2) / (k pi)^2 for the mode k
    amp = p.ring_step * p.ring_curviness * n_steps**1.5 * jnp.sqrt(2.0) / (k * jnp.pi) ** 2
    # sin(k x) for k = 1..K by the Chebyshev recurrence: two transcendentals per point.
    x = jnp.pi * t
    s_prev, s_k, two_c = jnp.zeros_like(x), jnp.sin(x), 2 * jnp.cos(x)
    dr = jnp.zeros_like(x)
    for m in range(_BRIDGE_MODES):
        dr = dr + (amp[:, m] * z[:, m])[:, None] * s_k
        s_prev, s_k = s_k, two_c * s_k - s_prev
    ja, jb = _normal_pair(k_jag, (max_arcs, (arc_points + 1) // 2), dtype)
    jag = p.ring_jaggedness * p.ring_step * jnp.concatenate([ja, jb], axis=1)[:, :arc_points]
    interior = (i[None, :] > 0) & (i[None, :] < n_pts[:, None] - 1)
    rr = radius + dr + jnp.where(interior, jag, 0.0)
    theta = a0[:, None] + t * span[:, None]
    arc = centre + rr[..., None] * jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)
    arc = arc.at[:, 0].set(start)
    is_end = i[None, :] >= n_pts[:, None] - 1
    arc = jnp.where(is_end[..., None], end[:, None, :], arc)
    return arc, jnp.where(valid, n_pts, 0), valid, overflow


def _ring_stage(p: PatternParams, key, cracks: _Cracks, cap: Capacity):
    dtype = cracks.points.dtype
    k_spread, k_rings = jr.split(key)
    k = jnp.arange(cap.max_rings)
    spread = jnp.exp(p.ring_spread * jr.normal(k_spread, (cap.max_rings,), dtype))
    radius = p.ring_radius * jnp.asarray(p.ring_growth, dtype) ** k * spread
    extent = jnp.where(jnp.asarray(p.terminate), jnp.asarray(p.terminate_distance, dtype), jnp.inf)
    present = (k < p.n_rings) & (radius <= extent)
    keys = jr.split(k_rings, cap.max_rings)
    centre = jnp.asarray(p.impact, dtype=dtype)
    dist = jnp.linalg.norm(cracks.points - centre, axis=-1)  # once for every ring
    valid_pt = jnp.arange(dist.shape[1]) < cracks.npts[:, None]
    reach = jax.lax.cummax(jnp.where(valid_pt, dist, -1.0), axis=1)
    arcs, arc_npts, arc_valid, overflow = jax.vmap(
        _ring, in_axes=(0, 0, 0, None, None, None, None, None, None)
    )(radius, present, keys, cracks, dist, reach, p, cap.max_arcs, cap.arc_points)
    overflow = jnp.any(overflow) | jnp.asarray(p.n_rings > cap.max_rings)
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
    # The first impact uses the key itself (so generate and generate_raw agree) and later ones
    # fold in their index: adding an impact never changes the earlier ones.
    keys = [key] + [jr.fold_in(key, i) for i in range(1, len(plist))]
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


def _raw_to_cracks(raw: RawPattern, impact: int, outline: np.ndarray, earlier) -> list[Crack]:
    """The valid cracks and arcs of a RawPattern as Crack polylines, clipped exactly to the
    pane (all clips in one vectorised shapely call)."""
    import shapely

    pane = shapely.Polygon(outline)
    shapely.prepare(pane)
    points = np.asarray(raw.points, dtype=float)
    npts = np.asarray(raw.npts)
    depth = np.asarray(raw.depth)
    end = np.asarray(raw.end)
    items = []  # (kind, depth, ring, points, keep) with keep None (inside), "start" or "all"
    for j in np.flatnonzero(np.asarray(raw.active) & (npts >= 2)):
        kind = "radial" if depth[j] == 0 else "branch"
        if end[j] == 1:  # ends on the outline: overshoot, then clip exactly on it
            items.append((kind, int(depth[j]), -1, _extend(points[j, : npts[j]]), "start"))
        else:
            items.append((kind, int(depth[j]), -1, points[j, : npts[j]], None))
    arcs = np.asarray(raw.arcs, dtype=float)
    arc_npts = np.asarray(raw.arc_npts)
    arc_valid = np.asarray(raw.arc_valid) & np.asarray(raw.ring_present)[:, None]
    rings, slots = np.nonzero(arc_valid)
    arc_pts = [_extend(arcs[r, a, : arc_npts[r, a]], at_end=True, at_start=True)
               for r, a in zip(rings, slots)]
    if arc_pts:
        flat = np.concatenate(arc_pts)
        inside = shapely.contains_xy(pane, flat[:, 0], flat[:, 1])
        bounds = np.cumsum([0] + [len(a) for a in arc_pts])
        for r, pts, lo, hi in zip(rings, arc_pts, bounds[:-1], bounds[1:]):
            items.append(("concentric", 0, int(r), pts, None if inside[lo:hi].all() else "all"))

    to_clip = [i for i, it in enumerate(items) if it[4] is not None]
    pieces: dict[int, list[np.ndarray]] = {}
    if to_clip:
        coords = np.concatenate([items[i][3] for i in to_clip])
        index = np.repeat(np.arange(len(to_clip)), [len(items[i][3]) for i in to_clip])
        clipped = shapely.intersection(shapely.linestrings(coords, indices=index), pane)
        for i, geom in zip(to_clip, clipped):
            pieces[i] = _pieces(geom, items[i][3][0], items[i][4])
    out: list[Crack] = []
    for i, (kind, d, ring, pts, keep) in enumerate(items):
        parts = pieces.get(i, [pts])
        if earlier is not None and kind == "concentric":
            parts = [q for part in parts for q in _cut_arc(part, earlier)]
        out.extend(Crack(kind, impact, d, part, ring=ring) for part in parts if _has_length(part))
    return out


def _pieces(geom, start, keep: str) -> list[np.ndarray]:
    """The line pieces of a clipped polyline: all of them, or the one from its ``start``."""
    import shapely

    if isinstance(geom, shapely.LineString):
        return [np.asarray(geom.coords)] if not geom.is_empty else []
    parts = [g for g in shapely.get_parts(geom) if isinstance(g, shapely.LineString) and g.length > 0]
    if keep == "start":
        # shapely may split at a self-touching point: glue the pieces back before choosing.
        merged = shapely.line_merge(shapely.MultiLineString(parts)) if len(parts) > 1 else None
        if merged is not None:
            parts = list(shapely.get_parts(merged))
        first = shapely.Point(start)
        parts = [g for g in parts if g.distance(first) < 1e-9][:1]
    return [np.asarray(g.coords) for g in parts]


def _has_length(points: np.ndarray) -> bool:
    """At least two distinct points (a terminating distance of 0 leaves zero-length stubs)."""
    return len(points) >= 2 and float(np.abs(np.diff(points, axis=0)).sum()) > 1e-12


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
