"""Damped symplectic Euler for positions and normals (thesis §5.2, §5.3.2).

Per active particle, with mass m = disc area = pi rad^2 (§5.3.2):

    v <- (v + dt F / m) / (1 + dt beta / m)       F = pair + external forces
    p <- p + dt v

and the same for the normal, whose force is first projected onto the tangent plane
(the radial part would only be undone by renormalisation); then n is renormalised and
its velocity made tangent again. The damping -beta v (EQ 14) is applied implicitly,
which is exact for a pure drag and stable for any beta dt / m, so tiny particles do not
blow up. Inactive (cool) particles do not move and keep zero velocity; unoriented ones
keep their normal.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .potentials import chunk_sum


@njit(cache=True, inline="always")
def mass_of(size):
    """Disc area pi rad^2 with rad = sqrt(3) size / 2 (EQ 32): 3 pi size^2 / 4."""
    return 0.75 * math.pi * size * size


@njit(cache=True, inline="always")
def _advance(i, fx, fy, fz, gx, gy, gz, pos, nrm, vel, nvel, sz, active, oriented, beta, dt):
    """One damped symplectic Euler step of particle i under total forces f (position), g (normal)."""
    if not active[i]:
        for a in range(3):
            vel[i, a] = 0.0
            nvel[i, a] = 0.0
        return
    m = mass_of(sz[i])
    damp = 1.0 / (1.0 + dt * beta / m)
    f = (fx, fy, fz)
    for a in range(3):
        v = (vel[i, a] + dt * f[a] / m) * damp
        vel[i, a] = v
        pos[i, a] += dt * v
    if not oriented[i]:
        for a in range(3):
            nvel[i, a] = 0.0
        return
    g = (gx, gy, gz)
    gn = gx * nrm[i, 0] + gy * nrm[i, 1] + gz * nrm[i, 2]
    norm2 = 0.0
    for a in range(3):
        w = (nvel[i, a] + dt * (g[a] - gn * nrm[i, a]) / m) * damp
        nvel[i, a] = w
        nrm[i, a] += dt * w
        norm2 += nrm[i, a] * nrm[i, a]
    inv = 1.0 / math.sqrt(norm2)
    wn = 0.0
    for a in range(3):
        nrm[i, a] *= inv
        wn += nvel[i, a] * nrm[i, a]
    for a in range(3):
        nvel[i, a] -= wn * nrm[i, a]


@njit(cache=True, inline="always")
def _row(force, i):
    """Row i of an (N,3) force; the empty (0,3) array stands for no force (no zeros read)."""
    if force.shape[0] == 0:
        return 0.0, 0.0, 0.0
    return force[i, 0], force[i, 1], force[i, 2]


@njit(cache=True, parallel=True)
def integrate(pos, nrm, vel, nvel, sz, active, oriented, f, g, beta, dt):
    """Advance one step in place; f, g (N,3) are the total forces on positions / normals
    (an empty (0,3) array for none)."""
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(f, i)
        gx, gy, gz = _row(g, i)
        _advance(i, fx, fy, fz, gx, gy, gz, pos, nrm, vel, nvel, sz, active, oriented, beta, dt)


@njit(cache=True, parallel=True)
def integrate_buffers(pos, nrm, vel, nvel, sz, active, oriented, fgbuf, slot, ext_f, ext_g,
                      beta, dt):
    """Advance one step in place from the per-chunk pair-force buffer of
    ``potentials.pair_force_buffers`` plus the external forces ext_f, ext_g (N,3; an empty
    (0,3) array for none): the reduction and the update in one pass.

    fgbuf (C, N, 8) is in sorted slots (columns 0-2 position, 3-5 normal) and particle
    i sits in slot slot[i]; the loop runs in particle order, so only the buffer is read
    out of order."""
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(ext_f, i)
        gx, gy, gz = _row(ext_g, i)
        px, py, pz, nx, ny, nz = chunk_sum(fgbuf, slot[i])
        _advance(i, fx + px, fy + py, fz + pz, gx + nx, gy + ny, gz + nz,
                 pos, nrm, vel, nvel, sz, active, oriented, beta, dt)
