"""Animations: frames -> PNG sequence, GIF or MP4, all seen through ONE camera fitted to
the bounding sphere of every frame, so the object does not jump from frame to frame.

A frame is a ParticleSystem, a mesh, a list of those, or a file (PLY particles, or a
mesh file trimesh reads: OBJ, STL, OFF, PLY with faces). A string with glob
characters (``frames/base_*.ply``) stands for the matching files in natural order
(``base_2`` before ``base_10``).
"""

from __future__ import annotations

import glob
import re
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, ValidationError
from ..io.atomic import atomic_path
from ..io.formats import suffixes
from ..io.meshes import ply_has_faces
from ..system import ParticleSystem
from .camera import Camera
from .colors import attribute_values, colorize, resolve_color, scalar_range
from .frame import MeshArrays, as_mesh, default_camera, parse_size, render_buffers, scene_points

MESH_SUFFIXES = suffixes(reads="mesh", but=(".ply",))
"""File suffixes always read as meshes (a .ply is a mesh only if it has faces)."""
FORMATS = suffixes(writes="image") + suffixes(writes="animation")
"""Output formats of ``render_animation``."""
_GLOB = re.compile(r"[*?\[]")


def natural_key(path) -> list:
    """Sort key putting 'base_2' before 'base_10'."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def expand_inputs(inputs) -> list[Path]:
    """Files named by ``inputs`` (paths, glob patterns or folders), patterns in natural
    order; a folder stands for its ``.ply`` files in natural order, ``final.ply`` last.

    Raises:
        FileFormatError: a file does not exist or a pattern matches nothing.
    """
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    out: list[Path] = []
    for item in inputs:
        s = str(item)
        if _GLOB.search(s) and not Path(s).exists():
            hits = sorted(glob.glob(s), key=natural_key)
            if not hits:
                raise FileFormatError(f"no file matches {s!r}")
            out.extend(Path(h) for h in hits)
        else:
            p = Path(s)
            if p.is_dir():   # a folder of frames (surfels morph --out): its PLY files in order
                hits = sorted((h for h in p.glob("*.ply") if h.name != "final.ply"),
                              key=lambda h: natural_key(h.name))
                hits += [p / "final.ply"] if (p / "final.ply").is_file() else []
                if not hits:
                    raise FileFormatError(f"{p}: a folder with no .ply files")
                out.extend(hits)
                continue
            if not p.is_file():
                raise FileFormatError(f"{p}: no such file")
            out.append(p)
    return out


def load_scene_file(path) -> ParticleSystem | MeshArrays:
    """A particle system (PLY without faces) or a mesh (OBJ/STL/OFF/PLY with faces)."""
    from ..io import load

    p = Path(path)
    if not p.is_file():
        raise FileFormatError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".ply" and not ply_has_faces(p):
        return load(p)
    if suffix in MESH_SUFFIXES or suffix == ".ply":
        from ..io.meshes import read_mesh

        return as_mesh(read_mesh(p))
    raise FileFormatError(f"{p}: unknown file type {suffix!r}; give PLY particle files or "
                          f"meshes ({', '.join(('.ply',) + MESH_SUFFIXES)})")


def _split(item):
    """One scene item -> (systems, meshes)."""
    if isinstance(item, (str, Path)):
        item = load_scene_file(item)
    if isinstance(item, ParticleSystem):
        return [item], []
    if isinstance(item, list):
        systems, meshes = [], []
        for sub in item:
            s, m = _split(sub)
            systems += s
            meshes += m
        return systems, meshes
    return [], [as_mesh(item)]


def load_frames(frames) -> list[tuple[list, list]]:
    """Frames (see module docstring) -> list of (systems, meshes) per frame."""
    if isinstance(frames, (str, Path)):
        frames = expand_inputs(frames)
    frames = list(frames)
    out = []
    for f in frames:
        if isinstance(f, str) and _GLOB.search(f) and not Path(f).exists():
            out.extend(_split(p) for p in expand_inputs(f))
        else:
            out.append(_split(f))
    if not out:
        raise ValidationError("no frames to render")
    return out


def fit_camera(frames, size, camera: Camera | None = None, view=None,
               projection: str = "perspective", disc_scale: float = 1.0) -> Camera:
    """One camera framing the bounding sphere of every frame (particles and meshes).

    Args:
        frames: list of (systems, meshes) from ``load_frames``.
        size: (width, height) of the images.
        camera: fit this camera (its view direction kept) instead of a new one.
        view: (azimuth, elevation) degrees of a new camera.
        projection: of a new camera.
        disc_scale: octagon circumradius / particle radius.
    """
    w, h = parse_size(size)
    systems = [s for sys_, _ in frames for s in sys_]
    meshes = [m for _, ms in frames for m in ms]
    if camera is None:
        return default_camera(systems, meshes, (w, h), view, projection, disc_scale)
    pts, rad = scene_points(systems, meshes, disc_scale)
    return camera.fit(pts, rad, aspect=w / h)


def _png_paths(path: Path, n: int) -> list[Path]:
    s = str(path)
    if "{" in s:
        return [Path(s.format(i)) for i in range(n)]
    if "%" in s:
        return [Path(s % i) for i in range(n)]
    if n == 1:
        return [path]
    return [path.with_name(f"{path.stem}_{i:04d}{path.suffix}") for i in range(n)]


def write_png(image: np.ndarray, path) -> Path:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    import imageio.v3 as iio

    path = Path(path)
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, image, extension=".png")
    return path


def _even(img: np.ndarray, background) -> np.ndarray:
    h, w = img.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return img
    out = np.empty((h + h % 2, w + w % 2, 3), np.uint8)
    out[:] = np.clip(np.rint(np.asarray(background) * 255), 0, 255).astype(np.uint8)
    out[:h, :w] = img
    return out


def render_animation(frames, path, camera: Camera | None = None, size=(800, 600),
                     fps: float = 24.0, color=None, mesh=None, pairs=None,
                     progress=None, **kw):
    """Render frames to a PNG sequence, a GIF or an MP4 through one fitted camera.

    Args:
        frames: a frame pattern or a list of frames (see module docstring).
        path: output file; its suffix picks the format. ``.png``: one file per
            frame, ``stem_0000.png``, ... beside ``path`` (or ``path`` formatted with
            the frame number when it holds ``{}`` or ``%d``); ``.gif``: looping GIF;
            ``.mp4``: H.264 (an odd width or height gets one row/column of
            background, as yuv420p needs even sizes).
        camera: the camera; None fits a new one to the bounding sphere of all frames.
            A given camera is used as it is.
        size: (width, height) pixels or 'WxH'.
        fps: frames per second (GIF, MP4).
        color: as in ``render_frame``; colormap ranges are fixed over all frames.
        mesh: None, one mesh drawn in every frame, or a list with one mesh (or None,
            or a list of meshes) per frame.
        pairs: for color='pair', a list with the pair ids per system for each frame.
        progress: callable(done, total) after each frame.
        **kw: passed to ``render_frame`` (supersample, view, projection, mesh_mode, ...).

    Returns:
        The written Path (GIF, MP4) or the list of written PNG paths.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValidationError(f"unknown animation format {path.suffix!r}: use "
                              f"{', '.join(FORMATS)}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValidationError(f"fps must be > 0, got {fps}")
    w, h = parse_size(size)
    loaded = load_frames(frames)
    n = len(loaded)
    if mesh is not None:
        if isinstance(mesh, list) and len(mesh) == n:
            per = mesh
        elif isinstance(mesh, list) and n != 1:
            raise ValidationError(f"mesh holds {len(mesh)} entries for {n} frames")
        else:
            per = [mesh] * n
        loaded = [(s, m + ([] if pm is None else [as_mesh(x) for x in
                                                  (pm if isinstance(pm, list) else [pm])]))
                  for (s, m), pm in zip(loaded, per)]
    if pairs is not None and len(pairs) != n:
        raise ValidationError(f"pairs holds {len(pairs)} entries for {n} frames")
    view, projection = kw.pop("view", None), kw.pop("projection", "perspective")
    disc_scale = kw.get("disc_scale", 1.0)
    if camera is None:
        camera = fit_camera(loaded, (w, h), None, view, projection, disc_scale)
    # color values first, so that a colormap means the same thing in every frame
    color = resolve_color([x for systems, _ in loaded for x in systems], color)
    values = [attribute_values(s, color, None if pairs is None else pairs[k])
              for k, (s, _) in enumerate(loaded)]
    vrange = kw.pop("vrange", None)
    if vrange is None:
        vrange = scalar_range([v for vs in values for v in vs])
    background = kw.get("background", (1.0, 1.0, 1.0))

    def images():
        for k, ((systems, meshes), vals) in enumerate(zip(loaded, values)):
            res = render_buffers(systems, camera, (w, h), color, meshes or None,
                                 colors=colorize(vals, vrange), **kw)
            yield res.image
            if progress is not None:
                progress(k + 1, n)

    return encode(images(), path, n, fps, background)


def encode(images, path, n: int, fps: float = 24.0, background=(1.0, 1.0, 1.0)):
    """Write ``n`` images, given in order, as a PNG sequence, a GIF or an MP4 (the
    format of ``path``'s suffix, as ``render_animation`` writes them).

    Args:
        images: an iterable of (H, W, 3) uint8 images, frame 0 first.
        path: the output file (see ``render_animation``).
        n: how many images there are.
        fps: frames per second (GIF, MP4).
        background: the RGB padding an odd-sized MP4 frame gets.

    Returns:
        The written Path (GIF, MP4) or the list of written PNG paths.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".png":
        return [write_png(img, p) for img, p in zip(images, _png_paths(path, n))]
    if suffix == ".gif":
        import imageio.v3 as iio

        stack = np.stack(list(images))
        with atomic_path(path) as tmp:
            iio.imwrite(tmp, stack, extension=".gif", duration=int(round(1000.0 / fps)),
                        loop=0)
        return path
    import imageio_ffmpeg

    with atomic_path(path) as tmp:
        writer = None
        try:
            for img in images:
                img = _even(img, background)
                if writer is None:
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp), (img.shape[1], img.shape[0]), fps=float(fps),
                        codec="libx264", macro_block_size=1, quality=7,
                        ffmpeg_log_level="error")
                    writer.send(None)
                writer.send(np.ascontiguousarray(img))
        finally:
            if writer is not None:
                writer.close()
    return path


def visualize(base, out=None, **kw) -> Path:
    """Script ``VISUALIZE "base"``: the cached frames ``base_*.ply`` -> ``base.mp4``.

    Args:
        base: the frame base name (a path prefix, without ``_0000.ply``).
        out: output file (default ``base.mp4``; .gif or .png work too).
        **kw: passed to ``render_animation``.

    Returns:
        The written path (a list of paths for a PNG sequence).
    """
    base = str(base)
    hits = sorted((p for p in glob.glob(glob.escape(base) + "_*.ply")
                   if re.fullmatch(r"\d+", Path(p).stem[len(Path(base).name) + 1:])),
                  key=natural_key)
    if not hits:
        raise FileFormatError(f"no frames {base}_0000.ply, ... to visualize")
    return render_animation(hits, Path(out) if out is not None else Path(base + ".mp4"), **kw)
