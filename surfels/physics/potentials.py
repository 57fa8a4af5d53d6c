"""Pair potentials of oriented particles and their analytic forces (thesis §5.1–5.3).

For a pair (i, j) with r = p_j - p_i, d = |r|, k = (s_i + s_j) / 2:

    E_ij = c_LJ (phi_LJ(d) - phi_LJ(rc))                        Lennard-Jones, EQ 31
         + c_P ((n_i . r)^2 + (n_j . r)^2) psi                   co-planarity,  EQ 8
         + c_N |n_i - n_j|^2 psi                                  co-normality,  EQ 9
         + c_C ((n_i + n_j) . r)^2 psi                            co-circularity, EQ 10

    phi_LJ(d) = B (k/d)^n - A (k/d)^m,  psi = exp(-(d/k)^2 / (2 sigma^2))  (EQ 33)

E = sum over unordered pairs with d < rc = cutoff * r(1,1) * k. This is half the
thesis' ordered double sum (EQ 13); co-planarity there counts (n_i . r)^2 from i's
side and (n_j . r)^2 from j's, which is why both appear here. phi_LJ is shifted by its
value at rc (the same for every k) so that E is continuous at the cutoff. The
orientation terms act only when both particles are oriented.

Forces are the negative gradients (EQ 15–22): on positions F_i = dE/dr, F_j = -dE/dr,
and on normals -dE/dn_i, -dE/dn_j. Each pair's positional force is clamped to
``force_cap`` in magnitude (§5.1), so very close pairs cannot catapult; the clamp is
the only place where forces differ from -grad E (it engages below about 0.83 r(1,1) for
the default constants). The kernel also counts, per particle, the pairs whose force it
clamped (column 6 of the force rows, summed by ``chunk_sum``), so ``Simulation`` can report how
many particles the guard held back in a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from .._jit import twin
from ..params import Params
from ..system import R11, ParticleSystem
from .neighbors import sorted_half_list
from .schedule import dynamic_chunks

# indices into the coefficient vector the kernels take
(_C_LJ, _C_P, _C_N, _C_C, _A, _B, _N, _M, _INV2S2, _CAP, _CUT, _SHIFT, _FAST, _NSQ,
 _MIXED) = range(15)

# psi = exp(y), y in [-Y, 0] with Y = (cutoff r(1,1))^2 / (2 sigma^2) inside the cutoff,
# is evaluated as p(y / 2^n)^(2^n): p the Taylor polynomial of degree 12 and n the least
# number of squarings with Y / 2^n <= 1/2, where the truncation error is below 2e-14 before
# squaring. libm's exp is a call that stops the loop from being vectorized; this is not.
_EXP_REDUCED = 0.5


def coefficients(params: Params) -> np.ndarray:
    """Pack Params into the (15,) float64 vector the kernels read (the last entry is 1 for
    the mixed-precision kernel: ``precision="mixed"`` with the 12-6 exponents, which
    other exponents do not have, so they run in double)."""
    rc = params.cutoff * R11
    shift = params.lj_b * rc ** -params.lj_n - params.lj_a * rc ** -params.lj_m
    fast = 1.0 if (params.lj_n == 12.0 and params.lj_m == 6.0) else 0.0
    inv2s2 = 0.5 / params.sigma ** 2
    nsq = max(0, math.ceil(math.log2(rc * rc * inv2s2 / _EXP_REDUCED)))
    return np.array([params.c_lj, params.c_p, params.c_n, params.c_c, params.lj_a, params.lj_b,
                     params.lj_n, params.lj_m, inv2s2, params.force_cap,
                     params.cutoff * R11, shift, fast, nsq,
                     1.0 if (fast and params.precision == "mixed") else 0.0], dtype=np.float64)


# The pair kernel works on blocks of _BLOCK pairs: it gathers what each pair needs into
# a scratch array, evaluates all pairs of the block in branch-free loops that LLVM turns
# into SIMD code (pairs beyond the cutoff get weight 0 instead of a branch), and then
# scatters the block's forces. The scratch is one flat array with one row of _BLOCK
# values per quantity, so every loop reads and writes at constant offsets from a single
# base pointer and needs no run-time aliasing checks. The particle and force rows are indexed with
# unsigned integers, for which numba emits no negative-index wraparound test (the test
# on every neighbor's row cost 8 % of the kernel at 100k particles).
_BLOCK = 128
(_RX, _RY, _RZ, _NIX, _NIY, _NIZ, _NJX, _NJY, _NJZ, _K, _OR, _D2, _W, _PSI, _TN, _TM,
 _GX, _GY, _GZ, _HX, _HY, _HZ, _LX, _LY, _LZ, _E, _IK2, _ID2) = (q * _BLOCK for q in range(28))
_ROWS = 28


@njit(cache=True, inline="always")
def _add_row(fg, a, fx, fy, fz, gx, gy, gz, nc):
    """Add a particle's summed position (f) and normal (g) forces and its count of
    clamped pairs (nc) to its buffer row."""
    fg[a, 0] += fx
    fg[a, 1] += fy
    fg[a, 2] += fz
    fg[a, 3] += gx
    fg[a, 4] += gy
    fg[a, 5] += gz
    fg[a, 6] += nc


def _make_accumulate(ft, clamp: bool):
    """The pair kernel with its block arithmetic in ``ft``: np.float64 for "double",
    np.float32 with ``clamp`` for "mixed" (``Params.precision``), whose force rows, energy
    and integration stay float64.

    One source for both, so the double kernel does what it did before the switch,
    operation for operation (ft(1.0) is the literal 1.0 there). ``clamp`` keeps float32
    finite on squeezed pairs (``_MIXED_X_MAX``) and takes the force cap's |g|^2 in float64.
    """

    # mixed lets LLVM contract a * b + c into fused multiply-adds (deterministic on one
    # machine, though not across CPUs with and without FMA); double keeps IEEE's order
    options = dict(cache=True, error_model="numpy")
    if clamp:
        options["fastmath"] = {"contract"}

    @twin(size=lambda pk, *_: pk.shape[0], **options)
    def _accumulate(pk, offsets, nbr, c, bounds, lo, base, rows, ebuf):
        """Sum pair energies and forces into per-chunk rows.

        pk (N, 8) holds one particle per row (``_pack``). Chunk t owns the pairs of particles
        bounds[t]..bounds[t+1] and writes only its own rows: the force on slot q goes to
        rows[base[t] + q - lo[t]] (columns 0-2 on the position, 3-5 on the normal), and
        its energy to ebuf[t]; so no two threads write the same memory, and the sums do not
        depend on which thread ran which chunk. Called with a parallel chunk size of 1
        (``packed_force_buffers``), threads take chunks as they finish the last one, so a
        thread slowed by other work on its core holds up no other.
        See the module docstring for the energy; the gradients are written out
        term by term below.
        """
        nchunks = bounds.shape[0] - 1
        c_lj, cp, cn, ccw = c[_C_LJ], c[_C_P], c[_C_N], c[_C_C]
        lj_a, lj_b, lj_n, lj_m = c[_A], c[_B], c[_N], c[_M]
        inv2s2, cap, cut, shift, fast = c[_INV2S2], c[_CAP], c[_CUT], c[_SHIFT], c[_FAST] == 1.0
        nsq = np.int64(c[_NSQ])
        cut2 = ft(cut * cut)
        cap2 = cap * cap
        yscale = ft(-inv2s2 * 0.5 ** nsq)
        c_lj, cp, cn, ccw = ft(c_lj), ft(cp), ft(cn), ft(ccw)
        lj_a, lj_b, lj_n, lj_m = ft(lj_a), ft(lj_b), ft(lj_n), ft(lj_m)
        inv2s2, shift = ft(inv2s2), ft(shift)
        for t in prange(nchunks):
            off = base[t] - lo[t]
            for r in range(base[t], base[t + 1]):
                for a in range(7):
                    rows[r, a] = 0.0
            S = np.empty(_ROWS * _BLOCK, dtype=ft)
            ii = np.empty(_BLOCK, dtype=np.int64)
            jj = np.empty(_BLOCK, dtype=np.int64)
            e = 0.0
            i = bounds[t]
            s0 = offsets[i]
            end = offsets[bounds[t + 1]]
            row_end = s0  # loads particle i's data at the first pair
            xi = yi = zi = nix = niy = niz = si = oi = 0.0
            while s0 < end:
                m = min(_BLOCK, end - s0)
                for u in range(m):  # gather
                    if s0 + u >= row_end:  # the pairs of the next particle(s) begin
                        while offsets[i + 1] <= s0 + u:
                            i += 1
                        row_end = offsets[i + 1]
                        xi, yi, zi = pk[i, 0], pk[i, 1], pk[i, 2]
                        nix, niy, niz = pk[i, 3], pk[i, 4], pk[i, 5]
                        si, oi = pk[i, 6], pk[i, 7]
                    j = np.uint32(nbr[np.uint64(s0 + u)])  # unsigned: no wraparound test
                    ii[u] = i
                    jj[u] = j
                    S[_RX + u] = pk[j, 0] - xi
                    S[_RY + u] = pk[j, 1] - yi
                    S[_RZ + u] = pk[j, 2] - zi
                    S[_NIX + u] = nix
                    S[_NIY + u] = niy
                    S[_NIZ + u] = niz
                    S[_NJX + u] = pk[j, 3]
                    S[_NJY + u] = pk[j, 4]
                    S[_NJZ + u] = pk[j, 5]
                    S[_K + u] = 0.5 * (si + pk[j, 6])
                    S[_OR + u] = oi * pk[j, 7]
                for u in range(m):  # cutoff weight, and y / 2^nsq for psi = exp(y)
                    rx, ry, rz = S[_RX + u], S[_RY + u], S[_RZ + u]
                    d2 = rx * rx + ry * ry + rz * rz
                    k2 = S[_K + u] * S[_K + u]
                    inside = (d2 < cut2 * k2) & (d2 > ft(0.0))
                    d2 = d2 if inside else k2  # a harmless stand-in where the weight is 0
                    S[_D2 + u] = d2
                    S[_W + u] = ft(1.0) if inside else ft(0.0)
                    ik2 = ft(1.0) / k2
                    S[_IK2 + u] = ik2
                    y = d2 * ik2 * yscale
                    if clamp:  # float32: degree 8 is exact to 2e-7 after the squarings
                        S[_PSI + u] = ft(1.0) + y * (ft(1.0) + y * (ft(1 / 2) + y * (ft(1 / 6) + y * (
                            ft(1 / 24) + y * (ft(1 / 120) + y * (ft(1 / 720) + y * (
                                ft(1 / 5040) + y * ft(1 / 40320))))))))
                    else:
                        S[_PSI + u] = ft(1.0) + y * (ft(1.0) + y * (ft(1 / 2) + y * (ft(1 / 6) + y * (
                            ft(1 / 24) + y * (ft(1 / 120) + y * (ft(1 / 720) + y * (ft(1 / 5040) + y * (
                                ft(1 / 40320) + y * (ft(1 / 362880) + y * (ft(1 / 3628800) + y * (
                                    ft(1 / 39916800) + y / ft(479001600))))))))))))
                for _ in range(nsq):
                    for u in range(m):
                        S[_PSI + u] *= S[_PSI + u]
                if fast:
                    for u in range(m):
                        inv_d2 = ft(1.0) / S[_D2 + u]
                        S[_ID2 + u] = inv_d2
                        x = S[_K + u] * S[_K + u] * inv_d2
                        if clamp:  # (k/d)^12 stays finite in float32: d < k / 10 counts as k / 10
                            x = min(x, ft(_MIXED_X_MAX))
                        tm = x * x * x
                        S[_TM + u] = tm
                        S[_TN + u] = tm * tm
                else:
                    for u in range(m):
                        S[_ID2 + u] = ft(1.0) / S[_D2 + u]
                        kd = S[_K + u] / math.sqrt(S[_D2 + u])
                        S[_TN + u] = kd ** lj_n
                        S[_TM + u] = kd ** lj_m
                for u in range(m):  # energy and forces of each pair
                    rx, ry, rz = S[_RX + u], S[_RY + u], S[_RZ + u]
                    w = S[_W + u]
                    tn, tm = S[_TN + u], S[_TM + u]
                    inv_d2 = S[_ID2 + u]
                    elj = c_lj * (lj_b * tn - lj_a * tm - shift)
                    g = c_lj * (-lj_n * lj_b * tn + lj_m * lj_a * tm) * inv_d2  # dE/dr = g r
                    psi = S[_PSI + u] * S[_OR + u]  # orientation terms only between oriented
                    q = inv2s2 * S[_IK2 + u]
                    dpsi = ft(-2.0) * q * psi  # dpsi/dr = dpsi * r
                    nix, niy, niz = S[_NIX + u], S[_NIY + u], S[_NIZ + u]
                    njx, njy, njz = S[_NJX + u], S[_NJY + u], S[_NJZ + u]
                    ai = nix * rx + niy * ry + niz * rz
                    aj = njx * rx + njy * ry + njz * rz
                    dnx, dny, dnz = nix - njx, niy - njy, niz - njz
                    snx, sny, snz = nix + njx, niy + njy, niz + njz
                    cc = snx * rx + sny * ry + snz * rz
                    eo = (cp * (ai * ai + aj * aj) + cn * (dnx * dnx + dny * dny + dnz * dnz)
                          + ccw * cc * cc)
                    wo = eo * dpsi
                    p2 = ft(2.0) * psi
                    gx = g * rx + p2 * (cp * (ai * nix + aj * njx) + ccw * cc * snx) + wo * rx
                    gy = g * ry + p2 * (cp * (ai * niy + aj * njy) + ccw * cc * sny) + wo * ry
                    gz = g * rz + p2 * (cp * (ai * niz + aj * njz) + ccw * cc * snz) + wo * rz
                    # the force cap: scale by cap / |g| where |g| > cap (1 elsewhere)
                    if clamp:  # |g|^2 in float64: a squeezed pair's exceeds float32's range
                        gx, gy, gz = np.float64(gx), np.float64(gy), np.float64(gz)
                    g2 = gx * gx + gy * gy + gz * gz
                    sc = w * cap / math.sqrt(max(g2, cap2))
                    S[_OR + u] = w if g2 > cap2 else ft(0.0)  # 1 for a clamped pair (psi is done)
                    S[_GX + u] = gx * sc
                    S[_GY + u] = gy * sc
                    S[_GZ + u] = gz * sc
                    # forces on the normals: -dE/dn_i, -dE/dn_j
                    ui = w * p2 * (cp * ai + ccw * cc)
                    uj = w * p2 * (cp * aj + ccw * cc)
                    vn = w * p2 * cn
                    S[_HX + u] = -(ui * rx + vn * dnx)
                    S[_HY + u] = -(ui * ry + vn * dny)
                    S[_HZ + u] = -(ui * rz + vn * dnz)
                    S[_LX + u] = vn * dnx - uj * rx
                    S[_LY + u] = vn * dny - uj * ry
                    S[_LZ + u] = vn * dnz - uj * rz
                    S[_E + u] = w * (elj + eo * psi)
                a = ii[0]
                fax = fay = faz = hax = hay = haz = nca = 0.0
                for u in range(m):  # scatter; particle i's sums stay in registers along its row
                    if ii[u] != a:
                        _add_row(rows, a + off, fax, fay, faz, hax, hay, haz, nca)
                        a = ii[u]
                        fax = fay = faz = hax = hay = haz = nca = 0.0
                    b = np.uint64(jj[u] + off)
                    fax += S[_GX + u]
                    fay += S[_GY + u]
                    faz += S[_GZ + u]
                    hax += S[_HX + u]
                    hay += S[_HY + u]
                    haz += S[_HZ + u]
                    rows[b, 0] -= S[_GX + u]
                    rows[b, 1] -= S[_GY + u]
                    rows[b, 2] -= S[_GZ + u]
                    rows[b, 3] += S[_LX + u]
                    rows[b, 4] += S[_LY + u]
                    rows[b, 5] += S[_LZ + u]
                    if S[_OR + u] != 0.0:  # a clamped pair (rare): adding 0.0 changes nothing
                        nca += S[_OR + u]
                        rows[b, 6] += S[_OR + u]
                    e += S[_E + u]
                _add_row(rows, a + off, fax, fay, faz, hax, hay, haz, nca)
                s0 += m
            ebuf[t] = e

    return _accumulate


_MIXED_X_MAX = 100.0
"""In the mixed kernel (k/d)^2 is at most this, so (k/d)^12 <= 1e12 and every float32
value stays finite for every valid Params. It changes only pairs closer than k / 10,
where the LJ force (about 8.7e17 c_lj lj_depth / k) is clamped to ``force_cap`` unless
that is larger."""
_accumulate = _make_accumulate(np.float64, False)
_accumulate_mixed = _make_accumulate(np.float32, True)


@njit(cache=True, inline="always")
def chunk_sum(rows, first, where, q):
    """Pair forces on slot q summed over the chunk rows that hold them (``ForceBuffers``):
    (fx, fy, fz) on the position, (gx, gy, gz) on the normal, and how many of its pairs
    had their force clamped to the cap."""
    fx = fy = fz = gx = gy = gz = nc = 0.0
    for k in range(first[q], first[q + 1]):
        r = where[k]
        fx += rows[r, 0]
        fy += rows[r, 1]
        fz += rows[r, 2]
        gx += rows[r, 3]
        gy += rows[r, 4]
        gz += rows[r, 5]
        nc += rows[r, 6]
    return fx, fy, fz, gx, gy, gz, nc


@twin(size=lambda rows, first, where, perm, f, g: f.shape[0], cache=True)
def _reduce(rows, first, where, perm, f, g):
    """f[perm[q]], g[perm[q]] = the pair forces on slot q (``chunk_sum``)."""
    for q in prange(f.shape[0]):
        i = perm[q]
        f[i, 0], f[i, 1], f[i, 2], g[i, 0], g[i, 1], g[i, 2], _ = chunk_sum(rows, first, where, q)


@twin(size=lambda offsets, nbr, bounds: offsets.shape[0] - 1, cache=True)
def _chunk_layout(offsets, nbr, bounds):
    """Where each chunk's force rows go: chunk t touches slots lo[t]..hi[t] (its own
    particles and their listed neighbors) and gets rows base[t]..base[t+1]; slot q's
    rows are where[first[q]:first[q+1]], in chunk order (a fixed summation order)."""
    n = offsets.shape[0] - 1
    nchunks = bounds.shape[0] - 1
    lo = np.empty(nchunks, dtype=np.int64)
    hi = np.empty(nchunks, dtype=np.int64)
    base = np.zeros(nchunks + 1, dtype=np.int64)
    first = np.zeros(n + 1, dtype=np.int64)
    for t in prange(nchunks):
        a, b = bounds[t], bounds[t + 1]
        lo_t, hi_t = a, b - 1
        for s in range(offsets[a], offsets[b]):
            lo_t = min(lo_t, np.int64(nbr[s]))
            hi_t = max(hi_t, np.int64(nbr[s]))
        lo[t], hi[t] = lo_t, hi_t
    for t in range(nchunks):
        base[t + 1] = base[t] + max(hi[t] - lo[t] + 1, 0)
        for q in range(lo[t], hi[t] + 1):
            first[q + 1] += 1
    for q in range(n):
        first[q + 1] += first[q]
    where = np.empty(first[n], dtype=np.int64)
    fill = first[:-1].copy()
    for t in range(nchunks):
        for q in range(lo[t], hi[t] + 1):
            where[fill[q]] = base[t] + q - lo[t]
            fill[q] += 1
    return lo, base, first, where


@twin(size=lambda perm, *_: perm.shape[0], cache=True)
def _pack(perm, pos, nrm, sz, ori, pk):
    """pk[q] = (x, y, z, nx, ny, nz, size, oriented as 0/1) of particle perm[q]: one
    64-byte row per particle, so the kernel touches one cache line per neighbor."""
    for q in prange(perm.shape[0]):
        i = perm[q]
        for a in range(3):
            pk[q, a] = pos[i, a]
            pk[q, 3 + a] = nrm[i, a]
        pk[q, 6] = sz[i]
        pk[q, 7] = 1.0 if ori[i] else 0.0


@dataclass
class ForceBuffers:
    """Pair forces as the kernel leaves them: per-chunk rows, summed by ``chunk_sum``.

    Attributes:
        rows: (R, 8) force rows (columns 0-2 on positions, 3-5 on normals, 6 the number
            of pairs whose force was clamped to ``force_cap``).
        first, where: slot q's force is the sum of rows[where[first[q]:first[q+1]]].
    """

    rows: np.ndarray
    first: np.ndarray
    where: np.ndarray


class ForceWorkspace:
    """Reusable buffers for ``pair_forces``: the packed particles, the force rows, and
    the chunk layout of the last neighbor list (recomputed when the list changes)."""

    def __init__(self):
        self.packed = np.empty((0, 8))
        self._rows = np.empty((0, 8))
        self._layout_for = (None, None, 0)  # (offsets, neighbors, threads) of _layout

    def pack_buffer(self, n: int) -> np.ndarray:
        """An (n, 8) array for ``_pack``."""
        if self.packed.shape[0] != n:
            self.packed = np.empty((n, 8))
        return self.packed

    def layout(self, offsets: np.ndarray, neighbors: np.ndarray):
        """(bounds, lo, base, ForceBuffers) for this list and the current thread count."""
        threads = numba.get_num_threads()
        was_offsets, was_neighbors, was_threads = self._layout_for
        if not (offsets is was_offsets and neighbors is was_neighbors and threads == was_threads):
            n = offsets.shape[0] - 1
            # several chunks per thread let a thread that finishes early take more work;
            # a neighbor list whose neighbors lie far apart in slot order (the hashed
            # grid's) would make their rows overlap too much, so it gets one per thread
            for nchunks in (max(1, min(8 * threads if threads > 1 else 1, n)),
                            max(1, min(threads, n))):
                bounds = _chunk_bounds(offsets, nchunks)
                lo, base, first, where = _chunk_layout(offsets, neighbors, bounds)
                if base[-1] <= 3 * max(n, 1):
                    break
            if self._rows.shape[0] < base[-1]:
                self._rows = np.empty((int(base[-1] * 1.25) + 8, 8))
            self._layout = (bounds, lo, base, ForceBuffers(self._rows, first, where))
            self._layout_for = (offsets, neighbors, threads)
        return self._layout


def _chunk_bounds(offsets: np.ndarray, nchunks: int) -> np.ndarray:
    """Particle ranges holding about the same number of pairs each."""
    n = len(offsets) - 1
    targets = np.linspace(0, offsets[-1], nchunks + 1)
    b = np.searchsorted(offsets, targets, side="left").astype(np.int64)
    b[0], b[-1] = 0, n
    return np.clip(np.maximum.accumulate(b), 0, n)


def pair_force_buffers(positions, normals, sizes, oriented, perm, offsets, neighbors, coef,
                       workspace: ForceWorkspace | None = None):
    """Energy and pair forces over a cell-sorted half neighbor list.

    Args:
        positions, normals: (N, 3) float64.
        sizes: (N,) float64.
        oriented: (N,) bool.
        perm, offsets, neighbors: the list from ``neighbors.sorted_half_list``; pairs
            beyond the cutoff are skipped, so a list with a skin is fine.
        coef: ``coefficients(params)``.
        workspace: optional reusable buffers.

    Returns:
        (energy float, ForceBuffers): the forces on sorted slot q are ``chunk_sum`` of q.
    """
    ws = workspace or ForceWorkspace()
    packed = ws.pack_buffer(positions.shape[0])
    _pack(perm, positions, normals, sizes, oriented, packed)
    return packed_force_buffers(packed, offsets, neighbors, coef, ws)


def packed_force_buffers(packed, offsets, neighbors, coef, workspace: ForceWorkspace):
    """``pair_force_buffers`` for particles already packed in sorted slots ((N, 8) rows as
    ``_pack`` writes them)."""
    # the layout first: its array initialisations are parallel loops too, which in
    # chunks of 1 cost 10-17 ms at each new list (100k particles) instead of 1.3
    bounds, lo, base, buffers = workspace.layout(offsets, neighbors)
    ebuf = np.zeros(bounds.shape[0] - 1)
    with dynamic_chunks(1):
        kernel = _accumulate_mixed if coef[_MIXED] == 1.0 else _accumulate
        kernel(packed, offsets, neighbors, coef, bounds, lo, base, buffers.rows, ebuf)
    return float(ebuf.sum()), buffers


def pair_forces(positions, normals, sizes, oriented, perm, offsets, neighbors, coef,
                workspace: ForceWorkspace | None = None):
    """Energy and forces over a cell-sorted half neighbor list (see ``pair_force_buffers``).

    Returns:
        (energy float, f_pos (N,3), f_normal (N,3)) in the particles' own order.
    """
    e, buf = pair_force_buffers(positions, normals, sizes, oriented, perm, offsets,
                                neighbors, coef, workspace)
    n = positions.shape[0]
    f = np.empty((n, 3))
    g = np.empty((n, 3))
    _reduce(buf.rows, buf.first, buf.where, perm, f, g)
    return e, f, g


def _evaluate(system: ParticleSystem, params: Params | None):
    params = params or Params()
    perm, offsets, nbr = sorted_half_list(system.positions, system.sizes, params.cutoff, 0.0)
    return pair_forces(system.positions, system.normals, system.sizes, system.oriented,
                       perm, offsets, nbr, coefficients(params))


def energy(system: ParticleSystem, params: Params | None = None) -> float:
    """Total internal energy E of the system (sum over neighbor pairs, see module doc)."""
    return _evaluate(system, params)[0]


def forces(system: ParticleSystem, params: Params | None = None):
    """Pair forces on positions and on normals.

    Returns:
        (f_pos, f_normal), both (N, 3) float64: -dE/dp and -dE/dn (positional pair forces
        clamped to ``params.force_cap``).
    """
    _, f, g = _evaluate(system, params)
    return f, g
