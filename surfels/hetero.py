"""Heterogeneous particle generation: merge flat regions into larger particles (thesis §7.1).

One pass over the current particle list, in order:

- Every particle starts UNMARKED; a particle is considered only while still UNMARKED.
- For particle i, gather the UNMARKED particles within R = 1.5 x r(s_i, s_i) of it and
  the standard deviation of their normals. If it is at or above the threshold, or i has
  only itself as neighbour, i goes unchanged to the future list.
- Otherwise R grows by 1.25 while the deviation stays below the threshold; the last
  collection that satisfied it is marked SAME and replaced in the future list by one
  conglomerate particle with the mean normal.

Passes repeat on the future list until one changes nothing. The result keeps the
system's ``scale``.

Coverage is the invariant of the merge (issue 16). Every particle stands for a
*footprint*: the input particles it was made of (an input particle's footprint is its own
position). A collection is valid only if, besides the std-dev test, its conglomerate
disc covers the footprints of all its members:

- laterally: every footprint point within ``cover`` x rad of the disc's centre (the 3-D
  distance, so it stays true if the disc tilts);
- off the plane: every footprint point within ``flatness`` x r(1,1) of the plane, where
  r(1,1) is the natural spacing of the input's smallest particle, and the centre within
  it of the tangent plane of its nearest footprint point. This bounds the disc's
  sagitta over the surface it replaces, so the size follows the local curvature;
- sizes stay graded: the conglomerate is at most ``max_ratio`` times the size of every
  particle that would touch it (centre distance < 1.3 (rad_a + rad_b));
- a collection needs ``min_members`` (3) particles: two points fix no plane.

After each pass a particle left alone (all its neighbours taken) joins the touching
conglomerate nearest to it if the grown disc passes the same tests (``absorb``).
:class:`Rules` holds these switches; ``Rules.thesis()`` is §7.1 as written. The
README's "Sampling volumes and meshes" gives each default with its reason and the
figures on real data.

Choices where the thesis is silent (documented, named arguments):

- The deviation is sqrt(sum w |n_j - m|^2 / sum w) with m = sum w n_j / sum w and
  weights w = s_j^2 (disc areas; the thesis' plain mean for equal sizes): a large particle
  counts as the small ones it was made of (§5.3.2).
- The centre (``centre="surface"``) is on the surface: the footprint's area-weighted
  mean c, moved along the mean normal m to h0 of the least-squares fit
  h = h0 + kappa rho^2 of the footprint's heights h over the plane (c, m) against
  their squared lateral distance rho^2. On a curved surface the mean lies inside it (by
  about half the sagitta); ``centre="mean"`` keeps the members' weighted mean.
- The thesis gives the conglomerate the last valid search radius R. Taken literally
  (``radius="thesis"``) that overlaps: the next particle just outside the ball grows
  its own ball, whose disc covers half the first one, and settling pushes the crowded
  discs off the surface. By default (``radius="area"``) the radius is capped so the disc
  area equals the sum of the members' (sqrt(sum rad_j^2), §5.3.2: "the number of
  smaller particles which can cover a larger particle is equal to the area of the large
  particle divided by the area of the small particle"); for a full ball that is 0.95 R,
  which with ``cover`` = 1.16 still reaches the ball's rim. Either way the radius is
  never more than the collection's extent (max |p_j - c| + rad_j).
- Only UNMARKED particles take part in a collection (a particle is merged once per pass).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from .errors import ValidationError
from .physics.neighbors import build_cell_table as _build_table, cell_bucket as _bucket
from .physics.simulation import settle
from .system import R11, ParticleSystem, normalize_scale

COVER = 1.16
"""A conglomerate's disc must reach every footprint point within this many radii."""
FLATNESS = 0.35
"""... and every footprint point must lie within this x r(1,1) of the disc's plane."""
MAX_RATIO = 3.0
"""Largest size ratio between a conglomerate and a particle touching it."""
TOUCH = 1.3
"""Two particles touch when their centres are closer than this x (rad_a + rad_b)."""
_RADIUS_MODES = {"thesis": 0, "area": 1, "touch": 2}


