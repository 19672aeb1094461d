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
  ``radial_count`` count n and keep the mean above). The negative binomial (same dispersion)
  is centred on :func:`visible_count` of ``m = k V*^beta G``:

  - branching, ``G``: crossings per radial at the counting radius, ``T(ceil(rho) - 1)`` of
    :func:`expected_branch_growth` with the fitted branch_prob and branch_decay, ``rho`` the
    counting radius in generator steps (``count_radius_px`` times the pixel scale over the
    step; a crack crosses the circle on its step ``ceil(rho)``, reached by the cracks alive
    after ``ceil(rho) - 1`` branching chances, checked against the generator). With no pixel
    scale rho is unknown and ``G = 1``.
  - crowding: crossings closer along the circle than ``delta = crack_width_px + 1 px`` show as
    one line (:func:`glassfrac.photo.synth.truth_crossings`). Visible lines = gaps between
    neighbouring crossings that are at least delta, so ``E = m (1 - P) + P^m`` (the last term:
    all merged, one line), ``P`` the probability that a gap is below delta. The generator
    places radials at even spacing with a random phase and a uniform jitter of +-1/4 spacing,
    and the walk moves each crossing sideways by a Gaussian of sd ``sigma`` (jaggedness and
    curviness, exact for the generator's walk at radius rho, in px); so ``P`` depends on
    ``x = m delta / C`` and ``s = m sigma / C`` (C = 2 pi count_radius_px), and is tabulated
    once by simulation (:func:`merge_probability_table`, fixed seed; gaps of sorted positions,
    so heavy noise tends to independent uniform angles, ``P = 1 - exp(-x)``). For independent
    uniform angles ``P`` would be ``1 - exp(-x)`` at every m: that overstates the merging of
    the generator's nearly even stars (at x = 0.5, 0.39 against 0 to 0.3 by noise). With no
    pixel scale sigma is unknown and taken as 0 (a pure jittered lattice: merging of crowded
    stars is understated). A measurement without ``crack_width_px`` gets no crowding, and
    one without ``count_radius_px`` (extraction caches from before the analysis reported
    them) is taken as a count of radials, like a hand count.
  - checked against :func:`glassfrac.pattern.generate` + :func:`glassfrac.photo.synth.render_photo`
    (tests/test_calibrate_measurement.py): for 3 to 45 radials on 300 and 500 px photos the
    expected count was within 3% of the mean of ``truth_crossings`` at the render's counting
    radius, with delta from the mean drawn width (the mean, not the median, is the expected
    merge distance: the rule adds half of each neighbour's width).
  - assumptions: branch children and wiggle re-crossings are spaced like the radials (the
    spacing is C/m); curviness and jaggedness are the generator's defaults (not fitted); the
    drawn crack width of the photo is the analysis's ``crack_width_px``; the NB is centred on
    the crowded mean of the *mean* crossing count (no average of the crowding over the
    count's scatter, which is concave at high counts, so the mean is slightly high there)
    and keeps the fitted dispersion (crowding also narrows the scatter of crowded counts;
    the single dispersion does not model that).
* crossing profiles n(r): cracks branch as the generator grows them (per step probability p at
  depth 0, p**decay**d at depth d; a branch turns one crossing into two). The expected number of
  cracks after s steps comes from the exact per-depth recursion; the increments of the observed
  profile between successive radii are Poisson with mean ``c(r_prev) (T(s)/T(s_prev) - 1)``
  (branching is Markov in the current count, so increments are close to independent).
* ring radii: ``log r_i ~ Normal(log(ring_scale r0_phys) + i log(ring_growth), ring_scatter)``
  for the i-th ring from the centre, r0_phys the physics default of :func:`glassfrac.params.pattern_params`.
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
        ring_radii: ring radii [m], inner first.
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
    ring_index: jax.Array  # (N, M)
    ring_mask: jax.Array  # (N, M)
    ring_count: jax.Array  # (N,)
    ring_count_mask: jax.Array  # (N,)
    ring_log_reach: jax.Array  # (N,) log(reach / r0_phys)
    # Photo counts (see the module docstring): the branching table's entry at the counting
    # radius, merge distance and sideways sd over the circle's circumference.
    count_index: jax.Array  # (N,) int, ceil(rho) - 1
    count_branch_mask: jax.Array  # (N,) apply the branching factor
    crowd_delta: jax.Array  # (N,) delta / C
    crowd_sigma: jax.Array  # (N,) sigma / C
    crowd_mask: jax.Array  # (N,) apply the crowding factor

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
    ri = np.tile(np.arange(M, dtype=float), (n, 1))
    rm = np.zeros((n, M))
    rc = np.zeros(n)
    rcm = np.zeros(n)
    reach = np.zeros(n)
    c_index = np.zeros(n, dtype=np.int32)
    c_branch = np.zeros(n)
    c_delta = np.zeros(n)
    c_sigma = np.zeros(n)
    c_mask = np.zeros(n)
    for i, o in enumerate(observations):
        photo = _photo_count_terms(o)
        if photo is not None:
            c_index[i], c_branch[i], c_delta[i], c_sigma[i], c_mask[i] = photo
        vs[i] = float(v_star(o.material, o.thickness, o.speed))
        sig[i] = math.log1p(o.speed_sigma / o.speed) if o.speed_sigma > 0 else 0.0
        if o.n_radial is not None:
            nr[i] = o.n_radial
            rmask[i] = 1.0
        prof = sorted(o.crossings)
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
    f = jnp.asarray
    return ObservationData(
        v_star=f(vs), log_speed_sigma=f(sig), n_radial=f(nr), radial_mask=f(rmask),
        cross_steps=f(cs), cross_count=f(cc), cross_mask=f(cm), ring_log_ratio=f(rl),
        ring_index=f(ri), ring_mask=f(rm), ring_count=f(rc), ring_count_mask=f(rcm),
        ring_log_reach=f(reach), count_index=f(c_index), count_branch_mask=f(c_branch),
        crowd_delta=f(c_delta), crowd_sigma=f(c_sigma), crowd_mask=f(c_mask),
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
    """(branch table index, branch mask, delta / C, sigma / C, crowd mask) of a photo count,
    or None when the radial count is not a photo measurement (hand counts count n)."""
    m = o.measurement
    if m is None or o.n_radial is None or m.get("count_radius_px") is None:
        # No counting radius (a measurement cached before the analysis reported it): the
        # count is taken as a count of radials, as hand counts are.
        return None
    r_px = _positive(o, "count_radius_px", m["count_radius_px"])
    circumference = 2.0 * math.pi * r_px
    index, branch, sigma_px = 0, 0.0, 0.0
    scale = o.pixel_scale
    if scale is not None:
        if not (math.isfinite(float(scale)) and float(scale) > 0):
            raise GlassfracError(f"row {o.row} ({o.label}): pixel scale must be > 0 m/px, got {scale!r}")
        rho = r_px * float(scale) / o.step  # counting radius in generator steps
        index = min(max(int(math.ceil(rho)) - 1, 0), MAX_STEPS)
        branch = 1.0
        sigma_px = lateral_sd_steps(rho, o.curviness, o.jaggedness) * o.step / float(scale)
    width = m.get("crack_width_px")
    if width is None:
        return index, branch, 0.0, 0.0, 0.0
    delta = _positive(o, "crack_width_px", width, allow_zero=True) + 1.0
    return index, branch, delta / circumference, sigma_px / circumference, 1.0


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
    rng = np.random.default_rng(seed)
    jitter = rng.uniform(-0.25, 0.25, (reps, points))
    z = rng.standard_normal((reps, points))
    base = np.arange(points)
    table = np.empty((_MERGE_X.size, _MERGE_S.size))
    for j, sd in enumerate(_MERGE_S):
        pos = np.sort(np.mod(base + jitter + sd * z, points), axis=1)
        gaps = np.diff(np.concatenate([pos, pos[:, :1] + points], axis=1), axis=1).ravel()
        gaps.sort()
        table[:, j] = np.searchsorted(gaps, _MERGE_X, side="left") / gaps.size
    return _MERGE_X.copy(), _MERGE_S.copy(), table


def merge_probability(x, s):
    """P(a gap between neighbouring crossings < merge distance), bilinear in the table of
    :func:`merge_probability_table`; ``x`` = merge distance / mean spacing, ``s`` = sideways
    sd / mean spacing (both clamped to the table: beyond ``x = 8`` P is 1 to 3e-4, beyond
    ``s = 4`` the angles are already close to independent). JAX, differentiable in both."""
    xs, ss, table = merge_probability_table()
    x = jnp.asarray(x)
    ix = jnp.clip(x / (xs[1] - xs[0]), 0.0, xs.size - 1.0)
    js = jnp.interp(jnp.asarray(s), jnp.asarray(ss, x.dtype), jnp.arange(ss.size, dtype=x.dtype))
    ix, js = jnp.broadcast_arrays(ix, js)
    return jax.scipy.ndimage.map_coordinates(jnp.asarray(table, x.dtype), [ix, js], order=1,
                                             mode="nearest")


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


def _observed_log_mean(log_mean, th, data: ObservationData, table=None):
    """log of the expected *observed* count from log n-bar (N, ...): unchanged for hand
    counts; for photo counts times the branching factor G, then through the crowding of
    :func:`visible_count` (module docstring)."""
    if table is None:
        table = expected_branch_growth(th["branch_prob"], th["branch_decay"])
    g = jnp.where(data.count_branch_mask > 0, table[data.count_index], 1.0)
    extra = (slice(None),) + (None,) * (log_mean.ndim - 1)
    m = jnp.exp(log_mean) * g[extra]
    crowded = data.crowd_mask[extra] > 0
    # Rows without crowding get delta = 0, where the visible count is m (finite gradients).
    vis = visible_count(m, jnp.where(crowded, data.crowd_delta[extra], 0.0),
                        jnp.where(crowded, data.crowd_sigma[extra], 0.0))
    return jnp.where(crowded, jnp.log(vis), jnp.log(m))


def expected_observed_count(u, data: ObservationData):
    """Mean of each observation's radial count at the nominal speed (N,): ``k V*^beta`` for
    hand counts, the visible lines of the measurement model for photo counts."""
    th = to_natural(u)
    log_mean = jnp.log(th["k"]) + th["beta"] * jnp.log(data.v_star)
    return jnp.exp(_observed_log_mean(log_mean, th, data))


expected_observed_count_jit = jax.jit(expected_observed_count)


def _radial_log_lik(th, data: ObservationData, table=None):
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
    log_mean = _observed_log_mean(log_mean, th, data, table)
    log_r_m = jnp.logaddexp(jnp.log(r), log_mean)  # log(r + m)
    nodes = r * (jnp.log(r) - log_r_m) + n[:, None] * (log_mean - log_r_m)
    log_w = jnp.log(_GH_W / math.sqrt(math.pi))[None, :]
    return coeff + jax.scipy.special.logsumexp(nodes + log_w, axis=1)


def pointwise(u, data: ObservationData) -> dict[str, jax.Array]:
    """Log-likelihood contributions per observation, by kind (for residuals and diagnostics)."""
    th = to_natural(u)
    # The branching table serves the photo counts and the crossing profiles.
    table = expected_branch_growth(th["branch_prob"], th["branch_decay"])
    # Radial counts, speed integrated out by Gauss-Hermite quadrature.
    radial = jnp.where(data.radial_mask > 0, _radial_log_lik(th, data, table), 0.0)

    # Crossing profile increments.
    grid = jnp.arange(MAX_STEPS + 1, dtype=table.dtype)
    growth = jnp.interp(data.cross_steps, grid, table)
    prev_growth = jnp.concatenate([growth[:, :1], growth[:, :-1]], axis=1)
    prev_count = jnp.concatenate([data.cross_count[:, :1], data.cross_count[:, :-1]], axis=1)
    valid = data.cross_mask > 0
    # Masked entries get a harmless rate, so their (discarded) terms have finite gradients.
    rate = jnp.where(valid, prev_count * jnp.clip(growth / prev_growth - 1.0, 1e-12, None), 1.0)
    inc = jnp.where(valid, jnp.clip(data.cross_count - prev_count, 0.0, None), 0.0)
    pois = inc * jnp.log(rate) - rate - jax.scipy.special.gammaln(inc + 1.0)
    cross = jnp.sum(jnp.where(valid, pois, 0.0), axis=1)

    # Ring radii: lognormal around r0 g^i.
    mu = jnp.log(th["ring_scale"]) + data.ring_index * jnp.log(th["ring_growth"])
    z = (data.ring_log_ratio - mu) / th["ring_scatter"]
    ring_lp = -0.5 * z**2 - jnp.log(th["ring_scatter"]) - 0.5 * math.log(2 * math.pi)
    rings = jnp.sum(jnp.where(data.ring_mask > 0, ring_lp, 0.0), axis=1)

    # Ring counts without radii.
    x = (data.ring_log_reach - jnp.log(th["ring_scale"])) / jnp.log(th["ring_growth"])
    lam = jax.nn.softplus(x + 0.5) + 1e-6
    rc = data.ring_count * jnp.log(lam) - lam - jax.scipy.special.gammaln(data.ring_count + 1.0)
    ring_counts = jnp.where(data.ring_count_mask > 0, rc, 0.0)
    return {"radial": radial, "crossings": cross, "rings": rings, "ring_counts": ring_counts}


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
