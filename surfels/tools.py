"""The interactive modeling tools as an API (thesis §6.2, §6.1.2; Szeliski 92's knife).

Every tool is a small dataclass holding its state (where it is, what it holds) plus
functions over a ParticleSystem; a tool that moves over several simulation steps runs
as a Simulation hook (``sweep``). A tool heats what it touches plus the neighbors
within ``Params.heat_radius`` (§5.2's end, §6.2: "those particles and their neighbors
within some specified range are allowed to interact, while the remainder of the surface
remains static"); ``sweep(..., freeze_rest=True)`` first cools everything else, so a
gesture never disturbs detail it did not touch.

Tools:
    select sphere   selects the particles whose centers fall inside it.
    push sphere     particles inside it, in the hemisphere leading along its motion, are
                    put on its surface with its normal (§6.2).
    grow sphere     a push sphere that also fills the gaps opening on its surface with
                    particles of a given size, normals the sphere's (§6.2, figure 18).
    clamp           grabs the particles inside its volume and moves them rigidly (§6.2).
    knife           cuts along a swept segment: the two sides are pulled apart and never
                    attract again (a persistent ``Knife`` hook), so the rip does not heal.
    drag            an external force on the selected particles (§6.1.2, mouse drag).

The Edit-menu operations (``surfels.edit``) and the creation heuristics
(``surfels.growth``) are re-exported here, so ``surfels.tools`` is the modeling API in
one place (and ``surfels`` exports the lot flat).

Hook protocol (beyond ``hook(sim)``): a hook holding particle indices may define
``on_remove(keep)`` with keep the (N_old,) bool mask of survivors; ``surfels.edit``'s
delete calls it. Hooks that add forces carry ``adds_force = True`` and must run after
the hooks that add particles (``Simulation.add_force`` forces of the wrong length are
dropped); ``install`` keeps that order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError
from .edit import (cool_selection, delete_selection, heat_selection, highlight,  # noqa: F401
                   orient_selection, select_all, select_none, unorient_selection)
from .growth import (Interpolation, free_slots, grow, growth_region,  # noqa: F401
                     interpolation_hook, interpolation_of, stretch, sync_interpolation)
from .physics.neighbors import neighbor_pairs
from .system import (COORDINATE_LIMIT, SIZE_RANGE, ParticleSystem, natural_spacing,
                     rotation_matrix)


# ------------------------------------------------------------------ helpers
MAX_SUBSTEPS = 100_000
"""Most kinematic substeps one tool move may take (a move through the particles that
needs more is refused: give it more STEPS)."""

MAX_GROW_SHELL = 100_000
"""Most particles of its own size a grow sphere's surface may hold (4 pi radius^2 over
the area of one, (sqrt(3)/2) r(s,s)^2): a larger sphere of tiny particles would fill its
gaps with hundreds of thousands, one substep at a time (a fuzz case, GROW_SPHERE of
radius 23 with s = 0.13, ran for minutes); it is refused before anything moves."""


def _vec3(name: str, value) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be three numbers, got {value!r}") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValidationError(f"{name} must be three finite numbers, got {value!r}")
    if np.max(np.abs(v)) > COORDINATE_LIMIT:
        raise ValidationError(f"{name} {v.tolist()} lies beyond the coordinate limit of "
                              f"+-{COORDINATE_LIMIT:g}")
    return v


def _positive(name: str, value, limit: float = COORDINATE_LIMIT) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be a number, got {value!r}") from exc
    if not (math.isfinite(v) and 0 < v <= limit):
        raise ValidationError(f"{name} must be > 0 and at most {limit:g}, got {value!r}")
    return v


def _segment_in_box(start: np.ndarray, delta: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """(t0, t1) with start + t delta inside the box lo..hi for t in [t0, t1] within [0, 1],
    or None when the segment misses the box (slab clipping)."""
    t0, t1 = 0.0, 1.0
    for a in range(3):
        if delta[a] == 0.0:
            if not lo[a] <= start[a] <= hi[a]:
                return None
            continue
        with np.errstate(over="ignore", divide="ignore"):  # a tiny step: t = +-inf is right
            ta, tb = (lo[a] - start[a]) / delta[a], (hi[a] - start[a]) / delta[a]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        if t0 > t1:
            return None
    return t0, t1


def _system_of(target) -> ParticleSystem:
    return target if isinstance(target, ParticleSystem) else target.system


def touch(target, mask, spread: float | None = None) -> np.ndarray:
    """Heat the touched particles and their neighbors within spread x r (§5.2's end).

    Args:
        target: a Simulation (uses ``sim.heat``) or a ParticleSystem.
        mask: (N,) bool or indices of the touched particles.
        spread: neighbor radius in natural spacings (default ``params.heat_radius``, or
            2.0 for a bare system).

    Returns:
        (N,) bool mask of the particles heated.
    """
    if isinstance(target, ParticleSystem):
        from .physics.simulation import heat

        return heat(target, mask, 2.0 if spread is None else spread)
    return target.heat(mask, spread)


def install(sim, hook) -> None:
    """Add ``hook`` to ``sim.hooks``: force-adding hooks last, particle-creating ones before."""
    if hook in sim.hooks:
        return
    if getattr(hook, "adds_force", False):
        sim.hooks.append(hook)
        return
    for k, h in enumerate(sim.hooks):
        if getattr(h, "adds_force", False):
            sim.hooks.insert(k, hook)
            return
    sim.hooks.append(hook)


# ------------------------------------------------------------ select sphere
def inside_sphere(system: ParticleSystem, center, radius: float) -> np.ndarray:
    """(N,) bool: particle centers within ``radius`` of ``center``."""
    c = _vec3("sphere center", center)
    r = float(radius)
    if not (math.isfinite(r) and r >= 0):
        raise ValidationError(f"sphere radius must be finite and >= 0, got {radius!r}")
    return np.sum((system.positions - c) ** 2, axis=1) <= r * r


def select_sphere(system: ParticleSystem, center, radius: float, add: bool = True) -> np.ndarray:
    """Select the particles inside a sphere (§6.2's select sphere).

    Args:
        add: keep the current selection and add to it (the tool sweeping through the
            scene); False replaces it.

    Returns:
        (N,) bool mask of the particles inside.
    """
    inside = inside_sphere(system, center, radius)
    if add:
        system.selected |= inside
    else:
        system.selected[:] = inside
    return inside


@dataclass(eq=False)
class SelectSphere:
    """The select sphere: selects every particle it passes over."""

    center: np.ndarray
    radius: float

    def __post_init__(self):
        self.center = _vec3("select sphere center", self.center)
        self.radius = _positive("select sphere radius", self.radius)

    def apply(self, target, direction=None) -> np.ndarray:
        """Select what is inside now; returns the (N,) mask inside."""
        return select_sphere(_system_of(target), self.center, self.radius, add=True)


# -------------------------------------------------------------- push sphere
def push_sphere(system: ParticleSystem, center, radius: float, direction,
                trailing: bool = True) -> np.ndarray:
    """Put the particles in the sphere's leading hemisphere on its surface (§6.2), in place.

    A particle inside the sphere with (p - c) . direction >= 0 moves radially onto the
    surface; its normal becomes the sphere's normal there, signed to agree with the
    particle's own (so a sheet keeps its orientation whichever side it is pushed from);
    its velocities are zeroed.

    Args:
        center: (3,) sphere center.
        radius: sphere radius.
        direction: (3,) the sphere's motion (any length; zero pushes every particle inside).
        trailing: also put back on the surface the particles inside the trailing
            hemisphere (beyond the thesis). With moves split into small substeps none
            gets there by the sphere's motion, but a sheet wrapped round the sphere pulls
            its particles in below the equator; left inside they would crumple.

    Returns:
        (K,) indices of the particles placed.
    """
    c = _vec3("push sphere center", center)
    r = _positive("push sphere radius", radius)
    d = _vec3("push direction", direction)
    rel = system.positions - c
    dist2 = np.einsum("ij,ij->i", rel, rel)
    hit = dist2 < r * r
    if not trailing:
        hit &= rel @ d >= 0.0
    idx = np.flatnonzero(hit)
    if idx.size == 0:
        return idx
    rel = rel[idx]
    dist = np.sqrt(dist2[idx])
    # a particle exactly at the center goes out along the motion
    along = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([0.0, 0.0, 1.0])
    zero = dist < 1e-12
    rel[zero] = along
    dist[zero] = 1.0
    out = rel / dist[:, None]
    system.positions[idx] = c + r * out
    sign = np.where(np.einsum("ij,ij->i", out, system.normals[idx]) >= 0, 1.0, -1.0)
    system.normals[idx] = out * sign[:, None]
    system.velocities[idx] = 0.0
    system.normal_velocities[idx] = 0.0
    return idx


def fill_sphere_gaps(system: ParticleSystem, center, radius: float, direction, size: float,
                     on: np.ndarray | None = None, lower: float = 1.5, upper: float = 3.0,
                     clearance: float = 0.8) -> np.ndarray:
    """Fill the gaps that opened on a sphere's surface (§6.2's grow sphere), in place.

    Two particles on the surface (``on``, default: within 1 % of it in the leading
    hemisphere) whose gap lies in (lower, upper) x r(s_a, s_b) get a new particle of
    ``size`` at the midpoint of their arc, on the surface, with the sphere's normal
    (signed like theirs), unless a particle already lies within clearance x r of it.

    Returns:
        (K,) indices of the created particles.
    """
    c = _vec3("grow sphere center", center)
    r = _positive("grow sphere radius", radius)
    d = _vec3("grow direction", direction)
    size = _positive("grow sphere particle size", size)
    rel = system.positions - c
    if on is None:
        dist = np.linalg.norm(rel, axis=1)
        on = np.flatnonzero((np.abs(dist - r) <= 0.01 * r) & (rel @ d >= 0.0))
    on = np.asarray(on, dtype=np.int64)
    if on.size < 2:
        return np.zeros(0, dtype=np.int64)
    pairs = neighbor_pairs(system.positions[on], system.sizes[on], cutoff=upper)
    if pairs.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    a, b = on[pairs[:, 0]], on[pairs[:, 1]]
    gap = (np.linalg.norm(system.positions[b] - system.positions[a], axis=1)
           / natural_spacing(system.sizes[a], system.sizes[b]))
    keep = gap > lower
    a, b, gap = a[keep], b[keep], gap[keep]
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    mid = rel[a] + rel[b]
    norm = np.linalg.norm(mid, axis=1)
    ok = norm > 1e-9 * r
    a, b, gap, mid, norm = a[ok], b[ok], gap[ok], mid[ok], norm[ok]
    out = mid / norm[:, None]
    pts = c + r * out
    sign = np.where(np.einsum("ij,ij->i", out, system.normals[a]) >= 0, 1.0, -1.0)
    free = free_slots(system, pts, np.full(a.size, size), clearance, np.argsort(-gap, kind="stable"))
    if not free.any():
        return np.zeros(0, dtype=np.int64)
    return system.add(pts[free], out[free] * sign[free, None], size, active=True,
                      oriented=system.oriented[a[free]])


@dataclass(eq=False)
class PushSphere:
    """The push sphere; with ``grow_size`` set it is the grow sphere.

    Attributes:
        center: (3,) where it is.
        radius: its radius.
        grow_size: size of the particles the grow sphere creates in gaps, or None (push).
        max_substep: largest move per kinematic application, in units of the smallest
            particle radius; longer moves are split so no particle is jumped over.
    """

    center: np.ndarray
    radius: float
    grow_size: float | None = None
    max_substep: float = 0.25

    def __post_init__(self):
        self.center = _vec3("push sphere center", self.center)
        self.radius = _positive("push sphere radius", self.radius)
        if self.grow_size is not None:
            self.grow_size = _positive("grow sphere particle size", self.grow_size, SIZE_RANGE[1])
            if self.grow_size < SIZE_RANGE[0]:
                raise ValidationError(f"grow sphere particle size must be within [{SIZE_RANGE[0]:g}, "
                                      f"{SIZE_RANGE[1]:g}], got {self.grow_size:g}")
        self.max_substep = _positive("max_substep", self.max_substep)
        self.check_shell()

    def check_shell(self) -> None:
        """Refuse a grow sphere whose surface holds more than ``MAX_GROW_SHELL`` particles
        of its size."""
        if self.grow_size is None:
            return
        spacing = natural_spacing(self.grow_size, self.grow_size)
        shell = 4.0 * math.pi * self.radius ** 2 / (math.sqrt(3.0) / 2.0 * spacing ** 2)
        if shell > MAX_GROW_SHELL:
            raise ValidationError(
                f"a grow sphere of radius {self.radius:.4g} with particles of size "
                f"{self.grow_size:.4g} would hold up to {shell:,.0f} particles on its surface, "
                f"more than {MAX_GROW_SHELL:,}; give it a larger s or a smaller radius")

    def apply(self, target, direction) -> np.ndarray:
        """Push (and grow) at the current position; returns the (N,) bool mask touched."""
        s = _system_of(target)
        placed = push_sphere(s, self.center, self.radius, direction)
        created = np.zeros(0, dtype=np.int64)
        if self.grow_size is not None:
            created = fill_sphere_gaps(s, self.center, self.radius, direction, self.grow_size)
        mask = np.zeros(s.n, dtype=bool)
        mask[placed] = True
        mask[created] = True
        return mask

    def substeps(self, system: ParticleSystem, to) -> tuple[int, float, tuple | None]:
        """The kinematic substeps a move from the center to ``to`` (3,) takes: (count,
        length of the path within reach of a particle, (t0, t1) of that part along the
        move or None). Only that part is substepped, each substep at most
        ``max_substep`` x the smallest radius: a sphere coming from 1e20 away takes as
        many as one starting at the particles.

        Raises:
            ValidationError: more than ``MAX_SUBSTEPS`` substeps.
        """
        to = _vec3("push sphere target", to)
        delta = to - self.center
        if not system.n:
            return 0, 0.0, None
        reach = self.radius + float(np.max(system.radii))
        span = _segment_in_box(self.center, delta, system.positions.min(axis=0) - reach,
                               system.positions.max(axis=0) + reach)
        if span is None:
            return 0, 0.0, None
        length = float(np.linalg.norm(delta)) * (span[1] - span[0])
        unit = float(np.min(system.radii))
        k = max(1, int(math.ceil(length / (self.max_substep * unit))))
        if k > MAX_SUBSTEPS:
            raise ValidationError(
                f"the push sphere's path of {length:.3g} through the particles needs {k:,} "
                f"substeps of {self.max_substep:g} x the smallest radius ({unit:.3g}), more "
                f"than {MAX_SUBSTEPS:,}; move it a shorter way or use larger particles")
        return k, length, span

    def move_to(self, target, to) -> np.ndarray:
        """Move the sphere to ``to`` in kinematic substeps; returns the (N,) mask touched.

        With a Simulation as target the touched particles and their neighbors are heated.
        """
        s = _system_of(target)
        to = _vec3("push sphere target", to)
        self.check_shell()   # (its radius or size may have been set since it was made)
        delta = to - self.center
        touched = np.zeros(s.n, dtype=bool)
        start = self.center.copy()
        k, _, span = self.substeps(s, to)
        if span is None:
            self.center = start + delta
            return touched
        t0, t1 = span
        for j in range(1, k + 1):
            self.center = start + delta * (t0 + (t1 - t0) * j / k)
            m = self.apply(s, delta)
            touched = np.concatenate([touched, np.zeros(m.size - touched.size, bool)]) | m
        self.center = start + delta
        if touched.any() and not isinstance(target, ParticleSystem):
            touch(target, touched)
        return touched


def grow_sphere(center, radius: float, size: float) -> PushSphere:
    """A grow sphere (a PushSphere with ``grow_size=size``)."""
    return PushSphere(center, radius, grow_size=size)


# -------------------------------------------------------------------- clamp
@dataclass(eq=False)
class Clamp:
    """The clamp: grabs the particles inside its sphere and moves them rigidly (§6.2).

    Held particles are cooled (driven kinematically, the physics does not move them);
    their neighbors are heated when the clamp moves. ``release`` lets go and heats them.

    Attributes:
        center: (3,) current center.
        radius: grab radius.
        indices: (K,) the held particles.
        offsets: (K, 3) their positions relative to the center at the grab.
        normals0: (K, 3) their normals at the grab.
        rotation: (3, 3) current rotation relative to the grab.
    """

    center: np.ndarray
    radius: float
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normals0: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def __post_init__(self):
        self.center = _vec3("clamp center", self.center)
        self.radius = _positive("clamp radius", self.radius)

    def grab(self, target) -> np.ndarray:
        """Hold the particles inside now; returns their indices.

        With a Simulation the clamp installs itself as a hook (it keeps its particles
        in place every step and follows deletions) until ``release``.
        """
        s = _system_of(target)
        if not isinstance(target, ParticleSystem):
            install(target, self)
        self.indices = np.flatnonzero(inside_sphere(s, self.center, self.radius))
        self.offsets = s.positions[self.indices] - self.center
        self.normals0 = s.normals[self.indices].copy()
        self.rotation = np.eye(3)
        s.active[self.indices] = False
        s.velocities[self.indices] = 0.0
        s.normal_velocities[self.indices] = 0.0
        return self.indices

    def place(self, target) -> None:
        """Put the held particles where the clamp says (rigid: p = c + R offset)."""
        s = _system_of(target)
        i = self.indices
        s.positions[i] = self.center + self.offsets @ self.rotation.T
        s.normals[i] = self.normals0 @ self.rotation.T
        s.velocities[i] = 0.0
        s.normal_velocities[i] = 0.0
        s.active[i] = False

    def move_to(self, target, to, rotation=None) -> np.ndarray:
        """Move (and optionally turn) the clamp; returns the (N,) bool mask of held particles.

        Args:
            to: (3,) new center.
            rotation: (3, 3) rotation relative to the grab, or None to keep the current.
        """
        self.center = _vec3("clamp target", to)
        if rotation is not None:
            rot = np.asarray(rotation, dtype=np.float64)
            if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9):
                raise ValidationError("clamp rotation must be a 3x3 rotation matrix")
            self.rotation = rot
        self.place(target)
        s = _system_of(target)
        mask = np.zeros(s.n, dtype=bool)
        mask[self.indices] = True
        if not isinstance(target, ParticleSystem) and self.indices.size:
            touch(target, mask)
            s.active[self.indices] = False
        return mask

    def apply(self, target, direction=None) -> np.ndarray:
        return self.move_to(target, self.center)

    def __call__(self, sim) -> None:
        """Hook: hold the particles where the clamp is."""
        if self.indices.size:
            self.place(sim)

    def release(self, target) -> None:
        """Let go: the held particles are heated and move with the physics again."""
        if not isinstance(target, ParticleSystem) and self in target.hooks:
            target.hooks.remove(self)
        if self.indices.size:
            touch(target, self.indices)
        self.indices = np.zeros(0, dtype=np.int64)
        self.offsets = np.zeros((0, 3))
        self.normals0 = np.zeros((0, 3))

    def on_remove(self, keep: np.ndarray) -> None:
        """Follow a deletion: drop removed particles, renumber the rest."""
        keep = np.asarray(keep, dtype=bool)
        new_index = np.cumsum(keep) - 1
        alive = keep[self.indices]
        self.indices = new_index[self.indices[alive]]
        self.offsets = self.offsets[alive]
        self.normals0 = self.normals0[alive]


# ------------------------------------------------------------------ sweeping
@dataclass(eq=False)
class ToolSweep:
    """Hook moving a tool from its position to ``end`` over ``steps`` simulation steps.

    Each step, before the forces, the tool advances by (end - start) / steps and acts;
    what it touches is heated. For a clamp, ``turn`` (axis, total degrees) turns it too.
    The hook removes itself once done.
    """

    tool: object
    end: np.ndarray
    steps: int
    turn: tuple | None = None
    done: int = 0
    touched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    _start: np.ndarray | None = None

    def __post_init__(self):
        self.end = _vec3("sweep end", self.end)
        if isinstance(self.steps, bool) or not isinstance(self.steps, (int, np.integer)) \
                or self.steps < 1:
            raise ValidationError(f"a sweep needs a whole number of steps >= 1, got {self.steps!r}")
        self._start = np.array(self.tool.center, dtype=np.float64)

    def __call__(self, sim) -> None:
        if self.done >= self.steps:
            if self in sim.hooks:
                sim.hooks.remove(self)
            return
        self.done += 1
        frac = self.done / self.steps
        to = self._start + (self.end - self._start) * frac
        tool = self.tool
        if isinstance(tool, Clamp):
            rot = None
            if self.turn is not None:
                rot = rotation_matrix(self.turn[0], float(self.turn[1]) * frac)
            m = tool.move_to(sim, to, rot)
        elif isinstance(tool, PushSphere):
            m = tool.move_to(sim, to)
        else:
            tool.center = to
            m = tool.apply(sim, self.end - self._start)
        n = sim.system.n
        t = np.zeros(n, dtype=bool)
        t[: min(n, self.touched.size)] = self.touched[:n]
        t[: m.size] |= m
        self.touched = t


def sweep(sim, tool, to, steps: int, freeze_rest: bool = True, turn=None,
          hold: bool = True) -> np.ndarray:
    """Move a tool to ``to`` over ``steps`` simulation steps, the physics running.

    Args:
        sim: the Simulation.
        tool: SelectSphere, PushSphere (push or grow) or a grabbed Clamp.
        to: (3,) end position of the tool's center.
        steps: simulation steps the move takes (>= 1).
        freeze_rest: cool every particle first, so only what the tool touches (plus
            its neighbors) moves (§6.2).
        turn: for a clamp, (axis (3,), degrees) turned over the sweep.
        hold: a push / grow sphere acts once more after the last step (it is still
            there), so the surface is left on it rather than one physics step off.

    Returns:
        (N,) bool mask of the particles the tool touched.
    """
    hook = ToolSweep(tool, to, steps, turn)
    if isinstance(tool, PushSphere):  # the bounds hold for the whole sweep, not per step
        tool.check_shell()
        tool.substeps(sim.system, hook.end)
    if freeze_rest:
        sim.cool()
    if isinstance(tool, Clamp):
        sim.system.active[tool.indices] = False
    install(sim, hook)
    try:
        sim.step(int(steps))
    finally:
        if hook in sim.hooks:
            sim.hooks.remove(hook)
    if hold and isinstance(tool, PushSphere):
        tool.apply(sim.system, hook.end - hook._start)
    return hook.touched


# --------------------------------------------------------------------- drag
@dataclass(eq=False)
class Drag:
    """Hook pushing the given particles with a constant external force (mouse drag, §6.1.2).

    Attributes:
        force: (3,) force on each particle (``Simulation.add_force`` units).
        indices: (K,) the dragged particles.
        steps: how many steps it acts (None: until removed).
    """

    force: np.ndarray
    indices: np.ndarray
    steps: int | None = None
    done: int = 0
    adds_force = True

    def __post_init__(self):
        self.force = _vec3("drag force", self.force)
        self.indices = np.asarray(self.indices, dtype=np.int64).reshape(-1)

    def __call__(self, sim) -> None:
        if self.steps is not None and self.done >= self.steps:
            if self in sim.hooks:
                sim.hooks.remove(self)
            return
        self.done += 1
        n = sim.system.n
        idx = self.indices[self.indices < n]
        if idx.size == 0:
            return
        f = np.zeros((n, 3))
        f[idx] = self.force
        sim.add_force(f)

    def on_remove(self, keep: np.ndarray) -> None:
        keep = np.asarray(keep, dtype=bool)
        new_index = np.cumsum(keep) - 1
        ok = self.indices < keep.size
        idx = self.indices[ok]
        self.indices = new_index[idx[keep[idx]]]


def drag(sim, force, mask=None, steps: int | None = None) -> Drag:
    """Drag particles (the selected ones by default) with ``force``; heats them.

    Returns:
        The installed ``Drag`` hook (remove it from ``sim.hooks`` to stop, or give ``steps``).
    """
    s = sim.system
    idx = np.flatnonzero(s.selected) if mask is None else s._index(mask)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, (int, np.integer))
                              or steps < 1):
        raise ValidationError(f"drag steps must be a whole number >= 1, got {steps!r}")
    hook = Drag(force, idx, steps)
    if idx.size:
        touch(sim, idx)
    install(sim, hook)
    return hook


# -------------------------------------------------------------------- knife
@dataclass(eq=False)
class Cut:
    """One knife stroke: the planar patch swept by a blade from ``start`` to ``end``.

    The patch is spanned by the stroke direction w = (end - start) / |end - start| and
    the blade direction ``up`` (made orthogonal to w), extending ``depth`` on either
    side along ``up``; its plane normal is m = w x up.
    """

    start: np.ndarray
    end: np.ndarray
    up: np.ndarray
    depth: float

    def __post_init__(self):
        self.start = _vec3("cut start", self.start)
        self.end = _vec3("cut end", self.end)
        w = self.end - self.start
        if np.linalg.norm(w) < 1e-12:
            raise ValidationError("a cut needs distinct start and end points")
        w /= np.linalg.norm(w)
        up = _vec3("cut blade direction", self.up)
        up = up - (up @ w) * w
        if np.linalg.norm(up) < 1e-9:
            raise ValidationError("the cut's blade direction must not be along the stroke")
        self.up = up / np.linalg.norm(up)
        self.depth = _positive("cut depth", self.depth)

    @property
    def direction(self) -> np.ndarray:
        w = self.end - self.start
        return w / np.linalg.norm(w)

    @property
    def normal(self) -> np.ndarray:
        """Unit normal m of the cut's plane."""
        return np.cross(self.direction, self.up)

    def sides(self, positions: np.ndarray, band: float) -> np.ndarray:
        """(N,) int8: +1 / -1 for particles within ``band`` of the patch (by side), else 0."""
        rel = positions - self.start
        t = rel @ self.direction
        h = rel @ self.up
        dist = rel @ self.normal
        length = float(np.linalg.norm(self.end - self.start))
        near = (t >= 0) & (t <= length) & (np.abs(h) <= self.depth) & (np.abs(dist) <= band)
        return np.where(near, np.where(dist >= 0, 1, -1), 0).astype(np.int8)


def _pair_forces_isolated(positions, normals, sizes, oriented, pairs, params):
    """Forces of each listed pair alone, summed per particle (public ``forces`` only).

    The pairs are laid out on a coarse grid, each pair translated by a multiple of a
    spacing larger than every interaction range, so ``surfels.forces`` sees each pair by
    itself; the result is the sum of exactly those pair forces.
    """
    from .physics.potentials import forces

    m = pairs.shape[0]
    n = positions.shape[0]
    f = np.zeros((n, 3))
    g = np.zeros((n, 3))
    if m == 0:
        return f, g
    a, b = pairs[:, 0], pairs[:, 1]
    spacing = 4.0 * params.cutoff * natural_spacing(sizes.max())
    side = int(math.ceil(m ** (1.0 / 3.0)))
    k = np.arange(m)
    grid = np.stack([k % side, (k // side) % side, k // (side * side)], axis=1) * spacing
    base = positions[a]  # each pair's first particle goes to its grid cell
    pa = grid
    pb = grid + (positions[b] - base)
    sys2 = ParticleSystem(np.concatenate([pa, pb]), np.concatenate([normals[a], normals[b]]),
                          np.concatenate([sizes[a], sizes[b]]),
                          oriented=np.concatenate([oriented[a], oriented[b]]))
    fp, fn = forces(sys2, params)
    np.add.at(f, a, fp[:m])
    np.add.at(f, b, fp[m:])
    np.add.at(g, a, fn[:m])
    np.add.at(g, b, fn[m:])
    return f, g


@dataclass(eq=False)
class Knife:
    """Persistent knife cuts: a Simulation hook so the rip never heals.

    Each cut labels the particles near it by side (``labels[:, c]`` = +1 / -1, 0 away
    from it). A pair labelled on opposite sides of any cut is *severed*: every step the
    hook cancels its pair forces (adding the exact negative through
    ``Simulation.add_force``), except while the two come closer than ``core`` x r(s_a, s_b),
    where the full (repulsive) interaction stays so the sides cannot pass through each
    other. Stretching never bridges a severed pair (``excluded``).

    Labels follow the particle set: appended particles take their nearest old
    particle's labels; ``on_remove(keep)`` follows a deletion; after an unannounced
    shrink the labels are recomputed from the cuts' geometry.

    Attributes:
        cuts: the strokes.
        labels: (N, len(cuts)) int8.
        core: below this fraction of the natural spacing severed pairs still repel.
    """

    cuts: list = field(default_factory=list)
    labels: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int8))
    core: float = 1.0
    band: list = field(default_factory=list)
    _system: ParticleSystem | None = field(default=None, repr=False)
    adds_force = True

    # ------------------------------------------------------------ labels
    def _sync(self, system: ParticleSystem) -> None:
        self._system = system
        n_old, n = self.labels.shape[0], system.n
        if n == n_old:
            return
        if n > n_old:
            extra = np.zeros((n - n_old, len(self.cuts)), dtype=np.int8)
            if n_old and len(self.cuts):
                from scipy.spatial import cKDTree

                _, near = cKDTree(system.positions[:n_old]).query(system.positions[n_old:])
                extra = self.labels[near].copy()
            self.labels = np.concatenate([self.labels, extra])
        else:
            self.relabel(system)

    def relabel(self, system: ParticleSystem) -> None:
        """Recompute every label from the cuts' geometry and the current positions."""
        cols = [c.sides(system.positions, b) for c, b in zip(self.cuts, self.band)]
        self.labels = (np.stack(cols, axis=1) if cols
                       else np.zeros((system.n, 0), dtype=np.int8))

    def on_remove(self, keep: np.ndarray) -> None:
        keep = np.asarray(keep, dtype=bool)
        if keep.shape[0] == self.labels.shape[0]:
            self.labels = self.labels[keep]

    def severed(self, pairs: np.ndarray) -> np.ndarray:
        """(M,) bool: pairs labelled on opposite sides of some cut."""
        pairs = np.asarray(pairs, dtype=np.int64)
        if pairs.shape[0] == 0 or not self.cuts:
            return np.zeros(pairs.shape[0], dtype=bool)
        if self._system is not None:
            self._sync(self._system)
        la = self.labels[pairs[:, 0]].astype(np.int16)
        lb = self.labels[pairs[:, 1]].astype(np.int16)
        return np.any(la * lb < 0, axis=1)

    excluded = severed
    """Filter for ``growth.stretch``: severed pairs are never bridged."""

    # -------------------------------------------------------------- cuts
    def cut(self, sim, start, end, up=None, depth: float | None = None, gap: float = 1.0) -> Cut:
        """Cut along the stroke from ``start`` to ``end`` and pull the two sides apart.

        Args:
            sim: the Simulation (the hook installs itself in it).
            start, end: (3,) the stroke.
            up: (3,) blade direction (default: the mean normal of the particles along
                the stroke, i.e. the blade cuts straight through the surface).
            depth: half-extent of the blade along ``up`` (default 2 r of the largest
                particle near the stroke).
            gap: the sides near the cut are pushed apart by this many natural spacings
                (tapering off over the interaction range) so the rip opens.

        Returns:
            The new Cut.
        """
        s = sim.system
        self._sync(s)
        start, end = _vec3("cut start", start), _vec3("cut end", end)
        if not (math.isfinite(gap) and gap >= 0):
            raise ValidationError(f"cut gap must be finite and >= 0, got {gap!r}")
        smax = float(s.sizes.max()) if s.n else 1.0
        rmax = float(natural_spacing(smax))
        if up is None or depth is None:
            seg = end - start
            length = float(np.linalg.norm(seg))
            if length < 1e-12:
                raise ValidationError("a cut needs distinct start and end points")
            rel = s.positions - start
            t = np.clip(rel @ seg / length ** 2, 0.0, 1.0)
            d = np.linalg.norm(rel - t[:, None] * seg, axis=1)
            near = d < 1.5 * rmax
            if up is None:
                up = s.normals[near].sum(axis=0) if near.any() else np.array([0.0, 0.0, 1.0])
                if np.linalg.norm(up) < 1e-9:
                    up = np.array([0.0, 0.0, 1.0])
            if depth is None:
                depth = 2.0 * rmax
        c = Cut(start, end, up, depth)
        band = sim.params.cutoff * rmax
        self.cuts.append(c)
        self.band.append(band)
        col = c.sides(s.positions, band)
        self.labels = np.concatenate([self.labels, col[:, None]], axis=1)
        hit = np.flatnonzero(col)
        if gap > 0 and hit.size:
            dist = (s.positions[hit] - c.start) @ c.normal
            taper = np.clip(1.0 - np.abs(dist) / band, 0.0, 1.0)
            shift = 0.5 * gap * natural_spacing(s.sizes[hit]) * taper * col[hit]
            s.positions[hit] += shift[:, None] * c.normal
        if hit.size:
            touch(sim, hit)
        install(sim, self)
        return c

    # -------------------------------------------------------------- hook
    def __call__(self, sim) -> None:
        s = sim.system
        self._sync(s)
        if not self.cuts or not sim.dynamics:
            return
        lab = np.flatnonzero(np.any(self.labels != 0, axis=1))
        if lab.size < 2:
            return
        u = float(s.sizes.min())
        pos = s.positions[lab] / u
        sz = s.sizes[lab] / u
        pairs = neighbor_pairs(pos, sz, cutoff=sim.params.cutoff)
        if pairs.shape[0] == 0:
            return
        gl = lab[pairs]
        cut = self.severed(gl)
        d = np.linalg.norm(pos[pairs[cut, 1]] - pos[pairs[cut, 0]], axis=1)
        far = d >= self.core * natural_spacing(sz[pairs[cut, 0]], sz[pairs[cut, 1]])
        sel = pairs[cut][far]
        if sel.shape[0] == 0:
            return
        f, g = _pair_forces_isolated(pos, s.normals[lab], sz, s.oriented[lab], sel, sim.params)
        fp = np.zeros((s.n, 3))
        fn = np.zeros((s.n, 3))
        fp[lab] = -f / u  # Simulation multiplies external forces by its unit
        fn[lab] = -g
        sim.add_force(fp, fn)


def knife_of(sim, create: bool = True) -> Knife | None:
    """The ``Knife`` hook of ``sim`` (installed when absent and ``create``)."""
    for h in sim.hooks:
        if isinstance(h, Knife):
            return h
    if not create:
        return None
    k = Knife()
    k.labels = np.zeros((sim.system.n, 0), dtype=np.int8)
    install(sim, k)
    return k


def cut(sim, start, end, up=None, depth: float | None = None, gap: float = 1.0) -> Cut:
    """Knife cut from ``start`` to ``end`` in ``sim`` (see ``Knife.cut``); persists."""
    return knife_of(sim).cut(sim, start, end, up, depth, gap)


# ----------------------------------------------------------- script commands
_TOOL_HELP = {
    "SELECT_SPHERE": "SELECT_SPHERE x y z RADIUS r [TO x y z STEPS n]: select the particles "
                     "inside the sphere (swept to TO over n steps)",
    "PUSH_SPHERE": "PUSH_SPHERE x y z RADIUS r TO x y z STEPS n: push a sphere through the "
                   "surface over n animation steps",
    "GROW_SPHERE": "GROW_SPHERE x y z RADIUS r TO x y z STEPS n s=<size>: push, filling the "
                   "gaps on the sphere with size-s particles",
    "CLAMP": "CLAMP x y z RADIUS r TO x y z STEPS n [TURN ax ay az ANGLE deg]: grab the "
             "particles inside and move them rigidly; they stay held until RELEASE",
    "RELEASE": "RELEASE: let go of every clamp",
    "CUT": "CUT x y z TO x y z [UP nx ny nz] [DEPTH d] [GAP g]: knife cut along the stroke; "
           "the rip never heals",
    "DRAG": "DRAG fx fy fz STEPS n: push the selected particles with a force for n steps",
    "HEAT": "HEAT [SPREAD k]: heat the selection and neighbors within k natural spacings",
    "COOL": "COOL [ALL]: freeze the selection (ALL: every particle)",
    "UNORIENT": "UNORIENT: only Lennard-Jones acts on the selection (a crease)",
    "ORIENT": "ORIENT: the orientation potentials act on the selection again",
    "SELECT": "SELECT ALL|NONE: select every particle / clear the selection",
    "GROW_PARTICLES": "GROW_PARTICLES [n] [s=<size>]: n growing passes around the selection, "
                      "the grown particles joining it (size: the parents' when omitted)",
    "STRETCH_PARTICLES": "STRETCH_PARTICLES [n]: n stretching passes over the active particles",
    "GROW_SIZE": "GROW_SIZE s=<size> | GROW_SIZE PARENT: particle size INTERPOLATION GROW uses",
}


def _error(command, word, message: str):
    """``command.error_at(word, message)``: the error located at the argument (a command
    without positions, such as GROW_PARTICLES' remainder, locates it at the command)."""
    at = getattr(command, "error_at", None)
    return at(word, message) if at is not None else command.error(message)


def _parse_args(command, head: int, keywords: dict[str, int]):
    """Split an extension command's arguments: ``head`` leading numbers, then KEYWORD values.

    Args:
        command: the parsed Command (``args = {"positional": [...], "options": {...}}``).
        head: how many numbers come first.
        keywords: {KEYWORD: how many numbers follow it}; ``keyword = value`` options are
            accepted for the one-number keywords too.

    Returns:
        (head values list, {KEYWORD: list of values}).
    """
    pos = list(command.args.get("positional", []))
    opts = {str(k).upper(): v for k, v in command.args.get("options", {}).items()}
    name = command.name

    def number(v, what):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _error(command, v, f"{name}: expected a number for {what}, got {v!r}")
        return float(v)

    if len(pos) < head:
        raise command.error(f"{name}: expected {head} numbers first; usage: {_TOOL_HELP[name]}")
    first = [number(v, "the position") for v in pos[:head]]
    found: dict[str, list] = {}
    k = head
    while k < len(pos):
        word = pos[k]
        key = str(word).upper() if isinstance(word, str) else None
        if key not in keywords:
            raise _error(command, word, f"{name}: unexpected {word!r}; usage: {_TOOL_HELP[name]}")
        count = keywords[key]
        vals = pos[k + 1:k + 1 + count]
        if len(vals) < count:
            raise _error(command, word,
                         f"{name}: {key} needs {count} number(s); usage: {_TOOL_HELP[name]}")
        found[key] = [number(v, key) for v in vals]
        k += 1 + count
    for key, v in opts.items():
        if key in ("S", "SIZE"):
            found["S"] = [number(v, "s")]
        elif keywords.get(key) == 1:
            found[key] = [number(v, key)]
        else:
            raise _error(command, key, f"{name}: unknown option {key.lower()}=; "
                                       f"usage: {_TOOL_HELP[name]}")
    return first, found


_TOOL_ARGS: dict[str, tuple[int, dict[str, int], tuple[str, ...]]] = {
    # name: (leading numbers, {KEYWORD: numbers after it}, required keywords)
    "SELECT_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS",)),
    "PUSH_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS", "TO", "STEPS")),
    "GROW_SPHERE": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1}, ("RADIUS", "TO", "STEPS", "S")),
    "CLAMP": (3, {"RADIUS": 1, "TO": 3, "STEPS": 1, "TURN": 3, "ANGLE": 1},
              ("RADIUS", "TO", "STEPS")),
    "RELEASE": (0, {}, ()),
    "CUT": (3, {"TO": 3, "UP": 3, "DEPTH": 1, "GAP": 1}, ("TO",)),
    "DRAG": (3, {"STEPS": 1}, ("STEPS",)),
    "HEAT": (0, {"SPREAD": 1}, ()),
    "COOL": (0, {"ALL": 0}, ()),
    "UNORIENT": (0, {}, ()),
    "ORIENT": (0, {}, ()),
    "SELECT": (0, {"ALL": 0, "NONE": 0}, ()),
}
"""The argument grammar of the tool commands, which both their parse-time check and
their handler read (``_tool_args``)."""


