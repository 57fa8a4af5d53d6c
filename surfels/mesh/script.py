"""Script commands of the triangulation (thesis §6.1.1 "Show surface", §8.1).

- ``TRIANGULATE`` triangulates the focused system, keeps the mesh on the session
  (``session.meshes[k]``) and prints the quality report's figures.
- ``SAVE "x.obj"`` (also .stl, .off) writes the focused system's mesh, triangulating it
  first; ``SAVE "x.ply"`` stays the particle file of DESIGN §6.
"""

from __future__ import annotations

import math
from pathlib import Path

from .quality import SMALL_COMPONENT_FACES, mesh_quality
from .triangulate import triangulate
from .types import save_mesh

MESH_SUFFIXES = (".obj", ".stl", ".off")


def triangulate_command(session, command) -> None:
    """TRIANGULATE: mesh the focused system and report vertices, faces, holes and genus."""
    system = session.system
    if system.n < 3:
        raise command.error(f"TRIANGULATE needs at least 3 particles in system {session.focus}, "
                            f"it has {system.n}")
    mesh = triangulate(system)
    session.meshes[session.focus] = mesh
    q = mesh_quality(mesh)
    genus = ",".join("-" if math.isnan(g) else f"{g:g}" for g in q.genus_per_component)
    small = (f" ({q.small_components} under {SMALL_COMPONENT_FACES} faces)"
             if q.small_components else "")
    session.echo(f"TRIANGULATE: {q.vertices} vertices, {q.faces} faces, {q.boundary_edges} "
                 f"boundary edges, {q.components} component(s){small}, genus {genus} "
                 "(- for an open piece)")


def mesh_to_write(system, what: str, output, **kw):
    """The triangulation of ``system`` to write into ``output``, or a one-line error.

    Args:
        system: the particles (at least 3).
        what: the particles' name in messages (an input file, "system 2").
        output: the mesh file that is not written when this raises.
        **kw: passed to ``triangulate``.

    Raises:
        SurfelsError: fewer than 3 particles, a degenerate set the triangulator chokes on,
            or a triangulation without faces (coincident, collinear or far apart points;
            trimesh's own error on an empty mesh was the fuzzer's find).
    """
    from ..errors import SurfelsError

    if system.n < 3:
        raise SurfelsError(f"{what}: {system.n} particle(s); a mesh needs at least 3")
    try:
        m = triangulate(system, **kw)
    except (ValueError, ArithmeticError) as exc:  # degenerate input the triangulator chokes on
        raise SurfelsError(f"{what}: cannot triangulate these {system.n} particles "
                           f"({type(exc).__name__}: {exc})") from exc
    if m.n_faces == 0:
        raise SurfelsError(f"{what}: the {system.n} particles make no triangle (coincident, "
                           f"collinear or too far apart); {output} was not written")
    return m


def _save_mesh_of(system, path: Path) -> None:
    save_mesh(mesh_to_write(system, Path(path).name, Path(path).name), path)


def register_script_commands() -> None:
    """Make SAVE choose the mesh formats by suffix."""
    from ..session import register_saver

    for suffix in MESH_SUFFIXES:
        register_saver(suffix, _save_mesh_of)
