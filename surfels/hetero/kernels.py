"""The compiled §7.1 pass of ``surfels.hetero`` (numba): gathering the unmarked
neighbours through a cell table, the normals' deviation, the conglomerate's centre and
radius, the coverage tests, the absorb step, and the footprint table (CSR) they read."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..physics.neighbors import build_cell_table as _build_table, cell_candidates as _candidates


@njit(cache=True)
def _gather(px, py, pz, radius, pos, use, cells, start, order, h, mask, buf):
    """Write into buf the particles j with use[j] within ``radius`` of (px, py, pz)."""
    span = np.int64(np.ceil(radius / h))
    k = _candidates(np.int64(np.floor(px / h)), np.int64(np.floor(py / h)),
                    np.int64(np.floor(pz / h)), span, cells, start, order, mask, use, buf)
    r2 = radius * radius
    m = 0
    for t in range(k):                       # compacted in place: m <= t
        j = buf[t]
        ex = pos[j, 0] - px
        ey = pos[j, 1] - py
        ez = pos[j, 2] - pz
        if ex * ex + ey * ey + ez * ez < r2:
            buf[m] = j
            m += 1
    return m


@njit(cache=True)
def _deviation(idx, k, nrm, w):
    """Weighted standard deviation of the unit normals nrm[idx[:k]] and their mean."""
    sx = 0.0
    sy = 0.0
    sz = 0.0
    sw = 0.0
    for t in range(k):
        j = idx[t]
        sx += w[j] * nrm[j, 0]
        sy += w[j] * nrm[j, 1]
        sz += w[j] * nrm[j, 2]
        sw += w[j]
    mx, my, mz = sx / sw, sy / sw, sz / sw
    var = 1.0 - (mx * mx + my * my + mz * mz)
    return np.sqrt(max(var, 0.0)), mx, my, mz


@njit(cache=True)
def _place(idx, k, mx, my, mz, fpts, fw, fstart, forder, surface_centre):
    """Centre and unit normal of the disc that would replace particles idx[:k].

    The normal is the members' mean normal m; the centre the area-weighted mean c of
    their footprint, moved along m to h0 of the fit h = h0 + kappa rho^2 of the
    footprint's heights over the plane (c, m) when ``surface_centre``.
    """
    nn = np.sqrt(mx * mx + my * my + mz * mz)
    nx, ny, nz = mx / nn, my / nn, mz / nn
    cx = 0.0
    cy = 0.0
    cz = 0.0
    sw = 0.0
    for t in range(k):
        j = idx[t]
        for u in range(fstart[j], fstart[j + 1]):
            o = forder[u]
            cx += fw[o] * fpts[o, 0]
            cy += fw[o] * fpts[o, 1]
            cz += fw[o] * fpts[o, 2]
            sw += fw[o]
    cx /= sw
    cy /= sw
    cz /= sw
    if surface_centre:
        s1 = 0.0
        s2 = 0.0
        s4 = 0.0
        sh = 0.0
        sh2 = 0.0
        for t in range(k):
            j = idx[t]
            for u in range(fstart[j], fstart[j + 1]):
                o = forder[u]
                ex = fpts[o, 0] - cx
                ey = fpts[o, 1] - cy
                ez = fpts[o, 2] - cz
                hh = ex * nx + ey * ny + ez * nz
                rho2 = max(ex * ex + ey * ey + ez * ez - hh * hh, 0.0)
                s1 += fw[o]
                s2 += fw[o] * rho2
                s4 += fw[o] * rho2 * rho2
                sh += fw[o] * hh
                sh2 += fw[o] * hh * rho2
        det = s1 * s4 - s2 * s2
        if det > 1e-9 * max(s2 * s2, 1e-300):
            h0 = (sh * s4 - sh2 * s2) / det
            cx += h0 * nx
            cy += h0 * ny
            cz += h0 * nz
    return cx, cy, cz, nx, ny, nz


@njit(cache=True)
def _covers(idx, k, cx, cy, cz, nx, ny, nz, rad, fpts, fnrm, fstart, forder, tol, cover):
    """True when every footprint point of idx[:k] lies on the disc (within cover x rad of
    the centre, within tol of the plane) and the centre lies within tol of the tangent
    plane of the footprint point nearest to it (on the surface). The reach is measured
    in 3-D, so a tilt of the disc cannot carry a point out of it."""
    lat2 = (cover * rad) ** 2
    best = np.inf
    near = -1
    for t in range(k):
        j = idx[t]
        for u in range(fstart[j], fstart[j + 1]):
            o = forder[u]
            ex = fpts[o, 0] - cx
            ey = fpts[o, 1] - cy
            ez = fpts[o, 2] - cz
            hh = ex * nx + ey * ny + ez * nz
            d2 = ex * ex + ey * ey + ez * ez
            if abs(hh) > tol or d2 > lat2:      # 3-D distance: holds whatever the tilt
                return False
            if d2 < best:
                best = d2
                near = o
    off = ((cx - fpts[near, 0]) * fnrm[near, 0] + (cy - fpts[near, 1]) * fnrm[near, 1]
           + (cz - fpts[near, 2]) * fnrm[near, 2])
    return abs(off) <= tol


@njit(cache=True)
def _ring(cx, cy, cz, reach, pos, sizes, stamp, tag, group, new_p, new_s, cells, start, order,
          h, mask, buf, use, r11, overlap):
    """The particles around a candidate disc (members carry ``stamp == tag``).

    For each non-member within ``reach`` of the centre: its gap e = d - rad (a particle
    merged earlier in this pass stands for its conglomerate: d to that centre, its rad).

    Returns:
        (m, gaps (in buf order, first m of the returned array), sizes of those particles).
    """
    m = _gather(cx, cy, cz, reach, pos, use, cells, start, order, h, mask, buf)
    gaps = np.empty(m)
    nsz = np.empty(m)
    q = 0
    for t in range(m):
        j = buf[t]
        if stamp[j] == tag:
            continue
        g = group[j]
        if g >= 0 and g < new_s.shape[0] and new_s[g] > 0.0:
            d = np.sqrt((new_p[g, 0] - cx) ** 2 + (new_p[g, 1] - cy) ** 2
                        + (new_p[g, 2] - cz) ** 2)
            gaps[q] = d - (1.0 - overlap) * 0.5 * r11 * new_s[g]
            nsz[q] = new_s[g]
        else:
            d = np.sqrt((pos[j, 0] - cx) ** 2 + (pos[j, 1] - cy) ** 2 + (pos[j, 2] - cz) ** 2)
            gaps[q] = d - (1.0 - overlap) * 0.5 * r11 * sizes[j]
            nsz[q] = sizes[j]
        q += 1
    return q, gaps, nsz


@njit(cache=True)
def _evaluate(idx, k, radius, mx, my, mz, geo, cfg, scratch, group, out_p, out_s, rad_max):
    """The conglomerate that would replace particles idx[:k], gathered with search radius
    ``radius`` and mean normal m: (ok, cx, cy, cz, nx, ny, nz, rad), ok when it passes
    the coverage, flatness, size and grading tests (module docstring).

    geo: (pos, sizes, fpts, fnrm, fw, fstart, forder, cells, start, order, h, mask);
    cfg: (r11, max_size, mode, surface_centre, cover, tol, max_ratio, touch, overlap);
    scratch: (stamp, tag array of one, nbuf, everyone)."""
    pos, sizes, fpts, fnrm, fw, fstart, forder, cells, start, order, h, mask = geo
    r11, max_size, mode, surface_centre, cover, tol, max_ratio, touch, overlap = cfg
    stamp, tag, nbuf, everyone = scratch
    cx, cy, cz, nx, ny, nz = _place(idx, k, mx, my, mz, fpts, fw, fstart, forder,
                                    surface_centre)
    # radius: the search radius, capped by the collection's extent, and by the members'
    # area or by the gap to the nearest particle around
    extent = 0.0
    sa = 0.0
    for t in range(k):
        j = idx[t]
        d = np.sqrt((pos[j, 0] - cx) ** 2 + (pos[j, 1] - cy) ** 2
                    + (pos[j, 2] - cz) ** 2) + 0.5 * r11 * sizes[j]
        extent = max(extent, d)
        sa += sizes[j] ** 2
    rad = min(radius, extent)
    if mode == 1:
        rad = min(rad, 0.5 * r11 * np.sqrt(sa))
    tag[0] += 1
    for t in range(k):
        stamp[idx[t]] = tag[0]
    q, gaps, nsz = _ring(cx, cy, cz, touch * (rad + rad_max), pos, sizes, stamp, tag[0],
                         group, out_p, out_s, cells, start, order, h, mask, nbuf, everyone,
                         r11, overlap)
    if mode == 2 and q > 0:
        rad = min(rad, gaps[:q].min())
    ok = rad > 0.0 and _covers(idx, k, cx, cy, cz, nx, ny, nz, rad, fpts, fnrm, fstart, forder,
                               tol, cover)
    if ok and max_size > 0 and 2.0 * rad / r11 > max_size * (1.0 + 1e-12):
        ok = False
    if ok and max_ratio > 0.0:
        size = 2.0 * rad / r11
        for t in range(q):
            if gaps[t] < touch * rad + (touch - 1.0 + overlap) * 0.5 * r11 * nsz[t] \
                    and size > max_ratio * nsz[t] * (1.0 + 1e-9):
                ok = False
                break
    return ok, cx, cy, cz, nx, ny, nz, rad


@njit(cache=True)
def _absorb(nrm, w, geo, cfg, scratch, threshold, group, out_p, out_n, out_s, out_m, g,
            rad_max, buf):
    """Join each particle left alone by the pass (all its neighbours merged) to a touching
    conglomerate, when the grown conglomerate still passes every test.

    Returns (dead (g,) bool: output slots emptied, rad_max)."""
    pos, sizes = geo[0], geo[1]
    cells, start, order, h, mask = geo[7], geo[8], geo[9], geo[10], geo[11]
    r11, touch = cfg[0], cfg[7]
    stamp, everyone = scratch[0], scratch[3]
    n = pos.shape[0]
    # members of every output slot, as linked lists
    head = np.full(g, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    count = np.zeros(g, dtype=np.int64)
    for j in range(n - 1, -1, -1):
        nxt[j] = head[group[j]]
        head[group[j]] = j
        count[group[j]] += 1
    dead = np.zeros(g, dtype=np.bool_)
    idx = np.empty(n, dtype=np.int64)
    seen = np.full(g, -1, dtype=np.int64)
    for i in range(n):
        gi = group[i]
        if out_m[gi] or count[gi] != 1:
            continue
        m = _gather(pos[i, 0], pos[i, 1], pos[i, 2], touch * (0.5 * r11 * sizes[i] + rad_max),
                    pos, everyone, cells, start, order, h, mask, buf)
        best_g = -1
        best_gap = np.inf
        for t in range(m):                       # the touching conglomerate with least gap
            c = group[buf[t]]
            if not out_m[c] or seen[c] == i:
                continue
            seen[c] = i
            d = np.sqrt((out_p[c, 0] - pos[i, 0]) ** 2 + (out_p[c, 1] - pos[i, 1]) ** 2
                        + (out_p[c, 2] - pos[i, 2]) ** 2)
            gap = d - 0.5 * r11 * (out_s[c] + sizes[i])
            if d < touch * 0.5 * r11 * (out_s[c] + sizes[i]) and gap < best_gap:
                best_gap = gap
                best_g = c
        if best_g < 0:
            continue
        k = 0
        j = head[best_g]
        while j >= 0:
            idx[k] = j
            k += 1
            j = nxt[j]
        idx[k] = i
        k += 1
        dev, mx, my, mz = _deviation(idx, k, nrm, w)
        if dev >= threshold:
            continue
        # the grown disc may reach as far as the old one plus the newcomer's diameter
        reach = 0.5 * r11 * out_s[best_g] + r11 * sizes[i]
        ok, cx, cy, cz, nx, ny, nz, rad = _evaluate(idx, k, reach, mx, my, mz, geo, cfg,
                                                    scratch, group, out_p, out_s, rad_max)
        if not ok or rad < 0.5 * r11 * out_s[best_g]:
            continue
        dead[gi] = True
        group[i] = best_g
        nxt[i] = head[best_g]
        head[best_g] = i
        count[best_g] += 1
        count[gi] = 0
        out_p[best_g, 0] = cx
        out_p[best_g, 1] = cy
        out_p[best_g, 2] = cz
        out_n[best_g, 0] = nx
        out_n[best_g, 1] = ny
        out_n[best_g, 2] = nz
        out_s[best_g] = 2.0 * rad / r11
        rad_max = max(rad_max, rad)
    return dead, rad_max


@njit(cache=True)
def _pass(pos, nrm, sizes, fpts, fnrm, fw, fstart, forder, threshold, start_factor, growth,
          diameter, cfg, min_members, absorb):
    """One §7.1 pass with the coverage invariant. Returns (group (N,) int64 id of each
    particle's future particle, new positions (G,3), normals (G,3), sizes (G,),
    merged (G,) bool). cfg as in :func:`_evaluate`; ``mode``: 0 thesis radius, 1 area,
    2 touching radius."""
    n = pos.shape[0]
    r11 = cfg[0]
    h = start_factor * r11 * sizes.min()
    nb = 16
    while nb < 2 * n:
        nb *= 2
    cells, start, order = _build_table(pos, h, nb)
    mask = np.int64(nb - 1)
    geo = (pos, sizes, fpts, fnrm, fw, fstart, forder, cells, start, order, h, mask)
    w = sizes * sizes
    rad_max = 0.5 * r11 * sizes.max()             # largest radius, new conglomerates included
    alive = np.ones(n, dtype=np.bool_)              # UNMARKED
    scratch = (np.full(n, -1, dtype=np.int64), np.zeros(1, dtype=np.int64),
               np.empty(n, dtype=np.int64), np.ones(n, dtype=np.bool_))
    group = np.full(n, -1, dtype=np.int64)
    out_p = np.empty((n, 3))
    out_n = np.empty((n, 3))
    out_s = np.zeros(n)                             # 0: not a conglomerate (read the particle)
    out_m = np.zeros(n, dtype=np.bool_)
    buf = np.empty(n, dtype=np.int64)
    valid = np.empty(n, dtype=np.int64)
    g = 0
    for i in range(n):
        if not alive[i]:
            continue
        kv = 0
        best = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        radius = start_factor * r11 * sizes[i]
        while True:
            if kv > 0 and radius > growth * diameter:
                break
            k = _gather(pos[i, 0], pos[i, 1], pos[i, 2], radius, pos, alive, cells, start,
                        order, h, mask, buf)
            if k < min_members:
                break
            dev, mx, my, mz = _deviation(buf, k, nrm, w)
            if dev >= threshold:
                break
            ok, cx, cy, cz, nx, ny, nz, rad = _evaluate(buf, k, radius, mx, my, mz, geo, cfg,
                                                        scratch, group, out_p, out_s[:g],
                                                        rad_max)
            if not ok:
                break
            kv = k
            for t in range(k):
                valid[t] = buf[t]
            best = (cx, cy, cz, nx, ny, nz, rad)
            radius *= growth
        if kv <= 1:
            alive[i] = False
            group[i] = g
            out_p[g] = pos[i]
            out_n[g] = nrm[i]
            g += 1
            continue
        for t in range(kv):
            j = valid[t]
            alive[j] = False
            group[j] = g
        out_p[g, 0] = best[0]
        out_p[g, 1] = best[1]
        out_p[g, 2] = best[2]
        out_n[g, 0] = best[3]
        out_n[g, 1] = best[4]
        out_n[g, 2] = best[5]
        out_s[g] = 2.0 * best[6] / r11
        out_m[g] = True
        rad_max = max(rad_max, best[6])
        g += 1
    dead = np.zeros(g, dtype=np.bool_)
    if absorb:
        dead, rad_max = _absorb(nrm, w, geo, cfg, scratch, threshold, group, out_p[:g],
                                out_n[:g], out_s[:g], out_m[:g], g, rad_max, buf)
    # compact: drop the emptied slots, renumber the groups
    new_id = np.full(g, -1, dtype=np.int64)
    G = 0
    for c in range(g):
        if not dead[c]:
            new_id[c] = G
            G += 1
    p_out = np.empty((G, 3))
    n_out = np.empty((G, 3))
    s_out = np.zeros(G)
    m_out = np.zeros(G, dtype=np.bool_)
    for c in range(g):
        if not dead[c]:
            p_out[new_id[c]] = out_p[c]
            n_out[new_id[c]] = out_n[c]
            s_out[new_id[c]] = out_s[c]
            m_out[new_id[c]] = out_m[c]
    for j in range(n):
        group[j] = new_id[group[j]]
        if not m_out[group[j]]:
            s_out[group[j]] = sizes[j]
    return group, p_out, n_out, s_out, m_out


def _footprint_table(owner: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of footprint points by current particle: (start (n+1,), order (M,))."""
    order = np.argsort(owner, kind="stable").astype(np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(owner, minlength=n), out=start[1:])
    return start, order
