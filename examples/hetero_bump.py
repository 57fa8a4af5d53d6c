"""A plane with a bump made heterogeneous (thesis §7.1): the flat part collapses into a
few large particles, the bump keeps small ones. Renders before/after, colored by size.

Run:  python examples/hetero_bump.py [OUTPUT.png] [--threshold 0.1] [--iterations 200]
"""

from __future__ import annotations

import argparse

import numpy as np

import surfels


def bump_plane(n: int = 30, height: float = 5.0, width: float = 3.0) -> surfels.ParticleSystem:
    """Size-1 sheet with z = height exp(-r^2 / (2 width^2)) and its analytic normals."""
    s = surfels.plane(n, n, size=1.0)
    x, y = s.positions[:, 0], s.positions[:, 1]
    z = height * np.exp(-(x * x + y * y) / (2 * width ** 2))
    nrm = np.stack([x / width ** 2 * z, y / width ** 2 * z, np.ones_like(x)], axis=1)
    return surfels.ParticleSystem(np.stack([x, y, z], axis=1), nrm, s.sizes)


def main() -> None:
    from surfels.render.animate import write_png

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output", nargs="?", default="hetero_bump.png")
    ap.add_argument("--threshold", type=float, default=0.1)
    ap.add_argument("--iterations", type=int, default=200, help="settling after merging")
    args = ap.parse_args()
    src = bump_plane()
    het = surfels.heterogenize(src, args.threshold)
    surfels.Simulation(het).step(args.iterations)
    size = (560, 420)
    cam = surfels.Camera()
    cam.eye = np.array([0.0, -70.0, 45.0])
    cam.target = np.zeros(3)
    cam.up = np.array([0.0, 0.0, 1.0])
    cam.fit(src.positions, src.radii, aspect=size[0] / size[1])
    vrange = (1.0, float(het.sizes.max()))
    images = [surfels.render_frame(s, camera=cam, size=size, color="size", vrange=vrange)
              for s in (src, het)]
    write_png(np.concatenate(images, axis=1), args.output)
    print(f"{src.n} size-1 particles -> {het.n} particles, sizes {het.sizes.min():.2f}.."
          f"{het.sizes.max():.2f}; wrote {args.output}")


if __name__ == "__main__":
    main()
