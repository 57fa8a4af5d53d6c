"""Sample nibabel's bundled ``anatomical.nii`` into homogeneous and heterogeneous particles
and render both side by side (the thesis' figure 19, on the volume we can ship).

Run:  python examples/sample_volume.py [OUTPUT_FOLDER] [--size 0.5] [--hetero 0.25]

Writes ``anatomical_homogeneous.ply``, ``anatomical_heterogeneous.ply`` and
``anatomical_sampling.png`` (left: homogeneous, right: heterogeneous, colored by size).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import surfels


def main() -> None:
    import nibabel

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output", nargs="?", default=".", help="folder for the files")
    ap.add_argument("--size", type=float, default=0.5, help="particle size in voxels")
    ap.add_argument("--hetero", type=float, default=0.25, help="normal std-dev threshold")
    ap.add_argument("--iterations", type=int, default=10, help="settling iterations")
    args = ap.parse_args()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    path = os.path.join(os.path.dirname(nibabel.__file__), "tests", "data", "anatomical.nii")
    vol = surfels.read_volume(path)
    homo = surfels.sample_volume(vol, size=args.size, iterations=args.iterations)
    het = surfels.sample_volume(vol, size=args.size, hetero=args.hetero,
                                iterations=args.iterations)
    surfels.save(homo, out / "anatomical_homogeneous.ply")
    surfels.save(het, out / "anatomical_heterogeneous.ply")
    # render both in world units with the same camera
    views = []
    for s in (homo, het):
        w = s.copy()
        w.positions = w.positions * w.scale
        w.sizes = w.sizes * w.scale
        w.scale = 1.0
        views.append(w)
    from surfels.render.animate import write_png

    size = (640, 520)
    cam = surfels.Camera().fit(views[0].positions, views[0].radii, aspect=size[0] / size[1])
    vrange = (float(views[0].sizes.min()), float(views[1].sizes.max()))
    images = [surfels.render_frame(w, camera=cam, size=size, color="size", vrange=vrange)
              for w in views]
    write_png(np.concatenate(images, axis=1), out / "anatomical_sampling.png")
    print(f"homogeneous {homo.n} particles, heterogeneous {het.n} "
          f"({homo.n / het.n:.2f}x fewer); wrote {out / 'anatomical_sampling.png'}")


if __name__ == "__main__":
    main()
