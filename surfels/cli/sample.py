"""``surfels sample``: a volume, mesh or point set -> a PLY particle file (thesis §7)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import app


def _shape(text: Optional[str]):
    if text is None:
        return None
    try:
        return tuple(int(x) for x in text.replace("x", ",").split(","))
    except ValueError as exc:
        raise typer.BadParameter(f"shape must look like 64,64,64, got {text!r}") from exc


@app.command()
def sample(
    input: Path = typer.Argument(..., help="volume (.nii .nii.gz .npy .npz .tif .raw), mesh "
                                           "(.obj .ply .stl .off) or point set (.xyz .ply)"),
    output: Path = typer.Argument(..., help="particle file to write (.ply)"),
    size: Optional[float] = typer.Option(None, "--size", "-s", help="particle size: voxels for "
                                         "volumes, file units for meshes [default: 1; "
                                         "estimated for point sets]"),
    hetero: Optional[float] = typer.Option(None, "--hetero", help="make a heterogeneous system "
                                           "with this normal std-dev threshold (thesis 7.1: "
                                           "0.1-0.25)"),
    iterations: int = typer.Option(10, "--iterations", "-k", min=0, help="settling iterations"),
    iso: Optional[float] = typer.Option(None, "--iso", help="iso level of a volume "
                                        "[default: Otsu's threshold]"),
    shape: Optional[str] = typer.Option(None, help="raw volumes: I,J,K"),
    dtype: Optional[str] = typer.Option(None, help="raw volumes: dtype, e.g. uint8"),
    spacing: Optional[str] = typer.Option(None, help="voxel spacing, one or three numbers"),
    fill_nan: Optional[float] = typer.Option(None, "--fill-nan", help="volumes: replace NaN "
                                             "voxels by this value"),
    ascii: bool = typer.Option(False, "--ascii", help="write an ASCII PLY"),
) -> None:
    """Sample INPUT into oriented particles and write them to OUTPUT (a PLY file).

    Positions are in model units (smallest particle size 1); the file records the scale
    (a 'surfels scale' comment) that maps them back to the input's units.
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..errors import SurfelsError
    from ..io import save
    from ..sampling import input_kind, sample_file

    console = Console(stderr=True)
    kw = {}
    try:
        kind = input_kind(input)
        if kind == "volume":
            kw = {"shape": _shape(shape), "dtype": dtype, "fill_nan": fill_nan}
            if spacing is not None:
                kw["spacing"] = [float(x) for x in spacing.split(",")]
            kw = {k: v for k, v in kw.items() if v is not None}
        elif shape or dtype or spacing or fill_nan is not None:
            raise typer.BadParameter("--shape, --dtype, --spacing and --fill-nan apply to "
                                     "volumes only")
        with Progress(TextColumn("{task.description:<22}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                      console=console, transient=False) as bar:
            tasks: dict[str, int] = {}

            def progress(stage: str, done: int, total: int) -> None:
                if stage not in tasks:
                    tasks[stage] = bar.add_task(stage, total=total)
                bar.update(tasks[stage], completed=done, total=total)

            system = sample_file(input, size=size, hetero=hetero, iterations=iterations,
                                 iso=iso, progress=progress, **kw)
            if hetero is not None and "heterogeneous pass" in tasks:
                t = tasks["heterogeneous pass"]
                bar.update(t, total=bar.tasks[t].completed)
        save(system, output, ascii=ascii)
    except (SurfelsError, ValueError) as exc:
        if isinstance(exc, typer.BadParameter):
            raise
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    console.print(f"wrote {output}: {system.n} particles, sizes {system.sizes.min():g}.."
                  f"{system.sizes.max():g}, scale {system.scale:g} ({kind})")
