"""Benchmark: triangulation time against particle count (should grow linearly).

Triangulates spheres of 10k..100k particles (positions jittered by 0.05 rad so the
closing passes have work to do), reports the time of each stage and of the whole
``surfels.triangulate``, the time per particle, the ratio of the largest to the
smallest run (process CPU time, robust on a shared machine) against the particle
ratio, and the same-process reference: scipy's
ConvexHull (qhull) on the same points, which for points on a sphere is their Delaunay
surface triangulation.

``--real`` instead triangulates real data (``surfels.datasets``): nibabel's
anatomical.nii sampled as the README says (size 0.5, 10 settling steps; its Otsu surface
is cut open by the slab's faces), the same volume padded by one background voxel (a
closed surface), nilearn's MNI152 brain at 2 mm (iso 0.5), pymeshlab's scanned bone,
cow and bunny (size = diagonal / 100) and a sharp-edged annulus (trimesh's, 5 / 10 / 4,
size 0.5), and prints vertices, faces, components, boundary edges (all / on pieces of
>= 50 faces / of the largest piece), genus of the closed pieces and the time.

Usage:
    python benchmarks/bench_mesh.py [--sizes 10000,30000,100000] [--threads 1] [--repeat 3]
    python benchmarks/bench_mesh.py --real [--threads 1]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def sphere_of(n: int, seed: int = 0):
    import surfels

    a = surfels.rest_spacing(1.0)
    radius = math.sqrt(n * (math.sqrt(3) / 2) * a * a / (4 * math.pi))
    s = surfels.sphere(radius)
    rng = np.random.default_rng(seed)
    s.positions += rng.normal(size=s.positions.shape) * 0.05 * s.radii[:, None]
    return s


def best_of(fn, repeat: int, clock=time.perf_counter):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = clock()
        out = fn()
        best = min(best, clock() - t)
    return best, out


def run(sizes, threads: int, repeat: int) -> dict:
    import numba
    from scipy.spatial import ConvexHull

    import surfels
    from surfels.mesh.closing import close_holes, fill_three_cycles, select_manifold
    from surfels.mesh.triangulate import candidate_triangles

    numba.set_num_threads(threads)
    surfels.triangulate(sphere_of(500))  # compile / load the numba cache
    rows = {}
    print(f"triangulate, {threads} thread(s), best of {repeat}")
    print(f"{'N':>8} {'faces':>8} {'wall s':>8} {'cpu s':>8} {'cpu us/p':>8} {'cand s':>7} "
          f"{'select':>7} {'3-cyc':>7} {'close':>7} {'holes':>6} {'closed':>6} {'qhull s':>8}")
    for n in sizes:
        s = sphere_of(n)
        t_wall, mesh = best_of(lambda: surfels.triangulate(s), repeat)
        t_total, _ = best_of(lambda: surfels.triangulate(s), repeat, time.process_time)
        q = surfels.mesh_quality(mesh)
        pos, nrm = s.positions, s.normals
        t_c, (tri, sc) = best_of(lambda: candidate_triangles(pos, nrm, s.sizes), repeat)
        t_s, f1 = best_of(lambda: select_manifold(tri, sc, pos, nrm), repeat)
        t_3, f2 = best_of(lambda: fill_three_cycles(f1, pos, nrm), repeat)
        t_h, f3 = best_of(lambda: close_holes(f2, pos, nrm), repeat)
        t_q, _ = best_of(lambda: ConvexHull(pos), repeat)
        rows[s.n] = t_total
        print(f"{s.n:>8} {q.faces:>8} {t_wall:>8.3f} {t_total:>8.3f} {1e6 * t_total / s.n:>8.2f} "
              f"{t_c:>7.3f} "
              f"{t_s:>7.3f} {t_3:>7.3f} {t_h:>7.3f} {mesh.info['hole_fills']:>6} "
              f"{str(q.watertight):>6} {t_q:>8.3f}")
    ns = sorted(rows)
    if len(ns) > 1:
        lo, hi = ns[0], ns[-1]
        print(f"cpu time ratio {hi}/{lo} particles = {rows[hi] / rows[lo]:.2f} "
              f"(particle ratio {hi / lo:.2f}; linear scaling gives the same)")
    return rows


def real_data():
    """name -> sampled ParticleSystem of the real-data table (see the module)."""
    import trimesh
    from skimage.filters import threshold_otsu

    import surfels
    from surfels import datasets

    out = {}
    out["anatomical.nii"] = surfels.sample_volume(datasets.anatomical(), size=0.5, iterations=10)
    v = surfels.read_volume(datasets.anatomical())
    affine = v.affine.copy()
    affine[:3, 3] -= affine[:3, :3] @ np.ones(3)
    padded = surfels.Volume(np.pad(v.data, 1, constant_values=v.data.min()), affine, "padded")
    out["anatomical.nii, padded"] = surfels.sample_volume(padded, size=0.5, iterations=10,
                                                          iso=float(threshold_otsu(v.data)))
    out["MNI152 brain, 2 mm"] = surfels.sample_volume(datasets.mni_brain(2.0), iso=0.5,
                                                      size=1.0, iterations=10)
    for name in ("bone", "cow", "bunny"):
        scan = surfels.read_mesh(datasets.scanned_mesh(name))
        out[f"scanned {name}"] = surfels.sample_mesh(
            scan, size=float(np.linalg.norm(scan.extents)) / 100, iterations=10)
    out["annulus 5/10/4"] = surfels.sample_mesh(trimesh.creation.annulus(5.0, 10.0, 4.0),
                                                size=0.5, iterations=10)
    return out


def run_real(threads: int) -> None:
    import math

    import numba

    import surfels
    from surfels.mesh.quality import SMALL_COMPONENT_FACES

    numba.set_num_threads(threads)
    surfels.triangulate(sphere_of(500))
    print(f"real data, {threads} thread(s); boundary edges: all / on pieces of >= "
          f"{SMALL_COMPONENT_FACES} faces / of the largest piece")
    print(f"{'data':<24} {'particles':>9} {'vertices':>8} {'faces':>7} {'pieces':>6} "
          f"{'small':>5} {'boundary':>16} {'pinches':>7} {'genus (closed)':>14} {'s':>6}")
    for name, s in real_data().items():
        t0 = time.perf_counter()
        mesh = surfels.triangulate(s)
        dt = time.perf_counter() - t0
        q = mesh.quality()
        big = sum(b for f, b in zip(q.faces_per_component, q.boundary_edges_per_component)
                  if f >= SMALL_COMPONENT_FACES)
        genus = ",".join(f"{g:g}" for g, f in zip(q.genus_per_component, q.faces_per_component)
                         if not math.isnan(g) and f >= SMALL_COMPONENT_FACES) or "-"
        b = f"{q.boundary_edges} / {big} / {q.boundary_edges_per_component[0]}"
        print(f"{name:<24} {s.n:>9} {q.vertices:>8} {q.faces:>7} {q.components:>6} "
              f"{q.small_components:>5} {b:>16} {q.non_manifold_vertices:>7} {genus:>14} "
              f"{dt:>6.2f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,30000,100000")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--real", action="store_true", help="the real-data table instead")
    a = ap.parse_args(argv)
    if a.real:
        run_real(a.threads)
        return
    run([int(x) for x in a.sizes.split(",")], a.threads, a.repeat)


if __name__ == "__main__":
    main()
