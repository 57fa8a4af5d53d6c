"""Measures of a morph against its destination (acceptance figures of issue 6).

Analytic surfaces are callables mapping (N, 3) points to (N,) unsigned distances;
``sample`` gives evenly spread points of the surface for the hole test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.neighbors import neighbor_pairs
from ..system import R11, ParticleSystem
from .correspond import components


@dataclass(frozen=True)
class SphereSurface:
    radius: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        return np.abs(np.linalg.norm(p - np.asarray(self.center), axis=1) - self.radius)

    def sample(self, spacing: float) -> np.ndarray:
        n = max(8, int(4 * np.pi * self.radius ** 2 / spacing ** 2))
        k = np.arange(n) + 0.5
        z = 1 - 2 * k / n
        phi = np.pi * (1 + np.sqrt(5)) * k
        rho = np.sqrt(1 - z * z)
        return np.asarray(self.center) + self.radius * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], 1)

    def area(self) -> float:
        return 4 * np.pi * self.radius ** 2


@dataclass(frozen=True)
class TorusSurface:
    major: float
    minor: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        q = p - np.asarray(self.center)
        ring = np.hypot(q[:, 0], q[:, 1]) - self.major
        return np.abs(np.hypot(ring, q[:, 2]) - self.minor)

    def sample(self, spacing: float) -> np.ndarray:
        nv = max(8, int(2 * np.pi * self.minor / spacing))
        nu = max(8, int(2 * np.pi * (self.major + self.minor) / spacing))
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                           np.linspace(0, 2 * np.pi, nv, endpoint=False))
        ring = self.major + self.minor * np.cos(v)
        pts = np.stack([ring * np.cos(u), ring * np.sin(u), self.minor * np.sin(v)], -1).reshape(-1, 3)
        return pts + np.asarray(self.center)

    def area(self) -> float:
        return 4 * np.pi ** 2 * self.major * self.minor


@dataclass(frozen=True)
class CylinderSurface:
    """Open cylinder about the z axis, |z - center_z| <= height / 2 (its side only)."""

    radius: float
    height: float
    center: tuple = (0.0, 0.0, 0.0)

    def distance(self, p: np.ndarray) -> np.ndarray:
        q = p - np.asarray(self.center)
        dr = np.abs(np.hypot(q[:, 0], q[:, 1]) - self.radius)
        dz = np.maximum(np.abs(q[:, 2]) - self.height / 2, 0)
        return np.hypot(dr, dz)

    def sample(self, spacing: float) -> np.ndarray:
        nu = max(8, int(2 * np.pi * self.radius / spacing))
        nz = max(2, int(self.height / spacing))
        u, z = np.meshgrid(np.linspace(0, 2 * np.pi, nu, endpoint=False),
                           np.linspace(-self.height / 2, self.height / 2, nz))
        pts = np.stack([self.radius * np.cos(u), self.radius * np.sin(u), z], -1).reshape(-1, 3)
        return pts + np.asarray(self.center)

    def area(self) -> float:
        return 2 * np.pi * self.radius * self.height


@dataclass(frozen=True)
class UnionSurface:
    parts: tuple

    def distance(self, p: np.ndarray) -> np.ndarray:
        return np.min(np.stack([s.distance(p) for s in self.parts]), axis=0)

    def sample(self, spacing: float) -> np.ndarray:
        return np.concatenate([s.sample(spacing) for s in self.parts])

    def area(self) -> float:
        return float(sum(s.area() for s in self.parts))


def component_count(system: ParticleSystem, link_r: float = 1.5) -> int:
    """Connected components of particles linked within link_r x r(s_a, s_b) (0 when empty)."""
    if system.n == 0:
        return 0
    return int(components(system.positions, system.sizes, link_r).max() + 1)


def sparse_fraction(system: ParticleSystem, link_r: float = 1.5, min_neighbors: int = 3) -> float:
    """Fraction of particles with fewer than min_neighbors neighbors within link_r x r (a cloud test)."""
    if system.n == 0:
        return 0.0
    pairs = neighbor_pairs(system.positions, system.sizes, cutoff=link_r)
    cnt = np.bincount(pairs.ravel(), minlength=system.n)
    return float(np.mean(cnt < min_neighbors))


def surface_report(system: ParticleSystem, surface, destination_count: int | None = None,
                   destination_components: int | None = None) -> dict:
    """Acceptance figures of a final frame against an analytic surface.

    Returns:
        dict with mean/max distance (r(1,1) units), hole (largest distance of a surface
        sample point to the nearest particle, r(1,1) units), count, count error (fraction),
        components, sparse fraction.
    """
    from scipy.spatial import cKDTree

    d = surface.distance(system.positions) / R11
    samples = surface.sample(0.3 * R11)
    hole = float(cKDTree(system.positions).query(samples)[0].max() / R11)
    rep = {"mean": float(d.mean()), "max": float(d.max()), "hole": hole, "count": system.n,
           "components": component_count(system), "sparse": sparse_fraction(system)}
    if destination_count:
        rep["count_error"] = abs(system.n - destination_count) / destination_count
    if destination_components is not None:
        rep["components_ok"] = rep["components"] == destination_components
    return rep


# --------------------------------------------------------------------------- real shapes
#: view directions of the back-face test: the six axis directions and the eight diagonals
_VIEWS = np.concatenate([np.vstack([np.eye(3), -np.eye(3)]),
                         np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                         / np.sqrt(3.0)])


def backface_fraction(system: ParticleSystem, size: int = 160, views=None,
                      facing: float = -0.5, disc_scale: float = 1.6) -> float:
    """Share of the visible disc pixels that show a disc from behind, over 14 views.

    Each view is an orthographic picture along one of the six axis or eight diagonal
    directions; a pixel shows its disc from behind when the disc's normal points away
    from the viewer, n . v < ``facing`` (-0.5: more than 30 degrees past edge-on). The
    threshold ignores the silhouette: discs just past the horizon of a round surface
    poke out beyond the front ones (on a sphere of radius R, those within ~2 rad / R
    radians of the horizon, 16 % of the pixels of a radius-10 sphere at n . v < 0). A
    closed sheet with outward normals scores 0; a region turned inside out shows as its
    share of the picture (the renderer tints those pixels dark red). Discs are drawn
    ``disc_scale`` times their radius so that a settled sheet hides what lies behind it
    (touching discs leave 10 % gaps, through which the far side would show).

    Args:
        system: the frame.
        size: picture edge, pixels.
        views: (V, 3) directions from the object towards the viewer (default the 14).

    Returns:
        back-facing pixels / disc pixels, summed over the views (0 for an empty system).
    """
    from ..render.camera import Camera
    from ..render.frame import render_buffers

    if system.n == 0:
        return 0.0
    views = _VIEWS if views is None else np.asarray(views, dtype=np.float64)
    back = shown = 0
    # the renderer draws world units (model x scale): the camera frames those (framed in
    # model units, a file at scale 0.009 covered 12 pixels and one at 4.4 overflowed)
    world, radii = system.positions * system.scale, system.radii * system.scale
    c = world.mean(axis=0)
    for v in views:
        up = (0.0, 0.0, 1.0) if abs(v[2]) < 0.9 else (0.0, 1.0, 0.0)
        cam = Camera(eye=c + 10.0 * np.max(radii) * v, target=c, up=up,
                     projection="orthographic")
        cam.fit(world, radii)
        res = render_buffers(system, cam, size=(size, size), disc_scale=disc_scale)
        idx = res.index[res.kind == 1]
        shown += idx.size
        back += int(np.count_nonzero(system.normals[idx] @ v < facing))
    return back / shown if shown else 0.0


def opposite_pairs(system: ParticleSystem, link_r: float = 1.5) -> float:
    """Share of neighbor pairs (within link_r x r(s_a, s_b)) whose normals point opposite ways."""
    if system.n < 2:
        return 0.0
    pairs = neighbor_pairs(system.positions, system.sizes, cutoff=link_r)
    if len(pairs) == 0:
        return 0.0
    dots = np.sum(system.normals[pairs[:, 0]] * system.normals[pairs[:, 1]], axis=1)
    return float(np.mean(dots < 0))


def flipped_fraction(system: ParticleSystem, destination: ParticleSystem) -> float:
    """Share of particles whose normal is opposite to their nearest destination particle's."""
    from scipy.spatial import cKDTree

    if system.n == 0:
        return 0.0
    _, j = cKDTree(destination.positions).query(system.positions)
    return float(np.mean(np.sum(system.normals * destination.normals[j], axis=1) < 0))


