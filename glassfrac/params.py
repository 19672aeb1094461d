"""Pattern parameters: every control of the original tool, derived from physics, overridable.

:class:`PatternParams` holds the artist's controls (chapter III of the thesis: radial count,
step scale, curviness, jaggedness, branch probability and angle; concentric count, step,
curviness, jaggedness, initial radius and exponential growth; impact position; force falloff;
terminating edge and distance). :func:`pattern_params` derives a default for each from the
material, the plate and the impact, and takes any of them as an override.

Units: metres and radians. ``jaggedness`` is a fraction of the step; ``curviness`` is the
standard deviation of the direction change per step [rad].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr

from ._errors import GlassfracError
from .materials import Material
from .physics import (
    STEEL,
    StarCrackLaw,
    count_quantile,
    hertz_contact_time,
    kinetic_energy,
    mean_radial_count,
    wave_speed,
)

__all__ = ["PatternParams", "Impactor", "pattern_params", "DEFAULT_IMPACTOR"]


class Impactor(eqx.Module):
    """What hits the glass: mass [kg], diameter [m], material (for the Hertz contact)."""

    mass: Any = 0.145
    diameter: Any = 0.074
    material: Material = STEEL


# A baseball: the thesis's own example impact (figure 49).
DEFAULT_IMPACTOR = Impactor()


def _value(x):
    return None if isinstance(x, jax.core.Tracer) else float(x)


MIN_BRANCH_DECAY = 1.1


class PatternParams(eqx.Module):
    """The controls of one impact's crack pattern (SI units, radians).

    Radial cracks:
        n_radial: number of radial cracks (>= 0).
        step: mean distance between successive points of a crack [m] (> 0).
        curviness: std of the direction change per step [rad] (>= 0).
        jaggedness: std of the sideways jitter of each point, as a fraction of ``step``.
        branch_prob: probability per step that a crack branches, in [0, 1]; a branch ends the
            crack and starts two, ``branch_angle`` apart, each with probability
            ``p**branch_decay``.
        branch_decay: exponent of the branching probability from one depth to the next (>= 1.1;
            2, the original tool's ``p -> p**2``, by default; calibration fits it).
        branch_angle: angle between the two new branches [rad], in [0, pi].
    Concentric cracks:
        n_rings: number of rings (>= 0), at radii ``ring_radius * ring_growth**i``.
        ring_step, ring_curviness, ring_jaggedness: as for radials, for the ring arcs.
        ring_radius: radius of the first ring [m] (> 0).
        ring_growth: ratio of successive ring radii (> 1).
        ring_completeness: probability that each arc between two neighbouring cracks exists.
        ring_spread: relative scatter of each ring's radius about ``r0 g**i`` (log-normal
            standard deviation, >= 0); real rings are never exactly geometric.
    Impact and extent:
        impact: (x, y) of the impact in the pane frame [m].
        force_falloff: distance [m] over which fragment speed falls by e (0: only the hit
            fragment moves).
        terminate: whether cracks stop at ``terminate_distance`` (the terminating edge).
        terminate_distance: distance from the impact where cracks stop [m] (>= 0).
    """

    n_radial: Any = 12
    step: Any = 0.02
    curviness: Any = 0.05
    jaggedness: Any = 0.15
    branch_prob: Any = 0.02
    branch_decay: Any = 2.0
    branch_angle: Any = math.radians(30.0)
    n_rings: Any = 4
    ring_step: Any = 0.015
    ring_curviness: Any = 0.08
    ring_jaggedness: Any = 0.1
    ring_radius: Any = 0.04
    ring_growth: Any = 1.6
    ring_completeness: Any = 0.7
    ring_spread: Any = 0.05
    impact: Any = (0.0, 0.0)
    force_falloff: Any = 0.1
    terminate: Any = False
    terminate_distance: Any = math.inf

    def __check_init__(self):
        def check(name, ok, valid, hint=""):
            v = _value(getattr(self, name))
            if v is not None and not ok(v):
                raise GlassfracError(
                    f"PatternParams: {name} must be {valid}, got {v!r}" + (f"; {hint}" if hint else "")
                )

        check("n_radial", lambda v: v >= 0 and v == int(v), "a whole number >= 0")
        check("n_rings", lambda v: v >= 0 and v == int(v), "a whole number >= 0")
        check("step", lambda v: v > 0 and math.isfinite(v), "> 0 m")
        check("ring_step", lambda v: v > 0 and math.isfinite(v), "> 0 m")
        for name in ("curviness", "jaggedness", "ring_curviness", "ring_jaggedness"):
            check(name, lambda v: 0 <= v < math.inf, ">= 0")
        check("branch_prob", lambda v: 0 <= v <= 1, "a probability in [0, 1]")
        check("branch_decay", lambda v: MIN_BRANCH_DECAY <= v < math.inf, f">= {MIN_BRANCH_DECAY}",
              "children branch with p**decay, less often than their parent (the closed-form "
              "crack counts need each depth's probability distinct)")
        check("ring_completeness", lambda v: 0 <= v <= 1, "a probability in [0, 1]")
        check("ring_spread", lambda v: 0 <= v < 2, "in [0, 2)")
        check("branch_angle", lambda v: 0 <= v <= math.pi, "in [0, pi] rad (0 to 180 deg)")
        check("ring_radius", lambda v: v > 0 and math.isfinite(v), "> 0 m")
        check("ring_growth", lambda v: v > 1 and math.isfinite(v), "> 1",
              "rings at r0 * g**i must grow outwards")
        check("force_falloff", lambda v: v >= 0, ">= 0 m")
        check("terminate_distance", lambda v: v >= 0, ">= 0 m")

    def replace(self, **changes) -> "PatternParams":
        """A copy with some controls changed (validated again)."""
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise GlassfracError(
                f"unknown pattern parameter(s) {', '.join(unknown)}; expected some of "
                f"{[f.name for f in dataclasses.fields(self)]}"
            )
        return dataclasses.replace(self, **changes)

    @property
    def extent(self):
        """The distance at which cracks stop: ``terminate_distance`` or infinity."""
        return jnp.where(jnp.asarray(self.terminate), self.terminate_distance, jnp.inf)

    def to_dict(self) -> dict[str, Any]:
        """Plain Python values (for JSON and reports)."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "impact":
                out[f.name] = [float(v[0]), float(v[1])]
            elif f.name in ("n_radial", "n_rings"):
                out[f.name] = int(v)
            elif f.name == "terminate":
                out[f.name] = bool(v)
            else:
                fv = float(v)
                out[f.name] = fv if math.isfinite(fv) else None
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PatternParams":
        data = dict(data)
        if data.get("terminate_distance", 0) is None:
            data["terminate_distance"] = math.inf
        if "impact" in data:
            data["impact"] = tuple(float(x) for x in data["impact"])
        return cls().replace(**data)