@njit(cache=True)
def _gather(px, py, pz, radius, pos, use, cells, start, order, h, mask, buf):
    """Write into buf the particles j with use[j] within ``radius`` of (px, py, pz)."""
    span = np.int64(np.ceil(radius / h))
    cx = np.int64(np.floor(px / h))
    cy = np.int64(np.floor(py / h))
    cz = np.int64(np.floor(pz / h))
    r2 = radius * radius
    k = 0
    for dx in range(-span, span + 1):
        for dy in range(-span, span + 1):
            for dz in range(-span, span + 1):
                qx, qy, qz = cx + dx, cy + dy, cz + dz
                b = _bucket(qx, qy, qz, mask)
                for t in range(start[b], start[b + 1]):
                    j = order[t]
                    if not use[j]:
                        continue
                    if cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    ex = pos[j, 0] - px
                    ey = pos[j, 1] - py
                    ez = pos[j, 2] - pz
                    if ex * ex + ey * ey + ez * ez < r2:
                        buf[k] = j
                        k += 1
    return k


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


@dataclass(frozen=True)
class Rules:
    """How a collection may merge (module docstring); every field has a thesis value.

    Attributes:
        start: first search radius as a multiple of r(s_i, s_i) (thesis: 1.5).
        growth: factor the radius grows by while the region is flat (thesis: 1.25).
        max_size: cap on the size of a conglomerate (None: unbounded, the thesis).
        radius: ``"area"`` (default): the disc's area is the sum of its members'
            (§5.3.2); ``"touch"``: the gap to the nearest particle around (it rests
            touching it); ``"thesis"``: the last valid search radius (§7.1). All are
            capped by the search radius and the collection's extent.
        centre: ``"surface"`` (default) on the surface the footprint samples, ``"mean"``
            at the weighted mean (thesis).
        cover: every footprint point within cover x rad of the centre along the plane
            (``np.inf``: no test, the thesis).
        flatness: ... and within flatness x r(1,1) of the plane, and the centre within it
            of the tangent plane of its nearest footprint point (``np.inf``: no test).
        max_ratio: largest size ratio between a conglomerate and a touching particle
            (None: no grading, the thesis).
        overlap: with ``radius="touch"``, how far (in the neighbour's radii) the disc may
            reach into its nearest neighbour.
        min_members: fewest particles a collection needs (thesis: 2, any neighbour; two
            points do not fix a plane, and their midpoint disc overlaps the particles
            beside them).
        absorb: after each pass, a particle left alone (every neighbour taken) joins the
            touching conglomerate nearest to it if the grown one passes every test
            (False: the thesis, it stays alone for good).
    """

    start: float = 1.5
    growth: float = 1.25
    max_size: float | None = None
    radius: str = "area"
    centre: str = "surface"
    cover: float = COVER
    flatness: float = FLATNESS
    max_ratio: float | None = MAX_RATIO
    overlap: float = 0.0
    min_members: int = 3
    absorb: bool = True

    def __post_init__(self):
        for name, lo in (("start", 0.0), ("growth", 1.0)):
            v = getattr(self, name)
            if not _is_number(v) or not np.isfinite(v) or v <= lo:
                raise ValidationError(f"heterogenize: {name} must be a finite number > {lo:g}, "
                                      f"got {v!r}")
        for name in ("cover", "flatness"):
            v = getattr(self, name)
            if not _is_number(v) or np.isnan(v) or v <= 0:
                raise ValidationError(f"heterogenize: {name} must be a number > 0 (inf: no "
                                      f"test), got {v!r}")
        if self.max_size is not None and (not _is_number(self.max_size)
                                          or not np.isfinite(self.max_size)
                                          or self.max_size <= 0):
            raise ValidationError(f"heterogenize: max_size must be > 0 or None, "
                                  f"got {self.max_size!r}")
        if self.max_ratio is not None and (not _is_number(self.max_ratio)
                                           or not np.isfinite(self.max_ratio)
                                           or self.max_ratio < 1):
            raise ValidationError(f"heterogenize: max_ratio must be >= 1 or None, "
                                  f"got {self.max_ratio!r}")
        if not _is_number(self.overlap) or not 0 <= self.overlap <= 1:
            raise ValidationError(f"heterogenize: overlap must be in [0, 1], got {self.overlap!r}")
        if isinstance(self.min_members, bool) or not isinstance(self.min_members, (int, np.integer)) \
                or self.min_members < 2:
            raise ValidationError(f"heterogenize: min_members must be an integer >= 2, "
                                  f"got {self.min_members!r}")
        if self.radius not in _RADIUS_MODES:
            raise ValidationError(f"heterogenize: radius must be one of "
                                  f"{', '.join(_RADIUS_MODES)}, got {self.radius!r}")
        if self.centre not in ("surface", "mean"):
            raise ValidationError(f"heterogenize: centre must be 'surface' or 'mean', "
                                  f"got {self.centre!r}")

    @classmethod
    def thesis(cls) -> "Rules":
        """§7.1 as written: no coverage, flatness or grading test, the search radius, the mean."""
        return cls(radius="thesis", centre="mean", cover=np.inf, flatness=np.inf,
                   max_ratio=None, min_members=2, absorb=False)


