"""Shared test constants (imported by several test modules)."""

from glassfrac.pattern import Capacity

# One generator capacity for every pattern test, so that the JAX generator compiles once per
# test session instead of once per test.
CAP = Capacity(max_radials=16, max_steps=64, branch_slots=(32, 32, 32), max_rings=8,
               max_arcs=64, arc_points=16)
