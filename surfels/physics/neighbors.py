"""Neighbor search: a uniform spatial hash over cells, correct for mixed sizes (thesis §5.5).

Two particles a, b are neighbors when |p_a - p_b| < cutoff * r(s_a, s_b) (+ skin for
the stored list). Each particle is hashed into the cell holding its center; the cell
edge h is the interaction range of the two smallest particles, and particle a scans
every cell within R_a + R_max, where R_a = cutoff * rad-range of a. So a size-1
particle finds its size-10 neighbor (the failure of the KD tree in §5.4.1), and the
work is O(N) while sizes stay within a bounded ratio.

The hash (thesis EQ 34 uses Knuth's multiplicative hash on 3x + 113y + 2311z; we use
a 64-bit multiplicative mix of the three cell coordinates) only chooses a bucket;
cells are compared exactly, so collisions cost time, never correctness.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import ValidationError
from ..system import R11

_PRIME_X = np.int64(73856093)
_PRIME_Y = np.int64(19349663)
_PRIME_Z = np.int64(83492791)


@njit(cache=True, inline="always")
def _bucket(cx, cy, cz, mask):
    h = (cx * _PRIME_X) ^ (cy * _PRIME_Y) ^ (cz * _PRIME_Z)
    return h & mask


@njit(cache=True)
def _build_table(pos, h, nbuckets):
    """Counting sort of particles by the bucket of their cell.

    Returns:
        cells (N,3) int64 cell coordinates, start (B+1,) bucket offsets, order (N,) particle
        indices grouped by bucket.
    """
    n = pos.shape[0]
    mask = np.int64(nbuckets - 1)
    cells = np.empty((n, 3), dtype=np.int64)
    bucket_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(nbuckets + 1, dtype=np.int64)
    for i in range(n):
        cx = np.int64(np.floor(pos[i, 0] / h))
        cy = np.int64(np.floor(pos[i, 1] / h))
        cz = np.int64(np.floor(pos[i, 2] / h))
        cells[i, 0] = cx
        cells[i, 1] = cy
        cells[i, 2] = cz
        b = _bucket(cx, cy, cz, mask)
        bucket_of[i] = b
        counts[b + 1] += 1
    for b in range(nbuckets):
        counts[b + 1] += counts[b]
    fill = counts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        b = bucket_of[i]
        order[fill[b]] = i
        fill[b] += 1
    return cells, counts, order


@njit(cache=True)
def _scan(i, pos, reach, cells, start, order, h, mask, rmax, out, write):
    """Visit particle i's candidates j > i; count them, or write them from out[0]."""
    ri = reach[i]
    span = np.int64(np.ceil((ri + rmax) / h))
    cx, cy, cz = cells[i, 0], cells[i, 1], cells[i, 2]
    xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
    count = 0
    for dx in range(-span, span + 1):
        for dy in range(-span, span + 1):
            for dz in range(-span, span + 1):
                qx, qy, qz = cx + dx, cy + dy, cz + dz
                b = _bucket(qx, qy, qz, mask)
                for t in range(start[b], start[b + 1]):
                    j = order[t]
                    if j <= i:
                        continue
                    if cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    ex = pos[j, 0] - xi
                    ey = pos[j, 1] - yi
                    ez = pos[j, 2] - zi
                    lim = ri + reach[j]
                    if ex * ex + ey * ey + ez * ez < lim * lim:
                        if write:
                            out[count] = j
                        count += 1
    return count


@njit(cache=True, parallel=True)
def _csr_pairs(pos, reach, h, nbuckets):
    """Half neighbor list in CSR form: for each i, the j > i with |p_i - p_j| < reach_i + reach_j."""
    n = pos.shape[0]
    cells, start, order = _build_table(pos, h, nbuckets)
    mask = np.int64(nbuckets - 1)
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, reach[i])
    counts = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(1, dtype=np.int64)
    for i in prange(n):
        counts[i + 1] = _scan(i, pos, reach, cells, start, order, h, mask, rmax, dummy, False)
    for i in range(n):
        counts[i + 1] += counts[i]
    nbr = np.empty(counts[n], dtype=np.int64)
    for i in prange(n):
        _scan(i, pos, reach, cells, start, order, h, mask, rmax, nbr[counts[i]:counts[i + 1]], True)
    return counts, nbr


