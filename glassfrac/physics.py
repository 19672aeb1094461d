"""Impact physics of a brittle plate: the star-crack scaling law and what drives it.

Every function here is written in ``jax.numpy`` and is safe under ``jit``, ``vmap`` and
``grad`` (the integer quantiles are piecewise constant, so their gradient is zero).

The radial-crack law is Vandenberghe, Vermorel & Villermaux, "Star-shaped crack pattern of
broken windows", Phys. Rev. Lett. 110, 174302 (2013), as the original tool uses it:

* plate modulus ``E' = E / (1 - nu^2)`` (the thesis calls it a bulk modulus; it is not),
* plate wave speed ``c = sqrt(E' / rho)``,
* non-dimensional speed ``V* = (E h / Gamma)^(2/3) * V / c``,
* mean radial count ``n = k V*^beta`` with ``k = 1.7``, ``beta = 1/2`` (the paper's fit).

Observed counts scatter around the mean; glassfrac treats the count as negative binomial with
mean ``n`` and a dispersion ``r`` (variance ``n + n^2 / r``), which calibration fits.
"""

from __future__ import annotations

import functools
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jax.scipy.special import betainc, gammaln

from ._errors import GlassfracError
from .materials import Material

__all__ = [
    "StarCrackLaw",
    "Prediction",
    "SpeedEstimate",
    "STEEL",
    "plate_modulus",
    "wave_speed",
    "v_star",
    "mean_radial_count",
    "speed_for_count",
    "count_log_pmf",
    "count_cdf",
    "count_quantile",
    "count_interval",
    "kinetic_energy",
    "hertz_contact_time",
    "predict",
    "infer_speed",
]

# Steel ball (the impactor of the Vandenberghe et al. experiments): handbook values.
STEEL = Material(
    youngs_modulus=210e9, poisson_ratio=0.30, density=7850.0, fracture_energy=1e4, name="steel"
)


class StarCrackLaw(eqx.Module):
    """The parameters calibration fits: ``n = k V*^beta``, counts NB with ``dispersion``.

    Defaults: ``k = 1.7`` and ``beta = 1/2`` from Vandenberghe et al. (2013). The dispersion
    default of 50 makes the count close to Poisson; it is a placeholder until a calibration
    file gives a fitted value.
    """

    k: Any = 1.7
    beta: Any = 0.5
    dispersion: Any = 50.0

    def __check_init__(self):
        for name in ("k", "beta", "dispersion"):
            value = getattr(self, name)
            if not isinstance(value, jax.core.Tracer) and not float(value) > 0:
                raise GlassfracError(f"StarCrackLaw: {name} must be > 0, got {float(value)!r}")


def plate_modulus(material: Material):
    """Plate (biaxial) modulus E / (1 - nu^2) [Pa]."""
    return material.youngs_modulus / (1.0 - material.poisson_ratio**2)


def wave_speed(material: Material):
    """Plate wave speed c = sqrt(E / ((1 - nu^2) rho)) [m/s]."""
    return jnp.sqrt(plate_modulus(material) / material.density)


def v_star(material: Material, thickness, speed):
    """Non-dimensional impact speed V* = (E h / Gamma)^(2/3) V / c [-].

    Args:
        material: the plate material.
        thickness: plate thickness h [m].
        speed: normal impact speed V [m/s].
    """
    stiffness = (material.youngs_modulus * thickness / material.fracture_energy) ** (2.0 / 3.0)
    return stiffness * speed / wave_speed(material)


def mean_radial_count(material: Material, thickness, speed, law: StarCrackLaw = StarCrackLaw()):
    """Mean number of radial cracks k V*^beta for an impact at ``speed`` [m/s] on a plate of
    ``thickness`` [m]."""
    return law.k * v_star(material, thickness, speed) ** law.beta


def speed_for_count(material: Material, thickness, mean_count, law: StarCrackLaw = StarCrackLaw()):
    """The impact speed [m/s] whose mean radial count is ``mean_count`` (inverse of the law)."""
    vs = (jnp.maximum(mean_count, 0.0) / law.k) ** (1.0 / law.beta)
    stiffness = (material.youngs_modulus * thickness / material.fracture_energy) ** (2.0 / 3.0)
    return vs * wave_speed(material) / stiffness


