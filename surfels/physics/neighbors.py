"""Neighbor search: a uniform spatial hash over cells, correct for mixed sizes (thesis §5.5).

Two particles a, b are neighbors when |p_a - p_b| < cutoff * r(s_a, s_b) (+ skin for
the stored list), i.e. when |p_a - p_b| < reach_a + reach_b with
reach_a = (cutoff * r(1,1) * s_a + skin) / 2. Each particle is hashed into the cell
holding its center; the cell edge h is twice the smallest reach, and particle a scans
the cells within reach_a + reach_max. So a size-1 particle finds its size-10 neighbor
(the failure of the KD tree in §5.4.1), and the work is O(N) while sizes stay within a
bounded ratio. Only half of the stencil is scanned (cells lexicographically after the
own cell, and later particles of the own cell), so each pair is met once.

The particles are first grouped by cell (a counting sort by hash bucket), and the
search runs over that reordered copy, so the particles of one cell sit together in
memory. The hash (thesis EQ 34 uses Knuth's multiplicative hash on 3x + 113y + 2311z;
we mix the three cell coordinates with large primes) only chooses a bucket; cells are
compared exactly, so collisions cost time, never correctness.

Where the occupied box holds few cells per particle, the cells are numbered densely
instead and no hash is needed: that path and the counting sort live in ``dense_grid``.

Limits (checked before any cell is computed, so no input can overflow the grid, hang the
scan or exhaust memory; each refusal is a ValidationError naming the particle):

- sizes within a ratio of ``MAX_SIZE_RATIO`` (10^4) of each other. Beyond a ratio of
  ``_CLASS_RATIO`` (8) one grid would make every small particle scan a stencil as wide
  as the largest reach (a size-10^4 particle among 170 cost 17 s), so the particles are
  split into size classes (a factor ``_CLASS_FACTOR`` = 4 each), each with its own grid:
  pairs within a class come from the class's half stencil, pairs across classes from
  the smaller particle querying the larger class's grid (at most 7 x 7 x 7 cells). The
  work is then O(N x classes) for any ratio up to the limit.
- coordinates within 2^50 cells of the origin (about 10^15 times the smallest size): a
  cell index is an int64 and must not overflow.
- at most ``max(PAIRS_PER_PARTICLE * N, MIN_PAIR_LIMIT)`` listed pairs (1024 per
  particle, or 2 x 10^7) and eight times that many candidates (the particles of the
  cells a stencil covers, counted from the cell table before any is read): a pile of
  coincident particles or a huge particle overlapping many small ones would otherwise
  need time and memory quadratic in N. A settled surface lists about 16 per particle.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .._jit import twin
from ..errors import ValidationError
from ..system import R11
from .dense_grid import _cell_order, _dense_csr, _dense_sort

_SUBDIV = 1  # dense cells per smallest interaction range (2: half-size cells scan less volume)
MAX_SIZE_RATIO = 1e4
"""Largest ratio of particle sizes a neighbor list accepts."""
PAIRS_PER_PARTICLE = 1024
MIN_PAIR_LIMIT = 20_000_000
"""A list may hold max(PAIRS_PER_PARTICLE * N, MIN_PAIR_LIMIT) pairs."""
_CLASS_RATIO = 8.0   # size ratio above which the particles go into size classes
_CLASS_FACTOR = 4.0  # size ratio spanned by one class
_MAX_CELLS = 2.0 ** 50  # largest |coordinate| / cell edge (cell indices are int64)
_PRIME_X = np.int64(73856093)
_PRIME_Y = np.int64(19349663)
_PRIME_Z = np.int64(83492791)


@njit(cache=True, inline="always")
def _bucket(cx, cy, cz, mask):
    h = (cx * _PRIME_X) ^ (cy * _PRIME_Y) ^ (cz * _PRIME_Z)
    return h & mask


@njit(cache=True)
def _sort_by_cell(pos, reach, h, nbuckets):
    """Counting sort of particles by the bucket of their cell.

    Returns:
        (perm, spos (3,N), sreach, cells, start) as ``_cell_order`` gives them, keyed by
        bucket (start has B+1 entries).
    """
    n = pos.shape[0]
    mask = np.int64(nbuckets - 1)
    cell = np.empty((n, 3), dtype=np.int64)
    bucket_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        for a in range(3):
            cell[i, a] = np.int64(np.floor(pos[i, a] / h))
        bucket_of[i] = _bucket(cell[i, 0], cell[i, 1], cell[i, 2], mask)
    return _cell_order(cell, bucket_of, nbuckets, pos, reach)


@njit(cache=True)
def build_cell_table(pos, h, nbuckets):
    """A bucketed cell table for custom point queries (numba-callable).

    Args:
        pos: (N, 3) points. h: cell edge. nbuckets: table size, a power of two.

    Returns:
        cells (N,3) int64 cell coordinates floor(p / h), start (B+1,) bucket offsets,
        order (N,) point indices grouped by bucket: the points hashed to bucket
        ``cell_bucket(cx, cy, cz, nbuckets - 1)`` are ``order[start[b]:start[b+1]]`` (compare
        their ``cells`` rows to the cell you want: buckets may hold several cells).
    """
    n = pos.shape[0]
    perm, _, _, scells, start = _sort_by_cell(pos, np.zeros(n), h, nbuckets)
    cells = np.empty((n, 3), dtype=np.int64)
    for t in range(n):
        for a in range(3):
            cells[perm[t], a] = scells[t, a]
    return cells, start, perm


cell_bucket = _bucket
_build_table = build_cell_table  # old name, kept for callers written against it


@njit(cache=True)
def cell_candidates(cx, cy, cz, span, cells, start, order, mask, use, out):
    """Points of a :func:`build_cell_table` table in the cells within ``span`` of a cell
    (numba-callable): every j with ``use[j]`` whose cell is (cx + dx, cy + dy, cz + dz),
    |dx|, |dy|, |dz| <= span, written to ``out[0:]`` cell by cell (dx, then dy, then dz),
    each cell's points in table order. Returns how many were written."""
    k = 0
    for dx in range(-span, span + 1):
        for dy in range(-span, span + 1):
            for dz in range(-span, span + 1):
                qx, qy, qz = cx + dx, cy + dy, cz + dz
                b = _bucket(qx, qy, qz, mask)
                for t in range(start[b], start[b + 1]):
                    j = order[t]
                    if use[j] and cells[j, 0] == qx and cells[j, 1] == qy and cells[j, 2] == qz:
                        out[k] = j
                        k += 1
    return k


