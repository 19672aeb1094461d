"""Pattern statistics: what the generator's process predicts, and the same measured on patterns.

Expected values (JAX, differentiable in the controls):

* :func:`expected_crossings` ``n(r)``: the mean number of cracks crossing the circle of radius
  ``r`` around the impact. A crack of depth ``d`` takes ``T_d ~ Geometric(q_d)`` steps before
  it branches, ``q_d = p**(2**d)``; the circle is crossed on step ``K = ceil(r / step)``, and a
  depth-``d`` crack is the one crossing it when ``S_d < K <= S_{d+1}`` with
  ``S_d = T_0 + ... + T_{d-1}``. So ``n(r) = n_radial * sum_d 2^d [P(S_d <= K-1) -
  P(S_{d+1} <= K-1)]``, and the tail of a sum of geometric variables with distinct parameters
  has the closed form ``P(S_d > m) = sum_i (1 - q_i)^m prod_{j != i} q_j / (q_j - q_i)``.
  It is exact for straight cracks (no curviness, small branch angles) inside the pane and
  the terminating distance, and a close approximation otherwise.
* :func:`expected_rings_within`: rings are at ``r0 g^i e^(s z_i)``, so the mean number inside
  ``R`` is ``sum_i Phi(ln(R / (r0 g^i)) / s)``.
* :func:`expected_length_per_area`: crack length inside the disc of radius ``R`` over its
  area: ``step * sum_{k <= K} n_k`` for radials and branches plus ``completeness * 2 pi r_i``
  for each ring inside ``R``.

Measurements (:func:`measure_crossings`, :func:`measure_rings_within`,
:func:`measure_length_within`) work on any :class:`CrackPattern` (NumPy), and their ``raw_``
versions on the generator's fixed-capacity arrays, so they vmap over thousands of patterns.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr

from ..params import PatternParams

__all__ = [
    "expected_crossings",
    "expected_crossings_by_depth",
    "expected_rings_within",
    "expected_length_per_area",
    "measure_crossings",
    "measure_rings_within",
    "measure_length_within",
    "raw_crossings",
    "raw_rings_within",
    "raw_length_within",
]


def _tail(m, q):
    """P(S_d > m) for each d = 0..D (S_0 = 0), q = (D,) branching probabilities per depth."""
    D = q.shape[0]
    a = 1.0 - q
    out = [jnp.zeros_like(m)]  # P(S_0 > m) = 0 for m >= 0
    for d in range(1, D + 1):
        total = 0.0
        for i in range(d):
            coeff = 1.0
            for j in range(d):
                if j != i:
                    coeff = coeff * q[j] / (q[j] - q[i])
            total = total + a[i] ** m * coeff
        out.append(total)
    return jnp.stack(out)


@functools.partial(jax.jit, static_argnames=("max_depth",))
def expected_crossings_by_depth(r, *, n_radial, step, branch_prob, max_depth: int = 3,
                                branch_decay=2.0):
    """Mean number of cracks of each depth 0..max_depth crossing radius ``r`` [m].

    Args:
        r: radius [m] (any shape).
        n_radial: number of radial cracks.
        step: crack step [m].
        branch_prob: branching probability per step p (depth d branches with p**(decay**d)).
        max_depth: the deepest level (cracks there no longer branch, as in the generator).
        branch_decay: the exponent ``decay`` (2: the original tool's p -> p**2).

    Returns:
        An array of shape (max_depth + 1,) + shape(r).
    """
    r = jnp.asarray(r, dtype=jnp.result_type(float))
    K = jnp.maximum(jnp.ceil(r / step), 1.0)
    m = K - 1.0
    # A tiny offset keeps the partial fractions finite when p is exactly 0 or 1.
    p = jnp.clip(branch_prob, 1e-12, 1 - 1e-12)
    q = p ** (jnp.asarray(branch_decay, dtype=r.dtype) ** jnp.arange(max_depth))
    tail = _tail(m, q)  # (D+1,) + shape: P(S_d > m)
    at_most = 1.0 - tail  # P(S_d <= m)
    nxt = jnp.concatenate([at_most[1:], jnp.zeros_like(at_most[:1])])
    weights = 2.0 ** jnp.arange(max_depth + 1).reshape((-1,) + (1,) * r.ndim)
    return n_radial * weights * (at_most - nxt)


def expected_crossings(r, *, n_radial, step, branch_prob, max_depth: int = 3, branch_decay=2.0):
    """Mean number of radial and branch cracks crossing the circle of radius ``r`` [m]."""
    return expected_crossings_by_depth(
        r, n_radial=n_radial, step=step, branch_prob=branch_prob, max_depth=max_depth,
        branch_decay=branch_decay,
    ).sum(axis=0)


def expected_rings_within(R, *, n_rings, ring_radius, ring_growth, ring_spread):
    """Mean number of rings whose radius is at most ``R`` [m] (all rings drawn)."""
    R = jnp.asarray(R, dtype=jnp.result_type(float))
    i = jnp.arange(int(n_rings))
    nominal = ring_radius * ring_growth ** i
    z = (jnp.log(R)[..., None] - jnp.log(nominal)) / jnp.maximum(ring_spread, 1e-12)
    return ndtr(z).sum(axis=-1)


def expected_length_per_area(R, params: PatternParams, *, max_depth: int = 3):
    """Mean crack length per area [1/m] inside the disc of radius ``R`` [m] (the disc inside
    the pane; straight-crack approximation, see the module notes)."""
    p = params
    K = int(math.ceil(float(R) / float(p.step)))
    k = jnp.arange(1, K + 1) * p.step - 0.5 * p.step
    per_step = expected_crossings(k, n_radial=p.n_radial, step=p.step,
                                  branch_prob=p.branch_prob, max_depth=max_depth,
                                  branch_decay=p.branch_decay)
    # The last step is only partly inside R.
    frac = jnp.clip((R - (jnp.arange(K) * p.step)) / p.step, 0.0, 1.0)
    radial_len = p.step * jnp.sum(per_step * frac)
    i = jnp.arange(int(p.n_rings))
    nominal = p.ring_radius * p.ring_growth ** i
    # E[r 1(r <= R)] for log-normal r = nominal e^(s z).
    s = jnp.maximum(p.ring_spread, 1e-12)
    mean_r = nominal * jnp.exp(s**2 / 2) * ndtr((jnp.log(R) - jnp.log(nominal)) / s - s)
    ring_len = p.ring_completeness * 2 * jnp.pi * jnp.sum(mean_r)
    return (radial_len + ring_len) / (jnp.pi * R**2)


# --- measurements on the generator's arrays (JAX) -------------------------------------------


def _segments(points, npts):
    p0, p1 = points[..., :-1, :], points[..., 1:, :]
    valid = jnp.arange(points.shape[-2] - 1) < (npts[..., None] - 1)
    return p0, p1, valid


def raw_crossings(raw, r, centre):
    """Crossings of the circle of radius ``r`` by radial and branch cracks of a RawPattern."""
    p0, p1, valid = _segments(raw.points, raw.npts)
    valid = valid & raw.active[:, None]
    d0 = jnp.linalg.norm(p0 - centre, axis=-1)
    d1 = jnp.linalg.norm(p1 - centre, axis=-1)
    r = jnp.asarray(r)[..., None, None]
    cross = valid & ((d0 < r) != (d1 < r))
    return cross.sum(axis=(-1, -2))


def raw_rings_within(raw, R):
    """Number of drawn rings (with at least one arc) whose radius is at most ``R``."""
    drawn = raw.ring_present & jnp.any(raw.arc_valid, axis=1)
    return jnp.sum(drawn & (raw.ring_radius <= jnp.asarray(R)[..., None]), axis=-1)


def _inside_length(p0, p1, centre, R):
    """Length of each segment inside the disc of radius R."""
    d = p1 - p0
    f = p0 - centre
    a = jnp.maximum(jnp.sum(d * d, -1), 1e-30)
    b = 2 * jnp.sum(f * d, -1)
    c = jnp.sum(f * f, -1) - R**2
    disc = b * b - 4 * a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    t0 = jnp.clip((-b - sq) / (2 * a), 0.0, 1.0)
    t1 = jnp.clip((-b + sq) / (2 * a), 0.0, 1.0)
    return jnp.where(disc > 0, (t1 - t0) * jnp.sqrt(a), 0.0)


def raw_length_within(raw, R, centre):
    """Total crack length [m] inside the disc of radius ``R`` around ``centre``."""
    p0, p1, valid = _segments(raw.points, raw.npts)
    valid = valid & raw.active[:, None]
    radial = jnp.sum(jnp.where(valid, _inside_length(p0, p1, centre, R), 0.0))
    a0, a1, avalid = _segments(raw.arcs, raw.arc_npts)
    avalid = avalid & raw.arc_valid[..., None] & raw.ring_present[:, None, None]
    ring = jnp.sum(jnp.where(avalid, _inside_length(a0, a1, centre, R), 0.0))
    return radial + ring


# --- measurements on any CrackPattern (NumPy) --------------------------------------------


def _pattern_segments(pattern, kinds, impact):
    segs = [
        (c.points[:-1], c.points[1:])
        for c in pattern.cracks
        if c.kind in kinds and (impact is None or c.impact == impact)
    ]
    if not segs:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate([s[0] for s in segs]), np.concatenate([s[1] for s in segs])


def measure_crossings(pattern, r, *, impact: int = 0, kinds=("radial", "branch")) -> np.ndarray:
    """Crossings of circles of radii ``r`` [m] around an impact by the pattern's cracks."""
    centre = pattern.impacts[impact]
    p0, p1 = _pattern_segments(pattern, kinds, impact)
    d0 = np.linalg.norm(p0 - centre, axis=1)
    d1 = np.linalg.norm(p1 - centre, axis=1)
    r = np.atleast_1d(np.asarray(r, dtype=float))
    return np.array([int(np.sum((d0 < x) != (d1 < x))) for x in r])


def measure_rings_within(pattern, R, *, impact: int = 0) -> np.ndarray:
    """Rings (concentric cracks grouped by ring) whose mean distance from the impact is at
    most ``R`` [m]."""
    centre = pattern.impacts[impact]
    radii: dict[int, list[np.ndarray]] = {}
    for c in pattern.cracks:
        if c.kind == "concentric" and c.impact == impact:
            radii.setdefault(c.ring, []).append(np.linalg.norm(c.points - centre, axis=1))
    means = np.array([np.concatenate(v).mean() for v in radii.values()])
    R = np.atleast_1d(np.asarray(R, dtype=float))
    return np.array([int(np.sum(means <= x)) for x in R])


def measure_length_within(pattern, R, *, impact: int = 0) -> float:
    """Total crack length [m] inside the disc of radius ``R`` around an impact."""
    centre = jnp.asarray(pattern.impacts[impact])
    p0, p1 = _pattern_segments(pattern, ("radial", "branch", "concentric"), None)
    return float(jnp.sum(_inside_length(jnp.asarray(p0), jnp.asarray(p1), centre, R)))


