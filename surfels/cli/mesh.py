"""``surfels mesh IN.ply OUT.obj``: triangulate a particle file and print the quality report."""

from __future__ import annotations

from pathlib import Path

import typer

from .main import app


@app.command(short_help="Triangulate a particle file and print the mesh quality report.")
def mesh(
    input: Path = typer.Argument(..., metavar="INPUT",
                                 help="particle file (.ply: x y z nx ny nz size)"),
    output: Path = typer.Argument(..., metavar="OUTPUT",
                                  help="mesh to write: .obj, .ply, .stl or .off"),
    max_hole_edges: int = typer.Option(16, min=0,
                                       help="fill holes bounded by up to this many edges"),
    no_close: bool = typer.Option(False, "--no-close",
                                  help="the thesis' two passes only (no manifold/closing)"),
    model_units: bool = typer.Option(False, "--model-units",
                                     help="write model units instead of x the file's scale"),
) -> None:
    """Triangulate the particles of INPUT (thesis 8.1 + closing) and write the mesh to OUTPUT.

    The format follows OUTPUT's extension. Prints the mesh quality report (boundary and
    non-manifold edges, components, Euler characteristic, genus per component). OUTPUT is
    written only when the triangulation has faces.
    """
    from ..io import load
    from ..io.paths import not_the_input
    from ..mesh import mesh_format, save_mesh
    from ..mesh.triangulate import mesh_to_write

    mesh_format(output)
    not_the_input(output, input)
    system = load(input)
    m = mesh_to_write(system, str(input), output, close=not no_close,
                      max_hole_edges=max_hole_edges)
    save_mesh(m, output, world=not model_units)
    print(f"wrote {output}: {m.n_vertices} vertices, {m.n_faces} faces from {system.n} particles")
    print(str(m.quality()))
