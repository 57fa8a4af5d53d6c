"""Thesis figure 2: macro + micro. A cylinder with a bump, lying along y, turns onto an
upright plain cylinder (EIGEN alignment, applied over 100 frames) while its bump fades.

    NUMBA_NUM_THREADS=1 python examples/morph_bumped_cylinder.py
"""

import numpy as np

import surfels
from surfels.morph import principal_axes
from surfels.morph.specs import cylinder


def main() -> None:
    dst = cylinder(5.0, 24.0)
    src = cylinder(5.0, 24.0, bump=2.5)
    src.apply_rotation(surfels.rotation_matrix((1, 0, 0), 90.0), np.zeros(3))
    m = surfels.Morph(src, dst, macro_frames=100)
    print(f"macro: EIGEN rotation of {m.macro.angle_deg:.1f} degrees over 100 frames")
    res = m.run(every=10, out_dir="bumped_cylinder")
    for k in (0, 5, 10, len(res.frames) - 1):
        fr = surfels.load(res.frames[k])
        c, axes, _ = principal_axes(fr)
        tilt = np.degrees(np.arccos(abs(axes[2, 0])))
        q = fr.positions - c
        radial = np.linalg.norm(q - np.outer(q @ axes[:, 0], axes[:, 0]), axis=1)
        bump = radial.max() - np.median(radial)
        print(f"frame {k:3d}: long axis {tilt:5.1f} deg from z, bump height {bump:4.2f}")
    print(res.summary())


if __name__ == "__main__":
    main()
