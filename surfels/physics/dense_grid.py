"""The cell sort and the dense-grid neighbor search of ``neighbors`` (thesis §5.5).

Particles are grouped by cell with a stable counting sort (``_cell_order``, also used by
the hashed grid of ``neighbors``). When the occupied box holds at most a few cells per
particle, cells are numbered densely, x fastest (id = ix + nx (iy + ny iz)), and the
particles sorted by id: the cells ix-s..ix+s of one (iy, iz) row are then one contiguous
run of particles, so the half stencil is a handful of contiguous ranges and needs no
hashing at all (``_dense_csr``). Each particle's neighbors come out in increasing slot
order.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._jit import twin


@njit(cache=True)
def _counting_sort(keys, nkeys):
    """Stable counting sort of keys in 0..nkeys-1: (perm, start) with the items of key b
    at perm[start[b]:start[b+1]]."""
    start = np.zeros(nkeys + 1, dtype=np.int64)
    for i in range(keys.shape[0]):
        start[keys[i] + 1] += 1
    for b in range(nkeys):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    perm = np.empty(keys.shape[0], dtype=np.int64)
    for i in range(keys.shape[0]):
        perm[fill[keys[i]]] = i
        fill[keys[i]] += 1
    return perm, start


@njit(cache=True)
def _cell_order(cell, keys, nkeys, pos, reach):
    """Counting-sort the particles by key (their cell's bucket or id) and copy them in
    that order.

    Returns:
        perm (N,) original index of each sorted slot, spos (3,N) sorted positions as
        x, y, z rows, sreach (N,), scell (N,3) int64 sorted cell coordinates, start
        (nkeys+1,) key offsets into the sorted order.
    """
    n = pos.shape[0]
    perm, start = _counting_sort(keys, nkeys)
    spos = np.empty((3, n))
    sreach = np.empty(n)
    scell = np.empty((n, 3), dtype=np.int64)
    for t in range(n):
        i = perm[t]
        sreach[t] = reach[i]
        for a in range(3):
            spos[a, t] = pos[i, a]
            scell[t, a] = cell[i, a]
    return perm, spos, sreach, scell, start



@njit(cache=True)
def _dense_sort(pos, reach, h, lo, nx, ny, nz):
    n = pos.shape[0]
    cell = np.empty((n, 3), dtype=np.int64)
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        cell[i, 0] = min(max(np.int64((pos[i, 0] - lo[0]) / h), 0), nx - 1)
        cell[i, 1] = min(max(np.int64((pos[i, 1] - lo[1]) / h), 0), ny - 1)
        cell[i, 2] = min(max(np.int64((pos[i, 2] - lo[2]) / h), 0), nz - 1)
        cid[i] = cell[i, 0] + nx * (cell[i, 1] + ny * cell[i, 2])
    return _cell_order(cell, cid, nx * ny * nz, pos, reach)


@njit(cache=True, inline="always")
def _row_range(i, cx, cy, cz, start, nx, ny, nz, dy, dz, s, own):
    """Sorted-slot range [a, b) of the cells dx in -s..s (own row: after slot i) of the
    row (cy + dy, cz + dz) seen from cell (cx, cy, cz)."""
    y = cy + dy
    z = cz + dz
    if y < 0 or y >= ny or z < 0 or z >= nz:
        return 0, 0
    xhi = min(cx + s, nx - 1)
    row = nx * (y + ny * z)
    if own:
        return i + 1, start[row + xhi + 1]
    xlo = max(cx - s, 0)
    return start[row + xlo], start[row + xhi + 1]


@njit(cache=True)
def _dense_count(i, sreach, scell, start, nx, ny, nz, h, rmax):
    """How many candidates the half stencil of sorted slot i holds (an upper bound).

    The stencil loop is the one of ``_dense_visit``; one function with a count/write
    flag ran the count pass 7x slower (19 ms vs 2.5 ms at 100k particles), so the two
    passes keep their own copies of it."""
    s = np.int64(np.ceil((sreach[i] + rmax) / h))
    cx, cy, cz = scell[i, 0], scell[i, 1], scell[i, 2]
    count = 0
    for dz in range(0, s + 1):
        for dy in range(-s, s + 1):
            if dz == 0 and dy < 0:
                continue
            a, b = _row_range(i, cx, cy, cz, start, nx, ny, nz, dy, dz, s, dz == 0 and dy == 0)
            count += max(b - a, 0)
    return count


@njit(cache=True)
def _dense_visit(i, px, py, pz, sreach, scell, start, nx, ny, nz, h, rmax, out, base):
    """Write the neighbors of sorted slot i into out[base:]; return how many."""
    ri = sreach[i]
    s = np.int64(np.ceil((ri + rmax) / h))
    cx, cy, cz = scell[i, 0], scell[i, 1], scell[i, 2]
    xi, yi, zi = px[i], py[i], pz[i]
    count = 0
    for dz in range(0, s + 1):
        for dy in range(-s, s + 1):
            if dz == 0 and dy < 0:
                continue
            a, b = _row_range(i, cx, cy, cz, start, nx, ny, nz, dy, dz, s, dz == 0 and dy == 0)
            if b <= a:
                continue
            # the hits of the run a..b-1 as 0/1 in a loop LLVM vectorizes, then compacted in
            # place (out has room: the bound); unsigned indices: no wraparound tests
            w = np.uint64(base + count)
            ua = np.uint64(a)
            for t in range(np.uint64(b - a)):
                j = ua + t
                ex = px[j] - xi
                ey = py[j] - yi
                ez = pz[j] - zi
                lim = ri + sreach[j]
                out[w + t] = np.int32(ex * ex + ey * ey + ez * ez < lim * lim)
            for t in range(np.uint64(b - a)):
                hit = out[w + t]
                out[np.uint64(base + count)] = np.int32(a + t)
                count += hit
    return count


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def _dense_csr(pos, reach, h, lo, nx, ny, nz, scratch, candidate_limit):
    """(perm, offsets, neighbors int32, scratch, status): scratch holds the candidates
    while they are filtered; it is reused when big enough (a fresh one of ~3x the pairs
    would cost page faults at every rebuild), else replaced by a bigger one, which is
    returned. status is 0, or (nothing listed) the candidate count when it exceeds
    candidate_limit."""
    n = pos.shape[0]
    perm, spos, sreach, scell, start = _dense_sort(pos, reach, h, lo, nx, ny, nz)
    px, py, pz = spos[0], spos[1], spos[2]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, sreach[i])
    bound = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        bound[i + 1] = _dense_count(i, sreach, scell, start, nx, ny, nz, h, rmax)
    for i in range(n):
        bound[i + 1] += bound[i]
    if bound[n] > candidate_limit:
        return perm, start[:1], np.zeros(0, dtype=np.int32), scratch, bound[n]
    tmp = scratch if scratch.shape[0] >= bound[n] else np.empty(bound[n] + bound[n] // 8, np.int32)
    counts = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        counts[i + 1] = _dense_visit(i, px, py, pz, sreach, scell, start, nx, ny, nz, h, rmax,
                                     tmp, bound[i])
    for i in range(n):
        counts[i + 1] += counts[i]
    nbr = np.empty(counts[n], dtype=np.int32)
    for i in prange(n):
        c0, b0 = np.uint64(counts[i]), np.uint64(bound[i])
        for t in range(np.uint64(counts[i + 1] - counts[i])):
            nbr[c0 + t] = tmp[b0 + t]
    return perm, counts, nbr, tmp, 0
