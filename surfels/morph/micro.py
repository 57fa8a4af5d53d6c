"""Interpolation (thesis §4.2.4-4.2.6): morph forces, particle birth and death.

Morph forces (EQ 2-4): for every pair, dc = (destination set center - source set
center), dn = (destination mean normal - source mean normal), ds = (destination sweep -
source sweep), scaled by eps. EQ 3 moves every source particle of the set by eps dc per
iteration; we realise it as an external force F = (beta / dt) eps dc, whose steady drift
under the damped integrator is exactly eps dc per step, so the ordinary physics step
(pair forces + integration) runs on top and surface properties show during the morph.
Normals alike (EQ 4); sweep lines are pair state, s <- |s + eps ds| (EQ 2).

Birth (§4.2.5): a pair whose source partition has an empty wedge i while its destination
wedge i holds a destination particle in no pair grows a source particle: the source sweep
line rotated into the middle of wedge i, scaled by the natural spacing, from the set's
center gives P; S = source particles within 2.2 rad of P; the new particle sits at the
mean of S with the mean normal of S, moved sigma x rad along it (sigma of EQ 5), refused
when sigma > 0.7 or when a particle is already closer than the clearance. It forms a new
pair with that destination particle.

Death (§4.2.6): an orphaned or unmatched source particle with 3 or more particles within
0.4 rad is removed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ValidationError
from ..physics.neighbors import neighbor_pairs
from ..system import R11
from .correspond import _partition, csr_from_pairs, full_neighbors
from .passes import facing_away_candidates, same_sheet_pairs, source_sets, sweeps
from .graph import set_means  # noqa: F401  (set_means re-exported: surfels.morph.micro.set_means)


@njit(cache=True)
def _pair_forces(pair_of, cnt, dc, dn, eps, gain, gain_n, max_step):
    """The capped EQ 3 step force and the EQ 4 normal force of every paired particle,
    and |dc| per pair (nan for empty sets): (f (N, 3), g (N, 3), residual (P,)).

    The float operations are numpy's of the vectorised form, in its order (a row norm
    is sqrt((x0^2 + x1^2) + x2^2), as np.linalg.norm sums three), so the forces are the
    same bits.
    """
    n = pair_of.shape[0]
    p = dc.shape[0]
    resid = np.empty(p)
    for q in range(p):
        resid[q] = math.sqrt(dc[q, 0] * dc[q, 0] + dc[q, 1] * dc[q, 1] + dc[q, 2] * dc[q, 2])
        if cnt[q] == 0:
            resid[q] = np.nan
    f = np.zeros((n, 3))
    g = np.zeros((n, 3))
    for i in range(n):
        k = pair_of[i]
        if k < 0:
            continue
        s0 = eps * dc[k, 0]
        s1 = eps * dc[k, 1]
        s2 = eps * dc[k, 2]
        ln = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        cap = max_step[i]
        if ln > cap:
            c = cap / ln
            s0 *= c
            s1 *= c
            s2 *= c
        f[i, 0] = gain * s0
        f[i, 1] = gain * s1
        f[i, 2] = gain * s2
        for a in range(3):
            g[i, a] = gain_n * dn[k, a]
    return f, g, resid


def morph_forces(positions, normals, sizes, pair_of, dst_center, dst_normal, eps,
                 gain, max_step, eps_normal=None):
    """Vectorised EQ 2-4 forces for one iteration.

    Args:
        positions, normals: (N, 3) source state.
        sizes: (N,) source sizes.
        pair_of: (N,) pair of each source particle (-1: none, no force).
        dst_center, dst_normal: (P, 3) destination set means (normals unit).
        eps: the morph coefficient.
        gain: force per unit of per-iteration displacement (beta / dt).
        max_step: (N,) largest morph displacement per iteration.
        eps_normal: eps of the normal forces (default min(eps, 1): a normal turned by
            more than its remaining angle per iteration would overshoot and flip).

    Returns:
        f_pos (N, 3), f_normal (N, 3), residual (P,) |dc| per pair (nan for empty sets),
        src_center (P, 3), src_normal (P, 3).
    """
    if eps_normal is None:
        eps_normal = min(eps, 1.0)
    n_sets = dst_center.shape[0]
    pair_of = np.ascontiguousarray(pair_of, dtype=np.int64)
    cnt, src_c, src_n = source_sets(pair_of, positions, normals, n_sets)
    dc = dst_center - src_c
    dn = dst_normal - src_n
    f, g, resid = _pair_forces(pair_of, cnt, dc, dn, float(eps), float(gain),
                               float(gain * eps_normal),
                               np.ascontiguousarray(max_step, dtype=np.float64))
    # a particle facing away from its set's destination normal: EQ 4's linear blend has
    # no tangent part at 180 degrees (the normal would never turn) and little near it;
    # turn it along the great circle by eps of the angle instead (beyond the thesis)
    # (the exact test, numpy's, on the few a compiled pass finds near or below 0)
    rows = facing_away_candidates(pair_of, normals, dst_normal)
    if rows.size:
        nt = dst_normal[pair_of[rows]]
        ni = normals[rows]
        cos = np.einsum("ij,ij->i", ni, nt)
        away = cos < 0.0
        if away.any():
            ni, nt, cos, rows = ni[away], nt[away], cos[away], rows[away]
            t = nt - cos[:, None] * ni
            tl = np.linalg.norm(t, axis=1)
            flat = tl < 1e-6
            if flat.any():  # exactly opposite: any tangent direction will do
                ax = np.eye(3)[np.argmin(np.abs(ni[flat]), axis=1)]
                t[flat] = np.cross(ni[flat], ax)
                tl[flat] = np.linalg.norm(t[flat], axis=1)
            ang = np.arccos(np.clip(cos, -1.0, 1.0))
            g[rows] = gain * eps_normal * (ang / tl)[:, None] * t
    return f, g, resid, src_c, src_n


def update_sweeps(src_sweep, dst_sweep, src_normal, eps):
    """EQ 2: s <- |s + eps (s_dst - s)|, kept in the plane of the source set (one
    compiled pass, ``passes.sweeps``: numpy's float operations in its order)."""
    return sweeps(src_sweep, dst_sweep, src_normal, eps)


@njit(cache=True)
def _birth_kernel(sp, sn, ssz, s_head, s_next, soff, snbr, woff, wnbr,
                  dp, dn, dsz, d_head, d_next, doff, dnbr, dst_pair,
                  src_sweep, dst_sweep, may_grow, nw, search_rad, sigma_max, clearance_r, link_r, min_links, max_births):
    """One birth pass over the pairs (§4.2.5). Returns arrays of births.

    soff/snbr: source neighbors for partitions; woff/wnbr: wider source neighbors for
    the S search and the clearance test.
    """
    npairs = s_head.shape[0]
    ns = sp.shape[0]
    nd = dp.shape[0]
    out_pos = np.zeros((max_births, 3))
    out_nrm = np.zeros((max_births, 3))
    out_size = np.zeros(max_births)
    out_parent = np.zeros(max_births, dtype=np.int64)
    out_dst = np.zeros(max_births, dtype=np.int64)
    nb = 0
    s_stamp = np.zeros(ns, dtype=np.int64)
    d_stamp = np.zeros(nd, dtype=np.int64)
    claimed = np.zeros(nd, dtype=np.bool_)
    sbuf_i = np.empty(256, dtype=np.int64)
    sbuf_w = np.empty(256, dtype=np.int64)
    dbuf_i = np.empty(256, dtype=np.int64)
    dbuf_w = np.empty(256, dtype=np.int64)
    cand = np.empty(1024, dtype=np.int64)
    tick = 0
    for k in range(npairs):
        if nb >= max_births:
            break
        if s_head[k] < 0 or d_head[k] < 0 or not may_grow[k]:
            continue
        # is there an unmatched destination particle next to this pair's set?
        any_free = False
        j = d_head[k]
        while j >= 0 and not any_free:
            for q in range(doff[j], doff[j + 1]):
                if dst_pair[dnbr[q]] < 0 and not claimed[dnbr[q]]:
                    any_free = True
                    break
            j = d_next[j]
        if not any_free:
            continue
        sbuf_i, sbuf_w = _room_for_set(s_head, s_next, soff, k, sbuf_i, sbuf_w)
        dbuf_i, dbuf_w = _room_for_set(d_head, d_next, doff, k, dbuf_i, dbuf_w)
        tick += 1
        # source partition over all neighbors; destination partition over all neighbors
        cs, c, n, e1 = _partition_all(s_head, s_next, k, sp, sn, soff, snbr, src_sweep[k], nw,
                                      s_stamp, tick, sbuf_i, sbuf_w)
        cd, cdc, ndc, e1d = _partition_all(d_head, d_next, k, dp, dn, doff, dnbr,
                                           dst_sweep[k],
                                           nw, d_stamp, tick, dbuf_i, dbuf_w)
        # mean size of the parent set
        sz = 0.0
        cnt = 0
        i = s_head[k]
        while i >= 0:
            sz += ssz[i]
            cnt += 1
            i = s_next[i]
        sz /= cnt
        for w in range(nw):
            empty = True
            for q in range(cs):
                if sbuf_w[q] == w:
                    empty = False
                    break
            if not empty:
                continue
            jf = -1
            for q in range(cd):
                if dbuf_w[q] == w and dst_pair[dbuf_i[q]] < 0 and not claimed[dbuf_i[q]]:
                    jf = dbuf_i[q]
                    break
            if jf < 0:
                continue
            new_size = dsz[jf]
            # rotate e1 clockwise about n into wedge w, at the angle the unmatched
            # destination particle has in the destination partition (inside wedge w)
            vx = dp[jf, 0] - cdc[0]
            vy = dp[jf, 1] - cdc[1]
            vz = dp[jf, 2] - cdc[2]
            e2dx = e1d[1] * ndc[2] - e1d[2] * ndc[1]
            e2dy = e1d[2] * ndc[0] - e1d[0] * ndc[2]
            e2dz = e1d[0] * ndc[1] - e1d[1] * ndc[0]
            ang = math.atan2(vx * e2dx + vy * e2dy + vz * e2dz, vx * e1d[0] + vy * e1d[1] + vz * e1d[2])
            e2 = np.empty(3)
            e2[0] = e1[1] * n[2] - e1[2] * n[1]
            e2[1] = e1[2] * n[0] - e1[0] * n[2]
            e2[2] = e1[0] * n[1] - e1[1] * n[0]
            spacing = 1.7320508075688772 * (new_size + sz) / 2
            p = np.empty(3)
            for a in range(3):
                p[a] = c[a] + spacing * (math.cos(ang) * e1[a] + math.sin(ang) * e2[a])
            rad = 1.7320508075688772 * new_size / 2
            r_s = search_rad * rad
            # S: source particles within r_s of P, among the set and its wide neighbors
            tick += 1
            nS = 0
            mean = np.zeros(3)
            mn = np.zeros(3)
            i = s_head[k]
            while i >= 0:
                for q in range(woff[i] - 1, woff[i + 1]):
                    jj = i if q < woff[i] else wnbr[q]
                    if s_stamp[jj] == tick:
                        continue
                    s_stamp[jj] = tick
                    d2 = (sp[jj, 0] - p[0]) ** 2 + (sp[jj, 1] - p[1]) ** 2 + (sp[jj, 2] - p[2]) ** 2
                    if d2 < r_s * r_s:
                        if nS >= cand.shape[0]:
                            cand = np.concatenate((cand, np.empty(cand.shape[0], dtype=np.int64)))
                        cand[nS] = jj
                        nS += 1
                        for a in range(3):
                            mean[a] += sp[jj, a]
                            mn[a] += sn[jj, a]
                i = s_next[i]
            if nS == 0:
                continue
            ln = math.sqrt(mn[0] ** 2 + mn[1] ** 2 + mn[2] ** 2)
            if ln < 1e-9:
                continue
            for a in range(3):
                mean[a] /= nS
                mn[a] /= ln
            var = 0.0
            for q in range(nS):
                jj = cand[q]
                for a in range(3):
                    var += (mn[a] - sn[jj, a]) ** 2
            sigma = math.sqrt(var / nS)
            if sigma > sigma_max:
                continue
            # beyond the thesis: in a wide tear the mean of S lies far from every particle;
            # then the newborn takes P itself, one spacing from its parent, so it stays linked
            dmin2 = 1e300
            i = s_head[k]
            while i >= 0:
                d2 = (sp[i, 0] - mean[0]) ** 2 + (sp[i, 1] - mean[1]) ** 2 + (sp[i, 2] - mean[2]) ** 2
                if d2 < dmin2:
                    dmin2 = d2
                i = s_next[i]
            if dmin2 > (link_r * spacing) ** 2:
                for a in range(3):
                    mean[a] = p[a]
            for a in range(3):
                mean[a] += sigma * rad * mn[a]
            # clearance: no source particle (or earlier birth) too close; and the newborn
            # must touch the sheet (min_links particles within 1.5 spacings)
            clear = clearance_r * 1.7320508075688772 * new_size
            link = 1.5 * spacing
            ok = True
            links = 0
            tick += 1
            i = s_head[k]
            while i >= 0 and ok:
                for q in range(woff[i] - 1, woff[i + 1]):
                    jj = i if q < woff[i] else wnbr[q]
                    d2 = (sp[jj, 0] - mean[0]) ** 2 + (sp[jj, 1] - mean[1]) ** 2 + (sp[jj, 2] - mean[2]) ** 2
                    if d2 < clear * clear:
                        ok = False
                        break
                    if s_stamp[jj] != tick:
                        s_stamp[jj] = tick
                        if d2 < link * link:
                            links += 1
                i = s_next[i]
            if links < min_links:
                ok = False
            for b in range(nb):
                d2 = (out_pos[b, 0] - mean[0]) ** 2 + (out_pos[b, 1] - mean[1]) ** 2 + (out_pos[b, 2] - mean[2]) ** 2
                if d2 < clear * clear:
                    ok = False
                    break
            if not ok:
                continue
            out_pos[nb] = mean
            out_nrm[nb] = mn
            out_size[nb] = new_size
            out_parent[nb] = k
            out_dst[nb] = jf
            claimed[jf] = True
            nb += 1
            break  # one birth per pair per pass
    return out_pos[:nb], out_nrm[:nb], out_size[:nb], out_parent[:nb], out_dst[:nb]


@njit(cache=True)
def _room_for_set(head, nxt, off, k, buf_i, buf_w):
    """Buffers large enough for the neighbor entries of every particle of set k."""
    m = 0
    i = head[k]
    while i >= 0:
        m += off[i + 1] - off[i]
        i = nxt[i]
    if m > buf_i.shape[0]:
        return np.empty(2 * m, dtype=np.int64), np.empty(2 * m, dtype=np.int64)
    return buf_i, buf_w


@njit(cache=True)
def _partition_all(head, nxt, k, pos, nrm, off, nbr, sweep, nw, stamp, tick, out_idx, out_w):
    """``correspond._partition`` of set k over all its neighbors, paired or not."""
    return _partition(head, nxt, k, pos, nrm, off, nbr, np.zeros(0, dtype=np.int64),
                      sweep, nw, stamp, tick, out_idx, out_w)


def linked_sets(labels: np.ndarray, n_sets: int):
    """Linked-list form (head (P,), next (N,)) of the sets given by labels (-1 skipped):
    head[k] is set k's first element, next[i] the element after i in its set (index
    order; -1 ends a list or marks no set)."""
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    if lab.size and int(lab.max()) >= n_sets:
        raise ValidationError(f"linked_sets: labels below {n_sets} sets expected")
    return _linked_sets(lab, int(n_sets))


@njit(cache=True)
def _linked_sets(labels, n_sets):
    head = -np.ones(n_sets, dtype=np.int64)
    nxt = -np.ones(labels.shape[0], dtype=np.int64)
    for i in range(labels.shape[0] - 1, -1, -1):   # backwards: each list in index order
        k = labels[i]
        if k >= 0:
            nxt[i] = head[k]
            head[k] = i
    return head, nxt


@njit(cache=True)
def _death_kernel(n, pairs, candidate, count_min):
    """Greedy removal of tightly surrounded candidates (§4.2.6).

    pairs: (M, 2) close pairs sorted by their first index. Removing a particle lowers
    its neighbors' counts before the next candidate is judged, so a tight cluster of
    candidates is thinned, not wiped out.
    """
    cnt = np.zeros(n, dtype=np.int64)
    for q in range(pairs.shape[0]):
        cnt[pairs[q, 0]] += 1
        cnt[pairs[q, 1]] += 1
    dead = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        if candidate[i] and cnt[i] >= count_min:
            dead[i] = True
            for q in range(pairs.shape[0]):
                a, b = pairs[q, 0], pairs[q, 1]
                if a == i:
                    cnt[b] -= 1
                elif b == i:
                    cnt[a] -= 1
    return dead


def deaths(positions, sizes, candidate, beta: float = 0.4, count_min: int = 3,
           pairs_fn=None) -> np.ndarray:
    """(N,) bool mask of particles to remove (§4.2.6).

    Args:
        positions, sizes: source state.
        candidate: (N,) orphaned or unmatched particles.
        beta: close means within beta x rad (= beta / 2 x r(s_a, s_b) for equal sizes).
        count_min: how many close particles make one tightly surrounded (3).
        pairs_fn: callable(positions, sizes, link_r) -> (M, 2) the set of pairs
            ``neighbor_pairs`` gives (any order; default: neighbor_pairs itself), called
            only when there is a candidate.
    """
    n = positions.shape[0]
    if not candidate.any() or beta <= 0:
        return np.zeros(n, dtype=bool)
    if pairs_fn is None:
        close = neighbor_pairs(positions, sizes, cutoff=beta / 2.0)
    else:
        close = np.ascontiguousarray(pairs_fn(positions, sizes, beta / 2.0), dtype=np.int64)
    return _death_kernel(n, close, candidate, int(count_min))


def rank_in_set(labels: np.ndarray) -> np.ndarray:
    """(N,) int64: each element's rank among the elements of its set, in index order
    (0 for the first of every set)."""
    srt = np.argsort(labels, kind="stable")
    rank = np.empty(labels.size, dtype=np.int64)
    rank[srt] = np.arange(labels.size) - np.searchsorted(labels[srt], labels[srt])
    return rank


def pick_per_set(labels: np.ndarray, score: np.ndarray, eligible: np.ndarray) -> np.ndarray:
    """Index of the highest-scoring eligible element of every set (vectorised).

    Args:
        labels: (N,) set of each element.
        score: (N,) score (higher wins; ties go to the lower index).
        eligible: (N,) bool.

    Returns:
        (K,) indices, one per set that has an eligible element.
    """
    idx = np.flatnonzero(eligible)
    if idx.size == 0:
        return idx
    order = np.lexsort((idx, -score[idx], labels[idx]))
    idx = idx[order]
    lab = labels[idx]
    first = np.ones(idx.size, dtype=bool)
    first[1:] = lab[1:] != lab[:-1]
    return idx[first]


WIDE_R = 2.6
"""Reach (x r(s_a, s_b)) of the wide source neighbours births search for S and clearance."""


def births(src_pos, src_nrm, src_size, pair_of, n_pairs, dst, dst_pair, src_sweep, params,
           may_grow=None, max_births: int | None = None, dst_sweep=None, wide_pairs=None):
    """One birth pass (§4.2.5).

    Args:
        may_grow: (P,) bool, pairs allowed to grow (default all).
        dst_sweep: (P, 3) destination sweep lines (default: the source ones).
        wide_pairs: (M, 2) ``neighbor_pairs(src_pos, src_size, cutoff=WIDE_R)`` when the
            caller has them (default: built here). Both source lists come from them: the
            wide one as is, the partitions' one (neighbor_r, same sheet) filtered out of it.

    Returns:
        (positions (B, 3), normals (B, 3), sizes (B,), parent pair (B,), destination
        particle (B,)) of the particles to create.
    """
    s_head, s_next = linked_sets(pair_of, n_pairs)
    d_head, d_next = linked_sets(dst_pair, n_pairs)
    n_src = src_pos.shape[0]
    if wide_pairs is None:
        wide_pairs = neighbor_pairs(src_pos, src_size, cutoff=WIDE_R)
    elif wide_pairs.ndim != 2 or (wide_pairs.size and int(wide_pairs.max()) >= n_src):
        raise ValidationError(f"births: wide_pairs must be (M, 2) pairs of the {n_src} source particles")
    woff, wnbr = csr_from_pairs(n_src, wide_pairs)
    if params.neighbor_r <= WIDE_R:
        # the partitions only ask which wedges hold a neighbor: the rows' order is free
        # (those within neighbor_r whose normals do not oppose, one compiled pass)
        soff, snbr = csr_from_pairs(n_src, same_sheet_pairs(src_pos, src_size, src_nrm,
                                                            wide_pairs, params.neighbor_r))
    else:
        soff, snbr = full_neighbors(src_pos, src_size, params.neighbor_r, src_nrm)
    doff, dnbr = dst.neighbor_csr
    if max_births is None:
        max_births = max(1, int((dst_pair < 0).sum()))
    if may_grow is None:
        may_grow = np.ones(n_pairs, dtype=np.bool_)
    dsw = src_sweep if dst_sweep is None else dst_sweep
    # the kernel indexes these by pair without bounds checks: a short array reads garbage
    for name, a in (("may_grow", may_grow), ("src_sweep", src_sweep), ("dst_sweep", dsw)):
        if a.shape[0] != n_pairs:
            raise ValidationError(f"births: {name} has {a.shape[0]} rows for {n_pairs} pairs")
    if pair_of.shape[0] != src_pos.shape[0] or dst_pair.shape[0] != dst.positions.shape[0]:
        raise ValidationError("births: pair_of / dst_pair must have one entry per source / "
                              "destination particle")
    return _birth_kernel(src_pos, src_nrm, src_size, s_head, s_next, soff, snbr, woff, wnbr,
                         dst.positions, dst.normals, dst.sizes, d_head, d_next, doff, dnbr,
                         dst_pair, src_sweep, dsw, np.ascontiguousarray(may_grow, dtype=np.bool_),
                         int(params.wedges), float(params.birth_search_rad),
                         float(params.birth_sigma_max), float(params.birth_clearance_r),
                         float(params.birth_link_r), int(params.birth_min_links), int(max_births))


__all__ = ["morph_forces", "update_sweeps", "births", "deaths", "set_means", "linked_sets", "R11"]


def one_to_one(pair_of: np.ndarray, dst_pair: np.ndarray, n_pairs: int) -> np.ndarray:
    """(N,) int: for each source particle in a set of one source and one destination
    particle, that destination particle's index; -1 for the others (several source or
    destination particles in its set, or no set).

    Args:
        pair_of: (N,) pair of each source particle (-1: none).
        dst_pair: (Nd,) pair of each destination particle (-1: none).
        n_pairs: number of pairs.
    """
    src_cnt = np.bincount(pair_of[pair_of >= 0], minlength=n_pairs)
    ok = dst_pair >= 0
    dst_cnt = np.bincount(dst_pair[ok], minlength=n_pairs)
    only = np.full(n_pairs, -1, dtype=np.int64)
    j = np.flatnonzero(ok)
    single = dst_cnt[dst_pair[j]] == 1
    only[dst_pair[j[single]]] = j[single]
    out = np.full(pair_of.shape[0], -1, dtype=np.int64)
    has = pair_of >= 0
    k = pair_of[has]
    out[has] = np.where(src_cnt[k] == 1, only[k], -1)
    return out


def hold_on(positions: np.ndarray, normals: np.ndarray, sizes: np.ndarray,
            anchor_pos: np.ndarray, anchor_nrm: np.ndarray, anchor_size: np.ndarray,
            reach: np.ndarray, tilt: float, size_gap: float) -> None:
    """Hold particles near their anchors, in place (the cover hold of a heterogeneous morph).

    Each centre is moved back to within ``reach`` of its anchor (along the offset), each
    normal turned back along the great circle to within ``tilt`` of the anchor's normal,
    each size brought to within ``size_gap`` of the anchor's.

    Args:
        positions: (K, 3) centres (model units), edited.
        normals: (K, 3) unit normals, edited.
        sizes: (K,) sizes, edited.
        anchor_pos, anchor_nrm, anchor_size: (K, 3), (K, 3), (K,) the anchors.
        reach: (K,) largest offset of a centre (model units).
        tilt: largest angle between a normal and its anchor's, radians.
        size_gap: largest size difference.
    """
    d = positions - anchor_pos
    ln = np.linalg.norm(d, axis=1)
    positions[:] = anchor_pos + d * np.minimum(1.0, reach / np.maximum(ln, 1e-300))[:, None]
    c = np.clip(np.einsum("ij,ij->i", normals, anchor_nrm), -1.0, 1.0)
    over = np.arccos(c) > tilt
    if over.any():
        m = anchor_nrm[over]
        t = normals[over] - c[over, None] * m
        tn = np.linalg.norm(t, axis=1, keepdims=True)
        # (a normal exactly opposite its anchor's has no way to turn: any perpendicular)
        a = np.where(np.abs(m[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]),
                     np.array([[0.0, 1.0, 0.0]]))
        perp = np.cross(m, a)
        perp /= np.linalg.norm(perp, axis=1, keepdims=True)
        t = np.where(tn > 1e-12, t / np.maximum(tn, 1e-300), perp)
        normals[over] = math.cos(tilt) * m + math.sin(tilt) * t
    sizes[:] = anchor_size + np.clip(sizes - anchor_size, -size_gap, size_gap)


def room_sizes(positions: np.ndarray, sizes: np.ndarray, k: int = 6) -> np.ndarray:
    """(N,) the size each particle's spacing calls for: the median over its k nearest
    particles of 2 d / r(1,1) - s_other, the size at which it would just touch them at
    the natural spacing r(s_a, s_b) = r(1,1) (s_a + s_b) / 2 (at least 1e-3; its own
    size when it has no other particle).

    Args:
        positions: (N, 3) centres, model units.
        sizes: (N,) sizes.
        k: neighbours consulted.
    """
    from scipy.spatial import cKDTree

    n = positions.shape[0]
    if n < 2:
        return sizes.copy()
    kk = min(int(k), n - 1)
    d, j = cKDTree(positions).query(positions, k=kk + 1)
    d, j = d[:, 1:], j[:, 1:]
    return np.maximum(np.median(2.0 * d / R11 - sizes[j], axis=1), 1e-3)


def size_step(sizes: np.ndarray, target: np.ndarray, rate: float,
              room: np.ndarray | None = None) -> np.ndarray:
    """(K,) sizes one iteration on: rate x the way to target (heterogeneous morphs).

    With ``room`` (``room_sizes``) the way ends at the room when the room lies between
    the size and its target: a disc grows only into the room its neighbours leave and
    shrinks only as they close in, so a changing size opens no gap in the sheet and
    pushes no neighbour off it; a size never moves away from its target.
    """
    goal = target if room is None else np.clip(room, np.minimum(sizes, target),
                                               np.maximum(sizes, target))
    return sizes + rate * (goal - sizes)
