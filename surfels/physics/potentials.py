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
the only place where forces differ from -grad E.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from ..params import Params
from ..system import R11, ParticleSystem
from .neighbors import sorted_half_list

# indices into the coefficient vector the kernels take
_C_LJ, _C_P, _C_N, _C_C, _A, _B, _N, _M, _INV2S2, _CAP, _CUT, _SHIFT, _FAST = range(13)


def coefficients(params: Params) -> np.ndarray:
    """Pack Params into the (13,) float64 vector the kernels read."""
    rc = params.cutoff * R11
    shift = params.lj_b * rc ** -params.lj_n - params.lj_a * rc ** -params.lj_m
    fast = 1.0 if (params.lj_n == 12.0 and params.lj_m == 6.0) else 0.0
    return np.array([params.c_lj, params.c_p, params.c_n, params.c_c, params.lj_a, params.lj_b,
                     params.lj_n, params.lj_m, 0.5 / params.sigma ** 2, params.force_cap,
                     params.cutoff * R11, shift, fast], dtype=np.float64)


@njit(cache=True, parallel=True)
def _accumulate(pos, nrm, sz, ori, offsets, nbr, c, bounds, fbuf, gbuf, ebuf):
    """Sum pair energies and forces into per-chunk buffers.

    Chunk t owns the pairs of particles bounds[t]..bounds[t+1] and writes only its own
    buffers fbuf[t] (positions) and gbuf[t] (normals), so no two threads write the
    same memory. See the module docstring for the energy; the gradients are written out
    term by term below.
    """
    nchunks = bounds.shape[0] - 1
    n = pos.shape[0]
    c_lj, cp, cn, ccw = c[_C_LJ], c[_C_P], c[_C_N], c[_C_C]
    lj_a, lj_b, lj_n, lj_m = c[_A], c[_B], c[_N], c[_M]
    inv2s2, cap, cut, shift, fast = c[_INV2S2], c[_CAP], c[_CUT], c[_SHIFT], c[_FAST] == 1.0
    for t in prange(nchunks):
        f = fbuf[t]
        gn = gbuf[t]
        for q in range(n):
            for a in range(3):
                f[q, a] = 0.0
                gn[q, a] = 0.0
        e = 0.0
        for i in range(bounds[t], bounds[t + 1]):
            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
            nix, niy, niz = nrm[i, 0], nrm[i, 1], nrm[i, 2]
            si = sz[i]
            oi = ori[i]
            fix = fiy = fiz = 0.0
            gix = giy = giz = 0.0
            for s in range(offsets[i], offsets[i + 1]):
                j = nbr[s]
                rx = pos[j, 0] - xi
                ry = pos[j, 1] - yi
                rz = pos[j, 2] - zi
                d2 = rx * rx + ry * ry + rz * rz
                k = 0.5 * (si + sz[j])
                rc = cut * k
                if d2 >= rc * rc or d2 == 0.0:
                    continue
                k2 = k * k
                inv_d2 = 1.0 / d2
                if fast:
                    x = k2 * inv_d2
                    tm = x * x * x
                    tn = tm * tm
                else:
                    d = math.sqrt(d2)
                    tn = (k / d) ** lj_n
                    tm = (k / d) ** lj_m
                e += c_lj * (lj_b * tn - lj_a * tm - shift)
                # dE/dr = g * r for LJ
                g = c_lj * (-lj_n * lj_b * tn + lj_m * lj_a * tm) * inv_d2
                gx = g * rx
                gy = g * ry
                gz = g * rz
                if oi and ori[j]:
                    q = inv2s2 / k2
                    psi = math.exp(-d2 * q)
                    dpsi = -2.0 * q * psi  # dpsi/dr = dpsi * r
                    njx, njy, njz = nrm[j, 0], nrm[j, 1], nrm[j, 2]
                    ai = nix * rx + niy * ry + niz * rz
                    aj = njx * rx + njy * ry + njz * rz
                    dnx, dny, dnz = nix - njx, niy - njy, niz - njz
                    snx, sny, snz = nix + njx, niy + njy, niz + njz
                    cc = snx * rx + sny * ry + snz * rz
                    eo = (cp * (ai * ai + aj * aj) + cn * (dnx * dnx + dny * dny + dnz * dnz)
                          + ccw * cc * cc)
                    e += eo * psi
                    w = eo * dpsi
                    p2 = 2.0 * psi
                    gx += p2 * (cp * (ai * nix + aj * njx) + ccw * cc * snx) + w * rx
                    gy += p2 * (cp * (ai * niy + aj * njy) + ccw * cc * sny) + w * ry
                    gz += p2 * (cp * (ai * niz + aj * njz) + ccw * cc * snz) + w * rz
                    # forces on the normals: -dE/dn_i, -dE/dn_j
                    ui = p2 * (cp * ai + ccw * cc)
                    uj = p2 * (cp * aj + ccw * cc)
                    vn = p2 * cn
                    gix -= ui * rx + vn * dnx
                    giy -= ui * ry + vn * dny
                    giz -= ui * rz + vn * dnz
                    gn[j, 0] -= uj * rx - vn * dnx
                    gn[j, 1] -= uj * ry - vn * dny
                    gn[j, 2] -= uj * rz - vn * dnz
                gm2 = gx * gx + gy * gy + gz * gz
                if gm2 > cap * cap:
                    sc = cap / math.sqrt(gm2)
                    gx *= sc
                    gy *= sc
                    gz *= sc
                fix += gx
                fiy += gy
                fiz += gz
                f[j, 0] -= gx
                f[j, 1] -= gy
                f[j, 2] -= gz
            f[i, 0] += fix
            f[i, 1] += fiy
            f[i, 2] += fiz
            gn[i, 0] += gix
            gn[i, 1] += giy
            gn[i, 2] += giz
        ebuf[t] = e