@dataclass(frozen=True)
class Footprint:
    """The input particles each current particle stands for (model units of the input).

    Attributes:
        points: (M, 3) positions. normals: (M, 3) unit normals. weights: (M,) areas (s^2).
        owner: (M,) int64 index of the current particle each point belongs to.
        unit: r(1,1) of the smallest input particle (the flatness unit).
    """

    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    owner: np.ndarray
    unit: float

    @classmethod
    def of(cls, system: ParticleSystem) -> "Footprint":
        """Each particle of ``system`` is its own footprint."""
        return cls(system.positions.copy(), system.normals.copy(), system.sizes ** 2,
                   np.arange(system.n, dtype=np.int64),
                   R11 * float(system.sizes.min()) if system.n else R11)

    def regrouped(self, group: np.ndarray) -> "Footprint":
        """The footprint after a pass that sent particle i to ``group[i]``."""
        return Footprint(self.points, self.normals, self.weights, group[self.owner], self.unit)


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.number))


def _check_threshold(threshold) -> float:
    if not _is_number(threshold) or not np.isfinite(threshold) or threshold <= 0:
        raise ValidationError(f"heterogenize: threshold must be a finite number > 0, "
                              f"got {threshold!r}")
    return float(threshold)


def heterogenize_pass(system: ParticleSystem, threshold: float, rules: Rules | None = None,
                      footprint: Footprint | None = None
                      ) -> tuple[ParticleSystem, np.ndarray]:
    """One pass of §7.1 with the coverage invariant (see the module docstring).

    Args:
        system: any ParticleSystem (not edited).
        threshold: allowed standard deviation of the normals (the thesis used 0.1-0.25).
        rules: the merge rules (None: ``Rules()``).
        footprint: what each particle of ``system`` stands for (None: itself).

    Returns:
        (the future system, group (N,) int64: index of the future particle that each
        input particle became or joined).
    """
    threshold = _check_threshold(threshold)
    rules = Rules() if rules is None else rules
    if system.n == 0:
        return system.copy(), np.zeros(0, dtype=np.int64)
    fp = Footprint.of(system) if footprint is None else footprint
    if len(fp.owner) and (fp.owner.min() < 0 or fp.owner.max() >= system.n):
        raise ValidationError("heterogenize: footprint owners must index the system's particles")
    fstart, forder = _footprint_table(fp.owner, system.n)
    tol = rules.flatness * fp.unit if np.isfinite(rules.flatness) else np.inf
    span = system.positions.max(axis=0) - system.positions.min(axis=0)
    diameter = float(np.linalg.norm(span)) + float(system.radii.max()) * 2.0
    cfg = (R11, float(rules.max_size or 0.0), _RADIUS_MODES[rules.radius],
           rules.centre == "surface", float(rules.cover), float(tol),
           float(rules.max_ratio or 0.0), TOUCH, float(rules.overlap))
    group, p, n, s, merged = _pass(
        system.positions, system.normals, system.sizes,
        np.ascontiguousarray(fp.points, dtype=np.float64),
        np.ascontiguousarray(fp.normals, dtype=np.float64),
        np.ascontiguousarray(fp.weights, dtype=np.float64), fstart, forder, threshold,
        float(rules.start), float(rules.growth), diameter, cfg, int(rules.min_members),
        bool(rules.absorb))
    # flags: a single particle keeps its own; a conglomerate is active and oriented if
    # any of its members was, and selected only if all were
    first = np.full(len(s), -1, dtype=np.int64)
    first[group[::-1]] = np.arange(system.n)[::-1]
    act = np.zeros(len(s), dtype=bool)
    ori = np.zeros(len(s), dtype=bool)
    sel = np.ones(len(s), dtype=bool)
    np.logical_or.at(act, group, system.active)
    np.logical_or.at(ori, group, system.oriented)
    np.logical_and.at(sel, group, system.selected)
    vel = np.where(merged[:, None], 0.0, system.velocities[first])
    nvel = np.where(merged[:, None], 0.0, system.normal_velocities[first])
    out = ParticleSystem(p, n, s, velocities=vel, normal_velocities=nvel, active=act,
                         oriented=ori, selected=sel, scale=system.scale,
                         **merged_looks(system, group, len(s),
                                        np.bincount(fp.owner, weights=fp.weights,
                                                    minlength=system.n)))
    return out, group


