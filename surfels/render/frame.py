"""Render one frame: particle systems as oriented octagonal discs, meshes as triangles.

Particles are drawn in world units, their positions and radii multiplied by the
system's ``scale`` (the units meshes are saved in, so a particle file and its mesh line
up). Shading is ambient + Lambert under one directional light fixed to the camera (up, left
and behind the eye), two-sided: a surface seen from behind is lit through its flipped
normal and tinted towards ``back_color`` so that back faces read as back faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..system import ParticleSystem, radius as particle_radius
from . import raster
from .camera import Camera
from .colors import check_rgb, is_rgb, particle_colors

OCTAGON_APOTHEM = float(np.cos(np.pi / 8))
"""Center-to-side distance of a regular octagon of circumradius 1."""
OCTAGON_AREA = float(2.0 * np.sqrt(2.0))
"""Area of a regular octagon of circumradius 1 (0.9003 of the circle's pi)."""

DEFAULT_LIGHT = (-0.35, 0.45, -1.0)
"""Direction towards the light in camera space (x right, y up, z forward)."""
DEFAULT_BACK_COLOR = (0.62, 0.16, 0.2)
"""Tint of back faces."""
DEFAULT_MESH_COLOR = (0.78, 0.8, 0.86)
"""Albedo of meshes."""


@dataclass
class MeshArrays:
    """A triangle mesh as plain arrays.

    Attributes:
        vertices: (V, 3) float64 positions.
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from the front.
        normals: (V, 3) float64 unit vertex normals, or None (flat shading).
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None


def as_mesh(mesh, smooth: bool = True) -> MeshArrays:
    """Read a mesh from a trimesh.Trimesh, a surfels.mesh.Mesh (its vertices x its
    ``scale``: world units, like the particles), anything with ``vertices`` and
    ``faces``, or a tuple (vertices, faces[, vertex_normals]).

    Args:
        mesh: the mesh.
        smooth: take vertex normals (given, or trimesh's) for smooth shading; else flat.
    """
    normals = None
    if isinstance(mesh, MeshArrays):
        v, f, normals = mesh.vertices, mesh.faces, mesh.normals
    elif isinstance(mesh, (tuple, list)):
        if len(mesh) not in (2, 3):
            raise ValidationError("a mesh tuple is (vertices, faces) or (vertices, faces, "
                                  f"normals), got {len(mesh)} items")
        v, f = mesh[0], mesh[1]
        normals = mesh[2] if len(mesh) == 3 else None
    elif hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        v, f = _world_vertices(mesh), mesh.faces   # (a surfels Mesh: model units x scale)
        if smooth:
            normals = getattr(mesh, "vertex_normals", None)
            if normals is None:
                normals = getattr(mesh, "normals", None)
    else:
        raise ValidationError(f"cannot draw a {type(mesh).__name__} as a mesh: give a "
                              "trimesh.Trimesh, (vertices, faces) or (vertices, faces, normals)")
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValidationError(f"mesh vertices must be (V, 3), got {v.shape}")
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValidationError(f"mesh faces must be (F, 3) integers, got {f.dtype} {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise ValidationError(f"mesh faces index vertices out of range 0..{v.shape[0] - 1}")
    if not np.all(np.isfinite(v)):
        raise ValidationError("mesh vertices hold a non-finite value")
    if normals is not None and smooth:
        normals = np.asarray(normals, dtype=np.float64)
        if normals.shape != v.shape or not np.all(np.isfinite(normals)):
            raise ValidationError(f"mesh normals must be finite (V, 3) = {v.shape}, "
                                  f"got {normals.shape}")
    else:
        normals = None
    return MeshArrays(v, f.astype(np.int64), normals)


def as_systems(scene) -> list[ParticleSystem]:
    """None, one ParticleSystem or a sequence of them -> list of ParticleSystem."""
    if scene is None:
        return []
    if isinstance(scene, ParticleSystem):
        return [scene]
    try:
        systems = list(scene)
    except TypeError:
        raise ValidationError(f"expected a ParticleSystem or a list of them, got "
                              f"{type(scene).__name__}") from None
    for s in systems:
        if not isinstance(s, ParticleSystem):
            raise ValidationError(f"expected ParticleSystem items, got {type(s).__name__}")
    return systems


def as_meshes(mesh, smooth: bool = True) -> list[MeshArrays]:
    """None, one mesh or a list of meshes -> list of MeshArrays."""
    if mesh is None:
        return []
    if isinstance(mesh, list):
        return [as_mesh(m, smooth) for m in mesh]
    return [as_mesh(mesh, smooth)]


def _world_vertices(mesh) -> np.ndarray:
    """A mesh's vertices in world units: a surfels Mesh's model units x its scale."""
    from ..mesh.types import Mesh as ParticleMesh

    v = np.asarray(mesh.vertices, dtype=np.float64)
    return v * float(mesh.scale) if isinstance(mesh, ParticleMesh) else v


def scene_points(systems, meshes, disc_scale: float = 1.0):
    """Every point that must stay in view (N, 3) and its radius (N,): particle centers
    with their disc radii (world units: x each system's scale), mesh vertices with none."""
    pts = [s.positions * s.scale for s in systems] + [_world_vertices(m) for m in meshes]
    rad = [particle_radius(s.sizes) * (s.scale * disc_scale) for s in systems]
    rad += [np.zeros(m.vertices.shape[0]) for m in meshes]
    if not pts:
        return np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(pts), np.concatenate(rad)


def parse_size(size) -> tuple[int, int]:
    """(width, height) from a pair or a 'WxH' string, validated (1..16384 pixels)."""
    if isinstance(size, str):
        parts = size.lower().split("x")
        if len(parts) != 2:
            raise ValidationError(f"size must read WxH (e.g. 800x600), got {size!r}")
        try:
            size = (int(parts[0]), int(parts[1]))
        except ValueError:
            raise ValidationError(f"size must read WxH (e.g. 800x600), got {size!r}") from None
    try:
        w, h = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError):
        raise ValidationError(f"size must be (width, height), got {size!r}") from None
    if len(size) != 2 or w != size[0] or h != size[1] or not (1 <= w <= 16384 and
                                                             1 <= h <= 16384):
        raise ValidationError(f"size must be two whole numbers of pixels in 1..16384, "
                              f"got {size!r}")
    return w, h


@dataclass
class RenderResult:
    """One rendered frame and the buffers behind it.

    Attributes:
        image: (H, W, 3) uint8 final image (after supersampling).
        depth: (H*ss, W*ss) float64 camera-space depth, +inf where empty.
        kind: (H*ss, W*ss) int8: 0 empty, 1 particle disc, 2 mesh triangle.
        index: (H*ss, W*ss) int32: index of the disc (particles of all systems in
            order) or triangle (faces of all meshes in order) seen at each pixel.
        camera: the camera used (fitted when none was given).
        supersample: the supersampling factor ss.
    """

    image: np.ndarray
    depth: np.ndarray
    kind: np.ndarray
    index: np.ndarray
    camera: Camera
    supersample: int


def _unit(v, name) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-12:
        raise ValidationError(f"{name} must be a nonzero 3-vector, got {v!r}")
    return v / np.linalg.norm(v)


def _bin(y0, y1, h):
    n_strips = max(1, -(-h // raster.STRIP_ROWS))
    return raster.bin_rows(y0, y1, raster.STRIP_ROWS, n_strips)


def _draw_discs(buf, cam, systems, colors, W, H, light, ambient, diffuse, back_color,
                back_mix, disc_scale):
    color, depth, kind, index = buf
    # world units: model positions and radii x the system's scale (as meshes are saved)
    pos = np.concatenate([s.positions * s.scale for s in systems])
    nrm = np.concatenate([s.normals for s in systems])
    circ = np.concatenate([particle_radius(s.sizes) * s.scale for s in systems]) * disc_scale
    albedo = np.concatenate(colors).astype(np.float64)
    persp = cam.projection == "perspective"
    f = cam.focal(H) if persp else cam.scale(H)
    c, n, t1, t2, apothem, rgb, box = raster.disc_setup(
        np.ascontiguousarray(pos, np.float64), np.ascontiguousarray(nrm, np.float64), circ,
        albedo, cam.basis(), cam.eye, persp, W, H, f, cam.near, light, float(ambient),
        float(diffuse), back_color, float(back_mix))
    offsets, ids = _bin(box[:, 2], box[:, 3], H)
    raster.raster_discs(color, depth, kind, index, offsets, ids, raster.STRIP_ROWS, box,
                        c, n, t1, t2, apothem, rgb, persp, W / 2.0, H / 2.0, f, cam.near)


def _draw_meshes(buf, cam, meshes, W, H, light, ambient, diffuse, back_color, back_mix,
                 mesh_color, mode, wire_color, wire_width, background):
    color, depth, kind, index = buf
    colors = [mesh_color] * len(meshes) if is_rgb(mesh_color) else list(mesh_color)
    if len(colors) != len(meshes):
        raise ValidationError(f"mesh_color holds {len(colors)} colors for {len(meshes)} meshes")
    keep = [(m, c) for m, c in zip(meshes, colors) if m.faces.shape[0] > 0]
    if not keep:
        return
    # one vertex array for all meshes; faces offset into it
    offsets = np.cumsum([0] + [m.vertices.shape[0] for m, _ in keep])
    verts = np.concatenate([m.vertices for m, _ in keep])
    faces = np.concatenate([m.faces + o for (m, _), o in zip(keep, offsets)])
    # per face: interpolate vertex normals where the mesh has them, else flat
    smooth = np.concatenate([np.full(m.faces.shape[0], m.normals is not None) for m, _ in keep])
    vnorm = np.concatenate([np.zeros_like(m.vertices) if m.normals is None else m.normals
                            for m, _ in keep])
    alb = np.concatenate([np.tile(np.asarray(c, np.float64).reshape(3), (m.faces.shape[0], 1))
                          for m, c in keep])
    alb_b = (1 - back_mix) * alb + back_mix * back_color
    persp = cam.projection == "perspective"
    f = cam.focal(H) if persp else cam.scale(H)
    sx, sy, sz, vn, front, box = raster.triangle_setup(
        np.ascontiguousarray(verts, np.float64), np.ascontiguousarray(faces, np.int64),
        np.ascontiguousarray(vnorm, np.float64), smooth, cam.basis(), cam.eye, persp, W, H, f,
        cam.near)
    offsets_s, ids = _bin(box[:, 2], box[:, 3], H)
    raster.raster_triangles(
        color, depth, kind, index, offsets_s, ids, raster.STRIP_ROWS, box, sx, sy, sz, vn,
        front, alb.astype(np.float32), alb_b.astype(np.float32), light, float(ambient),
        float(diffuse), mode in ("shaded", "both"), mode in ("wireframe", "both"),
        np.asarray(wire_color, np.float32), 0.5 * float(wire_width),
        np.asarray(background, np.float32), persp, cam.near)


def default_camera(systems, meshes, size, view=None, projection="perspective",
                   disc_scale: float = 1.0) -> Camera:
    """A camera at ``view`` = (azimuth, elevation) degrees fitted to the scene."""
    kw = {} if view is None else {"azimuth": float(view[0]), "elevation": float(view[1])}
    cam = Camera.from_view(projection=projection, **kw)
    pts, rad = scene_points(systems, meshes, disc_scale)
    return cam.fit(pts, rad, aspect=size[0] / size[1])


def render_buffers(scene=None, camera: Camera | None = None, size=(800, 600),
                   color=None, mesh=None, *, particles: bool = True,
                   mesh_mode: str = "shaded", mesh_color=DEFAULT_MESH_COLOR,
                   smooth: bool = True, wire_color=(0.08, 0.08, 0.1), wire_width: float = 1.0,
                   supersample: int = 1, background=(1.0, 1.0, 1.0), light=DEFAULT_LIGHT,
                   ambient: float = 0.3, diffuse: float = 0.7,
                   back_color=DEFAULT_BACK_COLOR, back_mix: float = 0.65,
                   pairs=None, vrange=None, disc_scale: float = 1.0, view=None,
                   projection: str = "perspective", colors=None) -> RenderResult:
    """Render a frame and keep its depth and index buffers.

    Takes the arguments of ``render_frame`` (documented there), and ``colors``: one
    precomputed (N, 3) RGB array per system, overriding ``color`` (animations use it to
    keep one colormap range over all frames).

    Returns:
        RenderResult: the image and the depth / kind / index buffers (at the
        supersampled resolution), and the camera used.
    """
    W, H = parse_size(size)
    ss = int(supersample)
    if ss != supersample or not 1 <= ss <= 8:
        raise ValidationError(f"supersample must be a whole number in 1..8, got {supersample}")
    if mesh_mode not in ("shaded", "wireframe", "both"):
        raise ValidationError(f"mesh_mode must be 'shaded', 'wireframe' or 'both', "
                              f"got {mesh_mode!r}")
    for name, val in (("ambient", ambient), ("diffuse", diffuse), ("back_mix", back_mix)):
        if not (np.isfinite(val) and 0 <= val <= 1):
            raise ValidationError(f"{name} must be in [0, 1], got {val}")
    if not (np.isfinite(disc_scale) and disc_scale > 0):
        raise ValidationError(f"disc_scale must be > 0, got {disc_scale}")
    if not (np.isfinite(wire_width) and wire_width > 0):
        raise ValidationError(f"wire_width must be > 0 pixels, got {wire_width}")
    bg = check_rgb(background, "background")
    back = check_rgb(back_color, "back_color").astype(np.float64)
    wire_rgb = check_rgb(wire_color, "wire_color")
    mcols = [mesh_color] if is_rgb(mesh_color) else list(mesh_color)
    for mc in mcols:
        check_rgb(mc, "mesh_color")
    lvec = _unit(light, "light")

    systems = [s for s in as_systems(scene) if s.n > 0] if particles else []
    meshes = as_meshes(mesh, smooth)
    if camera is None:
        camera = default_camera(as_systems(scene), meshes, (W, H), view, projection,
                                disc_scale)
    elif not isinstance(camera, Camera):
        raise ValidationError(f"camera must be a surfels.Camera, got {type(camera).__name__}")

    w, h = W * ss, H * ss
    color_buf = np.empty((h, w, 3), np.float32)
    color_buf[:] = bg
    depth = np.full((h, w), np.inf)
    kind = np.zeros((h, w), np.int8)
    index = np.full((h, w), -1, np.int32)
    buf = (color_buf, depth, kind, index)
    if systems:
        all_systems = as_systems(scene)
        if colors is None:
            colors = particle_colors(all_systems, color, pairs, vrange)
        elif len(colors) != len(all_systems):
            raise ValidationError(f"colors holds {len(colors)} arrays for "
                                  f"{len(all_systems)} systems")
        colors = [c for s, c in zip(all_systems, colors) if s.n > 0]
        _draw_discs(buf, camera, systems, colors, w, h, lvec, ambient, diffuse, back,
                    back_mix, disc_scale)
    if meshes:
        _draw_meshes(buf, camera, meshes, w, h, lvec, ambient, diffuse, back, back_mix,
                     mesh_color, mesh_mode, wire_rgb, wire_width * ss, bg)
    image = raster.resolve(color_buf, ss)
    return RenderResult(image, depth, kind, index, camera, ss)


def render_frame(scene=None, camera: Camera | None = None, size=(800, 600), color=None,
                 mesh=None, **kw) -> np.ndarray:
    """Render particle systems and/or meshes offscreen to an RGB image.

    Particles are oriented octagonal discs of their radius (thesis §8.0), hidden
    surfaces removed with a z-buffer (§10), colored by an attribute (§10).

    Args:
        scene: a ParticleSystem, a list of them, or None (meshes only).
        camera: a ``Camera``; None fits a new one (azimuth/elevation ``view``) to the scene.
        size: (width, height) pixels, or 'WxH'.
        color: attribute name (system, size, selection, active, pair, curvature, normal,
            rgb: the particles' own colors), a named attribute of the particles, an RGB
            triple, or per-system arrays; see ``surfels.render.colors``. None (default):
            ``"rgb"`` when some system has colors, else ``"system"``.
        mesh: a mesh (trimesh.Trimesh, (V, F) or (V, F, N)) or a list of them.
        **kw: particles (draw the discs, default True), mesh_mode ('shaded',
            'wireframe', 'both'), mesh_color, smooth (vertex normals), wire_color,
            wire_width (pixels), supersample (1..8, box-filtered), background,
            light (camera-space direction to the light), ambient, diffuse, back_color,
            back_mix (how far back faces lean to back_color), pairs (pair ids per
            system for color='pair'), vrange (colormap range), disc_scale (octagon
            circumradius / particle radius), view ((az, el) for the fitted camera),
            projection ('perspective' or 'orthographic', for the fitted camera).

    Returns:
        (H, W, 3) uint8 image.
    """
    return render_buffers(scene, camera, size, color, mesh, **kw).image
