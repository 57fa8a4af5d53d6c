"""The thesis' §7.2 table on nibabel's bundled test volume ``anatomical.nii``.

Homogeneous and heterogeneous particle counts for sizes {0.25, 0.5} x thresholds
{0.1, 0.15, 0.25}, with the heterogeneous system's mean distance to the homogeneous
one's surface (each heterogeneous centre to the tangent plane of its nearest
homogeneous particle, in voxels) and how close settled neighbours sit to
rad(a) + rad(b) (§5.3.2).

Run:  NUMBA_NUM_THREADS=1 python benchmarks/volume_table.py [--iterations K]
(no download: the volume ships inside the nibabel wheel).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.spatial import cKDTree

import surfels


def anatomical_path() -> str:
    import nibabel

    return os.path.join(os.path.dirname(nibabel.__file__), "tests", "data", "anatomical.nii")


def distance_to_surface(points, ref_points, ref_normals) -> np.ndarray:
    """Distance of each point to the tangent plane of its nearest reference particle."""
    _, idx = cKDTree(ref_points).query(points)
    return np.abs(np.sum((points - ref_points[idx]) * ref_normals[idx], axis=1))


def touching_ratio(system) -> np.ndarray:
    """|p_i - p_j| / (rad_i + rad_j) for each particle i and its nearest neighbour j
    (nearest measured in units of rad_i + rad_j)."""
    pos, rad = system.positions, system.radii
    k = min(12, system.n - 1)
    d, idx = cKDTree(pos).query(pos, k=k + 1)
    ratio = d[:, 1:] / (rad[:, None] + rad[idx[:, 1:]])
    return ratio.min(axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=10, help="settling iterations K")
    ap.add_argument("--sizes", default="0.25,0.5", help="comma-separated particle sizes")
    ap.add_argument("--thresholds", default="0.1,0.15,0.25", help="comma-separated thresholds")
    ap.add_argument("--free", action="store_true",
                    help="settle without the iso-surface constraint (the thesis' free smoothing)")
    args = ap.parse_args()
    sizes = [float(x) for x in args.sizes.split(",")]
    thresholds = [float(x) for x in args.thresholds.split(",")]
    attach = not args.free
    path = anatomical_path()
    vol = surfels.read_volume(path)
    voxel = float(vol.spacing.min())
    print(f"{os.path.basename(path)}: shape {vol.shape}, voxel {vol.spacing.tolist()} mm, "
          f"Otsu iso {surfels.volume.auto_iso(vol.data):.1f}, K = {args.iterations}, "
          f"{'free settling' if args.free else 'settling on the iso-surface'}\n")
    print("| size | threshold | homogeneous | heterogeneous | reduction | mean dist (voxels) "
          "| max size | nbr dist / (rad a + rad b) | time (s) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for size in sizes:
        t0 = time.perf_counter()
        homo = surfels.sample_volume(vol, size=size, iterations=args.iterations,
                                      attach=attach)
        t_h = time.perf_counter() - t0
        hw = homo.positions * homo.scale
        for thr in thresholds:
            t0 = time.perf_counter()
            het = surfels.sample_volume(vol, size=size, hetero=thr, iterations=args.iterations,
                                       attach=attach)
            t = time.perf_counter() - t0
            dist = distance_to_surface(het.positions * het.scale, hw, homo.normals) / voxel
            ratio = touching_ratio(het)
            print(f"| {size} | {thr} | {homo.n} | {het.n} | {homo.n / het.n:.2f}x | "
                  f"{dist.mean():.3f} | {het.sizes.max() * het.scale / (size * voxel):.1f} | "
                  f"{np.median(ratio):.3f} (p10 {np.percentile(ratio, 10):.2f}) | "
                  f"{t:.1f} (homog. {t_h:.1f}) |")


if __name__ == "__main__":
    main()