def merged_looks(system: ParticleSystem, group: np.ndarray, n_out: int,
                 weights: np.ndarray) -> dict:
    """Colors and attributes of merged particles: the ``weights``-weighted mean of their
    members' (the members' areas: a conglomerate's look is its footprint's area-weighted
    mean colour, and a label becomes the mean label, a fraction between labels).

    Args:
        system: the input particles (N).
        group: (N,) int64 output particle of each input particle.
        n_out: number of output particles.
        weights: (N,) >= 0 area each input particle stands for.

    Returns:
        ``colors`` and ``attributes`` keyword arguments of ``ParticleSystem`` (N_out rows).
    """
    if not system.has_looks:
        return {}
    total = np.bincount(group, weights=weights, minlength=n_out)
    total = np.where(total > 0, total, 1.0)

    def mean(v):
        return np.bincount(group, weights=weights * v, minlength=n_out) / total

    out = {"attributes": {k: mean(v) for k, v in system.attributes.items()}}
    if system.colors is not None:
        out["colors"] = np.clip(np.stack([mean(c) for c in system.colors.T], axis=1), 0.0, 1.0)
    return out


def heterogenize_groups(system: ParticleSystem, threshold: float, *, max_passes: int = 100,
                        progress: Callable[[str, int, int], None] | None = None,
                        **rules) -> tuple[ParticleSystem, np.ndarray]:
    """:func:`heterogenize`, also returning owner (N,) int64: the output particle each
    input particle ended in (so input particle i lies on output disc owner[i])."""
    if not isinstance(system, ParticleSystem):
        raise ValidationError(f"heterogenize needs a ParticleSystem, got {type(system).__name__}")
    if isinstance(max_passes, bool) or int(max_passes) != max_passes or max_passes < 1:
        raise ValidationError(f"max_passes must be an integer >= 1, got {max_passes!r}")
    threshold = _check_threshold(threshold)
    rules = Rules(**rules)
    fp = Footprint.of(system)
    if system.n == 0:
        return system.copy(), fp.owner
    cur = system
    for k in range(int(max_passes)):
        nxt, group = heterogenize_pass(cur, threshold, rules, fp)
        fp = fp.regrouped(group)
        if progress is not None:
            progress("heterogeneous pass", k + 1, int(max_passes))
        changed = nxt.n != cur.n
        cur = nxt
        if not changed:
            break
    return (cur if cur is not system else system.copy()), fp.owner


