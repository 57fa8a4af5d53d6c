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
from ..physics.neighbors import (MIN_PAIR_LIMIT, PAIRS_PER_PARTICLE, NeighborList, dense_grid,
                                 max_displacement2, neighbor_pairs)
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


@njit(cache=True)
def _order_as_grid(pairs, slot, n):
    """(M, 2) int64: the pairs (i < j) in ``neighbor_pairs``' order for a grid whose slot
    of particle i is slot[i]: by i, then by (smaller slot, larger slot) of the two (the
    list's rows are the smaller slots, each row's neighbours in increasing slot order,
    and ``_to_original`` groups them by i, stably)."""
    m = pairs.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        start[pairs[k, 0] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    key = np.empty(m, dtype=np.int64)
    other = np.empty(m, dtype=np.int64)
    for k in range(m):
        i, j = pairs[k, 0], pairs[k, 1]
        a, b = slot[i], slot[j]
        q = fill[i]
        fill[i] += 1
        key[q] = min(a, b) * n + max(a, b)
        other[q] = j
    out = np.empty((m, 2), dtype=np.int64)
    for i in range(n):
        a, b = start[i], start[i + 1]
        if b - a > 32:
            order = np.argsort(key[a:b])
            for q in range(b - a):
                out[a + q, 1] = other[a + order[q]]
        else:   # (an insertion sort: the groups are short)
            for q in range(a + 1, b):
                kq, oq = key[q], other[q]
                r = q - 1
                while r >= a and key[r] > kq:
                    key[r + 1] = key[r]
                    other[r + 1] = other[r]
                    r -= 1
                key[r + 1] = kq
                other[r + 1] = oq
            for q in range(a, b):
                out[q, 1] = other[q]
        for q in range(a, b):
            out[q, 0] = i
    return out


@njit(cache=True)
def _pairs_of_new(pos, reach, h, perm, start, scell, nx, ny, nz, slot, first_new):
    """(M, 2) int64 pairs (j, k), j < k, k >= first_new, within reach_j + reach_k, by the
    dense grid's own test (``dense_grid._dense_visit``: the same float operations), found
    on that grid (each particle k scans the cells within its stencil)."""
    n = pos.shape[0]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, reach[i])
    out = np.empty((max(64, 64 * (n - first_new)), 2), dtype=np.int64)
    m = 0
    for k in range(first_new, n):
        t = slot[k]
        s = np.int64(np.ceil((reach[k] + rmax) / h))
        cx, cy, cz = scell[t, 0], scell[t, 1], scell[t, 2]
        xlo, xhi = max(cx - s, 0), min(cx + s, nx - 1)
        for z in range(max(cz - s, 0), min(cz + s, nz - 1) + 1):
            for y in range(max(cy - s, 0), min(cy + s, ny - 1) + 1):
                row = nx * (y + ny * z)
                for u in range(start[row + xlo], start[row + xhi + 1]):
                    j = perm[u]
                    if j >= k:
                        continue   # (a pair of two new ones is found from the later one)
                    if _close(pos, k, j, reach[k] + reach[j]):
                        if m == out.shape[0]:
                            grown = np.empty((2 * m, 2), dtype=np.int64)
                            grown[:m] = out
                            out = grown
                        out[m, 0] = j
                        out[m, 1] = k
                        m += 1
    return out[:m]


@njit(cache=True)
def _merge_in_order(known, new, slot, n):
    """(ok, (M + K, 2) int64): ``known`` (M, 2), already in ``_order_as_grid``'s order
    for these slots, with the pairs ``new`` (K, 2) merged into that order; ok False
    (nothing merged) when ``known`` is not in that order (the grid moved)."""
    m, k = known.shape[0], new.shape[0]
    nkey = np.empty(k, dtype=np.int64)
    for q in range(k):
        a, b = slot[new[q, 0]], slot[new[q, 1]]
        nkey[q] = min(a, b) * n + max(a, b)
    order = np.argsort(new[:, 0] * (n * n) + nkey)   # (i, key) with i < n, key < n^2
    out = np.empty((m + k, 2), dtype=np.int64)
    w = 0
    p = 0
    last_i, last_key = -1, -1
    for q in range(m):
        i = known[q, 0]
        a, b = slot[i], slot[known[q, 1]]
        key = min(a, b) * n + max(a, b)
        if i < last_i or (i == last_i and key <= last_key):
            return False, out[:0]
        last_i, last_key = i, key
        while p < k:
            r = order[p]
            if new[r, 0] < i or (new[r, 0] == i and nkey[r] < key):
                out[w, 0] = new[r, 0]
                out[w, 1] = new[r, 1]
                w += 1
                p += 1
            else:
                break
        out[w, 0] = i
        out[w, 1] = known[q, 1]
        w += 1
    while p < k:
        r = order[p]
        out[w, 0] = new[r, 0]
        out[w, 1] = new[r, 1]
        w += 1
        p += 1
    return True, out


