"""Heterogeneous particle generation: merge flat regions into larger particles (thesis §7.1).

One pass over the current particle list, in order:

- Every particle starts UNMARKED; a particle is considered only while still UNMARKED.
- For particle i, gather the UNMARKED particles within R = 1.5 x r(s_i, s_i) of it and
  the standard deviation of their normals. If it is at or above the threshold, or i has
  only itself as neighbour, i goes unchanged to the future list.
- Otherwise R grows by 1.25 while the deviation stays below the threshold; the last
  collection that satisfied it is marked SAME and replaced in the future list by one
  conglomerate particle with radius R (the last valid radius) and the mean normal.

Passes repeat on the future list until one changes nothing. The result keeps the
system's ``scale``.

Choices where the thesis is silent (documented, named arguments):
- The deviation is sqrt(sum w |n_j - m|^2 / sum w) with m = sum w n_j / sum w and
  weights w = s_j^2 (disc areas; the thesis' plain mean for equal sizes): a large particle
  counts as the small ones it was made of (§5.3.2).
- The conglomerate sits at the weighted mean of the SAME positions. The thesis gives it
  the last valid R. Taken literally that overlaps: the next particle just outside the
  ball grows its own ball, whose disc covers half the first one, and settling then
  pushes the crowded discs off the surface. So by default the radius is also capped
  so the disc area equals the sum of the members' (sqrt(sum rad_j^2), §5.3.2: "the
  number of smaller particles which can cover a larger particle is equal to the area
  of the large particle divided by the area of the small particle"); for a full ball
  that is 0.95 R, for the leftovers at a region's edge less. ``radius="thesis"`` keeps
  the literal rule. Either way the radius is never more than the collection's extent
  (max |p_j - c| + rad_j), so a region that never stops being flat (a plane) is not
  covered by a particle larger than itself.
- Only UNMARKED particles take part in a collection (a particle is merged once).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .errors import ValidationError
try:
    from .physics.neighbors import build_cell_table as _build_table, cell_bucket as _bucket
except ImportError:  # before neighbors.py exported its cell table
    from .physics.neighbors import _bucket, _build_table
from .system import R11, ParticleSystem


@njit(cache=True)
def _gather(i, radius, pos, alive, cells, start, order, h, mask, buf):
    """Write into buf the alive particles within ``radius`` of particle i; return count."""
    span = np.int64(np.ceil(radius / h))
    cx, cy, cz = cells[i, 0], cells[i, 1], cells[i, 2]
    r2 = radius * radius
    k = 0
    for dx in range(-span, span + 1):
        for dy in range(-span, span + 1):
            for dz in range(-span, span + 1):
                qx, qy, qz = cx + dx, cy + dy, cz + dz
                b = _bucket(qx, qy, qz, mask)
                for t in range(start[b], start[b + 1]):
                    j = order[t]
                    if not alive[j]:
                        continue
                    if cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    ex = pos[j, 0] - pos[i, 0]
                    ey = pos[j, 1] - pos[i, 1]
                    ez = pos[j, 2] - pos[i, 2]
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
def _pass(pos, nrm, sizes, threshold, start_factor, growth, r11, max_size, diameter,
          area_radius):
    """One §7.1 pass. Returns (group (N,) int64 id of each particle's future particle,
    new positions (G,3), normals (G,3), sizes (G,), merged (G,) bool)."""
    n = pos.shape[0]
    smin = sizes.min()
    h = start_factor * r11 * smin
    nb = 16
    while nb < 2 * n:
        nb *= 2
    cells, start, order = _build_table(pos, h, nb)
    mask = np.int64(nb - 1)
    w = sizes * sizes
    alive = np.ones(n, dtype=np.bool_)              # UNMARKED
    group = np.full(n, -1, dtype=np.int64)
    out_p = np.empty((n, 3))
    out_n = np.empty((n, 3))
    out_s = np.empty(n)
    out_m = np.zeros(n, dtype=np.bool_)
    buf = np.empty(n, dtype=np.int64)
    valid = np.empty(n, dtype=np.int64)
    g = 0
    for i in range(n):
        if not alive[i]:
            continue
        radius = start_factor * r11 * sizes[i]
        k = _gather(i, radius, pos, alive, cells, start, order, h, mask, buf)
        dev, mx, my, mz = _deviation(buf, k, nrm, w)
        too_big = max_size > 0 and 2.0 * radius / r11 > max_size
        if k <= 1 or dev >= threshold or too_big:
            alive[i] = False
            group[i] = g
            out_p[g] = pos[i]
            out_n[g] = nrm[i]
            out_s[g] = sizes[i]
            g += 1
            continue
        kv = k
        for t in range(k):
            valid[t] = buf[t]
        rv = radius
        vx, vy, vz = mx, my, mz
        while True:
            if rv > diameter or (max_size > 0 and 2.0 * rv * growth / r11 > max_size):
                break
            radius = rv * growth
            k = _gather(i, radius, pos, alive, cells, start, order, h, mask, buf)
            dev, mx, my, mz = _deviation(buf, k, nrm, w)
            if dev >= threshold:
                break
            kv = k
            for t in range(k):
                valid[t] = buf[t]
            rv = radius
            vx, vy, vz = mx, my, mz
        # conglomerate: weighted mean position, mean normal, last valid radius
        cxp = 0.0
        cyp = 0.0
        czp = 0.0
        sw = 0.0
        for t in range(kv):
            j = valid[t]
            cxp += w[j] * pos[j, 0]
            cyp += w[j] * pos[j, 1]
            czp += w[j] * pos[j, 2]
            sw += w[j]
            alive[j] = False
            group[j] = g
        cxp /= sw
        cyp /= sw
        czp /= sw
        extent = 0.0
        for t in range(kv):
            j = valid[t]
            d = np.sqrt((pos[j, 0] - cxp) ** 2 + (pos[j, 1] - cyp) ** 2
                        + (pos[j, 2] - czp) ** 2) + 0.5 * r11 * sizes[j]
            extent = max(extent, d)
        if area_radius:
            # disc area conserved: pi rad^2 = sum of the members' pi rad_j^2
            sa = 0.0
            for t in range(kv):
                sa += sizes[valid[t]] ** 2
            rad = min(rv, extent, 0.5 * r11 * np.sqrt(sa))
        else:
            rad = min(rv, extent)
        nn = np.sqrt(vx * vx + vy * vy + vz * vz)
        out_p[g, 0] = cxp
        out_p[g, 1] = cyp
        out_p[g, 2] = czp
        out_n[g, 0] = vx / nn
        out_n[g, 1] = vy / nn
        out_n[g, 2] = vz / nn
        out_s[g] = 2.0 * rad / r11
        out_m[g] = True
        g += 1
    return group, out_p[:g].copy(), out_n[:g].copy(), out_s[:g].copy(), out_m[:g].copy()


def heterogenize_pass(system: ParticleSystem, threshold: float, *, start: float = 1.5,
                      growth: float = 1.25, max_size: float | None = None,
                      radius: str = "area") -> tuple[ParticleSystem, np.ndarray]:
    """One pass of §7.1 (see the module docstring).

    Args:
        system: any ParticleSystem (not edited).
        threshold: allowed standard deviation of the normals (the thesis used 0.1-0.25).
        start: first search radius as a multiple of r(s_i, s_i) (thesis: 1.5).
        growth: factor the radius grows by while the region is flat (thesis: 1.25).
        max_size: no conglomerate grows beyond this size (None: unbounded).
        radius: ``"area"`` (default) caps the conglomerate's radius so its disc area is the
            sum of its members' (§5.3.2: a large particle is a conglomeration of small
            ones); ``"thesis"`` gives it the last valid search radius as §7.1 says.

    Returns:
        (the future system, group (N,) int64: index of the future particle that each
        input particle became or joined).
    """
    threshold, start, growth, max_size = _check(threshold, start, growth, max_size)
    if radius not in ("area", "thesis"):
        raise ValidationError(f"heterogenize: radius must be 'area' or 'thesis', got {radius!r}")
    if system.n == 0:
        return system.copy(), np.zeros(0, dtype=np.int64)
    span = system.positions.max(axis=0) - system.positions.min(axis=0)
    diameter = float(np.linalg.norm(span)) + float(system.radii.max()) * 2.0
    group, p, n, s, merged = _pass(system.positions, system.normals, system.sizes,
                                   threshold, start, growth, R11, max_size or 0.0, diameter,
                                   radius == "area")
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
                         oriented=ori, selected=sel, scale=system.scale)
    return out, group


def heterogenize(system: ParticleSystem, threshold: float, *, start: float = 1.5,
                 growth: float = 1.25, max_size: float | None = None, radius: str = "area",
                 max_passes: int = 100,
                 progress: Callable[[str, int, int], None] | None = None) -> ParticleSystem:
    """Merge flat regions into larger particles until a pass changes nothing (§7.1).

    Works on any ParticleSystem (homogeneous or not); the input is not edited.

    Args:
        system: the particles.
        threshold: allowed standard deviation of the normals in a merged region,
            sqrt(1 - |mean normal|^2) in [0, 1) (thesis: 0.1, 0.15, 0.25).
        start: first search radius as a multiple of r(s_i, s_i) (thesis: 1.5).
        growth: factor the radius grows by while the region is flat (thesis: 1.25).
        max_size: cap on the size of a conglomerate (None: unbounded).
        radius: ``"area"`` or ``"thesis"``, see :func:`heterogenize_pass`.
        max_passes: stop after this many passes even if the last one changed something.
        progress: progress(stage, done, total) called after each pass.

    Returns:
        A new ParticleSystem with the same ``scale``.
    """
    if not isinstance(system, ParticleSystem):
        raise ValidationError(f"heterogenize needs a ParticleSystem, got {type(system).__name__}")
    if isinstance(max_passes, bool) or int(max_passes) != max_passes or max_passes < 1:
        raise ValidationError(f"max_passes must be an integer >= 1, got {max_passes!r}")
    _check(threshold, start, growth, max_size)
    cur = system
    for k in range(int(max_passes)):
        nxt, _ = heterogenize_pass(cur, threshold, start=start, growth=growth,
                                   max_size=max_size, radius=radius)
        if progress is not None:
            progress("heterogeneous pass", k + 1, int(max_passes))
        changed = nxt.n != cur.n
        cur = nxt
        if not changed:
            break
    return cur if cur is not system else system.copy()


def _check(threshold, start, growth, max_size):
    for name, v, lo in (("threshold", threshold, 0.0), ("start", start, 0.0),
                        ("growth", growth, 1.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
                or not np.isfinite(v) or v <= lo:
            raise ValidationError(f"heterogenize: {name} must be a finite number > {lo:g}, "
                                  f"got {v!r}")
    if max_size is not None and (not np.isfinite(max_size) or max_size <= 0):
        raise ValidationError(f"heterogenize: max_size must be > 0 or None, got {max_size!r}")
    return float(threshold), float(start), float(growth), (None if max_size is None
                                                           else float(max_size))
