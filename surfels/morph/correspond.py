"""Correspondence (thesis §4.2.1-4.2.3): seed pairs grown into a map between two systems.

A correspondence pair holds a *set* of source particles with a sweep line and a set of
destination particles with a sweep line. A set's partition (§4.2.2): the union of the
neighbors of its particles, projected on the plane through the set's mean center with
the set's mean normal, is split into ``wedges`` angular wedges swept clockwise
(looking down the normal) from the projected sweep line (figure 3).

Iteration (§4.2.2): the seed list produces children — for each wedge non-empty in both
partitions a new pair of those two particle sets, whose sweep lines are the parents'
projected on the children's planes — and they become the next seed list, until nothing
new appears. Only particles in no pair yet are partitioned, so a particle joins one pair.
Source particles in a wedge whose destination wedge is empty are orphans (§4.2.3); their
parent set is recorded, and when nothing new appears the remaining orphans join their
parent's source set, after which the iteration resumes from those parents.

The iteration runs in one numba kernel over pairs (a FIFO queue gives the wave order of
the seed list / new list description exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import ValidationError
from ..physics.neighbors import neighbor_pairs
from ..system import ParticleSystem
from .graph import set_means


def full_neighbors(positions: np.ndarray, sizes: np.ndarray, radius_r: float,
                   normals: np.ndarray | None = None):
    """Symmetric CSR neighbor list within radius_r x r(s_a, s_b) (from neighbor_pairs).

    Args:
        positions: (N, 3).
        sizes: (N,).
        radius_r: reach in natural spacings.
        normals: (N, 3) unit normals, or None. Given, only neighbors of the same sheet
            count: a pair whose normals point opposite ways (n_i . n_j < 0) is two sheets
            meeting (the walls of a fold, a neck closing), not one surface's neighbors.

    Returns:
        (offsets (N+1,), neighbors (2M,)) int64.
    """
    return csr_from_pairs(positions.shape[0], neighbor_pairs(positions, sizes, cutoff=radius_r),
                          normals)


def csr_from_pairs(n: int, pairs: np.ndarray, normals: np.ndarray | None = None):
    """Symmetric CSR (offsets (N+1,), neighbors (2M,)) of unique pairs (M, 2), the form
    ``full_neighbors`` returns (a row lists the pairs' other ends in their order, first
    where the row is the pair's first end, then where it is the second).

    Args:
        n: particle count.
        pairs: (M, 2) int64 pairs.
        normals: (N, 3) or None: as ``full_neighbors``' normals (opposite pairs dropped).
    """
    if normals is not None and len(pairs):
        pairs = pairs[np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]) >= 0.0]
    return _csr(int(n), np.ascontiguousarray(pairs, dtype=np.int64))


@njit(cache=True)
def _csr(n, pairs):
    """Counting sort of the pairs' both directions by first end, stable (the order a
    stable argsort of [pairs[:, 0], pairs[:, 1]] gives)."""
    m = pairs.shape[0]
    offsets = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        offsets[pairs[k, 0] + 1] += 1
        offsets[pairs[k, 1] + 1] += 1
    for i in range(n):
        offsets[i + 1] += offsets[i]
    fill = offsets[:-1].copy()
    out = np.empty(2 * m, dtype=np.int64)
    for k in range(m):
        a = pairs[k, 0]
        out[fill[a]] = pairs[k, 1]
        fill[a] += 1
    for k in range(m):
        a = pairs[k, 1]
        out[fill[a]] = pairs[k, 0]
        fill[a] += 1
    return offsets, out


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def _set_frame(head, nxt, pos, nrm, k):
    """Mean center and unit mean normal of the set starting at head[k]."""
    c = np.zeros(3)
    nn = np.zeros(3)
    cnt = 0
    i = head[k]
    while i >= 0:
        for a in range(3):
            c[a] += pos[i, a]
            nn[a] += nrm[i, a]
        cnt += 1
        i = nxt[i]
    if cnt > 0:
        for a in range(3):
            c[a] /= cnt
    ln = math.sqrt(nn[0] ** 2 + nn[1] ** 2 + nn[2] ** 2)
    if ln > 1e-12:
        for a in range(3):
            nn[a] /= ln
    else:
        nn[2] = 1.0
    return c, nn, cnt


@njit(cache=True)
def _tangent(v, n):
    """v projected on the plane normal to n, normalised (a fallback axis if v || n)."""
    d = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    t = np.empty(3)
    for a in range(3):
        t[a] = v[a] - d * n[a]
    ln = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
    if ln < 1e-9:
        # any direction perpendicular to n, chosen by a fixed rule
        ax = 0
        if abs(n[1]) < abs(n[ax]):
            ax = 1
        if abs(n[2]) < abs(n[ax]):
            ax = 2
        e = np.zeros(3)
        e[ax] = 1.0
        d = n[ax]
        for a in range(3):
            t[a] = e[a] - d * n[a]
        ln = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
    for a in range(3):
        t[a] /= ln
    return t


@njit(cache=True)
def _wedge_of(p, c, n, e1, nw):
    """Wedge index (0..nw-1) of point p about center c, swept clockwise from e1 around n."""
    # e2 = e1 x n: clockwise when looking down the normal
    e2x = e1[1] * n[2] - e1[2] * n[1]
    e2y = e1[2] * n[0] - e1[0] * n[2]
    e2z = e1[0] * n[1] - e1[1] * n[0]
    vx, vy, vz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
    x = vx * e1[0] + vy * e1[1] + vz * e1[2]
    y = vx * e2x + vy * e2y + vz * e2z
    ang = math.atan2(y, x)
    if ang < 0:
        ang += 2 * math.pi
    w = int(ang / (2 * math.pi / nw))
    if w >= nw:
        w = nw - 1
    return w


@njit(cache=True)
def _partition(head, nxt, k, pos, nrm, off, nbr, owner, sweep, nw,
               stamp, tick, out_idx, out_w):
    """Partition the neighbors of set k (§4.2.2).

    Neighbors that are members of set k itself are skipped; given an ``owner`` per
    particle (not an empty array), so are particles already in a pair (owner >= 0).
    (One signature: a literal True / False flag compiled the kernel twice.)

    Returns:
        count of entries written to out_idx / out_w, the set's center, normal, and the
        projected sweep line e1.
    """
    c, n, _ = _set_frame(head, nxt, pos, nrm, k)
    e1 = _tangent(sweep, n)
    free_only = owner.shape[0] > 0
    cnt = 0
    i = head[k]
    while i >= 0:
        stamp[i] = tick
        i = nxt[i]
    i = head[k]
    while i >= 0:
        for q in range(off[i], off[i + 1]):
            j = nbr[q]
            if stamp[j] == tick:
                continue
            stamp[j] = tick
            if free_only and owner[j] >= 0:
                continue
            out_idx[cnt] = j
            out_w[cnt] = _wedge_of(pos[j], c, n, e1, nw)
            cnt += 1
        i = nxt[i]
    return cnt, c, n, e1


@njit(cache=True)
def _grow_int(a, need):
    if need <= a.shape[0]:
        return a
    b = np.empty(max(need, 2 * a.shape[0]), dtype=a.dtype)
    for i in range(a.shape[0]):   # a slice copy pulls in numba's shape-error code (2.7 s to compile)
        b[i] = a[i]
    return b


@njit(cache=True)
def _correspond_kernel(sp, sn, soff, snbr, dp, dn, doff, dnbr, seed_s, seed_d,
                       seed_ss, seed_ds, nw, resolve):
    ns, nd = sp.shape[0], dp.shape[0]
    cap = ns + nd + seed_s.shape[0] + 1
    src_pair = -np.ones(ns, dtype=np.int64)
    dst_pair = -np.ones(nd, dtype=np.int64)
    parent = -np.ones(ns, dtype=np.int64)
    orphan = np.zeros(ns, dtype=np.bool_)
    s_head = -np.ones(cap, dtype=np.int64)
    d_head = -np.ones(cap, dtype=np.int64)
    s_next = -np.ones(ns, dtype=np.int64)
    d_next = -np.ones(nd, dtype=np.int64)
    ss = np.zeros((cap, 3))
    ds = np.zeros((cap, 3))
    s_stamp = np.zeros(ns, dtype=np.int64)
    d_stamp = np.zeros(nd, dtype=np.int64)
    sbuf_i = np.empty(64, dtype=np.int64)
    sbuf_w = np.empty(64, dtype=np.int64)
    dbuf_i = np.empty(64, dtype=np.int64)
    dbuf_w = np.empty(64, dtype=np.int64)
    queue = np.empty(cap, dtype=np.int64)
    qh = 0
    qt = 0
    npairs = 0
    tick = 0
    for q in range(seed_s.shape[0]):
        i, j = seed_s[q], seed_d[q]
        if src_pair[i] >= 0 or dst_pair[j] >= 0:
            continue
        src_pair[i] = npairs
        dst_pair[j] = npairs
        s_head[npairs] = i
        d_head[npairs] = j
        ss[npairs] = _tangent(seed_ss[q], sn[i])
        ds[npairs] = _tangent(seed_ds[q], dn[j])
        queue = _grow_int(queue, qt + 1)
        queue[qt] = npairs
        qt += 1
        npairs += 1
    rounds = 0
    while True:
        while qh < qt:
            k = queue[qh]
            qh += 1
            # neighbor unions are bounded by (set size) x (neighbors per particle)
            m = 0
            i = s_head[k]
            while i >= 0:
                m += soff[i + 1] - soff[i]
                i = s_next[i]
            sbuf_i = _grow_int(sbuf_i, m)
            sbuf_w = _grow_int(sbuf_w, m)
            m = 0
            i = d_head[k]
            while i >= 0:
                m += doff[i + 1] - doff[i]
                i = d_next[i]
            dbuf_i = _grow_int(dbuf_i, m)
            dbuf_w = _grow_int(dbuf_w, m)
            tick += 1
            cs, _, _, _ = _partition(s_head, s_next, k, sp, sn, soff, snbr, src_pair,
                                     ss[k], nw, s_stamp, tick, sbuf_i, sbuf_w)
            cd, _, _, _ = _partition(d_head, d_next, k, dp, dn, doff, dnbr, dst_pair,
                                     ds[k], nw, d_stamp, tick, dbuf_i, dbuf_w)
            for w in range(nw):
                has_s = False
                has_d = False
                for q in range(cs):
                    if sbuf_w[q] == w:
                        has_s = True
                        break
                for q in range(cd):
                    if dbuf_w[q] == w:
                        has_d = True
                        break
                if has_s and has_d:
                    p = npairs
                    npairs += 1
                    for q in range(cs):
                        if sbuf_w[q] == w:
                            i = sbuf_i[q]
                            src_pair[i] = p
                            parent[i] = -1
                            s_next[i] = s_head[p]
                            s_head[p] = i
                    for q in range(cd):
                        if dbuf_w[q] == w:
                            j = dbuf_i[q]
                            dst_pair[j] = p
                            d_next[j] = d_head[p]
                            d_head[p] = j
                    _, n_s, _ = _set_frame(s_head, s_next, sp, sn, p)
                    _, n_d, _ = _set_frame(d_head, d_next, dp, dn, p)
                    ss[p] = _tangent(ss[k], n_s)
                    ds[p] = _tangent(ds[k], n_d)
                    queue = _grow_int(queue, qt + 1)
                    queue[qt] = p
                    qt += 1
                elif has_s:
                    for q in range(cs):
                        if sbuf_w[q] == w and parent[sbuf_i[q]] < 0:
                            parent[sbuf_i[q]] = k
        if not resolve:
            break
        # orphan resolution (§4.2.3): join the parent set, then resume from the parents
        touched = 0
        for i in range(ns):
            if src_pair[i] < 0 and parent[i] >= 0:
                k = parent[i]
                src_pair[i] = k
                orphan[i] = True
                s_next[i] = s_head[k]
                s_head[k] = i
                touched += 1
        if touched == 0:
            break
        rounds += 1
        seen = np.zeros(npairs, dtype=np.bool_)
        for i in range(ns):
            if orphan[i] and parent[i] >= 0 and not seen[parent[i]]:
                seen[parent[i]] = True
                queue = _grow_int(queue, qt + 1)
                queue[qt] = parent[i]
                qt += 1
                parent[i] = -1
            elif orphan[i]:
                parent[i] = -1
    return src_pair, dst_pair, orphan, ss[:npairs].copy(), ds[:npairs].copy(), npairs, rounds


# --------------------------------------------------------------------------- API
@dataclass
class Correspondence:
    """A map between a source and a destination system (§4.2).

    Attributes:
        src_pair: (Ns,) int64 pair of each source particle, -1 for none.
        dst_pair: (Nd,) int64 pair of each destination particle, -1 for unmatched.
        orphan: (Ns,) bool, source particles that joined their pair as resolved orphans.
        src_sweep, dst_sweep: (P, 3) unit sweep lines of each pair.
        rounds: orphan-resolution rounds it took.
    """

    src_pair: np.ndarray
    dst_pair: np.ndarray
    orphan: np.ndarray
    src_sweep: np.ndarray
    dst_sweep: np.ndarray
    rounds: int = 0
    seeds: list = field(default_factory=list)

    @property
    def n_pairs(self) -> int:
        return int(self.src_sweep.shape[0])

    def pairs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(source indices, destination indices) of every pair (a Python list; for tests)."""
        so = np.argsort(self.src_pair, kind="stable")
        do = np.argsort(self.dst_pair, kind="stable")
        sb = np.searchsorted(self.src_pair[so], np.arange(self.n_pairs + 1))
        db = np.searchsorted(self.dst_pair[do], np.arange(self.n_pairs + 1))
        return [(so[sb[k]:sb[k + 1]], do[db[k]:db[k + 1]]) for k in range(self.n_pairs)]

    def summary(self) -> str:
        return (f"{self.n_pairs} pairs, {int((self.src_pair < 0).sum())} source unpaired, "
                f"{int(self.orphan.sum())} orphans resolved in {self.rounds} rounds, "
                f"{int((self.dst_pair < 0).sum())} destination unmatched")


