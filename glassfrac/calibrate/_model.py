"""The calibration model: parameters with priors, observations as arrays, and a jit-compiled
log-posterior built from the JAX physics.

Parameters (natural scale, with the prior of each; the sampler works on the unconstrained
scale written in brackets and adds the Jacobian of that change of variables):

==================  ========================================  =================================
name                meaning                                   prior
==================  ========================================  =================================
k                   prefactor of n = k V*^beta                lognormal, median 1.7, sd(log) 1
                                                              (Vandenberghe et al. 2013) [log]
beta                exponent of the law                       lognormal, median 0.5,
                                                              sd(log) 0.5 [log]
dispersion          negative-binomial r, var = m + m^2/r      lognormal, median 30,
                                                              sd(log) 1.5 [log]
branch_prob         branching probability per generator step  logit-normal, median 0.02,
                                                              sd(logit) 1.5 [logit]
branch_decay        children branch with p**decay             lognormal, median 2 (the
                                                              original tool's p -> p^2),
                                                              sd(log) 0.3 [log]
ring_scale          first-ring radius / physics default       lognormal, median 1, sd(log) 0.7
                    sqrt(c h tau)                             [log]
ring_growth         ratio of successive ring radii            growth - 1 lognormal, median
                                                              0.6, sd(log) 0.5 [log(g - 1)]
ring_scatter        sd of log ring radius about r0 g^i        lognormal, median 0.1,
                                                              sd(log) 1 [log]
==================  ========================================  =================================

Likelihood, one term per kind of data (each observation contributes what it has):

* radial counts: negative binomial (:func:`glassfrac.physics.count_log_pmf`) around
  ``k V*^beta`` with V* from :func:`glassfrac.physics.v_star`. The impact speed is a nuisance
  parameter: the true speed is lognormal around the nominal one with the row's relative
  ``speed_sigma``, and is integrated out by 9-point Gauss-Hermite quadrature, so the posterior
  keeps a fixed dimension however many photos there are.
* photo counts: a radial count that a photo measurement produced (``Observation.measurement``
  with the analysis's ``count_radius_px``) is the number of crack *lines visible* on the
  counting circle, not the number of radials n, and is modelled as such (hand counts
  ``radial_count`` count n and keep the negative binomial above; ``dispersion`` is always the
  dispersion of n, what the generator and ``predict`` use). Its law is the pushforward of
  the radials' negative binomial through branching and crowding,
  ``P(V = v) = sum_c P(C = c) P(V = v | C = c)``:

  - branching: the crossings C of the circle are the crack ends of n ~ NB(n-bar, r) radials,
    each with mean ``G`` and variance ``v1 = S - G^2`` (:func:`branch_growth_moments`, the
    fitted branch_prob and branch_decay), read at ``rho - 1/2``, ``rho`` the counting
    radius in generator steps (``count_radius_px`` times the pixel scale over the step). A
    crack crosses radius rho on its step ``ceil(rho)``, reached by the cracks alive after
    ``ceil(rho) - 1`` branching chances: the table at rho - 1/2 is exactly that at mid-step
    and, linear between, follows the generator's crossings across step boundaries, where its
    branch points are not sharp (tests/test_calibrate_measurement.py). C is taken as the
    negative binomial with the compound's mean ``G n-bar`` and variance
    ``G^2 Var n + v1 n-bar`` (:func:`_photo_crossing_law`). With no pixel scale rho is
    unknown and ``G = 1``, ``v1 = 0``: C = n.
  - crowding: crossings closer along the circle than ``delta = crack_width_px + 1 px`` show as
    one line (:func:`glassfrac.photo.synth.truth_crossings`). Given c crossings the visible
    lines (gaps at least delta, one when all merge) have mean ``c (1 - P) + P^c``
    (:func:`visible_count`, ``P`` the probability that a gap is below delta) and variance
    ``c Q`` (Q: :func:`merge_variance_table`, well below the binomial ``P (1 - P)``: the
    gaps round a circle add up). The generator places radials at even spacing with a random
    phase and a uniform jitter of +-1/4 spacing, and the walk moves each crossing sideways by
    a Gaussian of sd ``sigma`` (jaggedness and curviness, exact for the generator's walk at
    radius rho, in px); so P and Q depend on ``x = c delta / C`` and ``s = c sigma / C``
    (C = 2 pi count_radius_px) and are tabulated once by simulation
    (:func:`merge_probability_table`, fixed seed; heavy noise tends to independent uniform
    angles, ``P = 1 - exp(-x)``, which would overstate the merging of the generator's nearly
    even stars). ``P(V = v | C = c)`` is the integer law with that mean and variance
    (:func:`visible_pmf`: two-point, discretised normal or a mixture of the two); it depends
    on the data only, so it is computed once with them (:func:`visible_kernel`, over the
    window of c where it is above 1e-6 of its largest value) and the likelihood sums the
    crossings' negative binomial over that window: fixed shapes, ``W`` log terms per row and
    speed node. With no pixel scale sigma is unknown and taken as 0 (a pure jittered lattice:
    merging of crowded stars is understated). A measurement without ``crack_width_px`` gets
    no crowding (V = C), and one without ``count_radius_px`` (extraction caches from before
    the analysis reported them) is taken as a count of radials, like a hand count.
  - why the whole law and not a negative binomial around the mean visible count: crowding
    narrows the scatter (``Var V`` is about ``h'(G n-bar)^2 Var C`` plus the merging's
    ``c Q``, often below the mean, which no negative binomial can have), and a single
    dispersion then runs high to fit it (77 [36, 1420] for a true 25 on the benchmark's
    renderer truth before this law).
  - checked against :func:`glassfrac.pattern.generate` + :func:`glassfrac.photo.synth.render_photo`
    (tests/test_calibrate_measurement.py): for 3 to 45 radials on 300 and 500 px photos the
    expected count was within 3% of the mean of ``truth_crossings`` at the render's counting
    radius, with delta from the mean drawn width (the mean, not the median, is the expected
    merge distance: the rule adds half of each neighbour's width); and the whole law against
    a simulation of NB radials merged on a circle (mean within 2%, variance within 10%).
  - assumptions: branch children and wiggle re-crossings are spaced like the radials (the
    spacing is C/c); curviness and jaggedness are the generator's defaults (not fitted); the
    drawn crack width of the photo is the analysis's ``crack_width_px``; the merges of a
    circle with c crossings are those of the 64-crossing table (per crossing).
* crossing profiles n(r): cracks branch as the generator grows them (per step probability p at
  depth 0, p**decay**d at depth d; a branch turns one crossing into two). The expected number of
  cracks after s steps comes from the exact per-depth recursion, read at ``rho - 1/2`` for a
  radius of rho steps (as for the photo counts); the increments of the observed
  profile between successive radii are Poisson with mean ``c(r_prev) (T(s)/T(s_prev) - 1)``
  (branching is Markov in the current count, so increments are close to independent). The
  profile has no crowding model: its crowded circles are left out, and the counts are replaced
  by their isotonic fit (non-decreasing outwards; :func:`_profile_points`). The growth T
  matches the generator's own crossings within 1% (1 to 19 steps). On rendered photos of
  patterns generated with p = 0.02 the fit gives p 0.022 to 0.024 (calibration/README.md).
* ring radii: the pattern's i-th ring lies at ``log r_i ~ Normal(log(ring_scale r0_phys) +
  i log(ring_growth), ring_scatter)``, r0_phys the physics default of
  :func:`glassfrac.params.pattern_params`. A photo does not show every ring: one inside the
  crushed zone cannot be seen (the observation's ``ring_floor``), an arc that covers too little
  of a turn or is faint is not found, and a clutter arc can be taken for a ring. So the found
  radii, inner first, are aligned with the pattern's rings (the m-th found ring is not taken
  for the m-th ring): each ring outside the floor is found with probability RING_SEEN, a
  found radius is no ring of the pattern with probability RING_SPURIOUS (uniform in log radius
  out to the reach), and the likelihood sums over every increasing assignment of found radii
  to rings (a forward recursion over the rings, :func:`_ring_log_lik`). Rings missed between
  found ones count against the assignment; rings beyond the last found one do not (a pattern
  has only so many rings).
* ring counts without radii: Poisson around the number of rings ``r0 g^i`` inside the reach,
  ``softplus(log(reach / r0) / log g + 1/2)`` (the smooth version of floor(x) + 1).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import gammaln
from scipy.optimize import isotonic_regression
from scipy.special import gammaln as gammaln_np

from .._errors import GlassfracError
from ..materials import Material
from ..physics import v_star

__all__ = [
    "PARAMETERS",
    "PARAMETER_NAMES",
    "Prior",
    "Observation",
    "ObservationData",
    "build_data",
    "to_natural",
    "natural_values",
    "to_unconstrained",
    "log_prior",
    "log_likelihood",
    "log_posterior",
    "log_posterior_batch",
    "pointwise",
    "expected_branch_growth",
    "expected_observed_count",
    "expected_observed_moments",
    "branch_growth_moments",
    "merge_variance",
    "merge_variance_table",
    "visible_kernel",
    "visible_pmf",
    "visible_count",
    "merge_probability",
    "merge_probability_table",
    "lateral_sd_steps",
    "MAX_DEPTH",
    "MAX_STEPS",
]

# Depths of branching tracked; p**(2**6) is below 1e-100 for any p < 0.5.
MAX_DEPTH = 6
# Steps of the branching table; radii further out use the last entry (a pane's half-diagonal
# is 30 steps at the default step of 1/60 of the diagonal).
MAX_STEPS = 96
_GH_X, _GH_W = np.polynomial.hermite.hermgauss(9)
# The ring alignment (module docstring, _ring_log_lik): the pattern's rings an assignment may
# use (at growth 1.2 the last is 15 times as far out as the first), the chance that a ring
# outside the floor is found, the chance that a found ring is none of the pattern's, and the
# width [log radius] of the floor's soft edge. On 60 rendered easy photos of generated breaks (soda-lime and
# PMMA, 1000 px, as in benchmarks/calibrate_photos.py) the analysis found 0.90 of the
# pattern's rings outside 1.3 crushed-zone radii and inside its last found ring, 6 of its 277
# rings were none of the pattern's, and on 0.33 of the photos the m-th found ring was not the
# pattern's m-th (a ring in the crushed zone or one missed), which the model that took it for
# the m-th read as ring_scatter 0.24 where the generator's spread is 0.05. The constants lean
# to worse photos than these renders: 0.85 and 0.05. The fit hardly depends on them: on
# calibrate_photos.py's photos (seeds 0-2, MAP), RING_SEEN from 0.6 to 0.95 and RING_SPURIOUS
# from 0.01 to 0.15 moved ring_scale and ring_growth by about 0.001 and ring_scatter by under
# 0.002.
RING_INDICES = 16
RING_SEEN = 0.85
RING_SPURIOUS = 0.05
RING_EDGE = 0.15
_LOG_ZERO = -1.0e30


@dataclasses.dataclass(frozen=True)
class Prior:
    """A prior on one parameter: ``transform`` maps natural -> unconstrained, where the prior
    is Normal(loc, scale). ``offset`` shifts before the transform (ring_growth: g - 1)."""

    name: str
    transform: str  # "log" | "logit"
    loc: float
    scale: float
    meaning: str
    offset: float = 0.0

    @property
    def median(self) -> float:
        return math.exp(self.loc) + self.offset if self.transform == "log" else 1 / (1 + math.exp(-self.loc))

    def describe(self) -> str:
        if self.transform == "log":
            inner = f"{self.name} - {self.offset:g}" if self.offset else self.name
            return f"lognormal on {inner}: median {math.exp(self.loc):.4g}, sd(log) {self.scale:g}"
        return f"logit-normal: median {1 / (1 + math.exp(-self.loc)):.4g}, sd(logit) {self.scale:g}"


PARAMETERS: tuple[Prior, ...] = (
    Prior("k", "log", math.log(1.7), 1.0, "prefactor of n = k V*^beta"),
    Prior("beta", "log", math.log(0.5), 0.5, "exponent of n = k V*^beta"),
    Prior("dispersion", "log", math.log(30.0), 1.5, "negative-binomial r (var = m + m^2/r)"),
    Prior("branch_prob", "logit", math.log(0.02 / 0.98), 1.5, "branching probability per step"),
    Prior("branch_decay", "log", math.log(2.0), 0.3, "children branch with p**decay"),
    Prior("ring_scale", "log", 0.0, 0.7, "first-ring radius / physics default sqrt(c h tau)"),
    Prior("ring_growth", "log", math.log(0.6), 0.5, "ratio of successive ring radii", offset=1.0),
    Prior("ring_scatter", "log", math.log(0.1), 1.0, "sd of log ring radius about r0 g^i"),
)
PARAMETER_NAMES = tuple(p.name for p in PARAMETERS)
_INDEX = {name: i for i, name in enumerate(PARAMETER_NAMES)}


def to_natural_one(prior: Prior, u):
    if prior.transform == "log":
        return jnp.exp(u) + prior.offset
    return jax.nn.sigmoid(u)


def natural_values(u) -> dict[str, np.ndarray]:
    """:func:`to_natural` in NumPy, for host-side summaries: eager JAX would compile a small
    program per operation and shape, seconds in all on a busy machine."""
    u = np.asarray(u, dtype=float)
    out = {}
    for i, p in enumerate(PARAMETERS):
        ui = u[..., i]
        out[p.name] = np.exp(ui) + p.offset if p.transform == "log" else 1.0 / (1.0 + np.exp(-ui))
    return out


def to_natural(u) -> dict[str, Any]:
    """Natural-scale parameters from an unconstrained vector (..., 8)."""
    u = jnp.asarray(u)
    return {p.name: to_natural_one(p, u[..., i]) for i, p in enumerate(PARAMETERS)}


def to_unconstrained(values: dict[str, float]) -> np.ndarray:
    """The unconstrained vector of natural-scale ``values`` (missing names: prior median)."""
    out = np.empty(len(PARAMETERS))
    for i, p in enumerate(PARAMETERS):
        v = float(values.get(p.name, p.median))
        if p.transform == "log":
            if not v > p.offset:
                raise GlassfracError(f"{p.name} must be > {p.offset:g}, got {v!r}")
            out[i] = math.log(v - p.offset)
        else:
            if not 0 < v < 1:
                raise GlassfracError(f"{p.name} must be in (0, 1), got {v!r}")
            out[i] = math.log(v / (1 - v))
    return out


def _log_jacobian(u):
    """log |d natural / d u|, summed: what the density gains on the unconstrained scale."""
    total = 0.0
    for i, p in enumerate(PARAMETERS):
        if p.transform == "log":
            total = total + u[i]
        else:
            total = total + jax.nn.log_sigmoid(u[i]) + jax.nn.log_sigmoid(-u[i])
    return total


def log_prior(u):
    """Log prior density of the natural parameters, evaluated at unconstrained ``u`` (no
    Jacobian; see :func:`log_posterior`)."""
    total = 0.0
    for i, p in enumerate(PARAMETERS):
        z = (u[i] - p.loc) / p.scale
        # Density of the natural value: the Normal density of u times |du/dx|.
        total = total - 0.5 * z**2 - math.log(p.scale * math.sqrt(2 * math.pi)) - _log_jacobian_one(p, u[i])
    return total


def _log_jacobian_one(p: Prior, ui):
    if p.transform == "log":
        return ui
    return jax.nn.log_sigmoid(ui) + jax.nn.log_sigmoid(-ui)


@dataclasses.dataclass
class Observation:
    """One photo or hand count, ready for the model (SI units).

    Attributes:
        row, label: where it came from in the manifest.
        material, thickness [m], speed [m/s], speed_sigma [m/s].
        step: the generator's step for this pane [m] (crossing radii are counted in steps).
        ring_r0: the physics default of the first ring radius [m].
        reach: how far rings can reach [m] (half the smaller pane side).
        n_radial: radial count, or None.
        crossings: (radius [m], count) pairs of the crossing profile, outside the crushed zone.
        ring_radii: ring radii [m], inner first (not necessarily every ring of the pattern).
        ring_floor: radius [m] inside which no ring can be seen (a photo's crushed zone; 0
            for hand-measured radii).
        n_rings: ring count (used when there are no ring radii), or None.
        photo_sha256, measurement: the photo's hash and the extraction result (photos only).
            With a measurement, ``n_radial`` is the count of visible lines on the circle of
            ``measurement["count_radius_px"]`` (see the module docstring) unless the row gave a
            hand count; ``crack_width_px`` (median crack width [px]) sets the crowding.
        pixel_scale: metres per photo pixel (manifest or measurement), or None.
        curviness, jaggedness: the generator's walk for this pane (its defaults), which sets
            how far crossings wander sideways from the even spacing of the radials.
    """

    row: int
    label: str
    material: Material
    material_name: str
    thickness: float
    speed: float
    speed_sigma: float
    step: float
    ring_r0: float
    reach: float
    n_radial: int | None = None
    crossings: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    ring_radii: list[float] = dataclasses.field(default_factory=list)
    ring_floor: float = 0.0
    n_rings: int | None = None
    photo: str | None = None
    photo_sha256: str | None = None
    measurement: dict | None = None
    pixel_scale: float | None = None
    curviness: float = 0.05
    jaggedness: float = 0.15


class ObservationData(eqx.Module):
    """Observations as fixed-shape arrays with masks (so one compiled log-probability serves
    every data set of the same padded size).

    Shapes: N observations, J crossing radii, M rings per observation.
    """

    v_star: jax.Array  # (N,) nominal V*
    log_speed_sigma: jax.Array  # (N,) sd of log speed (relative speed uncertainty)
    n_radial: jax.Array  # (N,)
    radial_mask: jax.Array  # (N,)
    cross_steps: jax.Array  # (N, J) radius in generator steps
    cross_count: jax.Array  # (N, J)
    cross_mask: jax.Array  # (N, J) valid increment from j-1 to j (j >= 1)
    ring_log_ratio: jax.Array  # (N, M) log(r_i / r0_phys)
    ring_mask: jax.Array  # (N, M)
    ring_log_floor: jax.Array  # (N,) log(ring_floor / r0_phys), very low without a floor
    ring_count: jax.Array  # (N,)
    ring_count_mask: jax.Array  # (N,)
    ring_log_reach: jax.Array  # (N,) log(reach / r0_phys)
    # Photo counts (see the module docstring): the branching table's entry at the counting
    # radius, merge distance and sideways sd over the circle's circumference.
    count_steps: jax.Array  # (N,) max(rho - 1/2, 0): where the branching table is read
    count_branch_mask: jax.Array  # (N,) apply the branching factor
    crowd_delta: jax.Array  # (N,) delta / C
    crowd_sigma: jax.Array  # (N,) sigma / C
    crowd_mask: jax.Array  # (N,) apply the crowding factor
    # The photo-count likelihood (module docstring): rows counted by the measurement model,
    # and the kernel P(V = observed | C = c) over each row's window of crossing counts c. The
    # windows are cut into chunks of _KERNEL_CHUNK consecutive counts, one row of a dense
    # (R, _KERNEL_CHUNK) table each (R padded to a multiple of 32; entries past a window's
    # end have kernel_log = -inf); kernel_chunks lists each observation's chunks (index R:
    # none).
    photo_mask: jax.Array  # (N,)
    kernel_start: jax.Array  # (R,) first c of the chunk
    kernel_row: jax.Array  # (R,) int, the observation of each chunk
    kernel_chunks: jax.Array  # (N, K) int, the chunks of each observation (R past its last)
    kernel_c: jax.Array  # (R, _KERNEL_CHUNK) c
    kernel_log: jax.Array  # (R, _KERNEL_CHUNK) log K(c) - log c!, -inf past the window
    # Photo counts whose centre the analysis found itself: such a photo reports a count only
    # when at least 2 cracks leave the centre (glassfrac.photo's MIN_FOUND_RADIALS; else "no
    # star"), so the count's law is truncated below 2 (see _photo_log_lik).
    found_mask: jax.Array  # (N,)
    # Whether any row has a photo count (without, the photo term is skipped).
    has_photo: bool = eqx.field(static=True, default=False)

    @property
    def size(self) -> int:
        return int(self.v_star.shape[0])

    def informs(self) -> dict[str, bool]:
        """Which parameters the data constrain (the others keep their prior)."""
        counts = bool(np.asarray(self.radial_mask).sum() > 0)
        cross = bool(np.asarray(self.cross_mask).sum() > 0)
        rings = bool(np.asarray(self.ring_mask).sum() > 0)
        ring_counts = bool(np.asarray(self.ring_count_mask).sum() > 0)
        many_rings = bool((np.asarray(self.ring_mask).sum(axis=1) >= 2).any())
        # Photo counts at a known counting radius depend on branching too.
        branch_counts = bool((np.asarray(self.radial_mask) * np.asarray(self.count_branch_mask)).sum() > 0)
        return {
            "k": counts,
            "beta": counts,
            "dispersion": counts,
            "branch_prob": cross or branch_counts,
            "branch_decay": cross or branch_counts,
            "ring_scale": rings or ring_counts,
            "ring_growth": many_rings or ring_counts,
            "ring_scatter": rings,
        }


def build_data(observations: list[Observation], *, pad_to: int | None = None) -> ObservationData:
    """Arrays for the model from a list of observations (``pad_to``: pad N for reuse of the
    compiled function; padded rows are masked out)."""
    if not observations:
        raise GlassfracError("no usable observations: every row was left out (see the list above)")
    # Shapes are rounded up (N to a multiple of 32, J and M to multiples of 16 and 8) so data
    # sets of similar size share one compiled log-probability, MAP solver and sampler. Data
    # without profiles or rings get one masked column: padding costs every sampler call.
    n = max(len(observations), pad_to or 0)
    n = -(-n // 32) * 32
    J = max(len(o.crossings) for o in observations)
    J = -(-J // 16) * 16 if J else 1
    M = max(len(o.ring_radii) for o in observations)
    M = -(-M // 8) * 8 if M else 1
    vs = np.ones(n)
    sig = np.zeros(n)
    nr = np.zeros(n)
    rmask = np.zeros(n)
    cs = np.zeros((n, J))
    cc = np.zeros((n, J))
    cm = np.zeros((n, J))
    rl = np.zeros((n, M))
    floor = np.full(n, -30.0)
    rm = np.zeros((n, M))
    rc = np.zeros(n)
    rcm = np.zeros(n)
    reach = np.zeros(n)
    c_index = np.zeros(n)
    c_branch = np.zeros(n)
    c_delta = np.zeros(n)
    c_sigma = np.zeros(n)
    c_mask = np.zeros(n)
    p_mask = np.zeros(n)
    found = np.zeros(n)
    kernels: list[tuple[int, np.ndarray] | None] = [None] * n
    for i, o in enumerate(observations):
        photo = _photo_count_terms(o)
        if photo is not None:
            c_index[i], c_branch[i], c_delta[i], c_sigma[i], c_mask[i] = photo
            if c_branch[i] > 0 or c_mask[i] > 0:
                p_mask[i] = 1.0
                found[i] = 0.0 if o.measurement.get("center_given", True) else 1.0
                kernels[i] = visible_kernel(int(o.n_radial), c_delta[i], c_sigma[i])
        vs[i] = float(v_star(o.material, o.thickness, o.speed))
        sig[i] = math.log1p(o.speed_sigma / o.speed) if o.speed_sigma > 0 else 0.0
        if o.n_radial is not None:
            nr[i] = o.n_radial
            rmask[i] = 1.0
        prof = _profile_points(o)
        for j, (r, c) in enumerate(prof):
            cs[i, j] = r / o.step
            cc[i, j] = c
            cm[i, j] = 1.0 if j >= 1 and prof[j - 1][1] > 0 else 0.0
        radii = sorted(x for x in o.ring_radii if x > 0)
        for m, r in enumerate(radii):
            rl[i, m] = math.log(r / o.ring_r0)
            rm[i, m] = 1.0
        if not radii and o.n_rings is not None:
            rc[i] = o.n_rings
            rcm[i] = 1.0
        reach[i] = math.log(o.reach / o.ring_r0)
        if o.ring_floor > 0:
            floor[i] = math.log(o.ring_floor / o.ring_r0)
    # Windows cut into chunks, the rows of a dense table: fixed shapes that vmap over walkers
    # reduces along an axis, with little padding however the windows' widths vary.
    W = _KERNEL_CHUNK
    ch_start, ch_row, ch_log = [], [], []
    per_row: list[list[int]] = [[] for _ in range(n)]
    for i, k in enumerate(kernels):
        if k is not None:
            lo, kern = k
            log_k = np.log(np.maximum(kern, 1e-300)).clip(_NO_KERNEL, 0.0)
            for j in range(0, len(kern), W):
                part = log_k[j:j + W]
                c = lo + j + np.arange(len(part), dtype=float)
                row = np.full(W, -np.inf)
                row[:len(part)] = part - gammaln_np(c + 1.0)
                per_row[i].append(len(ch_row))
                ch_start.append(float(lo + j))
                ch_row.append(i)
                ch_log.append(row)
    R = max(-(-len(ch_row) // 32) * 32, 32)
    K = max(max(len(x) for x in per_row), 1)
    pad = R - len(ch_row)
    k_start = np.array(ch_start + [0.0] * pad)
    k_row = np.array(ch_row + [0] * pad, dtype=np.int32)
    k_log = np.concatenate([np.array(ch_log).reshape(-1, W), np.full((pad, W), -np.inf)])
    k_c = k_start[:, None] + np.arange(W, dtype=float)[None, :]
    k_chunks = np.full((n, K), R, dtype=np.int32)
    for i, x in enumerate(per_row):
        k_chunks[i, :len(x)] = x
    f = jnp.asarray
    return ObservationData(
        v_star=f(vs), log_speed_sigma=f(sig), n_radial=f(nr), radial_mask=f(rmask),
        cross_steps=f(cs), cross_count=f(cc), cross_mask=f(cm), ring_log_ratio=f(rl),
        ring_mask=f(rm), ring_log_floor=f(floor), ring_count=f(rc), ring_count_mask=f(rcm),
        ring_log_reach=f(reach), count_steps=f(c_index), count_branch_mask=f(c_branch),
        crowd_delta=f(c_delta), crowd_sigma=f(c_sigma), crowd_mask=f(c_mask),
        photo_mask=f(p_mask), found_mask=f(found), kernel_start=f(k_start), kernel_row=f(k_row),
        kernel_chunks=f(k_chunks), kernel_c=f(k_c), kernel_log=f(k_log),
        has_photo=bool(p_mask.any()),
    )


def _positive(o: Observation, name: str, value, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        need = ">= 0" if allow_zero else "> 0"
        raise GlassfracError(
            f"row {o.row} ({o.label}): the photo measurement's {name} must be a finite number "
            f"{need} px, got {value!r}; re-run the extraction (delete the extraction cache) or "
            "give the count by hand in radial_count"
        )
    return v


def _photo_count_terms(o: Observation):
    """(branch table position, branch mask, delta / C, sigma / C, crowd mask) of a photo count,
    or None when the radial count is not a photo measurement (hand counts count n)."""
    m = o.measurement
    if m is None or o.n_radial is None or m.get("count_radius_px") is None:
        # No counting radius (a measurement cached before the analysis reported it): the
        # count is taken as a count of radials, as hand counts are.
        return None
    r_px = _positive(o, "count_radius_px", m["count_radius_px"])
    circumference = 2.0 * math.pi * r_px
    index, branch, sigma_px = 0.0, 0.0, 0.0
    scale = o.pixel_scale
    if scale is not None:
        if not (math.isfinite(float(scale)) and float(scale) > 0):
            raise GlassfracError(f"row {o.row} ({o.label}): pixel scale must be > 0 m/px, got {scale!r}")
        rho = r_px * float(scale) / o.step  # counting radius in generator steps
        index = min(max(rho - 0.5, 0.0), float(MAX_STEPS))
        branch = 1.0
        sigma_px = lateral_sd_steps(rho, o.curviness, o.jaggedness) * o.step / float(scale)
    width = m.get("crack_width_px")
    if width is None:
        return index, branch, 0.0, 0.0, 0.0
    delta = _positive(o, "crack_width_px", width, allow_zero=True) + 1.0
    return index, branch, delta / circumference, sigma_px / circumference, 1.0


# A photo's crossing profile is read where its circles are not crowded: where more than this
# share of the neighbouring crossings are closer than the merge distance (merge table), cracks
# that thin out outwards would pass for branching (the profile has no crowding model).
PROFILE_MAX_MERGED = 0.03


def _profile_points(o: Observation) -> list[tuple[float, float]]:
    """The crossing profile of an observation as the model reads it: sorted by radius, the
    crowded circles of a photo (more than PROFILE_MAX_MERGED of the gaps below the merge
    distance, when the analysis gave its crack width and the photo its scale) left out, and
    the counts replaced by their isotonic (least-squares non-decreasing) fit. Cracks only
    multiply outwards in the model, so a circle that shows fewer crossings than one inside it
    is off (a faint stretch or a crack's end missed, a clutter run counted): read literally,
    every dip and recovery would count as new branches. Raising each count to the largest one
    inside it instead keeps every count that is too high and so ratchets the noise up: on
    benchmarks/calibrate_photos.py's photos (seeds 0-2, MAP) branch_prob came out 0.034, 0.035
    and 0.033 that way, 0.024, 0.022 and 0.022 with the isotonic fit (generator: 0.02). From
    the render's true crossings of 60 such photos (crowded circles left out; crossings whose
    strokes touch count once) they give 0.017 and 0.013: where there is no noise to average
    out, the isotonic fit also pools the dips of a young branch that still touches its
    parent."""
    prof = sorted(o.crossings)
    width = o.measurement.get("crack_width_px") if o.measurement else None
    if prof and width is not None and o.pixel_scale:
        delta = (float(width) + 1.0) * float(o.pixel_scale)
        table = merge_probability_table()[2]
        kept = []
        for r, c in prof:
            sigma = lateral_sd_steps(r / o.step, o.curviness, o.jaggedness) * o.step
            per = c / (2.0 * math.pi * r)
            if float(_table_lookup_np(table, per * delta, per * sigma)) <= PROFILE_MAX_MERGED:
                kept.append((r, c))
        prof = kept
    if not prof:
        return []
    fit = isotonic_regression([float(c) for _, c in prof]).x
    return [(r, float(c)) for (r, _), c in zip(prof, fit)]


def lateral_sd_steps(rho: float, curviness: float, jaggedness: float) -> float:
    """Sideways sd [generator steps] of a crack where it crosses the circle of radius ``rho``
    steps, from the generator's walk (:mod:`glassfrac.pattern._generate`).

    Point ``k`` of a crack is the sum of ``k`` steps whose headings turn by
    ``curviness * z`` each (sideways ``sum_l (k - l + 1) z_l`` steps of curviness: variance
    ``c^2 k (k + 1) (2 k + 1) / 6``) plus its own jitter ``jaggedness * z`` (not the impact
    point, k = 0). The circle at ``rho = j + f`` crosses the segment from point j to j + 1, at
    ``(1 - f) P_j + f P_{j+1}`` (covariance of the walk parts ``c^2 j (j + 1) (j + 2) / 3``).
    """
    rho = float(rho)
    if not (math.isfinite(rho) and rho >= 0):
        raise GlassfracError(f"counting radius must be >= 0 steps, got {rho!r}")
    j = math.floor(rho)
    f = rho - j

    def s2(k):
        return k * (k + 1) * (2 * k + 1) / 6.0

    cov = j * (j + 1) * (j + 2) / 3.0
    walk = curviness**2 * ((1 - f) ** 2 * s2(j) + f**2 * s2(j + 1) + 2 * f * (1 - f) * cov)
    jitter = jaggedness**2 * ((1 - f) ** 2 * (1.0 if j >= 1 else 0.0) + f**2)
    return math.sqrt(walk + jitter)


# Grid of the merge table: x = delta / spacing, s = sideways sd / spacing.
_MERGE_X = np.linspace(0.0, 8.0, 161)
_MERGE_S = np.concatenate([np.linspace(0.0, 1.0, 21), np.linspace(1.1, 2.0, 10), [2.5, 3.0, 4.0]])


@functools.lru_cache(maxsize=None)
def _merge_tables(points: int = 64, reps: int = 2000, seed: int = 0):
    """The simulation behind :func:`merge_probability_table` and :func:`merge_variance_table`:
    ``reps`` circles of ``points`` crossings at the generator's jittered even spacing moved
    sideways by a Gaussian, sorted; per (x, s) the fraction of gaps below x and the variance,
    across circles, of the number of gaps below x, per crossing."""
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-0.25, 0.25, (reps, points))
    z = rng.standard_normal((reps, points))
    base = np.arange(points)
    prob = np.empty((_MERGE_X.size, _MERGE_S.size))
    var = np.empty_like(prob)
    for j, sd in enumerate(_MERGE_S):
        pos = np.sort(np.mod(base + jitter + sd * z, points), axis=1)
        gaps = np.diff(np.concatenate([pos, pos[:, :1] + points], axis=1), axis=1)
        gaps.sort(axis=1)
        # short[c, i]: gaps below x[i] on circle c.
        short = np.stack([np.searchsorted(g, _MERGE_X, side="left") for g in gaps])
        prob[:, j] = short.mean(axis=0) / points
        var[:, j] = short.var(axis=0) / points
    return prob, var


@functools.lru_cache(maxsize=None)
def merge_probability_table(points: int = 64, reps: int = 2000, seed: int = 0):
    """``(x, s, P)``: the probability ``P[i, j]`` that the gap between neighbouring crossings
    is below ``x[i]`` mean spacings when the crossings sit at the generator's jittered even
    spacing (``i + U(-1/4, 1/4)``, :func:`glassfrac.pattern.generate`'s initial angles) moved
    by a Gaussian of sd ``s[j]`` spacings, sorted around the circle.

    Computed once by simulation in NumPy (``reps`` circles of ``points`` crossings, 128,000
    gaps per column, fixed seed: the table is the same on every run; its Monte Carlo error is
    below 0.002). Limits: ``P(0, s) = 0``; with ``s = 0`` the exact form is the CDF of the
    triangular gap ``1 + U - U'`` (no merge below half a spacing, all merge above 1.5); large
    ``s`` tends to independent uniform angles, ``1 - exp(-x)``.
    """
    return _MERGE_X.copy(), _MERGE_S.copy(), _merge_tables(points, reps, seed)[0]


@functools.lru_cache(maxsize=None)
def merge_variance_table(points: int = 64, reps: int = 2000, seed: int = 0):
    """``(x, s, Q)``: the variance of the number of merged gaps (gaps below ``x[i]``
    spacings) on a circle of c crossings is ``c Q[i, j]``, from the same simulation as
    :func:`merge_probability_table` (2000 circles per entry: about 3% Monte Carlo error).

    Q is well below the binomial ``P (1 - P)``: the gaps around a circle add up to its
    circumference, so a short gap makes its neighbours long (at ``x = 1``, Q is about
    ``P (1 - P) / 3``). ``Q(0, s) = 0``; with ``s = 0``, 0 above ``x = 1.5`` (all merge).
    """
    return _MERGE_X.copy(), _MERGE_S.copy(), _merge_tables(points, reps, seed)[1]


def _table_lookup_np(table, x, s):
    """Bilinear lookup in a merge table in NumPy (the same interpolation and clamping as
    :func:`merge_probability`), for the kernels built with the data."""
    x = np.asarray(x, dtype=float)
    ix = np.clip(x / (_MERGE_X[1] - _MERGE_X[0]), 0.0, _MERGE_X.size - 1.0)
    js = np.interp(np.asarray(s, dtype=float), _MERGE_S, np.arange(_MERGE_S.size, dtype=float))
    ix, js = np.broadcast_arrays(ix, js)
    i0 = np.minimum(np.floor(ix).astype(int), _MERGE_X.size - 2)
    j0 = np.minimum(np.floor(js).astype(int), _MERGE_S.size - 2)
    fx, fs = ix - i0, js - j0
    return ((1 - fx) * (1 - fs) * table[i0, j0] + fx * (1 - fs) * table[i0 + 1, j0]
            + (1 - fx) * fs * table[i0, j0 + 1] + fx * fs * table[i0 + 1, j0 + 1])


# Where the kernel of a photo count cannot produce the observed count (log P; exp() is 0).
_NO_KERNEL = -1.0e3
# The kernel keeps the crossing counts where it is above this fraction of its largest value.
_KERNEL_CUT = 1e-6
# Crossing counts for which the kernel is evaluated, and the widest window kept per row.
_KERNEL_MAX_C = 2048
_KERNEL_MAX_WIDTH = 256
# Crossing counts per chunk of a window in the likelihood's table (ObservationData).
_KERNEL_CHUNK = 32
# Smallest sd of the discretised normal in the kernel: its mean is then within 0.002 of the
# target and its variance within 0.3 % of b^2 + 1/12 (Poisson summation).
_KERNEL_B0 = 0.5


def _discretised_normal(v, a, b):
    """P(V = v) for V = the nearest integer to Normal(a, b^2), the cells below 0 folded into
    v = 0. NumPy, broadcasting."""
    from scipy.special import ndtr

    v = np.asarray(v, dtype=float)
    upper = ndtr((v + 0.5 - a) / b)
    lower = np.where(v <= 0, 0.0, ndtr((v - 0.5 - a) / b))
    return np.where(v < 0, 0.0, upper - lower)


def visible_pmf(v, a, t):
    """P(V = v) of the visible count V given the crossings: an integer distribution with mean
    ``a`` and variance ``t`` (the conditional mean and variance of the visible lines).

    * ``t`` at most ``f (1 - f)`` (f the fractional part of a, the least variance an integer
      with mean a can have): the two integers around a, with weights ``1 - f`` and ``f``;
    * ``t`` above the variance of the discretised normal of sd 1/2 about a: that normal with
      ``b^2 = t - 1/12`` (Sheppard's correction of rounding);
    * between: the mixture of the two with the weight that matches t.

    NumPy, broadcasting over ``v``, ``a``, ``t``.
    """
    v, a, t = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v, a, t)))
    fl = np.floor(a)
    f = a - fl
    two = np.where(v == fl, 1.0 - f, 0.0) + np.where(v == fl + 1, f, 0.0)
    t_min = f * (1.0 - f)
    # Exact moments of the discretised normal of sd B0 about a (on the integers near a).
    grid = fl[..., None] + np.arange(-8, 10)
    pn = _discretised_normal(grid, a[..., None], _KERNEL_B0)
    mean_n = (pn * grid).sum(-1)
    var_n = (pn * (grid - mean_n[..., None]) ** 2).sum(-1)
    lam = np.clip((t - t_min) / np.maximum(var_n - t_min, 1e-12), 0.0, 1.0)
    mixed = lam * _discretised_normal(v, a, _KERNEL_B0) + (1.0 - lam) * two
    wide = _discretised_normal(v, a, np.sqrt(np.maximum(t - 1.0 / 12.0, _KERNEL_B0**2)))
    return np.where(t >= var_n, wide, mixed)


def visible_moments_np(c, delta_over_c, sigma_over_c):
    """Mean and variance of the visible lines given ``c`` crossings (NumPy): mean
    :func:`visible_count` (``c (1 - P) + P^c``), variance ``c Q`` of
    :func:`merge_variance_table` (0 for c <= 1: no gap can merge)."""
    c = np.asarray(c, dtype=float)
    x, s = c * delta_over_c, c * sigma_over_c
    prob = _table_lookup_np(merge_probability_table()[2], x, s)
    q = _table_lookup_np(merge_variance_table()[2], x, s)
    mean = c * (1.0 - prob) + np.exp(c * np.log(np.clip(prob, 1e-300, 1.0)))
    mean = np.where(c <= 1, c, mean)
    var = np.where(c <= 1, 0.0, c * q)
    return mean, var


def visible_kernel(v: int, delta_over_c: float, sigma_over_c: float):
    """``(start, K)``: ``K[j] = P(V = v | C = start + j)``, the probability that a circle
    crossed ``start + j`` times shows ``v`` lines (:func:`visible_pmf` with the moments of
    :func:`visible_moments_np`), over the window of crossing counts where it is above 1e-6
    of its largest value
    (its first run, at most ``_KERNEL_MAX_WIDTH`` counts from the lowest; wider only when
    the circle is so crowded that any number of crossings shows about as many lines). Without crowding
    (``delta = 0``) the kernel is 1 at ``c = v`` only."""
    c = np.arange(_KERNEL_MAX_C, dtype=float)
    a, t = visible_moments_np(c, delta_over_c, sigma_over_c)
    k = visible_pmf(v, a, t)
    idx = np.flatnonzero(k > _KERNEL_CUT * k.max())
    if idx.size == 0:  # the observed count is out of reach: the nearest crossing count
        j = int(np.argmin(np.abs(a - v)))
        return j, np.array([1e-300])
    # The first run of such counts: on a crowded circle the visible count falls again once
    # the crossings merge faster than they come, so far more crossings can show v lines too;
    # that far side (several times more crossings than lines, where the crossings' law has
    # no mass at any plausible parameters) is left out unless it joins the first run.
    breaks = np.flatnonzero(np.diff(idx) > 1)
    lo = int(idx[0])
    hi = int(idx[breaks[0]]) if breaks.size else int(idx[-1])
    hi = min(hi, lo + _KERNEL_MAX_WIDTH - 1)
    return lo, k[lo:hi + 1].copy()


def _table_lookup(table, x, s):
    xs, ss = _MERGE_X, _MERGE_S
    x = jnp.asarray(x)
    ix = jnp.clip(x / (xs[1] - xs[0]), 0.0, xs.size - 1.0)
    js = jnp.interp(jnp.asarray(s), jnp.asarray(ss, x.dtype), jnp.arange(ss.size, dtype=x.dtype))
    ix, js = jnp.broadcast_arrays(ix, js)
    return jax.scipy.ndimage.map_coordinates(jnp.asarray(table, x.dtype), [ix, js], order=1,
                                             mode="nearest")


def merge_probability(x, s):
    """P(a gap between neighbouring crossings < merge distance), bilinear in the table of
    :func:`merge_probability_table`; ``x`` = merge distance / mean spacing, ``s`` = sideways
    sd / mean spacing (both clamped to the table: beyond ``x = 8`` P is 1 to 3e-4, beyond
    ``s = 4`` the angles are already close to independent). JAX, differentiable in both."""
    return _table_lookup(merge_probability_table()[2], x, s)


def merge_variance(x, s):
    """Q of :func:`merge_variance_table` (variance of the merged gaps per crossing), bilinear
    like :func:`merge_probability`. JAX."""
    return _table_lookup(merge_variance_table()[2], x, s)


def visible_count(m, delta_over_c, sigma_over_c):
    """Expected visible lines on a counting circle crossed ``m`` times, with merge distance
    and sideways sd given as fractions of its circumference C: ``m (1 - P) + P^m`` with
    ``P = merge_probability(m delta / C, m sigma / C)`` (gaps at least delta apart each end a
    line; when all merge there is one). ``delta -> 0`` gives ``m``."""
    m = jnp.asarray(m)
    p = merge_probability(m * delta_over_c, m * sigma_over_c)
    tiny = jnp.finfo(p.dtype).tiny
    all_merged = jnp.exp(m * jnp.log(jnp.clip(p, tiny, 1.0)))
    return m * (1.0 - p) + all_merged


def expected_branch_growth(branch_prob, branch_decay, steps: int = MAX_STEPS):
    """Expected number of crack ends per initial crack after s = 0..steps generator steps.

    A crack of depth d branches at each step with probability ``q_d = p**(decay**d)``; a branch
    ends it and starts two cracks of depth d + 1. The expected count per depth follows
    ``m_d(s+1) = m_d(s) (1 - q_d) + 2 q_{d-1} m_{d-1}(s)`` exactly.
    """
    depth = jnp.arange(MAX_DEPTH)
    log_q = jnp.log(branch_prob) * branch_decay**depth
    q = jnp.exp(log_q)
    m0 = jnp.zeros(MAX_DEPTH).at[0].set(1.0)

    def step(m, _):
        born = jnp.concatenate([jnp.zeros(1), 2.0 * q[:-1] * m[:-1]])
        m = m * (1.0 - q) + born
        return m, m.sum()

    _, totals = jax.lax.scan(step, m0, None, length=steps)
    return jnp.concatenate([jnp.ones(1), totals])


def branch_growth_moments(branch_prob, branch_decay, steps: int = MAX_STEPS):
    """``(T, S)``: mean and second moment of the number of crack ends one radial has after
    s = 0..steps generator steps (T is :func:`expected_branch_growth`).

    By first-step analysis of a crack of depth d with s steps left: it goes on (1 - q_d) or
    branches into two independent cracks of depth d + 1 (q_d), so
    ``M_d(s) = (1 - q_d) M_d(s-1) + 2 q_d M_{d+1}(s-1)`` and
    ``S_d(s) = (1 - q_d) S_d(s-1) + q_d (2 S_{d+1}(s-1) + 2 M_{d+1}(s-1)^2)``, from
    ``M_d(0) = S_d(0) = 1``; cracks below the deepest tracked level no longer branch.
    The variance per radial is ``S - T^2``.
    """
    depth = jnp.arange(MAX_DEPTH)
    q = jnp.exp(jnp.log(branch_prob) * branch_decay**depth)
    ones = jnp.ones(MAX_DEPTH + 1, dtype=q.dtype)

    def step(carry, _):
        m, s2 = carry
        m_new = (1.0 - q) * m[:-1] + 2.0 * q * m[1:]
        s_new = (1.0 - q) * s2[:-1] + q * (2.0 * s2[1:] + 2.0 * m[1:] ** 2)
        m = jnp.concatenate([m_new, m[-1:]])
        s2 = jnp.concatenate([s_new, s2[-1:]])
        return (m, s2), (m[0], s2[0])

    _, (mean, second) = jax.lax.scan(step, (ones, ones), None, length=steps)
    one = jnp.ones(1, dtype=q.dtype)
    return jnp.concatenate([one, mean]), jnp.concatenate([one, second])


def _photo_crossing_law(th, data: ObservationData, log_mean, mean_table, second_table,
                        log_speed_sigma):
    """Mean and negative-binomial r of the crossings C of each photo's counting circle (N,),
    from log n-bar at the nominal speed (N,): ``C`` is the sum over ``n ~ NB(n-bar_z,
    dispersion)`` radials of each one's crack ends at the counting radius (mean G, variance
    ``v1 = S - G^2`` from :func:`branch_growth_moments` at ``count_steps``), with
    ``n-bar_z = n-bar e^(beta s z)`` at the lognormal true speed (s the sd of log speed). So
    ``E C = G E n-bar_z`` and ``Var C = G^2 (E n-bar_z + E n-bar_z^2 / r) + v1 E n-bar_z
    + G^2 Var n-bar_z`` (lognormal moments), and C is taken as the negative binomial with
    those two moments (exact without branching and speed sd: r_C = dispersion); the speed sd
    of a few % widens the law of C by far less than its own scatter."""
    branch = data.count_branch_mask > 0
    grid = jnp.arange(mean_table.shape[0], dtype=mean_table.dtype)
    g = jnp.where(branch, jnp.interp(data.count_steps, grid, mean_table), 1.0)
    second = jnp.interp(data.count_steps, grid, second_table)
    v1 = jnp.where(branch, jnp.clip(second - g**2, 0.0, None), 0.0)
    bs2 = (th["beta"] * log_speed_sigma) ** 2
    m1 = jnp.exp(log_mean + 0.5 * bs2)  # E n-bar_z
    m2 = jnp.exp(2.0 * log_mean + 2.0 * bs2)  # E n-bar_z^2
    mu = g * m1
    # Var C - E C, written so that it stays positive and exact at no branching, no speed sd.
    excess = (g**2 - g + v1) * m1 + g**2 * (m2 / th["dispersion"] + m2 - m1**2)
    return mu, mu**2 / excess


def _photo_log_lik(th, data: ObservationData, mean_table, second_table):
    """log P(observed visible count) of each photo count (N,): the crossings' negative
    binomial (:func:`_photo_crossing_law`) pushed through the kernel P(V = v | C = c) stored
    with the data, ``log sum_c NB(c) K(c)`` over each row's window. The windows are stored
    in chunks (rows of a dense table, see :class:`ObservationData`): a log-sum-exp along
    each chunk, then one over each observation's chunks; one log and one exp per entry,
    everything else per chunk."""
    log_mean = jnp.log(th["k"]) + th["beta"] * jnp.log(data.v_star)
    mu, rc = _photo_crossing_law(th, data, log_mean, mean_table, second_table,
                                 data.log_speed_sigma)  # (N,)
    mu_ch, rc_ch = mu[data.kernel_row], rc[data.kernel_row]  # (R,)
    c = data.kernel_c  # (R, W)
    # log Gamma(c + r) - log Gamma(r): one log-gamma at the chunk's start, then the sum of
    # log(c' + r) for c' from the start to c - 1 (a running sum along the chunk).
    logs = jnp.log(c + rc_ch[:, None])
    rising = jnp.cumsum(logs, axis=1) - logs
    # The terms that do not depend on c, once per chunk.
    base = gammaln(data.kernel_start + rc_ch) - gammaln(rc_ch) - rc_ch * jnp.log1p(mu_ch / rc_ch)
    slope = jnp.log(mu_ch) - jnp.log(rc_ch + mu_ch)
    terms = base[:, None] + rising + c * slope[:, None] + data.kernel_log
    # Log-sum-exp shifts: any finite value gives the same sum, so no gradient through them.
    top_ch = jax.lax.stop_gradient(jnp.max(terms, axis=1))
    top_ch = jnp.where(top_ch > -jnp.inf, top_ch, 0.0)
    sum_ch = jnp.sum(jnp.exp(terms - top_ch[:, None]), axis=1)  # (R,)
    top_ch = jnp.concatenate([top_ch, jnp.full((1,), -jnp.inf, top_ch.dtype)])
    sum_ch = jnp.concatenate([sum_ch, jnp.zeros((1,), sum_ch.dtype)])
    tops, sums = top_ch[data.kernel_chunks], sum_ch[data.kernel_chunks]  # (N, K)
    photo = data.photo_mask > 0
    top = jnp.where(photo, jnp.max(tops, axis=1), 0.0)
    total = jnp.sum(sums * jnp.exp(tops - top[:, None]), axis=1)
    log_p = top + jnp.log(jnp.where(photo, total, 1.0))
    # A found centre needs 2 cracks leaving it (MIN_FOUND_RADIALS): the photos that show fewer
    # are left out as "no star", so the others' law is conditioned on V >= 2, with
    # P(V <= 1) = P(C <= 1) (no crossing shows no line and one shows one; two or more
    # crossings showing one line need them all merged, negligible on the few-crack circles
    # where this matters). Without it the lowest counts drop out and k comes out high.
    log_q = rc * jnp.log(rc / (rc + mu))  # log P(C = 0)
    p_low = jnp.exp(log_q) * (1.0 + rc * mu / (rc + mu))  # P(C <= 1)
    floor = jnp.log1p(-jnp.clip(p_low, 0.0, 1.0 - 1e-12))
    return log_p - jnp.where(photo & (data.found_mask > 0), floor, 0.0)


# Crossing counts summed over for the photo counts' means (reports and checks, not the fit).
_MOMENT_GRID = 1024


def expected_observed_moments(u, data: ObservationData):
    """Mean and variance of each observation's radial count at the nominal speed (N,), (N,):
    ``k V*^beta`` and ``m + m^2 / dispersion`` for hand counts; for photo counts, those of the
    visible lines, summed over the crossings' negative binomial on c = 0..1023 (the kernel's
    mean and variance, :func:`visible_count` and ``c Q``, given each c)."""
    th = to_natural(u)
    log_nbar = jnp.log(th["k"]) + th["beta"] * jnp.log(data.v_star)
    nbar = jnp.exp(log_nbar)
    hand_var = nbar + nbar**2 / th["dispersion"]
    mean_table, second_table = branch_growth_moments(th["branch_prob"], th["branch_decay"])
    mu, rc = _photo_crossing_law(th, data, log_nbar, mean_table, second_table, 0.0)
    mu, rc = mu[:, None], rc[:, None]
    c = jnp.arange(_MOMENT_GRID, dtype=nbar.dtype)[None, :]
    log_nb = (gammaln(c + rc) - gammaln(rc) - gammaln(c + 1.0) - rc * jnp.log1p(mu / rc)
              + c * (jnp.log(mu) - jnp.log(rc + mu)))
    w = jnp.exp(log_nb)
    crowded = data.crowd_mask[:, None] > 0
    dc = jnp.where(crowded, data.crowd_delta[:, None], 0.0)
    sc = jnp.where(crowded, data.crowd_sigma[:, None], 0.0)
    a = jnp.where(c <= 1, c, visible_count(c, dc, sc))
    t = jnp.where(c <= 1, 0.0, c * merge_variance(c * dc, c * sc))
    mean = jnp.sum(w * a, axis=1)
    var = jnp.sum(w * (a**2 + t), axis=1) - mean**2
    photo = data.photo_mask > 0
    return jnp.where(photo, mean, nbar), jnp.where(photo, var, hand_var)


def expected_observed_count(u, data: ObservationData):
    """Mean of each observation's radial count at the nominal speed (N,): ``k V*^beta`` for
    hand counts, the mean visible lines of the measurement model for photo counts."""
    return expected_observed_moments(u, data)[0]


expected_observed_count_jit = jax.jit(expected_observed_count)
expected_observed_moments_jit = jax.jit(expected_observed_moments)


def _radial_log_lik(th, data: ObservationData):
    """log P(n_radial) per observation, the speed integrated out by Gauss-Hermite quadrature.

    The negative binomial of :func:`glassfrac.physics.count_log_pmf`, split into the part that
    depends only on n and r (three log-gamma terms, evaluated once per observation) and the part
    that depends on the mean (evaluated at each quadrature node): log-gamma dominates the cost
    of the sampler's every call, and it does not change across the nodes.
    """
    r = th["dispersion"]
    n = data.n_radial
    coeff = gammaln(n + r) - gammaln(r) - gammaln(n + 1.0)
    scale = jnp.exp(jnp.sqrt(2.0) * data.log_speed_sigma[:, None] * _GH_X[None, :])
    log_mean = jnp.log(th["k"]) + th["beta"] * jnp.log(data.v_star[:, None] * scale)
    log_r_m = jnp.logaddexp(jnp.log(r), log_mean)  # log(r + m)
    nodes = r * (jnp.log(r) - log_r_m) + n[:, None] * (log_mean - log_r_m)
    log_w = jnp.log(_GH_W / math.sqrt(math.pi))[None, :]
    return coeff + jax.scipy.special.logsumexp(nodes + log_w, axis=1)


def pointwise(u, data: ObservationData) -> dict[str, jax.Array]:
    """Log-likelihood contributions per observation, by kind (for residuals and diagnostics)."""
    th = to_natural(u)
    # The branching table serves the photo counts and the crossing profiles.
    table, second = branch_growth_moments(th["branch_prob"], th["branch_decay"])
    # Radial counts, speed integrated out by Gauss-Hermite quadrature: hand counts (and photo
    # counts without scale or width) negative binomial around n-bar, photo counts through
    # the measurement model.
    radial = jnp.where(data.radial_mask > 0, _radial_log_lik(th, data), 0.0)
    if data.has_photo:
        radial = jnp.where(data.photo_mask > 0, _photo_log_lik(th, data, table, second), radial)

    # Crossing profile increments: cracks crossing radius rho (steps) have had ceil(rho) - 1
    # branching chances (as for the photo counts), T(ceil(rho) - 1); averaged over a radius
    # uncertain by +-1/2 step this is T interpolated at rho - 1/2.
    grid = jnp.arange(MAX_STEPS + 1, dtype=table.dtype)
    growth = jnp.interp(jnp.maximum(data.cross_steps - 0.5, 0.0), grid, table)
    prev_growth = jnp.concatenate([growth[:, :1], growth[:, :-1]], axis=1)
    prev_count = jnp.concatenate([data.cross_count[:, :1], data.cross_count[:, :-1]], axis=1)
    valid = data.cross_mask > 0
    # Masked entries get a harmless rate, so their (discarded) terms have finite gradients.
    rate = jnp.where(valid, prev_count * jnp.clip(growth / prev_growth - 1.0, 1e-12, None), 1.0)
    inc = jnp.where(valid, jnp.clip(data.cross_count - prev_count, 0.0, None), 0.0)
    pois = inc * jnp.log(rate) - rate - jax.scipy.special.gammaln(inc + 1.0)
    cross = jnp.sum(jnp.where(valid, pois, 0.0), axis=1)

    # Ring radii: lognormal around r0 g^i, aligned with the pattern's rings.
    rings = _ring_log_lik(th, data)

    # Ring counts without radii.
    x = (data.ring_log_reach - jnp.log(th["ring_scale"])) / jnp.log(th["ring_growth"])
    lam = jax.nn.softplus(x + 0.5) + 1e-6
    rc = data.ring_count * jnp.log(lam) - lam - jax.scipy.special.gammaln(data.ring_count + 1.0)
    ring_counts = jnp.where(data.ring_count_mask > 0, rc, 0.0)
    return {"radial": radial, "crossings": cross, "rings": rings, "ring_counts": ring_counts}


def _cum_log_sum_exp(x):
    """log(cumsum(exp(x))) along axis 1. (``jax.lax.cumlogsumexp`` is 20 times slower on the
    CPU, and the ring term is evaluated for every walker at every sampler step.) Entries that
    underflow are held at the smallest positive float, so their gradient is 0, not NaN."""
    top = jnp.max(x, axis=1, keepdims=True)
    tiny = jnp.finfo(x.dtype).tiny
    return jnp.log(jnp.maximum(jnp.cumsum(jnp.exp(x - top), axis=1), tiny)) + top


def _ring_log_lik(th, data: ObservationData) -> jax.Array:
    """Log-likelihood (N,) of each observation's found ring radii (module docstring): the
    sum over increasing assignments of found radii to the pattern's rings 0..RING_INDICES-1,
    each found radius also possibly spurious, by a forward recursion over the found radii.
    State k of a row: its last assigned radius is ring k - 1 (k = 0: none yet). Rows without
    radii give 0."""
    n = data.ring_log_ratio.shape[0]
    sd = th["ring_scatter"]
    mu = jnp.log(th["ring_scale"]) + jnp.arange(RING_INDICES) * jnp.log(th["ring_growth"])
    seen = RING_SEEN * jax.nn.sigmoid((mu[None, :] - data.ring_log_floor[:, None]) / RING_EDGE)
    log_seen = jnp.log(jnp.clip(seen, 1e-12, None))
    # cum_miss[:, k]: log of missing rings 0..k-1
    cum_miss = jnp.concatenate([jnp.zeros((n, 1)), jnp.cumsum(jnp.log1p(-seen), axis=1)], axis=1)
    # A spurious radius: uniform in log radius from the floor (or 100 times in) to the reach.
    lo = jnp.maximum(data.ring_log_floor, data.ring_log_reach - math.log(100.0))
    log_spurious = math.log(RING_SPURIOUS) - jnp.log(jnp.maximum(data.ring_log_reach - lo, 1.0))
    alpha = jnp.full((n, RING_INDICES + 1), _LOG_ZERO).at[:, 0].set(0.0)
    for m in range(data.ring_log_ratio.shape[1]):
        z = (data.ring_log_ratio[:, m:m + 1] - mu[None, :]) / sd
        emit = (log_seen - 0.5 * z**2 - jnp.log(sd) - 0.5 * math.log(2 * math.pi)
                + math.log1p(-RING_SPURIOUS))
        # Into ring j from any state k <= j, missing rings k..j-1 on the way.
        reach_j = _cum_log_sum_exp(alpha - cum_miss)[:, :RING_INDICES]
        real = emit + cum_miss[:, :RING_INDICES] + reach_j
        new = jnp.concatenate([jnp.full((n, 1), _LOG_ZERO), real], axis=1)
        new = jnp.logaddexp(new, alpha + log_spurious[:, None])
        alpha = jnp.where(data.ring_mask[:, m:m + 1] > 0, new, alpha)
    return jax.scipy.special.logsumexp(alpha, axis=1)


def log_likelihood(u, data: ObservationData):
    parts = pointwise(u, data)
    return sum(jnp.sum(v) for v in parts.values())


def log_posterior(u, data: ObservationData, jacobian: bool = True):
    """Log posterior at unconstrained ``u`` (8,). With ``jacobian`` (the default, what the
    sampler needs) it is the density of ``u``; without, the density of the natural parameters,
    whose maximum is the MAP reported."""
    lp = log_prior(u) + log_likelihood(u, data)
    if jacobian:
        lp = lp + _log_jacobian(u)
    return jnp.where(jnp.isfinite(lp), lp, -jnp.inf)


# Per-observation terms at one point (residual tables, reports).
pointwise_jit = jax.jit(pointwise)

# One compiled function per data shape, shared by every caller.
log_posterior_batch = jax.jit(jax.vmap(log_posterior, in_axes=(0, None)))


def _log_posterior_active(u_active, data, u_fixed, active):
    return log_posterior(u_fixed.at[active].set(u_active), data)


# The sampler's target over the parameters the data inform (the others are fixed here and
# drawn from their prior exactly: the likelihood does not depend on them).
log_posterior_active_batch = jax.jit(jax.vmap(_log_posterior_active, in_axes=(0, None, None, None)))
