"""The push sphere and the grow sphere (thesis §6.2, figure 18): particles in the leading
hemisphere of a moving sphere are put on its surface; the grow sphere also fills the gaps
that open there with new particles."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..growth import free_slots
from ..physics.neighbors import neighbor_pairs
from ..system import SIZE_RANGE, ParticleSystem, natural_spacing
from .base import _positive, _system_of, _vec3, touch


MAX_SUBSTEPS = 100_000
"""Most kinematic substeps one tool move may take (a move through the particles that
needs more is refused: give it more STEPS)."""

MAX_GROW_SHELL = 100_000
"""Most particles of its own size a grow sphere's surface may hold (4 pi radius^2 over
the area of one, (sqrt(3)/2) r(s,s)^2): a larger sphere of tiny particles would fill its
gaps with hundreds of thousands, one substep at a time (a fuzz case, GROW_SPHERE of
radius 23 with s = 0.13, ran for minutes); it is refused before anything moves."""


def _segment_in_box(start: np.ndarray, delta: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """(t0, t1) with start + t delta inside the box lo..hi for t in [t0, t1] within [0, 1],
    or None when the segment misses the box (slab clipping)."""
    t0, t1 = 0.0, 1.0
    for a in range(3):
        if delta[a] == 0.0:
            if not lo[a] <= start[a] <= hi[a]:
                return None
            continue
        with np.errstate(over="ignore", divide="ignore"):  # a tiny step: t = +-inf is right
            ta, tb = (lo[a] - start[a]) / delta[a], (hi[a] - start[a]) / delta[a]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 > t1:
            return None
    return t0, t1


def push_sphere(system: ParticleSystem, center, radius: float, direction,
                trailing: bool = True) -> np.ndarray:
    """Put the particles in the sphere's leading hemisphere on its surface (§6.2), in place.

    A particle inside the sphere with (p - c) . direction >= 0 moves radially onto the
    surface; its normal becomes the sphere's normal there, signed to agree with the
    particle's own (so a sheet keeps its orientation whichever side it is pushed from);
    its velocities are zeroed.

    Args:
        center: (3,) sphere center.
        radius: sphere radius.
        direction: (3,) the sphere's motion (any length; zero pushes every particle inside).
        trailing: also put back on the surface the particles inside the trailing
            hemisphere (beyond the thesis). With moves split into small substeps none
            gets there by the sphere's motion, but a sheet wrapped round the sphere pulls
            its particles in below the equator; left inside they would crumple.

    Returns:
        (K,) indices of the particles placed.
    """
    c = _vec3("push sphere center", center)
    r = _positive("push sphere radius", radius)
    d = _vec3("push direction", direction)
    rel = system.positions - c
    dist2 = np.einsum("ij,ij->i", rel, rel)
    hit = dist2 < r * r
    if not trailing:
        hit &= rel @ d >= 0.0
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return idx
    rel = rel[idx]
    dist = np.sqrt(dist2[idx])
    # a particle exactly at the center goes out along the motion
    along = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([0.0, 0.0, 1.0])
    zero = dist < 1e-12
    rel[zero] = along
    dist[zero] = 1.0
    out = rel / dist[:, None]
    system.positions[idx] = c + r * out
    sign = np.where(np.einsum("ij,ij->i", out, system.normals[idx]) >= 0, 1.0, -1.0)
    system.normals[idx] = out * sign[:, None]
    system.velocities[idx] = 0.0
    system.normal_velocities[idx] = 0.0
    return idx


def fill_sphere_gaps(system: ParticleSystem, center, radius: float, direction, size: float,
                     on: np.ndarray | None = None, lower: float = 1.5, upper: float = 3.0,
                     clearance: float = 0.8) -> np.ndarray:
    """Fill the gaps that opened on a sphere's surface (§6.2's grow sphere), in place.

    Two particles on the surface (``on``, default: within 1 % of it in the leading
    hemisphere) whose gap lies in (lower, upper) x r(s_a, s_b) get a new particle of
    ``size`` at the midpoint of their arc, on the surface, with the sphere's normal
    (signed like theirs), unless a particle already lies within clearance x r of it.

    Returns:
        (K,) indices of the created particles.
    """
    c = _vec3("grow sphere center", center)
    r = _positive("grow sphere radius", radius)
    d = _vec3("grow direction", direction)
    size = _positive("grow sphere particle size", size)
    rel = system.positions - c
    if on is None:
        dist = np.linalg.norm(rel, axis=1)
        on = np.flatnonzero((np.abs(dist - r) <= 0.01 * r) & (rel @ d >= 0.0))
    on = np.asarray(on, dtype=np.int64)
    if on.size < 2:
        return np.zeros(0, dtype=np.int64)
    pairs = neighbor_pairs(system.positions[on], system.sizes[on], cutoff=upper)
    if pairs.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    a, b = on[pairs[:, 0]], on[pairs[:, 1]]
    gap = (np.linalg.norm(system.positions[b] - system.positions[a], axis=1)
           / natural_spacing(system.sizes[a], system.sizes[b]))
    keep = gap > lower
    a, b, gap = a[keep], b[keep], gap[keep]
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    mid = rel[a] + rel[b]
    norm = np.linalg.norm(mid, axis=1)
    ok = norm > 1e-9 * r
    a, b, gap, mid, norm = a[ok], b[ok], gap[ok], mid[ok], norm[ok]
    out = mid / norm[:, None]
    pts = c + r * out
    sign = np.where(np.einsum("ij,ij->i", out, system.normals[a]) >= 0, 1.0, -1.0)
    free = free_slots(system, pts, np.full(a.size, size), clearance, np.argsort(-gap, kind="stable"))
    if not free.any():
        return np.zeros(0, dtype=np.int64)
    return system.add(pts[free], out[free] * sign[free, None], size, active=True,
                      oriented=system.oriented[a[free]])


@dataclass(eq=False)
class PushSphere:
    """The push sphere; with ``grow_size`` set it is the grow sphere.

    Attributes:
        center: (3,) where it is.
        radius: its radius.
        grow_size: size of the particles the grow sphere creates in gaps, or None (push).
        max_substep: largest move per kinematic application, in units of the smallest
            particle radius; longer moves are split so no particle is jumped over.
    """

    center: np.ndarray
    radius: float
    grow_size: float | None = None
    max_substep: float = 0.25

    def __post_init__(self):
        self.center = _vec3("push sphere center", self.center)
        self.radius = _positive("push sphere radius", self.radius)
        if self.grow_size is not None:
            self.grow_size = _positive("grow sphere particle size", self.grow_size, SIZE_RANGE[1])
            if self.grow_size < SIZE_RANGE[0]:
                raise ValidationError(f"grow sphere particle size must be within [{SIZE_RANGE[0]:g}, "
                                      f"{SIZE_RANGE[1]:g}], got {self.grow_size:g}")
        self.max_substep = _positive("max_substep", self.max_substep)
        self.check_shell()

    def check_shell(self) -> None:
        """Refuse a grow sphere whose surface holds more than ``MAX_GROW_SHELL`` particles
        of its size."""
        if self.grow_size is None:
            return
        spacing = natural_spacing(self.grow_size, self.grow_size)
        shell = 4.0 * math.pi * self.radius ** 2 / (math.sqrt(3.0) / 2.0 * spacing ** 2)
        if shell > MAX_GROW_SHELL:
            raise ValidationError(
                f"a grow sphere of radius {self.radius:.4g} with particles of size "
                f"{self.grow_size:.4g} would hold up to {shell:,.0f} particles on its surface, "
                f"more than {MAX_GROW_SHELL:,}; give it a larger s or a smaller radius")

    def apply(self, target, direction) -> np.ndarray:
        """Push (and grow) at the current position; returns the (N,) bool mask touched."""
        s = _system_of(target)
        placed = push_sphere(s, self.center, self.radius, direction)
        created = np.zeros(0, dtype=np.int64)
        if self.grow_size is not None:
            created = fill_sphere_gaps(s, self.center, self.radius, direction, self.grow_size)
        mask = np.zeros(s.n, dtype=bool)
        mask[placed] = True
        mask[created] = True
        return mask

    def substeps(self, system: ParticleSystem, to) -> tuple[int, float, tuple | None]:
        """The kinematic substeps a move from the center to ``to`` (3,) takes: (count,
        length of the path within reach of a particle, (t0, t1) of that part along the
        move or None). Only that part is substepped, each substep at most
        ``max_substep`` x the smallest radius: a sphere coming from 1e20 away takes as
        many as one starting at the particles.

        Raises:
            ValidationError: more than ``MAX_SUBSTEPS`` substeps.
        """
        to = _vec3("push sphere target", to)
        delta = to - self.center
        if not system.n:
            return 0, 0.0, None
        reach = self.radius + float(np.max(system.radii))
        span = _segment_in_box(self.center, delta, system.positions.min(axis=0) - reach,
                               system.positions.max(axis=0) + reach)
        if span is None:
            return 0, 0.0, None
        length = float(np.linalg.norm(delta)) * (span[1] - span[0])
        unit = float(np.min(system.radii))
        k = max(1, int(math.ceil(length / (self.max_substep * unit))))
        if k > MAX_SUBSTEPS:
            raise ValidationError(
                f"the push sphere's path of {length:.3g} through the particles needs {k:,} "
                f"substeps of {self.max_substep:g} x the smallest radius ({unit:.3g}), more "
                f"than {MAX_SUBSTEPS:,}; move it a shorter way or use larger particles")
        return k, length, span

    def move_to(self, target, to) -> np.ndarray:
        """Move the sphere to ``to`` in kinematic substeps; returns the (N,) mask touched.

        With a Simulation as target the touched particles and their neighbors are heated.
        """
        s = _system_of(target)
        to = _vec3("push sphere target", to)
        self.check_shell()   # (its radius or size may have been set since it was made)
        delta = to - self.center
        touched = np.zeros(s.n, dtype=bool)
        start = self.center.copy()
        k, _, span = self.substeps(s, to)
        if span is None:
            self.center = start + delta
            return touched
        t0, t1 = span
        for j in range(1, k + 1):
            self.center = start + delta * (t0 + (t1 - t0) * j / k)
            m = self.apply(s, delta)
            touched = np.concatenate([touched, np.zeros(m.size - touched.size, bool)]) | m
        self.center = start + delta
        if touched.any() and not isinstance(target, ParticleSystem):
            touch(target, touched)
        return touched


def grow_sphere(center, radius: float, size: float) -> PushSphere:
    """A grow sphere (a PushSphere with ``grow_size=size``)."""
    return PushSphere(center, radius, grow_size=size)
