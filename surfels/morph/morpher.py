"""Morph: macro + micro morph per frame, convergence, frame output (thesis §4.0-4.3).

The micro morph runs in the destination's frame: the source is first mapped by the
macro transform (§4.1), the correspondence is computed there (§4.2.1-4.2.3), and every
iteration adds the morph forces and runs the ordinary physics step (§4.2.4). Frame i is
shown after fraction i / macro_frames of the macro transform (§4.0: "the i-th step model
in the micro morph in the i-th position of the macro transformation"), so the object
turns and moves incrementally while it changes shape.

Beyond the thesis: an eps schedule (eps grows by eps_growth when the mean residual has
not fallen for a window) breaks the force deadlock of §4.3 / figure 6; automatic seeds
(correspond.auto_seeds) need no user input; sizes interpolate towards the destination
set's sizes (heterogeneous morphs, thesis §10).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from numba import njit

from ..errors import ValidationError
from ..params import Params
from ..physics.simulation import Simulation
from ..system import R11, ParticleSystem
from ..physics.neighbors import neighbor_pairs
from .correspond import (Correspondence, auto_seeds, components, correspond, full_neighbors,
                         nearest_correspond)
from .graph import EventPairs, stray_graph
from .macro import MacroTransform, eigen_align, rigid_align
from .looks import MorphLooks
from .micro import (WIDE_R, births, deaths, hold_on, morph_forces, one_to_one, rank_in_set,
                    room_sizes, set_means, size_step, update_sweeps)
from .params import MorphParams


@dataclass
class MorphRecord:
    """Per-iteration history of a morph (for figures and tests); lists of equal length."""

    iteration: list = field(default_factory=list)
    eps: list = field(default_factory=list)
    residual_mean: list = field(default_factory=list)
    residual_max: list = field(default_factory=list)
    residual_q: list = field(default_factory=list)
    count: list = field(default_factory=list)
    births: list = field(default_factory=list)
    deaths: list = field(default_factory=list)
    max_move: list = field(default_factory=list)

    def as_arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


@dataclass
class MorphResult:
    """Outcome of ``Morph.run``.

    Attributes:
        final: the last frame (display frame = destination frame).
        iterations: iterations run.
        converged: whether the convergence criterion was met before max_iterations.
        frames: paths of the written frames (empty when none were written).
        record: per-iteration history.
        frame_components: component count of every written / sampled frame.
        seconds: wall time of the run.
    """

    final: ParticleSystem
    iterations: int
    converged: bool
    frames: list
    record: MorphRecord
    frame_components: list
    seconds: float

    def summary(self) -> str:
        r = self.record
        return (f"{'converged' if self.converged else 'stopped'} after {self.iterations} iterations "
                f"in {self.seconds:.1f} s: {self.final.n} particles, "
                f"{int(np.sum(r.births))} born, {int(np.sum(r.deaths))} removed, "
                f"residual {r.residual_mean[-1] / R11 if r.residual_mean else float('nan'):.3f} r(1,1), "
                f"eps {r.eps[-1] if r.eps else float('nan'):.3g}")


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


class _Destination:
    def __init__(self, system: ParticleSystem, neighbor_r: float):
        self.positions = np.ascontiguousarray(system.positions)
        self.normals = np.ascontiguousarray(system.normals)
        self.sizes = np.ascontiguousarray(system.sizes)
        self.n = system.n
        self.neighbor_csr = full_neighbors(self.positions, self.sizes, neighbor_r, self.normals)
        # (Nd, 7) positions, normals, sizes side by side: the set means' one pass
        self.stacked = np.ascontiguousarray(np.column_stack([self.positions, self.normals,
                                                             self.sizes]))
        from scipy.spatial import cKDTree

        self.tree = cKDTree(self.positions)


class Morph:
    """Morph ``source`` into ``destination`` (thesis §4).

    Args:
        source, destination: the two particle systems (not modified).
        params: MorphParams (thesis defaults); keyword overrides may be passed too.
        physics: the particle physics Params for the morphing system.
        seeds: seed pairs (``Seed`` or (i, j[, source_sweep[, destination_sweep]]),
            0-based). None picks them automatically after macro alignment.
        macro_particles: (i, j) chosen particles for RIGID macro alignment.
        **overrides: MorphParams fields, e.g. ``epsilon=0.05``.

    Attributes:
        system: the morphing source in the destination's frame (``Simulation.system``).
        simulation: the Simulation that runs it.
        macro: the MacroTransform.
        correspondence: the Correspondence computed at construction.
        record: MorphRecord of every iteration so far.
        eps: the current morph coefficient (the schedule raises it).
    """

    def __init__(self, source: ParticleSystem, destination: ParticleSystem,
                 params: MorphParams | None = None, physics: Params | None = None,
                 seeds=None, macro_particles: tuple[int, int] | None = None, **overrides):
        if not isinstance(source, ParticleSystem) or not isinstance(destination, ParticleSystem):
            raise ValidationError("Morph needs a source and a destination ParticleSystem")
        if source.n == 0 or destination.n == 0:
            raise ValidationError(f"cannot morph: source has {source.n} particles and destination "
                                  f"{destination.n}; both need at least one")
        self.params = (params or MorphParams()).replace(**overrides) if overrides else (params or MorphParams())
        p = self.params
        self.destination = destination.copy()
        self._dst = _Destination(self.destination, p.neighbor_r)
        self._dst_walls = np.zeros(self._dst.n, dtype=bool)
        self._fusing = p.fuse_r > 0 and (float(np.sum(source.sizes ** 2))
                                         > p.fuse_ratio * float(np.sum(self._dst.sizes ** 2)))
        if self._fusing:
            dp = neighbor_pairs(self._dst.positions, self._dst.sizes, cutoff=p.fuse_r)
            if len(dp):
                o = np.einsum("ij,ij->i", self._dst.normals[dp[:, 0]], self._dst.normals[dp[:, 1]]) < -0.5
                self._dst_walls[dp[o].ravel()] = True
        # ---- macro (§4.1)
        if p.macro == "eigen":
            self.macro = eigen_align(source, destination)
        elif p.macro == "rigid":
            self.macro = rigid_align(source, destination, *(macro_particles or (None, None)))
        else:
            self.macro = MacroTransform.identity(source.centroid)
            self.macro.dst_centroid = self.macro.src_centroid.copy()
        # a macro transform that moves nothing visible (under half a spacing, 1 degree)
        # is done at once: it neither paces the frames nor delays convergence
        travel = float(np.linalg.norm(self.macro.dst_centroid - self.macro.src_centroid))
        self._macro_trivial = (travel < 0.5 * R11 * float(source.sizes.min())
                               and self.macro.angle_deg < 1.0)
        sys_ = source.copy()
        sys_.positions = self.macro.apply(sys_.positions)
        rot = self.macro.rotation
        sys_.normals = sys_.normals @ rot.T
        sys_.velocities = sys_.velocities @ rot.T
        sys_.normal_velocities = sys_.normal_velocities @ rot.T
        sys_.active[:] = True
        self.system = sys_
        # ---- correspondence (§4.2.1-4.2.3)
        self._nearest = p.correspondence == "nearest" and seeds is None
        if self._nearest:
            self.correspondence: Correspondence = nearest_correspond(sys_, self.destination)
        else:
            auto = seeds is None
            if auto:
                seeds = auto_seeds(sys_, self.destination)
            self.correspondence = correspond(sys_, self.destination, seeds, wedges=p.wedges,
                                             neighbor_r=p.neighbor_r)
            unmatched = float(np.mean(self.correspondence.dst_pair < 0))
            if auto and p.correspondence == "auto" and unmatched > p.auto_unmatched:
                self.correspondence = nearest_correspond(sys_, self.destination)
                self._nearest = True
        c = self.correspondence
        self.pair_of = c.src_pair.copy()
        self.orphan = c.orphan.copy()
        self.dst_pair = c.dst_pair.copy()
        self.src_sweep = c.src_sweep.copy()
        self.dst_sweep = c.dst_sweep.copy()
        self._refresh_destination_sets()
        # ---- physics
        self.simulation = Simulation(sys_, physics)
        self.simulation.hooks.append(self._hook)
        self.eps = float(p.epsilon)
        # growing and shrinking by area (sum of s^2): a merged destination has fewer,
        # larger particles for the same surface
        self._dst_area = float(np.sum(self._dst.sizes ** 2))
        self._growing = (p.growing_ratio > 0
                         and self._dst_area > p.growing_ratio * float(np.sum(source.sizes ** 2)))
        if self._growing:
            self.eps = min(self.eps, float(p.growing_epsilon))   # a growing morph (figure 9)
        self.record = MorphRecord()
        self._births = 0
        self._deaths = 0
        self._last_pos: np.ndarray | None = None
        self._window_ref = np.inf
        self._last_birth_iter = -10 ** 9
        self._last_death_iter = -10 ** 9
        self._last_thesis_birth = 0
        self._freed = np.zeros(self._dst.n, dtype=bool)
        self._unmatched_since = np.zeros(self._dst.n, dtype=np.int64)
        self._covered_at = np.zeros(self._dst.n, dtype=np.int64)
        self._covered_from = np.full(self._dst.n, np.iinfo(np.int64).max, dtype=np.int64)
        self._uncovered = 0
        self._born_at = np.full(sys_.n, -10 ** 9, dtype=np.int64)
        self._stray_debt = 0
        self._loose_now = 0.0   # share of particles with < stray_neighbors within stray_r
        self._ev: EventPairs | None = None   # the neighbour view from _after_step to the next event pass
        self._ev_at = -1                     # the iteration it was opened at
        self._wide = None                    # births' wide pairs and the mutation count then
        self._mutations = 0                  # particle additions / removals so far
        lab = components(self._dst.positions, self._dst.sizes)
        pieces = np.bincount(lab)
        self._dst_min_component = int(pieces.min())
        self._dst_max_component = int(pieces.max())
        self._dst_closed = False
        self._dst_sparse = np.zeros(self._dst.n, dtype=bool)
        self._speck_tree = None
        if self.params.stray_r > 0:
            # a destination whose particles nearly all sit in a sheet (3+ neighbors): real
            # data has a few loose particles and specks, a corner of an open sheet many
            dpairs = neighbor_pairs(self._dst.positions, self._dst.sizes, cutoff=self.params.stray_r)
            dcount = np.bincount(dpairs.ravel(), minlength=self._dst.n)
            self._dst_sparse = dcount < self.params.stray_neighbors
            self._dst_closed = bool(np.mean(self._dst_sparse) <= self.params.stray_dst_loose)
            # the destination's own specks (pieces the small-piece rule would remove) and
            # lone particles: a source particle standing on one is where it should be
            speck = (pieces[lab] < self._small_piece_limit()) | (dcount == 0)
            if speck.any():
                from scipy.spatial import cKDTree

                self._speck_tree = cKDTree(self._dst.positions[speck])
                self._speck_size = float(self._dst.sizes[speck].max())
        self._dst_loose = float(np.mean(self._dst_sparse))
        self._resid = np.zeros(0)
        self._arrival = 0.0 if self.params.micro else 1.0
        # the cover hold of a heterogeneous morph (MorphParams.cover_hold): the iteration
        # it started at and the largest offset, tilt and size gap then
        self._hold_from: int | None = None
        self._hold_start: tuple[float, float, float] | None = None
        # colors / attributes blended by each particle's progress (issue 23; None: no looks)
        self._looks = MorphLooks.start(sys_, self.destination)
        if self._looks is not None:
            self._looks.measure(self)

    # ------------------------------------------------------------------ state
    @property
    def n_pairs(self) -> int:
        return int(self.src_sweep.shape[0])

    @property
    def iteration(self) -> int:
        return self.simulation.iteration

    def _refresh_destination_sets(self) -> None:
        n = self.n_pairs
        # one pass over the destination for the three means (each column's sum is added
        # in index order, as three set_means calls add it)
        self.dst_count, means = set_means(self.dst_pair, self._dst.stacked, n)
        self.dst_center = np.ascontiguousarray(means[:, 0:3])
        nrm = means[:, 3:6]
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        self.dst_normal = np.where(ln > 1e-12, nrm / np.maximum(ln, 1e-12), nrm)
        self.dst_size = np.ascontiguousarray(means[:, 6])
        self._hetero = bool(np.ptp(np.concatenate([self.system.sizes, self._dst.sizes])) > 1e-9)

    @property
    def macro_fraction(self) -> float:
        mf = self.params.macro_frames
        return 1.0 if mf == 0 or self._macro_trivial else min(1.0, self.iteration / mf)

    @property
    def arrival(self) -> float:
        """0..1: how far the shape has arrived, by its mean residual (never falls).

        0 until the macro is done and the mean pair residual has stayed under final_r x
        r(1,1) for a stall_window of iterations, 1 once it has stayed under the
        tolerance; linear between, and rising by at most 1 / (4 stall_window) per
        iteration (so the shown centroid eases onto the state's own over several frames).
        """
        return self._arrival

    def _update_arrival(self) -> None:
        p = self.params
        r = self.record
        if self.macro_fraction < 1.0 or len(r.residual_mean) < p.stall_window:
            return
        span = max(p.final_r - p.tolerance_r, 1e-9)
        a = (p.final_r - max(r.residual_mean[-p.stall_window:]) / R11) / span
        a = min(float(np.clip(a, 0.0, 1.0)), self._arrival + 0.25 / p.stall_window)
        self._arrival = max(self._arrival, a)

    def frame(self, drift: float | None = None) -> ParticleSystem:
        """The current frame as shown: micro state placed at the current macro fraction.

        The macro transform carries the object (§4.0): its centroid is shown on the
        straight line from the source's to the destination's, at the macro's pace, and
        held there while the micro morph reshapes it about that centroid, so the frames
        do not jump as particles are born or removed on one side. Its own centroid's
        offset from the destination's shows as the shape arrives (``arrival``), so the
        converged frame is the micro state itself.

        Args:
            drift: override of that share (1: the micro state's own centroid).
        """
        s = self.system.copy()
        s.scale = self.destination.scale   # shown in the destination's units
        if self._looks is not None and self._converged_now():
            self._looks.paint(s, done=True)   # a converged morph shows the destination's looks
        f = self.macro_fraction
        center = s.positions.mean(axis=0) if s.n else None
        s.positions = self.macro.display(s.positions, f, center=center,
                                         drift=self._arrival if drift is None else drift)
        s.normals = self.macro.display_vectors(s.normals, f)
        s.velocities = self.macro.display_vectors(s.velocities, f)
        s.normal_velocities = self.macro.display_vectors(s.normal_velocities, f)
        return s

    @property
    def unmatched_destination(self) -> int:
        return int((self.dst_pair < 0).sum())

    # ------------------------------------------------------------------ events
    def _add_particles(self, pos, nrm, sz, parent, dst_j) -> int:
        """Append source particles, each in a new pair with destination particle dst_j."""
        if len(pos) == 0:
            return 0
        s = self.system
        s.add(pos, nrm, sz)
        self._mutations += 1
        if self._ev is not None:
            self._ev.added()
        if self._looks is not None:   # a newborn takes its parent set's look and blend
            self._looks.born(self, parent, pos)
        new_pairs = self.n_pairs + np.arange(len(pos))
        self.pair_of = np.concatenate([self.pair_of, new_pairs])
        self.orphan = np.concatenate([self.orphan, np.zeros(len(pos), bool)])
        self._born_at = np.concatenate([self._born_at, np.full(len(pos), self.iteration)])
        self.dst_pair[dst_j] = new_pairs
        self.src_sweep = np.concatenate([self.src_sweep, self.src_sweep[parent]])
        self.dst_sweep = np.concatenate([self.dst_sweep, self.dst_sweep[parent]])
        if self._last_pos is not None:
            self._last_pos = np.concatenate([self._last_pos, pos])
        self._resid = np.concatenate([self._resid, np.full(len(pos), np.inf)])
        return len(pos)

    def _stretch_births(self) -> int:
        """Keep a spreading source sheet dense (MorphParams.stretch_lower); returns births."""
        from ..growth import stretch_sites

        p = self.params
        s = self.system
        if p.stretch_lower <= 0 or s.n < 2:
            return 0
        cnt_s = np.bincount(self.pair_of[self.pair_of >= 0], minlength=self.n_pairs)
        deficit = self.dst_count - cnt_s

        def lack(pairs):
            """(M,) the larger deficit of the two ends' sets, and that set."""
            pa, pb = self.pair_of[pairs[:, 0]], self.pair_of[pairs[:, 1]]
            da = np.where(pa >= 0, deficit[np.maximum(pa, 0)], -np.inf)
            db = np.where(pb >= 0, deficit[np.maximum(pb, 0)], -np.inf)
            return np.maximum(da, db), np.where(da >= db, pa, pb)

        def rank(pairs, gap):   # the sets that lack most, widest openings first
            return np.lexsort((-gap, -lack(pairs)[0]))

        # (births' wide pairs are stretch's candidates' pairs while no particle came or went)
        wide = (self._wide[0] if self._wide is not None and self._wide[1] == self._mutations
                and p.stretch_upper == WIDE_R else None)
        pairs, mid, nm, sz, gap = stretch_sites(
            s, p.stretch_lower, p.stretch_upper, max_angle=60.0,
            clearance=p.stretch_clearance_r, exclude=lambda pr: lack(pr)[0] < 1, priority=rank,
            pairs=wide)
        if pairs.shape[0] == 0:
            return 0
        room, target = lack(pairs)
        idx = rank(pairs, gap)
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

    def _remove_particles(self, dead: np.ndarray) -> int:
        """Remove particles; a pair left without source particles frees its destination set."""
        if not dead.any():
            return 0
        self._uncovered = -1   # unknown until the next event pass measures it
        self.system.remove(dead)
        keep = ~dead
        self._mutations += 1
        if self._ev is not None:
            self._ev.removed(keep)
        if self._looks is not None:
            self._looks.keep(keep)
        self.pair_of = self.pair_of[keep]
        self.orphan = self.orphan[keep]
        self._born_at = self._born_at[keep]
        alive = np.zeros(self.n_pairs, dtype=bool)
        alive[self.pair_of[self.pair_of >= 0]] = True
        gone = (self.dst_pair >= 0) & ~alive[np.where(self.dst_pair >= 0, self.dst_pair, 0)]
        self.dst_pair[gone] = -1
        if self._last_pos is not None:
            self._last_pos = self._last_pos[keep]
        return int(dead.sum())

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
        cnt_s, _ = set_means(self.pair_of, s.positions, self.n_pairs)
        k = self.pair_of[worse]
        over = (k >= 0) & (cnt_s[np.maximum(k, 0)] > self.dst_count[np.maximum(k, 0)])
        worse = np.unique(worse[over & ~self._dst_walls[j[worse]]])
        cap = min(spare, max(1, int(p.fuse_max_fraction * s.n)))
        if worse.size > cap:
            worse = worse[np.argsort(agree[worse], kind="stable")[:cap]]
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
            dead &= ~self._on_own_place()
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
            freed = np.isin(self.dst_pair, np.unique(self.pair_of[dead & (self.pair_of >= 0)]))
            spare = s.n - (1.0 + p.stray_budget) * self._dst.n
            n_spare = int(np.sum(dead & spare_orphans))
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

    def _late(self) -> bool:
        """The morph has nearly arrived: mean residual under twice the tolerance."""
        r = self.record
        return bool(r.residual_mean) and r.residual_mean[-1] < 2 * self.params.tolerance_r * R11

    def _on_own_place(self) -> np.ndarray:
        """(N,) bool: a particle within one spacing r(1,1) s of a destination particle: it
        stands on the destination's surface (a newborn on a sparse place is pushed up to
        0.66 r off it by the one neighbour it has there, and fill_r = 0.6 let it be removed
        and grown again for ever)."""
        s = self.system
        if s.n == 0:
            return np.zeros(0, dtype=bool)
        d = self._dst.tree.query(s.positions)[0]
        return d < R11 * s.sizes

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

    def _events(self, sim: Simulation) -> tuple[int, int]:
        """One event pass (death, strays, balance, refine, birth, adoption, fill,
        stretch); returns (born, died)."""
        s = sim.system
        # one neighbour structure for the pass: the simulation's list, seen through the
        # removals (deaths, strays, balance read their pairs off it while it holds them)
        # (the view the last _after_step opened still holds: nothing moved since)
        if self._ev is None or self._ev_at != sim.iteration or self._ev.orig.shape[0] != s.n:
            self._ev = EventPairs(sim.neighbor_list, s.positions, s.sizes)
        try:
            return self._event_pass(sim)
        finally:
            self._ev = None
            self._wide = None

    def _event_pass(self, sim: Simulation) -> tuple[int, int]:
        from scipy.spatial import cKDTree

        from .micro import pick_per_set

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
            from scipy.spatial import cKDTree

            ok = self.pair_of >= 0
            tgt = self.dst_center[np.where(ok, self.pair_of, 0)]
            own = np.linalg.norm(s.positions - tgt, axis=1)
            far = ok & (own > p.stacked_r * R11 * s.sizes)
            if far.any():
                idx = np.flatnonzero(far)
                d = cKDTree(s.positions).query(tgt[idx], k=1)[0]
                dead = np.zeros(s.n, dtype=bool)
                dead[idx[d < 0.5 * R11 * s.sizes[idx]]] = True
                died += self._remove_particles(dead)
            # inverted (beyond the thesis): a particle that this late still faces away from
            # the destination particle nearest to it is on a patch its neighbours'
            # alignment holds inside out (or one left in no pair, which no morph force
            # turns); it leaves, and balance or fill grows the place back with the
            # destination's normal
            j = self._dst.tree.query(s.positions)[1]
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
                    died += self._remove_particles(dead)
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
                    near = cKDTree(s.positions).query(self._dst.positions[pick])[0]
                    ok = near > p.balance_clearance_r * R11 * self._dst.sizes[pick]
                    pick = pick[ok]
                    born += self._add_particles(self._dst.positions[pick], self._dst.normals[pick],
                                                self._dst.sizes[pick], self.dst_pair[pick], pick)
        # refine (beyond the thesis): an arrived set of several particles is split into
        # one-to-one pairs by the nearest assignment, since EQ 3 only moves a set's center
        if p.refine and arrived.any():
            self._refine(arrived)
        # birth (§4.2.5)
        if p.birth and (self.dst_pair < 0).any():
            # balance and refine above may have added pairs: they have not arrived (inf)
            r_ok = np.full(self.n_pairs, np.inf)
            r_ok[:resid.shape[0]] = np.nan_to_num(resid, nan=np.inf)
            may_grow = (r_ok < p.birth_parent_r * R11) if p.birth_parent_r > 0 else np.ones(self.n_pairs, bool)
            wide = neighbor_pairs(s.positions, s.sizes, cutoff=WIDE_R)
            self._wide = (wide, self._mutations)   # stretch's candidates, if nothing changes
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
                near = cKDTree(s.positions).query(self._dst.positions[lone])[1]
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
        d, nearest = tree.query(dpos)
        unc = d > p.fill_r * R11 * self._dst.sizes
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
            if due.size:   # a front birth joins the sheet: it has a sheet's neighbors at once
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

    def _hook(self, sim: Simulation) -> None:
        p = self.params
        s = sim.system
        if not p.micro:
            self.record.iteration.append(sim.iteration)
            for name in ("eps", "residual_mean", "residual_max", "residual_q", "max_move"):
                getattr(self.record, name).append(self.eps if name == "eps" else 0.0)
            self.record.count.append(s.n)
            self.record.births.append(0)
            self.record.deaths.append(0)
            return
        born = died = 0
        if sim.iteration % p.event_every == 0 and sim.iteration > 0:
            born, died = self._events(sim)
            self._stray_debt = max(0, self._stray_debt - born)
            if born:
                self._last_birth_iter = sim.iteration
            if died:
                self._last_death_iter = sim.iteration
        self._pace(s.n, float(np.sum(s.sizes ** 2)))
        prm = sim.params
        gain = prm.damping / prm.dt
        u = float(s.sizes.min())
        max_step = p.max_step_r * R11 * s.sizes
        f, g, resid, _, src_n = morph_forces(s.positions, s.normals, s.sizes, self.pair_of,
                                            self.dst_center, self.dst_normal, self.eps,
                                            gain, max_step)
        # add_force takes user length units and scales by the unit length
        sim.add_force(f / (u * u), g)
        # (a sweep line moved by more than its remaining difference would be reflected)
        self.src_sweep = update_sweeps(self.src_sweep, self.dst_sweep, src_n, min(self.eps, 1.0))
        if self._hetero:
            self._grow_sizes(resid)
        self._resid = resid
        # record
        r = self.record
        move = 0.0
        if self._last_pos is not None and self._last_pos.shape == s.positions.shape:
            move = float(np.sqrt(np.max(np.sum((s.positions - self._last_pos) ** 2, axis=1))))
        self._last_pos = s.positions.copy()
        valid = resid[np.isfinite(resid)]
        r.iteration.append(sim.iteration)
        r.eps.append(self.eps)
        r.residual_mean.append(float(valid.mean()) if valid.size else 0.0)
        r.residual_max.append(float(valid.max()) if valid.size else 0.0)
        r.residual_q.append(float(np.quantile(valid, 0.98)) if valid.size else 0.0)
        r.count.append(s.n)
        r.births.append(born)
        r.deaths.append(died)
        r.max_move.append(move)
        self._update_arrival()
        # eps schedule (beyond §4.3): raise eps when the residual stopped falling
        w = p.stall_window
        if sim.iteration >= p.schedule_after and len(r.residual_mean) > w and sim.iteration % w == 0:
            now = r.residual_mean[-1]
            before = r.residual_mean[-1 - w]
            if now > p.stall_ratio * before and not self._meets_tolerance():
                cap = max(p.eps_final, p.eps_max) if now < p.final_r * R11 else p.eps_max
                self.eps = max(self.eps, min(cap, self.eps * p.eps_growth))

    def _grow_sizes(self, resid: np.ndarray) -> None:
        """Sizes one iteration towards their destination sets' (heterogeneous morphs,
        thesis §10; MorphParams.size_rate): until its set has arrived (residual under
        arrive_r) a size moves only as far as the room its neighbours leave
        (MorphParams.size_room, ``micro.size_step``)."""
        p = self.params
        s = self.system
        ok = self.pair_of >= 0
        k = self.pair_of[ok]
        target = self.dst_size[k]
        if p.size_room:
            room = room_sizes(s.positions, s.sizes)[ok]
            # an arrived set takes its destination's sizes (the destination's discs
            # overlap, packed closer than the natural spacing, to cover their surface)
            arrived = np.nan_to_num(resid[k], nan=np.inf) < p.arrive_r * R11
            room[arrived] = target[arrived]
            s.sizes[ok] = size_step(s.sizes[ok], target, p.size_rate, room)
        else:
            s.sizes[ok] += p.size_rate * (target - s.sizes[ok])

    def _pace(self, n: int, area: float) -> None:
        """The slow start of a growing morph and the slowdown of a torn sheet
        (MorphParams.growing_ratio, tear_slowdown): eps at growing_epsilon while they hold."""
        p = self.params
        if self._growing and self._dst_area <= p.growing_ratio * area:
            self._growing = False   # grown past 1 / growing_ratio of the area: full pace
            self.eps = max(self.eps, float(p.epsilon))
        if (p.tear_slowdown > 0 and not self._hetero and self.macro_fraction < 1.0
                and self.eps > p.growing_epsilon
                and (self._loose_now - self._dst_loose) * n > max(p.tear_slowdown * n, 10.0)):
            self.eps = float(p.growing_epsilon)   # torn: slow down while the sheet heals

    def _converged_now(self) -> bool:
        """The convergence test, and for a held heterogeneous morph its hold done."""
        if not self._meets_tolerance():
            return False
        return not self._holding() or self.iteration - self._hold_from >= self.params.cover_hold

    def _holding(self) -> bool:
        """Whether this morph ends under the cover hold (heterogeneous, hold on)."""
        p = self.params
        return self._hetero and p.micro and p.cover_hold > 0

    def _meets_tolerance(self) -> bool:
        """The convergence test before the cover hold (residuals, coverage, quiet events)."""
        p = self.params
        r = self.record
        if not r.residual_mean or self.macro_fraction < 1.0 or self.iteration < p.min_iterations:
            return False
        if not p.micro:
            return True
        if (r.residual_mean[-1] > p.tolerance_r * R11 or r.residual_q[-1] > p.tolerance_max_r * R11
                or (self.dst_pair < 0).any() or self._uncovered):
            return False
        if p.balance and p.fill_r <= 0:
            # (with fill on, coverage replaces this: a set short of source particles whose
            # destination places others' particles hold is bookkeeping, not a hole)
            cnt_s = np.bincount(self.pair_of[self.pair_of >= 0], minlength=self.n_pairs)
            if np.sum(np.maximum(self.dst_count - cnt_s, 0)) > 0.005 * self._dst.n:
                return False
        quiet = 4 * p.event_every
        if self.iteration - self._last_birth_iter < quiet or self.iteration - self._last_death_iter < quiet:
            return False
        return True

    @property
    def converged(self) -> bool:
        """Mean and max pair residual under tolerance, macro done, no recent births/deaths."""
        return self._converged_now()

    # ------------------------------------------------------------------ running
    def _after_step(self) -> None:
        """Per-iteration cleanup once the physics moved: strays leave before anyone looks."""
        if self.params.micro:
            # the list the step just used, seen through the strays' removals up to the
            # next event pass (positions do not move before it)
            s = self.system
            self._ev = EventPairs(self.simulation.neighbor_list, s.positions, s.sizes)
            self._ev_at = self.iteration
            n = self._strays(small_components=True)
            if n:
                self._refresh_destination_sets()
                if self.record.deaths:
                    self.record.deaths[-1] += n
            if self._holding():
                self._cover_hold()
        if self._looks is not None:
            self._looks.advance(self)

    def _cover_hold(self) -> None:
        """Hold the one-to-one pairs on their destination discs (MorphParams.cover_hold).

        Starts the first iteration the convergence test passes; from then on, after every
        physics step, each particle that is the only source particle of a set with one
        destination particle j is moved back to within a reach of j's centre, its normal
        to within a tilt of j's and its size to within a gap of j's (``micro.hold_on``).
        The reach falls linearly over cover_hold iterations from the largest offset of a
        held particle at the start to cover_hold_rad x j's radius, the tilt from the
        largest tilt to cover_hold_deg, the gap from the largest size gap to 0: the discs
        glide onto the covering arrangement the destination was settled into instead of
        jumping in the last frame, and the physics still moves them inside the slack.
        """
        p = self.params
        s = self.system
        if self._hold_from is None:
            if not self._meets_tolerance():
                return
            self._hold_from = self.iteration
        j_of = one_to_one(self.pair_of, self.dst_pair, self.n_pairs)
        i = np.flatnonzero(j_of >= 0)
        if i.size == 0:
            return
        j = j_of[i]
        pos, nrm, sz = s.positions[i], s.normals[i], s.sizes[i]
        a_pos, a_nrm, a_sz = self._dst.positions[j], self._dst.normals[j], self._dst.sizes[j]
        if self._hold_start is None:   # (the first iteration with a one-to-one pair)
            cos = np.clip(np.einsum("ij,ij->i", nrm, a_nrm), -1.0, 1.0)
            self._hold_start = (float(np.linalg.norm(pos - a_pos, axis=1).max()),
                                float(np.arccos(cos).max()), float(np.abs(sz - a_sz).max()))
        w = min(1.0, (self.iteration - self._hold_from) / p.cover_hold)
        off0, tilt0, gap0 = self._hold_start
        end_tilt = np.radians(p.cover_hold_deg)
        reach = p.cover_hold_rad * 0.5 * R11 * a_sz + (1.0 - w) * off0
        tilt = end_tilt + (1.0 - w) * max(tilt0 - end_tilt, 0.0)
        hold_on(pos, nrm, sz, a_pos, a_nrm, a_sz, reach, tilt, (1.0 - w) * gap0)
        s.positions[i], s.normals[i], s.sizes[i] = pos, nrm, sz

    def step(self, n: int = 1) -> None:
        """Run n morph iterations."""
        for _ in range(int(n)):
            self.simulation.step(1)
            self._after_step()

    def run(self, max_iterations: int | None = None, every: int = 0, out_dir=None,
            base: str = "frame", callback: Callable[[int, "Morph"], None] | None = None,
            components_every: int = 0, final_name: str | None = "final.ply") -> MorphResult:
        """Run to convergence (or max_iterations), writing a frame every ``every`` iterations.

        Args:
            max_iterations: hard stop (default params.max_iterations).
            every: write (or sample) a frame every this many iterations; 0 writes none
                but the final one when out_dir is given.
            out_dir: folder for ``{base}_NNNN.ply`` frames (frame 0 is the start) and
                ``final.ply`` (also the last numbered frame). None writes nothing.
            base: file name stem of the frames.
            callback: callback(iteration, morph) after each iteration (progress bars).
            components_every: count components every this many iterations (0: at frames).
            final_name: file name of the copy of the last frame in out_dir (None: none).

        Returns:
            MorphResult.
        """
        from ..io import save

        max_it = self.params.max_iterations if max_iterations is None else int(max_iterations)
        if max_it < 0:
            raise ValidationError(f"max_iterations must be >= 0, got {max_it}")
        if every < 0:
            raise ValidationError(f"every must be >= 0, got {every}")
        out = None
        if out_dir is not None:
            out = Path(out_dir)
            out.mkdir(parents=True, exist_ok=True)
        frames: list[Path] = []
        comps: list[int] = []
        t0 = time.perf_counter()

        last_emit = [-1]

        def emit(final: bool = False):
            fr = self.frame(drift=1.0 if final else None)   # the last one: the state itself
            if final and last_emit[0] == self.iteration and out is not None and frames:
                save(fr, frames[-1])   # written a moment ago as shown: now as the state
                if final_name:
                    save(fr, out / final_name)
                return fr
            last_emit[0] = self.iteration
            comps.append(int(components(fr.positions, fr.sizes).max() + 1) if fr.n else 0)
            if out is not None:
                path = out / f"{base}_{len(frames):04d}.ply"
                save(fr, path)
                frames.append(path)
                if final and final_name:
                    save(fr, out / final_name)
            return fr

        if every > 0:
            emit()
        converged = False
        start = self.iteration
        while self.iteration - start < max_it:
            self.simulation.step(1)
            self._after_step()
            k = self.iteration - start
            if callback is not None:
                callback(k, self)
            if self._converged_now():
                converged = True
                break
            if every > 0 and k % every == 0:
                emit()
            elif components_every and k % components_every == 0:
                fr = self.frame()
                comps.append(int(components(fr.positions, fr.sizes).max() + 1))
        final = emit(final=True) if (out is not None or every > 0) else self.frame(drift=1.0)
        if not (out is not None or every > 0):
            comps.append(int(components(final.positions, final.sizes).max() + 1))
        return MorphResult(final, self.iteration - start, converged, frames, self.record, comps,
                           time.perf_counter() - t0)


def morph(source: ParticleSystem, destination: ParticleSystem, max_iterations: int | None = None,
          every: int = 0, out_dir=None, base: str = "frame", params: MorphParams | None = None,
          physics: Params | None = None, seeds=None, macro_particles=None, callback=None,
          **overrides) -> MorphResult:
    """Morph ``source`` into ``destination`` and return the result (see ``Morph.run``)."""
    m = Morph(source, destination, params=params, physics=physics, seeds=seeds,
              macro_particles=macro_particles, **overrides)
    return m.run(max_iterations=max_iterations, every=every, out_dir=out_dir, base=base,
                 callback=callback)
