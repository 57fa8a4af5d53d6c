"""Measures of a morph against its destination (acceptance figures of issue 6).

Analytic surfaces are callables mapping (N, 3) points to (N,) unsigned distances;
``sample`` gives evenly spread points of the surface for the hole test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.neighbors import neighbor_pairs
from ..system import R11, ParticleSystem
from .correspond import components


@dataclass(frozen=True)
class SphereSurface:
    radius: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        return np.abs(np.linalg.norm(p - np.asarray(self.center), axis=1) - self.radius)

    def sample(self, spacing: float) -> np.ndarray:
        n = max(8, int(4 * np.pi * self.radius ** 2 / spacing ** 2))
        k = np.arange(n) + 0.5
        z = 1 - 2 * k / n
        phi = np.pi * (1 + np.sqrt(5)) * k
        rho = np.sqrt(1 - z * z)
        return np.asarray(self.center) + self.radius * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1)

    def area(self) -> float:
        return 4 * np.pi * self.radius ** 2


@dataclass(frozen=True)
class TorusSurface:
    major: float
    minor: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        q = p - np.asarray(self.center)
        ring = np.hypot(q[:, 0], q[:, 1]) - self.major
        return np.abs(np.hypot(ring, q[:, 2]) - self.minor)

    def sample(self, spacing: float) -> np.ndarray:
        nv = max(8, int(2 * np.pi * self.minor / spacing))
        nu = max(8, int(2 * np.pi * (self.major + self.minor) / spacing))
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                           np.linspace(0, 2 * np.pi, nv, endpoint=False))
        ring = self.major + self.minor * np.cos(v)
        pts = np.stack([ring * np.cos(u), ring * np.sin(u), self.minor * np.sin(v)], -1).reshape(-1, 3)
        return pts + np.asarray(self.center)

    def area(self) -> float:
        return 4 * np.pi ** 2 * self.major * self.minor


@dataclass(frozen=True)
class CylinderSurface:
    """Open cylinder about the z axis, |z - center_z| <= height / 2 (its side only)."""

    radius: float
    height: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        q = p - np.asarray(self.center)
        dr = np.abs(np.hypot(q[:, 0], q[:, 1]) - self.radius)
        dz = np.maximum(np.abs(q[:, 2]) - self.height / 2, 0)
        return np.hypot(dr, dz)

    def sample(self, spacing: float) -> np.ndarray:
        nu = max(8, int(2 * np.pi * self.radius / spacing))
        nz = max(2, int(self.height / spacing))
        u, z = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                           np.linspace(-self.height / 2, self.height / 2, nz))
        pts = np.stack([self.radius * np.cos(u), self.radius * np.sin(u), z], -1).reshape(-1, 3)
        return pts + np.asarray(self.center)

    def area(self) -> float:
        return 2 * np.pi * self.radius * self.height


@dataclass(frozen=True)
class UnionSurface:
    parts: tuple

    def distance(self, p: np.ndarray) -> np.ndarray:
        return np.min(np.stack([s.distance(p) for s in self.parts]), axis=0)

    def sample(self, spacing: float) -> np.ndarray:
        return np.concatenate([s.sample(spacing) for s in self.parts])

    def area(self) -> float:
        return float(sum(s.area() for s in self.parts))


def component_count(system: ParticleSystem, link_r: float = 1.5) -> int:
    """Connected components of particles linked within link_r x r(s_a, s_b) (0 when empty)."""
    if system.n == 0:
        return 0
    return int(components(system.positions, system.sizes, link_r).max() + 1)


def sparse_fraction(system: ParticleSystem, link_r: float = 1.5, min_neighbors: int = 3) -> float:
    """Fraction of particles with fewer than min_neighbors neighbors within link_r x r (a cloud test)."""
    if system.n == 0:
        return 0.0
    pairs = neighbor_pairs(system.positions, system.sizes, cutoff=link_r)
    cnt = np.bincount(pairs.ravel(), minlength=system.n)
    return float(np.mean(cnt < min_neighbors))


def surface_report(system: ParticleSystem, surface, destination_count: int | None = None,
                   destination_components: int | None = None) -> dict:
    """Acceptance figures of a final frame against an analytic surface.

    Returns:
        dict with mean/max distance (r(1,1) units), hole (largest distance of a surface
        sample point to the nearest particle, r(1,1) units), count, count error (fraction),
        components, sparse fraction.
    """
    from scipy.spatial import cKDTree

    d = surface.distance(system.positions) / R11
    samples = surface.sample(0.3 * R11)
    hole = float(cKDTree(system.positions).query(samples)[0].max() / R11)
    rep = {"mean": float(d.mean()), "max": float(d.max()), "hole": hole, "count": system.n,
           "components": component_count(system), "sparse": sparse_fraction(system)}
    if destination_count:
        rep["count_error"] = abs(system.n - destination_count) / destination_count
    if destination_components is not None:
        rep["components_ok"] = rep["components"] == destination_components
    return rep