def _tool_args(command):
    """A tool command's arguments, checked without a session (its parse-time check).

    Returns:
        (the leading numbers, {KEYWORD: values}) of ``_parse_args``.

    Raises:
        ScriptError: an unknown or misspelled keyword or option, a missing required one,
            a value that is not a number, STEPS that is not a whole number >= 1.
    """
    name = command.name
    head, keywords, required = _TOOL_ARGS[name]
    first, found = _parse_args(command, head, keywords)
    if name == "SELECT_SPHERE" and "TO" in found:
        required = required + ("STEPS",)
    for key in required:
        if key not in found:
            what = {"S": "s=<size>", "TO": "TO x y z", "RADIUS": "RADIUS r",
                    "STEPS": "STEPS n"}[key]
            raise command.error(f"{name}: {what} is required; usage: {_TOOL_HELP[name]}")
    if "STEPS" in found:
        _steps(command, found)
    if name == "SELECT" and len(found) != 1:
        raise command.error(f"SELECT: say ALL or NONE; usage: {_TOOL_HELP['SELECT']}")
    return first, found


def _steps(command, found, default=None) -> int:
    if "STEPS" not in found:
        if default is None:
            raise command.error(f"{command.name}: STEPS n is required; usage: {_TOOL_HELP[command.name]}")
        return default
    n = found["STEPS"][0]
    if n != int(n) or n < 1:
        raise _error(command, "STEPS",
                     f"{command.name}: STEPS must be a whole number >= 1, got {n:g}")
    return int(n)


