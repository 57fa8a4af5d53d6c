"""The morph's particle graph: pairs within a link distance and the pieces they make.

One neighbour structure per iteration (README "Morph speed"): the pairs the morph's stray
and piece checks need, within ``link_r`` x r(s_a, s_b) with link_r well under the
physics cutoff, are read off the simulation's own Verlet list (which holds every pair
within cutoff x r + skin of its reference positions) instead of a fresh cell sort, and
the pieces are labelled by a compiled union-find over them, not a scipy graph.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..physics.neighbors import NeighborList, _max_disp2, neighbor_pairs
from ..system import R11


@njit(cache=True)
def _filter_list(perm, offsets, nbr, pos, sz, link):
    """(M, 2) int64 pairs (i < j, original indices) of the sorted half list whose
    distance now is under link x r(1,1) (s_i + s_j) / 2."""
    n = perm.shape[0]
    half = 0.5 * link * R11
    keep = np.zeros(nbr.shape[0], dtype=np.bool_)
    m = 0
    for a in range(n):
        i = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            j = perm[nbr[s]]
            lim = half * (sz[i] + sz[j])
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            if dx * dx + dy * dy + dz * dz < lim * lim:
                keep[s] = True
                m += 1
    out = np.empty((m, 2), dtype=np.int64)
    k = 0
    for a in range(n):
        i = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            if keep[s]:
                j = perm[nbr[s]]
                out[k, 0] = min(i, j)
                out[k, 1] = max(i, j)
                k += 1
    return out


def pairs_within(positions: np.ndarray, sizes: np.ndarray, link_r: float,
                 nl: NeighborList | None = None, unit: float = 1.0) -> np.ndarray:
    """Unique pairs within link_r x r(s_a, s_b), from a Verlet list where it is exact.

    Args:
        positions: (N, 3) centers (length units).
        sizes: (N,) sizes.
        link_r: multiple of r(s_a, s_b).
        nl: the simulation's neighbour list, built in simulation units (lengths over
            ``unit``) from the same particles; None, or a list that cannot be exact
            here, builds the pairs afresh.
        unit: the simulation's length unit (its smallest size when the list was built).

    Returns:
        (M, 2) int64 pairs (i, j), i < j; the same set as ``neighbor_pairs`` (their
        order may differ).
    """
    n = positions.shape[0]
    if nl is not None and nl.perm.shape[0] == n and n and np.array_equal(nl._sizes, sizes / unit):
        pos = positions / unit
        # a pair now within link_r r was, at the build, within link_r r + 2 moved: the
        # list holds it when that is under cutoff r + skin for the closest pair allowed
        moved = np.sqrt(_max_disp2(pos, nl.reference))
        r_min = R11 * float(nl._sizes.min())
        if link_r <= nl.cutoff and 2.0 * moved < (nl.cutoff - link_r) * r_min + nl.skin:
            return _filter_list(nl.perm, nl.offsets, nl.neighbors, pos, nl._sizes, float(link_r))
    return neighbor_pairs(positions, sizes, cutoff=link_r)


@njit(cache=True)
def _find(parent, i):
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:   # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@njit(cache=True)
def labels(n, pairs):
    """(N,) int64 connected-component labels of n nodes linked by pairs (M, 2).

    Labels are numbered by each piece's smallest node (node 0's piece is 0), as
    scipy's ``connected_components`` numbers them.
    """
    parent = np.arange(n)
    for k in range(pairs.shape[0]):
        a = _find(parent, pairs[k, 0])
        b = _find(parent, pairs[k, 1])
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    out = np.empty(n, dtype=np.int64)
    of_root = np.full(n, -1, dtype=np.int64)
    nxt = 0
    for i in range(n):
        r = _find(parent, i)
        if of_root[r] < 0:
            of_root[r] = nxt
            nxt += 1
        out[i] = of_root[r]
    return out
