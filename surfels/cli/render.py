"""``surfels render INPUT... --out FILE``: pictures and animations of particles and meshes."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import List, Optional

import typer

from .main import app

COLOR_NAMES = ("auto", "rgb", "system", "size", "selection", "active", "curvature", "normal")
"""The --color attributes (the pair colormap needs correspondence ids: Python only);
``auto`` is ``rgb`` (the particles' own colors) when the input has colors, else ``system``;
``attr:NAME`` draws the named attribute NAME through the colormap."""


class MeshMode(str, Enum):
    shaded = "shaded"
    wireframe = "wireframe"
    both = "both"


class Projection(str, Enum):
    perspective = "perspective"
    orthographic = "orthographic"


def _view(text: Optional[str]):
    if text is None:
        return None
    try:
        az, el = (float(x) for x in text.split(","))
    except ValueError:
        raise typer.BadParameter(f"view must read AZIMUTH,ELEVATION in degrees (e.g. 30,20), "
                                 f"got {text!r}") from None
    return az, el


def _size(text: str):
    from ..errors import SurfelsError
    from ..render.frame import parse_size

    try:
        return parse_size(text)
    except SurfelsError as exc:
        raise typer.BadParameter(str(exc)) from None


def _color(text: str):
    """An attribute name, or R,G,B (commas or spaces) with each channel in [0, 1]."""
    name = text.strip().lower()
    if name in COLOR_NAMES:
        return name
    if name.startswith("attr:") and text.strip()[5:].isidentifier():
        return text.strip()[5:]
    parts = text.replace(",", " ").split()
    try:
        rgb = tuple(float(p) for p in parts)
    except ValueError:
        rgb = ()
    if len(rgb) == 3 and all(0.0 <= c <= 1.0 for c in rgb):
        return rgb
    why = (" (the pair colormap needs correspondence ids: render_frame(..., pairs=) in Python)"
           if name == "pair" else "")
    raise typer.BadParameter(f"unknown color {text!r}{why}: use one of {', '.join(COLOR_NAMES)}, "
                             "attr:NAME or R,G,B (three numbers in [0, 1], e.g. 1,0.5,0)")


@app.command(short_help="Render particles and meshes offscreen to a PNG, GIF or MP4.")
def render(
    inputs: List[str] = typer.Argument(..., metavar="INPUT",
                                       help="PLY particle files, meshes (.obj .stl .off, .ply "
                                       "with faces) or frame patterns like 'frames/base_*.ply' "
                                       "(quote them)"),
    out: Path = typer.Option(..., "--out", "-o", help="output: .png, .gif or .mp4"),
    mesh: bool = typer.Option(False, "--mesh", help="triangulate the particles (thesis 8.1) "
                              "and draw the mesh instead of the discs"),
    mesh_mode: MeshMode = typer.Option(MeshMode.shaded, help="how meshes are drawn"),
    color: str = typer.Option("auto", "--color", "-c", callback=_color,
                              help=f"particle color: {', '.join(COLOR_NAMES)} (auto: the "
                                   "particles' own colors when they have some, else system), "
                                   "attr:NAME (a named attribute), or R,G,B in [0, 1] (e.g. 1,0,0)"),
    size: str = typer.Option("800x600", "--size", "-s", callback=_size,
                             help="image size WxH in pixels"),
    view: Optional[str] = typer.Option(None, "--view", show_default="30,25",
                                       help="camera AZIMUTH,ELEVATION in degrees"),
    projection: Projection = typer.Option(Projection.perspective, help="camera projection"),
    supersample: int = typer.Option(1, "--supersample", min=1, max=8,
                                    help="samples per pixel side (anti-aliasing)"),
    fps: float = typer.Option(24.0, min=0.01, max=1000.0,
                              help="frames per second of a GIF or MP4"),
    disc_scale: float = typer.Option(1.0, min=0.01, max=100.0,
                                     help="octagon radius / particle radius"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bar"),
    workers: Optional[int] = typer.Option(None, "--workers", "-w", min=1,
                                          help="render the frames of an animation on this "
                                               "many local Dask worker processes "
                                               "(surfels[batch])"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="render the frames on a running Dask "
                                                 "scheduler, tcp://HOST:PORT (the files must "
                                                 "be on shared folders)"),
) -> None:
    """Render particle systems and meshes offscreen to a PNG, a GIF or an MP4.

    With a .png OUT, every INPUT is drawn together in one picture; a frame pattern
    matching several files writes one PNG per frame (OUT_0000.png, ...). With a .gif or
    .mp4 OUT, each file is one frame, in the order given (patterns in natural order),
    all seen through one camera fitted to every frame. With --workers or --scheduler
    the frames are loaded and rendered in parallel on Dask workers (the same camera,
    the same images) and encoded in order.
    """
    from ..errors import SurfelsError
    from ..render.animate import (_GLOB, FORMATS, expand_inputs, load_scene_file,
                                  render_animation, write_png)
    from ..render.frame import render_buffers
    from ..system import ParticleSystem
    from .progress import stage_bars

    w, h = size
    az_el = _view(view)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise SurfelsError(f"--out must end in {', '.join(FORMATS[:-1])} or {FORMATS[-1]}, "
                           f"got {out.name!r}")
    files = expand_inputs(inputs)
    sequence = suffix != ".png" or (any(_GLOB.search(i) for i in inputs) and len(files) > 1)
    kw = dict(color=color, mesh_mode=mesh_mode.value, supersample=supersample, view=az_el,
              projection=projection.value, disc_scale=disc_scale)
    if workers is not None and scheduler:
        raise typer.BadParameter("give --workers (a local cluster) or --scheduler, not both")
    if sequence and (workers is not None or scheduler):
        from ..batch.cluster import client
        from ..batch.frames import render_parallel

        with client(workers, scheduler) as c, stage_bars(quiet) as update:
            written = render_parallel(c, files, out, size=(w, h), fps=fps, mesh=mesh,
                                      progress=lambda d, n: update(0, "rendering frames", d, n),
                                      **kw)
        _wrote(written, len(files), w, h, fps, suffix)
        return
    items = [load_scene_file(f) for f in files]
    if mesh:
        from ..mesh import triangulate

        items = [triangulate(x) if isinstance(x, ParticleSystem) else x for x in items]
    if not sequence:
        systems = [x for x in items if isinstance(x, ParticleSystem)]
        meshes = [x for x in items if not isinstance(x, ParticleSystem)]
        res = render_buffers(systems, None, (w, h), mesh=meshes or None, **kw)
        write_png(res.image, out)
        print(f"wrote {out}: {w}x{h}, {sum(s.n for s in systems)} particles, "
              f"{sum(len(m.faces) for m in meshes)} triangles")
        return
    with stage_bars(quiet) as update:
        written = render_animation(items, out, size=(w, h), fps=fps,
                                   progress=lambda d, n: update(0, "rendering frames", d, n), **kw)
    _wrote(written, len(items), w, h, fps, suffix)


def _wrote(written, n: int, w: int, h: int, fps: float, suffix: str) -> None:
    """The last line of an animation: what was written."""
    if isinstance(written, list):
        print(f"wrote {len(written)} PNG frames {written[0]} ... {written[-1]}: {w}x{h}")
    else:
        print(f"wrote {written}: {n} frames, {w}x{h}"
              + (f", {fps:g} fps" if suffix != ".png" else ""))
