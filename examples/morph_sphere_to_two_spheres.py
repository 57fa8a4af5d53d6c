"""Thesis figures 4 and 7: a sphere pulled into two spheres at a small and a large eps.

The small eps (0.01) stretches a neck like taffy that thins over many frames before it
rips; the large eps (0.1) rips early and abruptly. Prints the neck (particles within one
unit of the mid-plane) over time and writes frames to eps_0.01/ and eps_0.1/.

    NUMBA_NUM_THREADS=1 python examples/morph_sphere_to_two_spheres.py
"""

from pathlib import Path

import numpy as np

import surfels
from surfels.morph.metrics import component_count


def main() -> None:
    src = surfels.sphere(10.0)
    dst = surfels.ParticleSystem.concatenate([surfels.sphere(7.0, center=(-9.5, 0, 0)),
                                              surfels.sphere(7.0, center=(9.5, 0, 0))])
    for eps in (0.01, 0.1):
        m = surfels.Morph(src, dst, epsilon=eps, eps_max=max(eps, 0.3), macro_frames=0)
        out = Path(f"eps_{eps:g}")
        res = m.run(every=20, out_dir=out)
        necks = []
        for f in res.frames:
            fr = surfels.load(f)
            necks.append(int(np.sum(np.abs(fr.positions[:, 0]) < 1.0)))
        rip = int(np.argmax(np.array(res.frame_components) >= 2))
        print(f"eps {eps:g}: {res.summary()}")
        print(f"  neck every 20 iterations: {necks[:rip + 2]} (rip at frame {rip}, "
              f"components {component_count(res.final)})")


if __name__ == "__main__":
    main()
