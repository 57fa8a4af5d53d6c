"""Color through the morph (issue 23, thesis §10): a two-tone sphere into a textured bunny.

The source is a sphere whose upper hemisphere is orange and lower one teal; the
destination is pymeshlab's textured Stanford bunny (``bunny10k_textured.obj`` with its
texture image ``TextureDouble_A.png``, a real textured scan shipped in the pymeshlab
wheel), sampled so every particle takes the texture's color at its position (through
the mesh's UVs). The morph blends every particle's color from its source color to its
destination set's by its own progress (``surfels/morph/looks.py``: births take their
parent set's color and blend, deaths drop theirs), so the colors arrive as the shape
does; a converged morph's last frame shows the bunny's colors. The frames are rendered
with ``color="rgb"`` into an MP4 and a contact sheet, and the script prints how far the
frames' colors are from the destination's (the mean color distance of each particle to
its nearest destination particle, in 0..255 units) and its wall time.

    NUMBA_NUM_THREADS=1 python examples/color_morph.py OUT/ [--size 30] [--iterations 3000]

Writes OUT/frames/frame_NNNN.ply, OUT/color_morph.mp4 and OUT/contact_sheet.png (up to
nine frames spread over the color change, and the destination).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import surfels
from surfels.datasets import scanned_mesh

ORANGE, TEAL = (0.95, 0.55, 0.1), (0.05, 0.55, 0.6)


def bunny(extent: float) -> surfels.ParticleSystem:
    """The textured bunny sampled into about size-1 particles, ``extent`` units across,
    centred at the origin, with the texture's colors (scale 1: model = world)."""
    import trimesh

    mesh = trimesh.load(scanned_mesh("bunny"), force="mesh")
    step = float(mesh.extents.max()) / extent  # mesh length of one unit
    s = surfels.sample_mesh(mesh, size=step, iterations=10)
    world = s.positions * s.scale
    centre = 0.5 * (world.min(axis=0) + world.max(axis=0))
    return surfels.ParticleSystem((world - centre) / step, s.normals, s.sizes * s.scale / step,
                                  colors=s.colors)


def two_tone_sphere(radius: float) -> surfels.ParticleSystem:
    s = surfels.sphere(radius)
    s.set_colors(np.where(s.positions[:, 2:3] > 0, ORANGE, TEAL))
    return s


def color_gap(a: surfels.ParticleSystem, b: surfels.ParticleSystem) -> float:
    """Mean |color difference| (0..255) of each particle of ``a`` to its nearest in ``b``."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(b.positions).query(a.positions)
    return float(np.abs(a.colors - b.colors[idx]).mean() * 255)


def transition(gaps, tiles: int = 7) -> np.ndarray:
    """Indices of ``tiles`` frames spread over the color change: the first and last frame
    and those whose color gap (one per frame) is nearest to evenly spaced levels between
    the first frame's and the last frame's (the change is quick; frames evenly spaced in
    iterations would show it in one tile)."""
    gaps = np.asarray(gaps, dtype=np.float64)
    levels = np.linspace(gaps[0], gaps[-1], tiles)
    pick = [int(np.argmin(np.abs(gaps - g))) for g in levels]
    return np.unique(np.concatenate([[0], pick, [gaps.size - 1]]))


def contact_sheet(frames, path: Path, destination=None, columns: int = 4, pick=None,
                  size=(240, 180)) -> Path:
    """The frames ``pick`` (default: seven spread over the morph) and the ``destination``
    last, rendered with one camera in their own colors, tiled in rows."""
    import imageio.v3 as iio

    from surfels.render.animate import fit_camera, load_frames

    if pick is None:
        pick = np.unique(np.linspace(0, len(frames) - 1, 7).round().astype(int))
    loaded = load_frames([frames[k] for k in pick])
    camera = fit_camera(loaded, size, None, (30, 15), "perspective", 1.0)
    if destination is not None:
        loaded.append(([destination], []))
    images = [surfels.render_frame(systems, camera, size, color="rgb") for systems, _ in loaded]
    while len(images) % columns:
        images.append(np.full_like(images[0], 255))
    rows = [np.concatenate(images[r:r + columns], axis=1) for r in range(0, len(images), columns)]
    iio.imwrite(path, np.concatenate(rows, axis=0))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--size", type=float, default=30.0, help="bunny extent in particle sizes")
    ap.add_argument("--iterations", type=int, default=3000, help="most morph iterations")
    ap.add_argument("--every", type=int, default=20, help="a frame every this many iterations")
    args = ap.parse_args()
    t0 = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    dst = bunny(args.size)
    src = two_tone_sphere(0.3 * args.size)
    print(f"source: sphere, {src.n} particles; destination: textured bunny, {dst.n} particles")
    res = surfels.Morph(src, dst).run(max_iterations=args.iterations, every=args.every,
                                      out_dir=args.out / "frames")
    print(res.summary())
    frames = [Path(f) for f in res.frames]  # this run's (not older files in the folder)
    gaps = [color_gap(surfels.load(f), dst) for f in frames]
    pick = transition(gaps)
    its = [k * args.every for k in range(len(frames) - 1)] + [res.iterations]  # frame -> iteration
    print("mean color gap to the destination (0..255) by iteration: " + ", ".join(
        f"{its[k]}: {gaps[k]:.1f}" for k in pick))
    mp4 = surfels.render_animation([str(f) for f in frames], args.out / "color_morph.mp4",
                                   size=(480, 360), color="rgb", view=(30, 15))
    sheet = contact_sheet(frames, args.out / "contact_sheet.png", dst, pick=pick)
    print(f"wrote {mp4}, {sheet} ({len(frames)} frames) in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
