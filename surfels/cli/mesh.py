"""``surfels mesh IN.ply OUT.obj``: triangulate a particle file and print the quality report."""

from __future__ import annotations

from pathlib import Path

import typer

from . import app


@app.command()
def mesh(
    input: Path = typer.Argument(..., help="particle file (.ply: x y z nx ny nz size)"),
    output: Path = typer.Argument(..., help="mesh to write: .obj, .ply, .stl or .off"),
    max_hole_edges: int = typer.Option(16, help="fill holes bounded by up to this many edges"),
    no_close: bool = typer.Option(False, "--no-close",
                                  help="the thesis' two passes only (no manifold/closing)"),
    model_units: bool = typer.Option(False, "--model-units",
                                     help="write model units instead of x the file's scale"),
) -> None:
    """Triangulate the particles of INPUT (thesis 8.1 + closing) and write the mesh to OUTPUT.

    The format follows OUTPUT's extension. Prints the mesh quality report (boundary and
    non-manifold edges, components, Euler characteristic, genus per component).
    """
    from rich.console import Console

    from ..errors import SurfelsError
    from ..io import load
    from ..mesh import mesh_format, save_mesh, triangulate

    console = Console()
    try:
        mesh_format(output)
        system = load(input)
        m = triangulate(system, close=not no_close, max_hole_edges=max_hole_edges)
        save_mesh(m, output, world=not model_units)
    except SurfelsError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc
    console.print(f"wrote {output}: {m.n_vertices} vertices, {m.n_faces} faces "
                  f"from {system.n} particles")
    console.print(str(m.quality()), highlight=False)
