"""``surfels info FILE``: what a particle file, a mesh or a point set holds.

A particle file (PLY without faces) prints its count, sizes, bounds and centroid in
world units (what the file holds and other tools see) and its layout and scale; a mesh
(OBJ, STL, OFF, glTF, or a PLY with faces) prints that it is a mesh and its vertices,
faces, bodies, closedness and genus; a point set (.xyz .pts .txt) its count and bounds.
Nothing is sampled.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import typer

from .main import app


def _bounds(points: np.ndarray) -> list[str]:
    """Lines ``x: lo .. hi`` per axis and the centroid of (N, 3) points."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    lines = [f"{axis}: {a:.6g} .. {b:.6g}" for axis, a, b in zip("xyz", lo, hi)]
    c = points.mean(axis=0)
    c = np.where(np.abs(c) <= 1e-12 * float(np.max(hi - lo)), 0.0, c) + 0.0  # no -0, 1e-17
    return lines + [f"centroid: {c[0]:.6g} {c[1]:.6g} {c[2]:.6g}"]


def particle_lines(path: Path) -> list[str]:
    """The report of a PLY particle file, in world units (positions and sizes x scale)."""
    from ..io import load
    from ..io.ply import MODEL, WORLD, file_units

    layout, _ = file_units(path)
    system = load(path)
    s = system.scale
    if layout == WORLD:
        units = f"units: world; scale {s:.6g} (one model unit is {s:.6g} world units)"
    elif layout == MODEL:
        units = (f"units: model (the old layout; shown here x the scale, in world units; "
                 f"saving it again writes world units); scale {s:.6g}")
    else:
        units = "units: the file's own (no surfels scale: scale 1)"
    lines = [f"{path}: {system.n} particles (particle file)", units]
    if system.n == 0:
        return lines
    sizes = system.sizes * s
    lines.append(f"sizes: {sizes.min():.6g} .. {sizes.max():.6g} (mean {sizes.mean():.6g})")
    return lines + _bounds(system.positions * s)


def mesh_lines(path: Path) -> list[str]:
    """The report of a triangle mesh file: vertices, faces, bodies, closedness, genus."""
    from ..mesh import load_mesh, mesh_quality

    mesh = load_mesh(path)
    q = mesh_quality(mesh)
    kind = "PLY with faces" if path.suffix.lower() == ".ply" else path.suffix.lstrip(".").upper()
    closed = [b == 0 for b in q.boundary_edges_per_component]
    genus = [f"{g:g}" for g in q.genus_per_component if not math.isnan(g)]
    if q.watertight:
        closedness = "closed: yes (every edge in two faces)"
    else:
        closedness = (f"closed: no ({q.boundary_edges} boundary edges in {q.boundary_loops} "
                      f"loops, {q.non_manifold_edges} non-manifold edges)")
    return [f"{path}: a triangle mesh ({kind}), not a particle file",
            f"vertices: {q.vertices}", f"faces: {q.faces}",
            f"bodies: {q.components} ({sum(closed)} closed)", closedness,
            "genus (closed bodies, largest first): " + (" ".join(genus) if genus else "-"),
            *_bounds(mesh.vertices[np.unique(mesh.faces)])]


def point_lines(path: Path) -> list[str]:
    """The report of a text point set (count and bounds, file units)."""
    from ..io.meshes import read_points

    pos, _ = read_points(path)
    return [f"{path}: {len(pos)} points (point set)", *_bounds(pos)]


def volume_lines(path: Path) -> list[str]:
    """The report of a volume: grid, voxel spacing, world bounds, values, and the level
    and side ``surfels sample`` would take (``volume.auto_iso``, its inside rule)."""
    from ..errors import ValidationError
    from ..io.volumes import read_volume
    from ..volume import _level_and_side, border_above

    try:
        vol, head = read_volume(path), ""
    except ValidationError as exc:   # a 4-D series: its first volume
        if getattr(exc, "series", None) is None:
            raise
        vol = read_volume(path, frame=0)
        head = (f"; a series of {exc.series} volumes, the figures below of frame 0 (surfels "
                "sample --frame N)")
    d = vol.data
    i, j, k = vol.shape
    sp = vol.spacing
    corners = vol.to_world(np.array([[a, b, c] for a in (0, i - 1) for b in (0, j - 1)
                                     for c in (0, k - 1)], dtype=np.float64))
    lines = [f"{path}: a volume, {i} x {j} x {k} voxels{head}",
             f"voxel spacing: {sp[0]:.6g} {sp[1]:.6g} {sp[2]:.6g} (world units)",
             f"values: {d.min():.6g} .. {d.max():.6g} (mean {d.mean():.6g})"]
    if d.min() == d.max():
        return lines + ["level: - (a constant volume has no surface)"]
    iso, high = _level_and_side(vol, None, "auto", "surface")
    lines.append(f"level surfels sample takes: {iso:.6g} (--iso); object: the "
                 f"{'high' if high else 'low'} side ({100 * np.mean(d > iso):.1f} % of the voxels "
                 f"above the level, {100 * border_above(d, iso):.1f} % of the border; "
                 f"--inside {'low' if high else 'high'} takes the other)")
    box = _bounds(corners)
    return lines + ["world box of the voxel centres:"] + box[:3] + [
        box[3].replace("centroid:", "box centre:")]


def report(path) -> list[str]:
    """The lines ``surfels info`` prints for ``path``.

    Raises:
        FileFormatError: a missing or unreadable file, or one info does not read.
    """
    from ..errors import FileFormatError
    from ..io.formats import suffix_of, suffixes
    from ..io.meshes import MESH_SUFFIXES, POINT_SUFFIXES, ply_has_faces
    from ..io.paths import regular_file

    path = regular_file(path, "particle file, mesh or point set")
    suffix = path.suffix.lower()
    if suffix == ".ply":
        return mesh_lines(path) if ply_has_faces(path) else particle_lines(path)
    if suffix in MESH_SUFFIXES:
        return mesh_lines(path)
    if suffix in POINT_SUFFIXES:
        return point_lines(path)
    volumes = suffixes(reads="volume", but=(".raw", ".bin"))   # (raw voxels need a shape)
    if suffix_of(path) in volumes:
        return volume_lines(path)
    meshes = " ".join(suffixes(reads="mesh", but=(".ply",)))
    points = " ".join(suffixes(reads="points", but=(".ply",)))
    raise FileFormatError(f"{path}: info reads particle files (.ply), meshes ({meshes}, .ply "
                          f"with faces), point sets ({points}) and volumes "
                          f"({' '.join(volumes)}; raw "
                          f"voxels need their shape: surfels sample --shape), not "
                          f"{suffix_of(path) or 'a file without suffix'!r}")


@app.command(short_help="What a particle file or mesh holds: counts, sizes, bounds, topology.")
def info(
    file: Path = typer.Argument(..., metavar="FILE",
                                help="a particle file (.ply), a mesh (.obj .stl .off, .ply "
                                     "with faces) or a point set (.xyz)"),
) -> None:
    """Print what FILE holds, without sampling it.

    A particle file: count, layout and scale, sizes, bounds and centroid, in world units
    (the file's coordinates). A mesh: vertices, faces, bodies (pieces joined through
    edges), whether it is closed, the genus of each closed body, bounds.
    """
    print("\n".join(report(file)))
