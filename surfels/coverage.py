"""How well a (heterogeneous) particle system covers a reference surface.

The measure of issue 16, shared by the heterogeneous pass, the benchmarks and the tests.
A reference point p (a particle of the homogeneous sampling of the same data) is
*covered* when it lies on some disc of the system: for a disc with centre c, unit normal
n and radius rad,

- off the disc's plane: |(p - c) . n| <= ``off_plane`` (default 0.5 r(1,1)), and
- laterally: sqrt(|p - c|^2 - ((p - c) . n)^2) <= ``lateral`` x rad (default 1.16).

A hexagonal sheet of touching equal discs (spacing 2 rad) leaves no point further than
2 rad / sqrt(3) = 1.155 rad from every centre, so with 1.16 it scores 100 %.

r(1,1) is the reference's natural spacing: r(1,1) x the smallest reference size, in the
reference's world units. Everything is compared in world units (positions x ``scale``),
so the two systems may have different scales.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ValidationError
from .system import R11, ParticleSystem

LATERAL = 1.16
"""Default lateral reach of a disc, in its radii (hexagonal sheet: 2 / sqrt(3) = 1.155)."""
OFF_PLANE = 0.5
"""Default reach off a disc's plane, in r(1,1) of the reference."""
MAX_MOVE = 0.5
"""Farthest a centre may move from its anchor under CoverageConstraint, in r(1,1)."""


@dataclass(frozen=True)
class Coverage:
    """Result of :func:`coverage`.

    Attributes:
        fraction: share of the reference points that are covered, in [0, 1].
        covered: (M,) bool, per reference point.
        centre_distance: (N,) distance of each disc centre to the reference surface (the
            tangent plane of its nearest reference particle), in r(1,1) of the reference.
        unit: r(1,1) of the reference in world units.
    """

    fraction: float
    covered: np.ndarray
    centre_distance: np.ndarray
    unit: float

    @property
    def max_centre_distance(self) -> float:
        """Largest centre distance to the reference surface, in r(1,1) (0 if no disc)."""
        return float(self.centre_distance.max()) if len(self.centre_distance) else 0.0