def particle_surface_report(system: ParticleSystem, destination: ParticleSystem) -> dict:
    """Acceptance figures of a final frame against a destination given only as particles.

    Distances are in r(1,1) units of the destination's smallest size: *mean* / *max* of
    each particle to the tangent plane of its nearest destination particle (the sheet
    the destination's discs make), *hole* the largest distance of a destination particle
    to the nearest particle, *count_error* the relative count difference, *flipped* the
    share of normals opposite to the nearest destination particle's, and the component
    counts (1.5 r links) of both.
    """
    from scipy.spatial import cKDTree

    unit = R11 * float(destination.sizes.min())
    d, j = cKDTree(destination.positions).query(system.positions)
    off = system.positions - destination.positions[j]
    plane = np.abs(np.sum(off * destination.normals[j], axis=1))
    lateral = np.sqrt(np.maximum(d * d - plane * plane, 0.0))
    # beyond a disc's rim the distance to the sheet is the distance to that rim
    rim = np.maximum(lateral - destination.radii[j], 0.0)
    dist = np.hypot(plane, rim) / unit
    hole = float(cKDTree(system.positions).query(destination.positions)[0].max() / unit)
    return {"mean": float(dist.mean()), "max": float(dist.max()), "hole": hole, "count": system.n,
            "count_error": abs(system.n - destination.n) / destination.n,
            "flipped": flipped_fraction(system, destination),
            "components": component_count(system), "dst_components": component_count(destination)}