@dataclass
class Seed:
    """A seed pair (§4.2.1): a source particle, a destination particle, and their sweep lines
    (any vectors; they are projected on each particle's plane)."""

    source: int
    destination: int
    source_sweep: tuple = (1.0, 0.0, 0.0)
    destination_sweep: tuple | None = None


def correspond(source: ParticleSystem, destination: ParticleSystem, seeds,
               wedges: int = 6, neighbor_r: float = 1.4, resolve_orphans: bool = True,
               source_positions: np.ndarray | None = None) -> Correspondence:
    """Grow seed pairs into a correspondence (§4.2.2-4.2.3).

    Args:
        source, destination: the two systems (in a common frame: apply the macro
            alignment first, or pass ``source_positions`` already aligned).
        seeds: a list of ``Seed`` or tuples (i, j[, source_sweep[, destination_sweep]]),
            0-based indices; the destination sweep defaults to the source's.
        wedges: wedges per partition (6, §4.2.1).
        neighbor_r: neighbors within neighbor_r x r(s_a, s_b).
        resolve_orphans: join remaining orphans to their parent set and resume (§4.2.3).
        source_positions: (Ns, 3) positions to use instead of source.positions.

    Returns:
        Correspondence.
    """
    if not isinstance(source, ParticleSystem) or not isinstance(destination, ParticleSystem):
        raise ValidationError("correspond needs two ParticleSystems")
    if source.n == 0 or destination.n == 0:
        raise ValidationError("cannot correspond an empty system")
    if int(wedges) != wedges or wedges < 2:
        raise ValidationError(f"wedges must be an integer >= 2, got {wedges}")
    seeds = [s if isinstance(s, Seed) else Seed(*s) for s in seeds]
    if not seeds:
        raise ValidationError("correspondence needs at least one seed pair (or use auto_seeds)")
    for s in seeds:
        if int(s.source) != s.source or not 0 <= s.source < source.n:
            raise ValidationError(f"seed source particle {s.source} out of range 0..{source.n - 1}")
        if int(s.destination) != s.destination or not 0 <= s.destination < destination.n:
            raise ValidationError(
                f"seed destination particle {s.destination} out of range 0..{destination.n - 1}")
    sp = source.positions if source_positions is None else np.ascontiguousarray(source_positions, dtype=np.float64)
    sso, ssn = full_neighbors(sp, source.sizes, neighbor_r, source.normals)
    dso, dsn = full_neighbors(destination.positions, destination.sizes, neighbor_r,
                              destination.normals)
    seed_s = np.array([int(s.source) for s in seeds], dtype=np.int64)
    seed_d = np.array([int(s.destination) for s in seeds], dtype=np.int64)
    seed_ss = np.array([np.asarray(s.source_sweep, dtype=np.float64).reshape(3) for s in seeds])
    seed_ds = np.array([np.asarray(s.source_sweep if s.destination_sweep is None else s.destination_sweep,
                                   dtype=np.float64).reshape(3) for s in seeds])
    if not (np.all(np.isfinite(seed_ss)) and np.all(np.isfinite(seed_ds))):
        raise ValidationError("seed sweep lines must be finite")
    sn = np.ascontiguousarray(source.normals)
    src_pair, dst_pair, orphan, ss, ds, _, rounds = _correspond_kernel(
        np.ascontiguousarray(sp), sn, sso, ssn, destination.positions, destination.normals,
        dso, dsn, seed_s, seed_d, seed_ss, seed_ds, int(wedges), bool(resolve_orphans))
    return Correspondence(src_pair, dst_pair, orphan, ss, ds, rounds, seeds)


