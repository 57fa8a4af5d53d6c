"""How fast a morph may start: the share of a sheet's neighbour pairs its first step
pulls apart (README "Morph", the shrinking morph; ``MorphParams.shrinking_ratio``)."""

from __future__ import annotations

import numpy as np

from ..physics.neighbors import neighbor_pairs
from ..system import R11, ParticleSystem

TEARING_STEP_R = 0.1
"""Neighbours whose morph steps differ by more than this x r(1,1) s in one iteration are
pulled apart faster than the physics holds a sheet together."""


def first_step_tearing(system: ParticleSystem, pair_of: np.ndarray, dst_center: np.ndarray,
                       params) -> float:
    """Share of the paired neighbour pairs (within ``params.stray_r`` x r(s_a, s_b)) whose
    own first steps toward their sets' destination centers (``params.epsilon`` of the way,
    capped at ``params.max_step_r`` x r(1,1) s like the morph force) differ by more than
    TEARING_STEP_R x r(1,1) times the smaller size.

    This is the displacement field the correspondence asks of each particle, not EQ 3's
    step, which moves a set's members together by its centers' difference (so neighbours
    in different sets always step apart somewhat: 7-11 % of the pairs of a sphere shrinking
    into a sphere). A correspondence whose neighbouring places lie in different directions
    pulls its sheet apart: scanned bunny -> sphere 2.8 % of the pairs, MNI brain -> sphere
    0.7 %, a sphere of radius 21 into one of 10 0.6 %, 30 into 10 0.01 %.

    Args:
        system: the source as the morph starts (aligned by the macro), N particles.
        pair_of: (N,) set of each particle (-1: none).
        dst_center: (P, 3) the destination sets' centers.
        params: the ``MorphParams``.

    Returns:
        the share in [0, 1] (0 without paired neighbour pairs).
    """
    k = pair_of >= 0
    if not k.any() or params.stray_r <= 0:
        return 0.0
    pos, sizes = system.positions, system.sizes
    step = np.zeros_like(pos)
    step[k] = params.epsilon * (dst_center[pair_of[k]] - pos[k])
    length = np.linalg.norm(step, axis=1)
    cap = params.max_step_r * R11 * sizes
    step *= np.minimum(1.0, cap / np.maximum(length, 1e-300))[:, None]
    pairs = neighbor_pairs(pos, sizes, cutoff=params.stray_r)
    a, b = pairs[:, 0], pairs[:, 1]
    both = k[a] & k[b]
    if not both.any():
        return 0.0
    a, b = a[both], b[both]
    apart = np.linalg.norm(step[a] - step[b], axis=1)
    return float(np.mean(apart > TEARING_STEP_R * R11 * np.minimum(sizes[a], sizes[b])))