def count_log_pmf(n, mean, dispersion):
    """log P(N = n) for a negative binomial with ``mean`` and ``dispersion`` r (var m + m^2/r).

    Differentiable in ``mean`` and ``dispersion``; ``n`` may be a float array of integers.
    """
    n = jnp.asarray(n, dtype=jnp.result_type(float))
    log_p = jnp.log(dispersion) - jnp.log(dispersion + mean)  # log r/(r+m)
    log_q = jnp.log(mean) - jnp.log(dispersion + mean)  # log m/(r+m)
    coeff = gammaln(n + dispersion) - gammaln(dispersion) - gammaln(n + 1.0)
    out = coeff + dispersion * log_p + jnp.where(n > 0, n * log_q, 0.0)
    return jnp.where(n >= 0, out, -jnp.inf)


def count_cdf(n, mean, dispersion):
    """P(N <= n) for the negative binomial count (0 for n < 0)."""
    n = jnp.floor(jnp.asarray(n, dtype=jnp.result_type(float)))
    p = dispersion / (dispersion + mean)
    safe_n = jnp.maximum(n, 0.0)
    return jnp.where(n < 0, 0.0, betainc(dispersion, safe_n + 1.0, p))


@jax.jit
def count_quantile(q, mean, dispersion):
    """The smallest integer n with P(N <= n) >= q (integer-valued float array)."""
    q = jnp.asarray(q, dtype=jnp.result_type(float))
    sd = jnp.sqrt(mean + mean**2 / dispersion)
    hi0 = jnp.ceil(mean + 40.0 * sd + 40.0)
    lo0 = -jnp.ones_like(hi0)

    def body(_, bounds):
        lo, hi = bounds
        mid = jnp.floor((lo + hi) / 2.0)
        ok = count_cdf(mid, mean, dispersion) >= q
        return jnp.where(ok, lo, mid), jnp.where(ok, mid, hi)

    lo, hi = jax.lax.fori_loop(0, 64, body, (lo0 + 0 * q, hi0 + 0 * q))
    return jax.lax.stop_gradient(hi)


@functools.partial(jax.jit, static_argnames=("level",))
def count_interval(mean, dispersion, level=0.9):
    """Central interval of the count holding at least ``level`` of its probability."""
    alpha = (1.0 - level) / 2.0
    return count_quantile(alpha, mean, dispersion), count_quantile(1.0 - alpha, mean, dispersion)


def kinetic_energy(mass, speed):
    """Impact kinetic energy 1/2 m V^2 [J] of an impactor of ``mass`` [kg] at ``speed`` [m/s]."""
    return 0.5 * mass * speed**2


def hertz_contact_time(mass, diameter, speed, plate: Material, impactor: Material = STEEL):
    """Duration [s] of the Hertz contact of a sphere on a thick flat plate.

    ``t = 2.87 (m^2 / (R E*^2 V))^(1/5)`` with ``1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2``
    (K. L. Johnson, Contact Mechanics, 1985, section 11.4). The plate is treated as a half-space,
    which overestimates the stiffness of thin plates and so underestimates the time somewhat.

    Args:
        mass: impactor mass m [kg].
        diameter: impactor diameter 2R [m].
        speed: approach speed V [m/s].
        plate, impactor: the two materials (the impactor defaults to steel).
    """
    inv_e = (1 - plate.poisson_ratio**2) / plate.youngs_modulus + (
        1 - impactor.poisson_ratio**2
    ) / impactor.youngs_modulus
    e_star = 1.0 / inv_e
    radius = diameter / 2.0
    return 2.87 * (mass**2 / (radius * e_star**2 * speed)) ** 0.2


class Prediction(eqx.Module):
    """What :func:`predict` returns: the law's inputs and outputs for one impact (SI)."""

    wave_speed: Any
    plate_modulus: Any
    v_star: Any
    n_radial_mean: Any
    n_radial_interval: tuple[Any, Any]
    kinetic_energy: Any
    contact_time: Any
    level: float = eqx.field(static=True, default=0.9)


