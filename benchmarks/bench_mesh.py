"""Benchmark: triangulation time against particle count (should grow linearly).

Triangulates spheres of 10k..100k particles (positions jittered by 0.05 rad so the
closing passes have work to do), reports the time of each stage and of the whole
``surfels.triangulate``, the time per particle, the ratio of the largest to the
smallest run (process CPU time, robust on a shared machine) against the particle
ratio, and the same-process reference: scipy's
ConvexHull (qhull) on the same points, which for points on a sphere is their Delaunay
surface triangulation.

Usage:
    python benchmarks/bench_mesh.py [--sizes 10000,30000,100000] [--threads 1] [--repeat 3]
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10000,30000,100000")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    run([int(x) for x in a.sizes.split(",")], a.threads, a.repeat)


if __name__ == "__main__":
    main()
