"""Damped symplectic Euler for positions and normals (thesis §5.2, §5.3.2).

Per active particle, with mass m = disc area = pi rad^2 (§5.3.2):

    v <- (v + dt F / m) / (1 + dt beta / m)       F = pair + external forces
    p <- p + dt v

and the same for the normal, whose force is first projected onto the tangent plane
(the radial part would only be undone by renormalisation); then n is renormalised and
its velocity made tangent again.

The displacement limiter (thesis §5.1's guard against catapults, as LAMMPS' fix
nve/limit): a step that would move a particle further than ``lim`` x its size
(lim = ``Params.step_limit`` x r(1,1), so the limit is step_limit x r(s, s)) is
shortened to that length and the velocity scaled to match, |v| dt = lim s. The pair
forces stay exact; only the motion they cause in one step is bounded, so the energy of
a compressed pair is shed instead of becoming a catapult (the kinetic energy of a
particle stays below m (lim s / dt)^2 / 2). Each integrator returns how many particles
it limited. Normals are not limited: their forces are bounded (psi <= 1 and
|r| < the cutoff) and renormalisation bounds the step. The damping -beta v (EQ 14) is applied implicitly,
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
def _advance(i, fx, fy, fz, px, py, pz, gx, gy, gz, pos, nrm, vel, nvel, sz, active, oriented,
             beta, dt, kick, lim):
    """One damped symplectic Euler step of particle i under the external force f and the
    pair force p on its position and the total force g on its normal, limited (module
    doc) to a pair-force kick of kick x size and a step of lim x size. Returns 1 if
    either limit held the particle back, else 0."""
    if not active[i]:
        for a in range(3):
            vel[i, a] = 0.0
            nvel[i, a] = 0.0
        return 0
    m = mass_of(sz[i])
    damp = 1.0 / (1.0 + dt * beta / m)
    limited = 0
    # how far this step's pair forces alone move the particle: dt^2 damp |p| / m
    reach = kick * sz[i] * m / (dt * dt * damp)  # the largest pair force that stays within
    p2 = px * px + py * py + pz * pz
    if reach * reach < p2 < math.inf:
        sc = reach / math.sqrt(p2)
        px *= sc
        py *= sc
        pz *= sc
        limited = 1
    vx = (vel[i, 0] + dt * (fx + px) / m) * damp
    vy = (vel[i, 1] + dt * (fy + py) / m) * damp
    vz = (vel[i, 2] + dt * (fz + pz) / m) * damp
    reach = lim * sz[i] / dt  # the fastest a step may go
    v2 = vx * vx + vy * vy + vz * vz
    if reach * reach < v2 < math.inf:  # an infinite velocity stays one (a blow-up)
        sc = reach / math.sqrt(v2)
        vx *= sc
        vy *= sc
        vz *= sc
        limited = 1
    vel[i, 0] = vx
    vel[i, 1] = vy
    vel[i, 2] = vz
    pos[i, 0] += dt * vx
    pos[i, 1] += dt * vy
    pos[i, 2] += dt * vz
    if not oriented[i]:
        for a in range(3):
            nvel[i, a] = 0.0
        return limited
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
    return limited


@njit(cache=True, inline="always")
def _row(force, i):
    """Row i of an (N,3) force; the empty (0,3) array stands for no force (no zeros read)."""
    if force.shape[0] == 0:
        return 0.0, 0.0, 0.0
    return force[i, 0], force[i, 1], force[i, 2]


@njit(cache=True, parallel=True)
def integrate(pos, nrm, vel, nvel, sz, active, oriented, f, g, beta, dt, lim):
    """Advance one step in place under external forces only: f, g (N,3) on positions /
    normals (an empty (0,3) array for none), the step limited to lim x size. Returns the
    number of particles whose step was limited."""
    limited = 0
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(f, i)
        gx, gy, gz = _row(g, i)
        limited += _advance(i, fx, fy, fz, 0.0, 0.0, 0.0, gx, gy, gz, pos, nrm, vel, nvel, sz,
                            active, oriented, beta, dt, 1.0, lim)
    return limited


@njit(cache=True, parallel=True)
def integrate_buffers(pos, nrm, vel, nvel, sz, active, oriented, rows, first, where, slot,
                      ext_f, ext_g, beta, dt, kick, lim):
    """Advance one step in place from the pair forces of ``potentials.pair_force_buffers``
    (rows, first, where: its ``ForceBuffers``, in sorted slots) plus the external forces
    ext_f, ext_g (N,3; an empty (0,3) array for none): the reduction and the update in
    one pass.

    Particle i sits in slot slot[i]; the loop runs in particle order, so only the force
    rows are read out of order. Returns the number of particles whose step was limited."""
    limited = 0
    for i in prange(pos.shape[0]):
        fx, fy, fz = _row(ext_f, i)
        gx, gy, gz = _row(ext_g, i)
        px, py, pz, nx, ny, nz = chunk_sum(rows, first, where, slot[i])
        limited += _advance(i, fx, fy, fz, px, py, pz, gx + nx, gy + ny, gz + nz,
                            pos, nrm, vel, nvel, sz, active, oriented, beta, dt, kick, lim)
    return limited


@njit(cache=True, parallel=True)
def integrate_sorted(pk, vk, act, rows, first, where, ext_f, ext_g, ref, beta, dt, kick, lim):
    """``integrate_buffers`` for a state kept in sorted slots (``sorted_state``): every
    array is indexed by slot, so each is read and written in order.

    Args:
        pk: (N, 8) packed particles (x y z nx ny nz size oriented), updated in place.
        vk: (N, 6) velocities of positions (0-2) and normals (3-5), updated in place.
        act: (N,) bool active flags.
        rows, first, where: the pair forces (``potentials.ForceBuffers``).
        ext_f, ext_g: (N, 3) external forces, or empty (0, 3) arrays for none.
        ref: (N, 3) positions at the last neighbor-list build.
        beta, dt: damping and time step.
        kick, lim: the limits of the pair-force kick and of the step per unit size
            (``Params.kick_limit``, ``Params.step_limit``, each x r(1,1)).

    Returns:
        (the largest squared distance of a particle from its ``ref`` position after the
        step, the number of particles whose step was limited).
    """
    pos, nrm, sz, ori = pk[:, 0:3], pk[:, 3:6], pk[:, 6], pk[:, 7]
    vel, nvel = vk[:, 0:3], vk[:, 3:6]
    moved = 0.0
    limited = 0
    for q in prange(pk.shape[0]):
        fx, fy, fz = _row(ext_f, q)
        gx, gy, gz = _row(ext_g, q)
        px, py, pz, nx, ny, nz = chunk_sum(rows, first, where, q)
        limited += _advance(q, fx, fy, fz, px, py, pz, gx + nx, gy + ny, gz + nz,
                            pos, nrm, vel, nvel, sz, act, ori, beta, dt, kick, lim)
        dx = pk[q, 0] - ref[q, 0]
        dy = pk[q, 1] - ref[q, 1]
        dz = pk[q, 2] - ref[q, 2]
        moved = max(moved, dx * dx + dy * dy + dz * dz)
    return moved, limited
