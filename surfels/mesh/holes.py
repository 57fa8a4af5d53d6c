"""Closing the holes the §8.1 passes leave where the particle sheet itself goes on.

On real data (an MR surface folded into sulci, a scanned mesh with sharp creases) the
thesis' candidates leave boundary loops that are neither planar nor short: strips
along a crease, crumpled folds where the empty-circumsphere test failed. Two pieces
close them:

- :func:`sheet_rim` tells, from the particles alone, where the sheet really ends: a
  particle is on the rim when its neighbors within ``reach`` natural spacings, seen
  along the mean normal of the particle and its neighbors, leave an angular gap wider
  than ``rim_gap`` degrees (inside a settled hexagonal sheet the widest gap is 60
  degrees; at a straight rim 180). Neighbors facing the other way (the far wall of a
  fold) do not count. A boundary loop made mostly (``MAX_RIM``) of rim particles is
  where the sheet ends, and stays open.
- :func:`fill_holes` fills each other loop with its minimum-weight triangulation
  (Liepa's dynamic programme, O(m^3) for a loop of m edges): a face weighs its sum of
  squared sides plus a penalty for the dihedral angle to each face it adjoins (the
  mesh face on a loop edge, or the neighboring face of the patch); a face bent more
  than ``max_dihedral`` from such a neighbor, a chord longer than ``max_side`` radii,
  and a chord that is already an edge of the mesh are refused, so a patch never makes
  a non-manifold edge, never folds back over the mesh (the mirror image of the faces
  along an open rim is bent 180 degrees) and never spans a tunnel. Loops that visit a
  vertex twice are split there first. :func:`close_loops` runs it in tiers, smooth
  patches first, and drops small open pieces hanging from the surface before.

All kernels are numba, over flat arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.typed import Dict

from ..system import R11
from .closing import (_csr, _key, _trace_loops, boundary_half_edges, close_holes, dist2,
                      full_adjacency, pinched_vertices, plane_frame, sort_range, tangent_frames)
from .quality import SMALL_COMPONENT_FACES, vertex_fans

#: A particle whose neighbors leave a wider angular gap (degrees) is on the sheet's rim.
RIM_GAP = 135.0
#: Neighbors within this many natural spacings r(s_a, s_b) count for the rim test.
RIM_REACH = 2.0
#: A boundary loop with a larger share of rim particles is where the sheet ends.
MAX_RIM = 0.85


@njit(cache=True)
def _max_gaps(pos, nrm, off, adj, opposite):
    """Widest angular gap of each particle's neighbors, seen along the mean normal of
    the particle and its neighbors (at a sharp crease the particle's own normal belongs
    to one face, and the other face's neighbors would project onto the crease line)."""
    n = pos.shape[0]
    gap = np.full(n, 2.0 * math.pi)
    for i in range(n):
        m = off[i + 1] - off[i]
        if m == 0:
            continue
        mx, my, mz = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        for s in range(off[i], off[i + 1]):
            j = adj[s]
            if nrm[i, 0] * nrm[j, 0] + nrm[i, 1] * nrm[j, 1] + nrm[i, 2] * nrm[j, 2] >= opposite:
                mx += nrm[j, 0]
                my += nrm[j, 1]
                mz += nrm[j, 2]
        ln = math.sqrt(mx * mx + my * my + mz * mz)
        ux, uy, uz, vx, vy, vz = plane_frame(mx / ln, my / ln, mz / ln)
        ang = np.empty(m)
        c = 0
        for s in range(off[i], off[i + 1]):
            j = adj[s]
            if nrm[i, 0] * nrm[j, 0] + nrm[i, 1] * nrm[j, 1] + nrm[i, 2] * nrm[j, 2] < opposite:
                continue  # the far wall of a fold, not this sheet
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            dz = pos[j, 2] - pos[i, 2]
            ang[c] = math.atan2(dx * vx + dy * vy + dz * vz, dx * ux + dy * uy + dz * uz)
            c += 1
        if c == 0:
            continue
        a = ang[:c]
        sort_range(a, np.int64(0), np.int64(c))  # not literals: one signature
        g = a[0] + 2.0 * math.pi - a[c - 1]
        for k in range(1, c):
            if a[k] - a[k - 1] > g:
                g = a[k] - a[k - 1]
        gap[i] = g
    return gap


def sheet_rim(positions: np.ndarray, normals: np.ndarray, sizes: np.ndarray,
              reach: float = RIM_REACH, rim_gap: float = RIM_GAP,
              opposite: float = -0.5) -> np.ndarray:
    """Which particles lie on the rim of their sheet (where an open surface ends).

    Args:
        positions: (N, 3) particle centres.
        normals: (N, 3) unit normals.
        sizes: (N,) sizes.
        reach: neighbors within ``reach`` x r(s_a, s_b) are looked at.
        rim_gap: degrees; a particle whose neighbors, projected on its tangent plane,
            leave a wider gap is a rim particle (so is one with no neighbor). Neighbors
            whose normal points against the particle's (the far wall of a fold) do not
            count.

    Returns:
        (N,) bool.
    """
    from ..physics.neighbors import half_list

    pos = np.ascontiguousarray(positions, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    sz = np.ascontiguousarray(sizes, dtype=np.float64)
    n = pos.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    offsets, nbr = half_list(pos, sz, float(reach), 0.0)
    off, adj = full_adjacency(np.int64(n), offsets, nbr)
    return _max_gaps(pos, nrm, off, adj, float(opposite)) > math.radians(rim_gap)


@njit(cache=True)
def _split_repeats(loop):
    """Split a closed vertex loop that visits a vertex twice into simple loops."""
    out = []
    stack = [loop]
    while len(stack):
        cur = stack.pop()
        m = cur.shape[0]
        cut = -1
        cut2 = -1
        for i in range(m):
            for j in range(i + 1, m):
                if cur[i] == cur[j]:
                    cut = i
                    cut2 = j
                    break
            if cut >= 0:
                break
        if cut < 0:
            if m >= 3:
                out.append(cur)
            continue
        stack.append(cur[cut:cut2].copy())
        rest = np.concatenate((cur[:cut], cur[cut2:]))
        stack.append(rest)
    return out


@njit(cache=True, inline="always")
def _unit_normal(pos, a, b, c):
    ux, uy, uz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    vx, vy, vz = pos[c, 0] - pos[a, 0], pos[c, 1] - pos[a, 1], pos[c, 2] - pos[a, 2]
    fx, fy, fz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    lf = math.sqrt(fx * fx + fy * fy + fz * fz)
    if lf <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return fx / lf, fy / lf, fz / lf, lf


@njit(cache=True)
def _fill_dp(loop, side_n, pos, nrm, edges, n, max_side2, cos_dihedral, cos_corner, out):
    """Minimum-weight triangulation of one simple loop (v0 -> v1 -> ... boundary
    half-edges; ``side_n[i]`` the unit normal of the mesh face on edge i -> i+1).

    The weight of a face is its sum of squared sides plus, for each of its sides
    shared with a face already chosen (a loop edge's mesh face or a sub-patch's top
    face), 4 (1 - cos dihedral) x side^2; a face whose dihedral angle to such a
    neighbor exceeds acos(cos_dihedral), or whose normal is further than
    acos(cos_corner) from a corner particle's normal, is refused, as is a chord longer
    than the side limit or already an edge of the mesh. Appends the faces (running the
    loop backwards) to ``out`` and records the chords in ``edges``; returns False (and
    adds nothing) when no valid triangulation exists."""
    m = loop.shape[0]
    w = np.full((m, m), np.inf)
    arg = np.full((m, m), -1, dtype=np.int64)
    top = np.zeros((m, m, 3))
    ok = np.zeros((m, m), dtype=np.bool_)
    for i in range(m):
        for j in range(i + 2, m):
            if i == 0 and j == m - 1:
                ok[i, j] = True       # the loop's closing edge
                continue
            a, b = loop[i], loop[j]
            if dist2(pos, a, b) > max_side2[a] + max_side2[b]:
                continue
            if _key(a, b, n) in edges:
                continue
            ok[i, j] = True
    for i in range(m - 1):
        w[i, i + 1] = 0.0
        top[i, i + 1, 0] = side_n[i, 0]
        top[i, i + 1, 1] = side_n[i, 1]
        top[i, i + 1, 2] = side_n[i, 2]
    for span in range(2, m):
        for i in range(0, m - span):
            j = i + span
            if not ok[i, j]:
                continue
            best = np.inf
            bk = -1
            bx, by, bz = 0.0, 0.0, 0.0
            a, b = loop[i], loop[j]
            for k in range(i + 1, j):
                if w[i, k] == np.inf or w[k, j] == np.inf:
                    continue
                c = loop[k]
                # the face runs the loop backwards: (v_i, v_j, v_k)
                fx, fy, fz, lf = _unit_normal(pos, a, b, c)
                if lf <= 0.0:
                    continue
                bad = False
                for p in (a, b, c):
                    if fx * nrm[p, 0] + fy * nrm[p, 1] + fz * nrm[p, 2] < cos_corner:
                        bad = True
                if bad:
                    continue
                cl = fx * top[i, k, 0] + fy * top[i, k, 1] + fz * top[i, k, 2]
                cr = fx * top[k, j, 0] + fy * top[k, j, 1] + fz * top[k, j, 2]
                if cl < cos_dihedral or cr < cos_dihedral:
                    continue
                dak = dist2(pos, a, c)
                dkb = dist2(pos, c, b)
                dab = dist2(pos, a, b)
                t = dak + dkb + dab + 4.0 * ((1.0 - cl) * dak + (1.0 - cr) * dkb)
                if span == m - 1:     # the closing edge's mesh face
                    ce = fx * side_n[m - 1, 0] + fy * side_n[m - 1, 1] + fz * side_n[m - 1, 2]
                    if ce < cos_dihedral:
                        continue
                    t += 4.0 * (1.0 - ce) * dab
                v = w[i, k] + w[k, j] + t
                if v < best:
                    best = v
                    bk = k
                    bx, by, bz = fx, fy, fz
            w[i, j] = best
            arg[i, j] = bk
            top[i, j, 0] = bx
            top[i, j, 1] = by
            top[i, j, 2] = bz
    if w[0, m - 1] == np.inf:
        return False
    stack = [(0, m - 1)]
    while len(stack):
        i, j = stack.pop()
        if j - i < 2:
            continue
        k = arg[i, j]
        out.append((loop[i], loop[j], loop[k]))
        for (p, q) in ((i, k), (k, j)):
            if q - p >= 2:
                edges[_key(loop[p], loop[q], n)] = 2
                stack.append((p, q))
    return True


@njit(cache=True)
def _fill_all(faces, fnormal, he, hface, loff, lverts, rim, pos, nrm, max_side2, cos_dihedral,
              cos_corner, max_edges, max_rim):
    n = np.int64(pos.shape[0])
    edges = Dict.empty(key_type=types.int64, value_type=types.int64)
    for f in range(faces.shape[0]):
        for c in range(3):
            k = _key(faces[f, c], faces[f, (c + 1) % 3], n)
            edges[k] = edges.get(k, 0) + 1
    face_of = Dict.empty(key_type=types.int64, value_type=types.int64)
    for h in range(he.shape[0]):
        face_of[he[h, 0] * n + he[h, 1]] = hface[h]
    out = [(np.int64(0), np.int64(0), np.int64(0)) for _ in range(0)]
    filled = 0
    for l in range(loff.shape[0] - 1):
        for loop in _split_repeats(lverts[loff[l]:loff[l + 1]].copy()):
            m = loop.shape[0]
            if m > max_edges:
                continue
            r = 0
            for v in loop:
                if rim[v]:
                    r += 1
            if r > max_rim * m:
                continue  # the sheet ends here: an open rim, not a hole
            side_n = np.empty((m, 3))
            for i in range(m):
                f = face_of[loop[i] * n + loop[(i + 1) % m]]
                side_n[i, 0] = fnormal[f, 0]
                side_n[i, 1] = fnormal[f, 1]
                side_n[i, 2] = fnormal[f, 2]
            if _fill_dp(loop, side_n, pos, nrm, edges, n, max_side2, cos_dihedral, cos_corner, out):
                filled += 1
    res = np.empty((len(out), 3), dtype=np.int64)
    for i in range(len(out)):
        res[i, 0], res[i, 1], res[i, 2] = out[i]
    return res, filled


def fill_holes(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray, sizes: np.ndarray,
               rim: np.ndarray | None = None, max_edges: int = 600, max_side: float = 6.0,
               max_dihedral: float = 100.0, max_corner_angle: float = 120.0,
               max_rim: float = MAX_RIM) -> np.ndarray:
    """Fill the boundary loops that are holes of a closed particle sheet (see module).

    Args:
        faces: (F, 3) int64 manifold, consistently oriented faces.
        positions, normals: (N, 3) particles; sizes: (N,).
        rim: (N,) bool rim particles (:func:`sheet_rim` by default).
        max_edges: longest loop filled (the programme is O(m^3) time, O(m^2) memory).
        max_side: a new edge a-b may be at most max_side x (rad_a + rad_b) / 2 long
            (sqrt of the sum of the squared per-end limits).
        max_dihedral: largest angle (degrees) between the normals of a new face and
            a face next to it (a loop edge's mesh face or another new face).
        max_corner_angle: degrees between a new face's normal and any corner's
            particle normal.
        max_rim: a loop is left open when more than this share of its vertices are
            rim particles.

    Returns:
        (F + added, 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    n = pos.shape[0]
    he, hface = boundary_half_edges(faces, n, return_faces=True)
    if he.shape[0] < 3:
        return faces
    if rim is None:
        rim = sheet_rim(pos, nrm, sizes)
    rad = R11 * np.asarray(sizes, dtype=np.float64) / 2.0
    max_side2 = np.ascontiguousarray(0.5 * (max_side * rad) ** 2)
    e1, e2 = tangent_frames(nrm)
    off, order = _csr(he[:, 0], n)
    loff, lverts = _trace_loops(he, off, order, pos, e1, e2, he.shape[0] + 1)
    if loff.shape[0] < 2:
        return faces
    fn = np.cross(pos[faces[:, 1]] - pos[faces[:, 0]], pos[faces[:, 2]] - pos[faces[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    add, _ = _fill_all(faces, np.ascontiguousarray(fn), he, hface, loff, lverts,
                       np.ascontiguousarray(rim, dtype=np.bool_), pos, nrm, max_side2,
                       math.cos(math.radians(max_dihedral)),
                       math.cos(math.radians(max_corner_angle)), int(max_edges), float(max_rim))
    return np.concatenate([faces, add]) if len(add) else faces


#: The passes of :func:`close_loops`: (max_side, max_dihedral, max_corner_angle) --
#: smooth patches first, then patches across sharp creases and crumpled folds, then
#: wide holes with long chords.
TIERS = ((6.0, 100.0, 120.0), (6.0, 150.0, 180.0), (16.0, 170.0, 180.0))


def close_loops(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                sizes: np.ndarray, max_edges: int = 600, max_rim: float = MAX_RIM,
                fin_faces: int = SMALL_COMPONENT_FACES - 1, tiers=TIERS,
                rim: np.ndarray | None = None) -> np.ndarray:
    """Close every hole of a closed particle sheet that the §8.1 passes left open.

    Open pieces of up to ``fin_faces`` faces beside a piece ten times bigger go first
    (fins hanging from the surface by a vertex, debris of a crumpled fold: pieces are
    joined through edges, see :func:`surfels.mesh.closing.drop_islands`); then :func:`fill_holes` runs once per tier of ``tiers``, each on the
    loops the previous ones left, with the rim particles of :func:`sheet_rim`.

    Args:
        faces: (F, 3) int64 manifold, consistently oriented faces.
        positions, normals: (N, 3) particles; sizes: (N,).
        max_edges: longest loop filled.
        max_rim: loops with a larger share of rim particles stay open.
        fin_faces: largest open piece removed.
        tiers: (max_side, max_dihedral, max_corner_angle) per pass.
        rim: (N,) bool, :func:`sheet_rim` of the particles when already known.

    Returns:
        (F', 3) faces.
    """
    from .closing import drop_islands

    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = positions.shape[0]
    if boundary_half_edges(faces, n).shape[0] == 0:
        return faces
    if rim is None:
        rim = sheet_rim(positions, normals, sizes)
    faces = drop_islands(faces, n, max_faces=fin_faces)
    for side, dihedral, corner in tiers:
        if boundary_half_edges(faces, n).shape[0] == 0:
            break
        faces = fill_holes(faces, positions, normals, sizes, rim=rim, max_edges=max_edges,
                           max_side=side, max_dihedral=dihedral, max_corner_angle=corner,
                           max_rim=max_rim)
    return faces


def mend_pinches(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                 sizes: np.ndarray, max_edges: int = 16, max_loop_edges: int = 600) -> np.ndarray:
    """Take the smaller fans off the pinched vertices and close their holes.

    A pinch is a vertex whose faces form more than one fan (two parts of the sheet that
    touch at one particle: a sampled cube's corner). Each keeps its largest fan; the
    faces of the others go, and their holes are closed without it (``closing.close_holes``,
    then :func:`close_loops`). Kept only where it leaves fewer pinches and no more boundary
    edges.

    Args:
        faces: (F, 3) int64 manifold-edged, consistently oriented faces.
        positions, normals: (N, 3) particles.
        sizes: (N,) particle sizes.
        max_edges: the largest loop ear clipping fills.
        max_loop_edges: the largest loop the minimum-weight patches fill.

    Returns:
        (F', 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = positions.shape[0]
    at_pinch = pinched_vertices(faces, n)
    before = int(at_pinch.sum())
    if before == 0:
        return faces
    label = vertex_fans(faces, n)
    fans, first, size = np.unique(label, return_index=True, return_counts=True)
    vertex_of_fan = faces.ravel()[first]
    pinched = at_pinch[vertex_of_fan]
    # each pinched vertex's largest fan stays (the lowest label among equals)
    order = np.lexsort((fans, -size, vertex_of_fan))
    vo = vertex_of_fan[order]
    largest = np.zeros(fans.size, dtype=bool)
    largest[order[np.r_[True, vo[1:] != vo[:-1]]]] = True
    small = pinched & ~largest
    rim = None   # the sheet's rim particles, found once if a patch is needed

    def mended(fc, gone, bound, count):
        """fc (with ``bound`` boundary half-edges and ``count`` pinches) less the faces
        ``gone``, their holes closed: (faces, bound, count), or None where that leaves
        more boundary edges or no fewer pinches."""
        nonlocal rim
        trial = close_holes(fc[~gone], positions, normals, max_edges)
        b = boundary_half_edges(trial, n).shape[0]
        if b > bound and max_loop_edges > 0:
            # a fan's hole is often a 4-edge loop both of whose diagonals are edges
            # already, which ear clipping cannot fill: the minimum-weight patches can
            if rim is None:
                rim = sheet_rim(positions, normals, sizes)
            trial = close_loops(trial, positions, normals, sizes, max_edges=max_loop_edges,
                                rim=rim)
            b = boundary_half_edges(trial, n).shape[0]
        if b > bound:
            return None
        c = int(pinched_vertices(trial, n).sum())
        return (trial, b, c) if c < count else None

    def fan_faces(fan_ids):
        """(F,) bool: the faces with a corner in one of the fans ``fan_ids``."""
        drop_fan = np.zeros(int(label.max()) + 1, dtype=bool)
        drop_fan[fan_ids] = True
        return drop_fan[label].reshape(-1, 3).any(axis=1)

    state = (faces, boundary_half_edges(faces, n).shape[0], before)
    every = mended(faces, fan_faces(fans[small]), state[1], before)
    if every is not None:
        return every[0]
    # one pinch at a time where all at once left a hole open (the faces of the others
    # are found again in the mended mesh by their rows), its largest fan taken off
    # instead where its smaller ones' holes do not close
    for v in np.unique(vertex_of_fan[small])[:256]:
        at_v = vertex_of_fan == v
        rows = np.sort(state[0], axis=1)
        for which in (small & at_v, largest & at_v):
            key = np.sort(faces[fan_faces(fans[which])], axis=1)
            gone = (rows[:, None, :] == key[None, :, :]).all(axis=2).any(axis=1)
            trial = mended(state[0], gone, *state[1:]) if gone.any() else None
            if trial is not None:
                state = trial
                break
    return state[0]
