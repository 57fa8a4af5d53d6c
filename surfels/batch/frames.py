"""Animation frames rendered on Dask workers, encoded in order on the client.

The frames stay where the workers loaded them (and triangulated them, for ``--mesh``),
in chunks of up to ``CHUNK_MAX``; the client gathers only what one camera and one
colormap need: each chunk's bounding box and scalar range, then its largest distance
from the common center. So the camera
is the one ``render_animation`` fits to every frame (``bounding_sphere`` of all their
points, computed as exact min/max reductions: the images are the same as a serial
render's, bit for bit).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


CHUNK_MAX = 8
"""Most frames one task handles (fewer, larger tasks: a task's round trip costs
milliseconds on a loaded host; several chunks per worker keep the load balanced)."""


def _load(paths, mesh: bool, color) -> list:
    """On a worker: frame files -> [(systems, meshes, color values)] per file (values
    None while ``color`` is ``None`` / ``"auto"``: ``_values`` adds them once resolved)."""
    from ..render.animate import _split, load_scene_file
    from ..system import ParticleSystem

    out = []
    for path in paths:
        item = load_scene_file(path)
        if mesh and isinstance(item, ParticleSystem):
            from ..mesh import triangulate

            item = triangulate(item)
        systems, meshes = _split(item)
        out.append((systems, meshes, None))
    return out if _auto(color) else _values(out, color)


def _auto(color) -> bool:
    return color is None or (isinstance(color, str) and color.lower() == "auto")


def _colored(frames) -> bool:
    """On a worker: whether some particle system of a chunk of frames has colors."""
    return any(s.colors is not None for f in frames for s in f[0])


def _values(frames, color) -> list:
    """On a worker: the chunk's frames with the color values of ``color`` (resolved)."""
    from ..render.colors import attribute_values

    return [(systems, meshes, attribute_values(systems, color, None))
            for systems, meshes, _ in frames]


def _points(frames, disc_scale: float):
    """Every point of a chunk of frames that must stay in view (N, 3), and its radius."""
    from ..render.frame import scene_points

    return scene_points([s for f in frames for s in f[0]], [m for f in frames for m in f[1]],
                        disc_scale)


def _extent(frames, disc_scale: float):
    """Over a chunk of frames: (lo (3,), hi (3,)) of their points grown by their radii
    (None: no points) and (vmin, vmax) of their scalar color values (None: none)."""
    from ..render.colors import scalar_range

    pts, rad = _points(frames, disc_scale)
    box = None if pts.shape[0] == 0 else ((pts - rad[:, None]).min(axis=0),
                                          (pts + rad[:, None]).max(axis=0))
    return box, scalar_range([v for f in frames for v in f[2]])


def _reach(frames, center, disc_scale: float) -> float:
    """The chunk's largest distance from ``center``, radii included (-inf: no points)."""
    pts, rad = _points(frames, disc_scale)
    if pts.shape[0] == 0:
        return float("-inf")
    return float(np.max(np.linalg.norm(pts - center, axis=1) + rad))


def _images(frames, camera, size, color, vrange, kw: dict) -> list:
    """On a worker: each frame's image through ``camera`` (as ``render_animation``)."""
    from ..render.colors import colorize
    from ..render.frame import render_buffers

    return [render_buffers(systems, camera, size, color, meshes or None,
                           colors=colorize(values, vrange), **kw).image
            for systems, meshes, values in frames]


def render_parallel(c, files, out, size=(800, 600), fps: float = 24.0, color=None,
                    mesh: bool = False, view=None, projection: str = "perspective",
                    progress=None, **kw):
    """Render frame files on the workers of client ``c``; encode them in order.

    Args:
        c: a ``distributed.Client``.
        files: the frame files in order (PLY particles or meshes).
        out: .png (a sequence), .gif or .mp4 (see ``render_animation``).
        size: (width, height) pixels.
        fps: frames per second.
        color: as ``render_animation``'s; ``None`` / ``"auto"`` (the default, as the
            serial render's) is ``"rgb"`` (the particles' own colors) when some frame
            has colors, else ``"system"``, decided over all the frames.
        mesh: triangulate particle frames (on the workers) and draw the meshes.
        view, projection: of the camera fitted to every frame.
        progress: callable(done, total) after each frame is encoded.
        **kw: passed to ``render_buffers`` (supersample, mesh_mode, disc_scale, ...).

    Returns:
        What ``encode`` returns: the written path, or the list of PNG paths.
    """
    from ..errors import ValidationError
    from ..render.animate import encode
    from ..render.camera import Camera

    files = [str(f) for f in files]
    if not files:
        raise ValidationError("no frames to render")
    w, h = size
    disc_scale = kw.get("disc_scale", 1.0)
    workers = max(1, len(c.scheduler_info(n_workers=-1)["workers"]))
    step = max(1, min(CHUNK_MAX, len(files) // (4 * workers)))
    chunks = [files[i:i + step] for i in range(0, len(files), step)]
    frames = c.map(_load, chunks, mesh=mesh, color=color, pure=False)
    if _auto(color):   # one choice for every frame, as render_animation's resolve_color
        color = "rgb" if any(c.gather(c.map(_colored, frames, pure=False))) else "system"
        frames = c.map(_values, frames, color=color, pure=False)
    extents = c.gather(c.map(_extent, frames, disc_scale=disc_scale, pure=False))
    boxes = [b for b, _ in extents if b is not None]
    ranges = [r for _, r in extents if r is not None]
    vrange = (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None
    cam = Camera.from_view(projection=projection, **({} if view is None else
                                                   {"azimuth": float(view[0]),
                                                    "elevation": float(view[1])}))
    if boxes:
        center = (np.min([b[0] for b in boxes], axis=0) + np.max([b[1] for b in boxes],
                                                                 axis=0)) / 2.0
        reach = max(c.gather(c.map(_reach, frames, center=center, disc_scale=disc_scale,
                                   pure=False)))
        cam.fit_sphere(center, max(reach, 1e-9), aspect=w / h)
    else:
        cam.fit_sphere(np.zeros(3), 1.0, aspect=w / h)
    images = c.map(_images, frames, camera=cam, size=(w, h), color=color, vrange=vrange,
                   kw=kw, pure=False)
    del frames  # each chunk of frames is released once its images are made

    def ordered():
        done = 0
        for k in range(len(images)):
            chunk = images[k].result()
            images[k].release()
            for img in chunk:
                yield img
                done += 1
                if progress is not None:
                    progress(done, len(files))

    return encode(ordered(), Path(out), len(files), fps, kw.get("background", (1.0, 1.0, 1.0)))