@njit(cache=True)
def _inside(pos, sz, first_new):
    """Whether the particles from first_new on lie in the box of those before it and
    are no smaller than the smallest of them (the grid of all is the grid of those)."""
    lo = pos[0].copy()
    hi = pos[0].copy()
    smin = sz[0]
    for i in range(first_new):
        smin = min(smin, sz[i])
        for a in range(3):
            lo[a] = min(lo[a], pos[i, a])
            hi[a] = max(hi[a], pos[i, a])
    for i in range(first_new, pos.shape[0]):
        if sz[i] < smin:
            return False
        for a in range(3):
            if not lo[a] <= pos[i, a] <= hi[a]:
                return False
    return True


def _same_grid(positions: np.ndarray, sizes: np.ndarray, first_new: int) -> bool:
    return bool(_inside(np.ascontiguousarray(positions, dtype=np.float64),
                        np.ascontiguousarray(sizes, dtype=np.float64), first_new))


def ordered_pairs(positions: np.ndarray, sizes: np.ndarray, cutoff: float, known: np.ndarray,
                  first_new: int | None = None) -> np.ndarray:
    """``neighbor_pairs(positions, sizes, cutoff=cutoff)`` itself, rows in its order, from
    pairs found some other way.

    Args:
        positions: (N, 3) centers; sizes: (N,) sizes; cutoff: multiple of r(s_a, s_b).
        known: (M, 2) int64 pairs (i < j): every pair within cutoff of the particles
            below ``first_new`` (the set ``neighbor_pairs`` of them gives, any order;
            in its order for them, as births' wide pairs are, the new pairs are merged
            in without a sort while their grid is the same).
        first_new: the particles from this index on were added since ``known`` (their
            pairs are searched here, on the dense grid); None: none.

    Returns:
        (M', 2) int64 pairs, the rows and order ``neighbor_pairs`` returns (its dense
        grid's order; where it takes another grid, it is called).
    """
    if first_new is not None and 0 < first_new < positions.shape[0] and not _same_grid(
            positions, sizes, int(first_new)):
        # newcomers beyond the box (or smaller): a new grid whose order needs a full sort,
        # no cheaper than the build itself (a growing morph's spreading sheet)
        return neighbor_pairs(positions, sizes, cutoff=cutoff)
    grid = dense_grid(positions, sizes, cutoff)
    if grid is None:
        return neighbor_pairs(positions, sizes, cutoff=cutoff)
    pos, reach, h, perm, start, scell, dims = grid
    n = pos.shape[0]
    slot = np.empty(n, dtype=np.int64)
    slot[perm] = np.arange(n)
    known = np.ascontiguousarray(known, dtype=np.int64)
    if first_new is not None and first_new < n:
        new = _pairs_of_new(pos, reach, h, perm, start, scell, int(dims[0]), int(dims[1]),
                            int(dims[2]), slot, int(first_new))
        if known.shape[0] + new.shape[0] > max(PAIRS_PER_PARTICLE * n, MIN_PAIR_LIMIT):
            return neighbor_pairs(positions, sizes, cutoff=cutoff)   # (which refuses them)
        ok, out = _merge_in_order(known, new, slot, n)
        if ok:
            return out
        known = np.concatenate([known, new])
    if known.shape[0] > max(PAIRS_PER_PARTICLE * n, MIN_PAIR_LIMIT):
        return neighbor_pairs(positions, sizes, cutoff=cutoff)   # (which refuses them)
    return _order_as_grid(known, slot, n)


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
        self.removals = 0   # removals seen so far
        self.valid = bool(nl is not None and n and nl.perm.shape[0] == n
                          and np.array_equal(nl._sizes, sizes / self.unit))

    def removed(self, keep: np.ndarray) -> None:
        """Particles ``~keep`` (N,) bool were removed (the survivors keep their order)."""
        if keep.all():
            return
        self.orig = self.orig[keep]
        self.identity = False
        self.removals += 1

    def added(self) -> None:
        """Particles were added: the list no longer holds all their pairs."""
        self.valid = False

    def holds(self, positions: np.ndarray, sizes: np.ndarray, link_r: float) -> bool:
        """Whether the list, through the removals, holds every pair of these particles
        within link_r (no addition, the list's sizes, not moved too far)."""
        return self.valid and _list_holds(self.nl, positions, sizes, link_r, self.unit, self.orig)

    def _current(self) -> np.ndarray:
        """(slots,) each list slot's particle index now, -1 where it was removed."""
        current = -np.ones(self.nl.perm.shape[0], dtype=np.int64)
        current[self.orig] = np.arange(self.orig.shape[0])
        return current

    def pairs(self, positions: np.ndarray, sizes: np.ndarray, link_r: float) -> np.ndarray:
        """``neighbor_pairs(positions, sizes, cutoff=link_r)`` as a set (order may differ)."""
        if self.holds(positions, sizes, link_r):
            nl, current = self.nl, self._current()
            return _exact_pairs(nl.perm, nl.offsets, nl.neighbors, current,
                                np.ascontiguousarray(positions, dtype=np.float64),
                                _reach(sizes, link_r))
        return neighbor_pairs(positions, sizes, cutoff=link_r)

    def stray_graph(self, positions: np.ndarray, sizes: np.ndarray, link_r: float):
        """``stray_graph``'s counts and labels of the pairs ``stray_pairs`` gives."""
        if self.identity:
            return stray_graph(positions, sizes, link_r, self.nl, float(sizes.min()))
        if self.holds(positions, sizes, link_r):
            nl, current = self.nl, self._current()
            return _count_label_view(nl.perm, nl.offsets, nl.neighbors, current,
                                     np.ascontiguousarray(positions, dtype=np.float64),
                                     _reach(sizes, link_r), positions.shape[0])
        return count_and_label(positions.shape[0], neighbor_pairs(positions, sizes, cutoff=link_r))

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
    keep = _within(np.ascontiguousarray(positions, dtype=np.float64), _reach(sizes, link_r),
                   np.ascontiguousarray(pairs))
    return np.compress(keep, pairs, axis=0)   # (pairs[keep], several times faster)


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
    them (N,) and the pieces they link (N,) labels, in one pass over the list.

    The particles are read in slot order (the list's own), a row's tests run as a
    vectorized loop and its hits are compacted, and its root is kept while it is
    linked; the pieces are the same, so ``_label_slots`` numbers them as ``labels``
    does."""
    n = perm.shape[0]
    half = 0.5 * link * R11
    px = np.empty(n)
    py = np.empty(n)
    pz = np.empty(n)
    ss = np.empty(n)
    for a in range(n):
        i = perm[a]
        px[a], py[a], pz[a], ss[a] = pos[i, 0], pos[i, 1], pos[i, 2], sz[i]
    cnt = np.zeros(n, dtype=np.int64)   # by slot
    parent = np.arange(n)               # by slot
    flag = np.empty(nbr.shape[0], dtype=np.int32)
    hit = np.empty(nbr.shape[0], dtype=np.int64)
    for a in range(n):
        xa, ya, za, sa = px[a], py[a], pz[a], ss[a]
        # the row's tests as 0/1 in a loop LLVM vectorizes (unsigned indices: no
        # wraparound tests), then its hits compacted
        t0, t1 = np.uint64(offsets[a]), np.uint64(offsets[a + 1])
        for t in range(t0, t1):
            b = np.uint64(nbr[t])
            dx = px[b] - xa
            dy = py[b] - ya
            dz = pz[b] - za
            lim = half * (sa + ss[b])
            flag[t] = np.int32(dx * dx + dy * dy + dz * dz < lim * lim)
        w = 0
        for t in range(t0, t1):
            hit[t0 + np.uint64(w)] = nbr[t]
            w += flag[t]
        if w:
            cnt[a] += w
            _link_row(parent, a, hit, np.int64(t0), np.int64(t0) + w, cnt)
    out = np.empty(n, dtype=np.int64)
    for a in range(n):
        out[perm[a]] = cnt[a]
    return out, _label_slots(parent, perm)


@njit(cache=True)
def _link_row(parent, a, hit, t0, t1, cnt):
    """Union slot a with the slots hit[t0:t1] (counting each), a's root kept."""
    ra = _find(parent, a)
    for q in range(t0, t1):
        b = hit[q]
        cnt[b] += 1
        rb = _find(parent, b)
        if rb != ra:
            if ra < rb:
                parent[rb] = ra
            else:
                parent[ra] = rb
                ra = rb


@njit(cache=True)
def _label_slots(parent, perm):
    """(N,) labels by particle of the pieces of a union-find over slots (slot a holds
    particle perm[a]), numbered by each piece's smallest particle as ``labels``."""
    n = perm.shape[0]
    small = np.full(n, n, dtype=np.int64)
    root = np.empty(n, dtype=np.int64)
    for a in range(n):
        r = _find(parent, a)
        root[a] = r
        small[r] = min(small[r], perm[a])
    out = np.empty(n, dtype=np.int64)
    for a in range(n):
        out[perm[a]] = small[root[a]]
    lab = np.full(n, -1, dtype=np.int64)
    nxt = 0
    for i in range(n):
        if lab[out[i]] < 0:
            lab[out[i]] = nxt
            nxt += 1
        out[i] = lab[out[i]]
    return out


@njit(cache=True)
def _count_label_view(perm, offsets, nbr, current, pos, reach, n):
    """``_exact_pairs``' pairs (the same test, through ``current``), never listed: each
    current particle's count of them (n,) and the pieces they link (n,) labels."""
    cnt = np.zeros(n, dtype=np.int64)
    parent = np.arange(n)
    for a in range(perm.shape[0]):
        i = current[perm[a]]
        if i < 0:
            continue
        for s in range(offsets[a], offsets[a + 1]):
            j = current[perm[nbr[s]]]
            if j >= 0 and _close(pos, i, j, reach[i] + reach[j]):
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
