"""Meshes and point sets -> particles, and the one entry point for any input file.

Mesh -> particles: trimesh's even surface sampling at the natural spacing, the mesh's
face normals, then settling (optionally on the mesh: ``MeshConstraint``) and, if asked,
the heterogeneous pass of §7.1. Like volumes (§7.0 step 3) the result is rescaled so the
smallest particle has size 1, with ``ParticleSystem.scale`` = the mesh length of one
model unit.

``surfels/__init__.py`` re-exports the sampling API from here: read_volume, Volume,
read_mesh, read_points, sample_volume, sample_mesh, sample_points, sample_file,
heterogenize.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import FileFormatError, ValidationError
from .hetero import heterogenize
from .io.meshes import read_mesh, read_points
from .io.volumes import Volume, read_volume
from .looks import paint_from_mesh
from .params import Params
from .system import ParticleSystem, natural_spacing
from .validate import particle_size
from .volume import (Progress, SurfaceConstraint, _check_iterations, check_count,
                     check_enough, normalize_scale, sample_volume, settle_and_merge,
                     spacing_filter)


class MeshConstraint(SurfaceConstraint):
    """A Simulation hook that keeps particles on a triangle mesh while they settle.

    Each step every active particle is projected onto the tangent plane of the nearest of
    a dense set of surface samples (about 16 per particle), a cheap stand-in for the
    closest point on the mesh (error ~ d^2 / 2R for sample distance d, curvature radius R).

    Args:
        mesh: the trimesh.Trimesh (world units).
        n_particles: how many particles will be constrained (sets the sample density).
    """

    def __init__(self, mesh, n_particles: int, seed: int = 0):
        import trimesh
        from scipy.spatial import cKDTree

        pts, fi = trimesh.sample.sample_surface(mesh, max(16 * int(n_particles), 1000),
                                                seed=seed)
        self.points = np.asarray(pts, dtype=np.float64)
        self.normals = np.asarray(mesh.face_normals[fi], dtype=np.float64)
        self._tree = cKDTree(self.points)

    def project(self, world: np.ndarray) -> np.ndarray:
        """(N, 3) points projected on the tangent plane of their nearest surface sample."""
        _, idx = self._tree.query(world)
        q, m = self.points[idx], self.normals[idx]
        return world - np.sum((world - q) * m, axis=1, keepdims=True) * m


def _as_mesh(mesh_or_path):
    from .io.meshes import check_mesh, read_mesh

    if isinstance(mesh_or_path, (str, Path)):
        return read_mesh(mesh_or_path)
    return check_mesh(mesh_or_path)


def mesh_particles(mesh, size: float, params: Params | None = None, seed: int = 0):
    """Even samples of ``mesh`` at the rest spacing of ``size`` (no settling).

    The count is area / (sqrt(3)/2 a^2), a the rest spacing (a triangular sheet's); the
    rejection radius of ``trimesh.sample.sample_surface_even`` starts at 0.6 a and shrinks
    until trimesh returns the full count (its culling removes more than it must).

    Returns:
        (positions (N, 3), normals (N, 3)) in the mesh's units, face normals.
    """
    import trimesh

    from .shapes import rest_spacing

    count = max(1, int(round(check_count(mesh.area, size, f"the mesh (area {mesh.area:.3g})",
                                         f"{size:g}", params))))
    a = rest_spacing(size, params)
    radius = 0.6 * a
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.ERROR)            # its "only got n/count samples" is expected here
    try:
        for _ in range(12):
            pts, fi = trimesh.sample.sample_surface_even(mesh, count, radius=radius, seed=seed)
            if len(pts) >= count:
                break
            radius *= 0.9
    finally:
        log.setLevel(level)
    return np.asarray(pts, dtype=np.float64), np.asarray(mesh.face_normals[fi], dtype=np.float64)


def sample_mesh(mesh_or_path, size: float = 1.0, iterations: int = 10,
                hetero: float | None = None, *, attach: bool = True,
                params: Params | None = None, progress: Progress | None = None,
                seed: int = 0, keep_coverage: bool = True,
                rules: dict | None = None) -> ParticleSystem:
    """Sample a triangle mesh into oriented particles.

    Args:
        mesh_or_path: a trimesh.Trimesh or a mesh file (OBJ, PLY, STL, OFF).
        size: particle size in the mesh's units (neighbours r(size, size) apart).
        iterations: settling steps (after sampling and again after the hetero pass).
        hetero: None, or the normal standard-deviation threshold of §7.1.
        attach: keep particles on the mesh while settling (``MeshConstraint``).
        params: physics constants for settling.
        progress: progress(stage, done, total) callback.
        seed: random seed of the surface sampling.
        keep_coverage, rules: as in :func:`surfels.sample_volume` (the heterogeneous
            settle under the coverage constraint; the merge rules).

    Returns:
        ParticleSystem in model units (smallest size 1); mesh = positions x ``scale``.
        A mesh with vertex colors, face colors or a texture gives the particles its
        colors at their settled positions (``surfels.looks.mesh_colors``).
    """
    import trimesh

    size = particle_size(size)
    iterations = _check_iterations(iterations)
    mesh = _as_mesh(mesh_or_path).copy()
    if mesh.is_watertight:
        trimesh.repair.fix_normals(mesh)              # consistent, outward winding
    pos, nrm = mesh_particles(mesh, size, params, seed)
    if progress:
        progress("sample", 1, 1)
    check_enough(ParticleSystem(pos, nrm, np.full(len(pos), size)),
                 f"the mesh (area {mesh.area:.3g})", f"{size:g}")
    system = normalize_scale(ParticleSystem(pos, nrm, np.full(len(pos), size)))
    hook = MeshConstraint(mesh, len(pos), seed) if attach and iterations else None
    system = settle_and_merge(system, iterations, hetero, params, progress, hook, keep_coverage, rules)
    return paint_from_mesh(system, mesh)  # colors at the settled positions (issue 23)


def sample_points(positions, normals=None, size: float | None = None, iterations: int = 10,
                  hetero: float | None = None, *, params: Params | None = None,
                  progress: Progress | None = None) -> ParticleSystem:
    """An oriented point set -> particles.

    Args:
        positions: (N, 3) points.
        normals: (N, 3) normals (estimated when None).
        size: particle size; None takes it from the points' median nearest-neighbour
            distance (every point kept). Given, the points are thinned with the spacing
            filter (cube half-edge 0.6 r(size, size), which tiles a surface at the
            natural spacing when the points are dense).
        iterations, hetero, params, progress: as in :func:`sample_mesh`.

    Returns:
        ParticleSystem in model units (smallest size 1), ``scale`` = input length of one
        model unit.
    """
    from scipy.spatial import cKDTree

    from .io.ply import estimate_normals
    from .shapes import rest_spacing

    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
        raise ValidationError(f"points must have shape (N, 3) with N >= 1, got {pos.shape}")
    nrm = estimate_normals(pos) if normals is None else np.asarray(normals, dtype=np.float64)
    iterations = _check_iterations(iterations)
    if size is None:
        if len(pos) < 2:
            raise ValidationError("a single point needs an explicit size")
        d, _ = cKDTree(pos).query(pos, k=2)
        spacing = float(np.median(d[:, 1]))
        if spacing <= 0:
            raise ValidationError("points coincide: give an explicit size")
        size = spacing / rest_spacing(1.0, params)
        keep = np.ones(len(pos), dtype=bool)
    else:
        size = particle_size(size)
        keep = spacing_filter(pos, 0.6 * float(natural_spacing(size)))
    system = ParticleSystem(pos[keep], nrm[keep], np.full(int(keep.sum()), float(size)))
    normalize_scale(system)
    return settle_and_merge(system, iterations, hetero, params, progress, None)


def input_kind(path) -> str:
    """What a file holds for sampling: ``"volume"``, ``"mesh"`` or ``"points"``.

    Raises:
        FileFormatError: missing file or an ending none of the readers take.
    """
    from .io.meshes import MESH_SUFFIXES, POINT_SUFFIXES, ply_has_faces
    from .io.formats import suffix_of
    from .io.volumes import VOLUME_SUFFIXES

    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such file")
    if path.is_dir():
        return "volume"                                    # a folder of TIFF slices
    suf = suffix_of(path)
    if suf in VOLUME_SUFFIXES:
        return "volume"
    if suf == ".ply":
        return "mesh" if ply_has_faces(path) else "points"
    if suf in MESH_SUFFIXES:
        return "mesh"
    if suf in POINT_SUFFIXES:
        return "points"
    raise FileFormatError(f"{path}: cannot sample a '{suf or path.name}' file; volumes: "
                          f"{', '.join(VOLUME_SUFFIXES)}; meshes: {', '.join(MESH_SUFFIXES)}; "
                          f"point sets: {', '.join(POINT_SUFFIXES)}")


def sample_file(path, size: float | None = None, hetero: float | None = None,
                iterations: int = 10, iso: float | None = None,
                progress: Callable[[str, int, int], None] | None = None,
                colormap: str | None = None, color_volume=None, labels: bool = False,
                **kw) -> ParticleSystem:
    """Sample any supported file: a volume, a mesh or an oriented point set.

    Args:
        path: the input file.
        size: particle size (voxels for volumes, file units for meshes and points; None:
            1 for volumes and meshes, estimated for points).
        hetero: None, or the §7.1 threshold.
        iterations: settling steps.
        iso: iso level for volumes (None: Otsu).
        progress: progress(stage, done, total).
        colormap, color_volume, labels: volumes only, how to color the particles
            (``surfels.looks.paint_volume``): intensities through the named colormap, or
            the values of a color volume beside the shape volume (intensity, labels, or
            RGB); none of them: no colors. Meshes bring their own colors.
        **kw: passed to the volume reader (``shape``, ``dtype``, ``spacing``, ...).
    """
    kind = input_kind(path)
    if kind == "volume":
        system = sample_volume(path, 1.0 if size is None else size, hetero, iterations, iso,
                               progress=progress, **kw)
        if colormap is not None or color_volume is not None or labels:
            from .looks import paint_volume

            read_kw = {k: v for k, v in kw.items() if k in ("shape", "dtype", "spacing",
                                                            "fill_nan", "key")}
            paint_volume(system, path, colormap=colormap, color_volume=color_volume,
                         labels=labels, **read_kw)
        return system
    if colormap is not None or color_volume is not None or labels:
        raise ValidationError(f"{path}: colormap, color_volume and labels apply to volumes "
                              "only (a mesh brings its own colors)")
    if iso is not None:
        raise ValidationError(f"{path}: iso applies to volumes only")
    if kw:
        raise ValidationError(f"{path}: {', '.join(sorted(kw))} apply to volumes only")
    if kind == "mesh":
        return sample_mesh(path, 1.0 if size is None else size, iterations, hetero,
                           progress=progress)
    if size is None and Path(path).suffix.lower() == ".ply":
        # a particle file: keep its sizes and scale, only settle (and merge if asked)
        from .io import load

        return settle_and_merge(normalize_scale(load(path)), iterations, hetero, None, progress, None)
    pos, nrm = read_points(path)
    return sample_points(pos, nrm, size, iterations, hetero, progress=progress)


__all__ = ["Volume", "heterogenize", "input_kind", "read_mesh", "read_points", "read_volume",
           "sample_file", "sample_mesh", "sample_points", "sample_volume"]


# ------------------------------------------------------------- LOAD readers
def load_mesh_file(path) -> ParticleSystem:
    """LOAD reader for meshes (.obj, .stl, .off): size-1 particles, 10 settling steps."""
    return sample_file(path, size=None, iterations=10)
