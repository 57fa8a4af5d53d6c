"""Benchmark of the offscreen renderer: one frame of N particles (a sphere) at WxH.

Run: NUMBA_NUM_THREADS=2 python benchmarks/bench_render.py [--n 50000] [--size 800x600]
(surfels picks numba's TBB layer, else workqueue, never OpenMP first: that one
spin-waits, which costs 2-3x in wall time on a machine shared with other processes; the
line printed names the layer.)

Prints the time per frame (best and median of several), split into setup (numpy:
transforms, colors, boxes) and total, for supersample 1 and 2, particles and a
mesh of the same sphere. The target of issue 8 is < 0.1 s for 50k particles at
800x600.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _time(fn, repeats):
    """(best wall, median wall, median CPU) seconds; CPU sums all threads of the process,
    and shows the work done when the machine is shared and the wall clock waits."""
    fn()  # warm-up: numba compilation / cache load
    ts, cs = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    return min(ts), statistics.median(ts), statistics.median(cs)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50000, help="particles")
    ap.add_argument("--size", default="800x600", help="WxH pixels")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    import numba
    import trimesh

    import surfels
    from surfels.render import Camera, render_frame
    from surfels.render.frame import parse_size

    w, h = parse_size(args.size)
    # a sphere of about n particles of size 1: area per particle sqrt(3)/2 a^2
    a = surfels.rest_spacing(1.0)
    radius = float(np.sqrt(args.n * np.sqrt(3) / 2 * a * a / (4 * np.pi)))
    sph = surfels.sphere(radius, 1.0)
    cam = Camera.from_view().fit(sph.positions, sph.radii, aspect=w / h)
    import os

    render_frame(sph, cam, (w, h))  # compile / load the kernels before asking for the layer
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"renderer benchmark: {sph.n} particles (sphere r={radius:.1f}), {w}x{h}, "
          f"{numba.get_num_threads()} numba threads ({numba.threading_layer()}), "
          f"best/median of {args.repeats}; {os.cpu_count()} CPUs, load average {load:.1f}")
    rows = []
    for ss in (1, 2):
        rows.append((f"particles, supersample {ss}",
                     *_time(lambda: render_frame(sph, cam, (w, h), supersample=ss), args.repeats)))
    rows.append(("particles, color=curvature (incl. neighbor search)",
                 *_time(lambda: render_frame(sph, cam, (w, h), color="curvature"), args.repeats)))
    ortho = cam.copy()
    ortho.projection = "orthographic"
    ortho.fit(sph.positions, sph.radii, aspect=w / h)
    rows.append(("particles, orthographic", *_time(lambda: render_frame(sph, ortho, (w, h)),
                                                   args.repeats)))
    ico = trimesh.creation.icosphere(subdivisions=6, radius=radius)
    rows.append((f"mesh {len(ico.faces)} triangles, shaded+wire",
                 *_time(lambda: render_frame(None, cam, (w, h), mesh=ico, mesh_mode="both"),
                        args.repeats)))
    for name, best, med, cpu in rows:
        print(f"  {name:<52s} wall best {best * 1e3:7.1f} ms  median {med * 1e3:7.1f} ms"
              f"   CPU {cpu * 1e3:7.1f} ms")
    target = rows[0][1]
    print(f"target < 100 ms for 50k particles at 800x600: {'met' if target < 0.1 else 'MISSED'}"
          f" ({target * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
