"""Primitive particle systems: plane sheet, sphere, torus, single particles (thesis §6.1.1).

Every shape is covered evenly at the rest spacing of a flat sheet, a_eq, so settling
barely moves it. a_eq is slightly below r(1,1) (0.9906 r(1,1) with the default Params):
in a sheet, second and third neighbors inside the 3 r cutoff pull a little. Curved
shapes start from a near-even lattice (Fibonacci sphere, staggered torus rings) and are
then relaxed for ``relax_steps`` steps with every particle held on the exact surface,
which evens out the spacing without changing the shape.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import ValidationError
from .params import Params
from .system import R11, ParticleSystem
from .validate import particle_size, vec3


@lru_cache(maxsize=32)
def _rest_spacing(n: float, m: float, cutoff: float) -> float:
    from scipy.optimize import minimize_scalar

    i, j = np.meshgrid(np.arange(-8, 9), np.arange(-8, 9))
    d = np.hypot(i + 0.5 * j, j * np.sqrt(3) / 2).ravel()
    d = d[d > 0]
    rc = cutoff * R11

    def e(a):
        r = d * a
        r = r[r < rc]
        return np.sum(m * (R11 / r) ** n - n * (R11 / r) ** m)

    return float(minimize_scalar(e, bounds=(0.8 * R11, 1.05 * R11), method="bounded",
                                 options={"xatol": 1e-10}).x)


def rest_spacing(size: float = 1.0, params: Params | None = None) -> float:
    """Center distance of neighbors in a flat, settled triangular sheet of one size.

    Args:
        size: particle size.
        params: LJ exponents and cutoff (default Params()).

    Returns:
        Spacing in length units (about 0.9906 r(1,1) size for the defaults).
    """
    p = params or Params()
    return _rest_spacing(p.lj_n, p.lj_m, p.cutoff) * size


def plane(nx: int = 10, ny: int = 10, size: float = 1.0, center=(0.0, 0.0, 0.0),
          params: Params | None = None) -> ParticleSystem:
    """A flat nx x ny sheet in the z = center_z plane, normals +z (the thesis' default 10x10).

    Rows are offset by half a spacing (a triangular lattice, the sheet's rest state).
    """
    if int(nx) != nx or int(ny) != ny or nx < 1 or ny < 1:
        raise ValidationError(f"plane needs integer nx, ny >= 1, got {nx}, {ny}")
    particle_size(size)
    c = vec3("center", center)
    a = rest_spacing(size, params)
    jj, ii = np.meshgrid(np.arange(int(ny)), np.arange(int(nx)), indexing="ij")
    x = (ii + 0.5 * (jj % 2)) * a
    y = jj * a * np.sqrt(3) / 2
    pos = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    pos -= pos.mean(axis=0)
    pos += c
    nrm = np.tile([0.0, 0.0, 1.0], (pos.shape[0], 1))
    return ParticleSystem(pos, nrm, np.full(pos.shape[0], float(size)))


def relax_on_surface(system: ParticleSystem, project, steps: int,
                     params: Params | None = None) -> ParticleSystem:
    """Settle ``system`` while holding it on a surface; returns it (edited in place).

    Args:
        system: particles near the surface.
        project: maps positions (N,3) to (closest surface points (N,3), unit normals (N,3)).
        steps: simulation steps; after each, particles are projected back and their
            velocities made tangent.
        params: physics constants.
    """
    from .physics.simulation import Simulation

    def hold(sim):
        s = sim.system
        s.positions[:], s.normals[:] = project(s.positions)
        v = s.velocities
        v -= np.einsum("ij,ij->i", v, s.normals)[:, None] * s.normals
        s.normal_velocities[:] = 0.0

    if steps > 0 and system.n > 1:
        sim = Simulation(system, params)
        sim.hooks.append(hold)
        sim.step(int(steps))
        hold(sim)
        system.velocities[:] = 0.0
    return system


def _fibonacci(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + np.sqrt(5)) * k
    rho = np.sqrt(np.clip(1 - z * z, 0, 1))
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def sphere(radius: float, size: float = 1.0, center=(0.0, 0.0, 0.0),
           params: Params | None = None, relax_steps: int = 100) -> ParticleSystem:
    """A sphere of the given radius, evenly covered, outward normals.

    A Fibonacci lattice is relaxed on a sphere whose radius may breathe (it follows the
    particles' mean distance), which finds the radius at which that many particles are
    at rest; the count is then corrected so that radius is ``radius``, relaxed again and
    scaled onto ``radius`` exactly. Settling therefore keeps the radius.

    Args:
        radius: sphere radius (length units).
        size: particle size.
        center: (3,) center.
        params: physics constants (spacing and relaxation).
        relax_steps: steps of each on-surface relaxation (0: the raw Fibonacci lattice).
    """
    if not np.isfinite(radius) or radius <= 0:
        raise ValidationError(f"sphere radius must be finite and > 0, got {radius}")
    particle_size(size)
    c = vec3("center", center)
    a = rest_spacing(size, params)
    n = max(1, int(round(4 * np.pi * radius ** 2 / (np.sqrt(3) / 2 * a * a))))

    def project(p):
        u = p - c
        r = np.linalg.norm(u, axis=1)
        u /= r[:, None]
        return c + r.mean() * u, u

    def relaxed(count):
        nrm = _fibonacci(count)
        system = ParticleSystem(c + radius * nrm, nrm, np.full(count, float(size)))
        relax_on_surface(system, project, relax_steps, params)
        return system, float(np.linalg.norm(system.positions - c, axis=1).mean())

    system, r_eq = relaxed(n)
    if relax_steps > 0 and n > 12:
        n2 = max(1, int(round(n * (radius / r_eq) ** 2)))
        if n2 != n:
            system, r_eq = relaxed(n2)
    u = system.normals
    system.positions = c + radius * u
    return system


def torus(major: float, minor: float, size: float = 1.0, center=(0.0, 0.0, 0.0),
          params: Params | None = None, relax_steps: int = 100) -> ParticleSystem:
    """A torus about the z axis (tube radius ``minor`` around a circle of radius ``major``).

    Rings around the tube are spaced about a * sqrt(3)/2 apart (an even number of them);
    each ring holds the particles of its strip at the sheet's density, every other ring
    offset by half a slot; then the lattice is relaxed on the torus.
    """
    for name, v in (("major", major), ("minor", minor)):
        if not np.isfinite(v) or v <= 0:
            raise ValidationError(f"torus {name} radius must be finite and > 0, got {v}")
    if minor >= major:
        raise ValidationError(f"torus minor radius ({minor}) must be below the major ({major})")
    particle_size(size)
    c = vec3("center", center)
    a = rest_spacing(size, params)
    if 2 * np.pi * minor < 3 * a:
        raise ValidationError(
            f"particle size {size:g} is too large for a torus tube of radius {minor:g}: fewer "
            f"than 3 particles fit around it (use size <= {2 * np.pi * minor / (3 * a / size):.3g})")
    # rings around the tube, an even number so that the stagger closes; each ring holds
    # the particles of its strip of area (2 pi ring) x (ring spacing) at the sheet density
    cell = np.sqrt(3) / 2 * a * a
    nv = max(4, 2 * int(round(np.pi * minor / (a * np.sqrt(3) / 2))))
    h = 2 * np.pi * minor / nv
    pts, nrms = [], []
    for q in range(nv):
        v = 2 * np.pi * q / nv
        ring = major + minor * np.cos(v)
        nu = max(3, int(round(2 * np.pi * ring * h / cell)))
        u = 2 * np.pi * (np.arange(nu) + 0.5 * (q % 2)) / nu
        nx, ny, nz = np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.full(nu, np.sin(v))
        nrms.append(np.stack([nx, ny, nz], axis=1))
        pts.append(np.stack([ring * np.cos(u), ring * np.sin(u), np.full(nu, minor * np.sin(v))],
                            axis=1))
    pos = np.concatenate(pts) + c
    nrm = np.concatenate(nrms)
    system = ParticleSystem(pos, nrm, np.full(pos.shape[0], float(size)))

    def project(p):
        q = p - c
        ring = np.hypot(q[:, 0], q[:, 1])
        ring = np.where(ring < 1e-12, 1e-12, ring)
        core = np.stack([q[:, 0] / ring * major, q[:, 1] / ring * major, np.zeros(len(q))], 1)
        u = q - core
        u /= np.linalg.norm(u, axis=1)[:, None]
        return c + core + minor * u, u

    return relax_on_surface(system, project, relax_steps, params)


def particle(position, normal=(0.0, 0.0, 1.0), size: float = 1.0) -> ParticleSystem:
    """A system of one particle."""
    particle_size(size)
    return ParticleSystem(vec3("position", position).reshape(1, 3),
                          np.asarray(normal, dtype=np.float64).reshape(1, 3), [float(size)])
