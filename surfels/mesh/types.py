"""Mesh: a triangle mesh with per-vertex normals, and its export (OBJ, PLY, STL, OFF)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from ..io.formats import suffixes

#: File extensions save_mesh understands, and trimesh's name for each format.
MESH_FORMATS = {s: s[1:] for s in suffixes(writes="mesh")}


@dataclass(eq=False)
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (V, 3) float64 positions (length units).
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from outside.
        vertex_normals: (V, 3) float64 unit normals (from the particles).
        particle_index: (V,) int64 index of the particle each vertex came from, or -1.
        scale: length of one model unit in the source data's units (from the particle
            system); :func:`save_mesh` writes vertices x scale.
        info: free-form facts about how the mesh was made (e.g. triangulate's face
            counts per pass).
        vertex_colors: (V, 3) float64 RGB in [0, 1] (the particles' colors), or None;
            :func:`save_mesh` writes them to PLY (red green blue uchar) and OBJ
            (``v x y z r g b``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray | None = None
    particle_index: np.ndarray | None = field(default=None)
    scale: float = 1.0
    info: dict = field(default_factory=dict, compare=False)
    vertex_colors: np.ndarray | None = None

    def __post_init__(self):
        v = np.ascontiguousarray(np.asarray(self.vertices, dtype=np.float64))
        if v.size == 0:
            v = v.reshape(0, 3)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValidationError(f"Mesh vertices must have shape (V, 3), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValidationError("Mesh vertices must be finite")
        f = np.asarray(self.faces)
        if f.size == 0:
            f = f.reshape(0, 3)
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValidationError(f"Mesh faces must have shape (F, 3), got {f.shape}")
        if f.size and not np.issubdtype(f.dtype, np.integer):
            if not np.all(f == np.round(f)):
                raise ValidationError("Mesh faces must hold integer vertex indices")
        f = np.ascontiguousarray(f.astype(np.int64))
        if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
            raise ValidationError(f"Mesh faces index vertices outside 0..{v.shape[0] - 1}")
        if self.vertex_normals is None:
            nrm = None
        else:
            nrm = np.ascontiguousarray(np.asarray(self.vertex_normals, dtype=np.float64))
            if nrm.shape != v.shape:
                raise ValidationError(f"Mesh vertex_normals must have shape {v.shape}, "
                                      f"got {nrm.shape}")
        if self.particle_index is None:
            pid = np.full(v.shape[0], -1, dtype=np.int64)
        else:
            pid = np.asarray(self.particle_index, dtype=np.int64)
            if pid.shape != (v.shape[0],):
                raise ValidationError(f"Mesh particle_index must have shape ({v.shape[0]},)")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValidationError(f"Mesh scale must be finite and > 0, got {self.scale}")
        self.scale = float(self.scale)
        if self.vertex_colors is not None:
            from ..system import as_colors

            self.vertex_colors = as_colors(self.vertex_colors, v.shape[0], "Mesh vertex_colors")
        self.vertices, self.faces, self.vertex_normals, self.particle_index = v, f, nrm, pid

    @classmethod
    def from_particles(cls, positions: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                       keep_unused: bool = False, info: dict | None = None,
                       scale: float = 1.0, colors: np.ndarray | None = None) -> "Mesh":
        """Mesh over particle centres; drops particles no face uses unless keep_unused.
        ``colors``: the particles' (N, 3) colors, carried to their vertices."""
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        n = positions.shape[0]
        if keep_unused:
            return cls(positions.copy(), faces, normals.copy(), np.arange(n, dtype=np.int64),
                       scale, dict(info or {}), None if colors is None else colors.copy())
        used = np.zeros(n, dtype=bool)
        used[faces.ravel()] = True
        idx = np.flatnonzero(used)
        remap = np.full(n, -1, dtype=np.int64)
        remap[idx] = np.arange(idx.size)
        return cls(positions[idx], remap[faces], normals[idx], idx.astype(np.int64), scale,
                   dict(info or {}), None if colors is None else colors[idx])

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def face_normals(self) -> np.ndarray:
        """(F, 3) unit face normals by the right-hand rule (zero rows for degenerate faces)."""
        v = self.vertices
        f = self.faces
        c = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        ln = np.linalg.norm(c, axis=1, keepdims=True)
        return np.divide(c, ln, out=np.zeros_like(c), where=ln > 0)

    def quality(self):
        """The quality report (:func:`surfels.mesh.quality.mesh_quality`)."""
        from .quality import mesh_quality

        return mesh_quality(self)

    def to_trimesh(self, world: bool = False):
        """A ``trimesh.Trimesh`` (no processing: vertices and faces kept as they are).

        Args:
            world: multiply the vertices by ``scale`` (source data units).
        """
        import trimesh

        kw = {}
        if self.vertex_normals is not None:
            kw["vertex_normals"] = self.vertex_normals
        if self.vertex_colors is not None:
            from ..io.ply import to_uint8

            kw["vertex_colors"] = to_uint8(self.vertex_colors)
        v = self.vertices * self.scale if world else self.vertices
        return trimesh.Trimesh(vertices=v, faces=self.faces, process=False, validate=False, **kw)

    def save(self, path, world: bool = True) -> Path:
        """Write to ``path``; the extension picks the format (see :func:`save_mesh`)."""
        return save_mesh(self, path, world=world)


def mesh_format(path) -> str:
    """trimesh's file type for ``path``'s extension; ValidationError if unsupported."""
    ext = Path(path).suffix.lower()
    if ext not in MESH_FORMATS:
        raise ValidationError(f"cannot write a mesh as {ext or 'a file without extension'!r}: "
                              f"use one of {', '.join(sorted(MESH_FORMATS))}")
    return MESH_FORMATS[ext]


def save_mesh(mesh: Mesh, path, world: bool = True) -> Path:
    """Write a mesh atomically; the extension chooses OBJ, PLY (binary), STL (binary) or OFF.

    OBJ and PLY carry the vertex normals and colors; STL and OFF hold only geometry.

    Args:
        mesh: the mesh.
        path: target file; its folder must exist.
        world: write vertices x ``mesh.scale`` (the source data's units, as the
            particle system's scale records them); False writes model units.

    Returns:
        The path written.
    """
    from ..io.atomic import atomic_path

    if not isinstance(mesh, Mesh):
        raise ValidationError(f"save_mesh needs a Mesh, got {type(mesh).__name__}")
    ftype = mesh_format(path)
    tm = mesh.to_trimesh(world=world)
    kw = {}
    if ftype == "obj":
        kw = {"include_normals": mesh.vertex_normals is not None, "include_texture": False}
    elif ftype == "ply":
        kw = {"encoding": "binary", "vertex_normal": mesh.vertex_normals is not None}
    data = tm.export(file_type=ftype, **kw)
    if isinstance(data, str):
        data = data.encode("utf-8")
    target = Path(path)
    with atomic_path(target) as tmp:
        Path(tmp).write_bytes(data)
    return target


def load_mesh(path) -> Mesh:
    """Read a triangle mesh (OBJ, PLY, STL, OFF) as a :class:`Mesh`.

    Reads through :func:`surfels.io.meshes.read_mesh` (trimesh; coincident vertices
    are merged, so STL files come back connected).
    """
    from ..io.meshes import read_mesh

    tm = read_mesh(path)
    colors = (np.asarray(tm.visual.vertex_colors)[:, :3] if tm.visual.kind == "vertex" else None)
    return Mesh(np.asarray(tm.vertices), np.asarray(tm.faces),
                np.asarray(tm.vertex_normals, dtype=np.float64), vertex_colors=colors)