def _ring_points(system: ParticleSystem, ring: float, directions: int) -> np.ndarray:
    """(N x directions, 3) points on each disc's plane at ring x its radius, evenly turned."""
    n = system.normals
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    u = np.cross(n, a)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(n, u)
    t = 2.0 * np.pi * np.arange(directions) / directions
    rr = ring * system.radii[:, None, None]
    pts = system.positions[:, None] + rr * (np.cos(t)[None, :, None] * u[:, None]
                                            + np.sin(t)[None, :, None] * v[:, None])
    return pts.reshape(-1, 3)


def sheet_closure(system: ParticleSystem, ring: float = 1.2, reach: float = 1.5,
                  directions: int = 12, off_plane: float = 0.5) -> float:
    """Share of the sheet's seams that other discs close: the coverage of a frame in between.

    A frame between source and destination has no reference surface, so it is judged
    against itself, size by size: around each disc, ``directions`` points on its plane at
    ``ring`` x its radius (just past its own reach in the coverage measure, 1.16 rad)
    must lie on another disc, within ``reach`` x that disc's radius of its centre along
    its plane and ``off_plane`` x r(1,1) (of the frame's smallest size) off it. A gap
    between a large disc and small ones, a tear or a vacancy leaves points bare; so does
    the rim of an open surface (compare a frame with its destination's own figure).
    With ``reach`` = 1.5 (the discs drawn 1.5 x: the back-face pictures draw them 1.6 x)
    a settled sphere scores 0.998, a flat hexagonal sheet 0.95 (its rim), the scanned
    bunny at 0.12 scale 0.93 homogeneous and 0.89 merged by §7.1 (it is open at the base).

    Args:
        system: the frame.
        ring: distance of the test points from their disc's centre, in its radii (> the
            coverage reach, so a disc never closes its own seam).
        reach: how far along its plane another disc closes a point, in its radii.
        directions: test points per disc.
        off_plane: how far off its plane another disc closes a point, in r(1,1).

    Returns:
        closed test points / test points, in [0, 1] (1 for fewer than two discs).
    """
    from scipy.spatial import cKDTree

    if system.n < 2:
        return 1.0
    pts = _ring_points(system, ring, int(directions))
    own = np.repeat(np.arange(system.n), int(directions))
    off = off_plane * R11 * float(system.sizes.min())
    rad = system.radii
    hits = cKDTree(pts).query_ball_point(system.positions,
                                         np.sqrt((reach * rad) ** 2 + off * off))
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    if counts.sum() == 0:
        return 0.0
    disc = np.repeat(np.arange(system.n), counts)
    pt = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits if len(h)])
    other = own[pt] != disc
    disc, pt = disc[other], pt[other]
    d = pts[pt] - system.positions[disc]
    h = np.einsum("ij,ij->i", d, system.normals[disc])
    lat2 = np.einsum("ij,ij->i", d, d) - h * h
    ok = (np.abs(h) <= off) & (lat2 <= (reach * rad[disc]) ** 2)
    closed = np.zeros(len(pts), dtype=bool)
    closed[pt[ok]] = True
    return float(closed.mean())


