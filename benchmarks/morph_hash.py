"""Bit-identity check of the morph: sha of positions / normals and the count.

Usage: NUMBA_NUM_THREADS=1 PYTHONPATH=<tree> python benchmarks/morph_hash.py [prim|real|both]
Prints one line per morph; equal lines on two trees mean identical trajectories.
"""

import hashlib
import sys
import time

import numpy as np

import surfels
from surfels.morph import Morph
from surfels.morph.specs import real_shape, sphere_for


def digest(m):
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(m.system.positions).tobytes())
    h.update(np.ascontiguousarray(m.system.normals).tobytes())
    return h.hexdigest()[:16]


def main(which):
    if which in ("prim", "both"):
        m = Morph(surfels.sphere(radius=21.3), surfels.torus(major=18, minor=8))
        t, c = time.perf_counter(), time.process_time()
        m.step(500)
        print(f"prim n={m.system.n} sha={digest(m)} ({time.perf_counter() - t:.1f} s wall, "
              f"{time.process_time() - c:.1f} s cpu)", flush=True)
    if which in ("real", "both"):
        dst = real_shape("bunny", 0.35)
        m = Morph(sphere_for(dst), dst)
        t, c = time.perf_counter(), time.process_time()
        m.step(400)
        print(f"real n={m.system.n} sha={digest(m)} ({time.perf_counter() - t:.1f} s wall, "
              f"{time.process_time() - c:.1f} s cpu)", flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "both")
