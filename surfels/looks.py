"""The look of sampled particles (issue 23): colors from meshes and volumes.

- Meshes: vertex colors interpolated barycentrically on the closest face to each
  particle (trimesh's closest-point query), face colors taken from that face, and
  textured meshes (trimesh ``TextureVisuals``) looked up in their image through the
  interpolated UVs.
- Volumes: the intensity at each particle (trilinear, in world units through the
  volume's affine) mapped through a named colormap
  (``surfels.render.colors.COLORMAP_NAMES``), or an RGB volume ((I, J, K, 3), uint8 or
  floats in [0, 1]) or a label volume read at the nearest voxel.

Every function takes positions in **world units** (the mesh's or volume's; a sampled
system's model positions x ``system.scale``).
"""

from __future__ import annotations

import numpy as np

from .errors import ValidationError
from .system import ParticleSystem


def has_colors(mesh) -> bool:
    """Whether a trimesh.Trimesh carries vertex colors, face colors or a texture image
    (trimesh gives every mesh a default face color: that one does not count)."""
    vis = getattr(mesh, "visual", None)
    if vis is None:
        return False
    if vis.kind == "texture":
        return _texture_image(vis) is not None or _material_color(vis) is not None
    return vis.kind in ("vertex", "face")


def _texture_image(vis):
    mat = getattr(vis, "material", None)
    img = getattr(mat, "image", None)
    if img is None:
        img = getattr(mat, "baseColorTexture", None)
    return img if img is not None and getattr(vis, "uv", None) is not None else None


def _material_color(vis):
    mat = getattr(vis, "material", None)
    for name in ("main_color", "baseColorFactor", "diffuse"):
        c = getattr(mat, name, None)
        if c is not None:
            return np.asarray(c, dtype=np.float64).reshape(-1)[:3] / 255.0
    return None


def closest_on_mesh(mesh, points, k: int = 8, chunk: int = 65536):
    """Closest points of a triangle mesh to ``points`` and the faces holding them.

    trimesh's own query needs the optional rtree package; this one takes, per point, the
    faces around its nearest vertex and the ``k`` faces of nearest centroid as candidates
    and keeps the closest point over them (``trimesh.triangles.closest_point``, exact per
    triangle). On a mesh that is not pathologically skewed the true face is among them.

    Args:
        mesh: a trimesh.Trimesh.
        points: (N, 3) positions (the mesh's units).
        k: nearest-centroid candidates per point.
        chunk: points per batch (bounds the memory to about chunk x candidates x 72 B).

    Returns:
        ((N, 3) closest points, (N,) int64 face indices).
    """
    import trimesh
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tris = np.asarray(mesh.triangles, dtype=np.float64)
    k = int(min(k, len(tris)))
    _, near_v = cKDTree(mesh.vertices).query(pts)
    _, near_f = cKDTree(tris.mean(axis=1)).query(pts, k=k)
    near_f = np.asarray(near_f, dtype=np.int64).reshape(len(pts), k)
    ring = np.asarray(mesh.vertex_faces, dtype=np.int64)[near_v]  # padded with -1
    cand = np.concatenate([near_f, np.where(ring < 0, near_f[:, :1], ring)], axis=1)
    closest = np.empty_like(pts)
    face = np.empty(len(pts), dtype=np.int64)
    for a in range(0, len(pts), chunk):
        c = cand[a:a + chunk]
        p = np.repeat(pts[a:a + chunk], c.shape[1], axis=0)
        q = trimesh.triangles.closest_point(tris[c.ravel()], p).reshape(c.shape + (3,))
        d = np.sum((q - pts[a:a + chunk, None]) ** 2, axis=2)
        best = np.argmin(d, axis=1)
        rows = np.arange(len(c))
        closest[a:a + chunk] = q[rows, best]
        face[a:a + chunk] = c[rows, best]
    return closest, face


