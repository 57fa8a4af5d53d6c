"""Compiled per-iteration passes of the morph (README "Morph speed").

Each pass here replaces a chain of small numpy operations that ran every iteration
(each a few microseconds of Python and a full pass over the arrays) by one compiled
loop. They do numpy's float operations in numpy's order, so the results are the same
bits (tests/morph/test_passes.py compares them with the numpy forms):

- a row norm is sqrt((x0^2 + x1^2) + x2^2), as ``np.linalg.norm(v, axis=1)`` sums three;
- a row dot product ``np.sum(a * b, axis=1)`` is (a0 b0 + a1 b1) + a2 b2;
- a set mean is the set's sum in index order over max(count, 1), as ``graph.set_means``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import query_workers
from ..errors import ValidationError
from ..physics.neighbors import build_cell_table, cell_candidates, max_displacement2
from ..system import R11
from ..physics.dense_grid import _counting_sort
from .graph import _close, _reach, _set_sums


@njit(cache=True, inline="always")
def _unit3(x, y, z):
    """numpy's unit rows of one row: (x, y, z) / |(x, y, z)| where that is > 1e-12."""
    n = math.sqrt(x * x + y * y + z * z)
    if n > 1e-12:
        return x / n, y / n, z / n
    return x, y, z


@njit(cache=True)
def _source_sets(pair_of, pos, nrm, n_sets):
    """(counts (P,), centres (P, 3), unit mean normals (P, 3)) of the source sets: the
    two ``set_means`` calls and the unit rows of ``micro.morph_forces`` in one pass."""
    cnt, sc = _set_sums(pair_of, pos, n_sets)
    _, sn = _set_sums(pair_of, nrm, n_sets)
    for k in range(n_sets):
        c = max(cnt[k], 1.0)
        for a in range(3):
            sc[k, a] = sc[k, a] / c
            sn[k, a] = sn[k, a] / c
        sn[k, 0], sn[k, 1], sn[k, 2] = _unit3(sn[k, 0], sn[k, 1], sn[k, 2])
    return cnt, sc, sn


@njit(cache=True)
def _maybe_away(pair_of, nrm, dst_n, margin):
    """(K,) int64 paired particles whose normal's dot with its set's destination normal
    is under ``margin``: a superset of those numpy's einsum finds below 0 (the two sums
    differ by round-off only), for the exact test to look at."""
    out = np.empty(pair_of.shape[0], dtype=np.int64)
    m = 0
    for i in range(pair_of.shape[0]):
        k = pair_of[i]
        if k < 0:
            continue
        if nrm[i, 0] * dst_n[k, 0] + nrm[i, 1] * dst_n[k, 1] + nrm[i, 2] * dst_n[k, 2] < margin:
            out[m] = i
            m += 1
    return out[:m]


def source_sets(pair_of: np.ndarray, positions: np.ndarray, normals: np.ndarray, n_sets: int):
    """Counts (P,), centres (P, 3) and unit mean normals (P, 3) of the source sets.

    Args:
        pair_of: (N,) int set of each source particle (-1: none), every one < n_sets.
        positions, normals: (N, 3) float64.
        n_sets: P.
    """
    lab = np.ascontiguousarray(pair_of, dtype=np.int64)
    if lab.shape[0] != positions.shape[0] or (lab.size and int(lab.max()) >= n_sets):
        raise ValidationError(f"source_sets: {lab.shape[0]} labels below {n_sets} sets expected "
                              f"for {positions.shape[0]} particles")
    return _source_sets(lab, np.ascontiguousarray(positions, dtype=np.float64),
                        np.ascontiguousarray(normals, dtype=np.float64), int(n_sets))


def facing_away_candidates(pair_of: np.ndarray, normals: np.ndarray,
                           dst_normal: np.ndarray) -> np.ndarray:
    """(K,) indices of the paired particles that may face away from their set's
    destination normal (dot under 1e-9; the caller applies the exact test)."""
    return _maybe_away(pair_of, np.ascontiguousarray(normals, dtype=np.float64),
                       np.ascontiguousarray(dst_normal, dtype=np.float64), 1e-9)


