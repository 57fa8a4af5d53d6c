"""A jittered sphere of mixed particles for the physics tests: some larger, some unoriented,
some inactive, with random external forces."""

import numpy as np

import surfels as sf


def jittered_mixed_sphere(scale: float = 1.0, seed: int = 11):
    """(system, f (N, 3), g (N, 3)): sphere(6) jittered by 0.2, every 5th particle size 1.5,
    every 7th unoriented, every 11th inactive, all scaled by ``scale``; f, g random forces."""
    rng = np.random.default_rng(seed)
    s = sf.sphere(6.0)
    s.positions += rng.normal(0, 0.2, s.positions.shape)
    s.sizes[::5] = 1.5
    s.oriented[::7] = False
    s.active[::11] = False
    s.positions *= scale
    s.sizes *= scale
    return s, rng.normal(0, 0.1, (s.n, 3)), rng.normal(0, 0.1, (s.n, 3))
