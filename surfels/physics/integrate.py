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

from .._jit import twin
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


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def integrate(pos, nrm, vel, nvel, sz, active, oriented, f, g, beta, dt):
    """Advance one step in place; f, g (N,3) are the total forces on positions / normals
    (an empty (0,3) array for none)."""
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(f, i)
        gx, gy, gz = _row(g, i)
        _advance(i, fx, fy, fz, gx, gy, gz, pos, nrm, vel, nvel, sz, active, oriented, beta, dt)


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def integrate_buffers(pos, nrm, vel, nvel, sz, active, oriented, rows, first, where, slot,
                      ext_f, ext_g, beta, dt):
    """Advance one step in place from the pair forces of ``potentials.pair_force_buffers``
    (rows, first, where: its ``ForceBuffers``, in sorted slots) plus the external forces
    ext_f, ext_g (N,3; an empty (0,3) array for none): the reduction and the update in
    one pass.

    Particle i sits in slot slot[i]; the loop runs in particle order, so only the force
    rows are read out of order.

    Returns:
        How many active particles had at least one pair force clamped to the cap (the
        guard against catapults held them back).
    """
    held = 0
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(ext_f, i)
        gx, gy, gz = _row(ext_g, i)
        px, py, pz, nx, ny, nz, nc = chunk_sum(rows, first, where, slot[i])
        _advance(i, fx + px, fy + py, fz + pz, gx + nx, gy + ny, gz + nz,
                 pos, nrm, vel, nvel, sz, active, oriented, beta, dt)
        if active[i] and nc > 0.0:
            held += 1
    return held


@twin(size=lambda pk, *_: pk.shape[0], cache=True)
def integrate_sorted(pk, vk, act, rows, first, where, ext_f, ext_g, ref, beta, dt):
    """``integrate_buffers`` for a state kept in sorted slots (``sorted_state``): every
    array is indexed by slot, so each is read and written in order.

    Args:
        pk: (N, 8) packed particles (x y z nx ny nz size oriented), updated in place.
        vk: (N, 6) velocities of positions (0-2) and normals (3-5), updated in place.
        act: (N,) bool active flags.
        rows, first, where: the pair forces (``potentials.ForceBuffers``).
        ext_f, ext_g: (N, 3) external forces, or empty (0, 3) arrays for none.
        ref: (N, 3) positions at the last neighbor-list build.

    Returns:
        (the largest squared distance of a particle from its ``ref`` position after the
        step, how many active particles had a pair force clamped to the cap).
    """
    pos, nrm, sz, ori = pk[:, 0:3], pk[:, 3:6], pk[:, 6], pk[:, 7]
    vel, nvel = vk[:, 0:3], vk[:, 3:6]
    moved = 0.0
    held = 0
    for q in prange(pk.shape[0]):
        fx, fy, fz = _row(ext_f, q)
        gx, gy, gz = _row(ext_g, q)
        px, py, pz, nx, ny, nz, nc = chunk_sum(rows, first, where, q)
        _advance(q, fx + px, fy + py, fz + pz, gx + nx, gy + ny, gz + nz,
                 pos, nrm, vel, nvel, sz, act, ori, beta, dt)
        dx = pk[q, 0] - ref[q, 0]
        dy = pk[q, 1] - ref[q, 1]
        dz = pk[q, 2] - ref[q, 2]
        moved = max(moved, dx * dx + dy * dy + dz * dz)
        if act[q] and nc > 0.0:
            held += 1
    return moved, held
