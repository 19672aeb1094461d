"""The photo measurement model of the calibration likelihood: what a photo's radial count is
(visible lines on the analysis's counting circle: branching, then crowding), its closed-form
limits, and a check against the generator and the renderer directly."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest
from scipy import stats

from glassfrac import GlassfracError, get_material
from glassfrac.calibrate import Observation, build_data, log_posterior, read_manifest
from glassfrac.calibrate._model import (
    PARAMETER_NAMES,
    branch_growth_moments,
    expected_branch_growth,
    expected_observed_count_jit,
    expected_observed_moments_jit,
    lateral_sd_steps,
    merge_probability,
    merge_probability_table,
    merge_variance,
    merge_variance_table,
    pointwise,
    to_unconstrained,
    _photo_crossing_law,
    visible_count,
    visible_kernel,
    visible_moments_np,
    visible_pmf,
)
from glassfrac.calibrate._pipeline import observation
from glassfrac.physics import count_log_pmf

GLASS = get_material("soda-lime")
STEP = 0.0236


def _obs(i, n, *, measurement=None, scale=None, speed=10.0, speed_sigma=0.0, step=STEP):
    return Observation(row=i + 2, label=f"o{i}", material=GLASS, material_name="soda-lime",
                       thickness=4e-3, speed=speed, speed_sigma=speed_sigma, step=step,
                       ring_r0=0.03, reach=0.5, n_radial=n, measurement=measurement,
                       pixel_scale=scale)


def _triangular_cdf(t):
    """CDF of U - U', U, U' ~ U(-1/4, 1/4): the gap of the generator's jittered even spacing,
    in spacings, minus 1 (derived: 2 (t + 1/2)^2 below 0, 1 - 2 (1/2 - t)^2 above)."""
    t = np.asarray(t, dtype=float)
    return np.where(t < -0.5, 0.0, np.where(t < 0, 2 * (t + 0.5) ** 2,
                                           np.where(t < 0.5, 1 - 2 * (0.5 - t) ** 2, 1.0)))


def test_merge_table_limits_and_closed_forms():
    xs, ss, table = merge_probability_table()
    assert ss[0] == 0.0 and xs[0] == 0.0
    # No sideways noise: the exact triangular form (a table by simulation, 128k gaps).
    np.testing.assert_allclose(table[:, 0], _triangular_cdf(xs - 1.0), atol=0.005)
    assert np.all(table[xs < 0.5, 0] == 0.0)
    # Heavy noise: independent uniform angles, P = 1 - exp(-x).
    np.testing.assert_allclose(table[:, -1], 1 - np.exp(-xs), atol=0.03)
    # No merging at zero distance; more merging at larger distance.
    assert np.all(table[0] == 0.0)
    assert np.all(np.diff(table, axis=0) >= 0)
    # The JAX lookup reproduces the table at its nodes and interpolates between them.
    got = np.asarray(merge_probability(jnp.asarray(xs[::20]), jnp.full(xs[::20].shape, ss[5])))
    np.testing.assert_allclose(got, table[::20, 5], atol=1e-12)
    mid = float(merge_probability(0.5 * (xs[30] + xs[31]), 0.5 * (ss[3] + ss[4])))
    assert mid == pytest.approx(table[30:32, 3:5].mean(), abs=1e-12)
    # It is the same table on every call (fixed seed).
    assert merge_probability_table() is merge_probability_table()


def test_visible_count_limits():
    m = jnp.asarray([1.0, 3.0, 12.0, 40.0])
    # delta -> 0: every crossing is a line.
    np.testing.assert_allclose(np.asarray(visible_count(m, 0.0, 0.0)), np.asarray(m), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(visible_count(m, 1e-9, 0.3 / 40)), np.asarray(m), rtol=1e-6)
    # Jittered even spacing: nothing merges while delta < half the spacing C / m.
    np.testing.assert_allclose(np.asarray(visible_count(m, 0.4 / m, 0.0)), np.asarray(m), rtol=1e-12)
    # Crowding: fewer lines, never fewer than one; far fewer than m when delta > spacing.
    v = np.asarray(visible_count(40.0, jnp.asarray([0.01, 0.02, 0.05, 1.0]), 0.005))
    assert np.all(np.diff(v) < 0) and v[-1] == pytest.approx(1.0, abs=1e-6) and v[0] < 40
    # Independent uniform angles would merge far more than the generator's stars.
    x = 0.8
    lattice = float(visible_count(30.0, x / 30.0, 0.0))
    assert lattice == pytest.approx(30 * (1 - _triangular_cdf(x - 1.0)), rel=0.01)
    assert lattice > 30 * math.exp(-x) * 1.5
    # Differentiable in m.
    g = jax.grad(lambda mm: visible_count(mm, 0.02, 0.01))(30.0)
    assert np.isfinite(float(g))


def test_lateral_sd_of_the_walk():
    # Before the first point: only that point's jitter, growing with f (the impact has none).
    assert lateral_sd_steps(0.0, 0.05, 0.15) == 0.0
    assert lateral_sd_steps(1.0, 0.0, 0.15) == pytest.approx(0.15)
    assert lateral_sd_steps(0.5, 0.0, 0.15) == pytest.approx(0.075)
    # At point k: c^2 k (k + 1) (2k + 1) / 6 + jaggedness^2.
    assert lateral_sd_steps(3.0, 0.05, 0.15) == pytest.approx(math.sqrt(0.05**2 * 14 + 0.15**2))
    with pytest.raises(GlassfracError, match="counting radius"):
        lateral_sd_steps(-1.0, 0.05, 0.15)
    # Against a simulation of the walk.
    rng = np.random.default_rng(0)
    c, j, rho = 0.05, 0.15, 2.4
    turns = c * np.cumsum(rng.standard_normal((200000, 4)), axis=1)
    lat = np.cumsum(np.sin(turns), axis=1) + j * rng.standard_normal((200000, 4))
    lat = np.concatenate([np.zeros((200000, 1)), lat], axis=1)  # point 0: the impact
    k, f = int(rho), rho - int(rho)
    at = (1 - f) * lat[:, k] + f * lat[:, k + 1]
    assert lateral_sd_steps(rho, c, j) == pytest.approx(at.std(), rel=0.01)


def test_no_branching_no_crowding_gives_nbar_and_hand_counts_unchanged():
    meas = {"n_radial": 14, "count_radius_px": 25.0, "crack_width_px": 2.0}
    obs = [
        _obs(0, 14, measurement=meas, scale=0.05 / 25.0),  # photo, scale known
        _obs(1, 14, measurement={**meas, "crack_width_px": None}),  # no width, no scale
        _obs(2, 14, measurement={k: v for k, v in meas.items() if k != "count_radius_px"}),
        _obs(3, 14),  # hand count
    ]
    data = build_data(obs)
    assert np.asarray(data.count_branch_mask)[:4].tolist() == [1, 0, 0, 0]
    assert np.asarray(data.crowd_mask)[:4].tolist() == [1, 0, 0, 0]
    vs = np.asarray(data.v_star)[:4]
    # A tiny branching probability: G = 1; with width 0 and no noise: no crowding either.
    u = jnp.asarray(to_unconstrained({"k": 2.1, "beta": 0.45, "branch_prob": 1e-12}))
    nbar = 2.1 * vs**0.45
    got = np.asarray(expected_observed_count_jit(u, data))[:4]
    np.testing.assert_allclose(got[1:], nbar[1:], rtol=1e-12)
    assert got[0] < nbar[0]  # crowding at 25 px
    flat = build_data([_obs(0, 14, measurement={**meas, "crack_width_px": 0.0})])
    # delta = 1 px on a 25 px circle, no scale (so no sideways noise): the jittered even
    # spacing (157 px / 22 crossings) never comes within half a spacing: no merging.
    assert float(flat.crowd_mask[0]) == 1.0 and float(flat.crowd_sigma[0]) == 0.0
    assert float(expected_observed_count_jit(u, flat)[0]) == pytest.approx(nbar[0], rel=1e-12)
    # With branching: the crossings at rho = 2 steps have had one branching chance (the
    # table read at rho - 1/2 = 1.5 steps, between T(1) and T(2)).
    u2 = jnp.asarray(to_unconstrained({"k": 2.1, "beta": 0.45, "branch_prob": 0.3}))
    table = np.asarray(expected_branch_growth(0.3, 2.0))
    assert table[1] == pytest.approx(1.3)
    two = build_data([_obs(0, 14, measurement={**meas, "crack_width_px": 0.0},
                           scale=2 * STEP / 25.0 * (1 - 1e-9))])
    assert float(two.count_steps[0]) == pytest.approx(1.5)
    g = 0.5 * (table[1] + table[2])
    # Mean crossings G n-bar; visible: the mean over the crossings' law of the visible count
    # (1 px merge distance, the walk's sideways noise), against a direct sum.
    mean, var = (np.asarray(x)[0] for x in expected_observed_moments_jit(u2, two))
    r = float(np.exp(to_unconstrained({})[2]))
    second = float(np.interp(1.5, np.arange(table.size), np.asarray(branch_growth_moments(0.3, 2.0)[1])))
    mu_c, var_c = g * nbar[0], g**2 * (nbar[0] + nbar[0] ** 2 / r) + (second - g**2) * nbar[0]
    rc = mu_c**2 / (var_c - mu_c)
    c = np.arange(400)
    w = stats.nbinom.pmf(c, rc, rc / (rc + mu_c))
    a, t = visible_moments_np(c, float(two.crowd_delta[0]), float(two.crowd_sigma[0]))
    assert mean == pytest.approx(np.sum(w * a), rel=1e-9)
    assert var == pytest.approx(np.sum(w * (a**2 + t)) - np.sum(w * a) ** 2, rel=1e-9)
    assert np.sum(w * c) == pytest.approx(mu_c, rel=1e-9) and mean < mu_c
    # The hand count's term is the plain negative binomial around k V*^beta.
    lp = np.asarray(pointwise(u, data)["radial"])
    want = float(count_log_pmf(14, nbar[3], float(np.exp(to_unconstrained({})[2]))))
    assert lp[3] == pytest.approx(want, abs=1e-9)


def test_photo_likelihood_chunked_reduction_matches_direct_sum():
    # Crowded small circles (windows of many chunks) and a hand count: the chunked
    # log-sum-exp of the likelihood against a direct sum over each row's window.
    meas = {"count_radius_px": 30.0, "crack_width_px": 2.0}
    obs = [_obs(i, n, measurement={**meas, "n_radial": n}, scale=5e-4, speed=8.0 + i,
                speed_sigma=0.3) for i, n in enumerate([3, 12, 25, 40])]
    obs.append(_obs(4, 9))
    data = build_data(obs)
    assert int(np.asarray(data.kernel_chunks).shape[1]) > 1  # some window spans chunks
    u = jnp.asarray(to_unconstrained({"k": 3.0, "beta": 0.5, "dispersion": 12.0,
                                      "branch_prob": 0.05}))
    got = np.asarray(jax.jit(pointwise)(u, data)["radial"])[:5]
    th = {name: float(v) for name, v in zip(PARAMETER_NAMES, np.asarray(
        [np.exp(u[0]), np.exp(u[1]), np.exp(u[2]), 1 / (1 + np.exp(-u[3])), np.exp(u[4])]))}
    mean_t, second_t = branch_growth_moments(th["branch_prob"], th["branch_decay"])
    log_mean = np.log(th["k"]) + th["beta"] * np.log(np.asarray(data.v_star))
    mu, rc = (np.asarray(x) for x in _photo_crossing_law(
        th, data, jnp.asarray(log_mean), mean_t, second_t, data.log_speed_sigma))
    for i, o in enumerate(obs[:4]):
        lo, kern = visible_kernel(o.n_radial, float(data.crowd_delta[i]), float(data.crowd_sigma[i]))
        c = lo + np.arange(kern.size)
        terms = stats.nbinom.logpmf(c, rc[i], rc[i] / (rc[i] + mu[i])) + np.log(np.maximum(kern, 1e-300))
        want = np.log(np.sum(np.exp(terms - terms.max()))) + terms.max()
        assert got[i] == pytest.approx(want, rel=1e-9)
    assert np.isfinite(got[4])


def test_photo_counts_gradient_and_informs():
    rng = np.random.default_rng(2)
    obs = []
    for i in range(12):
        n = int(rng.integers(3, 40))
        meas = {"n_radial": n, "count_radius_px": float(rng.uniform(12, 30)),
                "crack_width_px": float(rng.uniform(1, 3))}
        obs.append(_obs(i, n, measurement=meas, scale=float(rng.uniform(1e-3, 3e-3)),
                        speed=float(rng.uniform(2, 30)), speed_sigma=0.5))
    data = build_data(obs)
    informed = data.informs()
    assert informed["branch_prob"] and informed["branch_decay"] and informed["k"]
    no_scale = build_data([_obs(0, 5, measurement={"n_radial": 5, "count_radius_px": 20.0,
                                                   "crack_width_px": 2.0})])
    assert not no_scale.informs()["branch_prob"]
    u = jnp.asarray(to_unconstrained({"k": 2.0, "beta": 0.5, "branch_prob": 0.1}))
    vg = jax.jit(jax.value_and_grad(log_posterior))
    v, g = vg(u, data)
    assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
    eps = 1e-5
    for i in range(5):  # k, beta, dispersion, branch_prob, branch_decay
        e = jnp.zeros_like(u).at[i].set(eps)
        fd = (vg(u + e, data)[0] - vg(u - e, data)[0]) / (2 * eps)
        assert float(g[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6), PARAMETER_NAMES[i]


@pytest.mark.parametrize("bad", [{"count_radius_px": -3.0}, {"count_radius_px": "x"},
                                 {"crack_width_px": float("nan")}])
def test_bad_measurements(bad):
    meas = {"n_radial": 5, "count_radius_px": 20.0, "crack_width_px": 2.0, **bad}
    with pytest.raises(GlassfracError, match="row 2 .*photo measurement"):
        build_data([_obs(0, 5, measurement=meas, scale=1e-3)])


def test_pipeline_observation_carries_the_scale(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("photo,material,thickness,speed,px_per_mm\n"
                    "a.jpg,soda-lime,4 mm,10 m/s,0.5\nb.jpg,soda-lime,4 mm,10 m/s,\n")
    (tmp_path / "a.jpg").write_bytes(b"x")
    (tmp_path / "b.jpg").write_bytes(b"x")
    rows = read_manifest(path).rows
    meas = {"n_radial": 9, "count_radius_px": 20.0, "crack_width_px": 2.0, "crossings": []}
    with_scale = observation(rows[0], meas)
    assert with_scale.pixel_scale == pytest.approx(2e-3)
    assert with_scale.jaggedness == 0.15 and with_scale.curviness == 0.05
    no_scale = observation(rows[1], meas)
    assert no_scale.pixel_scale is None
    data = build_data([with_scale, no_scale])
    assert np.asarray(data.count_branch_mask)[:2].tolist() == [1, 0]
    assert np.asarray(data.crowd_mask)[:2].tolist() == [1, 1]


def test_model_matches_generator_and_renderer():
    """Mean visible crossings of rendered photos (truth_crossings at the render's counting
    radius) against the model's expected count, for sparse and crowded stars, two steps.

    Checked once at 40 photos per case (benchmark-sized, 300 and 500 px, 3 to 45 radials):
    the model was within 3% of the rendered mean everywhere, where independent uniform angles
    are 15-30% low and no crowding up to 2.3x high at 45 radials. Here 10 photos per case,
    so the tolerance is 10%."""
    from glassfrac.params import pattern_params
    from glassfrac.pattern import generate, rectangle
    from glassfrac.pattern._generate import Capacity
    from glassfrac.photo.synth import render_photo, truth_crossings

    outline = rectangle(1.0, 1.0)
    cases = [(6, 4e-3), (20, 4e-3), (40, 4e-3), (20, 10e-3)]
    plist = [pattern_params(GLASS, h, 10.0, n_radial=n) for n, h in cases]
    cap = Capacity.for_params(plist[0], outline)
    for p in plist[1:]:
        cap = cap.union(Capacity.for_params(p, outline))
    reps = 10
    for ci, ((n, h), p) in enumerate(zip(cases, plist)):
        seen, model, bare = [], [], []
        for rep in range(reps):
            pattern = generate(p, key=jr.key(100 * ci + rep), outline=outline, capacity=cap)
            _, t = render_photo(pattern, seed=rep, level="easy", size=(300, 300))
            r = t["count_radius_px"]
            seen.append(truth_crossings(t, r))
            meas = {"n_radial": seen[-1], "count_radius_px": r,
                    "crack_width_px": float(np.mean(t["widths_px"]))}
            o = _obs(0, seen[-1], measurement=meas, scale=1.0 / t["px_per_m"], step=float(p.step))
            d = build_data([o])
            table = np.asarray(expected_branch_growth(float(p.branch_prob), 2.0))
            g = float(np.interp(float(d.count_steps[0]), np.arange(table.size), table))
            model.append(float(visible_count(n * g, float(d.crowd_delta[0]), float(d.crowd_sigma[0]))))
            bare.append(n * g)
        got, want = np.mean(seen), np.mean(model)
        assert got == pytest.approx(want, rel=0.10), (n, h, got, want)
        if n >= 20:  # crowding matters there, and the model tells it from no crowding
            assert abs(got - want) < 0.5 * abs(np.mean(bare) - got), (n, h, got, want)


def test_branch_growth_moments_match_simulation():
    """Mean and variance of the crack ends per radial against a direct simulation of the
    branching process (and the closed form after one chance: 1 or 2 ends)."""
    p, decay, steps = 0.1, 2.0, 25
    mean, second = (np.asarray(x) for x in branch_growth_moments(p, decay, steps))
    np.testing.assert_allclose(mean, np.asarray(expected_branch_growth(p, decay, steps)), rtol=1e-12)
    assert second[0] == 1.0 and second[1] == pytest.approx(1 + 3 * p)  # E X^2, X = 1 + Bern(p)
    rng = np.random.default_rng(3)
    hist = np.zeros((20000, 8), dtype=int)
    hist[:, 0] = 1
    q = p ** (decay ** np.arange(8))
    for s in range(1, steps + 1):
        b = rng.binomial(hist, q)
        hist = hist - b
        hist[:, 1:] += 2 * b[:, :-1]
        if s in (5, 25):
            x = hist.sum(axis=1)
            assert x.mean() == pytest.approx(mean[s], rel=0.01)
            assert x.var() == pytest.approx(second[s] - mean[s] ** 2, rel=0.05)


def test_merge_variance_table_limits():
    xs, ss, q = merge_variance_table()
    _, _, prob = merge_probability_table()
    assert np.all(q >= 0) and np.all(q[0] == 0.0)
    # Below the binomial P (1 - P) (the gaps around a circle add up), about a third at x = 1.
    assert np.all(q <= prob * (1 - prob) + 0.01)
    i1 = int(np.argmin(np.abs(xs - 1.0)))
    assert 0.2 < q[i1, 0] / (prob[i1, 0] * (1 - prob[i1, 0])) < 0.5
    # No sideways noise: nothing merges below half a spacing, all above 1.5.
    assert np.all(q[(xs < 0.5) | (xs > 1.5), 0] == 0.0)
    got = float(merge_variance(xs[40], ss[6]))
    assert got == pytest.approx(q[40, 6], abs=1e-12)


@pytest.mark.parametrize("a,t", [(12.4, 0.1), (12.4, 0.24), (12.4, 0.3), (12.4, 2.0),
                                 (5.0, 0.0), (3.0, 0.5), (30.7, 6.0)])
def test_visible_pmf_has_the_moments(a, t):
    v = np.arange(0, 80)
    pm = visible_pmf(v, a, t)
    assert np.all(pm >= 0) and pm.sum() == pytest.approx(1.0, abs=1e-12)
    mean = np.sum(pm * v)
    assert mean == pytest.approx(a, abs=2e-3)
    f = a - math.floor(a)
    want = max(t, f * (1 - f))  # an integer with mean a has at least f (1 - f)
    assert np.sum(pm * (v - mean) ** 2) == pytest.approx(want, rel=0.01, abs=1e-6)


def _simulate_visible(n, delta, sigma, circumference, rng):
    """The visible lines of n crossings at the generator's jittered even spacing, moved by a
    Gaussian of sd sigma [px] and merged below delta [px] (the renderer's rule)."""
    if n == 0:
        return 0
    pos = (np.arange(n) + rng.uniform(-0.25, 0.25, n)) * circumference / n
    pos = np.sort(np.mod(pos + sigma * rng.standard_normal(n), circumference))
    gaps = np.diff(np.concatenate([pos, pos[:1] + circumference]))
    return max(int(np.sum(gaps >= delta)), 1)


def test_photo_count_law_matches_simulation():
    """The predictive law of a crowded photo count (exp of the likelihood over all counts)
    against a simulation of the process it models: n ~ NB(n-bar, r) radials, each one
    crossing, merged on the circle. Crowding narrows the scatter well below the count of
    radials' (which a negative binomial with the fitted dispersion would keep), and the law
    has the simulated mean and variance."""
    r_px, width, r_disp = 25.0, 2.0, 25.0
    meas = {"count_radius_px": r_px, "crack_width_px": width}
    vs = np.arange(0, 90)
    obs = [_obs(i, int(v), measurement={**meas, "n_radial": int(v)}, scale=2 * STEP / r_px)
           for i, v in enumerate(vs)]
    data = build_data(obs)
    assert data.has_photo
    u = jnp.asarray(to_unconstrained({"k": 2.1, "beta": 0.45, "dispersion": r_disp,
                                      "branch_prob": 1e-12}))
    nbar = 2.1 * float(data.v_star[0]) ** 0.45
    pmf = np.exp(np.asarray(jax.jit(pointwise)(u, data)["radial"])[:vs.size])
    assert pmf.sum() == pytest.approx(1.0, abs=2e-3)
    mean = np.sum(pmf * vs)
    var = np.sum(pmf * (vs - mean) ** 2)
    m_model, v_model = (float(np.asarray(x)[0]) for x in expected_observed_moments_jit(u, data))
    assert m_model == pytest.approx(mean, rel=2e-3) and v_model == pytest.approx(var, rel=0.02)
    circ = 2 * math.pi * r_px
    sigma = float(data.crowd_sigma[0]) * circ
    rng = np.random.default_rng(5)
    n = rng.negative_binomial(r_disp, r_disp / (r_disp + nbar), 20000)
    seen = np.array([_simulate_visible(k, width + 1.0, sigma, circ, rng) for k in n])
    assert nbar > 20 and seen.mean() < 0.85 * nbar  # crowded
    assert mean == pytest.approx(seen.mean(), rel=0.02)
    assert var == pytest.approx(seen.var(), rel=0.10)
    assert var < 0.5 * (nbar + nbar**2 / r_disp)  # far narrower than the radials' scatter
    # The law's shape too: total variation distance to the simulated histogram.
    hist = np.bincount(seen, minlength=vs.size)[:vs.size] / seen.size
    assert 0.5 * np.abs(hist - pmf).sum() < 0.06


def test_branching_index_rule_against_generator():
    """Crack crossings of circles of the generator's patterns against the branching table:
    at rho steps the cracks have had ceil(rho) - 1 chances; read at rho - 1/2 (the rule of
    the photo counts and the profiles) the table matches mid-step radii, where read at rho
    (the profile's old rule) it runs high."""
    from glassfrac.params import pattern_params
    from glassfrac.pattern import generate, rectangle
    from glassfrac.pattern._generate import Capacity

    outline = rectangle(1.0, 1.0)
    n, prob = 40, 0.2
    p = pattern_params(GLASS, 4e-3, 10.0, n_radial=n, branch_prob=prob, n_rings=0)
    cap = Capacity.for_params(p, outline)
    table = np.asarray(expected_branch_growth(prob, float(p.branch_decay)))
    rhos = np.arange(1.5, 8.0, 1.0)
    total = np.zeros(rhos.size)
    reps = 12
    centre = np.asarray(p.impact)
    for rep in range(reps):
        pattern = generate(p, key=jr.key(rep), outline=outline, capacity=cap)
        for crack in pattern.cracks:
            if crack.kind in ("radial", "branch"):
                d = np.hypot(*(crack.points - centre).T) / float(p.step)
                total += [np.sum((d[:-1] - r) * (d[1:] - r) < 0) for r in rhos]
    seen = total / (reps * n)
    grid = np.arange(table.size)
    new = np.interp(rhos - 0.5, grid, table)
    old = np.interp(rhos, grid, table)
    np.testing.assert_allclose(new, table[np.ceil(rhos).astype(int) - 1], rtol=1e-12)
    assert np.abs(seen / new - 1).max() < 0.04, seen / new
    assert np.mean(seen / old) < np.mean(seen / new) - 0.03, (seen / old, seen / new)


def test_profile_points_leave_out_crowded_circles_and_dips():
    from glassfrac.calibrate._model import PROFILE_MAX_MERGED, _profile_points

    scale = 1e-4  # m per px
    # 40 crossings 2 cm out (1257 px of circle, 31 px apart) with 9 px merge distance: crowded.
    # Further out they spread; 11 then 12 is a dip of one crossing and its recovery, which the
    # isotonic fit pools with the count before it.
    prof = [(0.02, 40.0), (0.10, 12.0), (0.12, 11.0), (0.14, 12.0), (0.16, 13.0)]
    o = _obs(0, 12, measurement={"n_radial": 12, "count_radius_px": 300.0, "crack_width_px": 8.0},
             scale=scale)
    o.crossings = prof
    kept = _profile_points(o)
    assert [r for r, _ in kept] == [0.10, 0.12, 0.14, 0.16]
    assert [c for _, c in kept] == [11.5, 11.5, 12.0, 13.0]
    # The rule is the merge table's, with the walk's sideways spread: the first circle is far
    # beyond the limit.
    per = 40 / (2 * math.pi * 0.02)
    sigma = lateral_sd_steps(0.02 / STEP, o.curviness, o.jaggedness) * STEP
    assert float(merge_probability(per * 9 * scale, per * sigma)) > 3 * PROFILE_MAX_MERGED
    # Without a crack width (hand data) nothing is left out, and the fit still never falls.
    o.measurement = None
    fit = [c for _, c in _profile_points(o)]
    assert fit == pytest.approx([17.6] * 5)


def test_profile_noise_is_not_read_as_branching():
    """A flat profile with one crossing too many or too few on some circles (a clutter run, a
    faint stretch) keeps its level: raising each count to the largest inside it would keep
    every spike and grow the profile by them."""
    from glassfrac.calibrate._model import _profile_points

    o = _obs(0, 20)
    o.crossings = [(0.02 * (i + 1), float(c)) for i, c in
                   enumerate([20, 21, 20, 19, 20, 22, 20, 20, 19, 21, 20, 20])]
    fit = np.array([c for _, c in _profile_points(o)])
    assert np.all(np.diff(fit) >= 0)
    assert fit[-1] - fit[0] < 1.0
    assert fit.mean() == pytest.approx(20.17, abs=0.01)


def test_found_centre_counts_are_truncated_below_two():
    # A photo whose centre the analysis found reports a count only from 2 cracks on: its law
    # is the crossings' law conditioned on C >= 2. With no branching or crowding (1 px merge
    # distance, no scale) C is the radials' negative binomial, so the two terms differ by
    # log P(C >= 2) exactly; a given centre (or an older record without the flag) is not.
    meas = {"n_radial": 3, "count_radius_px": 400.0, "crack_width_px": 0.0}
    obs = [_obs(i, 3, measurement={**meas, **extra}, speed=0.3)
           for i, extra in enumerate([{"center_given": False}, {"center_given": True}, {}])]
    data = build_data(obs)
    assert np.asarray(data.found_mask)[:3].tolist() == [1, 0, 0]
    u = jnp.asarray(to_unconstrained({"k": 2.1, "beta": 0.45, "branch_prob": 1e-12}))
    lp = np.asarray(pointwise(u, data)["radial"])[:3]
    nbar = 2.1 * float(data.v_star[0]) ** 0.45
    r = float(np.exp(to_unconstrained({})[2]))
    tail = stats.nbinom.sf(1, r, r / (r + nbar))
    assert 0.3 < tail < 0.99  # a few-crack break, where it matters
    assert lp[1] == pytest.approx(float(count_log_pmf(3, nbar, r)), abs=1e-6)
    assert lp[0] - lp[1] == pytest.approx(-math.log(tail), rel=1e-6)
    assert lp[2] == pytest.approx(lp[1], abs=1e-12)
