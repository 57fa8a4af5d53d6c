"""The knife (Szeliski 92): cuts along a swept segment; a persistent ``Knife`` hook pulls
the two sides apart and keeps them from attracting again, so the rip never heals."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..physics.hooks import SimulationHook, Stage
from ..columns import NearestRows
from ..physics.neighbors import neighbor_pairs
from ..system import ParticleSystem, natural_spacing
from .base import _positive, _vec3, install, touch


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
    from ..physics.potentials import forces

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


_KEY_PREFIX = "knife-"   # the system column of each Knife's labels: knife-<id>


@dataclass(eq=False)
class Knife(SimulationHook):
    """Persistent knife cuts: a Simulation hook (``Stage.FORCE``) so the rip never heals.

    Each cut labels the particles near it by side (``labels[:, c]`` = +1 / -1, 0 away
    from it). A pair labelled on opposite sides of any cut is *severed*: every step the
    hook cancels its pair forces (adding the exact negative through
    ``Simulation.add_force``), except while the two come closer than ``core`` x r(s_a, s_b),
    where the full (repulsive) interaction stays so the sides cannot pass through each
    other. Stretching never bridges a severed pair (``excluded``).

    Labels follow the particle set with no bookkeeping here: once the knife acts on a
    system they are a column of it (``ParticleSystem.add_column``): a removal drops the
    removed particles' labels, appended particles take their nearest old particle's
    (``columns.NearestRows``), whoever adds or removes them (a delete, the growth, the
    morph), and a session's undo puts them back with the particles.

    Attributes:
        cuts: the strokes.
        labels: (N, len(cuts)) int8 (the system's column once attached).
        core: below this fraction of the natural spacing severed pairs still repel.
    """

    cuts: list = field(default_factory=list)
    labels: np.ndarray = None  # a property below: the column, or these until attached
    core: float = 1.0
    band: list = field(default_factory=list)
    _system: ParticleSystem | None = field(default=None, repr=False)
    stage = Stage.FORCE
    _labels = np.zeros((0, 0), dtype=np.int8)  # the labels until attached (replaced, not edited)

    # ------------------------------------------------------------ labels
    @property
    def _key(self) -> str:
        return f"{_KEY_PREFIX}{id(self):x}"

    def _get_labels(self) -> np.ndarray:
        col = None if self._system is None else self._system.column(self._key)
        return self._labels if col is None else col

    def _set_labels(self, values) -> None:
        if values is None:  # Knife() without labels
            return
        values = np.asarray(values, dtype=np.int8)
        if self._system is not None and self._system.column(self._key) is not None:
            self._system.set_column(self._key, values)
        else:
            self._labels = values

    def _sync(self, system: ParticleSystem) -> None:
        """Attach to ``system``: the labels become its column (computed from the cuts'
        geometry when those held do not fit it: another system, an empty knife)."""
        col = system.column(self._key)
        if system is self._system and col is not None and col.shape[0] == system.n:
            return
        labels = self.labels
        self._system = system
        if labels.shape != (system.n, len(self.cuts)):
            labels = self._geometry_labels(system)
        system.add_column(self._key, labels, fill=NearestRows(self._key))

    def _geometry_labels(self, system: ParticleSystem) -> np.ndarray:
        cols = [c.sides(system.positions, b) for c, b in zip(self.cuts, self.band)]
        return np.stack(cols, axis=1) if cols else np.zeros((system.n, 0), dtype=np.int8)

    def relabel(self, system: ParticleSystem) -> None:
        """Recompute every label from the cuts' geometry and the current positions."""
        self._system = system
        system.add_column(self._key, np.asarray(self._geometry_labels(system), dtype=np.int8),
                          fill=NearestRows(self._key))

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

    def excluded(self, pairs: np.ndarray) -> np.ndarray:
        """Filter for ``growth.stretch`` (``SimulationHook.excluded``): severed pairs are
        never bridged."""
        return self.severed(pairs)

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


Knife.labels = property(Knife._get_labels, Knife._set_labels,
                        doc="(N, len(cuts)) int8: each particle's side of each cut.")


def cut_sides(system: ParticleSystem) -> np.ndarray | None:
    """(N, K) int8: each particle's side of every knife cut made on ``system`` (+1 / -1
    near a cut, 0 away from it; the knives' columns side by side), or None when no knife
    has cut it. ``surfels.triangulate(system, apart=cut_sides(system))`` keeps the rips
    open in the mesh."""
    cols = [values for key, (values, _) in system.columns_state().items()
            if key.startswith(_KEY_PREFIX) and values.shape[1]]
    return np.concatenate(cols, axis=1).astype(np.int8) if cols else None


def knife_of(sim, create: bool = True) -> Knife | None:
    """The ``Knife`` hook of ``sim`` (installed when absent and ``create``)."""
    for h in sim.hooks:
        if isinstance(h, Knife):
            return h
    if not create:
        return None
    k = Knife()
    k._sync(sim.system)
    install(sim, k)
    return k


def cut(sim, start, end, up=None, depth: float | None = None, gap: float = 1.0) -> Cut:
    """Knife cut from ``start`` to ``end`` in ``sim`` (see ``Knife.cut``); persists."""
    return knife_of(sim).cut(sim, start, end, up, depth, gap)
