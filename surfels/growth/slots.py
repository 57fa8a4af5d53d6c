"""Where a new particle may go: ``free_slots`` accepts candidates that crowd no existing
particle nor one accepted before them (a compiled greedy pass over spatial-hash pairs);
``crowding`` counts the particles around each candidate."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..physics.neighbors import neighbor_pairs
from ..system import ParticleSystem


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
