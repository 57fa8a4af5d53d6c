"""Closing passes: from the thesis' candidate triangles to a closed, manifold mesh.

The §8.1 candidates are a good start, but on a curved or noisy surface four nearly
co-circular particles can give both diagonals (overlapping triangles, an edge in
three or four faces) or neither (a four-edge hole the thesis' three-cycle pass cannot
see). Three passes fix that:

1. :func:`select_manifold` -- accept candidates best-shaped first, each only if it
   keeps every edge in at most two faces used in opposite directions (one consistent
   orientation) and does not overlap the triangles already accepted around any of
   its corners, seen in the corner particle's tangent plane. Non-manifold edges are
   resolved here: they are never created.
2. :func:`fill_three_cycles` -- the thesis' second pass: every directed three-cycle of
   boundary edges (edges in one triangle) becomes a triangle.
3. :func:`close_holes` -- after :func:`drop_islands` removed open slivers of a few
   faces (a lone triangle inside a hole), every remaining boundary loop of up to ``k``
   edges that winds clockwise about its particles' mean normal (a hole, not an outer
   rim) is filled by ear clipping in that plane, best-shaped ear first, never
   duplicating an edge.

:func:`surfels.mesh.triangulate` runs them in that order; where boundary edges remain
it adds looser candidates (longer sides) with :func:`select_manifold` around the faces
made so far (``keep``) and runs passes 2 and 3 again. All are numba kernels over flat
arrays; the work is O(faces).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.typed import Dict

TWO_PI = 2.0 * math.pi


def tangent_frames(normals: np.ndarray):
    """Orthonormal (e1, e2) per row with e1 x e2 = n (counter-clockwise about n).

    Args:
        normals: (N, 3) unit normals.

    Returns:
        e1 (N, 3), e2 (N, 3).
    """
    n = np.asarray(normals, dtype=np.float64)
    helper = np.zeros_like(n)
    use_x = np.abs(n[:, 0]) < 0.9
    helper[use_x, 0] = 1.0
    helper[~use_x, 1] = 1.0
    e1 = helper - np.sum(helper * n, axis=1, keepdims=True) * n
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    return np.ascontiguousarray(e1), np.ascontiguousarray(e2)


@njit(cache=True, inline="always")
def _angle(pos, e1, e2, v, u):
    dx = pos[u, 0] - pos[v, 0]
    dy = pos[u, 1] - pos[v, 1]
    dz = pos[u, 2] - pos[v, 2]
    a = math.atan2(dx * e2[v, 0] + dy * e2[v, 1] + dz * e2[v, 2],
                   dx * e1[v, 0] + dy * e1[v, 1] + dz * e1[v, 2])
    return a if a >= 0.0 else a + TWO_PI


@njit(cache=True, inline="always")
def plane_frame(mx, my, mz):
    """(u, v) unit vectors with u x v = m: a plane frame counter-clockwise about the unit
    normal m, as six floats."""
    if abs(mx) < 0.9:
        hx, hy, hz = 1.0, 0.0, 0.0
    else:
        hx, hy, hz = 0.0, 1.0, 0.0
    d = hx * mx + hy * my + hz * mz
    ux, uy, uz = hx - d * mx, hy - d * my, hz - d * mz
    lu = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux, uy, uz = ux / lu, uy / lu, uz / lu
    return ux, uy, uz, my * uz - mz * uy, mz * ux - mx * uz, mx * uy - my * ux


@njit(cache=True, inline="always")
def dist2(pos, a, b):
    """Squared distance between points a and b of ``pos``."""
    dx = pos[a, 0] - pos[b, 0]
    dy = pos[a, 1] - pos[b, 1]
    dz = pos[a, 2] - pos[b, 2]
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, inline="always")
def _wrap(a):
    a = a % TWO_PI
    return a if a >= 0.0 else a + TWO_PI


@njit(cache=True)
def _greedy(tri, order, eid, edir, nedges, pos, e1, e2, nforced):
    n = pos.shape[0]
    ecount = np.zeros(nedges, dtype=np.int64)
    eforward = np.zeros(nedges, dtype=np.bool_)
    # each vertex's accepted wedges (start, width), in CSR rows as long as the number
    # of candidates at that vertex (the most it can ever hold)
    fan_off = np.zeros(n + 1, dtype=np.int64)
    for t in range(tri.shape[0]):
        for c in range(3):
            fan_off[tri[t, c] + 1] += 1
    for v in range(n):
        fan_off[v + 1] += fan_off[v]
    fan = np.empty((fan_off[n], 2), dtype=np.float64)
    fan_n = np.zeros(n, dtype=np.int64)
    accepted = np.zeros(tri.shape[0], dtype=np.bool_)
    starts = np.empty(3, dtype=np.float64)
    widths = np.empty(3, dtype=np.float64)
    eps = 1e-9
    for t in order:
        forced = t < nforced
        ok = True
        for c in range(3):
            e = eid[t, c]
            if ecount[e] >= 2 or (ecount[e] == 1 and eforward[e] == edir[t, c]):
                ok = False
                break
        if not ok and not forced:
            continue
        ok = True
        # the corner wedges, counter-clockwise about each corner's normal
        for c in range(3):
            v = tri[t, c]
            u = tri[t, (c + 1) % 3]
            w = tri[t, (c + 2) % 3]
            s = _angle(pos, e1, e2, v, u)
            wd = _wrap(_angle(pos, e1, e2, v, w) - s)
            if forced:
                starts[c] = s
                widths[c] = wd if wd < math.pi else 0.0
                continue
            if wd <= eps or wd >= math.pi:
                ok = False
                break
            base = fan_off[v]
            for f in range(base, base + fan_n[v]):
                s2 = fan[f, 0]
                w2 = fan[f, 1]
                if _wrap(s2 - s) < wd - eps or _wrap(s - s2) < w2 - eps:
                    ok = False
                    break
            if not ok:
                break
            starts[c] = s
            widths[c] = wd
        if not ok:
            continue
        accepted[t] = True
        for c in range(3):
            e = eid[t, c]
            ecount[e] += 1
            eforward[e] = edir[t, c]
            v = tri[t, c]
            f = fan_off[v] + fan_n[v]
            fan[f, 0] = starts[c]
            fan[f, 1] = widths[c]
            fan_n[v] += 1
    return accepted


def _edge_ids(tri: np.ndarray, n: int):
    a = tri
    b = np.roll(tri, -1, axis=1)
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    keys = lo * np.int64(n) + hi
    uniq, inv = np.unique(keys.ravel(), return_inverse=True)
    return inv.reshape(tri.shape).astype(np.int64), np.ascontiguousarray(a < b), uniq.size


def select_manifold(tri: np.ndarray, score: np.ndarray, positions: np.ndarray,
                    normals: np.ndarray, levels: int = 16, keep: np.ndarray | None = None
                    ) -> np.ndarray:
    """Greedy manifold subset of oriented candidate triangles, best score first.

    Args:
        tri: (T, 3) candidates, counter-clockwise about the normals.
        score: (T,) lower is better (ties keep input order).
        positions, normals: (N, 3) particles.
        keep: (K, 3) faces of a manifold mesh accepted first, unconditionally; the
            candidates are then added around them.
        levels: scores are ranked in this many equal bins (ties in input order).

    Returns:
        (F, 3) int64 faces (``keep`` first): every edge in at most two faces, in opposite
        directions, and no two faces overlapping around a shared vertex.
    """
    tri = np.ascontiguousarray(tri, dtype=np.int64).reshape(-1, 3)
    score = np.asarray(score, dtype=np.float64).reshape(-1)
    nforced = 0
    if keep is not None and len(keep):
        nforced = len(keep)
        tri = np.concatenate([np.asarray(keep, dtype=np.int64).reshape(-1, 3), tri])
        score = np.concatenate([np.full(nforced, score.min() if score.size else 0.0), score])
    if tri.shape[0] == 0:
        return tri.reshape(0, 3)
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    e1, e2 = tangent_frames(normals)
    eid, edir, ne = _edge_ids(tri, pos.shape[0])
    # best first, but by score levels: inside a level the input (spatial) order is kept,
    # so the sweep stays cache-friendly; conflicts are local, so levels decide them
    lo, hi = float(score.min()), float(score.max())
    level = np.floor((score - lo) * (levels / max(hi - lo, 1e-12))).astype(np.int64)
    level = np.minimum(level, levels - 1)
    level[:nforced] = -1
    order = np.argsort(level, kind="stable").astype(np.int64)
    accepted = _greedy(tri, order, eid, edir, ne, pos, e1, e2, np.int64(nforced))
    return tri[accepted]


def boundary_half_edges(faces: np.ndarray, n: int, return_faces: bool = False):
    """Directed edges (a, b) of the faces whose undirected edge lies in one face only.

    Args:
        faces: (F, 3) int faces.
        n: vertex count.
        return_faces: also return the face each half-edge belongs to.

    Returns:
        (B, 2) int64 half-edges, in the direction their one face runs them
        [, (B,) int64 face indices].
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a = faces.ravel()
    b = np.roll(faces, -1, axis=1).ravel()
    keys = np.minimum(a, b) * np.int64(n) + np.maximum(a, b)
    _, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    once = counts[inv] == 1
    he = np.stack([a[once], b[once]], axis=1)
    if return_faces:
        return he, np.flatnonzero(once) // 3
    return he