@njit(cache=True)
def _scan(i, pos, reach, cells, start, h, mask, rmax, out, write):
    """Count (or write from out[0]) the neighbors of sorted particle i in the half stencil
    (pos: (3,N) sorted x, y, z rows)."""
    ri = reach[i]
    span = np.int64(np.ceil((ri + rmax) / h))
    cx, cy, cz = cells[i, 0], cells[i, 1], cells[i, 2]
    xi, yi, zi = pos[0, i], pos[1, i], pos[2, i]
    count = 0
    for dx in range(0, span + 1):
        ylo = -span if dx > 0 else 0
        for dy in range(ylo, span + 1):
            zlo = -span if (dx > 0 or dy > 0) else 0
            for dz in range(zlo, span + 1):
                own = dx == 0 and dy == 0 and dz == 0
                qx, qy, qz = cx + dx, cy + dy, cz + dz
                b = _bucket(qx, qy, qz, mask)
                for j in range(start[b], start[b + 1]):
                    if own and j <= i:
                        continue
                    if cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    ex = pos[0, j] - xi
                    ey = pos[1, j] - yi
                    ez = pos[2, j] - zi
                    lim = ri + reach[j]
                    if ex * ex + ey * ey + ez * ez < lim * lim:
                        if write:
                            out[count] = j
                        count += 1
    return count


