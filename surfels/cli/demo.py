"""``surfels demo``: morph a sphere into a torus and a torus into two spheres, and write
frames, meshes and videos into ./surfels-demo/."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app


@app.command()
def demo(
    out: Path = typer.Option(Path("surfels-demo"), "--out", "-o", help="output folder"),
    scale: float = typer.Option(0.4, help="shape scale (particle count grows as its square)"),
    every: int = typer.Option(10, "--every", "-n", min=1, help="a frame every N iterations"),
    max_iterations: int = typer.Option(1500, "--max-iterations", "-m", min=1,
                                       help="stop a morph that has not converged by then"),
    size: str = typer.Option("640x480", "--size", "-s", help="video size WxH"),
    fps: float = typer.Option(24.0, help="video frames per second"),
) -> None:
    """Morph a sphere into a torus and a torus into two spheres (thesis 4.4), no input
    needed: writes OUT/NAME/frame_NNNN.ply, OUT/NAME.obj and OUT/NAME.mp4 per morph and
    prints the figures of each."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..demo import run_demo
    from ..errors import SurfelsError
    from ..render.frame import parse_size

    console = Console()
    try:
        wh = parse_size(size)
        with Progress(TextColumn("{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                      console=Console(stderr=True), transient=True) as bar:
            tasks = {}

            def progress(name, stage, done, total):
                key = (name, stage)
                if key not in tasks:
                    tasks[key] = bar.add_task(f"{stage} {name}", total=total)
                bar.update(tasks[key], completed=done, total=total)

            results = run_demo(out, scale=scale, every=every, max_iterations=max_iterations,
                               size=wh, fps=fps, progress=progress)
    except SurfelsError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    for r in results:
        console.print(r.summary(), highlight=False)
        console.print(f"  wrote {len(r.frames)} frames {r.frames[0].parent}/frame_0000.ply ... "
                      f"{r.frames[-1].name} (and final.ply), {r.mesh}, {r.video}", highlight=False)
