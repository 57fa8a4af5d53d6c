"""Why settled spheres facet (issue 17 item 2): the sheet's stiffnesses and settled shapes.

For a set of physics parameters this prints

* the flat sheet's stretching moduli (2-D bulk B, shear mu, Young's Y = 4 B mu / (B + mu))
  and its bending moduli (kappa from a cylinder, the Gaussian kappa_G from a sphere),
  measured with ``surfels.energy`` on a lattice patch bent onto a cylinder / sphere of
  radius 80 (the centre particle's pair energy, so the patch's rim does not count);
* the Foeppl-von Karman number gamma = Y R^2 / kappa for R = 10 and 20;
* the radial standard deviation (% of the mean radius) and the axis ratio of the
  settled ``surfels.sphere(R)`` and of a geodesic sphere (icosahedron, class I, only its
  12 five-fold disclinations: 492 particles for R = 10, 1,962 for R = 20) after 300 and
  1,500 steps, and the five-, seven- and eight-neighbour particles of each (the
  Delaunay triangulation of the positions projected on a sphere).

Usage::

    python benchmarks/sphere_shape.py                     # the defaults
    python benchmarks/sphere_shape.py c_lj=0.1 sigma=1.25 # any Params fields
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.spatial import ConvexHull

import surfels
from surfels.shapes import relax_on_surface
from surfels.system import R11, ParticleSystem


def geodesic_directions(h: int) -> np.ndarray:
    """(10 h^2 + 2, 3) unit vectors: an icosahedron's faces cut into h x h triangles."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 dtype=float)
    v /= np.linalg.norm(v, axis=1)[:, None]
    pts = []
    for a, b, c in ConvexHull(v).simplices:
        for i in range(h + 1):
            for j in range(h + 1 - i):
                pts.append(v[a] + i / h * (v[b] - v[a]) + j / h * (v[c] - v[a]))
    p = np.array(pts)
    p /= np.linalg.norm(p, axis=1)[:, None]
    _, first = np.unique(np.round(p, 8), axis=0, return_index=True)
    return p[np.sort(first)]


def geodesic_sphere(h: int, radius: float, params=None) -> ParticleSystem:
    """A sphere with exactly 12 lattice defects, relaxed on the sphere (radius breathing)."""
    u = geodesic_directions(h)
    s = ParticleSystem(radius * u, u.copy())

    def project(p):
        w = p / np.linalg.norm(p, axis=1)[:, None]
        return np.linalg.norm(p, axis=1).mean() * w, w

    return relax_on_surface(s, project, 100, params)


def coordination(positions: np.ndarray) -> dict[int, int]:
    """{neighbour count: particles} of the spherical Delaunay triangulation."""
    u = positions - positions.mean(axis=0)
    u /= np.linalg.norm(u, axis=1)[:, None]
    tri = ConvexHull(u).simplices
    e = np.unique(np.sort(np.r_[tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]], axis=1), axis=0)
    deg = np.bincount(e.ravel(), minlength=len(positions))
    return {k: int(c) for k, c in enumerate(np.bincount(deg)) if c and k != 6}


def shape(positions: np.ndarray) -> tuple[float, float, float]:
    """(radial std in % of the mean radius, mean radius, longest / shortest axis)."""
    p = positions - positions.mean(axis=0)
    r = np.linalg.norm(p, axis=1)
    ax = np.sqrt(np.linalg.eigvalsh(p.T @ p / len(p)))
    return 100 * r.std() / r.mean(), float(r.mean()), float(ax[-1] / ax[0])


def _centre_energy(pos, nrm, params):
    """Energy of the pairs of particle 0 (the patch's centre)."""
    return (surfels.energy(ParticleSystem(pos, nrm), params)
            - surfels.energy(ParticleSystem(pos[1:], nrm[1:]), params))


