"""Pattern statistics: the analytic expectations against Monte Carlo over vmapped patterns,
their gradients against finite differences, and measurement on CrackPattern objects."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import pytest

from glassfrac.params import PatternParams
from glassfrac.pattern import generate, generate_raw, stats

# Straight cracks and small branch angles: the regime where n(r) is exact (module notes).
P = PatternParams(n_radial=10, step=0.02, curviness=0.0, jaggedness=0.0, branch_prob=0.08,
                  branch_angle=np.radians(10.0), n_rings=6, ring_radius=0.03, ring_growth=1.4,
                  ring_spread=0.05, ring_curviness=0.0, ring_jaggedness=0.0,
                  ring_completeness=0.6)
from tests_support import CAP  # noqa: E402  (shared with the generator tests)
DEPTH = len(CAP.branch_slots)
RADII = jnp.array([0.05, 0.15, 0.25, 0.35, 0.45])  # inside the 1 m pane's inscribed circle
N = 1000


KEYS = jr.split(jr.key(2024), N)


@pytest.fixture(scope="module")
def batch():
    keys = KEYS
    raws = jax.vmap(lambda k: generate_raw(P, k, capacity=CAP))(keys)
    assert not bool(jnp.any(raws.overflow))
    return raws


def within_error(samples, expected, z=4.0):
    mean = samples.mean(axis=0)
    se = samples.std(axis=0, ddof=1) / np.sqrt(samples.shape[0])
    # 1/N: the resolution of a mean of N integers (a rare event may simply not have occurred)
    assert np.all(np.abs(mean - expected) <= z * se + 1.0 / samples.shape[0]), (mean, expected, se)


def test_crossings_match_the_closed_form(batch):
    counts = np.asarray(jax.vmap(lambda r: stats.raw_crossings(r, RADII, jnp.zeros(2)))(batch))
    expected = np.asarray(stats.expected_crossings(RADII, n_radial=10, step=0.02,
                                                   branch_prob=0.08, max_depth=DEPTH))
    assert expected[0] == pytest.approx(10 * 1.0, rel=0.3)  # mostly unbranched near the impact
    assert np.all(np.diff(expected) > 0)  # n(r) grows outwards through branching
    within_error(counts, expected)


def test_crossings_by_depth_sum_and_shape():
    by_depth = stats.expected_crossings_by_depth(RADII, n_radial=10, step=0.02,
                                                 branch_prob=0.08, max_depth=DEPTH)
    assert by_depth.shape == (DEPTH + 1, RADII.shape[0])
    # with p = 0 nothing branches: exactly n_radial crossings everywhere
    flat = stats.expected_crossings(RADII, n_radial=10, step=0.02, branch_prob=0.0, max_depth=DEPTH)
    assert np.allclose(flat, 10.0)


def test_branch_decay_sets_how_fast_branching_dies_out():
    kw = dict(n_radial=10, step=0.02, branch_prob=0.08, max_depth=DEPTH)
    slow = stats.expected_crossings(RADII, branch_decay=1.2, **kw)  # slower decay
    default = stats.expected_crossings(RADII, **kw)
    assert np.allclose(default, stats.expected_crossings(RADII, branch_decay=2.0, **kw))
    assert np.all(slow[1:] > default[1:]) and slow[0] >= default[0]
    # the generator makes room for the deeper trees a slow decay grows
    from glassfrac.pattern import rectangle
    from glassfrac.pattern._generate import Capacity

    pane = rectangle(1.0, 1.0)
    roomy = Capacity.for_params(P.replace(branch_decay=1.2), pane)
    assert sum(roomy.branch_slots) > sum(Capacity.for_params(P, pane).branch_slots)


def test_ring_counts_match_expectation(batch):
    counts = np.asarray(jax.vmap(lambda r: stats.raw_rings_within(r, RADII))(batch))
    expected = np.asarray(stats.expected_rings_within(RADII, n_rings=6, ring_radius=0.03,
                                                      ring_growth=1.4, ring_spread=0.05))
    within_error(counts, expected)


def test_crack_length_per_area_matches_expectation(batch):
    R = 0.3
    lengths = np.asarray(jax.vmap(lambda r: stats.raw_length_within(r, R, jnp.zeros(2)))(batch))
    expected = float(stats.expected_length_per_area(R, P, max_depth=DEPTH)) * np.pi * R**2
    # Ring arcs are chords of the circle (a bias below 0.5% at these spacings), so allow it.
    mean = lengths.mean()
    se = lengths.std(ddof=1) / np.sqrt(N)
    assert abs(mean - expected) <= 4 * se + 0.005 * expected


def test_measurements_on_crack_patterns_agree_with_the_raw_arrays(batch):
    raw = jax.tree.map(lambda x: x[0], batch)
    pattern = generate(P, key=KEYS[0], capacity=CAP)
    mine = stats.measure_crossings(pattern, np.asarray(RADII))
    theirs = np.asarray(stats.raw_crossings(raw, RADII, jnp.zeros(2)))
    assert np.array_equal(mine, theirs)
    # the pattern's crack ends overshoot by 10 um so that the network is closed when noded
    ends = 2 * len(pattern)
    assert stats.measure_length_within(pattern, 0.3) == pytest.approx(
        float(stats.raw_length_within(raw, 0.3, jnp.zeros(2))), abs=ends * 1e-5)
    rings = stats.measure_rings_within(pattern, np.asarray(RADII))
    assert np.all(np.diff(rings) >= 0) and rings[-1] <= 6


def fd(f, x, eps=1e-6):
    return (f(x + eps) - f(x - eps)) / (2 * eps)


@pytest.mark.parametrize("p0", [0.05, 0.3, 0.7])
def test_crossing_gradient_in_branch_probability(p0):
    f = lambda p: stats.expected_crossings(0.25, n_radial=12.0, step=0.02, branch_prob=p)  # noqa: E731
    assert float(jax.grad(f)(p0)) == pytest.approx(float(fd(f, p0)), rel=1e-5)


def test_crossing_gradient_in_radial_count():
    f = lambda n: stats.expected_crossings(0.25, n_radial=n, step=0.02, branch_prob=0.1)  # noqa: E731
    assert float(jax.grad(f)(12.0)) == pytest.approx(float(f(1.0)), rel=1e-10)


@pytest.mark.parametrize("name", ["ring_radius", "ring_growth", "ring_spread"])
def test_ring_gradients(name):
    args = {"ring_radius": 0.03, "ring_growth": 1.4, "ring_spread": 0.1}

    def f(x):
        return stats.expected_rings_within(0.2, n_rings=6, **{**args, name: x})

    x = args[name]
    assert float(jax.grad(f)(x)) == pytest.approx(float(fd(f, x)), rel=1e-5)


@pytest.mark.parametrize("name", ["branch_prob", "ring_completeness", "ring_radius"])
def test_length_gradients(name):
    def f(x):
        return stats.expected_length_per_area(0.3, P.replace(**{name: x}), max_depth=DEPTH)

    x = float(getattr(P, name))
    assert float(jax.grad(f)(x)) == pytest.approx(float(fd(f, x)), rel=1e-5)
