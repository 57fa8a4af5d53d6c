"""Stretching (thesis §5.6.2): a new particle at the midpoint of two active neighbours
whose gap lies in (lower, upper) x r(s_a, s_b) and whose normals agree."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit

from ..errors import ValidationError
from ..physics.neighbors import neighbor_pairs
from ..system import R11, ParticleSystem, natural_spacing
from .defaults import (STRETCH_CLEARANCE, STRETCH_CROWD_REACH, STRETCH_LOWER, STRETCH_MAX_ANGLE,
                       STRETCH_MAX_CROWD, STRETCH_MAX_TILT, STRETCH_UPPER, PairFilter)
from .slots import crowding, free_slots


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
    keep = stretch_keep(system.positions, system.normals, system.sizes, system.active,
                         pairs, float(lower), math.cos(math.radians(max_angle)), tilt)
    pairs = pairs[keep]
    if exclude is not None and pairs.shape[0]:
        pairs = pairs[~np.asarray(exclude(pairs), dtype=bool)]
    return pairs


@njit(cache=True)
def stretch_keep(pos, nrm, sz, active, pairs, lower, cos_max, tilt_sin):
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
    mid, nmean, sz, gap = openings(system, pairs)
    order = np.argsort(-gap, kind="stable") if priority is None else priority(pairs, gap)
    ok = free_slots(system, mid, sz, clearance, order)
    if max_crowd is not None and ok.any():
        ok &= crowding(system, mid, sz, STRETCH_CROWD_REACH) <= max_crowd
    return pairs[ok], mid[ok], nmean[ok], sz[ok], gap[ok]


def openings(system: ParticleSystem, pairs: np.ndarray):
    """The openings of candidate pairs (K, 2): midpoints (K, 3), mean unit normals (K, 3),
    mean sizes (K,) and gaps (K,) in natural spacings (a new particle goes at the
    midpoint, §5.6.2)."""
    a, b = pairs[:, 0], pairs[:, 1]
    pos, nrm = system.positions, system.normals
    mid = 0.5 * (pos[a] + pos[b])
    nmean = nrm[a] + nrm[b]
    if pairs.shape[0]:
        nmean /= np.linalg.norm(nmean, axis=1)[:, None]
    sz = 0.5 * (system.sizes[a] + system.sizes[b])
    gap = np.linalg.norm(pos[b] - pos[a], axis=1) / natural_spacing(system.sizes[a], system.sizes[b])
    return mid, nmean, sz, gap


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
