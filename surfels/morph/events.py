"""The event pass of a morph: births, deaths and the sheet's upkeep between physics steps.

Thesis §4.2.5 (particle generation) and §4.2.6 (deletion), and what the README's morph
section ("Beyond the thesis") adds to them: balance, refine, adoption, fill and the front
fill, strays and specks, the spare orphans, the fusing walls of a shrinking morph and the
stretching births of a spreading sheet. :class:`MorphEvents` is a mixin of
:class:`surfels.morph.Morph`: its methods work on the Morph's state (system, pairs, sets,
destination), which ``morpher.py`` keeps in step with the system.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import query_workers
from ..errors import ValidationError
from ..growth.defaults import STRETCH_CROWD_REACH, STRETCH_MAX_CROWD, STRETCH_MAX_TILT
from ..growth.stretching import openings, stretch_keep
from ..physics.neighbors import neighbor_pairs
from ..physics.simulation import Simulation
from ..system import R11
from .graph import ordered_pairs, stray_graph
from .passes import lacking_candidates, nearest, open_slots
from .micro import WIDE_R, births, deaths, pick_per_set, rank_in_set, set_means


@njit(cache=True)
def _claim_nearest(dst_pair, dst_pos, sets, guess, n_pairs):
    """For each request b (in order), the unclaimed destination particle of set sets[b]
    nearest to guess[b]; -1 when the set has no destination particle left but one (a set
    keeps one). Returns (B,) int64."""
    nd = dst_pair.shape[0]
    count = np.zeros(n_pairs + 1, dtype=np.int64)
    for j in range(nd):
        if dst_pair[j] >= 0:
            count[dst_pair[j] + 1] += 1
    start = np.cumsum(count)
    members = np.empty(start[-1], dtype=np.int64)
    fill = start[:-1].copy()
    for j in range(nd):
        k = dst_pair[j]
        if k >= 0:
            members[fill[k]] = j
            fill[k] += 1
    left = count[1:].copy()
    taken = np.zeros(nd, dtype=np.bool_)
    out = -np.ones(guess.shape[0], dtype=np.int64)
    for b in range(guess.shape[0]):
        k = sets[b]
        if left[k] <= 1:
            continue
        best = -1
        bd = 1e300
        for q in range(start[k], start[k + 1]):
            j = members[q]
            if taken[j]:
                continue
            d = 0.0
            for a in range(3):
                d += (dst_pos[j, a] - guess[b, a]) ** 2
            if d < bd:
                bd = d
                best = j
        if best >= 0:
            taken[best] = True
            left[k] -= 1
            out[b] = best
    return out


def _stretch_sites(system, lower: float, upper: float, max_angle: float, clearance: float,
                   pair_of: np.ndarray, deficit: np.ndarray, pairs: np.ndarray | None):
    """``growth.stretch_sites`` of the morph: its default tilt and crowd limits, pairs
    whose sets lack nothing excluded, the sets that lack most first, widest openings
    first; the candidate filter and the free-slot and crowding tests as compiled passes
    (``passes.lacking_candidates``, ``passes.open_slots``: the same tests, so the same
    openings in the same order, tests/morph/test_passes.py).

    Args:
        system: the morphing system.
        lower, upper, max_angle, clearance: as ``growth.stretch_sites``.
        pair_of: (N,) set of each particle; deficit: (P,) each set's lack.
        pairs: ``neighbor_pairs(positions, sizes, cutoff=upper)`` if at hand, or None.

    Returns:
        (pairs (K, 2), midpoints (K, 3), mean unit normals (K, 3), mean sizes (K,),
        gaps (K,), lack (K,), target set (K,)) of the accepted openings, in pair order.
    """
    if not (0 < lower < upper and clearance > 0 and 0 < max_angle <= 180):
        raise ValidationError(f"stretch: need 0 < lower ({lower}) < upper ({upper}), clearance "
                              f"({clearance}) > 0 and max_angle ({max_angle}) in (0, 180]")
    if pairs is None:
        pairs = neighbor_pairs(system.positions, system.sizes, cutoff=upper)
    # ``stretch_candidates``' test as a mask the set filter reads (its pairs[keep] of all
    # the wide pairs cost more than the test itself)
    keep = (stretch_keep(system.positions, system.normals, system.sizes, system.active, pairs,
                         float(lower), math.cos(math.radians(max_angle)),
                         math.sin(math.radians(STRETCH_MAX_TILT)))
            if system.active.any() else np.zeros(pairs.shape[0], dtype=bool))
    rows, lack, target = lacking_candidates(pairs, keep, pair_of, deficit)
    pairs = pairs[rows]
    mid, nmean, sz, gap = openings(system, pairs)
    ok = open_slots(system.positions, system.sizes, mid, sz, clearance, np.lexsort((-gap, -lack)),
                    STRETCH_CROWD_REACH, STRETCH_MAX_CROWD)
    return pairs[ok], mid[ok], nmean[ok], sz[ok], gap[ok], lack[ok], target[ok]


def _bounded_distance(tree, points: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """(K,) each point's distance to the nearest particle of a ``cKDTree`` where it is
    within (a little more than) the largest of ``reach`` (K,), else inf: all a "within
    reach" test needs. The exact distance of a point far from every particle is a search
    through much of the tree (the unbounded queries of every place and particle were 40 s
    of a 1 mm morph's 192)."""
    return tree.query(points, distance_upper_bound=1.01 * float(reach.max()),
                      workers=query_workers(points.shape[0]))[0]


def facing_walls(positions: np.ndarray, sizes: np.ndarray, normals: np.ndarray,
                 radius_r: float) -> np.ndarray:
    """(N,) bool: particles with a neighbour within radius_r x r(s_a, s_b) whose normal
    points the opposite way (n_a . n_b < -0.5): the walls of a fold, face to face (the
    destination's own walls, which the fusing walls of MorphParams.fuse_r spare)."""
    walls = np.zeros(positions.shape[0], dtype=bool)
    dp = neighbor_pairs(positions, sizes, cutoff=radius_r)
    if len(dp):
        opposite = np.einsum("ij,ij->i", normals[dp[:, 0]], normals[dp[:, 1]]) < -0.5
        walls[dp[opposite].ravel()] = True
    return walls


class MorphEvents:
    """Births and deaths of :class:`surfels.morph.Morph` (a mixin over its state)."""

    def _newborn_looks(self, k: int) -> dict:
        """``ParticleSystem.add`` keywords for k newborns whose every look the morph's
        looks paint right after (``MorphLooks.born``): placeholders, so that ``add``
        does not look up each newborn's nearest particle for a value painted over;
        empty where some look is not painted (an attribute the source alone has)."""
        looks, s = self._looks, self.system
        if looks is None or not set(s.attributes) <= set(looks.names) or not (
                s.colors is None or looks.colored):
            return {}
        kw = {"attributes": {a: np.zeros(k) for a in s.attributes}}
        if s.colors is not None:
            kw["colors"] = np.zeros((k, 3))
        return kw

    def _stretch_births(self) -> int:
        """Keep a spreading source sheet dense (MorphParams.stretch_lower); returns births."""
        p = self.params
        s = self.system
        if p.stretch_lower <= 0 or s.n < 2:
            return 0
        cnt_s = np.bincount(self.pair_of[self.pair_of >= 0], minlength=self.n_pairs)
        deficit = self.dst_count - cnt_s

        # (births' wide pairs are stretch's candidates' pairs while no particle came or
        # went; after additions alone, with the newcomers' pairs merged in their order)
        wide = None
        if self._wide is not None and p.stretch_upper == WIDE_R:
            pairs, at, n_at, removals = self._wide
            if at == self._mutations:
                wide = pairs
            elif self._ev is not None and self._ev.removals == removals and s.n >= n_at:
                wide = ordered_pairs(s.positions, s.sizes, WIDE_R, pairs, first_new=n_at)
        pairs, mid, nm, sz, gap, room, target = _stretch_sites(
            s, p.stretch_lower, p.stretch_upper, 60.0, p.stretch_clearance_r, self.pair_of,
            deficit, wide)
        if pairs.shape[0] == 0:
            return 0
        # the sets that lack most, widest openings first
        idx = np.lexsort((-gap, -room))
        # no set takes more than it lacks (rank within its set, in priority order)
        idx = idx[rank_in_set(target[idx]) < room[idx]][:max(1, int(p.stretch_max_fraction * s.n))]
        # each newborn takes one destination particle of its set as a pair of its own, the
        # one nearest to where it would land: its offset in the set's source patch, scaled
        # to the destination patch (dst_count / src_count times the area), so the patch is
        # shared out over the growing source particles instead of pulling them to one center
        k = target[idx]
        cnt, src_c = set_means(self.pair_of, s.positions, self.n_pairs)
        grow = np.sqrt(np.maximum(self.dst_count[k], 1.0) / np.maximum(cnt[k], 1.0))
        guess = self.dst_center[k] + grow[:, None] * (mid[idx] - src_c[k])
        dj = _claim_nearest(self.dst_pair, self._dst.positions, k, guess, self.n_pairs)
        got = dj >= 0
        idx, k, dj = idx[got], k[got], dj[got]
        return self._add_particles(mid[idx], nm[idx], sz[idx], k, dj)

    def _fuse_walls(self) -> int:
        """Remove the worse-facing particle of face-to-face pairs (MorphParams.fuse_r)."""
        p = self.params
        s = self.system
        spare = s.n - self._dst.n
        if spare <= 0 or self._late():
            return 0
        pr = self._ev.pairs(s.positions, s.sizes, p.fuse_r)
        if len(pr) == 0:
            return 0
        a, b = pr[:, 0], pr[:, 1]
        opp = np.einsum("ij,ij->i", s.normals[a], s.normals[b]) < -0.5
        if not opp.any():
            return 0
        a, b = a[opp], b[opp]
        j = self._dst.tree.query(s.positions)[1]
        agree = np.einsum("ij,ij->i", s.normals, self._dst.normals[j])
        worse = np.where(agree[a] < agree[b], a, b)
        cnt_s = np.bincount(self.pair_of[self.pair_of >= 0], minlength=self.n_pairs)
        worse = np.unique(worse[(self.pair_of[worse] >= 0) & ~self._dst_walls[j[worse]]])
        # worst-facing first, and never more from a set than its surplus
        worse = worse[np.argsort(agree[worse], kind="stable")]
        k = self.pair_of[worse]
        worse = worse[rank_in_set(k) < cnt_s[k] - self.dst_count[k]]
        cap = min(spare, max(1, int(p.fuse_max_fraction * s.n)))
        worse = worse[:cap]
        if worse.size == 0 or worse.size == s.n:
            return 0
        dead = np.zeros(s.n, dtype=bool)
        dead[worse] = True
        return self._remove_particles(dead)

    def _strays(self, small_components: bool = False) -> int:
        """Remove particles that left the surface (beyond the thesis, after §4.2.6).

        A particle with fewer than stray_neighbors neighbors within stray_r x r(s_a, s_b)
        is no part of a surface (when every destination particle has that many; else one
        with no neighbor at all);
        with ``small_components``, so is every piece of fewer than stray_component
        particles (at least stray_piece x the destination's smallest piece). A particle
        within fill_r x r(1,1) of one of the destination's own specks (a piece that small)
        or lone particles (no neighbor within stray_r) is where it should be and stays.
        Their destination particles become unmatched and are grown back where the
        surface is (adoption).
        """
        p = self.params
        s = self.system
        if p.stray_r <= 0 or s.n < 2 or self._dst_max_component <= 4 * p.stray_component:
            return 0
        # over budget only the sparse-particle test pauses; detached specks still go (a
        # speck is no part of the surface, and left standing it flickers the piece count)
        # (a system with more particles than the destination by over the budget has
        # particles to spare: a shrinking morph never pauses)
        paused = (self._stray_debt > p.stray_budget * s.n
                  and s.n <= (1.0 + p.stray_budget) * self._dst.n)
        if paused and not small_components:
            return 0
        # each particle's neighbours within stray_r and the pieces they link, one pass
        cnt, lab = (stray_graph(s.positions, s.sizes, p.stray_r, self.simulation.neighbor_list,
                                float(s.sizes.min())) if self._ev is None
                    else self._ev.stray_graph(s.positions, s.sizes, p.stray_r))
        self._loose_now = float(np.mean(cnt < p.stray_neighbors)) if cnt.size else 0.0
        dead = cnt < (p.stray_neighbors if self._dst_closed else 1)
        if self._dst_closed and self._dst_sparse.any():
            # a particle headed for a sparse destination place (a sheet's corner, a loose
            # particle of real data) may be that sparse itself
            ok = self.dst_pair >= 0
            sparse_set = np.bincount(self.dst_pair[ok], weights=self._dst_sparse[ok],
                                     minlength=self.n_pairs) > 0
            has = self.pair_of >= 0
            dead[has] &= ~sparse_set[self.pair_of[has]] | (cnt[has] == 0)
        young = self.iteration - self._born_at < p.stray_grace
        dead &= ~young | (cnt == 0)
        if (dead.any() and p.fill_front_after > 0 and self.macro_fraction >= 1.0
                and self.dst_center.shape[0] == self.n_pairs):
            # once the macro is done, a particle with two neighbors standing on its own
            # destination place is on the surface: a fold's wall the sheet grows into
            idx = np.flatnonzero(dead & (self.pair_of >= 0) & (cnt >= 2))
            off = np.linalg.norm(s.positions[idx] - self.dst_center[self.pair_of[idx]], axis=1)
            dead[idx[off < p.fill_r * R11 * s.sizes[idx]]] = False
        spare_orphans = np.zeros(s.n, dtype=bool)
        if paused:
            spare_orphans = self._spare_orphans(dead)
            dead = spare_orphans.copy()
        if small_components and p.stray_component > 1:
            piece = np.bincount(lab)
            dead |= piece[lab] < self._small_piece_limit()
        if dead.any() and self._late() and self.macro_fraction >= 1.0:
            # once the morph has nearly arrived, a particle on its own destination place is
            # where the destination has a particle, however few neighbors both have there
            idx = np.flatnonzero(dead)
            dead[idx[self._on_own_place(idx)]] = False
        if self._speck_tree is not None and dead.any():
            # a particle on one of the destination's own specks or lone particles stays
            idx = np.flatnonzero(dead)
            d = self._speck_tree.query(s.positions[idx], distance_upper_bound=(
                p.fill_r * R11 * self._speck_size))[0]
            dead[idx[np.isfinite(d)]] = False
        if dead.all() or not dead.any():
            return 0
        cap = max(1, int(p.stray_max_fraction * s.n))
        if dead.sum() > cap:
            # fewest neighbors first; never more than a small fraction at once
            idx = np.flatnonzero(dead)
            keep_dead = idx[np.argsort(cnt[idx], kind="stable")[:cap]]
            dead = np.zeros(s.n, dtype=bool)
            dead[keep_dead] = True
        if dead.any():
            # (the destination particles of the dead's sets: a mark per set, the extra
            # last entry read by the unmatched, -1)
            mark = np.zeros(self.n_pairs + 1, dtype=bool)
            mark[self.pair_of[dead & (self.pair_of >= 0)]] = True
            freed = mark[self.dst_pair]
            spare = s.n - (1.0 + p.stray_budget) * self._dst.n
            n_spare = int(np.sum(dead & spare_orphans))
            if self._count_torn:   # the sheet's own: a newborn that did not land is no tear
                self._torn[self.iteration % self._torn.size] += int(np.sum(
                    dead & (self.iteration - self._born_at >= p.tear_window)))
            n = self._remove_particles(dead)
            # only what goes below the count a system may have to spare is owed: a
            # shrinking morph's surplus is no debt (else it pauses once it nears the count),
            # nor is a set's spare orphan
            self._stray_debt += int(min(n - n_spare, max(0.0, n - spare)))
            self._freed |= freed & (self.dst_pair < 0)
            return n
        return 0

    def _spare_orphans(self, loose: np.ndarray) -> np.ndarray:
        """(N,) bool: the ``loose`` orphans (§4.2.3) of sets holding more source particles
        than destination particles, at most that surplus per set (in index order).

        Removing one leaves its set as many source particles as it has places: while the
        sparse-stray removal pauses they still go, and nobody owes them. Fusing sheets
        squeeze them out: anatomical.nii -> bunny (30 pieces into one) had 853 loose
        particles at iteration 100 while paused, 570 of them orphans, 529 in such sets.
        """
        s = self.system
        if self.dst_count.shape[0] != self.n_pairs:
            self._refresh_destination_sets()
        has = self.pair_of >= 0
        cnt = np.bincount(self.pair_of[has], minlength=self.n_pairs)
        extra = cnt - self.dst_count.astype(np.int64)
        idx = np.flatnonzero(loose & self.orphan & has)
        if idx.size == 0:
            return np.zeros(s.n, dtype=bool)
        k = self.pair_of[idx]
        out = np.zeros(s.n, dtype=bool)
        out[idx[rank_in_set(k) < extra[k]]] = True
        return out

    def _on_own_place(self, idx: np.ndarray) -> np.ndarray:
        """(K,) bool: which particles ``idx`` lie within one spacing r(1,1) s of a
        destination particle: they stand on the destination's surface (a newborn on a
        sparse place is pushed up to 0.66 r off it by the one neighbour it has there, and
        fill_r = 0.6 let it be removed and grown again for ever)."""
        s = self.system
        if idx.size == 0:
            return np.zeros(0, dtype=bool)
        reach = R11 * s.sizes[idx]
        return _bounded_distance(self._dst.tree, s.positions[idx], reach) < reach

    def _small_piece_limit(self) -> float:
        """Pieces of fewer particles than this are specks to the small-piece stray rule."""
        p = self.params
        return max(p.stray_component, p.stray_piece * self._dst_min_component)

    def _refine(self, arrived: np.ndarray) -> int:
        """Split arrived multi-particle sets into 1:1 pairs (nearest assignment); returns splits."""
        from scipy.optimize import linear_sum_assignment

        s = self.system
        self._refresh_destination_sets()
        cnt_s = np.bincount(self.pair_of[self.pair_of >= 0], minlength=self.n_pairs)
        arr = np.zeros(self.n_pairs, dtype=bool)
        arr[:min(arrived.size, self.n_pairs)] = arrived[:self.n_pairs]
        multi = np.flatnonzero(arr & (cnt_s >= 2) & (self.dst_count >= 2))
        if multi.size == 0:
            return 0
        so = np.argsort(self.pair_of, kind="stable")
        sb = np.searchsorted(self.pair_of[so], np.arange(self.n_pairs + 1))
        do = np.argsort(self.dst_pair, kind="stable")
        db = np.searchsorted(self.dst_pair[do], np.arange(self.n_pairs + 1))
        new_src, new_dst, parents = [], [], []
        for k in multi:  # once per set: a set is split the first time it arrives
            si, dj = so[sb[k]:sb[k + 1]], do[db[k]:db[k + 1]]
            cost = np.linalg.norm(s.positions[si][:, None] - self._dst.positions[dj][None], axis=2)
            r, c = linear_sum_assignment(cost)
            new_src.append(si[r[1:]])
            new_dst.append(dj[c[1:]])
            parents.append(np.full(len(r) - 1, k))
        src_i, dst_j, par = np.concatenate(new_src), np.concatenate(new_dst), np.concatenate(parents)
        ids = self.n_pairs + np.arange(len(src_i))
        self.pair_of[src_i] = ids
        self.orphan[src_i] = False
        self.dst_pair[dst_j] = ids
        self.src_sweep = np.concatenate([self.src_sweep, self.src_sweep[par]])
        self.dst_sweep = np.concatenate([self.dst_sweep, self.dst_sweep[par]])
        self._resid = np.concatenate([self._resid, np.full(len(ids), np.inf)])
        self._refresh_destination_sets()
        return len(ids)

    def _event_pass(self, sim: Simulation) -> tuple[int, int]:
        p = self.params
        s = sim.system
        born = died = 0
        # death (§4.2.6): orphaned or unmatched and tightly surrounded
        cand = self.orphan | (self.pair_of < 0)
        died += self._remove_particles(deaths(s.positions, s.sizes, cand, p.death_beta, p.death_count,
                                              pairs_fn=self._ev.pairs))
        if self._fusing:
            died += self._fuse_walls()
        died += self._strays(small_components=True)
        resid = self._resid if self._resid.shape[0] == self.n_pairs else np.full(self.n_pairs, np.inf)
        arrived = np.nan_to_num(resid, nan=np.inf) < p.arrive_r * R11
        if self._hold_from is not None:
            # under the cover hold every set counts as arrived: balance and refine bring
            # each to one source particle per destination particle (a set of two large
            # destination discs has its centre 1.5 r(1,1) from either, never "arrived")
            arrived[:] = True
        # stacked (beyond the thesis): once the morph has nearly arrived, a particle still
        # far from its target while another particle holds that target sits on top of the
        # surface; it leaves and balance grows its set back where there is room
        late = self._late()
        if p.balance and late and self._resid.shape[0] == self.n_pairs:
            ok = self.pair_of >= 0
            tgt = self.dst_center[np.where(ok, self.pair_of, 0)]
            own = np.linalg.norm(s.positions - tgt, axis=1)
            far = ok & (own > p.stacked_r * R11 * s.sizes)
            if far.any():
                idx = np.flatnonzero(far)
                d = nearest(s.positions, tgt[idx])[0]
                dead = np.zeros(s.n, dtype=bool)
                dead[idx[d < 0.5 * R11 * s.sizes[idx]]] = True
                died += self._remove_particles(dead)
            # inverted (beyond the thesis): a particle that this late still faces away from
            # the destination particle nearest to it is on a patch its neighbours'
            # alignment holds inside out (or one left in no pair, which no morph force
            # turns); it leaves, and balance or fill grows the place back with the
            # destination's normal
            j = self._dst.tree.query(s.positions, workers=query_workers(s.n))[1]
            inv = np.einsum("ij,ij->i", s.normals, self._dst.normals[j]) < 0.0
            if inv.any() and not inv.all():
                died += self._remove_particles(inv)
        # balance (beyond the thesis): arrived sets take the size of their destination set
        grow_ok = arrived | (late & (np.nan_to_num(resid, nan=np.inf) < p.birth_parent_r * R11))
        if p.balance and grow_ok.any():
            cnt_s, src_c = set_means(self.pair_of, s.positions, self.n_pairs)
            over = arrived & (cnt_s > self.dst_count)
            if over.any():
                lab = np.where(self.pair_of >= 0, self.pair_of, 0)
                elig = (self.pair_of >= 0) & over[lab]
                if elig.any():
                    close = self._ev.pairs(s.positions, s.sizes, 1.0)
                    crowd = np.bincount(close.ravel(), minlength=s.n).astype(np.float64)
                    pick = pick_per_set(lab, crowd + 1000.0 * self.orphan, elig)
                    dead = np.zeros(s.n, dtype=bool)
                    dead[pick] = True
                    gone = self._remove_particles(dead)
                    died += gone
                    if gone:
                        cnt_s, src_c = set_means(self.pair_of, s.positions, self.n_pairs)
            # a set short of source particles may never arrive (one particle cannot sit at
            # the middle of two destination sites the sheet already holds apart): once the
            # morph has nearly arrived, it grows as soon as it is as close as a set that
            # may grow by §4.2.5 (birth_parent_r), else the deficit stays a hole
            under = grow_ok & (cnt_s > 0) & (self.dst_count > cnt_s)
            if under.any():
                dlab = np.where(self.dst_pair >= 0, self.dst_pair, 0)
                elig = (self.dst_pair >= 0) & under[dlab]
                dist = np.linalg.norm(self._dst.positions - src_c[dlab], axis=1)
                pick = pick_per_set(dlab, dist, elig)
                if pick.size:
                    near = nearest(s.positions, self._dst.positions[pick])[0]
                    ok = near > p.balance_clearance_r * R11 * self._dst.sizes[pick]
                    pick = pick[ok]
                    born += self._add_particles(self._dst.positions[pick], self._dst.normals[pick],
                                                self._dst.sizes[pick], self.dst_pair[pick], pick)
        # refine (beyond the thesis): an arrived set of several particles is split into
        # one-to-one pairs by the nearest assignment, since EQ 3 only moves a set's center
        if p.refine and arrived.any():
            self._refine(arrived)
        # repair (beyond the thesis): late, pairs held off their places trade places
        # (once the sheet holds the destination's count and every place has a pair: before
        # that the fill is still growing it, and a trade sends particles across its gaps)
        if (p.repair_r > 0 and self.eps >= p.eps_max and self.macro_fraction >= 1.0
                and sim.iteration % p.repair_every == 0
                and abs(s.n - self._dst.n) <= p.settle_count * self._dst.n
                and not (self.dst_pair < 0).any()):
            self._repair()
        # birth (§4.2.5)
        if p.birth and (self.dst_pair < 0).any():
            # balance and refine above may have added pairs: they have not arrived (inf)
            r_ok = np.full(self.n_pairs, np.inf)
            r_ok[:resid.shape[0]] = np.nan_to_num(resid, nan=np.inf)
            may_grow = (r_ok < p.birth_parent_r * R11) if p.birth_parent_r > 0 else np.ones(self.n_pairs, bool)
            wide = neighbor_pairs(s.positions, s.sizes, cutoff=WIDE_R)
            self._wide = (wide, self._mutations, s.n, self._ev.removals)   # stretch's candidates
            pos, nrm, sz, parent, dj = births(s.positions, s.normals, s.sizes, self.pair_of,
                                              self.n_pairs, self._dst, self.dst_pair,
                                              self.src_sweep, p, may_grow=may_grow,
                                              dst_sweep=self.dst_sweep, wide_pairs=wide)
            n_b = self._add_particles(pos, nrm, sz, parent, dj)
            born += n_b
            if n_b:
                self._last_thesis_birth = sim.iteration
        # adoption (beyond the thesis): unmatched destination particles join an arrived set
        unmatched = self.dst_pair < 0
        self._unmatched_since[~unmatched] = sim.iteration
        if unmatched.any() and (p.adopt_after or self._freed.any()):
            waited = (sim.iteration - self._unmatched_since >= p.adopt_after) if p.adopt_after else False
            want = self._freed | waited
            off, nbr = self._dst.neighbor_csr
            a = np.repeat(np.arange(self._dst.n), np.diff(off))
            arrived = np.concatenate([arrived, np.zeros(self.n_pairs - arrived.size, bool)])
            ok = unmatched[a] & want[a] & (self.dst_pair[nbr] >= 0)
            # (a place freed by a stray, on a nearest-particle map, joins a neighbor's set
            # at once, arrived or not: its set grows it back by stretching as it spreads)
            ok[ok] &= arrived[self.dst_pair[nbr[ok]]] | (self._nearest & self._freed[a[ok]])
            if ok.any():
                a, b = a[ok], nbr[ok]
                first = np.unique(a, return_index=True)[1]
                self.dst_pair[a[first]] = self.dst_pair[b[first]]
            # a destination particle with no matched neighbor within neighbor_r (a lone
            # one, or a pair of places only each other's neighbors) has no neighbor set
            # to join: it joins the arrived set of its nearest source particle
            a_all = np.repeat(np.arange(self._dst.n), np.diff(off))
            matched_nbrs = np.bincount(a_all[self.dst_pair[nbr] >= 0], minlength=self._dst.n)
            lone = np.flatnonzero((self.dst_pair < 0) & want & (matched_nbrs == 0))
            if lone.size and s.n:
                near = nearest(s.positions, self._dst.positions[lone])[1]
                k = self.pair_of[near]
                ok = k >= 0
                ok[ok] &= arrived[k[ok]]
                self.dst_pair[lone[ok]] = k[ok]
            self._freed &= self.dst_pair < 0
        # fill (beyond the thesis, after §4.2.5): once the morph has nearly arrived, a
        # destination particle with no particle near it for fill_after iterations faces an
        # empty source region, and one is born at its place
        born += self._fill(late, self.eps >= p.eps_max)
        # stretching (beyond the thesis, §5.6.2): a spreading sheet stays dense
        self._refresh_destination_sets()
        born += self._stretch_births()
        self._refresh_destination_sets()
        return born, died

    def _repair(self) -> int:
        """Trade destination particles among one-to-one pairs held off their places
        (``MorphParams.repair_r``); returns how many source particles changed pair.

        The particles of one-to-one pairs more than arrive_r from their destination
        particle, and every one-to-one particle within repair_r x r(1,1) s of them, are
        assigned their places anew (the places they hold between them) by the least sum
        of squared distances: a sparse bipartite matching over the places within reach of
        each particle, its own always among them, so a full assignment exists.
        """
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import min_weight_full_bipartite_matching
        from scipy.spatial import cKDTree

        p = self.params
        s = self.system
        if self._resid.shape[0] != self.n_pairs or s.n == 0:
            return 0
        self._refresh_destination_sets()
        ok = self.pair_of >= 0
        cnt_s = np.bincount(self.pair_of[ok], minlength=self.n_pairs)
        lab = np.where(ok, self.pair_of, 0)
        single = ok & (cnt_s[lab] == 1) & (self.dst_count[lab] == 1)
        off = single & (np.nan_to_num(self._resid, nan=0.0)[lab] > p.arrive_r * R11)
        if not off.any():
            return 0
        cand = np.flatnonzero(single)
        reach = p.repair_r * R11 * s.sizes
        far = float(reach.max())
        # the one-to-one particles within reach of an off one, and the places within
        # reach of each of those (a one-particle set's center is its destination particle)
        d = cKDTree(s.positions[off]).sparse_distance_matrix(
            cKDTree(s.positions[cand]), far, output_type="coo_matrix")
        rows = np.union1d(np.flatnonzero(off), cand[d.col[d.data <= reach[off][d.row]]])
        sets = self.pair_of[rows]
        pos, places = s.positions[rows], self.dst_center[sets]
        d = cKDTree(pos).sparse_distance_matrix(cKDTree(places), far, output_type="coo_matrix")
        near = d.data <= reach[rows][d.row]
        # (each particle's own place, within reach or not; +1 keeps every weight an edge)
        row = np.concatenate([d.row[near], np.arange(rows.size)])
        col = np.concatenate([d.col[near], np.arange(rows.size)])
        key = np.unique(row * rows.size + col)
        row, col = key // rows.size, key % rows.size
        w = 1.0 + np.sum((pos[row] - places[col]) ** 2, axis=1) / (R11 * R11)
        graph = csr_matrix((w, (row, col)), shape=(rows.size, rows.size))
        r, c = min_weight_full_bipartite_matching(graph)
        new = sets.copy()
        new[r] = sets[c]
        moved = int(np.sum(new != sets))
        if moved:
            self.pair_of[rows] = new
        return moved

    def _fill(self, late: bool, stalled: bool = False) -> int:
        """Grow a particle at destination places the sheet leaves uncovered.

        Late (or ``stalled``: eps at eps_max) every place uncovered for fill_after
        iterations is due; otherwise, once the macro is done, the front fill's places
        (``MorphParams.fill_front_after``). Before the morph is late at most
        fill_front_max_fraction of the count is born per event, nearest the sheet first.

        A destination particle j is uncovered when no source particle lies within
        fill_r x r(1,1) s_j of it. Late in the morph (mean residual under twice the
        tolerance) such a place is a vacancy the sheet closed around (the particles
        nearby are one short and sit compressed around it, each held by its neighbors
        short of its own target), not a particle on its way. After fill_after iterations
        a newborn takes j's place and normal and forms a one-to-one pair with j; the set j
        left keeps its other destination particles, or, when j was its only one, its
        source particles join the set of their nearest destination particle, where balance
        removes one if that set now holds too many (death handles the overcrowding).
        Returns the particles born.
        """
        from scipy.spatial import cKDTree

        p = self.params
        s = self.system
        it = self.iteration
        front = p.fill_front_after > 0 and self.macro_fraction >= 1.0
        if p.fill_r <= 0 or s.n == 0 or not (late or stalled or front):
            self._covered_at[:] = it
            self._uncovered = 0
            return 0
        dpos = self._dst.positions
        tree = cKDTree(s.positions)
        # (covered or not needs only the bounded distance; the places due below get
        # their exact nearest)
        reach = p.fill_r * R11 * self._dst.sizes
        d = _bounded_distance(tree, dpos, reach)
        unc = d > reach
        never = np.iinfo(np.int64).max
        self._covered_from[unc] = never
        self._covered_from[~unc & (self._covered_from == never)] = it
        self._covered_at[~unc] = it
        self._uncovered = int(unc.sum())
        if late or stalled:
            due = np.flatnonzero(unc & (it - self._covered_at >= p.fill_after))
        else:
            # the front: long uncovered beside a place long covered (fill_front_after)
            off, nbr = self._dst.neighbor_csr
            held = (self._covered_from != never) & (it - self._covered_from >= p.fill_front_after)
            beside = np.zeros(self._dst.n, dtype=bool)
            beside[np.repeat(np.arange(self._dst.n), np.diff(off))[held[nbr]]] = True
            due = np.flatnonzero(unc & beside & (it - self._covered_at >= p.fill_front_after))
        nearest = np.full(self._dst.n, -1, dtype=np.int64)
        if due.size:
            d[due], nearest[due] = tree.query(dpos[due], workers=query_workers(due.size))
        if not (late or stalled) and due.size:
            # a front birth joins the sheet: it has a sheet's neighbors at once
            near = tree.query_ball_point(dpos[due], p.stray_r * R11 * self._dst.sizes[due],
                                         return_length=True)
            due = due[near >= p.stray_neighbors]
            if self._hetero and due.size:
                # and it lies on the sheet: within half a spacing of the tangent plane
                # of the source particle nearest to it
                k = nearest[due]
                h = np.einsum("ij,ij->i", dpos[due] - s.positions[k], s.normals[k])
                due = due[np.abs(h) <= 0.5 * R11 * float(self._dst.sizes.min())]
        cap = max(1, int(p.fill_front_max_fraction * s.n))
        if not late and due.size > cap:   # still far from arrived: a few per event, nearest first
            due = due[np.argsort(d[due], kind="stable")[:cap]]
        if due.size == 0:
            return 0
        # two uncovered neighbors in one hole both get a particle (they are a spacing
        # apart); only places closer than fill_r to an earlier one are left for later
        if due.size > 1:
            close = cKDTree(dpos[due]).query_pairs(p.fill_r * R11 * float(self._dst.sizes[due].min()),
                                                   output_type="ndarray")
            if close.size:
                drop = np.zeros(due.size, dtype=bool)
                drop[np.max(close, axis=1)] = True
                due = due[~drop]
        old = self.dst_pair[due].copy()
        near_pair = self.pair_of[nearest[due]]
        parent = np.where(old >= 0, old, np.maximum(near_pair, 0))
        n = self._add_particles(dpos[due], self._dst.normals[due], self._dst.sizes[due], parent, due)
        # a set that gave up its last destination particle has no target left: its source
        # particles join the set of their nearest destination particle (not a filled
        # place); where that set then holds too many, balance removes the most crowded
        dcount = np.bincount(self.dst_pair[self.dst_pair >= 0], minlength=self.n_pairs)
        lost = np.unique(old[old >= 0])
        lost = lost[dcount[lost] == 0]
        if lost.size:
            filled = np.zeros(self._dst.n, dtype=bool)
            filled[due] = True
            self._join_nearest_set(np.flatnonzero(np.isin(self.pair_of, lost)), exclude=filled)
        self._covered_at[due] = it
        return n

    def _join_nearest_set(self, idx: np.ndarray, exclude: np.ndarray | None = None) -> None:
        """Source particles ``idx`` join the set of their nearest matched destination particle.

        They join as orphans (§4.2.3), so balance thins an overfull set by them first and
        death (§4.2.6) may take them. Only destination particles in a pair (and not in
        ``exclude``, (Nd,) bool) count: an unmatched one has no set, and a source particle
        joining "its" set would end in no pair, feel no morph force and stay wherever it
        stood, off the sheet.
        """
        from scipy.spatial import cKDTree

        if idx.size == 0:
            return
        ok = self.dst_pair >= 0
        if exclude is not None:
            ok &= ~exclude
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            return
        j = cand[cKDTree(self._dst.positions[cand]).query(self.system.positions[idx])[1]]
        self.pair_of[idx] = self.dst_pair[j]
        self.orphan[idx] = True