def _sim(session):
    sim = session.simulation()
    sync_interpolation(sim, getattr(session, "grow", False), getattr(session, "stretch", False))
    return sim


def _sphere_command(session, command):
    name = command.name
    first, found = _tool_args(command)
    radius = found["RADIUS"][0]
    sim = _sim(session)
    if name == "SELECT_SPHERE":
        tool = SelectSphere(first, radius)
        if "TO" in found:
            sweep(sim, tool, found["TO"], _steps(command, found), freeze_rest=False)
        else:
            tool.apply(sim.system)
        return
    size = found["S"][0] if name == "GROW_SPHERE" else None
    tool = PushSphere(first, radius, grow_size=size)
    sweep(sim, tool, found["TO"], _steps(command, found))


def _clamp_command(session, command):
    first, found = _tool_args(command)
    turn = None
    if "TURN" in found:
        turn = (found["TURN"], found.get("ANGLE", [0.0])[0])
    sim = _sim(session)
    clamp = Clamp(first, found["RADIUS"][0])
    if clamp.grab(sim).size == 0:
        sim.hooks.remove(clamp)
        raise command.error("CLAMP: no particle inside the clamp's sphere")
    sweep(sim, clamp, found["TO"], _steps(command, found), turn=turn)


def _release_command(session, command):
    _tool_args(command)
    sim = session.simulation()
    for h in [h for h in sim.hooks if isinstance(h, Clamp)]:
        h.release(sim)


