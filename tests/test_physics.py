"""The star-crack law and its companions: hand-worked values, monotonicity, the inverse,
the count distribution and gradients against finite differences."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import glassfrac as gf
from glassfrac import physics

SODA = gf.get_material("soda-lime")


def test_hand_worked_soda_lime_4mm_10ms():
    # E' = 70e9 / (1 - 0.22^2) = 70e9 / 0.9516 = 7.35603e10 Pa
    # c  = sqrt(7.35603e10 / 2500) = sqrt(2.94241e7) = 5424.40 m/s
    # E h / Gamma = 70e9 * 0.004 / 8.25 = 3.39394e7; ^(2/3) = 1.04790e5
    # V* = 1.04790e5 * 10 / 5424.40 = 193.18..193.25
    # n  = 1.7 * sqrt(193.25) = 1.7 * 13.9014 = 23.632
    assert float(physics.plate_modulus(SODA)) == pytest.approx(7.35603e10, rel=1e-5)
    assert float(physics.wave_speed(SODA)) == pytest.approx(5424.40, rel=1e-5)
    vs = float(physics.v_star(SODA, 4e-3, 10.0))
    assert vs == pytest.approx(193.249, rel=1e-4)
    assert float(physics.mean_radial_count(SODA, 4e-3, 10.0)) == pytest.approx(23.632, rel=1e-4)


def test_hand_worked_pmma_and_law_parameters():
    pmma = gf.get_material("pmma")
    # E' = 3.2e9 / (1 - 0.37^2) = 3.2e9 / 0.8631 = 3.70756e9; c = sqrt(3.70756e9 / 1190) = 1765.1
    # E h / Gamma = 3.2e9 * 0.003 / 450 = 21333.3; ^(2/3) = 769.2; V* = 769.2 * 50 / 1765.1 = 21.79
    # with k = 2, beta = 0.6: n = 2 * 21.79^0.6 = 2 * 6.350 = 12.70
    assert float(physics.wave_speed(pmma)) == pytest.approx(1765.1, rel=1e-4)
    assert float(physics.v_star(pmma, 3e-3, 50.0)) == pytest.approx(21.79, rel=1e-3)
    law = gf.StarCrackLaw(k=2.0, beta=0.6)
    assert float(physics.mean_radial_count(pmma, 3e-3, 50.0, law)) == pytest.approx(12.70, rel=1e-3)


def test_kinetic_energy_and_hertz_contact_time():
    # 1/2 * 0.145 kg * (10 m/s)^2 = 7.25 J
    assert float(physics.kinetic_energy(0.145, 10.0)) == pytest.approx(7.25)
    # 1/E* = (1 - 0.22^2)/70e9 + (1 - 0.3^2)/210e9 = 1.35943e-11 + 4.33333e-12 = 1.79276e-11
    # E* = 5.57799e10; m^2/(R E*^2 V) = 0.021025 / (0.037 * 3.11140e21 * 10) = 1.82634e-20
    # t = 2.87 * (1.82634e-20)^(1/5) = 2.87 * 2.83341e-5 = 8.1319e-5 s
    t = float(physics.hertz_contact_time(0.145, 0.074, 10.0, SODA))
    assert t == pytest.approx(8.1319e-5, rel=1e-4)


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(0.1, 200.0),
    dv=st.floats(1.01, 3.0),
    h=st.floats(1e-4, 2e-2),
    dh=st.floats(1.01, 3.0),
    g=st.floats(1.0, 1000.0),
    dg=st.floats(1.01, 3.0),
)
def test_mean_count_is_monotonic(v, dv, h, dh, g, dg):
    m = SODA.replace(fracture_energy=g)
    n = float(physics.mean_radial_count(m, h, v))
    assert float(physics.mean_radial_count(m, h, v * dv)) > n
    assert float(physics.mean_radial_count(m, h * dh, v)) > n
    assert float(physics.mean_radial_count(m.replace(fracture_energy=g * dg), h, v)) < n


@settings(max_examples=30, deadline=None)
@given(v=st.floats(0.05, 300.0), h=st.floats(5e-4, 2e-2))
def test_infer_speed_inverts_predict(v, h):
    mean = physics.mean_radial_count(SODA, h, v)
    est = physics.infer_speed(mean, SODA, h)
    assert float(est.speed) == pytest.approx(v, rel=1e-9)
    lo, hi = (float(x) for x in est.interval)
    assert lo <= float(est.speed) <= hi


def test_speed_interval_is_exact_confidence_interval():
    n = 12
    est = physics.infer_speed(n, SODA, 4e-3, level=0.9)
    law = gf.StarCrackLaw()
    lo, hi = (float(x) for x in est.interval)
    m_lo = float(physics.mean_radial_count(SODA, 4e-3, lo))
    m_hi = float(physics.mean_radial_count(SODA, 4e-3, hi))
    # at the low end, P(N >= 12) = 5%; at the high end P(N <= 12) = 5%
    assert 1 - float(physics.count_cdf(n - 1, m_lo, law.dispersion)) == pytest.approx(0.05, abs=1e-6)
    assert float(physics.count_cdf(n, m_hi, law.dispersion)) == pytest.approx(0.05, abs=1e-6)
    zero = physics.infer_speed(0, SODA, 4e-3)
    assert float(zero.speed) == 0.0 and float(zero.interval[0]) == 0.0
    assert float(zero.interval[1]) > 0


def test_count_distribution_moments_and_quantiles():
    mean, r = 14.0, 6.0
    n = jnp.arange(400.0)
    pmf = jnp.exp(physics.count_log_pmf(n, mean, r))
    assert float(pmf.sum()) == pytest.approx(1.0, abs=1e-10)
    assert float((n * pmf).sum()) == pytest.approx(mean, rel=1e-8)
    var = float(((n - mean) ** 2 * pmf).sum())
    assert var == pytest.approx(mean + mean**2 / r, rel=1e-8)
    cdf = jnp.cumsum(pmf)
    assert np.allclose(physics.count_cdf(n[:60], mean, r), cdf[:60], atol=1e-10)
    for q in (0.05, 0.5, 0.95):
        k = int(physics.count_quantile(q, mean, r))
        assert float(cdf[k]) >= q and (k == 0 or float(cdf[k - 1]) < q)
    assert float(physics.count_log_pmf(-1, mean, r)) == -math.inf


def test_jit_and_vmap():
    speeds = jnp.array([1.0, 10.0, 100.0])
    f = jax.jit(jax.vmap(lambda v: physics.mean_radial_count(SODA, 4e-3, v)))
    out = f(speeds)
    assert out.shape == (3,)
    assert np.allclose(out, [physics.mean_radial_count(SODA, 4e-3, v) for v in speeds])
    lo, hi = jax.jit(jax.vmap(lambda m: physics.count_interval(m, 50.0)))(out)
    assert np.all(lo <= out) and np.all(out <= hi)


def _fd(f, x, eps=1e-6):
    return (f(x * (1 + eps)) - f(x * (1 - eps))) / (2 * x * eps)


@pytest.mark.parametrize(
    "field", ["youngs_modulus", "poisson_ratio", "density", "fracture_energy"]
)
def test_gradients_wrt_material_match_finite_differences(field):
    def n_of(value):
        m = SODA.replace(**{field: value})
        return physics.mean_radial_count(m, 4e-3, 10.0, gf.StarCrackLaw(k=1.9, beta=0.45))

    x = float(getattr(SODA, field))
    g = float(jax.grad(n_of)(x))
    assert g == pytest.approx(float(_fd(n_of, x)), rel=1e-6)


@pytest.mark.parametrize("which", ["k", "beta", "thickness", "speed"])
def test_gradients_wrt_law_and_impact_match_finite_differences(which):
    base = {"k": 1.7, "beta": 0.5, "thickness": 4e-3, "speed": 10.0}

    def n_of(value):
        a = {**base, which: value}
        return physics.mean_radial_count(
            SODA, a["thickness"], a["speed"], gf.StarCrackLaw(k=a["k"], beta=a["beta"])
        )

    x = base[which]
    assert float(jax.grad(n_of)(x)) == pytest.approx(float(_fd(n_of, x)), rel=1e-6)


@pytest.mark.parametrize("which", ["mean", "dispersion"])
def test_log_pmf_gradients_match_finite_differences(which):
    base = {"mean": 12.0, "dispersion": 7.0}

    def f(value):
        a = {**base, which: value}
        return physics.count_log_pmf(9.0, a["mean"], a["dispersion"])

    x = base[which]
    assert float(jax.grad(f)(x)) == pytest.approx(float(_fd(f, x)), rel=1e-6)


def test_hertz_and_energy_gradients_match_finite_differences():
    def t_of(mass):
        return physics.hertz_contact_time(mass, 0.074, 10.0, SODA)

    assert float(jax.grad(t_of)(0.145)) == pytest.approx(float(_fd(t_of, 0.145)), rel=1e-6)
    ke = lambda v: physics.kinetic_energy(0.145, v)  # noqa: E731
    assert float(jax.grad(ke)(10.0)) == pytest.approx(1.45)


def test_predict_bundle():
    p = physics.predict(SODA, 4e-3, 10.0, impactor_mass=0.145, impactor_diameter=0.074)
    lo, hi = (int(x) for x in p.n_radial_interval)
    assert lo < float(p.n_radial_mean) < hi
    assert float(p.kinetic_energy) == pytest.approx(7.25)
    assert math.isnan(float(physics.predict(SODA, 4e-3, 10.0).kinetic_energy))


def test_law_rejects_non_positive_parameters():
    with pytest.raises(gf.GlassfracError, match="k must be > 0"):
        gf.StarCrackLaw(k=0.0)
