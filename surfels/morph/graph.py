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

from ..errors import ValidationError
from ..physics.neighbors import NeighborList, max_displacement2, neighbor_pairs
from ..system import R11


@njit(cache=True)
def _close(pos, i, j, lim):
    """Whether particles i and j are closer than lim (the link test of every pass here)."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    dz = pos[j, 2] - pos[i, 2]
    return dx * dx + dy * dy + dz * dz < lim * lim


@njit(cache=True)
def _filter_list(perm, offsets, nbr, pos, sz, link):
    """(M, 2) int64 pairs (i < j, original indices) of the sorted half list whose
    distance now is under link x r(1,1) (s_i + s_j) / 2."""
    n = perm.shape[0]
    half = 0.5 * link * R11
    keep = np.zeros(nbr.shape[0], dtype=np.bool_)
    m = np.int64(0)  # not the literal 0: numba would compile _kept_pairs for both types
    for a in range(n):
        i = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            j = perm[nbr[s]]
            if _close(pos, i, j, half * (sz[i] + sz[j])):
                keep[s] = True
                m += 1
    return _kept_pairs(perm, offsets, nbr, np.arange(n), keep, m)


@njit(cache=True)
def _kept_pairs(perm, offsets, nbr, current, keep, m):
    """(m, 2) int64 pairs (i < j, indices ``current`` gives list indices) of the rows of
    a sorted half list marked in ``keep`` (m of them), in list order."""
    out = np.empty((m, 2), dtype=np.int64)
    k = 0
    for a in range(perm.shape[0]):
        i = current[perm[a]]
        for s in range(offsets[a], offsets[a + 1]):
            if keep[s]:
                j = current[perm[nbr[s]]]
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
    if _list_holds(nl, positions, sizes, link_r, unit):
        return _filter_list(nl.perm, nl.offsets, nl.neighbors, positions / unit, nl._sizes,
                            float(link_r))
    return neighbor_pairs(positions, sizes, cutoff=link_r)


def _list_holds(nl: NeighborList | None, positions: np.ndarray, sizes: np.ndarray,
                link_r: float, unit: float, orig: np.ndarray | None = None) -> bool:
    """Whether the list ``nl`` holds every pair of these particles within link_r.

    ``orig`` (N,) maps each particle now to its index in the list (None: the same
    particles, in order). The sizes must be the list's; a pair now within link_r r was,
    at the build, within link_r r + 2 moved, so the list holds it when that is under
    cutoff r + skin for the closest pair allowed (with a 0.1 % margin: the test need
    not be tight, only safe).
    """
    n = positions.shape[0]
    if nl is None or n == 0 or link_r > nl.cutoff:
        return False
    if orig is None:
        if nl.perm.shape[0] != n:
            return False
        ref_sizes, ref = nl._sizes, nl.reference
    else:
        if orig.shape[0] != n:
            return False
        ref_sizes, ref = nl._sizes[orig], nl.reference[orig]
    if not np.array_equal(ref_sizes, sizes / unit):
        return False
    moved = float(np.sqrt(max_displacement2(np.ascontiguousarray(positions / unit), np.ascontiguousarray(ref))))
    r_min = R11 * float(nl._sizes.min())
    return 2.0 * moved * 1.001 < (nl.cutoff - link_r) * r_min + nl.skin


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
        _union(parent, pairs[k, 0], pairs[k, 1])
    return _number(parent)


@njit(cache=True)
def _exact_pairs(perm, offsets, nbr, current, pos, reach):
    """(M, 2) int64 pairs (i < j, current indices) of a sorted half list whose two ends
    both still exist (current >= 0) and lie within reach_i + reach_j now, by the very
    test (and float operations) ``neighbor_pairs`` applies, so the set is the same."""
    n = perm.shape[0]
    keep = np.zeros(nbr.shape[0], dtype=np.bool_)
    m = np.int64(0)
    for a in range(n):
        i = current[perm[a]]
        if i < 0:
            continue
        for s in range(offsets[a], offsets[a + 1]):
            j = current[perm[nbr[s]]]
            if j < 0:
                continue
            if _close(pos, i, j, reach[i] + reach[j]):
                keep[s] = True
                m += 1
    return _kept_pairs(perm, offsets, nbr, current, keep, m)


def _reach(sizes: np.ndarray, link_r: float) -> np.ndarray:
    """Half reach of every particle as ``sorted_half_list`` computes it (no skin)."""
    sz = np.ascontiguousarray(np.asarray(sizes, dtype=np.float64))
    return 0.5 * (link_r * R11 * sz + 0.0)


class EventPairs:
    """The simulation's Verlet list, seen through the removals of one event pass.

    An event pass removes particles and adds some; positions do not move. While no
    particle was added, every pair of the surviving particles within a link distance
    is still in the list (when the particles have not moved too far since its build),
    so the death, balance and stray checks read their pairs off it instead of a fresh
    cell sort each (README "Morph speed").

    Args:
        nl: the simulation's neighbour list (simulation units), or None.
        positions: (N, 3) the particles now (length units).
        sizes: (N,) their sizes.
    """

    def __init__(self, nl: NeighborList | None, positions: np.ndarray, sizes: np.ndarray):
        n = positions.shape[0]
        self.nl = nl
        self.unit = float(sizes.min()) if n else 1.0
        self.orig = np.arange(n, dtype=np.int64)   # (N,) list index of each particle now
        self.identity = True
        self.valid = bool(nl is not None and n and nl.perm.shape[0] == n
                          and np.array_equal(nl._sizes, sizes / self.unit))

    def removed(self, keep: np.ndarray) -> None:
        """Particles ``~keep`` (N,) bool were removed (the survivors keep their order)."""
        if keep.all():
            return
        self.orig = self.orig[keep]
        self.identity = False

    def added(self) -> None:
        """Particles were added: the list no longer holds all their pairs."""
        self.valid = False

    def holds(self, positions: np.ndarray, sizes: np.ndarray, link_r: float) -> bool:
        """Whether the list, through the removals, holds every pair of these particles
        within link_r (no addition, the list's sizes, not moved too far)."""
        return self.valid and _list_holds(self.nl, positions, sizes, link_r, self.unit, self.orig)

    def pairs(self, positions: np.ndarray, sizes: np.ndarray, link_r: float) -> np.ndarray:
        """``neighbor_pairs(positions, sizes, cutoff=link_r)`` as a set (order may differ)."""
        if self.holds(positions, sizes, link_r):
            nl = self.nl
            current = -np.ones(nl.perm.shape[0], dtype=np.int64)
            current[self.orig] = np.arange(self.orig.shape[0])
            return _exact_pairs(nl.perm, nl.offsets, nl.neighbors, current,
                                np.ascontiguousarray(positions, dtype=np.float64),
                                _reach(sizes, link_r))
        return neighbor_pairs(positions, sizes, cutoff=link_r)

    def stray_graph(self, positions: np.ndarray, sizes: np.ndarray, link_r: float):
        """``stray_graph``'s counts and labels of the pairs ``stray_pairs`` gives."""
        if self.identity:
            return stray_graph(positions, sizes, link_r, self.nl, float(sizes.min()))
        return count_and_label(positions.shape[0], self.pairs(positions, sizes, link_r))

    def stray_pairs(self, positions: np.ndarray, sizes: np.ndarray, link_r: float) -> np.ndarray:
        """The pairs the stray check takes: ``pairs_within`` while no particle was
        removed (its own test), else the exact set of ``pairs``."""
        if self.identity:
            return pairs_within(positions, sizes, link_r, self.nl, float(sizes.min()))
        return self.pairs(positions, sizes, link_r)


def filter_pairs(positions: np.ndarray, sizes: np.ndarray, pairs: np.ndarray,
                 link_r: float) -> np.ndarray:
    """The rows of ``pairs`` (M, 2) within link_r x r(s_a, s_b), by ``neighbor_pairs``' test.

    ``pairs`` must hold every pair within link_r (a wider list of the same particles):
    the result is then the set ``neighbor_pairs(positions, sizes, link_r)`` returns,
    in the order of ``pairs``.
    """
    if pairs.shape[0] == 0:
        return pairs
    return pairs[_within(np.ascontiguousarray(positions, dtype=np.float64),
                         _reach(sizes, link_r), np.ascontiguousarray(pairs))]


@njit(cache=True)
def _within(pos, reach, pairs):
    m = pairs.shape[0]
    keep = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        i, j = pairs[k, 0], pairs[k, 1]
        keep[k] = _close(pos, i, j, reach[i] + reach[j])
    return keep


@njit(cache=True)
def _union(parent, a, b):
    a = _find(parent, a)
    b = _find(parent, b)
    if a != b:
        if a < b:
            parent[b] = a
        else:
            parent[a] = b


@njit(cache=True)
def _number(parent):
    """Labels numbered by each piece's smallest node, as ``labels`` numbers them."""
    n = parent.shape[0]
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


@njit(cache=True)
def _count_label_list(perm, offsets, nbr, pos, sz, link):
    """``_filter_list``'s pairs (the same test), never listed: each particle's count of
    them (N,) and the pieces they link (N,) labels, in one pass over the list."""
    n = perm.shape[0]
    half = 0.5 * link * R11
    cnt = np.zeros(n, dtype=np.int64)
    parent = np.arange(n)
    for a in range(n):
        i = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            j = perm[nbr[s]]
            if _close(pos, i, j, half * (sz[i] + sz[j])):
                cnt[i] += 1
                cnt[j] += 1
                _union(parent, i, j)
    return cnt, _number(parent)


def count_and_label(n: int, pairs: np.ndarray):
    """(counts (N,) int64, labels (N,) int64) of n nodes linked by pairs (M, 2)."""
    return np.bincount(pairs.ravel(), minlength=n), labels(n, np.ascontiguousarray(pairs))


def stray_graph(positions: np.ndarray, sizes: np.ndarray, link_r: float,
                nl: NeighborList | None = None, unit: float = 1.0):
    """Neighbour counts and pieces of the pairs ``pairs_within`` gives, in one pass.

    Args: as :func:`pairs_within`.

    Returns:
        (counts (N,) int64, labels (N,) int64): each particle's number of pairs within
        link_r x r(s_a, s_b), and ``labels`` of those pairs.
    """
    if _list_holds(nl, positions, sizes, link_r, unit):
        return _count_label_list(nl.perm, nl.offsets, nl.neighbors, positions / unit,
                                 nl._sizes, float(link_r))
    return count_and_label(positions.shape[0], neighbor_pairs(positions, sizes, cutoff=link_r))


@njit(cache=True)
def _set_sums(labels, values, n_sets):
    """(counts (P,), sums (P, D)) of rows of values (N, D) by label (-1 skipped), each
    set's rows added in index order (as np.bincount adds its weights)."""
    d = values.shape[1]
    cnt = np.zeros(n_sets)
    s = np.zeros((n_sets, d))
    for i in range(labels.shape[0]):
        k = labels[i]
        if k < 0:
            continue
        cnt[k] += 1.0
        for a in range(d):
            s[k, a] += values[i, a]
    return cnt, s


def set_means(labels: np.ndarray, values: np.ndarray, n_sets: int):
    """Per-set counts (P,) and means (P, D) of rows of ``values`` grouped by ``labels`` (-1 skipped)."""
    vals = np.asarray(values, dtype=np.float64)
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    if lab.shape[0] != vals.shape[0] or (lab.size and int(lab.max()) >= n_sets):
        raise ValidationError(f"set_means: {lab.shape[0]} labels below {n_sets} sets expected "
                              f"for {vals.shape[0]} rows")
    flat = vals.ndim == 1
    cnt, s = _set_sums(lab,
                       np.ascontiguousarray(vals[:, None] if flat else vals), int(n_sets))
    if flat:
        return cnt, s[:, 0] / np.maximum(cnt, 1)
    return cnt, s / np.maximum(cnt, 1)[:, None]
