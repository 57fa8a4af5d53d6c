"""Automatic particle creation: the growing and stretching heuristics (thesis §5.6).

Growing (§5.6.1): around each highlighted particle a, N = circumference(a) / diameter(g)
slots are placed every 360/N degrees in a's tangent plane at distance
rad(a) + rad(g) = r(s_a, s_g); a growth particle g is created in every slot that overlaps
no existing particle (nor one created earlier in the same pass). The growth size is
uniform (then only highlighted particles at least as large as g grow), or equal to each
parent's size.

Stretching (§5.6.2): among the active particles, two neighbors a, b whose gap d lies in
(lower, upper) x r(s_a, s_b) (1.8 and 2.5) and whose normals differ by less than 82 degrees
get a new particle at their midpoint, with the mean normal and the mean size, unless a
particle already lies within clearance x r (0.8) of the midpoint or among the
particles created in the same pass. The neighbor pairs and the clearance check both go
through the spatial hash (``neighbor_pairs``), so a pass is O(N).

Both are pure functions over a ParticleSystem that append particles in place and return
the new indices; ``Interpolation`` is the Simulation hook that runs them while animating
(the thesis' INTERPOLATION GROW / STRETCH MOPS_ON).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import njit

from .errors import ValidationError
from .physics.neighbors import neighbor_pairs
from .surface_fit import (fit_patches, neighbourhood, patch_points,  # noqa: F401
                          tangent_frames)
from .system import R11, ParticleSystem, natural_spacing

STRETCH_LOWER = 1.8
"""Stretch when the gap exceeds this x r(s_a, s_b) (§5.6.2, dist_lower)."""
STRETCH_UPPER = 2.5
"""... and is below this x r(s_a, s_b) (§5.6.2, dist_upper)."""
STRETCH_MAX_ANGLE = 82.0
"""Largest angle between the two normals, degrees (§5.6.2, the "critical" angle)."""
STRETCH_MAX_TILT = 30.0
"""The opening must lie within this many degrees of both tangent planes (beyond the thesis)."""
STRETCH_MAX_CROWD = 8
"""A new particle may have at most this many particles within 1.5 r (beyond the thesis)."""
STRETCH_CROWD_REACH = 1.5
STRETCH_CLEARANCE = 0.8
"""No particle may lie within this x r of the new particle (§5.6.2)."""
GROW_CLEARANCE = 0.9
"""A growth slot is taken when an existing particle lies within this x r(s_g, s_c)."""
GROW_MIN_OPENING = 100.0
"""A slot must see an opening of at least this many degrees between its neighbours within
1.5 r (beyond the thesis): a site inside a covered sheet sees 60°, a hole's next site 120°
or more, so a covered (or noisy) surface does not breed."""
GROW_MAX_NOISE = 0.15
"""A parent whose surface fit leaves its neighbours an RMS height residual above this
x r(s_a, s_a) is in a noisy area and does not grow (a settled sphere: 0.02, a settled
torus 8/3: 0.10 at most, positions jittered by 0.1 r: 0.08 median, by 0.2 r: 0.17)."""
GROW_MIN_SUPPORT = 2
"""The Interpolation hook grows only around particles with this many neighbours in their
surface fit (a stray particle thrown off a surface is no sparse area of it)."""

PairFilter = Callable[[np.ndarray], np.ndarray]
"""Maps (M, 2) index pairs to an (M,) bool mask of pairs that must not be bridged."""


# ----------------------------------------------------------------- conflicts
@njit(cache=True)
def _greedy_accept(n_old, k, pi, pj, order):
    """Accept candidates in ``order``; reject those near an existing particle or an accepted one.

    Args:
        n_old: number of existing particles (indices < n_old in the pair list).
        k: number of candidates (indices n_old .. n_old + k - 1).
        pi, pj: (M,) pair lists over the concatenated set, pi < pj.
        order: (k,) candidate priority order.

    Returns:
        (k,) bool accepted.
    """
    blocked = np.zeros(k, dtype=np.bool_)
    m = pi.shape[0]
    # candidate-candidate adjacency in CSR
    deg = np.zeros(k + 1, dtype=np.int64)
    for t in range(m):
        a, b = pi[t], pj[t]
        if b < n_old:
            continue
        if a < n_old:
            blocked[b - n_old] = True
        else:
            deg[a - n_old + 1] += 1
            deg[b - n_old + 1] += 1
    for c in range(k):
        deg[c + 1] += deg[c]
    adj = np.empty(deg[k], dtype=np.int64)
    fill = deg[:-1].copy()
    for t in range(m):
        a, b = pi[t], pj[t]
        if a >= n_old:
            ca, cb = a - n_old, b - n_old
            adj[fill[ca]] = cb
            fill[ca] += 1
            adj[fill[cb]] = ca
            fill[cb] += 1
    accepted = np.zeros(k, dtype=np.bool_)
    for q in range(k):
        c = order[q]
        if blocked[c]:
            continue
        accepted[c] = True
        for t in range(deg[c], deg[c + 1]):
            blocked[adj[t]] = True
    return accepted


def crowding(system: ParticleSystem, points: np.ndarray, sizes: np.ndarray,
             reach: float) -> np.ndarray:
    """(K,) number of existing particles within reach x r(s_c, s_e) of each candidate."""
    k = points.shape[0]
    if k == 0 or system.n == 0:
        return np.zeros(k, dtype=np.int64)
    pairs = neighbor_pairs(np.concatenate([system.positions, points]),
                           np.concatenate([system.sizes, sizes]), cutoff=reach)
    m = (pairs[:, 0] < system.n) & (pairs[:, 1] >= system.n)
    return np.bincount(pairs[m, 1] - system.n, minlength=k)


def free_slots(system: ParticleSystem, points: np.ndarray, sizes: np.ndarray,
               clearance: float, order: np.ndarray | None = None) -> np.ndarray:
    """Which candidate particles can be created without crowding anything.

    A candidate c is accepted when no existing particle e lies within
    clearance x r(s_c, s_e), and no candidate accepted before it (in ``order``) lies
    within clearance x r of it. One spatial-hash pass over particles and candidates.

    Args:
        system: the existing particles.
        points: (K, 3) candidate centers.
        sizes: (K,) candidate sizes.
        clearance: multiple of the natural spacing.
        order: (K,) priority (default 0..K-1).

    Returns:
        (K,) bool mask of accepted candidates.
    """
    k = points.shape[0]
    if k == 0:
        return np.zeros(0, dtype=bool)
    allpos = np.concatenate([system.positions, points])
    allsz = np.concatenate([system.sizes, sizes])
    pairs = neighbor_pairs(allpos, allsz, cutoff=clearance)
    order = np.arange(k, dtype=np.int64) if order is None else np.asarray(order, dtype=np.int64)
    return _greedy_accept(system.n, k, np.ascontiguousarray(pairs[:, 0]),
                          np.ascontiguousarray(pairs[:, 1]), order)


# ------------------------------------------------------------------- stretch
def stretch_candidates(system: ParticleSystem, lower: float = STRETCH_LOWER,
                       upper: float = STRETCH_UPPER, max_angle: float = STRETCH_MAX_ANGLE,
                       exclude: PairFilter | None = None,
                       max_tilt: float | None = STRETCH_MAX_TILT,
                       pairs: np.ndarray | None = None) -> np.ndarray:
    """Pairs of neighbors, one of them active at least, with a stretch-sized opening.

    A pair of a hot particle and a cool one counts: a clamped edge is driven
    kinematically, so it is cool, yet the gap opening behind it must be filled.

    ``pairs``, when given, must be ``neighbor_pairs(system.positions, system.sizes,
    cutoff=upper)`` itself (a caller that built them already: the morph's births); the
    candidates are taken from them in their order. None builds them here.

    Returns:
        (M, 2) int64 pairs (global indices) with lower r < d < upper r, the angle
        between their normals below ``max_angle``, the line between them within
        ``max_tilt`` degrees of both tangent planes (None: no such check), excluded
        pairs removed.
    """
    if not system.active.any():
        return np.zeros((0, 2), dtype=np.int64)
    if pairs is None:
        pairs = neighbor_pairs(system.positions, system.sizes, cutoff=upper)
    elif pairs.ndim != 2 or pairs.shape[1] != 2 or (pairs.size and int(pairs.max()) >= system.n):
        raise ValidationError(f"stretch: pairs must be (M, 2) pairs of the {system.n} particles")
    tilt = -1.0 if max_tilt is None else math.sin(math.radians(max_tilt))
    keep = _stretch_keep(system.positions, system.normals, system.sizes, system.active,
                         pairs, float(lower), math.cos(math.radians(max_angle)), tilt)
    pairs = pairs[keep]
    if exclude is not None and pairs.shape[0]:
        pairs = pairs[~np.asarray(exclude(pairs), dtype=bool)]
    return pairs


@njit(cache=True)
def _stretch_keep(pos, nrm, sz, active, pairs, lower, cos_max, tilt_sin):
    """(M,) bool: pair (a, b) has an active end, lies beyond lower x r(s_a, s_b), its
    normals within the angle of cosine cos_max, and (tilt_sin >= 0) the line between
    them within the tilt of sine tilt_sin of both tangent planes."""
    m = pairs.shape[0]
    keep = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        a, b = pairs[k, 0], pairs[k, 1]
        if not (active[a] or active[b]):
            continue
        dx = pos[b, 0] - pos[a, 0]
        dy = pos[b, 1] - pos[a, 1]
        dz = pos[b, 2] - pos[a, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not d > lower * (R11 * (sz[a] + sz[b]) / 2.0):
            continue
        if nrm[a, 0] * nrm[b, 0] + nrm[a, 1] * nrm[b, 1] + nrm[a, 2] * nrm[b, 2] <= cos_max:
            continue
        if tilt_sin >= 0.0:
            # the opening must lie in the surface: across two layers (the line between
            # the pair along the normals) there is nothing to fill
            lim = tilt_sin * d
            if abs(nrm[a, 0] * dx + nrm[a, 1] * dy + nrm[a, 2] * dz) >= lim:
                continue
            if abs(nrm[b, 0] * dx + nrm[b, 1] * dy + nrm[b, 2] * dz) >= lim:
                continue
        keep[k] = True
    return keep


def stretch_sites(system: ParticleSystem, lower: float = STRETCH_LOWER,
                  upper: float = STRETCH_UPPER, max_angle: float = STRETCH_MAX_ANGLE,
                  clearance: float = STRETCH_CLEARANCE, exclude: PairFilter | None = None,
                  max_tilt: float | None = STRETCH_MAX_TILT,
                  max_crowd: int | None = STRETCH_MAX_CROWD,
                  priority: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                  pairs: np.ndarray | None = None):
    """The openings one stretching pass (§5.6.2) fills, without adding anything.

    Args: as :func:`stretch`, and
        priority: callable(pairs (M, 2), gap (M,)) -> (M,) order in which candidates
            claim their slot (default: widest openings first); gap is the pair's
            distance over r(s_a, s_b).
        pairs: ``neighbor_pairs(system.positions, system.sizes, cutoff=upper)`` when the
            caller has them already (see :func:`stretch_candidates`).

    Returns:
        (pairs (K, 2), midpoints (K, 3), mean unit normals (K, 3), mean sizes (K,),
        gaps (K,)) of the accepted openings, in candidate order.
    """
    _check_stretch(lower, upper, max_angle, clearance)
    if max_tilt is not None and not (math.isfinite(max_tilt) and 0 < max_tilt <= 90):
        raise ValidationError(f"stretch: max_tilt is in degrees (0..90], got {max_tilt!r}")
    pairs = stretch_candidates(system, lower, upper, max_angle, exclude, max_tilt, pairs)
    a, b = pairs[:, 0], pairs[:, 1]
    pos, nrm = system.positions, system.normals
    mid = 0.5 * (pos[a] + pos[b])
    nmean = nrm[a] + nrm[b]
    if pairs.shape[0]:
        nmean /= np.linalg.norm(nmean, axis=1)[:, None]
    sz = 0.5 * (system.sizes[a] + system.sizes[b])
    gap = np.linalg.norm(pos[b] - pos[a], axis=1) / natural_spacing(system.sizes[a], system.sizes[b])
    order = np.argsort(-gap, kind="stable") if priority is None else priority(pairs, gap)
    ok = free_slots(system, mid, sz, clearance, order)
    if max_crowd is not None and ok.any():
        ok &= crowding(system, mid, sz, STRETCH_CROWD_REACH) <= max_crowd
    return pairs[ok], mid[ok], nmean[ok], sz[ok], gap[ok]


def stretch(system: ParticleSystem, lower: float = STRETCH_LOWER, upper: float = STRETCH_UPPER,
            max_angle: float = STRETCH_MAX_ANGLE, clearance: float = STRETCH_CLEARANCE,
            exclude: PairFilter | None = None, max_tilt: float | None = STRETCH_MAX_TILT,
            max_crowd: int | None = STRETCH_MAX_CROWD) -> np.ndarray:
    """One stretching pass (§5.6.2): fill openings between active neighbors, in place.

    Args:
        system: edited in place (new particles appended, active and oriented, velocity
            the mean of their two parents').
        lower, upper: the opening must lie in (lower, upper) x r(s_a, s_b).
        max_angle: the parents' normals must differ by less than this (degrees).
        clearance: no particle within clearance x r of the new one, old or new.
        exclude: optional filter of pairs that must not be bridged (a knife cut).
        max_tilt: the line between the pair must lie within this many degrees of both
            particles' tangent planes (beyond the thesis: without it, two layers of a
            folded or crumpled surface breed particles between them without end);
            None switches the check off (the thesis' rule exactly).
        max_crowd: at most this many particles may lie within 1.5 r of the new one
            (beyond the thesis: a gap in a surface sees 6 at most, a crumpled, folded
            region many more, and filling it would breed without end); None: no limit.

    Returns:
        (K,) indices of the created particles.
    """
    pairs, mid, nmean, sz, _ = stretch_sites(system, lower, upper, max_angle, clearance,
                                             exclude, max_tilt, max_crowd)
    if pairs.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    a, b = pairs[:, 0], pairs[:, 1]
    new_vel = 0.5 * (system.velocities[a] + system.velocities[b])
    oriented = system.oriented[a] & system.oriented[b]
    idx = system.add(mid, nmean, sz, active=True, oriented=oriented,
                     **system.blend_looks(a, b))  # colors: the parents' mean
    system.velocities[idx] = new_vel
    return idx


def _check_stretch(lower, upper, max_angle, clearance):
    for name, v in (("lower", lower), ("upper", upper), ("max_angle", max_angle),
                    ("clearance", clearance)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
            raise ValidationError(f"stretch: {name} must be a finite number > 0, got {v!r}")
    if not lower < upper:
        raise ValidationError(f"stretch: lower ({lower}) must be below upper ({upper})")
    if max_angle > 180:
        raise ValidationError(f"stretch: max_angle is in degrees (0..180], got {max_angle}")


# ---------------------------------------------------------------------- grow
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


# ---------------------------------------------------------------------- hook
def _find_cuts(sim):
    for h in sim.hooks:
        excluded = getattr(h, "excluded", None)
        if callable(excluded):
            return excluded
    return None


@dataclass(eq=False)
class Interpolation:
    """Simulation hook running the particle-creation heuristics during ANIMATE (§6.1.1).

    Append it to ``sim.hooks``; toggle ``stretch`` / ``grow`` at any time (the script's
    ``INTERPOLATION STRETCH|GROW MOPS_ON|MOPS_OFF``). A knife cut among the hooks
    (anything with an ``excluded(pairs)`` method) is respected: stretching never
    bridges it.

    Attributes:
        stretch: run the stretching pass.
        grow: run the growing pass around the selected particles.
        grow_size: uniform growth size, or None for the parents' sizes.
        grow_select_new: new grown particles join the selection, so the growth
            spreads from pass to pass (§5.6.1: they grow in turn while the area is
            sparse) until no slot is free; within ``grow_within``.
        grow_within: (center, radius) ball bounding the growth, or None: the
            ``growth_region`` of the selection the user made (taken when the hook first
            sees that selection and kept while only its own passes change it; an open
            sheet's rim is sparse forever, so spreading growth always has a bound).
        every: run at the steps whose ``sim.iteration`` is a multiple of this (1 = each
            step, as in the thesis).
        created: particles created so far by this hook.
    """

    stretch: bool = False
    grow: bool = False
    grow_size: float | None = None
    grow_select_new: bool = True
    grow_within: tuple | None = None
    every: int = 1
    lower: float = STRETCH_LOWER
    upper: float = STRETCH_UPPER
    max_angle: float = STRETCH_MAX_ANGLE
    max_tilt: float | None = STRETCH_MAX_TILT
    max_crowd: int | None = STRETCH_MAX_CROWD
    clearance: float = STRETCH_CLEARANCE
    grow_clearance: float = GROW_CLEARANCE
    grow_min_opening: float | None = GROW_MIN_OPENING
    grow_max_noise: float | None = GROW_MAX_NOISE
    grow_min_support: int = GROW_MIN_SUPPORT
    seed: int = 0
    created: int = 0
    _rng: np.random.Generator | None = field(default=None, repr=False)
    _region: tuple | None = field(default=None, repr=False)
    _grown_selection: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if not (isinstance(self.every, (int, np.integer)) and self.every >= 1):
            raise ValidationError(f"Interpolation.every must be an integer >= 1, got {self.every!r}")
        _check_stretch(self.lower, self.upper, self.max_angle, self.clearance)
        if self.grow_size is not None and not (np.isfinite(self.grow_size) and self.grow_size > 0):
            raise ValidationError(f"Interpolation.grow_size must be > 0, got {self.grow_size!r}")
        _check_grow_guards(self.max_angle, self.max_tilt, self.max_crowd, self.grow_min_opening,
                           self.grow_max_noise, self.grow_min_support)

    def __call__(self, sim) -> None:
        if sim.iteration % self.every or not (self.stretch or self.grow):
            return
        s = sim.system
        if self.stretch:
            self.created += stretch(s, self.lower, self.upper, self.max_angle, self.clearance,
                                    exclude=_find_cuts(sim), max_tilt=self.max_tilt,
                                    max_crowd=self.max_crowd).size
        if self.grow:
            if self._rng is None:
                self._rng = np.random.default_rng(self.seed)
            within = self.grow_within
            if self.grow_select_new and within is None:
                within = self._region_of(s)
            self.created += grow(s, None, self.grow_size, self.grow_clearance,
                                 self.grow_select_new, within, self._rng, True,
                                 self.max_angle, self.max_tilt, self.max_crowd,
                                 self.grow_min_opening, self.grow_max_noise,
                                 self.grow_min_support).size
            if self.grow_select_new:
                self._grown_selection = s.selected.copy()

    def _region_of(self, system: ParticleSystem):
        """The growth region: kept while the selection is the one this hook's passes left."""
        last = self._grown_selection
        if (self._region is None or last is None or system.n < last.size
                or not np.array_equal(system.selected[:last.size], last)
                or system.selected[last.size:].any()):
            self._region = growth_region(system, self.grow_size)
        return self._region

    def on_remove(self, keep: np.ndarray) -> None:
        """Follow a deletion (``surfels.edit``): the selection this hook left, renumbered."""
        keep = np.asarray(keep, dtype=bool)
        if self._grown_selection is not None and keep.shape[0] == self._grown_selection.size:
            self._grown_selection = self._grown_selection[keep]


def interpolation_hook(stretch: bool = False, grow: bool = False, **options) -> Interpolation:
    """A new ``Interpolation`` hook (see its attributes for the options)."""
    return Interpolation(stretch=stretch, grow=grow, **options)


def interpolation_of(sim, create: bool = True) -> Interpolation | None:
    """The ``Interpolation`` hook of ``sim`` (appended, both heuristics off, when absent)."""
    for h in sim.hooks:
        if isinstance(h, Interpolation):
            return h
    if not create:
        return None
    h = Interpolation()
    # particle-creating hooks run before the ones that add forces (see surfels.tools)
    at = next((k for k, g in enumerate(sim.hooks) if getattr(g, "adds_force", False)),
              len(sim.hooks))
    sim.hooks.insert(at, h)
    return h


def sync_interpolation(sim, grow: bool, stretch: bool, **options) -> Interpolation:
    """Make ``sim``'s Interpolation hook match the INTERPOLATION toggles (for Session).

    Args:
        sim: the Simulation.
        grow, stretch: the toggles.
        **options: other ``Interpolation`` attributes to set (grow_size, grow_within, ...).
    """
    h = interpolation_of(sim)
    h.grow, h.stretch = bool(grow), bool(stretch)
    for k, v in options.items():
        if not hasattr(h, k) or k.startswith("_"):
            raise ValidationError(f"unknown Interpolation option {k!r}")
        setattr(h, k, v)
    return h
