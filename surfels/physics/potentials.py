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
from .neighbors import half_list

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


@njit(cache=True, inline="always", fastmath=False)
def _pair(i, j, pos, nrm, sz, ori, c, out):
    """Energy of pair (i, j) and its gradients; returns energy, fills out (9,):

    out[0:3] = force on i (= -force on j), out[3:6] = force on n_i, out[6:9] = force on n_j.
    Returns NaN-free 0.0 energy and zero out when the pair is beyond the cutoff (flag in
    the return tuple).
    """
    rx = pos[j, 0] - pos[i, 0]
    ry = pos[j, 1] - pos[i, 1]
    rz = pos[j, 2] - pos[i, 2]
    d2 = rx * rx + ry * ry + rz * rz
    k = 0.5 * (sz[i] + sz[j])
    rc = c[_CUT] * k
    if d2 >= rc * rc or d2 == 0.0:
        return 0.0, False
    d = math.sqrt(d2)
    if c[_FAST] == 1.0:
        x = k * k / d2
        tm = x * x * x
        tn = tm * tm
    else:
        tn = (k / d) ** c[_N]
        tm = (k / d) ** c[_M]
    e = c[_C_LJ] * (c[_B] * tn - c[_A] * tm - c[_SHIFT])
    # dE/dd / d for LJ: then dE/dr = that * r
    g = c[_C_LJ] * (-c[_N] * c[_B] * tn + c[_M] * c[_A] * tm) / d2
    gx = g * rx
    gy = g * ry
    gz = g * rz
    for t in range(3, 9):
        out[t] = 0.0
    if ori[i] and ori[j]:
        k2 = k * k
        psi = math.exp(-d2 / k2 * c[_INV2S2])
        dpsi = -2.0 * c[_INV2S2] / k2 * psi  # dpsi/dr = dpsi * r
        nix, niy, niz = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        njx, njy, njz = nrm[j, 0], nrm[j, 1], nrm[j, 2]
        ai = nix * rx + niy * ry + niz * rz
        aj = njx * rx + njy * ry + njz * rz
        dnx, dny, dnz = nix - njx, niy - njy, niz - njz
        snx, sny, snz = nix + njx, niy + njy, niz + njz
        cc = snx * rx + sny * ry + snz * rz
        cp, cn, ccw = c[_C_P], c[_C_N], c[_C_C]
        eo = cp * (ai * ai + aj * aj) + cn * (dnx * dnx + dny * dny + dnz * dnz) + ccw * cc * cc
        e += eo * psi
        w = eo * dpsi
        p2 = 2.0 * psi
        gx += p2 * (cp * (ai * nix + aj * njx) + ccw * cc * snx) + w * rx
        gy += p2 * (cp * (ai * niy + aj * njy) + ccw * cc * sny) + w * ry
        gz += p2 * (cp * (ai * niz + aj * njz) + ccw * cc * snz) + w * rz
        # -dE/dn_i and -dE/dn_j
        out[3] = -p2 * ((cp * ai + ccw * cc) * rx + cn * dnx)
        out[4] = -p2 * ((cp * ai + ccw * cc) * ry + cn * dny)
        out[5] = -p2 * ((cp * ai + ccw * cc) * rz + cn * dnz)
        out[6] = -p2 * ((cp * aj + ccw * cc) * rx - cn * dnx)
        out[7] = -p2 * ((cp * aj + ccw * cc) * ry - cn * dny)
        out[8] = -p2 * ((cp * aj + ccw * cc) * rz - cn * dnz)
    gm2 = gx * gx + gy * gy + gz * gz
    cap = c[_CAP]
    if gm2 > cap * cap:
        s = cap / math.sqrt(gm2)
        gx *= s
        gy *= s
        gz *= s
    out[0] = gx
    out[1] = gy
    out[2] = gz
    return e, True


@njit(cache=True, parallel=True)
def _accumulate(pos, nrm, sz, ori, offsets, nbr, c, bounds, fbuf, gbuf, ebuf):
    """Sum pair forces into per-chunk buffers; chunk t owns particles bounds[t]..bounds[t+1]."""
    nchunks = bounds.shape[0] - 1
    n = pos.shape[0]
    for t in prange(nchunks):
        f = fbuf[t]
        gn = gbuf[t]
        for q in range(n):
            for a in range(3):
                f[q, a] = 0.0
                gn[q, a] = 0.0
        out = np.empty(9)
        e = 0.0
        for i in range(bounds[t], bounds[t + 1]):
            for s in range(offsets[i], offsets[i + 1]):
                j = nbr[s]
                eij, hit = _pair(i, j, pos, nrm, sz, ori, c, out)
                if not hit:
                    continue
                e += eij
                for a in range(3):
                    f[i, a] += out[a]
                    f[j, a] -= out[a]
                    gn[i, a] += out[3 + a]
                    gn[j, a] += out[6 + a]
        ebuf[t] = e


@njit(cache=True, parallel=True)
def _reduce(fbuf, gbuf, f, g):
    nchunks = fbuf.shape[0]
    for q in prange(f.shape[0]):
        for a in range(3):
            sf = 0.0
            sg = 0.0
            for t in range(nchunks):
                sf += fbuf[t, q, a]
                sg += gbuf[t, q, a]
            f[q, a] = sf
            g[q, a] = sg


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


def pair_forces(positions, normals, sizes, oriented, offsets, neighbors, coef,
                workspace: ForceWorkspace | None = None):
    """Energy and forces over a CSR half neighbor list.

    Args:
        positions, normals: (N, 3) float64.
        sizes: (N,) float64.
        oriented: (N,) bool.
        offsets, neighbors: CSR half list (``neighbors.half_list``); pairs beyond the
            cutoff are skipped, so a list with a skin is fine.
        coef: ``coefficients(params)``.
        workspace: optional reusable buffers.

    Returns:
        (energy float, f_pos (N,3), f_normal (N,3)).
    """
    n = positions.shape[0]
    nchunks = max(1, min(numba.get_num_threads(), n))
    ws = workspace or ForceWorkspace()
    fbuf, gbuf = ws.buffers(nchunks, n)
    ebuf = np.zeros(nchunks)
    bounds = _chunk_bounds(offsets, nchunks)
    _accumulate(positions, normals, sizes, oriented, offsets, neighbors, coef, bounds,
                fbuf, gbuf, ebuf)
    f = np.empty((n, 3))
    g = np.empty((n, 3))
    _reduce(fbuf, gbuf, f, g)
    return float(ebuf.sum()), f, g


def _evaluate(system: ParticleSystem, params: Params | None):
    params = params or Params()
    offsets, nbr = half_list(system.positions, system.sizes, params.cutoff, 0.0)
    return pair_forces(system.positions, system.normals, system.sizes, system.oriented,
                       offsets, nbr, coefficients(params))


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
