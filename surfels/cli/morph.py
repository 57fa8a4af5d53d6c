"""``surfels morph SRC DST``: morph one particle system into another (thesis §4)."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app


@app.command()
def morph(
    source: str = typer.Argument(..., help="PLY file or shape spec, e.g. sphere:radius=10, "
                                           "torus:major=8,minor=3, plane:nx=10,ny=10, "
                                           "several joined with +"),
    destination: str = typer.Argument(..., help="PLY file or shape spec (as SOURCE)"),
    out: Path = typer.Option(..., "--out", "-o", help="folder for frame_NNNN.ply and final.ply"),
    every: int = typer.Option(10, "--every", "-n", min=1, help="write a frame every N iterations"),
    epsilon: float = typer.Option(0.03, "--epsilon", "-e", help="morph force coefficient eps "
                                  "(thesis 4.2.4; the schedule raises it when progress stalls)"),
    max_iterations: int = typer.Option(5000, "--max-iterations", "-m", min=1,
                                       help="stop after this many iterations"),
    macro: str = typer.Option("eigen", help="macro alignment: eigen, rigid or none"),
    grow: bool = typer.Option(True, "--grow/--no-grow", help="particle birth (thesis 4.2.5)"),
) -> None:
    """Morph SOURCE into DESTINATION, writing OUT/frame_NNNN.ply (frame 0 is the source)
    and OUT/final.ply."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..errors import SurfelsError
    from ..morph import Morph
    from ..morph.specs import parse_shape

    console = Console(stderr=True)
    try:
        src, _ = parse_shape(source)
        dst, _ = parse_shape(destination)
        if out.exists() and not out.is_dir():
            raise SurfelsError(f"--out {out} exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        m = Morph(src, dst, epsilon=epsilon, eps_max=max(0.3, epsilon), macro=macro.lower(),
                  birth=grow, max_iterations=max_iterations)
        with Progress(TextColumn("morph"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                      TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console) as bar:
            task = bar.add_task("morph", total=max_iterations, info="")

            def progress(k, mm):
                if k % 5 == 0:
                    r = mm.record
                    bar.update(task, completed=k,
                               info=f"{mm.system.n} particles, eps {mm.eps:.3g}, residual "
                                    f"{r.residual_mean[-1] / 1.7320508:.2f} r")

            res = m.run(max_iterations=max_iterations, every=every, out_dir=out, callback=progress)
            bar.update(task, completed=max_iterations)
    except (SurfelsError, ValueError) as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    console.print(f"{res.summary()}; {len(res.frames)} frames in {out}/ (final.ply)")