def heterogenize(system: ParticleSystem, threshold: float, *, max_passes: int = 100,
                 progress: Callable[[str, int, int], None] | None = None,
                 **rules) -> ParticleSystem:
    """Merge flat regions into larger particles until a pass changes nothing (§7.1).

    Works on any ParticleSystem (homogeneous or not); the input is not edited. Every
    conglomerate covers the input particles it replaces (module docstring).

    Args:
        system: the particles.
        threshold: allowed standard deviation of the normals in a merged region,
            sqrt(1 - |mean normal|^2) in [0, 1) (thesis: 0.1, 0.15, 0.25).
        max_passes: stop after this many passes even if the last one changed something.
        progress: progress(stage, done, total) called after each pass.
        **rules: the fields of :class:`Rules` (start, growth, max_size, radius, centre,
            cover, flatness, max_ratio, overlap); ``**dataclasses.asdict(Rules.thesis())`` is §7.1
            as written.

    Returns:
        A new ParticleSystem with the same ``scale``.
    """
    return heterogenize_groups(system, threshold, max_passes=max_passes, progress=progress,
                               **rules)[0]


def heterogeneous_stage(system: ParticleSystem, threshold: float, iterations: int, *,
                        params=None, progress: Callable[[str, int, int], None] | None = None,
                        constraint: Callable | None = None, keep_coverage: bool = True,
                        **rules) -> ParticleSystem:
    """The heterogeneous half of sampling (§7.0 step 4, §7.1): merge, then settle.

    ``system`` (the settled homogeneous particles) is merged by :func:`heterogenize`,
    rescaled so the smallest size is 1 and settled ``iterations`` steps. With
    ``keep_coverage`` the settling runs under a
    :class:`~surfels.coverage.CoverageConstraint`: every disc stays where it covers the
    input particles it stands for, so settling opens no gap (issue 16); the physics
    moves the particles within that slack.

    Args:
        system: the homogeneous particles (not edited).
        threshold: the normal std-dev threshold of §7.1.
        iterations: settling steps after the merge.
        params: physics constants.
        progress: progress(stage, done, total).
        constraint: a surface hook (iso-surface or mesh) run before the coverage hook.
        keep_coverage: hold the coverage while settling (False: free, the thesis).
        **rules: :class:`Rules` fields.

    Returns:
        The heterogeneous ParticleSystem (smallest size 1).
    """
    from .coverage import CoverageConstraint

    het, owner = heterogenize_groups(system, threshold, progress=progress, **rules)
    normalize_scale(het)
    hooks = [] if constraint is None else [constraint]
    keep = None
    if keep_coverage and iterations and het.n:
        keep = CoverageConstraint(het, system.positions * system.scale, owner,
                                  R11 * float(system.sizes.min()) * float(system.scale),
                                  normals=system.normals)
        hooks.append(keep)
    settle(het, iterations, params, progress, stage="settle (hetero)", constraint=hooks)
    if keep is not None:
        keep.apply(het)            # the hooks ran before each step: undo the last one's excess
    return het


def touching_size_ratio(system: ParticleSystem, touch: float = TOUCH) -> float:
    """Largest size ratio between two touching particles (centres closer than
    touch x (rad_a + rad_b)); 1 for fewer than two particles or no touching pair."""
    from .physics.neighbors import neighbor_pairs

    if system.n < 2:
        return 1.0
    pairs = neighbor_pairs(system.positions, system.sizes, touch)   # d < touch r(s_a, s_b)
    if len(pairs) == 0:
        return 1.0
    a, b = system.sizes[pairs[:, 0]], system.sizes[pairs[:, 1]]
    return float(np.max(np.maximum(a, b) / np.minimum(a, b)))
