"""``surfels demo``: morph a sphere into a torus, a torus into two spheres and a sphere
into the surface of nibabel's bundled MR volume, and write frames, meshes and videos
into ./surfels-demo/."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app
from .render import _size


@app.command(short_help="Morph sphere -> torus -> two spheres, sphere -> MR brain: videos.")
def demo(
    out: Path = typer.Option(Path("surfels-demo"), "--out", "-o", help="output folder"),
    scale: float = typer.Option(0.4, min=0.05, max=4.0,
                                help="shape scale (particle count grows as its square)"),
    every: int = typer.Option(10, "--every", "-n", min=1, help="a frame every N iterations"),
    max_iterations: int = typer.Option(2500, "--max-iterations", "-m", min=1,
                                       help="stop a morph that has not converged by then"),
    size: str = typer.Option("640x480", "--size", "-s", callback=_size, help="video size WxH"),
    fps: float = typer.Option(24.0, min=0.01, max=1000.0, help="video frames per second"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bars"),
) -> None:
    """Morph a sphere into a torus and a torus into two spheres (thesis 4.4), and a sphere
    into the surface of nibabel's bundled MR volume (real data), no input needed: writes
    OUT/NAME/frame_NNNN.ply, OUT/NAME.obj and OUT/NAME.mp4 per morph and prints the
    figures of each."""
    from ..demo import run_demo
    from .progress import stage_bars

    with stage_bars(quiet) as update:
        results = run_demo(out, scale=scale, every=every, max_iterations=max_iterations,
                           size=size, fps=fps,
                           progress=lambda name, stage, done, total:
                           update((name, stage), f"{stage} {name}", done, total))
    for r in results:
        print(r.summary())
        print(f"  wrote {len(r.frames)} frames {r.frames[0].parent}/frame_0000.ply ... "
              f"{r.frames[-1].name} (and final.ply), {r.mesh}, {r.video}")