def predict(
    material: Material,
    thickness,
    speed,
    *,
    law: StarCrackLaw = StarCrackLaw(),
    impactor_mass=None,
    impactor_diameter=None,
    impactor: Material = STEEL,
    level: float = 0.9,
) -> Prediction:
    """Predict the radial-crack count of an impact, with its ``level`` interval.

    Args:
        material: the plate material.
        thickness: plate thickness [m].
        speed: normal impact speed [m/s].
        law: the scaling-law parameters (calibrated ones from a calibration file).
        impactor_mass: impactor mass [kg]; gives the kinetic energy.
        impactor_diameter: impactor diameter [m]; with the mass, gives the Hertz contact time.
        impactor: impactor material for the contact time (default steel).
        level: probability of the count interval.
    """
    nan = jnp.nan
    mean = mean_radial_count(material, thickness, speed, law)
    lo, hi = count_interval(mean, law.dispersion, level)
    energy = nan if impactor_mass is None else kinetic_energy(impactor_mass, speed)
    tau = (
        nan
        if impactor_mass is None or impactor_diameter is None
        else hertz_contact_time(impactor_mass, impactor_diameter, speed, material, impactor)
    )
    return Prediction(
        wave_speed=wave_speed(material),
        plate_modulus=plate_modulus(material),
        v_star=v_star(material, thickness, speed),
        n_radial_mean=mean,
        n_radial_interval=(lo, hi),
        kinetic_energy=energy,
        contact_time=tau,
        level=level,
    )


class SpeedEstimate(eqx.Module):
    """What :func:`infer_speed` returns: the speed [m/s] and its ``level`` interval."""

    speed: Any
    interval: tuple[Any, Any]
    level: float = eqx.field(static=True, default=0.9)


def _solve_mean(target, n, dispersion, upper_tail: bool):
    """The mean m with P(N >= n | m) = target (upper_tail) or P(N <= n | m) = target.

    Both tails are monotonic in m, so bisection in log m converges; 80 halvings of a range of
    e^60 give far better than float32 resolution.
    """

    def f(log_m):
        m = jnp.exp(log_m)
        if upper_tail:
            return 1.0 - count_cdf(n - 1, m, dispersion) - target  # increasing in m
        return target - count_cdf(n, m, dispersion)  # increasing in m

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        pos = f(mid) > 0
        return jnp.where(pos, lo, mid), jnp.where(pos, mid, hi)

    lo0 = jnp.full_like(n, -20.0)
    hi0 = jnp.log(n + 1.0) + 10.0
    lo, hi = jax.lax.fori_loop(0, 80, body, (lo0, hi0))
    return jnp.exp(0.5 * (lo + hi))


@functools.partial(jax.jit, static_argnames=("level",))
def infer_speed(
    n_radial,
    material: Material,
    thickness,
    *,
    law: StarCrackLaw = StarCrackLaw(),
    level: float = 0.9,
) -> SpeedEstimate:
    """The impact speed that explains ``n_radial`` observed radial cracks.

    The point estimate is the speed whose mean count is ``n_radial``. The interval is the exact
    (Clopper-Pearson-style) confidence interval from the count distribution: the speeds whose
    mean puts ``n_radial`` at the edge of the central ``level`` probability, P(N >= n) =
    (1 - level)/2 at the low end, P(N <= n) = (1 - level)/2 at the high end. A count of zero
    has a lower bound of 0.
    """
    n = jnp.asarray(n_radial, dtype=jnp.result_type(float))
    alpha = (1.0 - level) / 2.0
    m_lo = jnp.where(n > 0, _solve_mean(alpha, n, law.dispersion, True), 0.0)
    m_hi = _solve_mean(alpha, n, law.dispersion, False)
    return SpeedEstimate(
        speed=speed_for_count(material, thickness, n, law),
        interval=(
            speed_for_count(material, thickness, m_lo, law),
            speed_for_count(material, thickness, m_hi, law),
        ),
        level=level,
    )
