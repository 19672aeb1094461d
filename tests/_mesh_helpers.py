"""Shared, cached inputs for the mesh tests (one generated pattern compile for all files)."""

from __future__ import annotations

import functools

import jax
import numpy as np

from glassfrac import get_material
from glassfrac.mesh import Impact, fracture, pane_mesh, windshield

# Small controls that every generated test pattern shares, so the generator compiles once.
SMALL = dict(
    n_radial=8, n_rings=3, step=0.05, ring_step=0.04, ring_radius=0.05, ring_growth=1.6,
    ring_completeness=1.0, branch_prob=0.0, force_falloff=0.1,
)
PANE = (0.6, 0.5, 0.006)
IMPACT = Impact((0.05, -0.02, 0.003), (0.0, 0.0, -8.0))


@functools.lru_cache(maxsize=None)
def soda_lime():
    return get_material("soda-lime")


@functools.lru_cache(maxsize=None)
def pane_fragments():
    return fracture(pane_mesh(*PANE), IMPACT, material=soda_lime(), key=jax.random.key(3), **SMALL)


@functools.lru_cache(maxsize=None)
def shield():
    return windshield(0.6, 0.4, 0.005, sag=0.06, cross_sag=0.02, resolution=(30, 16))


@functools.lru_cache(maxsize=None)
def shield_fragments():
    impact = Impact((0.0, 0.0, 0.0), (0.0, 0.0, -8.0))
    return fracture(shield(), impact, material=soda_lime(), key=jax.random.key(4), **SMALL)


def non_crack_area(fragments) -> float:
    return float(sum(f.mesh.area_faces[~f.crack_faces].sum() for f in fragments))


def volumes(meshes) -> np.ndarray:
    return np.array([abs(m.volume) for m in meshes])