def _world(system: ParticleSystem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return system.positions * system.scale, system.normals, system.radii * system.scale


def covered_mask(points: np.ndarray, centres: np.ndarray, normals: np.ndarray,
                 radii: np.ndarray, off_plane: float, lateral: float = LATERAL) -> np.ndarray:
    """Which points lie on at least one disc (all arrays in one length unit).

    Args:
        points: (M, 3) points.
        centres: (N, 3) disc centres.
        normals: (N, 3) unit disc normals.
        radii: (N,) disc radii.
        off_plane: largest distance off a disc's plane (length).
        lateral: largest distance along the plane, in multiples of the disc's radius.

    Returns:
        (M,) bool.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    out = np.zeros(len(pts), dtype=bool)
    if len(pts) == 0 or len(centres) == 0:
        return out
    reach = np.sqrt((lateral * np.asarray(radii, dtype=np.float64)) ** 2 + off_plane ** 2)
    hits = cKDTree(pts).query_ball_point(centres, reach)
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    if counts.sum() == 0:
        return out
    disc = np.repeat(np.arange(len(centres)), counts)
    pt = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if len(h)])
    d = pts[pt] - centres[disc]
    h = np.einsum("ij,ij->i", d, normals[disc])
    lat2 = np.einsum("ij,ij->i", d, d) - h * h
    ok = (np.abs(h) <= off_plane) & (lat2 <= (lateral * radii[disc]) ** 2)
    out[pt[ok]] = True
    return out


def distance_to_surface(points: np.ndarray, ref_points: np.ndarray,
                        ref_normals: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the tangent plane of its nearest reference point."""
    from scipy.spatial import cKDTree

    if len(points) == 0:
        return np.zeros(0)
    _, idx = cKDTree(ref_points).query(points)
    return np.abs(np.sum((points - ref_points[idx]) * ref_normals[idx], axis=1))


def coverage(reference: ParticleSystem, system: ParticleSystem, *,
             off_plane: float = OFF_PLANE, lateral: float = LATERAL) -> Coverage:
    """How much of ``reference``'s surface the discs of ``system`` cover (module docstring).

    Args:
        reference: the homogeneous sampling of the surface (its particles are the points).
        system: the system to judge (usually heterogeneous), any scale.
        off_plane: reach off a disc's plane, in r(1,1) of the reference.
        lateral: reach along the plane, in the disc's radii.

    Returns:
        A :class:`Coverage`.
    """
    for name, s in (("reference", reference), ("system", system)):
        if not isinstance(s, ParticleSystem):
            raise ValidationError(f"coverage: {name} must be a ParticleSystem, "
                                  f"got {type(s).__name__}")
    if reference.n == 0:
        raise ValidationError("coverage: the reference system has no particles")
    for name, v in (("off_plane", off_plane), ("lateral", lateral)):
        if not (np.isfinite(v) and v > 0):
            raise ValidationError(f"coverage: {name} must be a finite number > 0, got {v!r}")
    unit = R11 * float(reference.sizes.min()) * float(reference.scale)
    ref_p, ref_n, _ = _world(reference)
    p, n, rad = _world(system)
    mask = covered_mask(ref_p, p, n, rad, off_plane * unit, lateral)
    dist = distance_to_surface(p, ref_p, ref_n) / unit
    return Coverage(float(mask.mean()), mask, dist, unit)


class CoverageConstraint:
    """A Simulation hook that keeps every particle where its disc covers its footprint.

    The footprint of particle g is the set of reference points it stands for (for a
    conglomerate of :func:`surfels.hetero.heterogenize_groups`, the input particles it
    replaced; for an unmerged particle, its own start position). At the start g's disc
    (centre a_g, normal m_g) covers them. Each step the disc is held where it still does,
    by the triangle inequality: with F = max |q - a_g| over g's footprint and H the
    largest height max |(q - a_g) . m_g|, the slack S = off_plane - H is split in two:

    - the centre moves at most lateral x rad_g - F from a_g (and at most ``max_move``
      r(1,1)), and at most S / 2 along m_g;
    - the normal tilts from m_g at most asin(S / (2 (rho + move))), rho the footprint's
      largest distance from a_g along the plane and move the centre's slack above.

    Then every footprint point stays within lateral x rad_g of the centre and within
    off_plane of the plane, whatever the physics does inside these bounds. Given the
    footprint's normals, a centre is first also held within off_plane / 2 of the tangent
    plane of the footprint point nearest to it (on the reference surface).

    Args:
        system: the particles, at the positions that cover their footprints.
        points: (M, 3) footprint points, world units.
        owner: (M,) int index of the particle each point belongs to.
        unit: r(1,1) of the reference in world units (``off_plane`` is in this unit).
        lateral, off_plane: the reach of a disc, as in :func:`coverage`.
        normals: (M, 3) unit normals of the footprint points (None: no surface clamp).
        max_move: no centre moves further than this (in r(1,1)) from its anchor: on a
            curved surface a longer slide would leave the reference surface's tangent
            planes by more than the off-plane slack allows.
    """

    def __init__(self, system: ParticleSystem, points: np.ndarray, owner: np.ndarray,
                 unit: float, lateral: float = LATERAL, off_plane: float = OFF_PLANE,
                 normals: np.ndarray | None = None, max_move: float = MAX_MOVE):
        owner = np.asarray(owner, dtype=np.int64)
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape != (len(owner), 3) or (len(owner) and (owner.min() < 0
                                                            or owner.max() >= system.n)):
            raise ValidationError("CoverageConstraint: points must be (M, 3) and owner (M,) "
                                  "indices of the system's particles")
        self.anchor = system.positions * system.scale
        self.normal = system.normals.copy()
        d = pts - self.anchor[owner]
        dist = np.linalg.norm(d, axis=1)
        h = np.abs(np.einsum("ij,ij->i", d, self.normal[owner]))
        lat = np.sqrt(np.maximum(dist * dist - h * h, 0.0))
        far, high, rho = (np.zeros(system.n) for _ in range(3))
        np.maximum.at(far, owner, dist)
        np.maximum.at(high, owner, h)
        np.maximum.at(rho, owner, lat)
        rad = system.radii * system.scale
        half = np.maximum(off_plane * unit - high, 0.0) / 2.0
        self.move_slack = np.clip(lateral * rad * (1.0 - 1e-9) - far, 0.0, max_move * unit)
        self.height_slack = half
        reach = rho + self.move_slack               # footprint's farthest lateral reach
        self.tilt_slack = np.where(reach > half,
                                   np.arcsin(np.minimum(half / np.maximum(reach, 1e-300), 1.0)),
                                   np.pi)
        self.n = system.n
        self._surface = None
        if normals is not None:
            from scipy.spatial import cKDTree

            self._surface = (cKDTree(pts), pts, np.asarray(normals, dtype=np.float64),
                             0.5 * off_plane * unit)

    def project(self, world: np.ndarray, rounds: int = 1) -> np.ndarray:
        """(N, 3) world centres moved back into their slack around the anchors (and, with
        normals given, near the reference surface first: ``rounds`` rounds of both
        clamps, the slack last, so coverage holds exactly)."""
        for _ in range(rounds if self._surface is not None else 1):
            if self._surface is not None:
                tree, pts, nrm, lim = self._surface
                _, idx = tree.query(world)
                h = np.einsum("ij,ij->i", world - pts[idx], nrm[idx])
                world = world - (h - np.clip(h, -lim, lim))[:, None] * nrm[idx]
            d = world - self.anchor
            h = np.einsum("ij,ij->i", d, self.normal)
            d += (np.clip(h, -self.height_slack, self.height_slack) - h)[:, None] * self.normal
            dist = np.linalg.norm(d, axis=1)
            d *= np.minimum(1.0, self.move_slack / np.maximum(dist, 1e-300))[:, None]
            world = self.anchor + d
        return world

    def turn(self, normals: np.ndarray) -> np.ndarray:
        """(N, 3) unit normals turned back to within their tilt slack of the anchors'."""
        m = self.normal
        c = np.clip(np.einsum("ij,ij->i", normals, m), -1.0, 1.0)
        over = np.arccos(c) > self.tilt_slack
        if not over.any():
            return normals
        t = normals[over] - c[over, None] * m[over]
        tn = np.linalg.norm(t, axis=1, keepdims=True)
        t = np.where(tn > 1e-12, t / np.maximum(tn, 1e-300), _any_perpendicular(m[over]))
        th = self.tilt_slack[over, None]
        out = normals.copy()
        out[over] = np.cos(th) * m[over] + np.sin(th) * t
        return out

    def apply(self, system: ParticleSystem, rounds: int = 4) -> None:
        """Hold ``system`` (the one it was made for) within the slack, in place; more
        rounds bring the centres nearer the reference surface (each step uses one)."""
        if system.n != self.n:
            raise ValidationError("CoverageConstraint: the particle set changed while settling")
        system.positions[:] = self.project(system.positions * system.scale,
                                           rounds) / system.scale
        system.normals[:] = self.turn(system.normals)

    def __call__(self, sim) -> None:
        self.apply(sim.system, rounds=1)


def _any_perpendicular(m: np.ndarray) -> np.ndarray:
    """(K, 3) unit vectors perpendicular to the unit rows of m."""
    a = np.where(np.abs(m[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = np.cross(m, a)
    return t / np.linalg.norm(t, axis=1, keepdims=True)