def _csr(src: np.ndarray, n: int):
    order = np.argsort(src, kind="stable")
    off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=off[1:])
    return off, order.astype(np.int64)


@njit(cache=True)
def _three_cycles(he, hface, off, order):
    """Directed 3-cycles a->b->c->a of half-edges, each once (a is the smallest), except
    the rim of a lone triangle (all three half-edges of one face)."""
    out = []
    for h in range(he.shape[0]):
        a, b = he[h, 0], he[h, 1]
        if b < a:
            continue
        for s in range(off[b], off[b + 1]):
            g = order[s]
            c = he[g, 1]
            if c <= a or c == b:
                continue
            for s2 in range(off[c], off[c + 1]):
                k = order[s2]
                if he[k, 1] == a and not (hface[h] == hface[g] and hface[g] == hface[k]):
                    out.append((a, c, b))
    res = np.empty((len(out), 3), dtype=np.int64)
    for i in range(len(out)):
        res[i, 0], res[i, 1], res[i, 2] = out[i]
    return res


@njit(cache=True)
def _accept_fills(cand, he_keys_sorted, n):
    """Accept fills in order unless one of their boundary half-edges was already used."""
    used = np.zeros(he_keys_sorted.shape[0], dtype=np.bool_)
    keep = np.zeros(cand.shape[0], dtype=np.bool_)
    idx = np.empty(3, dtype=np.int64)
    for t in range(cand.shape[0]):
        ok = True
        for c in range(3):
            # fill face (a, c, b) runs the reverse of boundary half-edge (b->a) etc.
            u = cand[t, (c + 1) % 3]
            v = cand[t, c]
            key = u * n + v
            i = np.searchsorted(he_keys_sorted, key)
            if i >= he_keys_sorted.shape[0] or he_keys_sorted[i] != key or used[i]:
                ok = False
                break
            idx[c] = i
        if ok:
            keep[t] = True
            for c in range(3):
                used[idx[c]] = True
    return keep