def moduli(params) -> dict[str, float]:
    """Stretching and bending moduli of a flat triangular sheet at its rest spacing.

    Energy densities per undeformed area A0 = sqrt(3)/2 a^2: a dilation e gives 2 B e^2,
    a pure shear (e, -e) 2 mu e^2, a cylinder of radius rho kappa / (2 rho^2), a sphere
    (2 kappa + kappa_G) / rho^2.
    """
    a = surfels.rest_spacing(1.0, params)
    i, j = np.meshgrid(np.arange(-12, 13), np.arange(-12, 13))
    x, y = ((i + 0.5 * j) * a).ravel(), (j * np.sqrt(3) / 2 * a).ravel()
    keep = np.hypot(x, y) < 6.5 * a
    x, y = x[keep], y[keep]
    order = np.argsort(np.hypot(x, y))
    x, y = x[order], y[order]
    area = np.sqrt(3) / 2 * a * a
    up = np.tile([0.0, 0.0, 1.0], (x.size, 1))

    def flat(exx, eyy):
        return _centre_energy(np.c_[x * (1 + exx), y * (1 + eyy), 0 * x], up, params) / 2 / area

    f0, d = flat(0, 0), 1e-3
    bulk = (flat(d, d) + flat(-d, -d) - 2 * f0) / (4 * d * d)
    shear = (flat(d, -d) + flat(-d, d) - 2 * f0) / (4 * d * d)
    rho = 80.0
    th = x / rho
    cyl = _centre_energy(np.c_[rho * np.sin(th), y, rho * (1 - np.cos(th))],
                         np.c_[-np.sin(th), 0 * th, np.cos(th)], params) / 2 / area - f0
    kappa = 2 * rho * rho * cyl
    th, ph = np.hypot(x, y) / rho, np.arctan2(y, x)
    u = np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), -np.cos(th)]
    sph = _centre_energy(np.array([0, 0, rho]) + rho * u, -u, params) / 2 / area - f0
    return {"spacing": a / R11, "B": bulk, "mu": shear, "Y": 4 * bulk * shear / (bulk + shear),
            "kappa": kappa, "kappa_G": rho * rho * sph - 2 * kappa}


def settle(system, params, steps=(300, 1500)) -> list[tuple[float, float, float]]:
    """shape() of the system after each number of steps."""
    sim, done, out = surfels.Simulation(system, params), 0, []
    for n in steps:
        sim.step(n - done)
        done = n
        out.append(shape(system.positions))
    return out


def main(argv: list[str]) -> None:
    fields = {}
    for arg in argv:
        name, _, value = arg.partition("=")
        try:
            fields[name] = float(value)
        except ValueError:
            fields[name] = value   # a string field, e.g. precision=mixed
    params = surfels.Params(**fields)
    m = moduli(params)
    print(f"Params({fields}): rest spacing {m['spacing']:.4f} r(1,1); B {m['B']:.2f}, "
          f"mu {m['mu']:.2f}, Y {m['Y']:.2f}; kappa {m['kappa']:.3f}, kappa_G "
          f"{m['kappa_G']:.3f}; gamma = Y R^2 / kappa: R = 10 {m['Y'] * 100 / m['kappa']:.0f}, "
          f"R = 20 {m['Y'] * 400 / m['kappa']:.0f}")
    for radius, h in ((10.0, 7), (20.0, 14)):
        for name, make in (("surfels.sphere", lambda: surfels.sphere(radius, params=params)),
                           ("geodesic", lambda: geodesic_sphere(h, radius, params))):
            t = time.perf_counter()
            s = make()
            before = coordination(s.positions)
            (a, _, xa), (b, rb, xb) = settle(s, params)
            print(f"  R = {radius:g} {name:15s} n {s.n:5d}: radial std {a:.2f} % (300 steps), "
                  f"{b:.2f} % (1,500); axes {xa:.3f}, {xb:.3f}; radius {rb:.2f}; defects "
                  f"{before} -> {coordination(s.positions)} ({time.perf_counter() - t:.1f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
