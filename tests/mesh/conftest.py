"""Shared particle systems for the mesh tests (small, settled a few hundred steps)."""

from __future__ import annotations

import numpy as np
import pytest

import surfels


def settled(system: surfels.ParticleSystem, steps: int = 300) -> surfels.ParticleSystem:
    sim = surfels.Simulation(system)
    sim.step(steps)
    return sim.system


def capped_sphere(radius: float = 20.0, zcut: float = 10.0, gap: float = 1.2):
    """A sphere of size-1 particles whose cap z > zcut is made of size-2 particles."""
    small = surfels.sphere(radius, size=1.0)
    big = surfels.sphere(radius, size=2.0)
    theta = np.arccos(zcut / radius) - gap / radius
    return surfels.ParticleSystem.concatenate([
        small.subset(small.positions[:, 2] <= zcut),
        big.subset(big.positions[:, 2] > radius * np.cos(theta))])


def two_spheres():
    return surfels.ParticleSystem.concatenate([surfels.sphere(10.0, center=(-15, 0, 0)),
                                               surfels.sphere(10.0, center=(15, 0, 0))])


@pytest.fixture(scope="session")
def settled_sphere():
    s = settled(surfels.sphere(20.0))
    assert s.n >= 1900
    return s


@pytest.fixture(scope="session")
def closed_systems(settled_sphere):
    """name -> (system, expected Euler characteristic per component)."""
    return {
        "sphere": (settled_sphere, (2,)),
        "torus": (settled(surfels.torus(12.0, 5.0)), (0,)),
        "two spheres": (settled(two_spheres()), (2, 2)),
        "heterogeneous": (settled(capped_sphere()), (2,)),
        "sphere (generated)": (surfels.sphere(20.0), (2,)),
        "torus (generated)": (surfels.torus(12.0, 5.0), (0,)),
        "heterogeneous (generated)": (capped_sphere(), (2,)),
    }