@njit(cache=True)
def _sweeps(src, dst, nrm, eps):
    out = np.empty_like(src)
    for q in range(src.shape[0]):
        s0 = src[q, 0] + eps * (dst[q, 0] - src[q, 0])
        s1 = src[q, 1] + eps * (dst[q, 1] - src[q, 1])
        s2 = src[q, 2] + eps * (dst[q, 2] - src[q, 2])
        d = s0 * nrm[q, 0] + s1 * nrm[q, 1] + s2 * nrm[q, 2]
        s0 = s0 - d * nrm[q, 0]
        s1 = s1 - d * nrm[q, 1]
        s2 = s2 - d * nrm[q, 2]
        out[q, 0], out[q, 1], out[q, 2] = _unit3(s0, s1, s2)
    return out


def sweeps(src_sweep: np.ndarray, dst_sweep: np.ndarray, src_normal: np.ndarray,
           eps: float) -> np.ndarray:
    """``micro.update_sweeps`` (EQ 2) in one pass: (P, 3) unit sweep lines."""
    if not (src_sweep.shape == dst_sweep.shape == src_normal.shape):
        raise ValidationError(f"sweeps: shapes {src_sweep.shape}, {dst_sweep.shape}, "
                              f"{src_normal.shape} differ")
    return _sweeps(np.ascontiguousarray(src_sweep, dtype=np.float64),
                   np.ascontiguousarray(dst_sweep, dtype=np.float64),
                   np.ascontiguousarray(src_normal, dtype=np.float64), float(eps))


@njit(cache=True)
def _destination_sets(dst_pair, stacked, n_sets):
    """``Morph._refresh_destination_sets``' means: counts (P,), centres (P, 3), unit
    normals (P, 3), sizes (P,) of the destination sets (stacked (Nd, 7) rows)."""
    cnt, s = _set_sums(dst_pair, stacked, n_sets)
    center = np.empty((n_sets, 3))
    normal = np.empty((n_sets, 3))
    size = np.empty(n_sets)
    for k in range(n_sets):
        c = max(cnt[k], 1.0)
        for a in range(3):
            center[k, a] = s[k, a] / c
        x, y, z = s[k, 3] / c, s[k, 4] / c, s[k, 5] / c
        normal[k, 0], normal[k, 1], normal[k, 2] = _unit3(x, y, z)
        size[k] = s[k, 6] / c
    return cnt, center, normal, size


def destination_sets(dst_pair: np.ndarray, stacked: np.ndarray, n_sets: int):
    """Counts (P,), centres (P, 3), unit mean normals (P, 3) and mean sizes (P,) of the
    destination sets.

    Args:
        dst_pair: (Nd,) set of each destination particle (-1: none), each < n_sets.
        stacked: (Nd, 7) positions, normals, sizes side by side.
        n_sets: P.
    """
    lab = np.ascontiguousarray(dst_pair, dtype=np.int64)
    if lab.shape[0] != stacked.shape[0] or (lab.size and int(lab.max()) >= n_sets):
        raise ValidationError(f"destination_sets: {lab.shape[0]} labels below {n_sets} sets "
                              f"expected for {stacked.shape[0]} rows")
    return _destination_sets(lab, np.ascontiguousarray(stacked, dtype=np.float64), int(n_sets))


@njit(cache=True)
def largest_move(a, b):
    """sqrt of the largest (dx^2 + dy^2) + dz^2 over the rows of a, b (N, 3); 0 for none."""
    return math.sqrt(max_displacement2(a, b))


@njit(cache=True)
def _clearance_test(pts, b, c, x, y, z, preach_c, blocked):
    """Candidate b (not c itself) within the clearance preach_c[b] + preach_c[c] of the
    accepted candidate c at (x, y, z) is blocked."""
    if b == c:
        return
    dx = pts[b, 0] - x
    dy = pts[b, 1] - y
    dz = pts[b, 2] - z
    lim = preach_c[b] + preach_c[c]
    if dx * dx + dy * dy + dz * dz < lim * lim:
        blocked[b] = True


@njit(cache=True)
def _slot_test(pos, e, c, x, y, z, reach_c, preach_c, reach_k, preach_k, blocked, crowd):
    """Particle e against candidate c at (x, y, z): blocks it within reach_c[e] + preach_c[c],
    crowds it within reach_k[e] + preach_k[c] (the free-slot and crowding tests)."""
    dx = pos[e, 0] - x
    dy = pos[e, 1] - y
    dz = pos[e, 2] - z
    d2 = dx * dx + dy * dy + dz * dz
    lim = reach_c[e] + preach_c[c]
    if d2 < lim * lim:
        blocked[c] = True
    lim = reach_k[e] + preach_k[c]
    if d2 < lim * lim:
        crowd[c] += 1


