"""``surfels render INPUT... --out FILE``: pictures and animations of particles and meshes."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from . import app


def _view(text: Optional[str]):
    if text is None:
        return None
    try:
        az, el = (float(x) for x in text.split(","))
    except ValueError:
        raise typer.BadParameter(f"view must read AZIMUTH,ELEVATION in degrees (e.g. 30,20), "
                                 f"got {text!r}") from None
    return az, el


@app.command()
def render(
    inputs: List[str] = typer.Argument(..., help="PLY particle files, meshes (.obj .stl .off, "
                                       ".ply with faces) or frame patterns like "
                                       "'frames/base_*.ply' (quote them)"),
    out: Path = typer.Option(..., "--out", "-o", help="output: .png, .gif or .mp4"),
    mesh: bool = typer.Option(False, "--mesh", help="triangulate the particles (thesis 8.1) "
                              "and draw the mesh instead of the discs"),
    mesh_mode: str = typer.Option("shaded", help="meshes: shaded, wireframe or both"),
    color: str = typer.Option("system", "--color", "-c", help="particle color: system, size, "
                              "selection, active, curvature, normal"),
    size: str = typer.Option("800x600", "--size", "-s", help="image size WxH in pixels"),
    view: Optional[str] = typer.Option(None, "--view", help="camera AZIMUTH,ELEVATION in "
                                       "degrees [default: 30,25]"),
    projection: str = typer.Option("perspective", help="perspective or orthographic"),
    supersample: int = typer.Option(1, "--supersample", min=1, max=8,
                                    help="samples per pixel side (anti-aliasing)"),
    fps: float = typer.Option(24.0, help="frames per second of a GIF or MP4"),
    disc_scale: float = typer.Option(1.0, help="octagon radius / particle radius"),
) -> None:
    """Render particle systems and meshes offscreen to a PNG, a GIF or an MP4.

    With a .png OUT, every INPUT is drawn together in one picture; a frame pattern
    matching several files writes one PNG per frame (OUT_0000.png, ...). With a .gif or
    .mp4 OUT, each file is one frame, in the order given (patterns in natural order),
    all seen through one camera fitted to every frame.
    """
    from rich.console import Console

    from ..errors import SurfelsError
    from ..render.animate import (_GLOB, expand_inputs, load_scene_file, render_animation,
                                  write_png)
    from ..render.frame import parse_size, render_buffers

    console = Console()
    try:
        w, h = parse_size(size)
        az_el = _view(view)
        suffix = out.suffix.lower()
        if suffix not in (".png", ".gif", ".mp4"):
            raise SurfelsError(f"--out must end in .png, .gif or .mp4, got {out.name!r}")
        files = expand_inputs(inputs)
        items = [load_scene_file(f) for f in files]
        if mesh:
            from ..mesh import triangulate
            from ..system import ParticleSystem

            items = [triangulate(x) if isinstance(x, ParticleSystem) else x for x in items]
        kw = dict(color=color, mesh_mode=mesh_mode, supersample=supersample, view=az_el,
                  projection=projection, disc_scale=disc_scale)
        sequence = suffix != ".png" or (any(_GLOB.search(i) for i in inputs) and len(files) > 1)
        if not sequence:
            from ..system import ParticleSystem

            systems = [x for x in items if isinstance(x, ParticleSystem)]
            meshes = [x for x in items if not isinstance(x, ParticleSystem)]
            res = render_buffers(systems, None, (w, h), mesh=meshes or None, **kw)
            write_png(res.image, out)
            console.print(f"wrote {out}: {w}x{h}, {sum(s.n for s in systems)} particles, "
                          f"{sum(len(m.faces) for m in meshes)} triangles")
            return
        from rich.progress import BarColumn, Progress, TextColumn

        with Progress(TextColumn("rendering"), BarColumn(),
                      TextColumn("{task.completed}/{task.total} frames"),
                      console=Console(stderr=True), transient=True) as bar:
            task = bar.add_task("render", total=len(items))
            written = render_animation(items, out, size=(w, h), fps=fps,
                                       progress=lambda d, n: bar.update(task, completed=d),
                                       **kw)
    except SurfelsError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    if isinstance(written, list):
        console.print(f"wrote {len(written)} PNG frames {written[0]} ... {written[-1]}: {w}x{h}")
    else:
        console.print(f"wrote {written}: {len(items)} frames, {w}x{h}"
                      + (f", {fps:g} fps" if suffix != ".png" else ""))