@njit(cache=True)
def _fills_ok(cand, pos, nrm, cos_normal):
    ok = np.empty(cand.shape[0], dtype=np.bool_)
    for t in range(cand.shape[0]):
        ok[t] = _face_quality(pos, nrm, cand[t, 0], cand[t, 1], cand[t, 2], cos_normal) >= 0.0
    return ok


def fill_three_cycles(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                      manifold: bool = True, max_normal_angle: float = 75.0) -> np.ndarray:
    """The thesis' second pass: fill each three-edge cycle of single-triangle edges.

    A boundary half-edge a->b is run by its one face; a directed cycle a->b->c->a of
    them bounds a missed triangle, which is added as (a, c, b) so that every edge then
    lies in two faces used in opposite directions.

    Args:
        faces: (F, 3) int64 oriented faces.
        positions, normals: (N, 3) particles (N fixes the vertex count).
        manifold: when True a boundary edge is used by at most one fill, and a fill
            whose normal strays more than ``max_normal_angle`` degrees from a corner's
            particle normal is skipped (the thesis adds every cycle).
        max_normal_angle: degrees.

    Returns:
        (F + added, 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = positions.shape[0]
    he, hface = boundary_half_edges(faces, n, return_faces=True)
    if he.shape[0] < 3:
        return faces
    off, order = _csr(he[:, 0], n)
    cand = _three_cycles(he, hface, off, order)
    if cand.shape[0] == 0:
        return faces
    if manifold:
        cand = cand[_fills_ok(cand, np.ascontiguousarray(positions, dtype=np.float64),
                              np.ascontiguousarray(normals, dtype=np.float64),
                              math.cos(math.radians(max_normal_angle)))]
        keys = np.sort(he[:, 0] * np.int64(n) + he[:, 1])
        cand = cand[_accept_fills(cand, keys, np.int64(n))]
    return np.concatenate([faces, cand])


@njit(cache=True)
def _trace_loops(he, off, order, pos, e1, e2, max_len):
    """Boundary loops by walking half-edges; at a vertex with several outgoing ones the
    walk takes the smallest counter-clockwise turn from the way back (tightest loop).

    Returns:
        (loop_off (L+1,), loop_vertices) -- loop l is the vertices of its half-edges'
        sources in order; loops longer than max_len or that do not close are dropped.
    """
    nh = he.shape[0]
    visited = np.zeros(nh, dtype=np.bool_)
    verts = []
    loff = [0]
    buf = np.empty(max_len + 1, dtype=np.int64)
    for h0 in range(nh):
        if visited[h0]:
            continue
        h = h0
        m = 0
        closed = False
        while True:
            visited[h] = True
            if m <= max_len:
                buf[m] = he[h, 0]
            m += 1
            p, v = he[h, 0], he[h, 1]
            back = _angle(pos, e1, e2, v, p)
            best = -1
            best_turn = 10.0
            for s in range(off[v], off[v + 1]):
                g = order[s]
                if visited[g] and g != h0:
                    continue
                q = he[g, 1]
                turn = _wrap(_angle(pos, e1, e2, v, q) - back)
                if q == p:
                    turn = TWO_PI
                if turn < best_turn:
                    best_turn = turn
                    best = g
            if best < 0:
                break
            if best == h0:
                closed = True
                break
            h = best
        if closed and m <= max_len:
            for i in range(m):
                verts.append(buf[i])
            loff.append(loff[-1] + m)
    return np.array(loff, dtype=np.int64), np.array(verts, dtype=np.int64)


@njit(cache=True)
def _key(a, b, n):
    return min(a, b) * n + max(a, b)


@njit(cache=True)
def _project_hole(loop, pos, nrm):
    """Project a loop onto the plane of its particles' mean normal.

    Returns:
        (x (m,), y (m,), is_hole): is_hole when the loop visits no vertex twice, its
        normals agree (mean length >= 0.5) and it winds clockwise about the mean normal
        (a hole; an outer rim winds counter-clockwise).
    """
    m = loop.shape[0]
    x = np.zeros(m)
    y = np.zeros(m)
    for i in range(m):
        for j in range(i + 1, m):
            if loop[i] == loop[j]:
                return x, y, False
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(m):
        mx += nrm[loop[i], 0]
        my += nrm[loop[i], 1]
        mz += nrm[loop[i], 2]
    ln = math.sqrt(mx * mx + my * my + mz * mz)
    if ln < 0.5 * m:
        return x, y, False
    mx, my, mz = mx / ln, my / ln, mz / ln
    ux, uy, uz, vx, vy, vz = plane_frame(mx, my, mz)
    for i in range(m):
        px = pos[loop[i], 0] - pos[loop[0], 0]
        py = pos[loop[i], 1] - pos[loop[0], 1]
        pz = pos[loop[i], 2] - pos[loop[0], 2]
        x[i] = px * ux + py * uy + pz * uz
        y[i] = px * vx + py * vy + pz * vz
    area = 0.0
    for i in range(m):
        j = (i + 1) % m
        area += x[i] * y[j] - x[j] * y[i]
    return x, y, area < 0.0


@njit(cache=True)
def _fill_loop(loop, pos, nrm, edges, n, cos_normal, out):
    """Ear-clip one boundary loop; append its faces to ``out`` and return True, or
    leave everything unchanged and return False."""
    m = loop.shape[0]
    x, y, is_hole = _project_hole(loop, pos, nrm)
    if not is_hole:
        return False
    ring = list(range(m))
    faces = []
    new_keys = []
    while len(ring) > 3:
        r = len(ring)
        best = -1
        best_q = -1.0
        for t in range(r):
            ia, ib, ic = ring[(t - 1) % r], ring[t], ring[(t + 1) % r]
            cross = (x[ib] - x[ia]) * (y[ic] - y[ib]) - (y[ib] - y[ia]) * (x[ic] - x[ib])
            if cross >= 0.0:
                continue  # reflex for a clockwise hole
            inside = False
            for s in range(r):
                iq = ring[s]
                if iq == ia or iq == ib or iq == ic:
                    continue
                d1 = (x[ib] - x[ia]) * (y[iq] - y[ia]) - (y[ib] - y[ia]) * (x[iq] - x[ia])
                d2 = (x[ic] - x[ib]) * (y[iq] - y[ib]) - (y[ic] - y[ib]) * (x[iq] - x[ib])
                d3 = (x[ia] - x[ic]) * (y[iq] - y[ic]) - (y[ia] - y[ic]) * (x[iq] - x[ic])
                if d1 <= 0.0 and d2 <= 0.0 and d3 <= 0.0:
                    inside = True
                    break
            if inside:
                continue
            a, b, c = loop[ia], loop[ib], loop[ic]
            k = _key(a, c, n)
            if k in edges:
                continue
            q = _face_quality(pos, nrm, a, c, b, cos_normal)
            if q > best_q:
                best_q = q
                best = t
        if best < 0:
            return False
        ia, ib, ic = ring[(best - 1) % r], ring[best], ring[(best + 1) % r]
        faces.append((loop[ia], loop[ic], loop[ib]))
        new_keys.append(_key(loop[ia], loop[ic], n))
        ring.pop(best)
    a, b, c = loop[ring[0]], loop[ring[1]], loop[ring[2]]
    if _face_quality(pos, nrm, a, c, b, cos_normal) < 0.0:
        return False
    faces.append((a, c, b))
    for f in faces:
        out.append(f)
    for k in new_keys:
        edges[k] = 2
    return True


@njit(cache=True)
def _face_quality(pos, nrm, a, b, c, cos_normal):
    """Smallest angle (radians) of face (a, b, c), or -1 if its normal strays more than
    acos(cos_normal) from a corner normal."""
    ux, uy, uz = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], pos[b, 2] - pos[a, 2]
    vx, vy, vz = pos[c, 0] - pos[a, 0], pos[c, 1] - pos[a, 1], pos[c, 2] - pos[a, 2]
    fx, fy, fz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    lf = math.sqrt(fx * fx + fy * fy + fz * fz)
    if lf <= 0.0:
        return -1.0
    fx, fy, fz = fx / lf, fy / lf, fz / lf
    for p in (a, b, c):
        if fx * nrm[p, 0] + fy * nrm[p, 1] + fz * nrm[p, 2] < cos_normal:
            return -1.0
    q = 10.0
    for (p, s, t) in ((a, b, c), (b, c, a), (c, a, b)):
        ax, ay, az = pos[s, 0] - pos[p, 0], pos[s, 1] - pos[p, 1], pos[s, 2] - pos[p, 2]
        bx, by, bz = pos[t, 0] - pos[p, 0], pos[t, 1] - pos[p, 1], pos[t, 2] - pos[p, 2]
        cosang = (ax * bx + ay * by + az * bz) / math.sqrt(
            (ax * ax + ay * ay + az * az) * (bx * bx + by * by + bz * bz))
        ang = math.acos(min(1.0, max(-1.0, cosang)))
        if ang < q:
            q = ang
    return q


@njit(cache=True)
def _close(faces, loff, lverts, pos, nrm, cos_normal):
    n = np.int64(pos.shape[0])
    edges = Dict.empty(key_type=types.int64, value_type=types.int64)
    for f in range(faces.shape[0]):
        for c in range(3):
            k = _key(faces[f, c], faces[f, (c + 1) % 3], n)
            edges[k] = edges.get(k, 0) + 1
    out = [(np.int64(0), np.int64(0), np.int64(0)) for _ in range(0)]
    filled = 0
    for l in range(loff.shape[0] - 1):
        if _fill_loop(lverts[loff[l]:loff[l + 1]], pos, nrm, edges, n, cos_normal, out):
            filled += 1
    res = np.empty((len(out), 3), dtype=np.int64)
    for i in range(len(out)):
        res[i, 0], res[i, 1], res[i, 2] = out[i]
    return res, filled


def face_components(faces: np.ndarray, n: int) -> np.ndarray:
    """Component label of each face, faces being joined through shared edges only (two
    pieces that touch at a vertex are two components).

    Args:
        faces: (F, 3) int64 faces.
        n: vertex count.

    Returns:
        (F,) int64 labels 0..C-1.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    nf = faces.shape[0]
    if nf == 0:
        return np.zeros(0, dtype=np.int64)
    a = faces.ravel()
    b = np.roll(faces, -1, axis=1).ravel()
    _, inv = np.unique(np.minimum(a, b) * np.int64(n) + np.maximum(a, b), return_inverse=True)
    ne = int(inv.max()) + 1
    fid = np.repeat(np.arange(nf), 3)
    g = coo_matrix((np.ones(3 * nf, dtype=np.int8), (fid, nf + inv.ravel())),
                   shape=(nf + ne, nf + ne))
    _, label = connected_components(g, directed=False)
    return label[:nf].astype(np.int64)


