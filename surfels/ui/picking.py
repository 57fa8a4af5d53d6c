"""Click rays to particles and points (thesis §6.1.2, the mouse).

A click in the page gives a ray (origin, unit direction) in world coordinates; the
particle it picks is the first one whose disc the ray passes through (perpendicular
distance below the particle radius, smallest ray parameter), or, when the ray passes
between discs, the one closest to the ray within ``tolerance`` radii. All vectorized
over the particles.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..errors import ValidationError
from ..system import ParticleSystem

__all__ = ["pick", "pick_in_systems", "ray_plane"]


def _ray(origin, direction) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(origin, dtype=np.float64).reshape(-1)
    d = np.asarray(direction, dtype=np.float64).reshape(-1)
    if o.shape != (3,) or d.shape != (3,) or not (np.all(np.isfinite(o)) and np.all(np.isfinite(d))):
        raise ValidationError(f"a ray needs a finite (3,) origin and direction, got {origin!r}, {direction!r}")
    norm = np.linalg.norm(d)
    if norm == 0:
        raise ValidationError("a ray direction must be non-zero")
    return o, d / norm


def pick(origin, direction, positions: np.ndarray, radii: np.ndarray,
         tolerance: float = 2.0) -> tuple[int, float]:
    """The particle a click ray picks.

    Args:
        origin: (3,) ray origin (world units, those of ``positions``).
        direction: (3,) ray direction (any length).
        positions: (N, 3) particle centers.
        radii: (N,) particle radii.
        tolerance: a ray that passes through no particle still picks the one closest
            to it if that one is within ``tolerance`` of its radii.

    Returns:
        (index, t): the picked particle and its distance along the ray, or (-1, inf).
    """
    o, d = _ray(origin, direction)
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if p.shape[0] == 0:
        return -1, np.inf
    rel = p - o
    t = rel @ d                                              # (N,) along the ray
    perp2 = np.einsum("ij,ij->i", rel, rel) - t * t          # squared distance to the line
    ahead = t > 0
    hit = ahead & (perp2 <= r * r)
    if hit.any():
        idx = np.flatnonzero(hit)
        i = int(idx[np.argmin(t[idx])])
        return i, float(t[i])
    ratio = np.where(ahead, np.sqrt(np.maximum(perp2, 0.0)) / np.maximum(r, 1e-300), np.inf)
    i = int(np.argmin(ratio))
    if ratio[i] <= tolerance:
        return i, float(t[i])
    return -1, np.inf


def pick_in_systems(origin, direction, systems: Mapping[int, ParticleSystem],
                    only: int | None = None, tolerance: float = 2.0) -> tuple[int, int]:
    """The (system number, particle index) a ray picks over several systems (-1, -1: none).

    A direct hit (through a disc) beats a near miss; among hits the nearest along the
    ray wins. ``only`` restricts the pick to one system.
    """
    best = (np.inf, np.inf, -1, -1)                          # (miss?, t, k, i)
    for k, s in systems.items():
        if (only is not None and k != only) or s.n == 0:
            continue
        i, t = pick(origin, direction, s.positions, s.radii, tolerance)
        if i < 0:
            continue
        o, d = _ray(origin, direction)
        rel = s.positions[i] - o
        miss = float(np.dot(rel, rel) - t * t > s.radii[i] ** 2)
        cand = (miss, t, k, i)
        if cand[:2] < best[:2]:
            best = cand
    return best[2], best[3]


def ray_plane(origin, direction, point, normal) -> np.ndarray | None:
    """Where a ray meets the plane through ``point`` with ``normal`` ((3,) or None if parallel
    or behind the origin)."""
    o, d = _ray(origin, direction)
    q = np.asarray(point, dtype=np.float64).reshape(3)
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    den = float(d @ n)
    if abs(den) < 1e-12:
        return None
    t = float((q - o) @ n) / den
    if t < 0:
        return None
    return o + t * d