def mesh_colors(mesh, points) -> np.ndarray | None:
    """Colors of ``mesh`` at the points closest to ``points``.

    Args:
        mesh: a trimesh.Trimesh.
        points: (N, 3) world positions.

    Returns:
        (N, 3) float64 RGB in [0, 1], or None when the mesh has no colors.
    """
    import trimesh

    if not has_colors(mesh):
        return None
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros((0, 3))
    closest, tri = closest_on_mesh(mesh, pts)
    faces = mesh.faces[tri]
    bary = trimesh.triangles.points_to_barycentric(mesh.triangles[tri], closest)
    bary = np.clip(np.nan_to_num(bary, nan=1.0 / 3.0), 0.0, None)
    bary /= np.maximum(bary.sum(axis=1, keepdims=True), 1e-300)
    vis = mesh.visual
    if vis.kind == "vertex":
        vc = np.asarray(vis.vertex_colors, dtype=np.float64)[:, :3] / 255.0
        return np.clip(np.einsum("nk,nkc->nc", bary, vc[faces]), 0.0, 1.0)
    if vis.kind == "face":
        return np.asarray(vis.face_colors, dtype=np.float64)[tri, :3] / 255.0
    image = _texture_image(vis)
    if image is None:
        return np.tile(_material_color(vis), (len(pts), 1))
    uv = np.einsum("nk,nkc->nc", bary, np.asarray(vis.uv, dtype=np.float64)[faces])
    return trimesh.visual.color.uv_to_color(uv, image)[:, :3].astype(np.float64) / 255.0


def volume_values(volume, points, order: int = 1) -> np.ndarray:
    """Values of a scalar volume at world ``points``.

    Args:
        volume: a ``surfels.io.volumes.Volume`` (data and affine).
        points: (N, 3) world positions.
        order: 1 trilinear (intensities), 0 nearest voxel (labels).

    Returns:
        (N,) float64; points outside the grid take the nearest edge voxel's value.
    """
    from scipy.ndimage import map_coordinates

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    inv = np.linalg.inv(volume.affine)
    ijk = pts @ inv[:3, :3].T + inv[:3, 3]
    return map_coordinates(volume.data, ijk.T, order=order, mode="nearest")


def rgb_volume_colors(rgb, affine, points) -> np.ndarray:
    """Colors of an RGB volume (I, J, K, 3) (uint8 0..255 or floats in [0, 1]) at world
    ``points``, from the nearest voxel.

    Raises:
        ValidationError: a wrong shape or values out of range.
    """
    arr = np.asarray(rgb)
    if arr.ndim != 4 or arr.shape[3] not in (3, 4):
        raise ValidationError(f"an RGB color volume must have shape (I, J, K, 3), got {arr.shape}")
    scale = 255.0 if arr.dtype.kind in "biu" else 1.0
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    inv = np.linalg.inv(np.asarray(affine, dtype=np.float64))
    ijk = np.rint(pts @ inv[:3, :3].T + inv[:3, 3]).astype(np.int64)
    ijk = np.clip(ijk, 0, np.array(arr.shape[:3]) - 1)
    out = arr[ijk[:, 0], ijk[:, 1], ijk[:, 2], :3].astype(np.float64) / scale
    if out.size and not (np.min(out) >= 0 and np.max(out) <= 1):
        raise ValidationError("RGB color volume values must be 0..255 (integers) or in [0, 1]")
    return out