def frame_figures(system: ParticleSystem, backface: bool = True) -> dict:
    """Figures of one in-between frame: loose share, pieces, opposite pairs, back faces,
    sheet closure (``sheet_closure``), centroid."""
    return {"loose": sparse_fraction(system), "pieces": component_count(system),
            "opposite": opposite_pairs(system), "closure": sheet_closure(system),
            "backface": backface_fraction(system) if backface else float("nan"),
            "centroid": system.positions.mean(axis=0) if system.n else np.zeros(3)}


def path_figures(centroids: np.ndarray, start: np.ndarray, end: np.ndarray) -> dict:
    """Largest frame-to-frame centroid jump and path length, relative to the straight line.

    Args:
        centroids: (F, 3) centroid of every written frame, in order (the first the source).
        start, end: (3,) the source's and the destination's centroids.

    Returns:
        dict with *distance* (|end - start|), *jump* (largest step / distance) and *path*
        (the polyline length through start, the frames and end, / distance); both nan
        when the two centroids coincide.
    """
    pts = np.vstack([start, np.asarray(centroids).reshape(-1, 3), end])
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dist = float(np.linalg.norm(np.asarray(end) - np.asarray(start)))
    if dist < 1e-9:
        return {"distance": dist, "jump": float("nan"), "path": float("nan")}
    return {"distance": dist, "jump": float(steps.max() / dist), "path": float(steps.sum() / dist)}


def measure_morph(morph, every: int = 50, max_iterations: int = 3000, backface: bool = True,
                  callback=None) -> dict:
    """Run a Morph to convergence (or max_iterations) and measure every written frame.

    A frame is taken every ``every`` iterations, as ``surfels morph --every`` writes them,
    and the last one at the end. The figures of the real-shape morph (README):

    - final (``particle_surface_report`` against the destination): mean, max, hole,
      count error, flipped;
    - every frame: the worst *loose* share (fewer than 3 neighbors within 1.5 r), the most
      *pieces* (1.5 r links), the worst *backface* share of the picture and *opposite*
      neighbor pairs, the lowest *closure* (``sheet_closure``, as ``worst_closure``),
      each beside the destination's own and the source's (``dst_*``, ``src_*``: a frame
      is judged against both ends, since the first frame is the source itself);
    - the centroid path (``path_figures``): largest frame-to-frame *jump* and *path*
      length, relative to the source-to-destination distance.

    Args:
        morph: a fresh ``Morph``.
        every: frame spacing, iterations.
        max_iterations: hard stop.
        backface: measure back faces (14 small renders per frame).
        callback: callback(morph, figures) after each frame.

    Returns:
        dict of the figures (plus iterations, seconds (frames measured included),
        morph_seconds (the iterations alone), converged, counts).
    """
    import time

    dst = morph.destination
    src_n = morph.system.n
    own = frame_figures(dst, backface=backface)
    start = frame_figures(morph.frame(), backface=backface)
    src_centroid = start["centroid"]
    t0 = time.perf_counter()
    worst = {"loose": 0.0, "pieces": 0, "backface": 0.0, "opposite": 0.0}
    closure = 1.0
    cents = []
    stepping = 0.0
    while morph.iteration < max_iterations:
        t1 = time.perf_counter()
        morph.step(min(every, max_iterations - morph.iteration))
        stepping += time.perf_counter() - t1
        fr = morph.frame()
        fig = frame_figures(fr, backface=backface)
        cents.append(fig["centroid"])
        for k in worst:
            worst[k] = max(worst[k], fig[k])
        closure = min(closure, fig["closure"])
        if callback is not None:
            callback(morph, fig)
        if morph.converged:
            break
    seconds = time.perf_counter() - t0
    rep = particle_surface_report(morph.frame(drift=1.0), dst)
    rep.update(path_figures(np.asarray(cents), src_centroid, dst.positions.mean(axis=0)))
    rep.update({f"worst_{k}": v for k, v in worst.items()})
    rep.update({f"dst_{k}": own[k] for k in ("loose", "pieces", "backface", "opposite",
                                             "closure")})
    rep.update({f"src_{k}": start[k] for k in ("loose", "pieces", "backface", "opposite",
                                               "closure")})
    rep.update(worst_closure=closure)
    rep.update(iterations=morph.iteration, seconds=seconds, morph_seconds=stepping,
               converged=bool(morph.converged),
               src_n=src_n,
               dst_n=dst.n, frames=len(cents))
    return rep