def _cut_command(session, command):
    first, found = _tool_args(command)
    sim = _sim(session)
    if sim.system.n == 0:
        raise command.error("CUT: the focused system has no particles")
    cut(sim, first, found["TO"], found.get("UP"), found.get("DEPTH", [None])[0],
        found.get("GAP", [1.0])[0])


def _drag_command(session, command):
    first, found = _tool_args(command)
    sim = _sim(session)
    if not sim.system.selected.any():
        raise command.error("DRAG: nothing is selected (HIGHLIGHT or SELECT_SPHERE first)")
    hook = drag(sim, first, steps=_steps(command, found))
    try:
        sim.step(hook.steps)
    finally:
        if hook in sim.hooks:
            sim.hooks.remove(hook)


def _heat_command(session, command):
    _, found = _tool_args(command)
    heat_selection(session.simulation(), found.get("SPREAD", [None])[0])


def _cool_command(session, command):
    _, found = _tool_args(command)
    sim = session.simulation()
    if "ALL" in found:
        sim.cool()
    else:
        cool_selection(sim)


def _unorient_command(session, command):
    _tool_args(command)
    unorient_selection(session.system)


def _orient_command(session, command):
    _tool_args(command)
    orient_selection(session.system)


def _select_command(session, command):
    _, found = _tool_args(command)
    (select_all if "ALL" in found else select_none)(session.system)


