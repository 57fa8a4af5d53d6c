"""Simulation: the time loop over a ParticleSystem (thesis §5.2).

Each step: the hooks run, those that edit the particle set first, then those that add
external forces (``physics.hooks``: declared stages, README "Architecture"), the
neighbor list is refreshed if some particle moved more than skin/2, pair forces are
summed, and the damped symplectic Euler step moves the active particles.

Blow-ups: ``Params`` refuses a dt or weights beyond the measured stability limits, so a
valid system stays finite; should a step still make a value non-finite (an energy, a
position, a velocity, a normal), the run stops with a ``BlowUpError`` naming the step, the
particle and the likely cause (dt, a weight, an external force). The system is left at
its last finite state: the runs of steps on the sorted copy replay from their start up
to the step before (deterministic, so bit for bit); the per-step path restores the
positions and normals saved before the step and stops every particle. The sorted runs
check two scalars per step (the energy and the largest displacement, computed anyway)
and the state once per run. The size of a step is not a test: a pile of 1000 coincident
particles pushes itself apart with steps of 34 sizes, as fast as a blow-up at dt = 1.

The guard against catapults (thesis §5.1) is today each pair's positional force clamped
to ``Params.force_cap`` (``potentials``); ``limited`` counts the active particles it held
back in the last step (those with at least one clamped pair), ``limited_total`` over
every step, and the module-wide ``limited_total()`` over every simulation (the progress
bars show it).

Coincident particles (exactly equal positions) feel no force from each other, so they
would never separate: each time the particle set changes, every particle that repeats an
earlier one's position is moved by 1e-6 x its size in a direction drawn from a fixed seed.

Units: the physics runs in units where the smallest particle has size 1 (thesis §7.0,
step 3: "we scale all particles such that the smallest particle has size 1.0 ... thus
the discrete time step ... can remain the same"). A system of size-0.5 particles
therefore behaves exactly like the same system of size-1 particles scaled by two;
positions and velocities are stored in the user's units throughout.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from numba import njit, prange

from .._jit import twin
from ..errors import SurfelsError, ValidationError
from ..params import Params
from ..system import ParticleSystem
from .hooks import ordered, removed as hooks_removed
from .integrate import integrate, integrate_buffers, integrate_sorted
from .neighbors import NeighborList, neighbor_pairs
from .potentials import (ForceWorkspace, coefficients, packed_force_buffers,
                         pair_force_buffers, pair_forces)
from .schedule import dynamic_chunks, particle_chunk
from .sorted_state import SortedState

Hook = Callable[["Simulation"], None]
_NO_FORCE = np.zeros((0, 3))  # the integrators read an empty force as zero
COINCIDENT_OFFSET = 1e-6
"""How far (x its size) a particle that repeats another's position is moved."""
_LIMITED = [0]  # particle-steps held back by the guard against catapults, all simulations


def limited_total() -> int:
    """Particle-steps the guard against catapults has held back in this process so far,
    over every ``Simulation`` (``Simulation.limited_total`` summed; the progress bars show
    how many a stage added)."""
    return _LIMITED[0]


class BlowUpError(SurfelsError):
    """A step made the state non-finite or moved a particle further than physics allows.

    Attributes:
        step: the iteration (``Simulation.iteration`` numbering, 1-based) that failed.
        kept: the iteration the system was left at (its last good state).
    """

    def __init__(self, message: str, step: int, kept: int):
        super().__init__(message)
        self.step = step
        self.kept = kept