def drop_islands(faces: np.ndarray, n: int, max_faces: int = 3) -> np.ndarray:
    """Remove open slivers: pieces of at most ``max_faces`` faces with a boundary, when
    another piece is ten times bigger (a lone triangle inside a hole would otherwise
    overlap the faces that close it). Pieces are joined through shared edges, so a fin
    hanging from the surface at one vertex is a piece of its own.

    Args:
        faces: (F, 3) int64 faces.
        n: vertex count.
        max_faces: largest island removed.

    Returns:
        (F', 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if faces.shape[0] == 0:
        return faces
    flabel = face_components(faces, n)
    size = np.bincount(flabel)
    _, hface = boundary_half_edges(faces, n, return_faces=True)
    open_comp = np.zeros(size.size, dtype=bool)
    open_comp[flabel[hface]] = True
    island = open_comp & (size <= max_faces) & (size.max() >= 10 * np.maximum(size, 1))
    return faces[~island[flabel]]


def close_holes(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                max_edges: int = 16, max_normal_angle: float = 75.0,
                rounds: int = 2) -> np.ndarray:
    """Fill every hole bounded by at most ``max_edges`` boundary edges.

    A hole is a boundary loop that winds clockwise about its particles' mean normal
    (an open sheet's outer rim winds counter-clockwise and is left alone). It is
    ear-clipped in the plane of that normal; an ear is only cut if it creates no edge
    that exists already and its normal stays within ``max_normal_angle`` of its
    corners' normals. A loop that cannot be filled that way is left open.

    Args:
        faces: (F, 3) int64 manifold, consistently oriented faces.
        positions, normals: (N, 3) particles.
        max_edges: the largest loop filled.
        max_normal_angle: degrees.
        rounds: repeat (a fill can split a pinched loop into fillable ones).

    Returns:
        (F + added, 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    n = pos.shape[0]
    e1, e2 = tangent_frames(nrm)
    cosn = math.cos(math.radians(max_normal_angle))
    for _ in range(max(1, int(rounds))):
        he = boundary_half_edges(faces, n)
        if he.shape[0] < 3:
            break
        off, order = _csr(he[:, 0], n)
        loff, lverts = _trace_loops(he, off, order, pos, e1, e2, int(max_edges))
        if loff.shape[0] < 2:
            break
        add, filled = _close(faces, loff, lverts, pos, nrm, cosn)
        if filled == 0:
            break
        faces = np.concatenate([faces, add])
    return faces


def mend_fins(faces: np.ndarray, positions: np.ndarray, normals: np.ndarray,
              max_edges: int = 16, rounds: int = 3) -> np.ndarray:
    """Take off the fins of the holes left open and close them again.

    A fin is a face with two boundary edges whose tip (the corner between them) has
    faces of its own besides it (a non-manifold vertex): a triangle standing out of a
    hole's rim, so that neither diagonal of the hole is free to fill it (a sampled cube's
    edge: a 4-edge hole both of whose diagonals were edges already). A face whose tip is
    its own (a corner of an open sheet's rim) is no fin. Each round drops the fins and
    closes the holes (``close_holes``); a round is kept only when it leaves fewer
    boundary edges.

    Args:
        faces: (F, 3) int64 manifold, consistently oriented faces.
        positions, normals: (N, 3) particles.
        max_edges: the largest loop filled.
        rounds: the most rounds.

    Returns:
        (F', 3) faces.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = positions.shape[0]
    for _ in range(max(1, int(rounds))):
        he, hf = boundary_half_edges(faces, n, return_faces=True)
        two = np.flatnonzero(np.bincount(hf, minlength=faces.shape[0]) == 2)
        if two.size == 0:
            break
        # the tip: the corner both boundary half-edges of the face touch
        mine = np.isin(hf, two)
        touch = np.zeros((faces.shape[0], 3), dtype=np.int64)
        for end in (0, 1):
            hit = faces[hf[mine]] == he[mine, end][:, None]
            np.add.at(touch, hf[mine], hit.astype(np.int64))
        tip = faces[two, np.argmax(touch[two], axis=1)]
        degree = np.bincount(faces.ravel(), minlength=n)
        fin = np.zeros(faces.shape[0], dtype=bool)
        fin[two[degree[tip] > 1]] = True
        if not fin.any():
            break
        trial = close_holes(faces[~fin], positions, normals, max_edges)
        if boundary_half_edges(trial, n).shape[0] >= he.shape[0]:
            break
        faces = trial
    return faces


@njit(cache=True)
def pinched_vertices(faces, n):
    """(n,) bool: vertices whose faces form more than one fan (faces around a vertex are
    one fan when linked through faces that share a second vertex with each other): the
    pinches of ``quality.vertex_fans``, found in one compiled pass (a few ms at 60k faces).

    Args:
        faces: (F, 3) int64 vertex indices < n, no edge in more than two faces.
        n: number of vertices.
    """
    nf = faces.shape[0]
    off = np.zeros(n + 1, dtype=np.int64)
    for f in range(nf):
        for k in range(3):
            off[faces[f, k] + 1] += 1
    for v in range(n):
        off[v + 1] += off[v]
    at = np.empty(3 * nf, dtype=np.int64)
    fill = off[:-1].copy()
    for f in range(nf):
        for k in range(3):
            v = faces[f, k]
            at[fill[v]] = f
            fill[v] += 1
    out = np.zeros(n, dtype=np.bool_)
    parent = np.empty(64, dtype=np.int64)
    for v in range(n):
        d = off[v + 1] - off[v]
        if d < 2:
            continue
        if d > parent.shape[0]:
            parent = np.empty(2 * d, dtype=np.int64)
        for i in range(d):
            parent[i] = i
        for i in range(d):
            fi = at[off[v] + i]
            for j in range(i + 1, d):
                fj = at[off[v] + j]
                share = False
                for a in range(3):
                    x = faces[fi, a]
                    if x != v and (x == faces[fj, 0] or x == faces[fj, 1] or x == faces[fj, 2]):
                        share = True
                if share:
                    ri = i
                    while parent[ri] != ri:
                        ri = parent[ri]
                    rj = j
                    while parent[rj] != rj:
                        rj = parent[rj]
                    if ri != rj:
                        parent[max(ri, rj)] = min(ri, rj)
        roots = 0
        for i in range(d):
            if parent[i] == i:
                roots += 1
        out[v] = roots > 1
    return out


@njit(cache=True)
def full_adjacency(n, offsets, nbr):
    """Symmetric CSR adjacency (each row sorted) from a half list.

    Args:
        n: number of particles.
        offsets, nbr: the half list of :func:`half_list` (j > i in row i).

    Returns:
        (offsets (n+1,), neighbors (2M,)) int64.
    """
    deg = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        deg[i + 1] += offsets[i + 1] - offsets[i]
        for s in range(offsets[i], offsets[i + 1]):
            deg[nbr[s] + 1] += 1
    for i in range(n):
        deg[i + 1] += deg[i]
    fill = deg[:-1].copy()
    adj = np.empty(deg[n], dtype=np.int64)
    for i in range(n):
        for s in range(offsets[i], offsets[i + 1]):
            j = nbr[s]
            adj[fill[i]] = j
            fill[i] += 1
            adj[fill[j]] = i
            fill[j] += 1
    for i in range(n):
        sort_range(adj, deg[i], deg[i + 1])
    return deg, adj


@njit(cache=True)
def sort_range(a, lo, hi):
    """Sort a[lo:hi] in place, ascending, NaNs last: what ``np.sort`` gives, by
    insertion (the rows sorted here hold tens of values; numba's quicksort behind
    ``np.sort`` costs about a second of compilation per dtype)."""
    for k in range(lo + 1, hi):
        v = a[k]
        t = k
        while t > lo and (v < a[t - 1] or (a[t - 1] != a[t - 1] and v == v)):
            a[t] = a[t - 1]
            t -= 1
        a[t] = v