@njit(cache=True)
def _slots(pos, reach_c, reach_k, pts, preach_c, preach_k, order, h, max_crowd):
    """``growth.free_slots`` then ``growth.crowding`` <= max_crowd, by queries of the
    candidates against one cell table of the particles (and one of the candidates)
    instead of two neighbour lists over both: (K,) bool.

    reach_c / preach_c: the particles' / candidates' half reach at the clearance,
    reach_k / preach_k at the crowding reach (``graph._reach``); h: a cell edge at least
    the widest pair reach, so every pair lies in adjacent cells. The pair test is
    ``neighbor_pairs``' (d^2 < (reach_a + reach_b)^2, the same float operations), so the
    pairs, and with them the accepted candidates, are the same.
    """
    n = pos.shape[0]
    k = pts.shape[0]
    nb = 16
    while nb < 2 * max(n, 1):
        nb *= 2
    cells, start, table = build_cell_table(pos, h, nb)
    use = np.ones(n, dtype=np.bool_)
    buf = np.empty(n, dtype=np.int64)
    mask = np.int64(nb - 1)
    blocked = np.zeros(k, dtype=np.bool_)
    crowd = np.zeros(k, dtype=np.int64)
    for c in range(k):
        x, y, z = pts[c, 0], pts[c, 1], pts[c, 2]
        m = cell_candidates(np.int64(np.floor(x / h)), np.int64(np.floor(y / h)),
                            np.int64(np.floor(z / h)), 1, cells, start, table, mask, use, buf)
        for t in range(m):
            _slot_test(pos, buf[t], c, x, y, z, reach_c, preach_c, reach_k, preach_k, blocked, crowd)
            if blocked[c]:
                break   # a blocked candidate's crowd is never read
    kb = 16
    while kb < 2 * max(k, 1):
        kb *= 2
    pcells, pstart, ptable = build_cell_table(pts, h, kb)
    puse = np.ones(k, dtype=np.bool_)
    pbuf = np.empty(k, dtype=np.int64)
    pmask = np.int64(kb - 1)
    ok = np.zeros(k, dtype=np.bool_)
    for q in range(order.shape[0]):
        c = order[q]
        if blocked[c]:
            continue
        ok[c] = crowd[c] <= max_crowd
        # accepted (free): the candidates within the clearance of it are not
        x, y, z = pts[c, 0], pts[c, 1], pts[c, 2]
        m = cell_candidates(pcells[c, 0], pcells[c, 1], pcells[c, 2], 1, pcells, pstart,
                            ptable, pmask, puse, pbuf)
        for t in range(m):
            _clearance_test(pts, pbuf[t], c, x, y, z, preach_c, blocked)
    return ok


