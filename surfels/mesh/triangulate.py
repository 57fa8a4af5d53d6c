"""Triangulation of an oriented particle system (thesis §8.1), made closed and manifold.

The thesis' algorithm (after Szeliski & Tonnesen's):

1. Candidate triangles are triples of mutual neighbors.
2. A candidate is kept when its circumscribing sphere -- the smallest sphere through
   its three corners, centred on the circumcentre in the triangle's plane -- holds no
   other neighboring particle (Delaunay in 3D).
3. The degenerate-triangle filter: no side longer than ``3.0 x rad`` and every angle
   between 25 and 130 degrees.
4. The corners are stored counter-clockwise about the particles' normals (the three
   normals lie in one half space), so every edge has a direction.
5. A second pass fills every three-edge cycle of edges that belong to one triangle each.

Beyond the thesis (its §10 asks for it) heterogeneous systems triangulate: the side
limit of an edge comes from the radii of its two end particles, ``side_factor x
(rad_a + rad_b) / 2``, and the lower angle bound of a corner is scaled by that corner's
angle in the rest triangle of the three sizes (sides r(a,b), r(b,c), r(c,a)) over 60
degrees -- a big particle between two small ones rests at a narrow angle -- so equal
sizes give the thesis' filter exactly. A candidate's normal must lie within
``max_normal_angle`` of its corners' particle normals; and :mod:`surfels.mesh.closing`
turns the candidates
into a manifold, consistently oriented mesh and closes the small holes that remain
(see there).

Everything runs through the particles' neighbor structure
(:func:`surfels.physics.neighbors.half_list`) in numba kernels, so the work is O(N).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .._jit import twin
from ..errors import SurfelsError, ValidationError
from ..physics.neighbors import half_list
from ..system import R11, ParticleSystem
from .closing import (boundary_half_edges, close_holes, dist2, drop_islands, fill_three_cycles,
                      full_adjacency, mend_fins, select_manifold)
from .holes import close_loops, mend_pinches
from .types import Mesh

#: Thesis §8.1: no side longer than 3.0 x rad.
SIDE_FACTOR = 3.0
#: Thesis §8.1: all three angles between 25 and 130 degrees.
MIN_ANGLE = 25.0
MAX_ANGLE = 130.0


@njit(cache=True)
def _spread_bits(v):
    v &= 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@njit(cache=True)
def _morton_keys(pos, h):
    n = pos.shape[0]
    lo = np.empty(3)
    for d in range(3):  # the column minima (a loop: numba's ndarray.min of a strided
        lo[d] = np.inf  # column compiles for most of a second)
        for i in range(n):
            lo[d] = min(lo[d], pos[i, d])
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = np.int64((pos[i, 0] - lo[0]) / h)
        cy = np.int64((pos[i, 1] - lo[1]) / h)
        cz = np.int64((pos[i, 2] - lo[2]) / h)
        keys[i] = _spread_bits(cx) | (_spread_bits(cy) << 1) | (_spread_bits(cz) << 2)
    return keys


def spatial_order(positions: np.ndarray, cell: float) -> np.ndarray:
    """Permutation putting particles in Morton (Z-curve) order of cells of edge ``cell``,
    so that neighbors sit close in memory."""
    return np.argsort(_morton_keys(np.ascontiguousarray(positions, dtype=np.float64),
                                   float(cell)), kind="stable")


@njit(cache=True, inline="always")
def _natural_angle(ra, rb, rc):
    """Angle at corner a of the rest triangle of radii (ra, rb, rc): sides r(a,b) etc."""
    b_ = ra + rc
    c_ = ra + rb
    a_ = rb + rc
    return math.acos(min(1.0, max(-1.0, (b_ * b_ + c_ * c_ - a_ * a_) / (2.0 * b_ * c_))))


@njit(cache=True)
def _triangle(i, j, k, pos, nrm, rad, off, adj, side_factor, min_angle, cos_max, cos_normal,
              out_tri, out_score, slot):
    """Test triple (i, j, k); on success write it at ``slot`` where out_tri has rows (the
    counting pass gives empty outputs: one compiled kernel for both passes). Returns 1/0."""
    # heterogeneous side limit: side_factor x mean radius of the end particles
    for (a, b) in ((i, j), (j, k), (k, i)):
        lim = side_factor * 0.5 * (rad[a] + rad[b])
        if dist2(pos, a, b) > lim * lim:
            return 0
    ax = pos[j, 0] - pos[i, 0]
    ay = pos[j, 1] - pos[i, 1]
    az = pos[j, 2] - pos[i, 2]
    bx = pos[k, 0] - pos[i, 0]
    by = pos[k, 1] - pos[i, 1]
    bz = pos[k, 2] - pos[i, 2]
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    c2 = cx * cx + cy * cy + cz * cz
    if c2 <= 0.0:
        return 0
    # angles from the three corner dot products; the lower bound scales with the
    # corner's angle in the rest triangle of these sizes (60 degrees when equal)
    worst = -2.0
    homogeneous = rad[i] == rad[j] and rad[j] == rad[k]
    for (p, q, r) in ((i, j, k), (j, k, i), (k, i, j)):
        ux = pos[q, 0] - pos[p, 0]
        uy = pos[q, 1] - pos[p, 1]
        uz = pos[q, 2] - pos[p, 2]
        vx = pos[r, 0] - pos[p, 0]
        vy = pos[r, 1] - pos[p, 1]
        vz = pos[r, 2] - pos[p, 2]
        cosang = (ux * vx + uy * vy + uz * vz) / math.sqrt(
            (ux * ux + uy * uy + uz * uz) * (vx * vx + vy * vy + vz * vz))
        lo = min_angle
        if not homogeneous:
            lo = min_angle * min(1.0, _natural_angle(rad[p], rad[q], rad[r]) * (3.0 / math.pi))
        if cosang > math.cos(lo) or cosang < cos_max:
            return 0
        if -cosang > worst:
            worst = -cosang
    # orientation: counter-clockwise about the corners' normals
    sx = nrm[i, 0] + nrm[j, 0] + nrm[k, 0]
    sy = nrm[i, 1] + nrm[j, 1] + nrm[k, 1]
    sz = nrm[i, 2] + nrm[j, 2] + nrm[k, 2]
    flip = cx * sx + cy * sy + cz * sz < 0.0
    inv = 1.0 / math.sqrt(c2)
    fx, fy, fz = cx * inv, cy * inv, cz * inv
    if flip:
        fx, fy, fz = -fx, -fy, -fz
    for p in (i, j, k):
        if fx * nrm[p, 0] + fy * nrm[p, 1] + fz * nrm[p, 2] < cos_normal:
            return 0
    # circumcentre: i + x, x = al a + be b in the triangle's plane, 2 a.x = |a|^2, 2 b.x = |b|^2
    a2 = ax * ax + ay * ay + az * az
    b2 = bx * bx + by * by + bz * bz
    ab = ax * bx + ay * by + az * bz
    al = (a2 * b2 - b2 * ab) / (2.0 * c2)
    be = (b2 * a2 - a2 * ab) / (2.0 * c2)
    ox = al * ax + be * bx
    oy = al * ay + be * by
    oz = al * az + be * bz
    mx, my, mz = pos[i, 0] + ox, pos[i, 1] + oy, pos[i, 2] + oz
    r2 = (ox * ox + oy * oy + oz * oz) * (1.0 - 1e-9)
    # empty circumsphere: no neighbor of a corner inside
    for t in (i, j, k):
        for s in range(off[t], off[t + 1]):
            q = adj[s]
            if q == i or q == j or q == k:
                continue
            if fx * nrm[q, 0] + fy * nrm[q, 1] + fz * nrm[q, 2] < 0.0:
                continue  # the far wall of a fold (a sulcus) is another sheet
            dx = pos[q, 0] - mx
            dy = pos[q, 1] - my
            dz = pos[q, 2] - mz
            if dx * dx + dy * dy + dz * dz < r2:
                return 0
    if out_tri.shape[0] > 0:
        out_tri[slot, 0] = i
        if flip:
            out_tri[slot, 1] = k
            out_tri[slot, 2] = j
        else:
            out_tri[slot, 1] = j
            out_tri[slot, 2] = k
        out_score[slot] = worst
    return 1


@njit(cache=True)
def _scan_i(i, pos, nrm, rad, soff, sadj, off, adj, side_factor, min_angle, cos_max, cos_normal,
            out_tri, out_score, base):
    count = 0
    for a in range(soff[i], soff[i + 1]):
        j = sadj[a]
        if j <= i:
            continue
        for b in range(a + 1, soff[i + 1]):
            k = sadj[b]
            # k must be a side-neighbor of j too (the kernel re-checks the length)
            found = False
            for c in range(soff[j], soff[j + 1]):
                if sadj[c] == k:
                    found = True
                    break
                if sadj[c] > k:
                    break
            if not found:
                continue
            count += _triangle(i, j, k, pos, nrm, rad, off, adj, side_factor, min_angle, cos_max,
                               cos_normal, out_tri, out_score, base + count)
    return count


@njit(cache=True)
def _side_graph(pos, rad, off, adj, side_factor):
    """Sub-adjacency of the pairs closer than side_factor x mean radius."""
    n = off.shape[0] - 1
    keep = np.zeros(adj.shape[0], dtype=np.bool_)
    soff = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for s in range(off[i], off[i + 1]):
            j = adj[s]
            lim = side_factor * 0.5 * (rad[i] + rad[j])
            if dist2(pos, i, j) <= lim * lim:
                keep[s] = True
                c += 1
        soff[i + 1] = soff[i] + c
    return soff, adj[keep]


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def _candidates(pos, nrm, rad, soff, sadj, off, adj, side_factor, min_angle, cos_max, cos_normal):
    n = pos.shape[0]
    none_t = np.empty((0, 3), dtype=np.int64)  # the counting pass writes nothing
    none_s = np.empty(0, dtype=np.float64)
    counts = np.zeros(n + 1, dtype=np.int64)
    for i in prange(n):
        counts[i + 1] = _scan_i(np.int64(i), pos, nrm, rad, soff, sadj, off, adj, side_factor,
                                min_angle, cos_max, cos_normal, none_t, none_s, np.int64(0))
    for i in range(n):
        counts[i + 1] += counts[i]
    m = counts[n]
    tri = np.empty((m, 3), dtype=np.int64)
    score = np.empty(m, dtype=np.float64)
    for i in prange(n):
        _scan_i(np.int64(i), pos, nrm, rad, soff, sadj, off, adj, side_factor, min_angle, cos_max,
                cos_normal, tri, score, counts[i])
    return tri, score


def candidate_triangles(positions: np.ndarray, normals: np.ndarray, sizes: np.ndarray,
                        side_factor: float = SIDE_FACTOR, min_angle: float = MIN_ANGLE,
                        max_angle: float = MAX_ANGLE, max_normal_angle: float = 60.0):
    """The thesis' first pass: every neighbor triple passing the §8.1 tests.

    Args:
        positions: (N, 3) particle centres.
        normals: (N, 3) unit particle normals.
        sizes: (N,) particle sizes (rad = r(1,1) s / 2).
        side_factor: an edge a-b may be at most side_factor x (rad_a + rad_b) / 2 long.
        min_angle, max_angle: bounds of every triangle angle, degrees.
        max_normal_angle: the triangle's normal must lie within this many degrees of
            each corner's particle normal.

    Returns:
        (triangles (T, 3) int64, counter-clockwise about the normals; score (T,) the
        cosine of the largest angle, negated -- lower is better shaped).
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    sz = np.ascontiguousarray(sizes, dtype=np.float64)
    n = pos.shape[0]
    rad = R11 * sz / 2.0
    if n < 3:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0)
    # The circumradius R is at most longest side / (2 sin A), A the largest angle (60 ..
    # max_angle), and the longest side at most side_factor x rad_t (t the largest
    # corner), so any particle inside the circumsphere is within 2R of t; half_list's
    # cutoff c reaches c (rad_t + rad_q) >= c rad_t (1 + smallest / largest size).
    ratio = float(sz.min() / sz.max())
    sin_min = min(math.sin(math.radians(60.0)), math.sin(math.radians(max_angle)))
    reach = side_factor / sin_min
    cutoff = max(side_factor / 2.0, reach / (1.0 + ratio)) * 1.02
    offsets, nbr = half_list(pos, sz, cutoff, 0.0)
    off, adj = full_adjacency(np.int64(n), offsets, nbr)
    soff, sadj = _side_graph(pos, rad, off, adj, float(side_factor))
    return _candidates(pos, nrm, rad, soff, sadj, off, adj, float(side_factor),
                       math.radians(min_angle), math.cos(math.radians(max_angle)),
                       math.cos(math.radians(max_normal_angle)))