def _passes(command):
    pos = command.args.get("positional", [])
    if not pos:
        return 1, pos
    n = pos[0]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise command.error(f"{command.name}: the number of passes must be a whole number >= 1")
    return n, pos[1:]


def _grow_args(command):
    """GROW_PARTICLES' arguments, checked without a session: (passes, size or None)."""
    n, rest = _passes(command)
    fake = type("C", (), {"args": {"positional": rest, "options": command.args.get("options", {})},
                          "name": command.name, "error": command.error,
                          "error_at": getattr(command, "error_at", None)})
    _, found = _parse_args(fake, 0, {})
    return n, found.get("S", [None])[0]


def _grow_command(session, command):
    n, size = _grow_args(command)
    system = session.system
    region = growth_region(system, size)  # the grown particles join the selection
    for _ in range(n):
        if grow(system, size=size, select_new=True, within=region).size == 0:
            break


def _stretch_args(command) -> int:
    """STRETCH_PARTICLES' arguments, checked without a session: the passes."""
    n, rest = _passes(command)
    if rest or command.args.get("options"):
        raise command.error(f"STRETCH_PARTICLES: unexpected arguments; usage: "
                            f"{_TOOL_HELP['STRETCH_PARTICLES']}")
    return n


def _stretch_command(session, command):
    for _ in range(_stretch_args(command)):
        if stretch(session.system).size == 0:
            break