def tangent_sweeps(normals: np.ndarray) -> np.ndarray:
    """(P, 3) unit sweep lines in the planes of ``normals`` (P, 3): the projection of the
    x axis, or of y where the normal is near x (neighboring sets get nearly equal lines)."""
    ref = np.where(np.abs(normals[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = ref - np.sum(ref * normals, axis=1, keepdims=True) * normals
    ln = np.linalg.norm(t, axis=1, keepdims=True)
    return np.where(ln > 1e-12, t / np.maximum(ln, 1e-12), ref)


SIZE_SAME = 1e-6
"""Sizes within this share of the largest are one size (float32 files round them at 6e-8)."""


def one_size(lo: float, hi: float) -> bool:
    """Whether sizes from ``lo`` to ``hi`` are one size (``SIZE_SAME``): the morph's test
    for a heterogeneous morph and ``spherical.uneven_sizes``'."""
    return hi - lo <= SIZE_SAME * hi


#: Spreads (second-moment eigenvalues) below this share of the largest count as this
#: share in :func:`moment_matched`: a flat sheet's thickness is noise, not a spread to
#: stretch.
MOMENT_FLOOR = 1e-3
#: The morph's nearest map is taken from moment-matched positions when the matching
#: stretch is this anisotropic (largest over smallest singular value): sphere -> the
#: scanned bone 6.1, -> pymeshlab's cow 3.1, -> the scanned bunny 1.8, small sphere ->
#: bigger torus 2.6; sphere -> MNI brain 1.2 and anatomical.nii -> bunny 1.1 keep
#: their own positions (README "Real shapes").
MOMENT_ANISOTROPY = 1.5


def moment_matched(points: np.ndarray, reference: np.ndarray,
                   min_anisotropy: float = 1.0) -> np.ndarray:
    """``points`` moved by the affine map that takes their centroid and second moments
    onto those of ``reference``: x -> c_r + C_r^(1/2) C_p^(-1/2) (x - c_p), with the
    symmetric square roots of the covariances (a stretch along the principal axes when
    the two are aligned, as the eigen macro leaves them).

    The nearest map is taken from these positions (``Morph``, README "Real shapes"): a
    sphere facing a bone, whose spreads differ 5:1, sends its equator to the shaft's
    near side and leaves the ends bare (24 % of the bone unmatched, 22 % of its pairs
    pulled apart in the first step); matched, its poles go to the ends and neighbours keep
    neighbouring places.

    Args:
        points: (N, 3), N >= 2.
        reference: (M, 3), M >= 2.
        min_anisotropy: move the points only when the stretch's largest singular value
            is at least this times its smallest (1: always).

    Returns:
        (N, 3) positions (``points`` unchanged when either set has no spread or the
        stretch is more nearly uniform than ``min_anisotropy``).
    """
    def root(c: np.ndarray, power: float) -> np.ndarray | None:
        lam, vec = np.linalg.eigh(c)
        if not lam[-1] > 0.0:
            return None
        lam = np.maximum(lam, MOMENT_FLOOR * lam[-1])
        return (vec * lam ** power) @ vec.T

    points = np.asarray(points, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if points.shape[0] < 2 or reference.shape[0] < 2:
        return points
    cp, cr = points.mean(axis=0), reference.mean(axis=0)
    inv = root(np.cov((points - cp).T), -0.5)
    fwd = root(np.cov((reference - cr).T), 0.5)
    if inv is None or fwd is None:
        return points
    stretch = fwd @ inv
    sv = np.linalg.svd(stretch, compute_uv=False)
    if sv[0] < min_anisotropy * sv[-1]:
        return points
    return cr + (points - cp) @ stretch.T


def nearest_correspond(source: ParticleSystem, destination: ParticleSystem,
                       source_positions: np.ndarray | None = None) -> Correspondence:
    """Correspondence by nearest particles (beyond the thesis; for real, folded shapes).

    Every destination particle joins the set of its nearest source particle (in the
    common, macro-aligned frame), so each source particle gets the patch of destination
    surface closest to it (a Voronoi cell) and neighbouring source particles get
    neighbouring patches: the targets form a continuous field over the sheet, however
    much larger or more folded the destination is. A source particle nearest to no
    destination particle is an orphan (§4.2.3): it joins the set of the nearest source
    particle that has destination particles, so it moves with its own neighbourhood,
    and death and balance thin it. The wedge growth of §4.2.2 matches
    one particle per wedge step on both sides, so from a sparser source it reaches only
    as many destination particles as the source has and leaves the rest unmatched,
    and its patches jump where two wave fronts meet; this map has neither problem.

    Returns:
        Correspondence (no seeds; sweep lines from :func:`tangent_sweeps`).
    """
    from scipy.spatial import cKDTree

    sp = source.positions if source_positions is None else np.asarray(source_positions, dtype=np.float64)
    dp = destination.positions
    near_src = cKDTree(sp).query(dp)[1]
    # a destination particle facing away from its nearest source particle lies on another
    # sheet (a cavity's wall, the far side of a fold): it stays unmatched for births
    # and fill to reach, rather than pulling a set's center between two sheets
    facing = np.einsum("ij,ij->i", destination.normals, source.normals[near_src]) > 0.0
    if not facing.any():
        # every destination particle faces away: not a cavity but the whole surface the
        # other way round (an inside-out mesh); matched regardless, the morph turns normals
        facing[:] = True
    has = np.zeros(source.n, dtype=bool)
    has[near_src[facing]] = True
    n_pairs = int(has.sum())
    pair_id = -np.ones(source.n, dtype=np.int64)
    pair_id[has] = np.arange(n_pairs)          # set k is the k-th source particle holding places
    dst_pair = np.where(facing, pair_id[near_src], -1)
    src_pair = pair_id.copy()
    orphan = ~has
    if orphan.any():
        # (§4.2.3: an orphan joins its parent's set, a source neighbour's; the set of its
        # nearest destination particle moved a region of orphans with sets scattered over
        # the destination, and the region tore)
        src_pair[orphan] = cKDTree(sp[has]).query(sp[orphan])[1]
    _, nrm = set_means(dst_pair, destination.normals, n_pairs)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(ln > 1e-12, nrm / np.maximum(ln, 1e-12), source.normals[has])
    sweep = tangent_sweeps(nrm)
    return Correspondence(src_pair, dst_pair, orphan, sweep.copy(), sweep, 0, [])


def components(positions: np.ndarray, sizes=None, link_r: float = 1.5) -> np.ndarray:
    """Connected-component label (N,) of particles linked within link_r x r(s_a, s_b)
    (numbered by each piece's smallest index; a compiled union-find, ``graph.labels``)."""
    from .graph import labels

    n = positions.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    return labels(n, neighbor_pairs(positions, sizes, cutoff=link_r))


def auto_seeds(source: ParticleSystem, destination: ParticleSystem,
               source_positions: np.ndarray | None = None, link_r: float = 1.5) -> list[Seed]:
    """Seeds chosen without user input, for systems already macro-aligned.

    When both systems are one piece: the destination particle farthest along the
    destination's largest principal axis, paired with the source particle nearest to it.
    When a system has several pieces: one seed per piece of that system, at the piece's
    particle farthest from the system's centroid (its outer pole), paired with the
    nearest particle of the other system. Sweep lines run along the destination's
    second principal axis in both systems.

    Returns:
        list of Seed (one pair per particle at most).
    """
    from scipy.spatial import cKDTree

    from .macro import principal_axes

    sp = source.positions if source_positions is None else source_positions
    dp = destination.positions
    _, axes, _ = principal_axes(dp)
    sweep = tuple(axes[:, 1])
    ls, ld = components(sp, source.sizes, link_r), components(dp, destination.sizes, link_r)
    ts, td = cKDTree(sp), cKDTree(dp)
    pairs: list[tuple[int, int]] = []
    if ld.max() > 0:
        c = dp.mean(axis=0)
        for lab in range(ld.max() + 1):
            idx = np.flatnonzero(ld == lab)
            j = int(idx[np.argmax(np.linalg.norm(dp[idx] - c, axis=1))])
            pairs.append((int(ts.query(dp[j])[1]), j))
    if ls.max() > 0:
        c = sp.mean(axis=0)
        for lab in range(ls.max() + 1):
            idx = np.flatnonzero(ls == lab)
            i = int(idx[np.argmax(np.linalg.norm(sp[idx] - c, axis=1))])
            pairs.append((i, int(td.query(sp[i])[1])))
    if not pairs:
        c = dp.mean(axis=0)
        j = int(np.argmax((dp - c) @ axes[:, 0]))
        pairs.append((int(ts.query(dp[j])[1]), j))
    seeds, used_s, used_d = [], set(), set()
    for i, j in pairs:
        if i in used_s or j in used_d:
            continue
        used_s.add(i)
        used_d.add(j)
        seeds.append(Seed(i, j, sweep, sweep))
    return seeds