def _validate(positions, sizes):
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValidationError(f"positions must have shape (N, 3), got {pos.shape}")
    if sizes is None:
        sz = np.ones(pos.shape[0])
    else:
        sz = np.ascontiguousarray(np.broadcast_to(np.asarray(sizes, dtype=np.float64),
                                                  (pos.shape[0],)))
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(sz))):
        raise ValidationError("positions and sizes must be finite")
    if np.any(sz <= 0):
        raise ValidationError("sizes must be > 0")
    return pos, sz


def half_list(positions, sizes, cutoff: float, skin: float = 0.0):
    """Half neighbor list in CSR form.

    Args:
        positions: (N, 3) centers.
        sizes: (N,) sizes.
        cutoff: neighbors within cutoff * r(s_a, s_b) ...
        skin: ... plus this absolute distance.

    Returns:
        (offsets (N+1,), neighbors (M,)) int64: the neighbors j > i of particle i are
        ``neighbors[offsets[i]:offsets[i+1]]``.
    """
    pos, sz = _validate(positions, sizes)
    n = pos.shape[0]
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if not (np.isfinite(cutoff) and cutoff > 0) or not (np.isfinite(skin) and skin >= 0):
        raise ValidationError(f"cutoff must be > 0 and skin >= 0, got {cutoff}, {skin}")
    # reach_a + reach_b = cutoff * r11 * (s_a + s_b) / 2 + skin
    reach = 0.5 * (cutoff * R11 * sz + skin)
    h = 2.0 * reach.min()
    nbuckets = 1 << max(4, int(np.ceil(np.log2(2 * n))))
    return _csr_pairs(pos, reach, h, nbuckets)


def neighbor_pairs(positions, sizes=None, cutoff: float = 3.0) -> np.ndarray:
    """Unique neighbor pairs within cutoff * r(s_i, s_j).

    Args:
        positions: (N, 3) particle centers.
        sizes: (N,) particle sizes (default 1).
        cutoff: multiple of the natural spacing r(s_i, s_j) = r(1,1)(s_i + s_j)/2.

    Returns:
        (M, 2) int64 array of pairs (i, j), i < j, sorted by i then by search order.
    """
    offsets, nbr = half_list(positions, sizes, cutoff, 0.0)
    i = np.repeat(np.arange(len(offsets) - 1, dtype=np.int64), np.diff(offsets))
    return np.stack([i, nbr], axis=1)


class NeighborList:
    """A half neighbor list with a skin, rebuilt only when needed.

    ``update(positions, sizes)`` rebuilds when the particle count or sizes changed, or
    some particle moved more than skin/2 since the last build (then no pair can have
    come within the cutoff unseen).

    Attributes:
        offsets, neighbors: the CSR half list (see ``half_list``).
        builds: how many times it was rebuilt.
    """

    def __init__(self, cutoff: float, skin: float):
        self.cutoff = float(cutoff)
        self.skin = float(skin)
        self.offsets = np.zeros(1, dtype=np.int64)
        self.neighbors = np.zeros(0, dtype=np.int64)
        self._ref = np.zeros((0, 3))
        self._sizes = np.zeros(0)
        self.builds = 0

    def invalidate(self) -> None:
        """Force a rebuild at the next update."""
        self._ref = np.zeros((0, 3))

    def update(self, positions: np.ndarray, sizes: np.ndarray) -> bool:
        """Rebuild if needed; return True when it did."""
        if (positions.shape == self._ref.shape and np.array_equal(sizes, self._sizes)
                and _max_disp2(positions, self._ref) <= (0.5 * self.skin) ** 2):
            return False
        self.offsets, self.neighbors = half_list(positions, sizes, self.cutoff, self.skin)
        self._ref = positions.copy()
        self._sizes = sizes.copy()
        self.builds += 1
        return True


@njit(cache=True)
def _max_disp2(a, b):
    m = 0.0
    for i in range(a.shape[0]):
        dx = a[i, 0] - b[i, 0]
        dy = a[i, 1] - b[i, 1]
        dz = a[i, 2] - b[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d > m:
            m = d
    return m