class Simulation:
    """Advances ``system`` in place.

    Args:
        system: the particle system (edited in place; also ``sim.system``).
        params: physical constants (default ``Params()``).

    Attributes:
        dynamics: when False, pair forces are off and only external forces act.
        hooks: callables run at the start of every step with the simulation, in the
            order of their stages (``physics.hooks.ordered``: EDIT hooks, then FORCE
            hooks; ``add_hook`` adds one).
        iteration: steps taken so far.
        last_energy: pair energy at the last step's force evaluation.
        limited: how many active particles the guard against catapults held back in the
            last step (a pair force clamped to ``Params.force_cap``; 0 where no pair is
            squeezed below about 0.83 r(a, b)).
        limited_total: the same summed over every step taken (particle-steps).
    """

    def __init__(self, system: ParticleSystem, params: Params | None = None):
        if not isinstance(system, ParticleSystem):
            raise ValidationError(f"Simulation needs a ParticleSystem, got {type(system).__name__}")
        self.system = system
        self.params = params or Params()
        self.dynamics = True
        self.hooks: list[Hook] = []
        self.iteration = 0
        self.last_energy = float("nan")
        self.limited = 0
        self.limited_total = 0
        self._ext_f: np.ndarray | None = None
        self._ext_g: np.ndarray | None = None
        self._nlist: NeighborList | None = None
        self._ws = ForceWorkspace()
        self._coef_for: Params | None = None
        self._coef = None
        self._checked_set: tuple | None = None  # (version, n, positions id) last separated
        self._backup: tuple | None = None  # per-step path: positions, normals before a step
        self._scratch = np.zeros((0, 3))  # sorted runs rebuild the neighbor list from it

    # ------------------------------------------------------------ params
    @property
    def params(self) -> Params:
        return self._params

    @params.setter
    def params(self, value: Params) -> None:
        if not isinstance(value, Params):
            raise ValidationError(f"params must be a Params, got {type(value).__name__}")
        self._params = value
        self._nlist = None

    @property
    def neighbor_list(self) -> NeighborList:
        """The neighbor list in simulation units (rebuilt lazily)."""
        if self._nlist is None:
            self._nlist = NeighborList(self.params.cutoff, self.params.skin)
        return self._nlist

    def _unit(self) -> float:
        return float(self.system.sizes.min()) if self.system.n else 1.0

    # ---------------------------------------------------------- forcing
    def add_force(self, f_pos=None, f_normal=None) -> None:
        """Add external forces (N, 3) for the current step only (user length units)."""
        n = self.system.n
        for name, value in (("f_pos", f_pos), ("f_normal", f_normal)):
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (n, 3) or not np.all(np.isfinite(arr)):
                raise ValidationError(f"{name} must be a finite ({n}, 3) array, got {arr.shape}")
            if name == "f_pos":
                self._ext_f = arr.copy() if self._ext_f is None else self._ext_f + arr
            else:
                self._ext_g = arr.copy() if self._ext_g is None else self._ext_g + arr

    # ------------------------------------------------------- active set
    def add_hook(self, hook: Hook) -> None:
        """Add ``hook`` to ``hooks`` (once; a step runs it in its stage, see
        ``physics.hooks``)."""
        if not callable(hook):
            raise ValidationError(f"a hook is a callable hook(sim), got {type(hook).__name__}")
        if hook not in self.hooks:
            self.hooks.append(hook)

    def removed(self, keep) -> None:
        """Tell the hooks that particles were removed from ``system``: ``keep`` is the
        (N_old,) bool mask of survivors (``SimulationHook.on_remove``)."""
        hooks_removed(self.hooks, np.asarray(keep, dtype=bool))

    def heat(self, mask, spread: float | None = None) -> np.ndarray:
        """Activate the masked particles and their neighbors within ``spread`` x r(s, s).

        Args:
            mask: (N,) bool or index array.
            spread: neighbor radius as a multiple of the natural spacing
                (default ``params.heat_radius``; 0 heats only the mask).

        Returns:
            (N,) bool mask of the particles heated by this call.
        """
        return heat(self.system, mask, self.params.heat_radius if spread is None else spread)

    def cool(self, mask=None) -> None:
        """Deactivate the masked particles (all when mask is None)."""
        s = self.system
        idx = np.arange(s.n) if mask is None else s._index(mask)
        s.active[idx] = False
        s.velocities[idx] = 0.0
        s.normal_velocities[idx] = 0.0

    # ------------------------------------------------------------- loop
    def energy(self) -> float:
        """Pair energy of the current state."""
        e, _, _ = self._pair_forces()
        return e

    def kinetic_energy(self) -> float:
        """Sum of m |v|^2 / 2 over positions and normals (simulation units)."""
        s = self.system
        u = self._unit()
        m = 0.75 * np.pi * (s.sizes / u) ** 2
        return float(0.5 * np.sum(m * (np.sum((s.velocities / u) ** 2, axis=1)
                                      + np.sum(s.normal_velocities ** 2, axis=1))))

    def _pair_forces(self):
        s = self.system
        u = self._unit()
        pos = s.positions if u == 1.0 else s.positions / u
        sz = s.sizes if u == 1.0 else s.sizes / u
        nl = self.neighbor_list
        nl.update(pos, sz)
        return pair_forces(pos, s.normals, sz, s.oriented, nl.perm, nl.offsets, nl.neighbors,
                           self._coefficients(), self._ws)

    def _coefficients(self) -> np.ndarray:
        if self._coef_for is not self.params:
            self._coef, self._coef_for = coefficients(self.params), self.params
        return self._coef

    def step(self, n: int = 1, callback: Callable[[int, int], None] | None = None,
             every: int = 1) -> None:
        """Take ``n`` steps.

        Without hooks, runs of several steps go on a copy of the state in the neighbor
        list's cell order (``sorted_state``) that is written back to ``system`` when the
        run ends, also when interrupted; a hook sees and may edit the system at every
        step, and so may ``callback`` each time it is called.

        Args:
            n: number of steps (>= 0).
            callback: called as callback(done, n) after every ``every`` steps and after
                the last (progress bars, live views); ``system`` is up to date then.
            every: steps between two calls of ``callback`` (>= 1); with no hooks, a
                larger value lets the steps in between run on the sorted copy.
        """
        if not isinstance(n, (int, np.integer)) or n < 0:
            raise ValidationError(f"number of steps must be an integer >= 0, got {n!r}")
        if not isinstance(every, (int, np.integer)) or every < 1:
            raise ValidationError(f"every must be an integer >= 1, got {every!r}")
        n = int(n)
        if callback is None:
            self._advance(n)
            return
        done = 0
        while done < n:
            k = min(int(every), n - done)
            self._advance(k)
            done += k
            callback(done, n)

    def _advance(self, n: int) -> None:
        if n >= 2 and not self.hooks and self.dynamics and self.system.n:
            self._separate_coincident()
            self._run_sorted(n)
        else:
            for _ in range(n):
                self._step_once()

    def _separate_coincident(self) -> None:
        """Move particles that repeat an earlier particle's exact position by
        ``COINCIDENT_OFFSET`` x size (seeded directions); checked when the set changed."""
        s = self.system
        key = (s.version, s.n, id(s.positions))
        if key == self._checked_set:
            return
        dup = _duplicate_rows(s.positions)
        if dup.size:
            v = np.random.default_rng(0x5EED).normal(size=(dup.size, 3))
            v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
            s.positions[dup] += COINCIDENT_OFFSET * s.sizes[dup, None] * v
        self._checked_set = (s.version, s.n, id(s.positions))

    def _run_sorted(self, n: int, checked: bool = True) -> None:
        """n steps on a ``SortedState``: the same arithmetic as ``_step_once`` (bit for
        bit when the smallest size is 1), with every array read and written in order.

        The system is not written until the steps end (the neighbor list is rebuilt from a
        scratch copy of the positions), so a blow-up can start over from it and replay up
        to the last good step (``_rewind``)."""
        s = self.system
        u = self._unit()
        p = self.params
        pos, sz = (s.positions, s.sizes) if u == 1.0 else (s.positions / u, s.sizes / u)
        nl = self.neighbor_list
        nl.update(pos, sz)
        start = self._save_point() if checked else None
        if self._scratch.shape != pos.shape:
            self._scratch = np.empty_like(pos)
        scratch = self._scratch
        ext_f, ext_g = self._pending_forces(u)
        ext_f = ext_f if ext_f.shape[0] == 0 else ext_f[nl.perm]
        ext_g = ext_g if ext_g.shape[0] == 0 else ext_g[nl.perm]
        state = SortedState.gather(s, u, nl.perm, nl.reference)
        coef = self._coefficients()
        moved2 = 0.0
        failed = None
        try:
            with dynamic_chunks(particle_chunk(s.n)):
                for k in range(n):
                    if nl.stale(moved2):
                        old_slot = nl.slot
                        state.positions_into(nl.perm, scratch)
                        nl.rebuild(scratch, sz)
                        state.reorder(old_slot[nl.perm])
                    self.last_energy, buf = packed_force_buffers(state.pk, nl.offsets,
                                                                 nl.neighbors, coef, self._ws)
                    moved2, held = integrate_sorted(state.pk, state.vk, state.act, buf.rows,
                                                    buf.first, buf.where, ext_f, ext_g,
                                                    state.ref, p.damping, p.dt)
                    ext_f = ext_g = _NO_FORCE
                    self.iteration += 1
                    self._count_limited(held)
                    if checked and not (math.isfinite(moved2) and math.isfinite(self.last_energy)):
                        failed = k + 1
                        break
        except BaseException:
            state.write_back(s, u, nl.perm)
            raise
        if checked and failed is None and not _all_finite(state.pk, state.vk):
            failed = n
        if failed is None:
            state.write_back(s, u, nl.perm)
            return
        self._blew_up(start, failed, state, nl.perm, u)

    def _save_point(self) -> tuple:
        """What ``_rewind`` needs to replay a run of sorted steps from its start."""
        nl = self.neighbor_list
        return (nl.perm, nl.offsets, nl.neighbors, nl.slot, nl.reference, nl._sizes,
                nl.builds, self._ext_f, self._ext_g, self.limited, self.limited_total,
                _LIMITED[0], self.iteration)

    def _rewind(self, start: tuple, k: int) -> None:
        """Put the neighbor list, pending forces and counter back to ``start`` and replay
        k sorted steps from the unchanged system (deterministic: the same results)."""
        nl = self.neighbor_list
        (nl.perm, nl.offsets, nl.neighbors, nl.slot, nl.reference, nl._sizes, nl.builds,
         self._ext_f, self._ext_g, self.limited, self.limited_total, _LIMITED[0],
         self.iteration) = start
        if k > 0:
            self._run_sorted(k, checked=False)

    def _blew_up(self, start, failed: int, state, perm, u: float) -> None:
        """Leave the system at the last finite step before ``failed`` and raise."""
        s = self.system
        bad = ~np.all(np.isfinite(state.pk), axis=1) | ~np.all(np.isfinite(state.vk), axis=1)
        who = f"particle {int(perm[int(np.argmax(bad))])}" if bad.any() else "the pair energy"
        keep = self._last_finite(start, failed)
        raise BlowUpError(f"step {start[-1] + keep + 1}: the integration blew up ({who} became "
                          f"non-finite); {_likely_cause(self.params)}; the system is left at "
                          f"step {start[-1] + keep}, its last finite state",
                          start[-1] + keep + 1, start[-1] + keep)

    def _last_finite(self, start, upto: int) -> int:
        """Leave the system at the most sorted steps from ``start`` (< upto) whose state
        and energy are finite, and return how many. The run that failed at step ``upto``
        is replayed in one go up to upto - 1 (the same arithmetic), stepping back while
        that state is not finite (the energy may turn before the state does)."""
        keep = upto - 1
        while True:
            self._rewind(start, keep)
            if keep == 0 or (_system_finite(self.system) and math.isfinite(self.energy())):
                return keep
            keep -= 1

    def _count_limited(self, held: int) -> None:
        """Record how many particles the guard against catapults held back in a step."""
        held = int(held)
        self.limited = held
        self.limited_total += held
        _LIMITED[0] += held

    def _pending_forces(self, u: float):
        """The external forces added for this step, in simulation units (then cleared)."""
        n = self.system.n
        ext_f = _NO_FORCE if self._ext_f is None else _fit(self._ext_f, n) * u
        ext_g = _NO_FORCE if self._ext_g is None else _fit(self._ext_g, n)
        self._ext_f = self._ext_g = None
        return ext_f, ext_g

    def _step_once(self) -> None:
        for hook in ordered(self.hooks):
            hook(self)
        s = self.system
        if s.n == 0:
            self.iteration += 1
            return
        self._separate_coincident()
        u = self._unit()
        ext_f, ext_g = self._pending_forces(u)
        p = self.params
        backup = self._backup
        if backup is None or backup[0].shape != s.positions.shape:
            backup = self._backup = (np.empty_like(s.positions), np.empty_like(s.normals))
        np.copyto(backup[0], s.positions)
        np.copyto(backup[1], s.normals)
        pos, vel, sz = (s.positions, s.velocities, s.sizes) if u == 1.0 else \
            (s.positions / u, s.velocities / u, s.sizes / u)
        if self.dynamics:
            nl = self.neighbor_list
            nl.update(pos, sz)
            self.last_energy, buf = pair_force_buffers(
                pos, s.normals, sz, s.oriented, nl.perm, nl.offsets, nl.neighbors,
                self._coefficients(), self._ws)
            held = integrate_buffers(pos, s.normals, vel, s.normal_velocities, sz, s.active,
                                     s.oriented, buf.rows, buf.first, buf.where, nl.slot,
                                     ext_f, ext_g, p.damping, p.dt)
        else:
            held = 0
            integrate(pos, s.normals, vel, s.normal_velocities, sz, s.active, s.oriented,
                      ext_f, ext_g, p.damping, p.dt)
        if u != 1.0:
            s.positions[:] = pos * u
            s.velocities[:] = vel * u
        self.iteration += 1
        if _all_finite_rows(pos, s.normals, vel, s.normal_velocities):
            self._count_limited(held)
            return
        bad = ~(np.isfinite(pos).all(axis=1) & np.isfinite(s.normals).all(axis=1)
                & np.isfinite(vel).all(axis=1) & np.isfinite(s.normal_velocities).all(axis=1))
        s.positions[:] = backup[0]
        s.normals[:] = backup[1]
        s.velocities[:] = 0.0
        s.normal_velocities[:] = 0.0
        self.iteration -= 1
        cause = _likely_cause(p) if ext_f.shape[0] == 0 else \
            "the likely cause is the external force (a drag or a hook's force) being too strong"
        raise BlowUpError(f"step {self.iteration + 1}: the integration blew up (particle "
                          f"{int(np.argmax(bad))} became non-finite); {cause}; the system is left "
                          f"at step {self.iteration}, its last finite state (every particle "
                          "stopped)", self.iteration + 1, self.iteration)


