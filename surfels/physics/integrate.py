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


@njit(cache=True, inline="always")
def mass_of(size):
    """Disc area pi rad^2 with rad = sqrt(3) size / 2 (EQ 32): 3 pi size^2 / 4."""
    return 0.75 * math.pi * size * size


@njit(cache=True, parallel=True)
def integrate(pos, nrm, vel, nvel, sz, active, oriented, f, g, beta, dt):
    """Advance one step in place; f, g (N,3) are the total forces on positions / normals.

    """
    n = pos.shape[0]
    for i in prange(n):
        if not active[i]:
            for a in range(3):
                vel[i, a] = 0.0
                nvel[i, a] = 0.0
            continue
        m = mass_of(sz[i])
        damp = 1.0 / (1.0 + dt * beta / m)
        for a in range(3):
            v = (vel[i, a] + dt * f[i, a] / m) * damp
            vel[i, a] = v
            pos[i, a] += dt * v
        if not oriented[i]:
            for a in range(3):
                nvel[i, a] = 0.0
            continue
        gn = g[i, 0] * nrm[i, 0] + g[i, 1] * nrm[i, 1] + g[i, 2] * nrm[i, 2]
        norm2 = 0.0
        for a in range(3):
            w = (nvel[i, a] + dt * (g[i, a] - gn * nrm[i, a]) / m) * damp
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