def paint_from_volume(system: ParticleSystem, volume, colormap: str | None = "gray",
                      labels: bool = False, depth: float | None = None,
                      attribute: str | None = None, vrange=None) -> ParticleSystem:
    """Color ``system`` (in place) from a scalar volume and keep its values as an attribute.

    Each particle reads the volume at ``depth`` world units inside the surface (along
    -normal; normals point out of the object): on the iso-surface itself every
    intensity is about the iso level.

    Args:
        system: sampled particles (model units, ``scale``: world length of one unit).
        volume: a ``Volume`` (the shape volume or one beside it, same world frame).
        colormap: a name of ``surfels.render.colors.COLORMAP_NAMES`` or None (keep the
            values as an attribute only).
        labels: read the nearest voxel (a label volume) and color through ``"labels"``.
        depth: world distance inside the surface (default half the smallest voxel edge).
        attribute: the attribute name for the values (``"label"`` or ``"intensity"``
            by default).
        vrange: (vmin, vmax) of the colormap; default the volume's 1st-99th percentiles.

    Returns:
        ``system``.
    """
    from .render.colors import named_colormap

    if depth is None:
        depth = 0.5 * float(np.min(volume.spacing))
    world = system.positions * system.scale - depth * system.normals
    vals = volume_values(volume, world, order=0 if labels else 1)
    system.set_attribute(attribute or ("label" if labels else "intensity"), vals)
    if colormap is not None or labels:
        if labels:
            system.set_colors(named_colormap(vals, "labels").astype(np.float64))
        else:
            lo, hi = vrange if vrange is not None else np.percentile(volume.data, [1, 99])
            system.set_colors(np.clip(named_colormap(vals, colormap, lo, hi), 0, 1)
                              .astype(np.float64))
    return system


def paint_from_mesh(system: ParticleSystem, mesh) -> ParticleSystem:
    """Give ``system`` (in place) the colors of ``mesh`` at its particles (world = model x
    scale); a mesh without colors leaves it as it is. Returns ``system``."""
    cols = mesh_colors(mesh, system.positions * system.scale)
    if cols is not None:
        system.set_colors(cols)
    return system


def paint_volume(system: ParticleSystem, shape_volume=None, *, colormap: str | None = None,
                 color_volume=None, labels: bool = False, **read_kw) -> ParticleSystem:
    """Color particles sampled from a volume (the ``surfels sample`` options).

    Args:
        system: particles sampled from ``shape_volume`` (edited in place).
        shape_volume: the volume they were sampled from (a ``Volume``, array or path);
            its affine places an RGB ``color_volume``, its intensities are mapped when
            no ``color_volume`` is given.
        colormap: the colormap of intensities (``COLORMAP_NAMES``; default ``"gray"``).
        color_volume: None; a path or array of a scalar volume in the same world frame
            (intensity or, with ``labels``, labels); or an RGB volume, an (I, J, K, 3)
            array or ``.npy`` file over the shape volume's grid.
        labels: read the values at the nearest voxel and give each label its color.
        **read_kw: reader keywords (``spacing``, ``shape``, ``dtype``, ...) for paths.

    Returns:
        ``system``.
    """
    from pathlib import Path

    from .io.volumes import Volume, read_volume

    def volume(v):
        if isinstance(v, Volume):
            return v
        if isinstance(v, (str, Path)):
            return read_volume(v, **read_kw)
        spacing = read_kw.get("spacing")
        aff = np.diag(list(np.broadcast_to(1.0 if spacing is None else spacing, 3)) + [1.0])
        return Volume(np.asarray(v, dtype=np.float64), aff)

    if color_volume is not None:
        arr = color_volume
        if isinstance(arr, (str, Path)) and str(arr).lower().endswith(".npy"):
            arr = np.load(arr, allow_pickle=False)
        if isinstance(arr, np.ndarray) and arr.ndim == 4:
            if shape_volume is None:
                raise ValidationError("an RGB color volume needs the shape volume (its grid)")
            system.set_colors(rgb_volume_colors(arr, volume(shape_volume).affine,
                                                system.positions * system.scale))
            return system
        return paint_from_volume(system, volume(arr), colormap or "gray", labels=labels)
    if shape_volume is None:
        raise ValidationError("paint_volume needs the shape volume or a color volume")
    return paint_from_volume(system, volume(shape_volume), colormap or "gray", labels=labels)