def _likely_cause(p: Params) -> str:
    """Name the constant most likely to blame for a blow-up: the one closest to its
    stability limit (``surfels.params``)."""
    from ..params import LJ_STABILITY, ORIENTATION_STABILITY

    lj = p.dt ** 2 * p.c_lj * p.lj_depth / LJ_STABILITY
    ori = p.dt ** 2 * (p.c_p + p.c_n + p.c_c) / ORIENTATION_STABILITY
    if max(lj, ori) < 0.5 and p.dt <= 0.06:
        return ("the likely cause is the particle set itself (piled-up or far overlapping "
                "particles), not the constants")
    if lj >= ori:
        return (f"the likely cause is dt = {p.dt:g} with c_lj x lj_depth = {p.c_lj * p.lj_depth:g} "
                f"({lj:.3g} x the stability limit; lower either)")
    return (f"the likely cause is dt = {p.dt:g} with c_p + c_n + c_c = {p.c_p + p.c_n + p.c_c:g} "
            f"({ori:.3g} x the stability limit; lower either)")


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def _all_finite_rows(pos, nrm, vel, nvel):
    """Whether every value of the four (N,3) arrays is finite (one parallel pass)."""
    bad = 0
    for i in prange(pos.shape[0]):
        x = 0.0
        for a in range(3):
            x += pos[i, a] + nrm[i, a] + vel[i, a] + nvel[i, a]
        if not math.isfinite(x):
            bad += 1
    return bad == 0


