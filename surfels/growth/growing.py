"""Growing (thesis §5.6.1): growth particles in the free slots of a ring around each
highlighted particle, in its tangent plane; ``growth_region`` bounds where the
Interpolation hook grows."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ValidationError
from ..physics.neighbors import neighbor_pairs
from ..surface_fit import fit_patches, neighbourhood, patch_points, tangent_frames
from ..system import ParticleSystem, natural_spacing
from .defaults import (GROW_CLEARANCE, GROW_MAX_NOISE, GROW_MIN_OPENING, STRETCH_CROWD_REACH,
                       STRETCH_MAX_ANGLE, STRETCH_MAX_CROWD, STRETCH_MAX_TILT)
from .slots import free_slots


def _ring(system: ParticleSystem, parents: np.ndarray, size: float | None,
          phase: np.ndarray | float):
    """The slots around each parent, as angles: (row (K,) into parents, theta (K,) radians,
    dist (K,) = r(s_a, s_g), growth sizes (K,))."""
    sa = system.sizes[parents]
    sg = sa.copy() if size is None else np.full(parents.size, float(size))
    # circumference of the slot circle, radius rad(a) + rad(g), over the growth diameter
    count = np.maximum(1, np.floor(np.pi * (sa + sg) / sg + 1e-9).astype(np.int64))
    row = np.repeat(np.arange(parents.size), count)
    first = np.repeat(np.cumsum(count) - count, count)
    slot = np.arange(row.size) - first
    per = np.repeat(count, count)
    phase = np.broadcast_to(np.asarray(phase, dtype=np.float64), parents.shape)
    theta = np.repeat(phase, count) + 2.0 * np.pi * slot / per
    return row, theta, np.repeat(natural_spacing(sa, sg), count), np.repeat(sg, count)


def grow_slots(system: ParticleSystem, parents: np.ndarray, size: float | None = None,
               phase: np.ndarray | float = 0.0, curvature: np.ndarray | None = None):
    """The growth slots around each parent (§5.6.1), before the overlap check.

    Args:
        system: the particles.
        parents: (P,) indices of the particles to grow around.
        size: growth size, or None for each parent's own size.
        phase: starting angle(s) in radians, scalar or (P,).
        curvature: (P,) normal curvature at each parent (``local_geometry``), or None
            for the thesis' flat placement in the tangent plane.

    Returns:
        (points (K, 3), normals (K, 3), sizes (K,), parent (K,)): N_a slots per parent,
        N_a = floor(circumference / diameter) = floor(pi (s_a + s_g) / s_g) with the
        circumference of the circle the slots lie on (6 for equal sizes, the hexagonal
        lattice; a's own circumference, pi s_a, would leave every other site empty), every
        360 / N_a degrees at distance rad(a) + rad(g) from the parent, in its tangent
        plane bent onto the osculating circle of the given curvature.
    """
    parents = np.asarray(parents, dtype=np.int64)
    row, theta, dist, sg = _ring(system, parents, size, phase)
    parent = parents[row]
    n = system.normals[parent]
    u, v = tangent_frames(n)
    t = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v
    kappa = (np.zeros(parent.size) if curvature is None
             else np.asarray(curvature, dtype=np.float64).reshape(-1)[row])
    # the slot sits on the parent's osculating circle of curvature kappa (co-circular
    # with it, thesis EQ 10): chord d at angle alpha below the tangent plane,
    # sin(alpha) = d kappa / 2, and the normal turns by 2 alpha
    sin_a = np.clip(0.5 * dist * kappa, -0.5, 0.5)
    alpha = np.arcsin(sin_a)
    pts = system.positions[parent] + dist[:, None] * (np.cos(alpha)[:, None] * t
                                                       - sin_a[:, None] * n)
    nrm = np.cos(2 * alpha)[:, None] * n + np.sin(2 * alpha)[:, None] * t
    return pts, nrm, sg, parent


COINCIDENT = 1e-3
"""Neighbors closer than this x r(s_a, s_b) count as on top of each other in
``local_geometry`` (no direction, no curvature)."""


def local_geometry(system: ParticleSystem, index, reach: float = 1.6):
    """Normal curvature and nearest-neighbor direction at each indexed particle.

    For neighbors b of a within reach x r(s_a, s_b), not on top of a (closer than
    ``COINCIDENT`` x r(s_a, s_b), as on two coincident sheets),
    kappa_a = mean of (n_b - n_a) . (p_b - p_a) / |p_b - p_a|^2, which is exactly 1/rho
    on a sphere of radius rho with outward normals (negative with inward normals, 0 on
    a plane and for a particle with no neighbor).

    Returns:
        (kappa (P,) in 1 / length units, phase (P,) angle in radians of the nearest
        neighbor in the particle's ``tangent_frames`` (u, v), NaN without a neighbor).
    """
    index = system._index(index)
    kappa = np.zeros(index.size)
    phase = np.full(index.size, np.nan)
    if index.size == 0 or system.n < 2:
        return kappa, phase
    pairs = neighbor_pairs(system.positions, system.sizes, cutoff=reach)
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    dp = system.positions[b] - system.positions[a]
    d2 = np.einsum("ij,ij->i", dp, dp)
    # a neighbor (nearly) on top of a (two coincident sheets) has no direction and would
    # divide by zero: pairs closer than COINCIDENT x r(s_a, s_b) are left out
    apart = d2 > (COINCIDENT * natural_spacing(system.sizes[a], system.sizes[b])) ** 2
    if not apart.all():
        a, b, dp, d2 = a[apart], b[apart], dp[apart], d2[apart]
    dn = system.normals[b] - system.normals[a]
    k = np.einsum("ij,ij->i", dn, dp) / d2
    total = np.bincount(a, k, system.n)
    cnt = np.bincount(a, None, system.n)
    kap = np.divide(total, cnt, out=np.zeros(system.n), where=cnt > 0)
    if a.size == 0:
        return kap[index], phase
    # nearest neighbor of each particle: sort by (a, d2), take each a's first
    order = np.lexsort((d2, a))
    first = order[np.flatnonzero(np.r_[True, np.diff(a[order]) != 0])]
    near = np.full(system.n, -1, dtype=np.int64)
    near[a[first]] = b[first]
    nb = near[index]
    has = nb >= 0
    if has.any():
        u, v = tangent_frames(system.normals[index[has]])
        d = system.positions[nb[has]] - system.positions[index[has]]
        phase[has] = np.arctan2(np.einsum("ij,ij->i", d, v), np.einsum("ij,ij->i", d, u))
    return kap[index], phase


def grow(system: ParticleSystem, mask=None, size: float | None = None,
         clearance: float = GROW_CLEARANCE, select_new: bool = False,
         within: tuple | None = None, rng: np.random.Generator | None = None,
         follow_curvature: bool = True, max_angle: float = STRETCH_MAX_ANGLE,
         max_tilt: float | None = STRETCH_MAX_TILT,
         max_crowd: int | None = STRETCH_MAX_CROWD,
         min_opening: float | None = GROW_MIN_OPENING, max_noise: float | None = GROW_MAX_NOISE,
         min_support: int = 0) -> np.ndarray:
    """One growing pass (§5.6.1) around the highlighted particles, in place.

    Args:
        system: edited in place; new particles are active, take the parent's orientation
            flag and velocity, and the fitted surface's normal.
        mask: particles to grow around (default: the selected ones).
        size: uniform growth size (only parents with size >= it grow), or None to give
            each growth particle its parent's size.
        clearance: a slot is free when no particle (old or created in this pass) lies
            within clearance x r(s_g, s_c); 0.9 keeps every pair above 0.8 r.
        select_new: select the new particles too, so repeated passes spread the growth
            over a sparse region (they join the growth). Bound it with ``within``
            (``growth_region`` of the selection): an open sheet's rim is sparse forever.
        within: (center (3,), radius) ball; slots outside it are not used (the
            region of a ``HIGHLIGHT x y z SIZE = r``).
        rng: random starting angle for parents without a neighbor (default 0); the
            others start at their nearest neighbor's direction.
        follow_curvature: put each slot on the local surface fit through the parent's
            neighbours (``surface_fit.fit_patches``: a quadric of their positions and
            normals, a plane where they cannot fix one) at chord r(s_a, s_g) from the
            parent, with the fit's normal (beyond the thesis; False gives §5.6.1
            exactly: the flat tangent plane and the parent's normal).
        max_angle: the stretch heuristic's noise guard: the fitted normal at the slot
            must lie within this many degrees of the parent's (neighbours further off do
            not enter the fit).
        max_tilt: the chord from the parent to the slot must lie within this many
            degrees of the parent's tangent plane (None: no check).
        max_crowd: at most this many particles within 1.5 r of a slot (None: no limit).
        min_opening: the slot's neighbours within 1.5 r must leave an opening of at
            least this many degrees around it, and so must the parent's (the area stays
            sparse around it; None: no check); with the clearance and the crowd limit
            this keeps a covered or noisy surface from breeding.
        max_noise: parents whose surface fit has an RMS height residual above this
            x r(s_a, s_a) do not grow (None: no check; needs ``follow_curvature``).
        min_support: parents with fewer neighbours in their surface fit do not grow
            (0: the thesis; needs ``follow_curvature``).

    Returns:
        (K,) indices of the created particles.
    """
    if size is not None and not (np.isfinite(size) and size > 0):
        raise ValidationError(f"grow: growth size must be finite and > 0, got {size!r}")
    if not (np.isfinite(clearance) and 0 < clearance):
        raise ValidationError(f"grow: clearance must be > 0, got {clearance!r}")
    _check_grow_guards(max_angle, max_tilt, max_crowd, min_opening, max_noise, min_support)
    sel = system.selected if mask is None else np.zeros(system.n, bool)
    if mask is not None:
        sel[system._index(mask)] = True
    if size is not None:
        sel = sel & (system.sizes >= size * (1 - 1e-9))
    parents = np.flatnonzero(sel)
    if parents.size == 0:
        return np.zeros(0, dtype=np.int64)
    if within is not None:
        center, rad = _ball(within)
    if follow_curvature:
        patches = fit_patches(system, parents, max_angle=max_angle, min_opening=min_opening)
        # the area stays sparse around a parent while it sees an opening; a noisy
        # or unsupported parent is no sparse area of a surface
        quiet = patches.count >= min_support
        if max_noise is not None:
            quiet &= patches.rms <= max_noise
        if min_opening is not None:
            quiet &= patches.opening >= math.radians(min_opening)
        if not quiet.all():
            parents, patches = parents[quiet], patches.take(quiet)
            if parents.size == 0:
                return np.zeros(0, dtype=np.int64)
        phase = patches.phase
    else:
        phase = local_geometry(system, parents)[1]
    # the "arbitrary starting point" is the nearest neighbor's direction, so that on a
    # hexagonal sheet every slot falls on a lattice site (a random one where it has none)
    lone = np.isnan(phase)
    phase[lone] = 0.0 if rng is None else rng.uniform(0, 2 * np.pi, int(lone.sum()))
    if follow_curvature:
        row, theta, dist, sz = _ring(system, parents, size, phase)
        pts, nrm, tilt = patch_points(patches, row, theta, dist)
        parent = parents[row]
        cos = np.einsum("ij,ij->i", nrm, system.normals[parent])
        keep = cos > math.cos(math.radians(max_angle))
        if max_tilt is not None:
            keep &= tilt < math.radians(max_tilt)
    else:
        pts, nrm, sz, parent = grow_slots(system, parents, size, phase)
        keep = np.ones(parent.size, dtype=bool)
    if within is not None:
        keep &= np.linalg.norm(pts - center, axis=1) <= rad
    if keep.any() and (max_crowd is not None or min_opening is not None):
        crowd, opening = neighbourhood(system, pts[keep], nrm[keep], sz[keep],
                                       STRETCH_CROWD_REACH)
        sparse = np.ones(crowd.size, dtype=bool)
        if max_crowd is not None:
            sparse &= crowd <= max_crowd
        if min_opening is not None:
            sparse &= opening >= math.radians(min_opening)
        keep[keep] = sparse
    pts, nrm, sz, parent = pts[keep], nrm[keep], sz[keep], parent[keep]
    ok = free_slots(system, pts, sz, clearance)
    if not ok.any():
        return np.zeros(0, dtype=np.int64)
    par = parent[ok]
    idx = system.add(pts[ok], nrm[ok], sz[ok], active=True,
                     oriented=system.oriented[par], selected=select_new,
                     parents=par)  # colors and attributes: the parent's
    system.velocities[idx] = system.velocities[par]
    return idx


def _check_grow_guards(max_angle, max_tilt, max_crowd, min_opening, max_noise, min_support):
    """Raise a ValidationError naming the first out-of-range noise-guard setting."""
    def number(v):
        return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) \
            and math.isfinite(v)

    checks = (("max_angle", max_angle, False, lambda v: 0 < v <= 180, "in degrees (0..180]"),
              ("max_tilt", max_tilt, True, lambda v: 0 < v <= 90, "in degrees (0..90] or None"),
              ("max_crowd", max_crowd, True, lambda v: v >= 0 and v == int(v),
               "a whole number >= 0 or None"),
              ("min_opening", min_opening, True, lambda v: 0 <= v <= 360,
               "in degrees [0..360] or None"),
              ("max_noise", max_noise, True, lambda v: v > 0, "> 0 (x r) or None"),
              ("min_support", min_support, False, lambda v: v >= 0 and v == int(v),
               "a whole number >= 0"))
    for name, v, optional, ok, what in checks:
        if v is None and optional:
            continue
        if not (number(v) and ok(v)):
            raise ValidationError(f"grow: {name} must be {what}, got {v!r}")


def growth_region(system: ParticleSystem, size: float | None = None):
    """The ball a spreading growth stays in: the selection's bounding ball, padded.

    Centre: the middle of the selected particles' bounding box; radius: the farthest
    selected centre from it plus the largest slot distance r(s_a, s_g), so every slot of
    the highlighted particles themselves is inside (a single §5.6.1 pass is never cut).
    A hole ringed by the highlighted particles lies inside it.

    Returns:
        (center (3,), radius) or None when nothing is selected.
    """
    sel = np.flatnonzero(system.selected)
    if sel.size == 0:
        return None
    p = system.positions[sel]
    center = 0.5 * (p.min(axis=0) + p.max(axis=0))
    sa = system.sizes[sel]
    pad = float(np.max(natural_spacing(sa, sa if size is None else np.full(sa.size, size))))
    return center, float(np.max(np.linalg.norm(p - center, axis=1))) + pad


def _ball(within):
    try:
        center, rad = within
        center = np.asarray(center, dtype=np.float64).reshape(3)
        rad = float(rad)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"within must be (center (3,), radius), got {within!r}") from exc
    if not (np.all(np.isfinite(center)) and np.isfinite(rad) and rad > 0):
        raise ValidationError(f"within needs a finite center and a radius > 0, got {within!r}")
    return center, rad
