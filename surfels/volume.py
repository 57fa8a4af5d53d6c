"""Volume -> homogeneous (or heterogeneous) particles (thesis §7.0, §7.1).

The pipeline of §7.0:

1. Marching cubes (skimage) at an iso level, given or chosen by Otsu's method.
2. Each cube's polygon (the n-2 triangles marching cubes reports in one cube) gives a
   candidate particle: its centroid (the mean of the triangles' vertices) and the mean
   of its triangles' normals, turned to point out of the object.
3. The spacing filter: candidates are taken in order, and one is kept only when no kept
   particle lies inside the cube of half-edge ``spacing`` centred on it (the thesis'
   "cube" check, a quick stand-in for a sphere), with a spatial hash over the cells.
4. The system is rescaled so the smallest particle has size 1; the scale is recorded
   in ``ParticleSystem.scale`` (world = model x scale), so files and meshes made from
   it can be put back into the volume's own units.
5. K settling iterations with :class:`surfels.Simulation`.
6. Optionally the heterogeneous pass of §7.1 (:func:`surfels.heterogenize`, coverage its
   invariant), then K more settling iterations under the coverage constraint
   (:func:`surfels.hetero.heterogeneous_stage`).

Units: ``size`` is measured in voxels (edges of the smallest voxel), as in the thesis
(a size-0.5 particle on its 30^3 head is 0.866 voxels apart). World coordinates are the
volume's (the NIfTI affine, or the voxel spacing given).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .errors import ValidationError
from .hetero import heterogeneous_stage
from .io.volumes import Volume, check_volume_array, read_volume, spacing_affine
from .params import Params
from .physics.neighbors import build_cell_table as _build_table, cell_bucket as _bucket
from .physics.simulation import _check_iterations, settle  # noqa: F401  (settle: surfels.volume.settle)
from .system import ParticleSystem, natural_spacing, normalize_scale  # noqa: F401
from .validate import hetero_threshold, particle_size

Progress = Callable[[str, int, int], None]
"""progress(stage, done, total): stage is "marching cubes", "filter", "settle", ..."""


# ---------------------------------------------------------------- spacing filter
@njit(cache=True)
def _cube_filter(pts, half):
    """Greedy acceptance in input order: keep pts[i] unless a kept point lies within
    Chebyshev distance < half of it. Cells of edge ``half`` hashed as in neighbors.py."""
    n = pts.shape[0]
    nb = 16
    while nb < 2 * n:
        nb *= 2
    cells, start, order = _build_table(pts, half, nb)
    mask = np.int64(nb - 1)
    kept = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        cx, cy, cz = cells[i, 0], cells[i, 1], cells[i, 2]
        ok = True
        for dx in range(-1, 2):
            if not ok:
                break
            for dy in range(-1, 2):
                if not ok:
                    break
                for dz in range(-1, 2):
                    qx, qy, qz = cx + dx, cy + dy, cz + dz
                    b = _bucket(qx, qy, qz, mask)
                    for t in range(start[b], start[b + 1]):
                        j = order[t]
                        if not kept[j]:
                            continue
                        if abs(pts[j, 0] - pts[i, 0]) < half and \
                                abs(pts[j, 1] - pts[i, 1]) < half and \
                                abs(pts[j, 2] - pts[i, 2]) < half:
                            ok = False
                            break
                    if not ok:
                        break
        kept[i] = ok
    return kept


def spacing_filter(points: np.ndarray, spacing: float) -> np.ndarray:
    """The thesis' spacing filter (§7.0 step 2): greedy cube check in input order.

    Args:
        points: (N, 3) candidate positions.
        spacing: half-edge of the cube that must hold no earlier kept point (length units).

    Returns:
        (N,) bool mask of the kept points; every two kept points differ by at least
        ``spacing`` along some axis.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValidationError(f"points must have shape (N, 3), got {pts.shape}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValidationError(f"spacing must be finite and > 0, got {spacing}")
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    return _cube_filter(pts, float(spacing))


# ------------------------------------------------------------ marching cubes
def auto_iso(data: np.ndarray) -> float:
    """Otsu's threshold of the voxel values (skimage.filters.threshold_otsu), or, where the
    values jump across it by more than two of Otsu's 256 histogram bins, the midpoint of
    the jump.

    Otsu's method splits the values into those at or below its threshold and those above;
    on a 0/1 mask it returns 0.002 (its first bin), which puts the surface almost one
    voxel outside the object, where 0.5 puts it halfway between the voxels inside and
    outside. Values that are dense around the threshold (an MR scan) keep Otsu's level.
    """
    from skimage.filters import threshold_otsu

    t = float(threshold_otsu(np.ravel(data)))   # (flat: a last axis of 3 is no RGB here)
    lo, hi = data.min(), data.max()
    below = float(np.max(data, where=data <= t, initial=lo))
    above = float(np.min(data, where=data > t, initial=hi))
    if below <= t < above and above - below > 2.0 * (float(hi) - float(lo)) / 256.0:
        return 0.5 * (below + above)
    return t


def border_above(data: np.ndarray, iso: float) -> float:
    """Share of the volume's border voxels (its six faces) above the iso level."""
    border = np.concatenate([data[[0, -1]].ravel(), data[:, [0, -1]].ravel(),
                             data[:, :, [0, -1]].ravel()])
    return float(np.mean(border > iso))


def _inside_is_high(data: np.ndarray, iso: float) -> bool:
    """The object is the side of the iso level that the volume's border mostly is not."""
    return border_above(data, iso) <= 0.5


def _level_and_side(volume: Volume, iso: float | None, inside: str, what: str) -> tuple[float, bool]:
    """The checked iso level (Otsu's when None) and whether the object is its high side.

    Raises:
        ValidationError: constant volume, iso outside the data range, bad ``inside``.
    """
    data = volume.data
    lo, hi = float(data.min()), float(data.max())
    if lo == hi:
        raise ValidationError(f"{volume.source}: the volume is constant (every voxel is {lo:g}): "
                              f"there is no {what}")
    iso = auto_iso(data) if iso is None else float(iso)
    if not np.isfinite(iso) or not (lo < iso < hi):
        raise ValidationError(f"{volume.source}: iso level {iso:g} is outside the data range "
                              f"({lo:g}, {hi:g}); no surface crosses it")
    if inside not in ("auto", "high", "low"):
        raise ValidationError(f"inside must be 'auto', 'high' or 'low', got {inside!r}")
    return iso, (_inside_is_high(data, iso) if inside == "auto" else inside == "high")


def surface_polygons(volume: Volume, iso: float | None = None, inside: str = "auto",
                     supersample: int = 1):
    """Marching cubes, grouped into one polygon per cube (§7.0 step 2).

    Args:
        volume: the Volume.
        iso: iso level; None picks Otsu's threshold.
        inside: which values are inside the object: ``"high"``, ``"low"`` or ``"auto"``
            (the side the volume's border is not on). Normals point out of the object.
        supersample: run marching cubes on the volume resampled (trilinearly) this many
            times finer along each axis, for particles smaller than a voxel.

    Returns:
        dict with ``centroids`` (P, 3) world, ``normals`` (P, 3) unit world (out of the
        object), ``iso`` (the level used), ``area`` (world area of the surface), ``verts``
        (V, 3) world, ``faces`` (F, 3) and ``high`` (whether the object is the high side).
        Polygons come in marching-cubes (scan) order.

    Raises:
        ValidationError: constant volume, or an iso level outside the data range.
    """
    from skimage.measure import marching_cubes

    data = volume.data
    iso, high = _level_and_side(volume, iso, inside, "surface to sample")
    f = int(supersample)
    if f < 1:
        raise ValidationError(f"supersample must be an integer >= 1, got {supersample!r}")
    grid = data
    if f > 1:
        from scipy.ndimage import zoom

        grid = zoom(data, f, order=1, grid_mode=False)
    verts, faces, _, _ = marching_cubes(grid, iso, allow_degenerate=False)
    if len(faces) == 0:
        raise ValidationError(f"{volume.source}: no surface at iso level {iso:g}")
    tri = verts[faces]                                   # (F, 3, 3) grid coordinates
    # skimage orients faces so that their cross product points to increasing values
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    if high:
        fn = -fn
    cube = np.floor(tri.mean(axis=1)).astype(np.int64)
    cube = np.clip(cube, 0, np.array(grid.shape) - 2)
    key = (cube[:, 0] * grid.shape[1] + cube[:, 1]) * grid.shape[2] + cube[:, 2]
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    count = np.bincount(inv).astype(np.float64)
    cen = np.stack([np.bincount(inv, tri[:, :, a].mean(axis=1)) for a in range(3)], 1)
    cen /= count[:, None]
    nrm = np.stack([np.bincount(inv, fn[:, a]) for a in range(3)], 1)
    ok = np.linalg.norm(nrm, axis=1) > 1e-12
    scan = np.argsort(first, kind="stable")             # keep marching-cubes order
    scan = scan[ok[scan]]
    # grid index -> voxel index (zoom with grid_mode=False maps corner to corner)
    to_voxel = (np.array(data.shape) - 1.0) / (np.array(grid.shape) - 1.0)
    verts_w = volume.to_world(verts * to_voxel)
    tri_w = verts_w[faces]
    area = 0.5 * float(np.linalg.norm(np.cross(tri_w[:, 1] - tri_w[:, 0],
                                               tri_w[:, 2] - tri_w[:, 0]), axis=1).sum())
    return {"centroids": volume.to_world(cen[scan] * to_voxel),
            "normals": volume.normals_to_world(nrm[scan] / to_voxel),
            "iso": iso, "area": area, "verts": verts_w, "faces": faces, "high": high}


def tiling_filter(points: np.ndarray, area: float, size: float,
                  params: Params | None = None) -> tuple[np.ndarray, float]:
    """The spacing filter with its cube sized so the kept points tile the surface.

    The thesis' cube of half-edge r(s, s) keeps about half the particles a surface of
    that area needs at the natural spacing (0.46 on a sphere), and settling cannot fill
    the holes that leaves. So the half-edge is found by bisection between 0.3 and 1.0
    r(s, s) such that the count is closest to area / (sqrt(3)/2 a^2), the count of a
    triangular sheet at the rest spacing a (``surfels.rest_spacing``).

    Args:
        points: (N, 3) candidates in order.
        area: the surface's area (length units squared).
        size: particle size (length units).

    Returns:
        (kept mask (N,), half-edge used).
    """
    from .shapes import rest_spacing

    r = float(natural_spacing(size))
    target = area / (np.sqrt(3.0) / 2.0 * rest_spacing(size, params) ** 2)
    lo, hi = 0.3 * r, r
    best = (np.inf, None, hi)
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        kept = spacing_filter(points, mid)
        n = int(kept.sum())
        if abs(n - target) < best[0]:
            best = (abs(n - target), kept, mid)
        if n > target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-3 * r:
            break
    return best[1], best[2]


def supersample_for(n_candidates: int, area: float, size: float, n_voxels: int,
                    max_voxels: int = 32_000_000) -> int:
    """Resampling factor that gives at least twice the candidates the tiling needs."""
    need = 2.0 * area / (np.sqrt(3.0) / 2.0 * (0.99 * float(natural_spacing(size))) ** 2)
    if n_candidates >= need:
        return 1
    f = int(np.ceil(np.sqrt(need / max(n_candidates, 1))))
    while f > 1 and n_voxels * f ** 3 > max_voxels:
        f -= 1
    return max(f, 1)


# -------------------------------------------------------------------- driver
def largest_object(volume: Volume, iso: float | None = None, inside: str = "auto",
                   close: bool = True) -> Volume:
    """The volume with only its largest object, cavities filled (a cleaned threshold).

    A thresholded scan has specks (small objects apart from the main one) and inner bubbles
    (background pockets inside it), each an extra closed surface. This keeps the largest
    6-connected component of the inside voxels, fills the background pockets that do not
    reach the volume's border (6-connected), and gives every other voxel a value on the
    far side of the iso level (the data's minimum or maximum). The kept object's voxels
    keep their values, so its iso-surface is the same as before except where a removed
    piece touched it along a voxel edge or corner (those cubes lose the piece's corner).

    Args:
        volume: the Volume.
        iso: iso level; None picks Otsu's threshold.
        inside: ``"high"``, ``"low"`` or ``"auto"``, as :func:`surface_polygons`.
        close: where the object meets a face of the volume, pad the volume by one voxel
            of the outside value on every side (the affine moved one voxel out), so the
            cut gets a cap and the surface is closed.

    Returns:
        Volume in the same world frame; ``source`` gains " (largest object)".

    Raises:
        ValidationError: constant volume, iso outside the data range, bad ``inside``.
    """
    from scipy import ndimage

    data = volume.data
    lo, hi = float(data.min()), float(data.max())
    iso, high = _level_and_side(volume, iso, inside, "object to keep")
    solid = data > iso if high else data < iso
    lab, _ = ndimage.label(solid)             # (lo < iso < hi: some voxel is inside)
    big = lab == 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
    filled = ndimage.binary_fill_holes(big)
    out = data.copy()
    out[~filled & solid] = lo if high else hi           # specks: pushed outside
    out[filled & ~solid] = hi if high else lo           # pockets: pushed inside
    affine = volume.affine
    if close and any(big[(slice(None),) * a + (e,)].any() for a in range(3) for e in (0, -1)):
        out = np.pad(out, 1, constant_values=lo if high else hi)
        affine = affine.copy()
        affine[:3, 3] -= affine[:3, :3].sum(axis=1)     # index (0, 0, 0) one voxel out
    return Volume(out, affine, f"{volume.source} (largest object)")


def as_volume(volume_or_path, spacing=None, fill_nan: float | None = None, **read_kw) -> Volume:
    """A Volume from a Volume, a 3-D array (with ``spacing``) or a path (``read_volume``)."""
    if isinstance(volume_or_path, Volume):
        return volume_or_path
    if isinstance(volume_or_path, np.ndarray) or (
            isinstance(volume_or_path, (list, tuple)) and len(volume_or_path)
            and not isinstance(volume_or_path[0], str)):
        return Volume(check_volume_array(volume_or_path, "<array>", fill_nan),
                      spacing_affine(spacing))
    return read_volume(volume_or_path, spacing=spacing, fill_nan=fill_nan, **read_kw)


MIN_PARTICLES = 4
"""Fewest particles a sampled surface may have (a tetrahedron's corners: fewer span no
surface); below it sampling raises instead of returning a degenerate system."""


MAX_SAMPLED_PARTICLES = 5_000_000
"""Most particles one sampling may make (``Session.max_particles``' default): a size so
small that the surface needs more is refused before anything is allocated for them."""


def check_count(area: float, size: float, what: str, size_text: str,
                params: Params | None = None) -> float:
    """The particles a surface of ``area`` needs at ``size``, refused above the limit.

    The estimate is area / (sqrt(3)/2 a^2), a triangular sheet at the rest spacing a of
    ``size`` (what ``tiling_filter`` aims at and ``mesh_particles`` samples).

    Args:
        area: the surface's area (length units squared).
        size: particle size (the same length units).
        what: the surface, for the message (e.g. "ball.npy: the surface at iso 0.5").
        size_text: the size as the user gave it (e.g. "0.001 voxels").

    Returns:
        The estimated count.

    Raises:
        ValidationError: the estimate exceeds ``MAX_SAMPLED_PARTICLES``; it names both.
    """
    from .shapes import rest_spacing

    a = rest_spacing(size, params)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        n = float(area) / (np.sqrt(3.0) / 2.0 * a * a) if a * a > 0 else float("inf")
    if not n <= MAX_SAMPLED_PARTICLES:
        about = f"about {n:.3g}" if np.isfinite(n) else "more than 1e308"
        raise ValidationError(f"{what}: size {size_text} needs {about} particles (area / particle "
                              f"area), more than the limit of {MAX_SAMPLED_PARTICLES:,}; use a "
                              f"larger size")
    return n


def check_enough(system: ParticleSystem, what: str, size: str) -> ParticleSystem:
    """Raise a ValidationError naming ``what`` when ``system`` has under MIN_PARTICLES."""
    if system.n < MIN_PARTICLES:
        raise ValidationError(f"{what} holds only {system.n} particle(s) of size {size} "
                              f"(at least {MIN_PARTICLES} needed): use a smaller size or a "
                              f"larger input")
    return system


class SurfaceConstraint:
    """Base of the Simulation hooks that hold active particles on a surface while they
    settle: subclasses define ``project(world (N,3)) -> (N,3)`` in world units."""

    def project(self, world: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, sim) -> None:
        s = sim.system
        if s.n == 0:
            return
        moved = self.project(s.positions * s.scale) / s.scale
        s.positions[s.active] = moved[s.active]


class IsoSurfaceConstraint(SurfaceConstraint):
    """A Simulation hook that keeps particles on a volume's iso-surface while they settle.

    Each step, before the forces, every particle takes one Newton step towards the iso
    level of the trilinearly interpolated volume, p <- p - (f(p) - iso) grad f / |grad f|^2,
    at most ``max_step`` voxels long. The physics spaces the particles along the surface;
    the constraint stops the co-circularity and Lennard-Jones pressure from pushing the
    whole surface off the data (beyond the thesis, whose 5-10 smoothing steps drift too
    little to matter; settled longer, a sphere drifts by most of a voxel).

    With ``outward`` (+1: the object is where values are low, -1: where they are high)
    each active particle's normal is also set to the surface's, outward: the unit
    gradient there. Left to the physics, particles on the two banks of a narrow fold (a
    brain's sulcus, a few voxels wide) see each other as neighbours and the co-planarity
    term turns their normals towards the gap (on MNI's brain at 2 mm: 13 degrees median,
    60 at the 99th percentile, in 20 steps; flipped after 100).

    Args:
        volume: the Volume the particles came from.
        iso: the iso level.
        max_step: longest move per step, in voxels.
        outward: None (normals left to the physics), +1 or -1 (see above).
    """

    def __init__(self, volume: Volume, iso: float, max_step: float = 0.5,
                 outward: float | None = None):
        self.volume = volume
        self.iso = float(iso)
        self.max_step = float(max_step)
        self.outward = None if outward is None else float(np.sign(outward))
        self._grad = np.stack(np.gradient(volume.data), axis=0)
        self._inv = np.linalg.inv(volume.affine)

    def _sample(self, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (N,), grad f (N, 3) in voxel coordinates) at world points."""
        from scipy.ndimage import map_coordinates

        coords = (world @ self._inv[:3, :3].T + self._inv[:3, 3]).T
        f = map_coordinates(self.volume.data, coords, order=1, mode="nearest")
        g = np.stack([map_coordinates(self._grad[a], coords, order=1, mode="nearest")
                      for a in range(3)], axis=1)
        return f, g

    def _step(self, f: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The capped Newton step (N, 3) in world units for samples f, grad f."""
        g2 = np.maximum(np.sum(g * g, axis=1), 1e-12)
        step = -((f - self.iso) / g2)[:, None] * g              # voxel coordinates
        norm = np.linalg.norm(step, axis=1)
        over = norm > self.max_step
        step[over] *= (self.max_step / norm[over])[:, None]
        return step @ self.volume.affine[:3, :3].T

    def _normals(self, g: np.ndarray) -> np.ndarray:
        """Unit outward normals for gradients g (rows of zeros where g = 0)."""
        n = self.volume.normals_to_world(g) * (self.outward or 1.0)
        n[np.sum(g * g, axis=1) < 1e-24] = 0.0
        return n

    def project(self, world: np.ndarray) -> np.ndarray:
        """(N, 3) world points moved one Newton step towards the iso-surface."""
        return world + self._step(*self._sample(world))

    def surface_normals(self, world: np.ndarray) -> np.ndarray:
        """(N, 3) unit outward surface normals at world points (rows of zeros where the
        gradient vanishes)."""
        return self._normals(self._sample(world)[1])

    def __call__(self, sim) -> None:
        s = sim.system
        on = s.active
        if s.n == 0 or not on.any():
            return
        world = s.positions[on] * s.scale
        f, g = self._sample(world)                 # one sample serves both
        s.positions[on] = (world + self._step(f, g)) / s.scale
        if self.outward is None:
            return
        turn = s.oriented[on]
        n = self._normals(g[turn])
        ok = np.any(n != 0.0, axis=1)
        s.normals[np.flatnonzero(on)[turn][ok]] = n[ok]


def sample_volume(volume_or_path, size: float = 1.0, hetero: float | None = None,
                  iterations: int = 10, iso: float | None = None, *, inside: str = "auto",
                  spacing=None, fill_nan: float | None = None, params: Params | None = None,
                  cube: float | None = None, supersample: int | None = None,
                  attach: bool = True, orient: bool = True, keep_coverage: bool = True,
                  rules: dict | None = None, largest: bool = False,
                  progress: Progress | None = None, **read_kw) -> ParticleSystem:
    """Sample a volume into oriented particles (thesis §7.0, §7.1).

    Args:
        volume_or_path: a :class:`surfels.io.volumes.Volume`, a 3-D array, or a path for
            :func:`surfels.read_volume` (extra keywords such as ``shape``/``dtype`` for raw
            files go there).
        size: particle size in voxels (of the smallest voxel edge): neighbours are
            r(size, size) = 1.732 size voxels apart.
        hetero: None for a homogeneous system, else the normal standard-deviation
            threshold of the heterogeneous pass (§7.1; the thesis used 0.1-0.25).
        iterations: settling steps K, after sampling and again after the heterogeneous pass.
        iso: iso level; None picks it by Otsu's method.
        inside: ``"auto"``, ``"high"`` or ``"low"``: which values are the object (normals
            point out of it). For a signed distance volume (negative inside) "auto" works.
        spacing: voxel spacing for arrays and formats without one.
        fill_nan: replace NaN voxels by this value instead of raising.
        params: physics constants for settling.
        cube: half-edge of the spacing filter's cube as a multiple of r(size, size); None
            sizes it so the particles tile the surface (``tiling_filter``); 1.0 is the
            thesis' literal cube.
        supersample: marching-cubes resampling factor; None picks one when particles are
            smaller than the voxels (``supersample_for``); 1 is the thesis' behaviour.
        attach: keep particles on the iso-surface while settling
            (``IsoSurfaceConstraint``); False lets the physics alone smooth them (thesis).
        orient: with ``attach``, also hold each normal to the iso-surface's (outward
            unit gradient); False leaves the normals to the physics.
        keep_coverage: settle the heterogeneous system under the coverage constraint
            (``surfels.coverage.CoverageConstraint``); False: free, as the thesis.
        rules: the heterogeneous merge rules (``surfels.hetero.Rules`` fields), e.g.
            ``{"flatness": 0.5}``.
        largest: sample only the largest object, its inner pockets filled and its surface
            closed where it meets the volume's border (:func:`largest_object`): one closed
            surface instead of the specks, bubbles and open cut of a thresholded scan.
        progress: progress(stage, done, total) callback.

    Returns:
        ParticleSystem in model units (smallest size 1); world = positions x ``scale``.

    Raises:
        ValidationError, FileFormatError: bad volume, file or arguments.
    """
    size = particle_size(size)
    iterations = _check_iterations(iterations)
    if hetero is not None:
        hetero = hetero_threshold(hetero)
    vol = as_volume(volume_or_path, spacing=spacing, fill_nan=fill_nan, **read_kw)
    if largest:
        iso = auto_iso(vol.data) if iso is None else iso
        vol = largest_object(vol, iso, inside)
    if progress:
        progress("marching cubes", 0, 1)
    surf = surface_polygons(vol, iso, inside)
    unit = float(vol.spacing.min())                       # world length of one voxel
    s_world = size * unit
    check_count(surf["area"], s_world, f"{vol.source}: the surface at iso {surf['iso']:g} (area "
                f"{surf['area'] / unit ** 2:.3g} voxels^2)", f"{size:g} voxels", params)
    if supersample is None:
        supersample = supersample_for(len(surf["centroids"]), surf["area"], s_world,
                                      int(np.prod(vol.shape)))
    if supersample != 1:
        surf = surface_polygons(vol, surf["iso"], inside, supersample)
    if progress:
        progress("marching cubes", 1, 1)
    cen, nrm = surf["centroids"], surf["normals"]
    if cube is None:
        keep, _ = tiling_filter(cen, surf["area"], s_world, params)
    else:
        if not (np.isfinite(cube) and cube > 0):
            raise ValidationError(f"cube must be > 0 (a multiple of r(s, s)), got {cube!r}")
        keep = spacing_filter(cen, float(cube) * float(natural_spacing(s_world)))
    system = ParticleSystem(cen[keep], nrm[keep], np.full(int(keep.sum()), s_world))
    check_enough(system, f"{vol.source}: the surface at iso {surf['iso']:g} "
                         f"(area {surf['area'] / unit ** 2:.3g} voxels^2)", f"{size:g} voxels")
    if progress:
        progress("filter", 1, 1)
    normalize_scale(system)
    hook = None
    if attach:
        hook = IsoSurfaceConstraint(vol, surf["iso"],
                                    outward=(-1.0 if surf["high"] else 1.0) if orient else None)
    return settle_and_merge(system, iterations, hetero, params, progress, hook, keep_coverage,
                            rules)


def settle_and_merge(system: ParticleSystem, iterations: int, hetero: float | None,
                     params: Params | None = None, progress: Progress | None = None,
                     hook=None, keep_coverage: bool = True,
                     rules: dict | None = None) -> ParticleSystem:
    """The end of every sampling: K settling steps, then the heterogeneous pass (§7.1).

    Args:
        system: the sampled system (model units), settled in place.
        iterations: settling steps K, before and again after the heterogeneous pass.
        hetero: the normal standard-deviation threshold, or None (homogeneous).
        params, progress, keep_coverage, rules: as :func:`sample_volume`.
        hook: the constraint that holds particles on the sampled surface, or None.

    Returns:
        The settled system, or the heterogeneous one.

    Raises:
        ValidationError: a threshold that is not a finite number > 0.
    """
    if hetero is not None:
        hetero = hetero_threshold(hetero)
    settle(system, iterations, params, progress, constraint=hook)
    if hetero is not None:
        system = heterogeneous_stage(system, hetero, iterations, params=params,
                                     progress=progress, constraint=hook,
                                     keep_coverage=keep_coverage, **(rules or {}))
    return system