@twin(size=lambda pk, vk: pk.shape[0], cache=True)
def _all_finite(pk, vk):
    bad = 0
    for q in prange(pk.shape[0]):
        x = 0.0
        for a in range(6):
            x += pk[q, a] + vk[q, a]
        if not math.isfinite(x):
            bad += 1
    return bad == 0


def _system_finite(s: ParticleSystem) -> bool:
    return bool(np.isfinite(s.positions).all() and np.isfinite(s.normals).all()
                and np.isfinite(s.velocities).all() and np.isfinite(s.normal_velocities).all())


def _duplicate_rows(pos):
    """Indices of the rows of pos (N,3) equal to an earlier row (open addressing on the
    values; -0.0 counts as 0.0)."""
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    # a hash of each row's bits, in numpy (numba's hash of a float tuple took 1.8 s of
    # compilation); equal rows hash alike once -0.0 + 0.0 is 0.0, and any such hash finds
    # the same rows
    bits = (pos + 0.0).view(np.uint64)
    h = bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    h ^= bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)
    h ^= bits[:, 2] * np.uint64(0x165667B19E3779F9)
    h ^= h >> np.uint64(29)
    return _duplicate_probe(pos, h.view(np.int64))


@njit(cache=True)
def _duplicate_probe(pos, hashes):
    """``_duplicate_rows`` given a hash of each row."""
    n = pos.shape[0]
    size = 1
    while size < 2 * n:
        size *= 2
    table = np.full(size, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        x, y, z = pos[i, 0] + 0.0, pos[i, 1] + 0.0, pos[i, 2] + 0.0
        h = hashes[i] & (size - 1)
        while True:
            j = table[h]
            if j < 0:
                table[h] = i
                break
            if pos[j, 0] == x and pos[j, 1] == y and pos[j, 2] == z:
                out[count] = i
                count += 1
                break
            h = (h + 1) & (size - 1)
    return out[:count]


def _fit(force: np.ndarray, n: int) -> np.ndarray:
    """An external force given before particles were appended covers the first rows."""
    if force.shape[0] == n:
        return force
    if force.shape[0] < n:
        return np.concatenate([force, np.zeros((n - force.shape[0], 3))])
    raise ValidationError(f"an external force for {force.shape[0]} particles was added, but a hook "
                          f"removed particles (now {n}); add forces after editing the particle set")


def heat(system: ParticleSystem, mask, spread: float) -> np.ndarray:
    """Activate masked particles plus neighbors within ``spread`` x r(s_a, s_b) (§5.2 end).

    Returns:
        (N,) bool mask of the particles this call heated.
    """
    idx = system._index(mask)
    hot = np.zeros(system.n, dtype=bool)
    hot[idx] = True
    if spread > 0 and idx.size:
        pairs = neighbor_pairs(system.positions, system.sizes, cutoff=spread)
        a, b = pairs[:, 0], pairs[:, 1]
        seed = hot.copy()
        hot[b[seed[a]]] = True
        hot[a[seed[b]]] = True
    system.active |= hot
    return hot


def _check_iterations(iterations) -> int:
    if isinstance(iterations, bool) or int(iterations) != iterations or iterations < 0:
        raise ValidationError(f"settling iterations must be an integer >= 0, got {iterations!r}")
    return int(iterations)


def settle(system: ParticleSystem, iterations: int, params: Params | None = None,
           progress: Callable[[str, int, int], None] | None = None, stage: str = "settle",
           constraint=None) -> ParticleSystem:
    """Run ``iterations`` steps of :class:`surfels.Simulation` on ``system`` (in place).

    Args:
        constraint: an optional hook run each step (e.g. IsoSurfaceConstraint), or a
            sequence of hooks run in order.
    """
    iterations = _check_iterations(iterations)
    if iterations and system.n:
        sim = Simulation(system, params)
        if callable(constraint):
            sim.hooks.append(constraint)
        elif constraint is not None:
            sim.hooks.extend(constraint)
        cb = None if progress is None else (lambda d, t: progress(stage, d, t))
        sim.step(iterations, callback=cb, every=10)
        system.velocities[:] = 0.0
        system.normal_velocities[:] = 0.0
    return system