def triangulate(system: ParticleSystem, *, side_factor: float = SIDE_FACTOR,
                min_angle: float = MIN_ANGLE, max_angle: float = MAX_ANGLE,
                max_normal_angle: float = 60.0, close: bool = True,
                max_hole_edges: int = 16, fill_side_factor: float = 4.0,
                max_loop_edges: int = 600, keep_unused: bool = False,
                apart: np.ndarray | None = None) -> Mesh:
    """Triangulate an oriented particle system into a mesh (thesis §8.1 + closing).

    The vertices are the particle centres (model units; ``mesh.scale`` is the system's
    scale, applied when the mesh is saved), the vertex normals the particle normals;
    faces are counter-clockwise about the normals. With ``close`` the result is
    manifold and consistently oriented, and every hole of up to ``max_hole_edges``
    boundary edges is filled, so a closed particle surface gives a closed mesh.

    Args:
        system: the particle system (normals must be oriented consistently; every
            particle takes part).
        side_factor: longest allowed edge a-b, as a multiple of (rad_a + rad_b) / 2
            (thesis: 3.0 x rad).
        min_angle, max_angle: the degenerate-triangle filter, degrees (25, 130).
        max_normal_angle: a face's normal lies within this of its corners' normals.
        close: run the closing passes (manifold selection, hole filling); False gives
            the thesis' two passes alone (which may leave overlaps and holes).
        max_hole_edges: the largest boundary loop (in edges) the closing pass fills.
        fill_side_factor: when boundary edges remain, candidates with sides up to this
            multiple of the mean radius (under-filled patches) are added where they fit
            around the faces so far, then the holes are closed again; <= side_factor
            turns this off. (On an open sheet this fills the notches of its rim.)
        max_loop_edges: boundary loops still open after that, up to this many edges,
            are closed where the particle sheet goes on (not at its rim) by
            :func:`surfels.mesh.holes.close_loops` (minimum-weight patches across
            creases and folds); 0 turns this off.
        keep_unused: keep particles no face uses as (isolated) vertices.
        apart: (N, K) side labels, +1 / -1 on the two sides of K cuts (0 away from them):
            no face joins two particles on opposite sides of a cut, so a knife's rip
            stays open in the mesh (``surfels.tools.knife.cut_sides``; a session's
            TRIANGULATE, SAVE and RENDER pass their knife's). None: no cuts.

    Returns:
        A :class:`Mesh`; ``mesh.particle_index`` maps its vertices to the particles.
    """
    if not isinstance(system, ParticleSystem):
        raise ValidationError(f"triangulate needs a ParticleSystem, got {type(system).__name__}")
    for name, v, lo, hi in (("side_factor", side_factor, 0.5, 20.0),
                            ("min_angle", min_angle, 0.0, 60.0),
                            ("max_angle", max_angle, 60.0, 170.0),
                            ("max_normal_angle", max_normal_angle, 0.0, 180.0),
                            ("fill_side_factor", fill_side_factor, 0.0, 20.0)):
        if not (np.isfinite(v) and lo <= v <= hi):
            raise ValidationError(f"triangulate: {name} = {v} must lie in [{lo}, {hi}]")
    if int(max_loop_edges) != max_loop_edges or max_loop_edges < 0:
        raise ValidationError(f"triangulate: max_loop_edges must be an integer >= 0, "
                              f"got {max_loop_edges}")
    if int(max_hole_edges) != max_hole_edges or max_hole_edges < 3:
        raise ValidationError(f"triangulate: max_hole_edges must be an integer >= 3, "
                              f"got {max_hole_edges}")
    if apart is not None:
        apart = np.asarray(apart)
        if (apart.ndim != 2 or apart.shape[0] != system.n
                or not np.issubdtype(apart.dtype, np.number)):
            raise ValidationError(f"triangulate: apart must be ({system.n}, K) side labels, "
                                  f"got shape {apart.shape}")
        if apart.shape[1] == 0:
            apart = None
    if system.n < 3:
        return Mesh.from_particles(system.positions, np.zeros((0, 3), dtype=np.int64),
                                   system.normals, keep_unused=keep_unused,
                                   info={"candidates": 0}, scale=system.scale,
                                   colors=system.colors)
    # work in Z-curve order (cache-friendly for any input order), map back at the end
    perm = spatial_order(system.positions, 2.0 * R11 * float(system.sizes.min()))
    pos = np.ascontiguousarray(system.positions[perm])
    nrm = np.ascontiguousarray(system.normals[perm])
    side = None if apart is None else np.sign(apart[perm]).astype(np.int8)
    tri, score = _not_across(side, *candidate_triangles(pos, nrm, system.sizes[perm], side_factor,
                                                        min_angle, max_angle, max_normal_angle))
    info = {"candidates": int(tri.shape[0])}
    if close:
        faces = select_manifold(tri, score, pos, nrm)
        info["selected"] = int(faces.shape[0])
        n1 = faces.shape[0]
        faces = fill_three_cycles(faces, pos, nrm)
        info["three_cycle_fills"] = int(faces.shape[0] - n1)
        faces = drop_islands(faces, pos.shape[0])
        n2 = faces.shape[0]
        faces = close_holes(faces, pos, nrm, int(max_hole_edges))
        info["hole_fills"] = int(faces.shape[0] - n2)
        if fill_side_factor > side_factor and boundary_half_edges(faces, pos.shape[0]).size:
            # under-filled patches: sides up to fill_side_factor, around the faces so far
            tri2, score2 = _not_across(side, *candidate_triangles(
                pos, nrm, system.sizes[perm], fill_side_factor, min_angle, max_angle,
                max_normal_angle))
            n3 = faces.shape[0]
            faces = select_manifold(tri2, score2, pos, nrm, keep=faces)
            faces = drop_islands(fill_three_cycles(faces, pos, nrm), pos.shape[0])
            faces = close_holes(faces, pos, nrm, int(max_hole_edges))
            info["loose_fills"] = int(faces.shape[0] - n3)
        if max_loop_edges and boundary_half_edges(faces, pos.shape[0]).size:
            n4 = faces.shape[0]
            faces = close_loops(faces, pos, nrm, system.sizes[perm], max_edges=int(max_loop_edges))
            info["loop_fills"] = int(faces.shape[0] - n4)
        if boundary_half_edges(faces, pos.shape[0]).size:
            n5 = faces.shape[0]
            faces = mend_fins(faces, pos, nrm, int(max_hole_edges))
            info["fin_mends"] = int(faces.shape[0] - n5)
        n7 = faces.shape[0]
        faces = mend_pinches(faces, pos, nrm, system.sizes[perm], int(max_hole_edges),
                             int(max_loop_edges))
        info["pinch_mends"] = int(faces.shape[0] - n7)
    else:
        faces = fill_three_cycles(tri, pos, nrm, manifold=False)
        info["three_cycle_fills"] = int(faces.shape[0] - tri.shape[0])
    if side is not None:   # what the closing passes laid across a cut (a rip's slit)
        n6 = faces.shape[0]
        faces = _not_across(side, faces)[0]
        info["across_cuts"] = int(n6 - faces.shape[0])
    return Mesh.from_particles(system.positions, perm[faces].reshape(-1, 3), system.normals,
                               keep_unused=keep_unused, info=info, scale=system.scale,
                               colors=system.colors)


def _not_across(side: np.ndarray | None, tri: np.ndarray, score: np.ndarray | None = None):
    """The triangles (M, 3) (and their scores) none of whose edges joins two particles on
    opposite sides of a cut (``side``: (N, K) int8 signs; None keeps them all)."""
    if side is None or tri.shape[0] == 0:
        return tri, score
    across = np.zeros(tri.shape[0], dtype=bool)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        across |= np.any(side[tri[:, a]].astype(np.int16) * side[tri[:, b]] < 0, axis=1)
    keep = ~across
    return tri[keep], (None if score is None else score[keep])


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