@njit(cache=True)
def _dense_cells(pts, lo, h, nx, ny, nz):
    """(cells (N, 3) int64, perm (N,), start (nx ny nz + 1,)): each point's cell of the
    dense grid lo + h (ix, iy, iz) (clamped to it) and the points sorted by cell id
    ix + nx (iy + ny iz), stably: cell c's points are perm[start[c]:start[c + 1]]."""
    n = pts.shape[0]
    dims = (nx, ny, nz)
    cells = np.empty((n, 3), dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        for a in range(3):
            f = np.floor((pts[i, a] - lo[a]) / h)
            cells[i, a] = 0 if f < 0 else (dims[a] - 1 if f > dims[a] - 1 else np.int64(f))
        key[i] = cells[i, 0] + nx * (cells[i, 1] + ny * cells[i, 2])
    perm, start = _counting_sort(key, nx * ny * nz)
    return cells, perm, start


@njit(cache=True)
def _dense_scan(c, qcell, nx, ny, nz, perm, start, particles, pos, pts, reach_c, preach_c,
                reach_k, preach_k, blocked, crowd):
    """Candidate c against the points of its 27 dense cells (``perm`` / ``start`` of the
    particles' or the candidates' grid): with ``particles``, ``_slot_test`` up to the first
    particle that blocks c (a blocked candidate's crowd is never read); else
    ``_clearance_test``, blocking the candidates within the clearance of c."""
    x, y, z = pts[c, 0], pts[c, 1], pts[c, 2]
    cx, cy, cz = qcell[c, 0], qcell[c, 1], qcell[c, 2]
    xlo, xhi = max(cx - 1, 0), min(cx + 1, nx - 1)
    for iz in range(max(cz - 1, 0), min(cz + 1, nz - 1) + 1):
        for iy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            row = nx * (iy + ny * iz)
            for t in range(start[row + xlo], start[row + xhi + 1]):
                if particles:
                    _slot_test(pos, perm[t], c, x, y, z, reach_c, preach_c, reach_k, preach_k,
                               blocked, crowd)
                    if blocked[c]:
                        return
                else:
                    _clearance_test(pts, perm[t], c, x, y, z, preach_c, blocked)


@njit(cache=True)
def _dense_slots(pos, reach_c, reach_k, pts, preach_c, preach_k, order, h, max_crowd, lo,
                 nx, ny, nz):
    """``_slots`` on one dense grid of edge h over particles and candidates (each query a
    few contiguous runs of cell-sorted points, no hashing): the same tests on every pair
    within reach, whose outcomes (any, counts) do not depend on the order pairs are met
    in, so the same (K,) bool."""
    k = pts.shape[0]
    pcell, pperm, pstart = _dense_cells(pos, lo, h, nx, ny, nz)
    qcell, qperm, qstart = _dense_cells(pts, lo, h, nx, ny, nz)
    blocked = np.zeros(k, dtype=np.bool_)
    crowd = np.zeros(k, dtype=np.int64)
    for c in range(k):
        _dense_scan(c, qcell, nx, ny, nz, pperm, pstart, True, pos, pts, reach_c, preach_c,
                    reach_k, preach_k, blocked, crowd)
    ok = np.zeros(k, dtype=np.bool_)
    for q in range(order.shape[0]):
        c = order[q]
        if blocked[c]:
            continue
        ok[c] = crowd[c] <= max_crowd
        # accepted (free): the candidates within the clearance of it are not
        _dense_scan(c, qcell, nx, ny, nz, qperm, qstart, False, pos, pts, reach_c, preach_c,
                    reach_k, preach_k, blocked, crowd)
    return ok


def open_slots(positions: np.ndarray, sizes: np.ndarray, points: np.ndarray,
               point_sizes: np.ndarray, clearance: float, order: np.ndarray,
               crowd_reach: float, max_crowd: int) -> np.ndarray:
    """(K,) bool: the candidates ``growth.free_slots`` accepts (in ``order``) that
    ``growth.crowding`` finds with at most ``max_crowd`` particles within crowd_reach.

    Args:
        positions: (N, 3) the particles; sizes: (N,).
        points: (K, 3) candidate centres; point_sizes: (K,).
        clearance: no particle, and no candidate accepted before, within
            clearance x r(s_a, s_b).
        order: (K,) int the order candidates claim their slot in.
        crowd_reach: multiple of r(s_a, s_b) the crowding counts within.
        max_crowd: most particles allowed within it.
    """

    k = points.shape[0]
    if k == 0:
        return np.zeros(0, dtype=bool)
    return _open_slots(np.ascontiguousarray(positions, dtype=np.float64),
                       np.ascontiguousarray(sizes, dtype=np.float64),
                       np.ascontiguousarray(points, dtype=np.float64),
                       np.ascontiguousarray(point_sizes, dtype=np.float64),
                       float(clearance) * R11, float(crowd_reach) * R11,
                       np.ascontiguousarray(order, dtype=np.int64), int(max_crowd))


@njit(cache=True)
def _open_slots(pos, sz, pts, psz, clear, crowd_r, order, max_crowd):
    """``open_slots`` in one compiled call: the half reaches as ``graph._reach`` computes
    them (0.5 (link_r R11 s + 0), link_r R11 given), the cell edge, and a dense grid
    over the box of particles and candidates where one fits (else ``_slots``' hashed
    table)."""
    n, k = pos.shape[0], pts.shape[0]
    rc, rk = np.empty(n), np.empty(n)
    prc, prk = np.empty(k), np.empty(k)
    widest = -np.inf
    for i in range(n):
        rc[i] = 0.5 * (clear * sz[i] + 0.0)
        rk[i] = 0.5 * (crowd_r * sz[i] + 0.0)
        widest = max(widest, rc[i], rk[i])
    lo = pts[0].copy()
    hi = pts[0].copy()
    for c in range(k):
        prc[c] = 0.5 * (clear * psz[c] + 0.0)
        prk[c] = 0.5 * (crowd_r * psz[c] + 0.0)
        widest = max(widest, prc[c], prk[c])
        for a in range(3):
            lo[a] = min(lo[a], pts[c, a])
            hi[a] = max(hi[a], pts[c, a])
    for i in range(n):
        for a in range(3):
            lo[a] = min(lo[a], pos[i, a])
            hi[a] = max(hi[a], pos[i, a])
    h = 2.0 * widest
    nx = np.floor((hi[0] - lo[0]) / h) + 1.0
    ny = np.floor((hi[1] - lo[1]) / h) + 1.0
    nz = np.floor((hi[2] - lo[2]) / h) + 1.0
    if np.isfinite(nx * ny * nz) and nx * ny * nz <= max(8.0 * (n + k), 65536.0):
        return _dense_slots(pos, rc, rk, pts, prc, prk, order, h, max_crowd, lo,
                            np.int64(nx), np.int64(ny), np.int64(nz))
    return _slots(pos, rc, rk, pts, prc, prk, order, h, max_crowd)



@njit(cache=True)
def _lacking(pairs, keep, pair_of, deficit):
    """Rows of ``pairs`` marked in ``keep`` whose sets lack a particle, with that lack.

    A pair's lack is the larger deficit of its two ends' sets (-inf for an end in no
    set) and its target the set with it (the first end's on a tie), as the numpy form
    ``np.maximum(da, db)``, ``np.where(da >= db, pa, pb)``; rows with lack < 1 are
    dropped. Returns (rows (K,) int64, lack (K,), target (K,) int64), in pair order.
    """
    m = pairs.shape[0]
    rows = np.empty(m, dtype=np.int64)
    lack = np.empty(m)
    target = np.empty(m, dtype=np.int64)
    k = 0
    for q in range(m):
        if not keep[q]:
            continue
        pa = pair_of[pairs[q, 0]]
        pb = pair_of[pairs[q, 1]]
        da = deficit[pa] if pa >= 0 else -np.inf
        db = deficit[pb] if pb >= 0 else -np.inf
        most = da if da >= db else db
        if most < 1.0:
            continue
        rows[k] = q
        lack[k] = most
        target[k] = pa if da >= db else pb
        k += 1
    return rows[:k], lack[:k], target[:k]


def lacking_candidates(pairs: np.ndarray, keep: np.ndarray, pair_of: np.ndarray,
                       deficit: np.ndarray):
    """(rows (K,), lack (K,), target set (K,)) of the kept pairs whose sets lack at
    least one source particle (``_lacking``).

    Args:
        pairs: (M, 2) int64 particle pairs.
        keep: (M,) bool pairs still in the running.
        pair_of: (N,) set of each particle (-1: none).
        deficit: (P,) float destination minus source particles of each set.
    """
    if pairs.shape[0] != keep.shape[0]:
        raise ValidationError(f"lacking_candidates: {pairs.shape[0]} pairs, {keep.shape[0]} flags")
    return _lacking(np.ascontiguousarray(pairs, dtype=np.int64), np.ascontiguousarray(keep),
                    np.ascontiguousarray(pair_of, dtype=np.int64),
                    np.ascontiguousarray(deficit, dtype=np.float64))


def quantile_linear(values: np.ndarray, q: float) -> float:
    """``float(np.quantile(values, q))`` (the default linear method) from the two order
    statistics around q (N - 1) (one ``np.partition``) and numpy's interpolation, the
    same float operations (its virtual index (n - 1) q and ``_lerp``, which
    interpolates from the upper value when the weight is 0.5 or more), for 1-D
    finite ``values`` (N > 0) and 0 <= q <= 1.
    """
    n = values.shape[0]
    if n == 0 or not 0.0 <= q <= 1.0:
        raise ValidationError(f"quantile_linear: need values and 0 <= q <= 1, got {n}, {q}")
    v = (n - 1) * q
    if v >= n - 1:
        return float(np.max(values))
    if v < 0:
        return float(np.min(values))
    prev = math.floor(v)
    k = int(prev)
    part = np.partition(values, (k, k + 1))
    a, b = part[k], part[k + 1]
    t = v - prev
    diff = b - a
    return float(b - diff * (1 - t)) if t >= 0.5 else float(a + diff * t)


@njit(cache=True)
def _sheet_pairs(pos, reach, nrm, pairs, margin):
    """(keep (M,) bool, unsure (U,) int64): rows of pairs within reach_a + reach_b by
    ``neighbor_pairs``' test whose normals' dot is at least ``margin`` (kept), and those
    within reach whose dot lies within the margin of 0 (for numpy's exact test)."""
    m = pairs.shape[0]
    keep = np.zeros(m, dtype=np.bool_)
    unsure = np.empty(m, dtype=np.int64)
    u = 0
    for q in range(m):
        i, j = pairs[q, 0], pairs[q, 1]
        if not _close(pos, i, j, reach[i] + reach[j]):
            continue
        d = nrm[i, 0] * nrm[j, 0] + nrm[i, 1] * nrm[j, 1] + nrm[i, 2] * nrm[j, 2]
        if d >= margin:
            keep[q] = True
        elif d > -margin:
            unsure[u] = q
            u += 1
    return keep, unsure[:u]


def same_sheet_pairs(positions: np.ndarray, sizes: np.ndarray, normals: np.ndarray,
                     pairs: np.ndarray, link_r: float) -> np.ndarray:
    """The rows of ``pairs`` (M, 2) within link_r x r(s_a, s_b) whose normals do not
    oppose (n_a . n_b >= 0): ``graph.filter_pairs`` and then ``csr_from_pairs``' normal
    test, in one pass (the dot by numpy's einsum where it lies within 1e-9 of 0, so
    the set is the same). ``pairs`` must hold every pair within link_r."""

    if pairs.shape[0] == 0:
        return pairs
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    keep, unsure = _sheet_pairs(np.ascontiguousarray(positions, dtype=np.float64),
                                _reach(sizes, link_r), nrm, np.ascontiguousarray(pairs), 1e-9)
    if unsure.size:
        pu = pairs[unsure]
        keep[unsure[np.einsum("ij,ij->i", nrm[pu[:, 0]], nrm[pu[:, 1]]) >= 0.0]] = True
    return np.compress(keep, pairs, axis=0)   # (pairs[keep], several times faster)


@njit(cache=True)
def _nearest_scan(pos, pts):
    """(distance (K,), index (K,), tie): each point's nearest particle by a scan of all,
    the squared distance summed ((0 + d0^2) + d1^2) + d2^2 as scipy's ``cKDTree`` sums
    it, then sqrt; tie: some point's nearest distance is shared (the tree's pick among
    equals is its own)."""
    k = pts.shape[0]
    dist = np.empty(k)
    idx = np.empty(k, dtype=np.int64)
    tie = False
    for c in range(k):
        best = np.inf
        bi = -1
        shared = False
        x, y, z = pts[c, 0], pts[c, 1], pts[c, 2]
        for i in range(pos.shape[0]):
            dx = x - pos[i, 0]
            dy = y - pos[i, 1]
            dz = z - pos[i, 2]
            d = dx * dx + dy * dy + dz * dz
            if d < best:
                best = d
                bi = i
                shared = False
            elif d == best:
                shared = True
        tie |= shared
        dist[c] = math.sqrt(best)
        idx[c] = bi
    return dist, idx, tie


NEAREST_SCAN_WORK = 300_000
"""Largest points x particles a nearest query scans (above it, or on a tie, a KD tree)."""


def nearest(positions: np.ndarray, points: np.ndarray):
    """``cKDTree(positions).query(points)``: (distance (K,), index (K,)) of each point's
    nearest particle, the same values; a few points (the morph's balance and adoption
    queries) are scanned against every particle instead of building a tree.

    Args:
        positions: (N, 3) particles, N > 0; points: (K, 3) query points.
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if pos.shape[0] == 0:
        raise ValidationError("nearest: no particles to query")
    if pts.shape[0] * pos.shape[0] <= NEAREST_SCAN_WORK:
        d, i, tie = _nearest_scan(pos, pts)
        if not tie:
            return d, i
    from scipy.spatial import cKDTree

    # (the queries are independent: the same answers on every thread count; the
    # adoption's thousands of places far from a spreading sheet made this 18 % of a
    # 1 mm morph's time on one thread)
    return cKDTree(pos).query(pts, workers=query_workers(pts.shape[0]))