# Residual-stress energy per volume of a parabolic profile, U = (1 - nu) s^2 / (5 E), and the
# fragment size delta ~ 2 Gamma / (eta U) it releases (literature notes, derived; eta ~ 0.1
# matches the 7-10 mm fragments of tempered glass).
_RELEASED_ENERGY_RATIO = 0.1
# Fraction of the impact's kinetic energy that becomes crack surface (sets the terminating
# distance). A default until calibration: it gives cracks of about a metre for a baseball at
# 10 m/s on 4 mm glass, as windows show.
ENERGY_FRACTION = 0.1
# Share of the impactor's momentum that the glass takes at impact (sets the force falloff); a
# default until calibration: the impactor goes on at about half its speed, as a ball through
# a window does.
MOMENTUM_FRACTION = 0.5
# Base branching probability per step of annealed glass (art default, thesis chapter III).
BASE_BRANCH_PROB = 0.02


def pattern_params(
    material: Material,
    thickness: float,
    speed: float,
    *,
    impact=(0.0, 0.0),
    pane_size=(1.0, 1.0),
    impactor: Impactor = DEFAULT_IMPACTOR,
    law: StarCrackLaw = StarCrackLaw(),
    key: jax.Array | None = None,
    energy_fraction: float = ENERGY_FRACTION,
    momentum_fraction: float = MOMENTUM_FRACTION,
    **overrides,
) -> PatternParams:
    """Pattern controls derived from physics, with ``overrides`` for any of them.

    Where each default comes from:

    * ``n_radial``: the star-crack law ``k V*^beta`` (Vandenberghe et al. 2013): a draw from
      the negative-binomial count distribution with ``key``, else the rounded mean; at least 1.
    * ``ring_radius``: the bending zone at the end of contact, ``sqrt(c h tau)``, with ``c``
      the plate wave speed and ``tau`` the Hertz contact time of the impactor (literature
      notes, derived from Kirchhoff plate dispersion).
    * ``ring_growth``: 1.6; ``n_rings``: the rings that fit inside the extent of cracking
      (terminating distance when on, else the inscribed half-size of the pane).
    * ``terminate_distance``: an energy budget, ``energy_fraction * 1/2 m V^2 = Gamma h L``,
      the total radial length ``L`` shared among the radials.
    * ``branch_prob``: 0.02 per step for annealed glass, rising towards 1 when the residual
      stress energy ``U = (1 - nu) s^2 / (5 E)`` makes fragments of size ``2 Gamma/(0.1 U)``
      comparable to the step (tempered glass dices).
    * ``step``: a 60th of the pane diagonal, at least five thicknesses; ``ring_step`` 3/4 of it.
    * ``force_falloff``: the distance ``L`` for which fragments moving at ``V e^(-r/L)`` carry
      ``momentum_fraction`` of the impactor's momentum on a plate of areal density ``rho h``:
      ``2 pi rho h L^2 V = f m V``, so ``L = sqrt(f m / (2 pi rho h))`` (momentum balance).
    * curviness, jaggedness, branch angle, ring completeness: art defaults of the thesis kind.

    Args:
        material: plate material.
        thickness: plate thickness [m].
        speed: normal impact speed [m/s].
        impact: impact position in the pane frame [m].
        pane_size: (width, height) of the pane [m], for the step and ring count.
        impactor: mass, diameter and material of what hits the glass.
        law: star-crack law parameters (from a calibration, when one is given).
        key: PRNG key for drawing the radial count; None gives the rounded mean.
        energy_fraction: share of the kinetic energy spent on crack surface.
        momentum_fraction: share of the impactor's momentum handed to the fragments.
        **overrides: any :class:`PatternParams` field.
    """
    names = {f.name for f in dataclasses.fields(PatternParams)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise GlassfracError(
            f"unknown pattern parameter(s) {', '.join(unknown)}; expected some of {sorted(names)}"
        )
    for name, value in (("thickness", thickness), ("speed", speed)):
        if not float(value) > 0:
            raise GlassfracError(f"pattern_params: {name} must be > 0, got {float(value)!r}")
    mean = float(mean_radial_count(material, thickness, speed, law))
    if key is None:
        n_radial = max(1, int(round(mean)))
    else:
        u = float(jr.uniform(key, ()))
        n_radial = max(1, int(count_quantile(u, mean, law.dispersion)))

    tau = float(hertz_contact_time(impactor.mass, impactor.diameter, speed, material, impactor.material))
    c = float(wave_speed(material))
    ring_radius = math.sqrt(c * thickness * tau)

    radial_count = overrides.get("n_radial", n_radial)
    energy = float(kinetic_energy(impactor.mass, speed))
    budget_length = energy_fraction * energy / (float(material.fracture_energy) * thickness)
    terminate_distance = budget_length / max(int(radial_count), 1)

    width, height = (float(pane_size[0]), float(pane_size[1]))
    step = max(math.hypot(width, height) / 60.0, 5.0 * thickness)

    U = (1 - float(material.poisson_ratio)) * float(material.surface_stress) ** 2 / (
        5 * float(material.youngs_modulus)
    )
    if U > 0:
        delta = 2 * float(material.fracture_energy) / (_RELEASED_ENERGY_RATIO * U)
        branch_prob = 1 - (1 - BASE_BRANCH_PROB) * math.exp(-step / delta)
    else:
        branch_prob = BASE_BRANCH_PROB

    terminate = bool(overrides.get("terminate", False))
    r0 = float(overrides.get("ring_radius", ring_radius))
    growth = float(overrides.get("ring_growth", 1.6))
    reach = float(overrides.get("terminate_distance", terminate_distance)) if terminate else (
        0.5 * min(width, height)
    )
    if not (0 < r0 < math.inf and 1 < growth < math.inf):
        n_rings = 0  # PatternParams below refuses the ring radius or growth, saying why
    else:
        n_rings = 0 if r0 > reach else int(math.floor(math.log(reach / r0) / math.log(growth))) + 1

    defaults = dict(
        n_radial=n_radial,
        step=step,
        curviness=0.05,
        jaggedness=0.15,
        branch_prob=branch_prob,
        branch_angle=math.radians(30.0),
        n_rings=n_rings,
        ring_step=0.75 * step,
        ring_curviness=0.08,
        ring_jaggedness=0.1,
        ring_radius=ring_radius,
        ring_growth=1.6,
        ring_completeness=0.7,
        ring_spread=0.05,
        impact=(float(impact[0]), float(impact[1])),
        force_falloff=math.sqrt(
            momentum_fraction * float(impactor.mass)
            / (2 * math.pi * float(material.density) * thickness)
        ),
        terminate=False,
        terminate_distance=terminate_distance,
    )
    defaults.update(overrides)
    if "impact" in overrides:
        defaults["impact"] = (float(overrides["impact"][0]), float(overrides["impact"][1]))
    return PatternParams(**defaults)