def _grow_size_args(command):
    """GROW_SIZE's argument, checked without a session: the size, or None for PARENT."""
    pos = command.args.get("positional", [])
    opts = {str(k).upper(): v for k, v in command.args.get("options", {}).items()}
    if [str(p).upper() for p in pos] == ["PARENT"] and not opts:
        return None
    v = opts.get("S", opts.get("SIZE"))
    if pos or v is None or isinstance(v, bool) or not isinstance(v, (int, float)) \
            or not (math.isfinite(v) and v > 0):
        raise command.error(f"GROW_SIZE: usage: {_TOOL_HELP['GROW_SIZE']}")
    return float(v)


def _grow_size_command(session, command):
    size = _grow_size_args(command)
    interpolation_of(_sim(session)).grow_size = size


_HANDLERS = {
    "SELECT_SPHERE": _sphere_command, "PUSH_SPHERE": _sphere_command,
    "GROW_SPHERE": _sphere_command, "CLAMP": _clamp_command, "RELEASE": _release_command,
    "CUT": _cut_command, "DRAG": _drag_command, "HEAT": _heat_command, "COOL": _cool_command,
    "UNORIENT": _unorient_command, "ORIENT": _orient_command, "SELECT": _select_command,
    "GROW_PARTICLES": _grow_command,
    "STRETCH_PARTICLES": _stretch_command, "GROW_SIZE": _grow_size_command,
}

_CHECKS = {**{name: _tool_args for name in _TOOL_ARGS}, "GROW_PARTICLES": _grow_args,
           "STRETCH_PARTICLES": _stretch_args, "GROW_SIZE": _grow_size_args}
"""The parse-time check of every tool command: it reads the arguments as the handler does,
without a session."""