@njit(cache=True, parallel=True)
def _reduce(fbuf, gbuf, perm, f, g):
    """f[perm[q]] = sum over chunks of fbuf[:, q] (and the same for g)."""
    nchunks = fbuf.shape[0]
    for q in prange(f.shape[0]):
        i = perm[q]
        for a in range(3):
            sf = 0.0
            sg = 0.0
            for t in range(nchunks):
                sf += fbuf[t, q, a]
                sg += gbuf[t, q, a]
            f[i, a] = sf
            g[i, a] = sg


@njit(cache=True, parallel=True)
def _gather(perm, pos, nrm, sz, ori):
    n = perm.shape[0]
    spos = np.empty((n, 3))
    snrm = np.empty((n, 3))
    ssz = np.empty(n)
    sori = np.empty(n, dtype=np.bool_)
    for q in prange(n):
        i = perm[q]
        for a in range(3):
            spos[q, a] = pos[i, a]
            snrm[q, a] = nrm[i, a]
        ssz[q] = sz[i]
        sori[q] = ori[i]
    return spos, snrm, ssz, sori


class ForceWorkspace:
    """Reusable buffers for ``pair_forces`` (avoids reallocating per step)."""

    def __init__(self):
        self.fbuf = np.zeros((0, 0, 3))
        self.gbuf = np.zeros((0, 0, 3))

    def buffers(self, nchunks: int, n: int):
        if self.fbuf.shape[:2] != (nchunks, n):
            self.fbuf = np.zeros((nchunks, n, 3))
            self.gbuf = np.zeros((nchunks, n, 3))
        return self.fbuf, self.gbuf


def _chunk_bounds(offsets: np.ndarray, nchunks: int) -> np.ndarray:
    """Particle ranges holding about the same number of pairs each."""
    n = len(offsets) - 1
    targets = np.linspace(0, offsets[-1], nchunks + 1)
    b = np.searchsorted(offsets, targets, side="left").astype(np.int64)
    b[0], b[-1] = 0, n
    return np.clip(np.maximum.accumulate(b), 0, n)


def pair_force_buffers(positions, normals, sizes, oriented, perm, offsets, neighbors, coef,
                       workspace: ForceWorkspace | None = None):
    """Energy and per-chunk force buffers over a cell-sorted half neighbor list.

    Args:
        positions, normals: (N, 3) float64.
        sizes: (N,) float64.
        oriented: (N,) bool.
        perm, offsets, neighbors: the list from ``neighbors.sorted_half_list``; pairs
            beyond the cutoff are skipped, so a list with a skin is fine.
        coef: ``coefficients(params)``.
        workspace: optional reusable buffers.

    Returns:
        (energy float, fbuf (C,N,3), gbuf (C,N,3)): the forces on positions / normals of
        sorted slot q are the sums over chunks of fbuf[:, q] / gbuf[:, q].
    """
    n = positions.shape[0]
    nchunks = max(1, min(numba.get_num_threads(), n))
    ws = workspace or ForceWorkspace()
    fbuf, gbuf = ws.buffers(nchunks, n)
    ebuf = np.zeros(nchunks)
    bounds = _chunk_bounds(offsets, nchunks)
    spos, snrm, ssz, sori = _gather(perm, positions, normals, sizes, oriented)
    _accumulate(spos, snrm, ssz, sori, offsets, neighbors, coef, bounds, fbuf, gbuf, ebuf)
    return float(ebuf.sum()), fbuf, gbuf


def pair_forces(positions, normals, sizes, oriented, perm, offsets, neighbors, coef,
                workspace: ForceWorkspace | None = None):
    """Energy and forces over a cell-sorted half neighbor list (see ``pair_force_buffers``).

    Returns:
        (energy float, f_pos (N,3), f_normal (N,3)) in the particles' own order.
    """
    e, fbuf, gbuf = pair_force_buffers(positions, normals, sizes, oriented, perm, offsets,
                                       neighbors, coef, workspace)
    n = positions.shape[0]
    f = np.empty((n, 3))
    g = np.empty((n, 3))
    _reduce(fbuf, gbuf, perm, f, g)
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
