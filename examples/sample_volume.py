"""Sample a real brain volume into homogeneous and heterogeneous particles and render both
side by side (the thesis' figure 19, on data we can ship).

Run:  python examples/sample_volume.py [OUTPUT_FOLDER] [--data mni2] [--size 1]
      [--hetero 0.25] [--iterations 20]

Data (nothing downloaded): ``mni2`` / ``mni1``, nilearn's MNI152 brain at 2 / 1 mm (its
iso-surface 0.5 is the outer brain surface; needs nilearn), or ``anatomical``, nibabel's
33 x 41 x 25 slab (Otsu's iso level). Writes ``<data>_homogeneous.ply``,
``<data>_heterogeneous.ply`` and ``<data>_sampling.png`` (left: homogeneous, right:
heterogeneous, colored by size on one scale), and prints the counts and how much of the
homogeneous surface the heterogeneous discs cover (``surfels.coverage``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import surfels
from surfels import datasets
from surfels.coverage import coverage


def load(name: str):
    """(Volume, iso level or None) of a bundled data set."""
    if name == "anatomical":
        return surfels.read_volume(datasets.anatomical()), None
    if name in ("mni1", "mni2"):
        return datasets.mni_brain(resolution=float(name[3:])), 0.5
    raise SystemExit(f"--data must be anatomical, mni1 or mni2, got {name!r}")


def world(system: surfels.ParticleSystem) -> surfels.ParticleSystem:
    """A copy in the volume's units (scale 1), so two systems share one camera."""
    w = system.copy()
    w.positions = w.positions * w.scale
    w.sizes = w.sizes * w.scale
    w.scale = 1.0
    return w


def main() -> None:
    from surfels.render.animate import write_png

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("output", nargs="?", default=".", help="folder for the files")
    ap.add_argument("--data", default="mni2", help="anatomical, mni1 or mni2")
    ap.add_argument("--size", type=float, default=None,
                    help="particle size in voxels [1; 0.5 for anatomical]")
    ap.add_argument("--hetero", type=float, default=0.25, help="normal std-dev threshold")
    ap.add_argument("--iterations", type=int, default=20, help="settling iterations")
    args = ap.parse_args()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    vol, iso = load(args.data)
    size = args.size or (0.5 if args.data == "anatomical" else 1.0)
    homo = surfels.sample_volume(vol, size=size, iterations=args.iterations, iso=iso)
    het = surfels.sample_volume(vol, size=size, hetero=args.hetero, iterations=args.iterations,
                                iso=iso)
    surfels.save(homo, out / f"{args.data}_homogeneous.ply")
    surfels.save(het, out / f"{args.data}_heterogeneous.ply")
    views = [world(s) for s in (homo, het)]
    shape = (640, 520)
    cam = surfels.Camera().fit(views[0].positions, views[0].radii, aspect=shape[0] / shape[1])
    vrange = (float(views[0].sizes.min()), float(views[1].sizes.max()))
    images = [surfels.render_frame(w, camera=cam, size=shape, color="size", vrange=vrange)
              for w in views]
    png = out / f"{args.data}_sampling.png"
    write_png(np.concatenate(images, axis=1), png)
    c = coverage(homo, het)
    print(f"{vol.source}: homogeneous {homo.n} particles, heterogeneous {het.n} "
          f"({homo.n / het.n:.2f}x fewer, sizes {het.sizes.min():.0f}-{het.sizes.max():.1f}); "
          f"{100 * c.fraction:.2f} % of the homogeneous surface covered, centres within "
          f"{c.max_centre_distance:.2f} r(1,1) of it; wrote {png}")


if __name__ == "__main__":
    main()
