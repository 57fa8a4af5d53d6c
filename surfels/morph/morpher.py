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

from ..errors import ValidationError
from ..params import Params
from ..physics.simulation import Simulation
from ..system import R11, ParticleSystem
from ..physics.neighbors import neighbor_pairs
from .correspond import components, full_neighbors, one_size
from .spherical import particle_map
from .graph import EventPairs
from .macro import MacroTransform, eigen_align, rigid_align
from .looks import MorphLooks
from .micro import hold_on, morph_forces, one_to_one, room_sizes, size_step, update_sweeps
from .events import MorphEvents, facing_walls
from .params import MorphParams
from .pace import first_step_tearing
from .passes import destination_sets, largest_move, quantile_linear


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
        settled: converged by the settle test (``Morph.settled``), its residual above the
            tolerance.
        tolerance_r: the tolerance, x r(1,1).
    """

    final: ParticleSystem
    iterations: int
    converged: bool
    frames: list
    record: MorphRecord
    frame_components: list
    seconds: float
    settled: bool = False
    tolerance_r: float = float("nan")

    def summary(self) -> str:
        r = self.record
        how = "converged" if self.converged else "stopped"
        if self.settled:
            how = (f"settled (the residual stopped falling above the tolerance "
                   f"{self.tolerance_r:g} r(1,1): the sheet follows the destination no closer "
                   f"at this particle size)")
        return (f"{how} after {self.iterations} iterations "
                f"in {self.seconds:.1f} s: {self.final.n} particles, "
                f"{int(np.sum(r.births))} born, {int(np.sum(r.deaths))} removed, "
                f"residual {r.residual_mean[-1] / R11 if r.residual_mean else float('nan'):.3f} r(1,1), "
                f"eps {r.eps[-1] if r.eps else float('nan'):.3g}")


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
        self.size_bounds = (float(self.sizes.min()), float(self.sizes.max()))
        from scipy.spatial import cKDTree

        self.tree = cKDTree(self.positions)


class Morph(MorphEvents):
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
        correspondence_mode: which map it is: 'wedge', 'nearest' or 'spherical'.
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
        # growing and shrinking by area, the sum of sizes squared (a merged destination has
        # fewer, larger discs for the same surface), in units of the smallest size so that
        # equal sizes count exactly as particles
        self._size_ref = float(min(source.sizes.min(), self._dst.sizes.min()))
        self._hetero = False          # set by _refresh_destination_sets once sizes differ
        self._dst_area = self._area(self._dst.sizes)
        src_area = self._area(source.sizes)
        shrinking = p.shrinking_ratio > 0 and src_area > p.shrinking_ratio * self._dst_area
        self._fusing = p.fuse_r > 0 and shrinking
        self._dst_walls = (facing_walls(self._dst.positions, self._dst.sizes, self._dst.normals, p.fuse_r)
                           if self._fusing else np.zeros(self._dst.n, dtype=bool))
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
        # ---- correspondence (§4.2.1-4.2.3; beyond it the particle maps, spherical.py)
        self.correspondence, self.correspondence_mode = particle_map(sys_, self.destination, p, seeds)
        self._nearest = self.correspondence_mode != "wedge"
        c = self.correspondence
        self.pair_of = c.src_pair.copy()
        self.orphan = c.orphan.copy()
        self.dst_pair = c.dst_pair.copy()
        self.src_sweep = c.src_sweep.copy()
        self.dst_sweep = c.dst_sweep.copy()
        self._dst_sets_for: np.ndarray | None = None   # the dst_pair the set means are of
        self._refresh_destination_sets()
        # ---- physics
        self.simulation = Simulation(sys_, physics)
        self.simulation.hooks.append(self._hook)
        self.eps = float(p.epsilon)
        self._growing = p.growing_ratio > 0 and self._dst_area > p.growing_ratio * src_area
        self._shrinking = (shrinking and p.shrinking_epsilon < self.eps
                           and first_step_tearing(sys_, self.pair_of, self.dst_center, p) > p.tear_slowdown)
        if self._growing:
            self.eps = min(self.eps, float(p.growing_epsilon))   # a growing morph (figure 9)
        if self._shrinking:
            self.eps = float(p.shrinking_epsilon)   # sheds its surplus slowly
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
        self._torn = np.zeros(max(1, p.tear_window), dtype=np.int64)   # settled strays per iteration
        self._count_torn = p.tear_window > 0 and self.correspondence_mode == "spherical"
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
            lo, hi = self._dst.size_bounds
            allowed = (self.params.stray_dst_loose if one_size(lo, hi)
                       else self.params.stray_dst_loose_merged)
            self._dst_closed = bool(np.mean(self._dst_sparse) <= allowed)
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
        # the means depend on dst_pair alone: unchanged pairs (most removals free no
        # destination set) keep them
        if not (self._dst_sets_for is not None and self._dst_sets_for.shape == self.dst_pair.shape
                and self.dst_count.shape[0] == n
                and np.array_equal(self._dst_sets_for, self.dst_pair)):
            # one compiled pass over the destination for the three means (each column's
            # sum added in index order, as three set_means calls add it)
            self.dst_count, self.dst_center, self.dst_normal, self.dst_size = destination_sets(
                self.dst_pair, self._dst.stacked, n)
            self._dst_sets_for = self.dst_pair.copy()
        # once sizes differ the morph stays heterogeneous (sizes that have converged to one
        # value must not end the cover hold half way)
        # (the ptp of both size arrays together, from each one's own bounds: the same value)
        # (relative to the largest: a file stores float32 world sizes, so a particle file's
        # size-1 particles read back as 1 + 3e-8 at scale 0.028, and a morph from a spec
        # sphere onto it ran as a heterogeneous one, without the torn-sheet slowdown)
        if not self._hetero:
            sz = self.system.sizes
            lo, hi = self._dst.size_bounds
            if sz.size:
                lo, hi = min(lo, float(sz.min())), max(hi, float(sz.max()))
            self._hetero = not one_size(lo, hi)

    def _area(self, sizes: np.ndarray) -> float:
        """Sum of (size / the smallest size of source and destination)^2: area in particles."""
        return float(np.sum((sizes / self._size_ref) ** 2))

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
        s.add(pos, nrm, sz, **self._newborn_looks(len(pos)))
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

    def _late(self) -> bool:
        """The morph has nearly arrived: mean residual under twice the tolerance."""
        r = self.record
        return bool(r.residual_mean) and r.residual_mean[-1] < 2 * self.params.tolerance_r * R11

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
        self._pace(s.n)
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
        if self._last_pos is not None and self._last_pos.shape == s.positions.shape and s.n:
            move = float(largest_move(s.positions, self._last_pos))
        self._last_pos = s.positions.copy()
        valid = resid[np.isfinite(resid)]
        r.iteration.append(sim.iteration)
        r.eps.append(self.eps)
        r.residual_mean.append(float(valid.mean()) if valid.size else 0.0)
        r.residual_max.append(float(valid.max()) if valid.size else 0.0)
        r.residual_q.append(quantile_linear(valid, 0.98) if valid.size else 0.0)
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
                # arrived: under final_r, or stalled at eps_max within twice final_r (the
                # sheet's own force holds it there, and only a larger eps moves it on)
                arrived = now < p.final_r * R11 or (self.eps >= p.eps_max
                                                    and now < 2.0 * p.final_r * R11)
                cap = max(p.eps_final, p.eps_max) if arrived else p.eps_max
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

    def _pace(self, n: int) -> None:
        """The slow start of a growing morph and the slowdown of a torn sheet
        (MorphParams.growing_ratio, tear_slowdown): eps at growing_epsilon while they hold."""
        p = self.params
        if self._growing and self._dst_area <= p.growing_ratio * self._area(self.system.sizes):
            self._growing = False   # grown past 1 / growing_ratio of the area: full pace
            self.eps = max(self.eps, float(p.epsilon))
        if self._shrinking and self._area(self.system.sizes) <= p.shrinking_until * self._dst_area:
            self._shrinking = False   # shed its surplus: full pace
            self.eps = max(self.eps, float(p.epsilon))
        # torn: loose now, or (two folded sheets) the sheet's own strays of the last iterations
        torn = (self._loose_now - self._dst_loose) * n + (self._torn.sum() if self._count_torn else 0)
        if (p.tear_slowdown > 0 and not self._hetero and self.macro_fraction < 1.0
                and self.eps > p.growing_epsilon and torn > max(p.tear_slowdown * n, 10.0)):
            self.eps = float(p.growing_epsilon)   # torn: slow down while the sheet heals
        self._torn[(self.iteration + 1) % self._torn.size] = 0

    def _converged_now(self) -> bool:
        """The convergence test, and for a held heterogeneous morph its hold done."""
        if not (self._meets_tolerance() or self._settled_now()):
            return False
        return not self._holding() or (self._hold_from is not None and
                                       self.iteration - self._hold_from >= self.params.cover_hold)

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

    def _settled_now(self) -> bool:
        """The sheet came no closer for settle_window iterations (held_settle_window under
        the cover hold) at the largest eps (MorphParams.settle_window), close to the
        destination, at its count and with at most settle_count of its places unmatched or
        uncovered."""
        p = self.params
        r = self.record
        w = p.held_settle_window if self._holding() else p.settle_window
        if w <= 0 or not p.micro or len(r.eps) <= w or self.macro_fraction < 1.0:
            return False
        cap = max(p.eps_final, p.eps_max)
        now, before = r.residual_mean[-1], r.residual_mean[-1 - w]
        return (r.eps[-1 - w] >= cap and r.eps[-1] >= cap and now < p.settle_r * R11
                and now >= (1.0 - p.settle_drop) * before
                and r.residual_q[-1] < p.tolerance_max_r * R11
                and abs(self.system.n - self._dst.n) <= p.settle_count * self._dst.n
                and max(int(np.sum(self.dst_pair < 0)), self._uncovered) <= p.settle_count * self._dst.n
                and self.iteration >= p.min_iterations)

    @property
    def settled(self) -> bool:
        """Stopped by the settle test (MorphParams.settle_window) above the tolerance."""
        return not self._meets_tolerance() and self._settled_now()

    @property
    def converged(self) -> bool:
        """Mean and max pair residual under tolerance (or settled: ``settled``), macro
        done, no recent births/deaths."""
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
            if not (self._meets_tolerance() or self._settled_now()):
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
                           time.perf_counter() - t0, converged and self.settled,
                           self.params.tolerance_r)


def morph(source: ParticleSystem, destination: ParticleSystem, max_iterations: int | None = None,
          every: int = 0, out_dir=None, base: str = "frame", params: MorphParams | None = None,
          physics: Params | None = None, seeds=None, macro_particles=None, callback=None,
          **overrides) -> MorphResult:
    """Morph ``source`` into ``destination`` and return the result (see ``Morph.run``)."""
    m = Morph(source, destination, params=params, physics=physics, seeds=seeds,
              macro_particles=macro_particles, **overrides)
    return m.run(max_iterations=max_iterations, every=every, out_dir=out_dir, base=base,
                 callback=callback)
