"""Mesh and oriented point-set readers (DESIGN §6).

Triangle meshes (OBJ, PLY, STL, OFF, and whatever else trimesh reads) come back as a
``trimesh.Trimesh``; oriented point sets (a PLY without faces, or an ``.xyz`` text file
of ``x y z [nx ny nz]`` rows) come back as an ``(positions, normals)`` pair.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FileFormatError, ValidationError
from .formats import suffixes
from .paths import regular_file

MESH_SUFFIXES = suffixes(reads="mesh")
"""Endings read_mesh is meant for (trimesh may read more)."""
POINT_SUFFIXES = suffixes(reads="points")
"""Endings read_points understands (a PLY without faces, text rows)."""


def _check_path(path) -> Path:
    return regular_file(path, "mesh or point file")


def _load_trimesh(path: Path):
    import trimesh

    try:
        return trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types on bad input
        raise FileFormatError(f"{path}: not a readable mesh file ({type(exc).__name__}: "
                              f"{exc})") from exc


def ply_has_faces(path) -> bool:
    """True when a PLY file declares a non-empty ``face`` element."""
    path = _check_path(path)
    try:
        with open(path, "rb") as fh:
            if fh.readline().strip() != b"ply":
                raise FileFormatError(f"{path}: not a PLY file (no 'ply' magic line)")
            for _ in range(10000):
                line = fh.readline(4096)
                if not line or line.strip() == b"end_header":
                    break
                parts = line.split()
                if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
                    return int(parts[2]) > 0
    except OSError as exc:
        raise FileFormatError(f"{path}: not a readable PLY file ({exc})") from exc
    except ValueError as exc:
        raise FileFormatError(f"{path}: malformed PLY header ({exc})") from exc
    return False


def read_mesh(path):
    """Read a triangle mesh.

    Args:
        path: an OBJ, PLY, STL or OFF file (any format trimesh reads).

    Returns:
        trimesh.Trimesh with at least one face, finite vertices and no degenerate faces.

    Raises:
        FileFormatError: missing or unreadable file, or a file holding no triangles.
    """
    import trimesh

    path = _check_path(path)
    mesh = _load_trimesh(path)
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise FileFormatError(f"{path}: holds no triangles (a point set? use read_points)")
    return check_mesh(mesh, str(path))


def check_mesh(mesh, source: str = "<mesh>"):
    """Validate a trimesh.Trimesh: faces present, finite vertices, non-zero area.

    Degenerate (zero-area) faces are dropped. Returns the (possibly cleaned) mesh.
    """
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise ValidationError(f"{source}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise ValidationError(f"{source}: mesh has no faces")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValidationError(f"{source}: mesh vertices hold NaN or infinite values")
    good = mesh.area_faces > 1e-14 * max(mesh.area, 1e-300)
    if not good.all():
        mesh = mesh.copy()
        mesh.update_faces(good)
        mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or mesh.area <= 0:
        raise ValidationError(f"{source}: mesh has zero surface area")
    return mesh


def read_points(path) -> tuple[np.ndarray, np.ndarray]:
    """Read an oriented point set.

    Args:
        path: a PLY file with a vertex element (normals nx ny nz used when present), or a
            whitespace/comma separated text file (``.xyz``, ``.pts``, ``.txt``) with 3
            (x y z) or 6 (x y z nx ny nz) numbers per row; ``#`` starts a comment.

    Returns:
        (positions (N, 3), normals (N, 3)) float64 in the file's world units (a surfels
        particle file's positions x its scale, whatever its layout); missing or zero
        normals are estimated from the neighbors and oriented consistently
        (``surfels.io.ply.estimate_normals``).

    Raises:
        FileFormatError: missing, unreadable or malformed file.
    """
    from .ply import estimate_normals, load

    path = _check_path(path)
    if path.suffix.lower() == ".ply":
        system = load(path)
        return system.positions * system.scale, system.normals
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: not a readable text point file ({exc})") from exc
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) not in (3, 6):
            raise FileFormatError(f"{path}:{lineno}: expected 3 (x y z) or 6 (x y z nx ny nz) "
                                  f"numbers, got {len(parts)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError as exc:
            raise FileFormatError(f"{path}:{lineno}: not a number ({exc})") from exc
    if not rows:
        raise FileFormatError(f"{path}: holds no points")
    if len({len(r) for r in rows}) != 1:
        raise FileFormatError(f"{path}: rows mix 3 and 6 columns")
    arr = np.asarray(rows, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise FileFormatError(f"{path}: holds NaN or infinite values")
    pos = arr[:, :3]
    if arr.shape[1] == 6:
        nrm = arr[:, 3:].copy()
        norm = np.linalg.norm(nrm, axis=1)
        bad = norm < 1e-9
        if bad.any():
            nrm[bad] = estimate_normals(pos)[bad]
            norm = np.linalg.norm(nrm, axis=1)
        nrm /= norm[:, None]
    else:
        nrm = estimate_normals(pos)
    return pos, nrm