@twin(size=lambda qpos, *_: qpos.shape[1], cache=True)
def _bucket_bound(qpos, qreach, start, h, mask, rmax, lo, hi, half):
    """(Nq,) an upper bound of the candidates each query point (qpos (3,Nq)) meets in a
    grid: the sizes of the buckets its stencil touches (half: the half stencil of a grid
    point; else the full stencil, skipped beyond the grid's box lo..hi), without reading
    their members."""
    nq = qpos.shape[1]
    bound = np.zeros(nq, dtype=np.int64)
    for i in prange(nq):
        far = qreach[i] + rmax
        if not half and (qpos[0, i] < lo[0] - far or qpos[0, i] > hi[0] + far
                         or qpos[1, i] < lo[1] - far or qpos[1, i] > hi[1] + far
                         or qpos[2, i] < lo[2] - far or qpos[2, i] > hi[2] + far):
            continue
        span = np.int64(np.ceil(far / h))
        cx = np.int64(np.floor(qpos[0, i] / h))
        cy = np.int64(np.floor(qpos[1, i] / h))
        cz = np.int64(np.floor(qpos[2, i] / h))
        total = 0
        for dx in range(0 if half else -span, span + 1):
            ylo = -span if (dx > 0 or not half) else 0
            for dy in range(ylo, span + 1):
                zlo = -span if (dx > 0 or dy > 0 or not half) else 0
                for dz in range(zlo, span + 1):
                    b = _bucket(cx + dx, cy + dy, cz + dz, mask)
                    total += start[b + 1] - start[b]
        bound[i] = total
    return bound


@twin(size=lambda spos, *_: spos.shape[1], cache=True)
def _half_counts(spos, sreach, cells, start, h, mask, rmax):
    """(N,) how many neighbors each sorted slot lists in its half stencil."""
    n = spos.shape[1]
    counts = np.zeros(n, dtype=np.int64)
    dummy = np.empty(1, dtype=np.int64)
    for i in prange(n):
        counts[i] = _scan(i, spos, sreach, cells, start, h, mask, rmax, dummy, False)
    return counts


@twin(size=lambda spos, *_: spos.shape[1], cache=True)
def _half_write(spos, sreach, cells, start, h, mask, rmax, nbr, at, offset):
    """Write the half-stencil neighbors of slot i at nbr[at[i]:], as slot + offset."""
    for i in prange(spos.shape[1]):
        a = at[i]
        k = _scan(i, spos, sreach, cells, start, h, mask, rmax, nbr[a:], True)
        for t in range(a, a + k):
            nbr[t] += offset


def _grid(pos, reach):
    """A hashed cell grid over pos (N,3) with cell edge twice the smallest reach.

    Returns:
        dict: perm (local slot -> row of pos), spos (3,N), sreach, cells, start, h,
        mask, rmax, lo, hi (bounding box).
    """
    n = pos.shape[0]
    h = 2.0 * float(reach.min())
    nbuckets = 1 << max(4, int(np.ceil(np.log2(2 * n))))
    perm, spos, sreach, cells, start = _sort_by_cell(pos, reach, h, nbuckets)
    return dict(perm=perm, spos=spos, sreach=sreach, cells=cells, start=start, h=h,
                mask=np.int64(nbuckets - 1), rmax=float(sreach.max()),
                lo=spos.min(axis=1), hi=spos.max(axis=1))


def _crowded(pos, candidates: int, limit: int, h: float):
    """Raise the error of a list that would need more than ``limit`` candidate pairs,
    naming the fullest cell of edge h."""
    _, first, count = np.unique(np.floor(pos / h), axis=0, return_index=True,
                                return_counts=True)
    k = int(np.argmax(count))
    i = int(first[k])
    p = pos[i]
    raise ValidationError(
        f"the neighbor list would need {candidates:,} candidate pairs, more than {limit:,}: "
        f"particles are crowded far beyond a surface's density ({int(count[k])} lie within "
        f"{h:.3g} of each other around particle {i} at ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}); "
        "spread them out)")


