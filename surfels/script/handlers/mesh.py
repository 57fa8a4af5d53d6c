"""Script commands of the triangulation (thesis §6.1.1 "Show surface", §8.1).

- ``TRIANGULATE`` triangulates the focused system, keeps the mesh on the session
  (``session.meshes[k]``) and prints the quality report's figures; a knife's rips stay
  open (no face across a ``CUT``: ``tools.knife.cut_sides``).
- ``SAVE "x.obj"`` (also .stl, .off) writes the focused system's mesh, triangulating it
  first; ``SAVE "x.ply"`` stays the particle file (README "File formats").
"""

from __future__ import annotations

import math
from pathlib import Path

from ...io.formats import suffixes
from ...mesh.quality import SMALL_COMPONENT_FACES, mesh_quality
from ...mesh.triangulate import mesh_to_write, triangulate
from ...mesh.types import save_mesh
from ...tools.knife import cut_sides

MESH_SUFFIXES = suffixes(writes="mesh", but=(".ply",))
"""The mesh files SAVE writes (a triangulation of the focused system)."""


def triangulate_command(session, command) -> None:
    """TRIANGULATE: mesh the focused system and report vertices, faces, holes and genus."""
    system = session.system
    if system.n < 3:
        raise command.error(f"TRIANGULATE needs at least 3 particles in system {session.focus}, "
                            f"it has {system.n}")
    mesh = triangulate(system, apart=cut_sides(system))
    session.meshes[session.focus] = mesh
    q = mesh_quality(mesh)
    genus = ",".join("-" if math.isnan(g) else f"{g:g}" for g in q.genus_per_component)
    small = (f" ({q.small_components} under {SMALL_COMPONENT_FACES} faces)"
             if q.small_components else "")
    session.echo(f"TRIANGULATE: {q.vertices} vertices, {q.faces} faces, {q.boundary_edges} "
                 f"boundary edges, {q.components} component(s){small}, genus {genus} "
                 "(- for an open piece)")


def _save_mesh_of(system, path: Path) -> None:
    save_mesh(mesh_to_write(system, Path(path).name, Path(path).name,
                            apart=cut_sides(system)), path)


def no_args(command) -> None:
    """TRIANGULATE's parse-time check: it takes no arguments."""
    args = command.args
    extra = [*args.get("positional", []), *args.get("options", {})]
    if extra:
        raise command.error_at(extra[0], f"TRIANGULATE takes no arguments, got {extra[0]!r}")


def register_script_commands() -> None:
    """Register TRIANGULATE, and make SAVE choose the mesh formats by suffix."""
    from ...session import register_saver
    from ..commands import register_command

    register_command("TRIANGULATE", triangulate_command, check=no_args,
                     help="TRIANGULATE: mesh the focused system (thesis 8.1) and print "
                          "its quality report")
    for suffix in MESH_SUFFIXES:
        register_saver(suffix, _save_mesh_of)
