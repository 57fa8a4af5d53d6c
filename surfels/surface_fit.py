"""Local surface fits through a particle's neighbours: where grown particles go (§5.6.1).

For each fitted particle a the surface near it is the height function

    h(x, y) = c0 + c1 x + c2 y + c3 x^2 + c4 x y + c5 y^2

over a's tangent frame (u, v, n_a) with the origin at p_a, lengths in units of
L = r(s_a, s_a). It is the weighted least-squares fit to a itself and to every neighbour b
within ``reach`` x r(s_a, s_b) whose normal faces a's side (within ``max_angle``, the
stretch heuristic's 82°): each gives its height h(x_b, y_b) = z_b and its slope
(h_x, h_y) = -(n_b . u, n_b . v) / (n_b . n_a), weights (1 - d^2 / reach^2)^2 (a itself
weight 1). The slopes pin the curvature even where all neighbours are on one side (a
hole's rim, where a grown particle is an extrapolation); a small ridge on the
quadratic terms makes the fit a plane where the neighbours cannot fix a quadric (a lone
particle: its own tangent plane). Everything is batched numpy: one neighbour search, one
(P, 6, 6) solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from .errors import ValidationError
from .physics.neighbors import neighbor_pairs
from .system import R11, ParticleSystem, natural_spacing

FIT_REACH = 2.0
"""Neighbours within this x r(s_a, s_b) enter a's fit (two rings of a hexagonal sheet)."""
FIT_MAX_ANGLE = 82.0
"""A neighbour whose normal is more than this many degrees from a's is another sheet."""
OPEN_REACH = 1.5
"""Neighbours within this x r(s_a, s_b) count for a particle's opening (the first ring)."""
FIT_RIDGE = 1e-2
"""Ridge on the quadratic coefficients (the fit's unit of weight is a neighbour at a)."""


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (u, v), each (N, 3), with (u, v, n) right-handed and orthonormal."""
    n = np.asarray(normals, dtype=np.float64)
    helper = np.zeros_like(n)
    axis = np.argmin(np.abs(n), axis=1)
    helper[np.arange(n.shape[0]), axis] = 1.0
    u = _cross(n, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    return u, _cross(n, u)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (N, 3) arrays (np.cross costs ~10x more on small arrays)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


@dataclass
class Patches:
    """Quadric height fits, one per fitted particle (P of them).

    Attributes:
        origin: (P, 3) the particles' positions.
        u, v, n: (P, 3) each, the tangent frame (``tangent_frames`` of the normals).
        scale: (P,) length unit L = r(s_a, s_a).
        coef: (P, 6) c0..c5 of h in units of L.
        count: (P,) neighbours that entered the fit.
        rms: (P,) weighted RMS height residual of the neighbours, in units of L (0 alone).
        phase: (P,) angle in (u, v) of the nearest neighbour, radians (NaN: none).
        opening: (P,) widest angle between consecutive fitted neighbours within
            ``OPEN_REACH`` x r around the particle, radians (2 pi: fewer than two): about
            60° inside a covered sheet, 180° or more at a rim or a hole's edge.
    """

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    n: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    count: np.ndarray
    rms: np.ndarray
    phase: np.ndarray
    opening: np.ndarray

    def take(self, rows) -> "Patches":
        """The fits of the given rows (an index array or a (P,) bool mask)."""
        return Patches(*(getattr(self, f.name)[rows] for f in fields(self)))


@njit(cache=True)
def _fit_kernel(pos, nrm, sizes, index, u, v, start, nbr, reach, cos_max, ridge, open_reach,
                min_open):
    """Per fitted particle: the normal equations, their Cholesky solve, and the extras.

    Args:
        pos, nrm, sizes: the system's (N, 3), (N, 3), (N,).
        index: (P,) fitted particles; u, v: (P, 3) their tangents.
        start, nbr: CSR neighbours of each fitted particle (start (P + 1,), nbr (M,)).
        reach, cos_max, ridge, open_reach: as in ``fit_patches``.
        min_open: particles whose opening is narrower (radians) are not fitted.

    Returns:
        coef (P, 6), count (P,), rms (P,), phase (P,), opening (P,).
    """
    p = index.shape[0]
    coef = np.zeros((p, 6))
    count = np.zeros(p, dtype=np.int64)
    rms = np.zeros(p)
    phase = np.full(p, np.nan)
    opening = np.full(p, 2.0 * np.pi)
    gram = np.zeros((6, 6))
    rhs = np.zeros(6)
    row = np.zeros((3, 6))
    tgt = np.zeros(3)
    chol = np.zeros((6, 6))
    maxdeg = 0
    for k in range(p):
        maxdeg = max(maxdeg, start[k + 1] - start[k])
    xs = np.empty(maxdeg)
    ys = np.empty(maxdeg)
    zs = np.empty(maxdeg)
    ws = np.empty(maxdeg)
    angs = np.empty(maxdeg)
    for k in range(p):
        a = index[k]
        ell = R11 * sizes[a]
        nax, nay, naz = nrm[a, 0], nrm[a, 1], nrm[a, 2]
        gram[:, :] = 0.0
        rhs[:] = 0.0
        for i in range(3):
            gram[i, i] = 1.0  # a itself: h(0, 0) = 0, slopes 0
        for i in range(3, 6):
            gram[i, i] = ridge
        best = np.inf
        nopen = 0
        for t in range(start[k], start[k + 1]):
            b = nbr[t]
            dx, dy, dz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
            d2 = dx * dx + dy * dy + dz * dz
            x = (dx * u[k, 0] + dy * u[k, 1] + dz * u[k, 2]) / ell
            y = (dx * v[k, 0] + dy * v[k, 1] + dz * v[k, 2]) / ell
            if d2 < best:  # nearest neighbour, any facing: the ring's start
                best = d2
                phase[k] = np.arctan2(y, x)
            lim = open_reach * R11 * 0.5 * (sizes[a] + sizes[b])
            if nrm[b, 0] * nax + nrm[b, 1] * nay + nrm[b, 2] * naz > cos_max and d2 < lim * lim:
                angs[nopen] = np.arctan2(y, x)
                nopen += 1
        if nopen >= 2:
            g = np.sort(angs[:nopen])
            widest = g[0] + 2.0 * np.pi - g[nopen - 1]
            for t in range(1, nopen):
                widest = max(widest, g[t] - g[t - 1])
            opening[k] = widest
        if opening[k] < min_open:
            continue
        m = 0
        for t in range(start[k], start[k + 1]):
            b = nbr[t]
            nn = nrm[b, 0] * nax + nrm[b, 1] * nay + nrm[b, 2] * naz
            if nn <= cos_max:
                continue
            dx, dy, dz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
            d2 = dx * dx + dy * dy + dz * dz
            x = (dx * u[k, 0] + dy * u[k, 1] + dz * u[k, 2]) / ell
            y = (dx * v[k, 0] + dy * v[k, 1] + dz * v[k, 2]) / ell
            lim = reach * R11 * 0.5 * (sizes[a] + sizes[b])
            q = min(d2 / (lim * lim), 1.0)
            w = (1.0 - q) ** 2
            z = (dx * nax + dy * nay + dz * naz) / ell
            tgt[0] = z
            tgt[1] = -(nrm[b, 0] * u[k, 0] + nrm[b, 1] * u[k, 1] + nrm[b, 2] * u[k, 2]) / nn
            tgt[2] = -(nrm[b, 0] * v[k, 0] + nrm[b, 1] * v[k, 1] + nrm[b, 2] * v[k, 2]) / nn
            row[:, :] = 0.0
            row[0, 0], row[0, 1], row[0, 2] = 1.0, x, y
            row[0, 3], row[0, 4], row[0, 5] = x * x, x * y, y * y
            row[1, 1], row[1, 3], row[1, 4] = 1.0, 2.0 * x, y
            row[2, 2], row[2, 4], row[2, 5] = 1.0, x, 2.0 * y
            for r in range(3):
                for i in range(6):
                    if row[r, i] == 0.0:
                        continue
                    rhs[i] += w * row[r, i] * tgt[r]
                    for j in range(6):
                        gram[i, j] += w * row[r, i] * row[r, j]
            xs[m], ys[m], zs[m], ws[m] = x, y, z, w
            m += 1
        # Cholesky solve of the 6 x 6 normal equations (positive definite: a's rows + ridge)
        chol[:, :] = 0.0
        for i in range(6):
            for j in range(i + 1):
                s = gram[i, j]
                for l in range(j):
                    s -= chol[i, l] * chol[j, l]
                chol[i, j] = np.sqrt(s) if i == j else s / chol[j, j]
        for i in range(6):
            s = rhs[i]
            for l in range(i):
                s -= chol[i, l] * coef[k, l]
            coef[k, i] = s / chol[i, i]
        for i in range(5, -1, -1):
            s = coef[k, i]
            for l in range(i + 1, 6):
                s -= chol[l, i] * coef[k, l]
            coef[k, i] = s / chol[i, i]
        count[k] = m
        if m:
            sw = 0.0
            sr = 0.0
            c = coef[k]
            for t in range(m):
                x, y = xs[t], ys[t]
                res = (c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y
                       - zs[t])
                sw += ws[t]
                sr += ws[t] * res * res
            if sw > 0:
                rms[k] = np.sqrt(sr / sw)
    return coef, count, rms, phase, opening


def fit_patches(system: ParticleSystem, index, reach: float = FIT_REACH,
                max_angle: float = FIT_MAX_ANGLE, ridge: float = FIT_RIDGE,
                min_opening: float | None = None) -> Patches:
    """Fit the local surface around each indexed particle (see the module docstring).

    One neighbour search over the system, then one numba pass over the fitted particles.

    Args:
        system: the particles.
        index: (P,) distinct particle indices (or a bool mask).
        reach: neighbours within reach x r(s_a, s_b) take part.
        max_angle: neighbours whose normals are further than this (degrees) are left out.
        ridge: weight pulling c3..c5 to 0.
        min_opening: particles whose opening is narrower than this (degrees) are not
            fitted (their coef, count and rms stay 0): the growth skips the covered
            ones. None fits all.

    Returns:
        The :class:`Patches`.
    """
    for name, val in (("reach", reach), ("max_angle", max_angle), ("ridge", ridge)):
        if not (isinstance(val, (int, float, np.integer, np.floating)) and math.isfinite(val)
                and val > 0):
            raise ValidationError(f"fit_patches: {name} must be a finite number > 0, got {val!r}")
    index = system._index(index)
    p = index.size
    pos, nrm = system.positions, system.normals
    n_a = nrm[index]
    u, v = tangent_frames(n_a) if p else (np.zeros((0, 3)), np.zeros((0, 3)))
    scale = natural_spacing(system.sizes[index], system.sizes[index])
    start = np.zeros(p + 1, dtype=np.int64)
    nbr = np.zeros(0, dtype=np.int64)
    if p and system.n > 1:
        pairs = neighbor_pairs(pos, system.sizes, cutoff=reach)
        a = np.concatenate([pairs[:, 0], pairs[:, 1]])
        b = np.concatenate([pairs[:, 1], pairs[:, 0]])
        row_of = np.full(system.n, -1, dtype=np.int64)
        row_of[index] = np.arange(p)
        k = row_of[a]
        inside = k >= 0
        k, b = k[inside], b[inside]
        order = np.argsort(k, kind="stable")
        nbr = np.ascontiguousarray(b[order])
        start[1:] = np.cumsum(np.bincount(k, minlength=p))
    coef, count, rms, phase, opening = _fit_kernel(
        pos, nrm, system.sizes, index, u, v, start, nbr, float(reach),
        math.cos(math.radians(max_angle)), float(ridge), float(OPEN_REACH),
        0.0 if min_opening is None else math.radians(min_opening))
    return Patches(pos[index], u, v, n_a, scale, coef, count, rms, phase, opening)


def patch_points(patches: Patches, rows: np.ndarray, theta: np.ndarray, dist: np.ndarray):
    """Points on the fitted surfaces at a given chord distance and direction.

    Each point lies on patch ``rows[i]``'s height function, in the direction theta[i] of
    its (u, v) frame, dist[i] (length units) from the patch's foot (0, 0, c0).

    Args:
        patches: the fits.
        rows: (K,) patch of each point.
        theta: (K,) direction in radians.
        dist: (K,) chord length.

    Returns:
        (points (K, 3), unit normals (K, 3) of the fit there, on the side of n, tilt (K,)
        of the chord from the patch origin against its tangent plane, radians).
    """
    c = patches.coef[rows]
    ell = patches.scale[rows]
    dd = np.asarray(dist, dtype=np.float64) / ell
    cs, sn = np.cos(theta), np.sin(theta)
    a1 = c[:, 1] * cs + c[:, 2] * sn
    a2 = c[:, 3] * cs * cs + c[:, 4] * cs * sn + c[:, 5] * sn * sn
    rho = dd.copy()
    for _ in range(8):  # rho^2 (1 + (a1 + rho a2)^2) = dd^2, a contraction for small slopes
        rho = dd / np.sqrt(1.0 + (a1 + rho * a2) ** 2)
    x, y = rho * cs, rho * sn
    z = c[:, 0] + rho * a1 + rho * rho * a2
    u, v, n = patches.u[rows], patches.v[rows], patches.n[rows]
    pts = patches.origin[rows] + ell[:, None] * (x[:, None] * u + y[:, None] * v + z[:, None] * n)
    hx = c[:, 1] + 2 * c[:, 3] * x + c[:, 4] * y
    hy = c[:, 2] + c[:, 4] * x + 2 * c[:, 5] * y
    nrm = n - hx[:, None] * u - hy[:, None] * v
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    tilt = np.arctan2(np.abs(z), rho)
    return pts, nrm, tilt


def neighbourhood(system: ParticleSystem, points: np.ndarray, normals: np.ndarray,
                  sizes: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """How crowded each candidate point is, and how wide the surface around it is open.

    One spatial-hash pass over the particles and the candidates.

    Args:
        system: the existing particles.
        points: (K, 3) candidate centres.
        normals: (K, 3) unit normals there (the tangent plane the angles are taken in).
        sizes: (K,) candidate sizes.
        reach: neighbours are the particles within reach x r(s_c, s_e).

    Returns:
        (count (K,) neighbours, opening (K,) radians: the widest angle between
        consecutive neighbours around the point in its tangent plane; 2 pi with fewer
        than two). A site inside a covered sheet sees about 60°, one at a rim 180° or
        more, the next site of a hole that grows in from its rim 120° or more.
    """
    k = points.shape[0]
    count = np.zeros(k, dtype=np.int64)
    if k == 0 or system.n == 0:
        return count, np.full(k, 2 * np.pi)
    pairs = neighbor_pairs(np.concatenate([system.positions, points]),
                           np.concatenate([system.sizes, sizes]), cutoff=reach)
    m = (pairs[:, 0] < system.n) & (pairs[:, 1] >= system.n)
    e, c = pairs[m, 0], pairs[m, 1] - system.n
    count = np.bincount(c, minlength=k)
    u, v = tangent_frames(normals)
    d = system.positions[e] - points[c]
    ang = np.arctan2(np.einsum("ij,ij->i", d, v[c]), np.einsum("ij,ij->i", d, u[c]))
    return count, widest_gaps(c, ang, k)


def widest_gaps(group: np.ndarray, angle: np.ndarray, k: int) -> np.ndarray:
    """(k,) widest angle between consecutive directions of each group, radians.

    Args:
        group: (M,) group of each direction, in 0..k-1.
        angle: (M,) the directions, radians in [-pi, pi].
        k: number of groups.

    Returns:
        The widest gap around the circle per group; 2 pi for a group of fewer than two.
    """
    opening = np.full(k, 2 * np.pi)
    if group.size < 2:
        return opening
    order = np.lexsort((angle, group))
    c, ang = group[order], angle[order]
    start = np.flatnonzero(np.r_[True, np.diff(c) != 0])
    stop = np.r_[start[1:], c.size] - 1
    gaps = np.r_[np.diff(ang), 0.0]
    gaps[start[1:] - 1] = 0.0  # no gap across two groups
    widest = np.maximum.reduceat(gaps, start)
    wrap = ang[start] + 2 * np.pi - ang[stop]
    many = stop > start
    opening[c[start[many]]] = np.maximum(widest[many], wrap[many])
    return opening