def _check_bound(pos, bound, limit, h):
    total = int(bound.sum())
    if total > 8 * limit:
        _crowded(pos, total, 8 * limit, h)


def _sorted_csr(pos, reach, limit):
    """The hashed path: (perm, offsets, neighbors) of one grid over every particle."""
    g = _grid(pos, reach)
    _check_bound(pos, _bucket_bound(g["spos"], g["sreach"], g["start"], g["h"], g["mask"],
                                    g["rmax"], g["lo"], g["hi"], True), limit, g["h"])
    counts = _half_counts(g["spos"], g["sreach"], g["cells"], g["start"], g["h"], g["mask"],
                          g["rmax"])
    offsets = np.zeros(counts.size + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    _check_pairs(offsets[-1], counts, g["perm"], limit)
    nbr = np.empty(offsets[-1], dtype=np.int32)
    _half_write(g["spos"], g["sreach"], g["cells"], g["start"], g["h"], g["mask"], g["rmax"],
                nbr, offsets[:-1], 0)
    return g["perm"], offsets, nbr


def _check_pairs(total, counts, perm, limit):
    if total > limit:
        worst = int(np.argmax(counts))
        raise ValidationError(
            f"the neighbor list would hold {int(total):,} pairs, more than the limit of "
            f"{int(limit):,} (particle {int(perm[worst])} alone lists {int(counts[worst]):,}): "
            "particles are piled up, or a huge particle overlaps many small ones")


# ------------------------------------------------------------- size classes
@njit(cache=True)
def _scan_full(xi, yi, zi, ri, pos, reach, cells, start, h, mask, rmax, out, base, write):
    """Count (or write from out[base], as slots) the particles of a grid within
    ri + reach[j] of the point (xi, yi, zi): the full stencil."""
    span = np.int64(np.ceil((ri + rmax) / h))
    cx = np.int64(np.floor(xi / h))
    cy = np.int64(np.floor(yi / h))
    cz = np.int64(np.floor(zi / h))
    count = 0
    for qx in range(cx - span, cx + span + 1):
        for qy in range(cy - span, cy + span + 1):
            for qz in range(cz - span, cz + span + 1):
                b = _bucket(qx, qy, qz, mask)
                for j in range(start[b], start[b + 1]):
                    if cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    ex = pos[0, j] - xi
                    ey = pos[1, j] - yi
                    ez = pos[2, j] - zi
                    lim = ri + reach[j]
                    if ex * ex + ey * ey + ez * ez < lim * lim:
                        if write:
                            out[base + count] = j
                        count += 1
    return count


@twin(size=lambda qpos, *_: qpos.shape[1], cache=True)
def _cross(qpos, qreach, pos, reach, cells, start, h, mask, rmax, lo, hi, out, at, offset,
           write):
    """Per query slot i (qpos (3,Nq)): the particles of another class's grid within
    reach; counts (Nq,), and with ``write`` the slots + offset at out[at[i]:]."""
    nq = qpos.shape[1]
    counts = np.zeros(nq, dtype=np.int64)
    for i in prange(nq):
        xi, yi, zi, ri = qpos[0, i], qpos[1, i], qpos[2, i], qreach[i]
        far = ri + rmax
        if (xi < lo[0] - far or xi > hi[0] + far or yi < lo[1] - far or yi > hi[1] + far
                or zi < lo[2] - far or zi > hi[2] + far):
            continue
        base = at[i] if write else 0
        k = _scan_full(xi, yi, zi, ri, pos, reach, cells, start, h, mask, rmax, out, base,
                       write)
        if write:
            for t in range(base, base + k):
                out[t] += offset
        counts[i] = k
    return counts


def _classed_csr(pos, sz, reach, limit):
    """(perm, offsets, neighbors) for sizes spanning more than ``_CLASS_RATIO``: one
    hashed grid per size class; a pair across classes is listed by the smaller particle."""
    n = pos.shape[0]
    level = np.floor(np.log(sz / sz.min()) / np.log(_CLASS_FACTOR) + 1e-9).astype(np.int64)
    grids, offset = [], 0
    for c in np.unique(level):
        idx = np.flatnonzero(level == c)
        g = _grid(pos[idx], reach[idx])
        g["perm"] = idx[g["perm"]]
        g["offset"] = offset
        offset += idx.size
        grids.append(g)
    dummy = np.empty(1, dtype=np.int32)
    none = np.zeros(1, dtype=np.int64)
    bound = 0
    for a, q in enumerate(grids):
        for t in grids[a:]:
            bound += int(_bucket_bound(q["spos"], q["sreach"], t["start"], t["h"], t["mask"],
                                       t["rmax"], t["lo"], t["hi"], t is q).sum())
    if bound > 8 * limit:
        _crowded(pos, bound, 8 * limit, grids[0]["h"])
    parts = []  # (query class, target class, counts)
    for a, q in enumerate(grids):
        parts.append((a, a, _half_counts(q["spos"], q["sreach"], q["cells"], q["start"], q["h"],
                                         q["mask"], q["rmax"])))
        for b in range(a + 1, len(grids)):
            t = grids[b]
            parts.append((a, b, _cross(q["spos"], q["sreach"], t["spos"], t["sreach"], t["cells"],
                                       t["start"], t["h"], t["mask"], t["rmax"], t["lo"], t["hi"],
                                       dummy, none, 0, False)))
    counts = np.zeros(n, dtype=np.int64)
    for a, _, k in parts:
        o = grids[a]["offset"]
        counts[o:o + k.size] += k
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    perm = np.concatenate([g["perm"] for g in grids])
    _check_pairs(offsets[-1], counts, perm, limit)
    nbr = np.empty(offsets[-1], dtype=np.int32)
    fill = offsets[:-1].copy()
    for a, b, k in parts:
        q, t = grids[a], grids[b]
        at = fill[q["offset"]:q["offset"] + k.size]
        if a == b:
            _half_write(q["spos"], q["sreach"], q["cells"], q["start"], q["h"], q["mask"],
                        q["rmax"], nbr, at, q["offset"])
        else:
            _cross(q["spos"], q["sreach"], t["spos"], t["sreach"], t["cells"], t["start"], t["h"],
                   t["mask"], t["rmax"], t["lo"], t["hi"], nbr, at, t["offset"], True)
        at += k
    return perm, offsets, nbr


@njit(cache=True)
def _to_original(perm, offsets, nbr):
    """Map a sorted-space half list to original indices, each pair as (min, max), CSR by min."""
    n = perm.shape[0]
    m = nbr.shape[0]
    lo = np.empty(m, dtype=np.int64)
    hi = np.empty(m, dtype=np.int64)
    counts = np.zeros(n + 1, dtype=np.int64)
    for a in range(n):
        pa = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            pb = perm[nbr[s]]
            if pa < pb:
                lo[s], hi[s] = pa, pb
            else:
                lo[s], hi[s] = pb, pa
            counts[lo[s] + 1] += 1
    for i in range(n):
        counts[i + 1] += counts[i]
    fill = counts[:-1].copy()
    out = np.empty(m, dtype=np.int64)
    for s in range(m):
        out[fill[lo[s]]] = hi[s]
        fill[lo[s]] += 1
    return counts, out


@njit(cache=True)
def _box(pos):
    """(lo (3,), hi (3,)) corners of the bounding box of pos (N>0, 3); NaN when a
    coordinate is not finite."""
    lo = pos[0].copy()
    hi = pos[0].copy()
    bad = False
    for i in range(pos.shape[0]):
        for a in range(3):
            x = pos[i, a]
            bad |= not np.isfinite(x)
            lo[a] = min(lo[a], x)
            hi[a] = max(hi[a], x)
    if bad:
        lo[:] = np.nan
    return lo, hi


def _validate(positions, sizes):
    """(positions (N,3), sizes (N,), lo, hi, size ratio): contiguous float64 copies where
    needed, the bounding box corners (zeros for no particles) and the largest size over the
    smallest; bad input raises ValidationError."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValidationError(f"positions must have shape (N, 3), got {pos.shape}")
    if sizes is None:
        sz = np.ones(pos.shape[0])
    else:
        sz = np.ascontiguousarray(np.broadcast_to(np.asarray(sizes, dtype=np.float64),
                                                  (pos.shape[0],)))
    lo, hi = _box(pos) if pos.shape[0] else (np.zeros(3), np.zeros(3))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(sz))):
        raise ValidationError("positions and sizes must be finite")
    smin, smax = (float(sz.min()), float(sz.max())) if sz.size else (1.0, 1.0)
    if smin <= 0:
        raise ValidationError("sizes must be > 0")
    if smax > MAX_SIZE_RATIO * smin:
        a, b = int(np.argmin(sz)), int(np.argmax(sz))
        raise ValidationError(f"particle sizes span {sz[a]:.3g} (particle {a}) to {sz[b]:.3g} "
                              f"(particle {b}), a ratio of {sz[b] / sz[a]:.3g}; at most "
                              f"{MAX_SIZE_RATIO:g} is supported")
    return pos, sz, lo, hi, smax / smin


def _check_extent(pos, lo, hi, h):
    """Refuse coordinates whose cell index floor(x / h) could overflow an int64."""
    far = max(float(np.max(np.abs(lo))), float(np.max(np.abs(hi))))
    if far > _MAX_CELLS * float(h):  # Python floats: a huge h gives inf, not a warning
        i = int(np.argmax(np.max(np.abs(pos), axis=1)))
        p = pos[i]
        raise ValidationError(f"particle {i} at ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) is too far "
                              f"from the origin for particles this small: coordinates must stay "
                              f"within {_MAX_CELLS * float(h):.3g} (2^50 neighbor cells)")


def _dense_dims(lo, hi, h: float, n: int):
    """(3,) int64 cell counts of the dense grid over the box lo..hi with cell edge h, or
    None where the box holds too many cells per particle for one (the hashed grid)."""
    cells = np.floor((hi - lo) / h) + 1.0  # float: a far outlier must not overflow
    if float(np.prod(cells)) <= max(8.0 * _SUBDIV ** 3 * n, 65536.0):
        return cells.astype(np.int64)
    return None


def dense_grid(positions, sizes, cutoff: float):
    """The dense cell grid ``sorted_half_list(positions, sizes, cutoff)`` sorts into.

    For a caller that must put pairs it found some other way in the very order
    ``neighbor_pairs`` gives them (``morph.graph.ordered_pairs``): that order follows
    the grid's slots.

    Args:
        positions: (N, 3) centers; sizes: (N,) sizes; cutoff: as ``sorted_half_list``.

    Returns:
        (pos (N, 3) float64, reach (N,), h, perm (N,) int64, start (cells + 1,) int64,
        scell (N, 3) int64 sorted cell coordinates, dims (3,) int64), the grid's own
        values (``dense_grid._dense_sort``: slot t holds particle perm[t], the particles
        of cell id c are slots start[c]:start[c + 1]); None where ``sorted_half_list``
        takes another grid (size classes or hashed cells) or there are no particles.

    Raises:
        ValidationError: as ``sorted_half_list``.
    """
    pos, sz, lo, hi, ratio = _validate(positions, sizes)
    n = pos.shape[0]
    if n == 0 or not (np.isfinite(cutoff) and cutoff > 0):
        return None
    reach = 0.5 * (cutoff * R11 * sz + 0.0)
    h = 2.0 * reach.min() / _SUBDIV
    _check_extent(pos, lo, hi, h)
    if ratio > _CLASS_RATIO:
        return None
    dims = _dense_dims(lo, hi, h, n)
    if dims is None:
        return None
    perm, _, _, scell, start = _dense_sort(pos, reach, h, lo, int(dims[0]), int(dims[1]),
                                           int(dims[2]))
    return pos, reach, h, perm, start, scell, dims


def sorted_half_list(positions, sizes, cutoff: float, skin: float = 0.0,
                     force_hash: bool = False, workspace: dict | None = None):
    """Half neighbor list over the particles reordered by cell.

    Args:
        positions: (N, 3) centers.
        sizes: (N,) sizes (within a ratio of ``MAX_SIZE_RATIO``).
        cutoff: neighbors within cutoff * r(s_a, s_b) ...
        skin: ... plus this absolute distance.
        force_hash: use the hashed cells even where a dense grid would fit (tests).
        workspace: a dict kept between calls (``NeighborList`` keeps one) to reuse the
            candidate buffer of the dense grid.

    Returns:
        (perm (N,) int64, offsets (N+1,) int64, neighbors (M,) int32): sorted slot t holds
        particle perm[t]; the neighbors of slot t are the slots
        ``neighbors[offsets[t]:offsets[t+1]]`` (each pair once).

    Raises:
        ValidationError: non-finite input, sizes beyond the ratio limit, coordinates beyond
            the grid, a pile of more than ``CELL_LIMIT`` particles in one cell, or more
            pairs than the pair limit (see the module docstring).
    """
    pos, sz, lo, hi, ratio = _validate(positions, sizes)
    n = pos.shape[0]
    if n >= 2 ** 31:
        raise ValidationError(f"{n} particles: neighbor lists hold int32 indices (< 2^31 particles)")
    if not (np.isfinite(cutoff) and cutoff > 0) or not (np.isfinite(skin) and skin >= 0):
        raise ValidationError(f"cutoff must be > 0 and skin >= 0, got {cutoff}, {skin}")
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int32)
    reach = 0.5 * (cutoff * R11 * sz + skin)
    h = 2.0 * reach.min() / _SUBDIV
    _check_extent(pos, lo, hi, h)
    limit = max(PAIRS_PER_PARTICLE * n, MIN_PAIR_LIMIT)
    if ratio > _CLASS_RATIO:
        return _classed_csr(pos, sz, reach, limit)
    dims = None if force_hash else _dense_dims(lo, hi, h, n)
    if dims is not None:
        ws = {} if workspace is None else workspace
        scratch = ws.get("scratch", np.zeros(0, dtype=np.int32))
        perm, offsets, nbr, ws["scratch"], status = _dense_csr(
            pos, reach, h, lo, int(dims[0]), int(dims[1]), int(dims[2]), scratch, 8 * limit)
        if status:
            _crowded(pos, int(status), 8 * limit, h)
        if offsets[-1] > limit:
            _check_pairs(offsets[-1], np.diff(offsets), perm, limit)
        return perm, offsets, nbr
    return _sorted_csr(pos, reach, limit)


def half_list(positions, sizes, cutoff: float, skin: float = 0.0):
    """Half neighbor list in CSR form, in the particles' own order.

    Returns:
        (offsets (N+1,), neighbors (M,)) int64: the neighbors j > i of particle i are
        ``neighbors[offsets[i]:offsets[i+1]]``.
    """
    perm, offsets, nbr = sorted_half_list(positions, sizes, cutoff, skin)
    if perm.size == 0:
        return offsets, nbr
    return _to_original(perm, offsets, nbr)


def neighbor_pairs(positions, sizes=None, cutoff: float = 3.0) -> np.ndarray:
    """Unique neighbor pairs within cutoff * r(s_i, s_j).

    Args:
        positions: (N, 3) particle centers.
        sizes: (N,) particle sizes (default 1).
        cutoff: multiple of the natural spacing r(s_i, s_j) = r(1,1)(s_i + s_j)/2.

    Returns:
        (M, 2) int64 array of pairs (i, j), i < j, grouped by i in increasing order.
    """
    perm, offsets, nbr = sorted_half_list(positions, sizes, cutoff, 0.0)
    return _pairs_original(perm, offsets, nbr)


@njit(cache=True)
def _pairs_original(perm, offsets, nbr):
    """(M, 2) int64 pairs (min, max) of original indices of a sorted-space half list,
    grouped by min, each group in list order: ``_to_original``'s CSR as pair rows, in
    one pass writing them (no separate index column and stack)."""
    n = perm.shape[0]
    counts = np.zeros(n + 1, dtype=np.int64)
    for a in range(n):
        pa = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            counts[min(pa, perm[nbr[s]]) + 1] += 1
    for i in range(n):
        counts[i + 1] += counts[i]
    out = np.empty((nbr.shape[0], 2), dtype=np.int64)
    for a in range(n):
        pa = perm[a]
        for s in range(offsets[a], offsets[a + 1]):
            pb = perm[nbr[s]]
            lo = min(pa, pb)
            q = counts[lo]
            counts[lo] = q + 1
            out[q, 0] = lo
            out[q, 1] = max(pa, pb)
    return out


class NeighborList:
    """A cell-sorted half neighbor list with a skin, rebuilt only when needed.

    ``update(positions, sizes)`` rebuilds when the particle count or sizes changed, or
    some particle moved more than skin/2 since the last build (then no pair can have
    come within the cutoff unseen).

    Attributes:
        perm, offsets, neighbors: the list in sorted space (see ``sorted_half_list``).
        slot: (N,) the inverse of perm: particle i sits in sorted slot slot[i].
        reference: (N, 3) the positions it was built from (empty before the first build).
        builds: how many times it was rebuilt.
    """

    def __init__(self, cutoff: float, skin: float):
        self.cutoff = float(cutoff)
        self.skin = float(skin)
        self.perm = np.zeros(0, dtype=np.int64)
        self.offsets = np.zeros(1, dtype=np.int64)
        self.neighbors = np.zeros(0, dtype=np.int32)
        self.slot = np.zeros(0, dtype=np.int64)
        self._workspace: dict = {}
        self.reference = np.zeros((0, 3))
        self._sizes = np.zeros(0)
        self.builds = 0

    def invalidate(self) -> None:
        """Force a rebuild at the next update."""
        self.reference = np.zeros((0, 3))

    def stale(self, moved2: float) -> bool:
        """Whether a particle that moved sqrt(moved2) since the build may have met a new
        neighbor unseen (it moved more than skin/2)."""
        return moved2 > (0.5 * self.skin) ** 2

    def update(self, positions: np.ndarray, sizes: np.ndarray) -> bool:
        """Rebuild if needed; return True when it did."""
        if (positions.shape == self.reference.shape and np.array_equal(sizes, self._sizes)
                and not self.stale(max_displacement2(positions, self.reference))):
            return False
        self.rebuild(positions, sizes)
        return True

    def rebuild(self, positions: np.ndarray, sizes: np.ndarray) -> None:
        """Build the list from these positions now (for a caller that has checked
        ``stale`` itself)."""
        self.perm, self.offsets, self.neighbors = sorted_half_list(
            positions, sizes, self.cutoff, self.skin, workspace=self._workspace)
        self.slot = np.empty_like(self.perm)
        self.slot[self.perm] = np.arange(self.perm.size)
        self.reference = positions.copy()
        self._sizes = sizes.copy()
        self.builds += 1


@njit(cache=True)
def max_displacement2(a, b):
    """Largest squared displacement (dx^2 + dy^2) + dz^2 over the rows of a, b (N, 3); 0 for none."""
    m = 0.0
    for i in range(a.shape[0]):
        dx = a[i, 0] - b[i, 0]
        dy = a[i, 1] - b[i, 1]
        dz = a[i, 2] - b[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d > m:
            m = d
    return m
